"""The summary of one episode: the flat dict behind ``ibvs-sim run --json`` and ``compare``."""

from __future__ import annotations

from typing import Any

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.joint_motion import JointMotion, joint_motion
from ibvs_sim.experiment.metrics import cut_windows
from ibvs_sim.experiment.trajectory import Trajectory

#: Keys of ``ibvs-sim run --json``, in order.
RUN_KEYS = (
    "scenario",
    "controller",
    "converged",
    "rt_s",
    "itae",
    "mse",
    "final_error_px",
    "visibility_violation_px",
    "max_linear_speed",
    "max_angular_speed",
    "max_linear_accel",
    "max_angular_accel",
    "stalled",
    "stall_limit",
    "sim_time_s",
    "wall_time_s",
)


#: The key ``ibvs-sim run --json`` adds after :data:`RUN_KEYS`: the indices whose window
#: the run cut short (see :func:`windows_cut`).
WINDOWS_CUT_KEY = "windows_cut"

#: The key ``ibvs-sim run --json`` adds last: the joints' measured motion against the
#: arm's limits (:func:`joints`).
JOINTS_KEY = "joints"

#: Keys of a ``compare --json`` entry: the ``run`` keys, the settling time and the
#: command jitter near the goal.
COMPARE_KEYS = (*RUN_KEYS, "settle_s", "jitter_linear", "jitter_angular")
#: Keys that name the episode or describe it in words, not measure it.
LABEL_KEYS = ("scenario", "controller", "stall_limit", "sim_time_s")


def _summary(tr: Trajectory, keys: tuple[str, ...]) -> dict[str, Any]:
    out = {"scenario": tr.meta["scenario"], "controller": tr.meta["controller"]}
    out.update(tr.metrics().as_dict())
    out["stalled"] = tr.stalled
    out["stall_limit"] = tr.stall_limit()
    out["sim_time_s"] = tr.meta["sim_time_s"]
    out["wall_time_s"] = round(tr.meta["wall_time_s"], 4)
    return {k: out[k] for k in keys}


def run_summary(tr: Trajectory) -> dict[str, Any]:
    """The ``run --json`` object of a trajectory."""
    return _summary(tr, RUN_KEYS)


def compare_summary(tr: Trajectory) -> dict[str, Any]:
    """One controller's entry of ``compare --json``: the ``run`` fields plus ``settle_s``."""
    return _summary(tr, COMPARE_KEYS)


def windows_cut(tr: Trajectory) -> dict[str, float]:
    """The indices (``"itae"``, ``"mse"``) whose window ends after the run, with the time
    (s) that window ends (see :func:`ibvs_sim.experiment.metrics.cut_windows`)."""
    return cut_windows(float(tr.meta["sim_time_s"]), tr.metrics().rt_s)


def joints(tr: Trajectory) -> JointMotion | None:
    """The joints' measured motion of a trajectory against its arm's limits
    (:mod:`ibvs_sim.experiment.joint_motion`), or None when it has no arm or too few
    steps."""
    robot = tr.meta.get("robot")
    if robot is None or len(tr.t) < 3:
        return None
    try:
        return joint_motion(tr.q, tr.t, robot)
    except ConfigError:
        return None

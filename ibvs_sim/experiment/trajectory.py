"""The record of one closed-loop run, sampled at the control rate."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.experiment.metrics import MetricSettings, RunMetrics, compute_metrics

#: Names of the values of :attr:`Trajectory.limiting_joint` after the robot's joints: the
#: controllers' manipulability damper, then "no_progress": nothing held the step back, but
#: the run made no progress while moving (a no-progress stall).
EXTRA_LIMITS: tuple[str, ...] = ("manipulability", "no_progress")


@dataclass
class Trajectory:
    """Arrays of a run; row k belongs to control step k (time ``t[k] = k Ts``).

    Attributes:
        t: Time of the step (K,), s.
        features: Features the controller was given (K, 4, 2), px (nan when lost).
        depths: Depths the controller was given (K, 4), m.
        features_true: Exact projection of the corners at ``t`` (K, 4, 2), px.
        depths_true: Exact corner depths at ``t`` (K, 4), m.
        detection_status: Status of the measurement used at the step (K,).
        control_status: Controller status ("ok", "soft", "fallback") (K,).
        twist_cmd: Commanded camera twist (K, 6), OpenCV camera frame.
        twist_measured: Camera twist achieved over ``[t, t + Ts]`` (K, 6), from the
            simulated camera poses.
        alpha: Input weight (K,); S: predicted error level (K,) px; M: its rate (K,) px/s.
        predicted: Predicted features over the horizon (K, Np, 8), px.
        solve_time_s: Controller time per step (K,), s.
        slack: Output-bound slack (K,), px.
        q: Joint angles at ``t`` (K, 6), rad; qdot: commanded joint velocities (K, 6), rad/s.
        twist_realized: Camera twist the joint velocities realize at ``t`` (K, 6),
            ``J(q) qdot`` in the OpenCV camera frame.
        ik_scale: Uniform scale the IK applied to the command (K,); 1 when realized.
        limiting_joint: What held the command back (K,): a joint index (its speed or
            acceleration limit), the joint count for the manipulability damper, one more
            at the steps of a no-progress stall (:meth:`Trajectory.limit_names`), -1 when
            nothing did.
        arm_status: "ok", "limited" (scaled, or planned at a joint's limit) or "stalled"
            (see :mod:`ibvs_sim.experiment.stall`) (K,).
        manipulability: Manipulability of the camera Jacobian at ``t`` (K,).
        T_world_cam: Camera pose at ``t`` (K, 4, 4); T_world_tag: target pose (K, 4, 4).
        desired: Desired features (4, 2), px.
        meta: Scenario name, controller, robot and its ``joint_names``, seed, bounds, and
            anything else scalar.
        frame_time_s: Time the camera frame the controller used at the step stands for
            (K,), s: its exposure middle (:mod:`ibvs_sim.sensor.frame_clock`); with one
            frame per step, the step the measurement was taken at. NaN where unknown
            (a trajectory written before these fields).
        frame_age_s: ``t - frame_time_s`` (K,), s: how old that frame was.
    """

    t: NDArray[np.float64]
    features: NDArray[np.float64]
    depths: NDArray[np.float64]
    features_true: NDArray[np.float64]
    depths_true: NDArray[np.float64]
    detection_status: NDArray[np.str_]
    control_status: NDArray[np.str_]
    twist_cmd: NDArray[np.float64]
    twist_measured: NDArray[np.float64]
    alpha: NDArray[np.float64]
    S: NDArray[np.float64]
    M: NDArray[np.float64]
    predicted: NDArray[np.float64]
    solve_time_s: NDArray[np.float64]
    slack: NDArray[np.float64]
    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    twist_realized: NDArray[np.float64]
    ik_scale: NDArray[np.float64]
    limiting_joint: NDArray[np.float64]
    arm_status: NDArray[np.str_]
    manipulability: NDArray[np.float64]
    T_world_cam: NDArray[np.float64]
    T_world_tag: NDArray[np.float64]
    desired: NDArray[np.float64]
    meta: dict[str, Any] = field(default_factory=dict)
    frame_time_s: NDArray[np.float64] | None = None
    frame_age_s: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name in ("frame_time_s", "frame_age_s"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(len(self.t), np.nan))

    @property
    def stalled(self) -> bool:
        """Whether any step was stalled."""
        return bool(np.any(self.arm_status == "stalled"))

    def limit_names(self) -> tuple[str, ...]:
        """Names of the values of :attr:`limiting_joint`: the robot's joints (``meta
        ["joint_names"]``; "joint 1", ... when absent), then :data:`EXTRA_LIMITS`."""
        joints = self.meta.get("joint_names")
        if joints is None:
            n = int(np.shape(self.q)[1]) if np.ndim(self.q) == 2 else 0
            joints = [f"joint {i + 1}" for i in range(n)]
        return (*joints, *EXTRA_LIMITS)

    def stall_limit(self) -> str | None:
        """What held the first stalled step back (a joint name, "manipulability", or
        "no_progress" when nothing did but the run stopped getting closer), or None."""
        k = np.flatnonzero(self.arm_status == "stalled")
        if not k.size:
            return None
        i = int(self.limiting_joint[k[0]])
        names = self.limit_names()
        return names[i] if 0 <= i < len(names) else None

    @property
    def events(self) -> list[tuple[float, str]]:
        """Times (s) where the detection or control status changed, with the new status."""
        out = []
        prev = ("ok", "ok")
        for k in range(len(self.t)):
            cur = (str(self.detection_status[k]), str(self.control_status[k]))
            if cur != prev:
                out.append((float(self.t[k]), f"detection={cur[0]} control={cur[1]}"))
            prev = cur
        return out

    def metrics(self, settings: MetricSettings | None = None) -> RunMetrics:
        """Performance indices on the exact features and the measured camera twist."""
        m = self.meta
        return compute_metrics(
            self.t,
            self.features_true,
            self.desired,
            self.twist_measured,
            (m["u_min_px"], m["u_max_px"]),
            (m["v_min_px"], m["v_max_px"]),
            settings or MetricSettings(),
            twist_cmd=self.twist_cmd,
        )

    def save(self, path: str | Path) -> Path:
        """Write the arrays and metadata to a compressed ``.npz`` file."""
        path = Path(path)
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "meta"}
        np.savez_compressed(path, meta=np.array(repr(self.meta)), **arrays)
        return path


#: Trajectory fields holding one row per control step, in declaration order.
STEP_FIELDS: tuple[str, ...] = tuple(
    f.name for f in fields(Trajectory) if f.name not in ("desired", "meta")
)
#: The text-valued ones among them.
TEXT_STEP_FIELDS: tuple[str, ...] = ("detection_status", "control_status", "arm_status")

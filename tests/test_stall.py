"""Stall detection on synthetic error histories (times in s, errors in px)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.stall import StallConfig, StallDetector

TS = 0.04


def _run(errors: np.ndarray, limited: np.ndarray, **cfg: float) -> np.ndarray:
    det = StallDetector(StallConfig(**cfg))
    return np.array(
        [det.update(k * TS, e, lim) for k, (e, lim) in enumerate(zip(errors, limited, strict=True))]
    )


def test_flat_error_while_limited_stalls_after_the_window() -> None:
    n = 100
    out = _run(np.full(n, 40.0), np.ones(n, bool), window_s=1.0)
    first = int(np.argmax(out))
    assert out.any() and first * TS == pytest.approx(1.0, abs=TS)
    assert out[first:].all()


def test_shrinking_error_never_stalls() -> None:
    n = 200
    e = 40.0 * np.exp(-np.arange(n) * TS / 2.0)  # -2 % per 0.04 s: progress in every window
    assert not _run(e, np.ones(n, bool)).any()


def test_flat_error_without_limits_is_not_a_stall() -> None:
    n = 100
    assert not _run(np.full(n, 40.0), np.zeros(n, bool)).any()


def test_converged_is_not_a_stall() -> None:
    n = 100
    assert not _run(np.full(n, 0.5), np.ones(n, bool)).any()


def test_progress_clears_the_stall() -> None:
    e = np.concatenate([np.full(50, 40.0), np.linspace(40.0, 10.0, 50)])
    out = _run(e, np.ones(100, bool))
    assert out[:50].any() and not out[-10:].any()


def test_limited_fraction_matters() -> None:
    n = 100
    lim = np.arange(n) % 4 == 0  # a quarter of the steps
    assert not _run(np.full(n, 40.0), lim, limited_fraction=0.5).any()
    assert _run(np.full(n, 40.0), lim, limited_fraction=0.2).any()


def _moving_run(errors: np.ndarray, moving: np.ndarray, noise_px: float = 0.0, **cfg: float):
    det = StallDetector(StallConfig(**cfg), noise_px=noise_px)
    out, reasons = [], []
    for k, (e, m) in enumerate(zip(errors, moving, strict=True)):
        out.append(det.update(k * TS, e, False, bool(m)))
        reasons.append(det.reason)
    return np.array(out), reasons


def test_a_cycle_near_the_goal_while_moving_is_a_no_progress_stall() -> None:
    # the error wanders between 1.6 and 2.8 px (a limit cycle) and the camera keeps moving
    t = np.arange(300) * TS
    e = 2.2 + 0.6 * np.sin(2 * np.pi * t / 0.9)
    out, reasons = _moving_run(e, np.ones_like(e, bool), no_progress_window_s=3.0)
    first = int(np.argmax(out))
    assert out.any() and 6.0 - TS <= first * TS <= 7.0  # after two windows of history
    assert out[first:].mean() > 0.8 and reasons[first] == "no_progress"


def test_a_slow_approach_or_a_camera_at_rest_is_no_no_progress_stall() -> None:
    t = np.arange(400) * TS
    slow = 3.0 * np.exp(-t / 10.0)  # -26 % in 3 s: slow, but progress
    assert not _moving_run(slow, np.ones_like(t, bool))[0].any()
    flat = np.full_like(t, 2.0)
    assert not _moving_run(flat, np.zeros_like(t, bool))[0].any()  # not moving
    assert _moving_run(flat, np.ones_like(t, bool))[0].any()


def test_noise_alone_above_one_pixel_is_no_stall() -> None:
    # 1 px noise per coordinate on a converged run: the measured mean error sits near 1.25 px
    rng = np.random.default_rng(0)
    e = np.abs(rng.normal(0.0, 1.0, (400, 4)) + 1j * rng.normal(0.0, 1.0, (400, 4))).mean(axis=1)
    assert np.median(e) > 1.0
    moving = np.ones(400, bool)
    assert not _moving_run(e, moving, noise_px=1.0)[0].any()
    assert _moving_run(e, moving, noise_px=0.0)[0].any()  # without knowing the noise


@pytest.mark.parametrize(
    "kw",
    [
        {"window_s": 0.0},
        {"min_progress": 1.0},
        {"limited_fraction": 0.0},
        {"no_progress_window_s": -1.0},
        {"moving_fraction": 1.5},
    ],
)
def test_config_is_validated(kw: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="stall"):
        StallConfig(**kw)


FAR_GOAL = """
name = "far_goal"
duration_s = 8.0
[features]
initial_px = [[380, 300], [380, 180], [260, 180], [260, 300]]
desired_px = [[330, 250], [330, 230], [310, 230], [310, 250]]
"""

#: A reachable goal whose tag then slides away from the arm at 0.1 m/s for 9 s (0.9 m).
DRIFTING_AWAY = """
name = "drifting_away"
duration_s = 10.0
[features]
initial_px = [[380, 300], [380, 180], [260, 180], [260, 300]]
desired_px = [[370, 290], [370, 190], [270, 190], [270, 290]]
[target.motion]
kind = "paper_like"
start_s = 1.0
lift_m = 0.0
yaw_deg = 0.0
velocity_m_s = [0.1, 0.0, 0.0]
linear_duration_s = 9.0
"""


def _cli_run(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    """``ibvs-sim run FILE --oracle --json`` on a scenario written to a file."""
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    cmd = [sys.executable, "-m", "ibvs_sim.cli", "run", str(path), "--oracle", "--json"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_a_static_goal_out_of_reach_is_refused_before_the_episode(tmp_path: Path) -> None:
    """A goal 6x farther than the start (about 1.2 m from the tag, beyond a UR3's reach)
    is refused by the reach check, in one line naming the arm (exit 2)."""
    r = _cli_run(tmp_path, FAR_GOAL)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "out of the UR3's reach" in lines[0]


def test_a_target_leaving_the_reach_stalls_at_the_manipulability_floor(tmp_path: Path) -> None:
    """The tag slides out of reach during the run: the arm stretches until the
    controllers' damper holds it near the IK's threshold, the run stalls, and the CLI says
    so."""
    import json

    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.experiment.scenario import loads_scenario

    sc = loads_scenario(DRIFTING_AWAY)
    tr = run_scenario(sc, "fampc", oracle=True)
    assert tr.stalled and tr.stall_limit() == "manipulability"
    # the damper keeps the arm near the edge of the IK's singular zone: a target that
    # keeps pulling takes it at most a little inside
    assert tr.manipulability.min() >= 0.9 * sc.ik.manipulability_threshold
    assert tr.metrics().final_error_px > 2.0  # it could not follow
    r = _cli_run(tmp_path, DRIFTING_AWAY)
    out = json.loads(r.stdout)
    assert out["stalled"] is True and out["stall_limit"] == "manipulability"


def test_limit_names_are_the_robots_joints_then_the_damper() -> None:
    """The trajectory names its limits from its meta (the robot's joints, in the order of
    the joint columns), the damper last; without that meta, by number."""
    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.sim.robots import robot_spec

    tr = run_scenario(load_scenario("test1"), "ibvs", oracle=True, duration_s=0.08)
    spec = robot_spec(tr.meta["robot"])
    assert tr.limit_names() == (*spec.joint_names, "manipulability", "no_progress")
    assert tr.q.shape[1] == spec.n_joints == len(tr.limit_names()) - 2
    del tr.meta["joint_names"]
    assert tr.limit_names()[:2] == ("joint 1", "joint 2") and len(tr.limit_names()) == 8


def test_a_controller_that_ignores_its_latency_is_reported_as_no_progress() -> None:
    """MPC-L with Nc = 3 and the delay compensation off cycles near the goal on test1 (the
    control-horizon bug): nothing limits the arm, so only the no-progress test sees it."""
    import dataclasses

    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.experiment.scenario import load_scenario

    base = load_scenario("test1")
    off = dataclasses.replace(base.controller, Nc=3, delay_compensation=False, qp_solver="osqp")
    tr = run_scenario(base.replace(controller=off), "mpc-l", oracle=True)
    assert tr.stalled and tr.stall_limit() == "no_progress"
    on = dataclasses.replace(off, delay_compensation=True)
    assert not run_scenario(base.replace(controller=on), "mpc-l", oracle=True).stalled

"""Feed-forward of the target's image motion in the controllers and the loop.

Oracles: an independent integration (scipy's ``solve_ivp`` of ``pdot = L(p, Z) u + d``
from :mod:`ibvs_sim.core.model`) of the features under the returned command and a known,
constant target-induced velocity ``d``; the output bounds for the predicted moving
features; the scenario switch and its documented defaults; the simulator's exact
corners for the tracking error.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.control.target_motion_estimator import TargetMotionEstimate
from ibvs_sim.core.camera import PAPER_INTRINSICS as K
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.model import feature_dynamics, state_dynamics
from ibvs_sim.experiment.metrics import mean_pixel_error
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import Scenario, load_scenario, loads_scenario
from ibvs_sim.studies.suite import passes

GOAL = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
Z0 = np.full(4, 0.2078)


class KnownMotion:
    """Stand-in estimator: the measured features and a known target velocity (4, 2) px/s."""

    def __init__(self, d: np.ndarray) -> None:
        self.d = np.asarray(d, dtype=float).reshape(4, 2)

    def reset(self) -> None:
        pass

    def step(self, p, Z, u) -> TargetMotionEstimate:
        p = np.asarray(p, float).reshape(4, 2)
        return TargetMotionEstimate(True, p, self.d, True, 0, np.asarray(Z, float), 1.0)


def _rollout(p, Z, u, d, Ts: float, Np: int, depth: bool = False) -> np.ndarray:
    """Features (Np, 8) under the twist ``u`` held and the target velocity ``d`` (px/s)."""
    dd = np.asarray(d, float).reshape(-1)
    if depth:
        x0 = np.concatenate([np.asarray(p, float).reshape(-1), Z])

        def f(t, x):
            r = state_dynamics(x, u, K)
            r[:8] += dd
            return r
    else:
        x0 = np.asarray(p, float).reshape(-1)

        def f(t, x):
            return feature_dynamics(x.reshape(4, 2), Z, u, K) + dd

    t = Ts * np.arange(1, Np + 1)
    sol = solve_ivp(f, (0.0, t[-1]), x0, t_eval=t, rtol=1e-11, atol=1e-11, method="DOP853")
    return sol.y[:8].T


@pytest.mark.parametrize("name", ["mpc-l", "fampc"])
def test_linear_mpc_predicts_the_target_velocity_over_the_horizon(name: str) -> None:
    cfg = ControllerConfig()
    ctrl = make_controller(name, cfg, K)
    d = np.array([[30.0, -12.0]] * 4)  # the tag slides right and up in the image
    ctrl.feedforward = KnownMotion(d)
    p = GOAL + np.array([4.0, -3.0])
    out = ctrl.step(p, Z0, GOAL)
    roll = _rollout(p, Z0, out.twist, d, cfg.Ts, cfg.Np)
    static = _rollout(p, Z0, out.twist, np.zeros(8), cfg.Ts, cfg.Np)
    drift = cfg.Ts * np.arange(1, cfg.Np + 1)[:, None] * d.reshape(-1)
    # the prediction is the roll-out with the target's motion, not the static one
    assert np.abs(out.predicted - roll).max() < 0.05 * np.abs(drift).max()
    assert np.abs(out.predicted - static - drift).max() < 0.05 * np.abs(drift).max()
    # and the command already follows the target (the camera moves the image with it)
    assert np.abs(out.twist).max() > 0.0


def test_nmpc_predicts_the_target_velocity_over_the_horizon() -> None:
    from ibvs_sim.control import NonlinearMPC

    cfg = ControllerConfig()
    ctrl = NonlinearMPC(cfg, K)
    p = GOAL + np.array([2.0, 1.0])
    Z = np.array([0.20, 0.21, 0.22, 0.21])
    u_prev = np.array([0.01, -0.02, 0.01, 0.05, -0.03, 0.04])
    du = np.array([0.01, 0.0, -0.005, 0.0, 0.01, -0.01])
    d = np.array([20.0, -8.0, 15.0, -6.0, 22.0, -9.0, 18.0, -5.0])
    pred = ctrl.predict(p, Z, u_prev, du, target_velocity=d)
    roll = _rollout(p, Z, u_prev + du, d, cfg.Ts, cfg.Np, depth=True)
    assert np.abs(pred - roll).max() < 1e-3
    # the step uses it: its reported prediction is the roll-out under its command
    ctrl.feedforward = KnownMotion(d)
    out = ctrl.step(p, Z, GOAL)
    assert np.abs(out.predicted - _rollout(p, Z, out.twist, d, cfg.Ts, cfg.Np, True)).max() < 1e-3


def test_output_bounds_hold_for_the_predicted_moving_features() -> None:
    cfg = ControllerConfig()
    d = np.array([[40.0, 0.0]] * 4)  # toward the right bound u_max = 600 px
    p = GOAL + np.array([212.0, 0.0])  # rightmost corner 8 px inside the bound, at the goal
    still = _rollout(p, Z0, np.zeros(6), d, cfg.Ts, cfg.Np)
    assert still[:, 0::2].max() > cfg.u_max_px + 5.0  # left alone, the tag leaves the bounds
    ctrl = make_controller("mpc-l", cfg, K)
    ctrl.feedforward = KnownMotion(d)
    out = ctrl.step(p, Z0, p)
    assert out.status == "ok" and out.slack == 0.0
    roll = _rollout(p, Z0, out.twist, d, cfg.Ts, cfg.Np)
    assert roll[:, 0::2].max() <= cfg.u_max_px + 0.2
    # without the feed-forward the same step sees no reason to move
    blind = make_controller("mpc-l", cfg, K).step(p, Z0, p)
    assert np.abs(blind.twist).max() < 1e-6


def test_classic_law_compensates_the_target_velocity() -> None:
    cfg = ControllerConfig(ibvs_limit_accel=False)
    d = np.array([[10.0, -5.0]] * 4)
    ctrl = make_controller("ibvs", cfg, K)
    ctrl.feedforward = KnownMotion(d)
    out = ctrl.step(GOAL, Z0, GOAL)  # no error: the command cancels the target's motion
    image_rate = feature_dynamics(GOAL, Z0, out.twist, K) + d.reshape(-1)
    assert np.abs(image_rate).max() < 1e-6 * np.abs(d).max()


def _with(sc: Scenario, ff) -> Scenario:
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, feedforward=ff))


def test_the_switch_defaults_to_on_for_a_moving_target_only() -> None:
    moving, static = load_scenario("moving"), load_scenario("test1")
    assert moving.controller.feedforward == "auto" == static.controller.feedforward
    with ServoLoop(moving, "fampc", oracle=True) as loop:
        assert loop.feedforward and loop.controller.feedforward is not None
        assert loop.controller.feedforward.latency_steps == moving.sensor.latency_steps
        assert loop.static_meta()["feedforward"] is True
    with ServoLoop(static, "ibvs", oracle=True) as loop:
        assert not loop.feedforward and loop.controller.feedforward is None
    with ServoLoop(_with(static, True), "nmpc", oracle=True) as loop:
        assert loop.feedforward and loop.controller.feedforward is not None
    with ServoLoop(_with(moving, False), "mpc-h", oracle=True) as loop:
        assert not loop.feedforward and loop.controller.feedforward is None


def test_the_switch_in_a_scenario_file() -> None:
    text = Path(load_scenario("test1").path).read_text(encoding="utf-8")
    for value, want in (("true", True), ("false", False), ('"auto"', "auto")):
        sc = loads_scenario(text.replace("[controller]", f"[controller]\nfeedforward = {value}"))
        assert sc.controller.feedforward == want
    for bad in ('"yes"', "1", "0.5"):
        with pytest.raises(ScenarioError, match=r"controller\.feedforward"):
            loads_scenario(text.replace("[controller]", f"[controller]\nfeedforward = {bad}"))
    with pytest.raises(ConfigError, match="feedforward"):
        ControllerConfig(feedforward="on")
    with pytest.raises(ConfigError, match="feedforward_model"):
        ControllerConfig(feedforward_model="jerk")


def _tail_jitter(sc: Scenario) -> tuple[float, float]:
    """Mean exact error (px) and RMS command change (m/s, rad/s) over the last 2 s."""
    tr = run_scenario(sc, "fampc", oracle=True)
    last = tr.t >= tr.t[-1] - 2.0
    e = mean_pixel_error(tr.features_true[last], tr.desired)
    return float(e.mean()), float(np.sqrt(np.mean(np.diff(tr.twist_cmd[last], axis=0) ** 2)))


def test_a_static_target_gets_no_jitter_from_the_estimator() -> None:
    sc = load_scenario("test2").replace(duration_s=6.0)
    off_err, off_jit = _tail_jitter(sc)
    on_err, on_jit = _tail_jitter(_with(sc, True))
    assert on_err < off_err + 0.02
    assert on_jit < 1.3 * off_jit


def test_moving_tracking_without_the_feedforward_lags() -> None:
    from ibvs_sim.studies.tracking import tracking_metrics, tracking_window_start

    sc = load_scenario("moving").replace(duration_s=9.0)  # 6 s of motion: slide, lift, turn
    off = tracking_metrics(run_scenario(_with(sc, False), "fampc", oracle=True), 3.0)
    on = tracking_metrics(run_scenario(sc, "fampc", oracle=True), tracking_window_start(sc))
    assert off.mean_error_px > 3.0  # the lag of a controller that models a static target
    assert on.mean_error_px < 0.4 * off.mean_error_px and on.p95_error_px < 2.5


def test_cli_compare_feedforward_json() -> None:
    args = ["track", "--oracle", "--duration", "5", "--compare-feedforward", "--json"]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args], capture_output=True, text=True, check=True
    )
    out = json.loads(r.stdout)
    assert out["scenario"] == "moving" and {"with", "without"} <= set(out)
    w, wo = out["with"]["tracking"], out["without"]["tracking"]
    assert w["samples"] == wo["samples"] == 50
    assert w["mean_error_px"] < wo["mean_error_px"]


def test_suite_judges_a_moving_task_on_tracking() -> None:
    base = {
        "converged": False,  # the target still moves at the end
        "visibility_violation_px": 0.0,
        "speed_ratio_linear": 0.5,
        "speed_ratio_angular": 0.5,
        "accel_ratio_linear": 1.0,
        "accel_ratio_angular": 1.0,
    }
    assert not passes(base)
    assert passes({**base, "tracking_mean_px": 1.2, "in_view": True})
    assert not passes({**base, "tracking_mean_px": 2.5, "in_view": True})
    assert not passes({**base, "tracking_mean_px": 1.2, "in_view": False})
    assert not passes({**base, "tracking_mean_px": 1.2, "in_view": True, "accel_ratio_linear": 1.2})


def test_the_loops_estimate_matches_the_simulated_targets_image_motion() -> None:
    from ibvs_sim.core.frames import inv_T, transform_points
    from ibvs_sim.core.tag_geometry import corners_in_tag

    sc = load_scenario("moving").replace(duration_s=9.0)
    est: list[np.ndarray] = []
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        tr = loop.run(None, None, lambda lp, k: est.append(lp.controller.last_feedforward))
        motion = loop.target_motion
    corners = corners_in_tag(sc.target.side_m)

    def pixels(k: int, t_tag: float) -> np.ndarray:
        P = transform_points(inv_T(tr.T_world_cam[k]) @ motion(t_tag), corners)
        return K.project(P)

    # the corner model reproduces the simulator's exact features
    assert np.abs(pixels(100, tr.t[100]) - tr.features_true[100]).max() < 1e-6
    err, true = [], []
    for k in range(len(tr.t)):
        if 4.0 <= tr.t[k] < 8.5:  # after the estimator's start-up in the motion
            h = 1e-5
            d = (pixels(k, tr.t[k] + h) - pixels(k, tr.t[k] - h)) / (2 * h)
            err.append(est[k].velocity - d)
            true.append(d)
    rms_true = np.sqrt(np.mean(np.square(true)))
    assert rms_true > 10.0  # px/s
    assert np.sqrt(np.mean(np.square(err))) < 0.2 * rms_true

"""The target-motion estimator against the true image motion of a moving tag.

Oracle: a tag moved by :mod:`ibvs_sim.experiment.target_motion` in front of a camera that moves with
a constant body twist (``se3_exp``), projected exactly; the true target-induced feature
velocity is the derivative of the projection with respect to the tag's time alone (the
camera held), by central finite differences. The estimator sees noisy, dropped and
delayed frames and the camera's twist, as in the closed loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.control.target_motion_estimator import TargetMotionEstimator
from ibvs_sim.core.camera import PAPER_INTRINSICS as K
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, make_T, se3_exp, transform_points
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.target_motion import TargetMotionConfig, motion_function

TS = 0.04
XI = np.array([0.01, -0.006, 0.004, 0.02, -0.012, 0.03])  # camera body twist, m/s and rad/s
MOTION = TargetMotionConfig(
    kind="paper_like",
    start_s=1.0,
    lift_m=0.02,
    lift_period_s=6.0,
    velocity_m_s=(0.012, 0.006, 0.0),
    linear_duration_s=5.0,
    yaw_deg=10.0,
    yaw_period_s=8.0,
)
# the tag 0.25 m in front of the camera's start pose, facing it
T_TAG0 = make_T(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.25])
TAG = motion_function(MOTION, T_TAG0)
CORNERS = corners_in_tag(0.065)


def _pixels(t_cam: float, t_tag: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact pixels (4, 2) and depths (4,) with the camera at ``t_cam``, the tag at ``t_tag``."""
    T_cam = se3_exp(XI * t_cam)
    P = transform_points(inv_T(T_cam) @ TAG(t_tag), CORNERS)
    return K.project(P), P[:, 2]


def _true_velocity(t: float, h: float = 1e-5) -> np.ndarray:
    """Target-induced feature velocity (4, 2) px/s at ``t``: the camera held."""
    return (_pixels(t, t + h)[0] - _pixels(t, t - h)[0]) / (2 * h)


def _run(
    latency: int,
    drop: float = 0.0,
    noise: float = 0.1,
    steps: int = 250,
    seed: int = 0,
    lost: tuple[int, int] | None = None,
):
    """Feed the estimator as the loop does; returns times, estimates, true features."""
    rng = np.random.default_rng(seed)
    est = TargetMotionEstimator(K, TS, latency)
    frames = []
    out = []
    for k in range(steps):
        p, Z = _pixels(k * TS, k * TS)
        y = p + rng.normal(0.0, noise, p.shape)
        gone = rng.random() < drop or (lost is not None and lost[0] <= k < lost[1])
        frames.append((np.full((4, 2), np.nan), np.full(4, np.nan)) if gone else (y, Z))
        f, z = frames[max(0, k - latency)]
        out.append((k * TS, est.step(f, z, XI), p))
    return out


def _errors(out, t0: float, t1: float) -> tuple[float, float, float]:
    """RMS velocity error, RMS true velocity (px/s) and RMS feature error (px) in [t0, t1)."""
    dv, vv, fe = [], [], []
    for t, e, p in out:
        if t0 <= t < t1 and e.valid:
            d = _true_velocity(t)
            dv.append(e.velocity - d)
            vv.append(d)
            fe.append(e.features - p)
    return (
        float(np.sqrt(np.mean(np.square(dv)))),
        float(np.sqrt(np.mean(np.square(vv)))),
        float(np.sqrt(np.mean(np.square(fe)))),
    )


def test_the_oracle_separates_target_and_camera_motion() -> None:
    # the camera's own image motion is as large as the target's: ignoring it would fail
    p, Z = _pixels(3.0, 3.0)
    from ibvs_sim.core.model import interaction_matrix

    cam = interaction_matrix(p, Z, K) @ XI
    assert np.sqrt(np.mean(cam**2)) > 0.5 * np.sqrt(np.mean(_true_velocity(3.0) ** 2))


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_estimate_follows_the_true_target_velocity(latency: int) -> None:
    out = _run(latency)
    # while the tag slides, lifts and turns (after the filter's start-up), and after the
    # slide stopped (a step of the velocity at 6 s: 1 s to recover)
    for t0, t1, speed, rel in ((2.0, 5.9, 10.0, 0.15), (7.0, 10.0, 3.0, 0.4)):
        err, rms, feat = _errors(out, t0, t1)
        assert rms > speed  # px/s: a real motion
        assert err < rel * rms, (t0, err, rms)
        # the current features, delay compensated, within a fraction of a pixel
        assert feat < 0.15 + 0.05 * latency, (t0, feat)


def test_the_acceleration_model_follows_the_true_velocity_too() -> None:
    est = TargetMotionEstimator(K, TS, 1, model="acceleration")
    rng = np.random.default_rng(1)
    frames, errs, true = [], [], []
    for k in range(150):
        p, Z = _pixels(k * TS, k * TS)
        frames.append((p + rng.normal(0.0, 0.1, p.shape), Z))
        e = est.step(*frames[max(0, k - 1)], XI)
        if 2.0 <= k * TS < 5.9:
            d = _true_velocity(k * TS)
            errs.append(e.velocity - d)
            true.append(d)
    assert np.sqrt(np.mean(np.square(errs))) < 0.2 * np.sqrt(np.mean(np.square(true)))


def test_delay_compensation_beats_the_stale_frame() -> None:
    latency = 3
    out = _run(latency)
    stale, comp = [], []
    for k, (t, e, p) in enumerate(out):
        if 2.0 <= t < 5.9:
            p_old, _ = _pixels(max(0, k - latency) * TS, max(0, k - latency) * TS)
            stale.append(p_old - p)
            comp.append(e.features - p)
    assert np.sqrt(np.mean(np.square(comp))) < 0.2 * np.sqrt(np.mean(np.square(stale)))


def test_dropped_frames_are_bridged_by_prediction() -> None:
    out = _run(1, drop=0.25, seed=3)
    assert all(e.valid for t, e, _ in out if t > 0.2)  # drops of a few frames: no restart
    assert any(not e.measured for t, e, _ in out if t > 0.2)
    err, rms, feat = _errors(out, 2.0, 5.9)
    assert err < 0.3 * rms and feat < 0.35


def test_a_lost_tag_restarts_the_filter() -> None:
    out = _run(1, lost=(100, 120))  # 20 frames (0.8 s) without the tag
    by_k = [e for _, e, _ in out]
    assert by_k[99].valid and np.abs(by_k[99].velocity).max() > 5.0
    # more than max_missing (5) frames missing: invalid, no stale velocity fed forward
    assert not by_k[110].valid and np.all(by_k[110].velocity == 0.0)
    # the first frame after the loss (step 121 with one period of latency) restarts it
    assert by_k[121].valid and np.all(by_k[121].velocity == 0.0)
    # and it converges again within half a second (before the slide stops at 6 s)
    err, rms, _ = _errors(out[121:], 121 * TS + 0.5, 5.9)
    assert err < 0.2 * rms


def test_a_jump_of_the_detection_restarts_the_filter() -> None:
    est = TargetMotionEstimator(K, TS, 0)
    p, Z = _pixels(0.0, 0.0)
    for _ in range(5):
        est.step(p, Z, np.zeros(6))
    e = est.step(p + 30.0, Z, np.zeros(6))  # 30 px: more than the 10 px gate
    assert e.valid and np.allclose(e.features, p + 30.0) and np.all(e.velocity == 0.0)


def test_a_static_target_gets_no_feed_forward_from_noise() -> None:
    rng = np.random.default_rng(7)
    est = TargetMotionEstimator(K, TS, 1)
    p, Z = _pixels(0.0, 0.0)
    zero = 0
    for k in range(300):
        e = est.step(p + rng.normal(0.0, 0.1, p.shape), Z, np.zeros(6))
        if k > 25:
            zero += bool(np.all(e.velocity == 0.0))
    assert zero > 0.9 * (300 - 26)


def test_invalid_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="latency_steps"):
        TargetMotionEstimator(K, TS, -1)
    with pytest.raises(ConfigError, match="noise_px"):
        TargetMotionEstimator(K, TS, noise_px=0.0)
    with pytest.raises(ConfigError, match="model"):
        TargetMotionEstimator(K, TS, model="jerk")

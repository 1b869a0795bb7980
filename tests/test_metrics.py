"""Performance indices against closed forms on synthetic signals."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.experiment.metrics import (
    compute_metrics,
    mean_pixel_error,
    response_time,
    violation_px,
)

DESIRED = np.array([[380, 300], [380, 180], [260, 180], [260, 300]], dtype=float)
UB, VB = (40.0, 600.0), (30.0, 450.0)


def _offset_run(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Features displaced along +u by e(t) from the desired ones: mean error is e."""
    f = np.repeat(DESIRED[None], len(t), axis=0)
    f[:, :, 0] += e[:, None]
    return f


def test_itae_and_mse_of_an_exponential_match_closed_forms() -> None:
    tau, e0 = 1.0, 100.0
    t = np.arange(0.0, 20.0, 0.001)
    e = e0 * np.exp(-t / tau)
    m = compute_metrics(t, _offset_run(t, e), DESIRED, np.zeros((len(t), 6)), UB, VB)
    # integral_0^10 t e0 exp(-t/tau) dt
    T = 10.0
    itae = e0 * tau**2 * (1 - np.exp(-T / tau) * (1 + T / tau))
    assert m.itae == pytest.approx(itae, rel=1e-5)
    # e stays below 5 % of e0 from t = tau ln 20
    assert m.rt_s == pytest.approx(tau * np.log(20.0), abs=2e-3)
    # MSE: only u errors, so mean over 8 coordinates is half the mean of e^2 over the window
    a, b = m.rt_s, m.rt_s + 5.0
    mean_e2 = e0**2 * tau / 2 * (np.exp(-2 * a / tau) - np.exp(-2 * b / tau)) / (b - a)
    assert m.mse == pytest.approx(mean_e2 / 2, rel=1e-2)
    assert m.converged and m.final_error_px < 1e-3


def test_response_time_waits_for_the_last_exit_and_is_nan_if_never_settled() -> None:
    t = np.arange(10) * 1.0
    e = np.array([100, 50, 4, 3, 9, 2, 1, 1, 1, 1.0])
    assert response_time(t, e) == 5.0
    assert np.isnan(response_time(t, np.full(10, 100.0)))


def test_visibility_violation_is_the_largest_excursion() -> None:
    f = DESIRED.copy()
    assert violation_px(f, UB, VB) == 0.0
    f[2] = [35.0, 100.0]  # 5 px left of u_min
    f[3] = [300.0, 452.5]  # 2.5 px below v_max
    assert violation_px(f, UB, VB) == pytest.approx(5.0)


def test_speeds_and_accelerations_of_the_measured_twist() -> None:
    t = np.arange(0, 1, 0.04)
    tw = np.zeros((len(t), 6))
    tw[:, 1] = -0.6 * t  # linear y ramps at 0.6 m/s^2
    tw[:, 5] = 0.2 * np.sin(t)
    f = np.repeat(DESIRED[None], len(t), axis=0)
    m = compute_metrics(t, f, DESIRED, tw, UB, VB)
    assert m.max_linear_speed == pytest.approx(0.6 * t[-1])
    assert m.max_linear_accel == pytest.approx(0.6)
    assert m.max_angular_speed == pytest.approx(0.2 * np.sin(t[-1]))
    assert m.max_angular_accel <= 0.2 + 1e-9


def test_mean_pixel_error_is_the_mean_euclidean_distance() -> None:
    f = DESIRED + np.array([[3, 4], [0, 0], [0, 0], [0, 0]])
    assert mean_pixel_error(f[None], DESIRED)[0] == pytest.approx(5.0 / 4)


def test_command_jitter_is_the_rms_step_change_inside_the_mse_window() -> None:
    t = np.arange(0.0, 12.0, 0.04)
    e = np.where(t < 2.0, 100.0, 0.5)  # settles at t = 2 s: the window is [2, 7] s
    cmd = np.zeros((len(t), 6))
    a, w = 0.003, 0.01
    inside = (t >= 2.0) & (t <= 7.0)
    # a command chattering +-a (linear x, y) and +-w (angular z) about zero near the goal:
    # every step changes it by 2a along x and y (norm 2a sqrt 2) and by 2w about z
    sign = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    cmd[inside, 0] = cmd[inside, 1] = a * sign[inside]
    cmd[inside, 5] = w * sign[inside]
    cmd[t < 2.0, 2] = 0.3 * np.sin(7 * t[t < 2.0])  # the transient does not count
    cmd[t > 7.0, 2] = 0.3 * np.sin(7 * t[t > 7.0])  # nor what comes after the window
    m = compute_metrics(t, _offset_run(t, e), DESIRED, np.zeros((len(t), 6)), UB, VB, twist_cmd=cmd)
    assert m.rt_s == pytest.approx(2.0, abs=1e-9)
    assert m.jitter_linear == pytest.approx(2 * a * np.sqrt(2), rel=1e-9)
    assert m.jitter_angular == pytest.approx(2 * w, rel=1e-9)
    # a steady command has no jitter; a run that never settles has none defined
    steady = np.tile([0.01, 0, 0, 0, 0, 0.02], (len(t), 1))
    m0 = compute_metrics(
        t, _offset_run(t, e), DESIRED, steady * 0 + steady, UB, VB, twist_cmd=steady
    )
    assert m0.jitter_linear == 0.0 and m0.jitter_angular == 0.0
    never = compute_metrics(
        t, _offset_run(t, np.full(len(t), 50.0)), DESIRED, steady, UB, VB, twist_cmd=steady
    )
    assert np.isnan(never.jitter_linear) and np.isnan(never.jitter_angular)

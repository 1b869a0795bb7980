"""Performance indices of a servo run, one definition for every controller.

All indices are computed on the control-rate samples of a trajectory:

* **error signal** ``e(t)``: mean over the four points of the Euclidean pixel error
  ``||p_i(t) - p_i*||`` (px).
* **RT** (response time, s): the first sample time after which ``e`` stays at or below
  ``max(rt_fraction * e(0), rt_floor_px)`` (default 5 % of the initial error, at least
  1 px) until the end of the run; ``nan`` if it never settles.
* **ITAE** (px s^2): ``integral of t * e(t) dt`` over the first ``itae_window_s`` (10 s),
  trapezoidal rule.
* **MSE** (px^2): mean of the squared per-coordinate errors ``(s - s*)^2`` over the
  samples in ``[RT, RT + mse_window_s]`` (5 s); ``nan`` without an RT.
* **settling time** (s): the first time after which ``e`` stays below
  ``converged_px`` (1 px) until the end; ``nan`` if it never does. It separates the
  controllers' final approach when RT is set by the velocity bounds.
* **final error** (px): mean of ``e`` over the last ``final_window_s`` (0.5 s).
* **visibility violation** (px): the largest distance by which any feature went beyond
  the output bounds (0 when every feature stayed inside).
* **command jitter** (m/s, rad/s): the root mean square, over the MSE window, of the
  change of the commanded twist from one period to the next (the Euclidean norm of its
  linear and of its angular part); ``nan`` without an RT or a command. It measures the
  energy a controller spends near the goal on noise and model error.
* **largest speed / acceleration**: the largest absolute component of the measured
  camera twist (linear m/s, angular rad/s; the bounds are per component) and of its
  finite-difference rate (m/s^2, rad/s^2).

A run that ends before a window does (ITAE's 10 s, MSE's 5 s after RT) gives an index
over the shorter span: :func:`cut_windows` names those indices.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class MetricSettings:
    """Windows and thresholds of the indices (see the module docstring)."""

    rt_fraction: float = 0.05
    rt_floor_px: float = 1.0
    itae_window_s: float = 10.0
    mse_window_s: float = 5.0
    final_window_s: float = 0.5
    converged_px: float = 1.0


@dataclass(frozen=True)
class RunMetrics:
    """Indices of one run (units in the module docstring)."""

    converged: bool
    rt_s: float
    itae: float
    mse: float
    final_error_px: float
    visibility_violation_px: float
    settle_s: float
    max_linear_speed: float
    max_angular_speed: float
    max_linear_accel: float
    max_angular_accel: float
    jitter_linear: float = float("nan")
    jitter_angular: float = float("nan")

    def as_dict(self) -> dict[str, float | bool]:
        """Plain dict (JSON-ready: ``nan`` becomes ``None``)."""
        out: dict[str, float | bool] = {}
        for k, v in asdict(self).items():
            out[k] = None if isinstance(v, float) and not np.isfinite(v) else v
        return out


def _absmax(a: NDArray[np.float64]) -> float:
    return float(np.nanmax(np.abs(a))) if a.size and np.any(np.isfinite(a)) else 0.0


def mean_pixel_error(features: ArrayLike, desired: ArrayLike) -> NDArray[np.float64]:
    """Mean Euclidean pixel error (K,) of features (K, 4, 2) to the desired (4, 2)."""
    f = np.asarray(features, dtype=float)
    d = f - np.asarray(desired, dtype=float)[None]
    # np.linalg.norm(d, axis=-1) of pairs (the same sum of squares, written out)
    du, dv = d[..., 0], d[..., 1]
    return np.sqrt(du * du + dv * dv).mean(axis=-1)


def response_time(t: ArrayLike, e: ArrayLike, settings: MetricSettings = MetricSettings()) -> float:
    """First time after which ``e`` stays within the RT threshold (s), or nan."""
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if e.size == 0 or not np.isfinite(e[0]):
        return float("nan")
    thr = max(settings.rt_fraction * e[0], settings.rt_floor_px)
    outside = ~(e <= thr)  # nan counts as outside
    if outside[-1]:
        return float("nan")
    idx = np.flatnonzero(outside)
    k = 0 if idx.size == 0 else idx[-1] + 1
    return float(t[k] - t[0])


def violation_px(
    features: ArrayLike, u_bounds: tuple[float, float], v_bounds: tuple[float, float]
) -> float:
    """Largest excursion (px) of any feature (..., 2) beyond the output bounds; 0 if none."""
    f = np.asarray(features, dtype=float).reshape(-1, 2)
    f = f[np.all(np.isfinite(f), axis=1)]
    if f.size == 0:
        return 0.0
    exc = np.concatenate(
        [u_bounds[0] - f[:, 0], f[:, 0] - u_bounds[1], v_bounds[0] - f[:, 1], f[:, 1] - v_bounds[1]]
    )
    return float(max(0.0, exc.max()))


def _settling_time(t: NDArray[np.float64], e: NDArray[np.float64], thr: float) -> float:
    outside = ~(e < thr)
    if outside[-1]:
        return float("nan")
    idx = np.flatnonzero(outside)
    return float(t[0 if idx.size == 0 else idx[-1] + 1])


def compute_metrics(
    t: ArrayLike,
    features: ArrayLike,
    desired: ArrayLike,
    twist_measured: ArrayLike,
    u_bounds: tuple[float, float],
    v_bounds: tuple[float, float],
    settings: MetricSettings = MetricSettings(),
    twist_cmd: ArrayLike | None = None,
) -> RunMetrics:
    """Indices of a run.

    Args:
        t: Sample times (K,), s, at the control rate.
        features: Features seen at each sample (K, 4, 2), px (nan where lost).
        desired: Desired features (4, 2), px.
        twist_measured: Camera twist achieved over each period (K, 6), OpenCV frame.
        u_bounds: Output bounds on u (px).
        v_bounds: Output bounds on v (px).
        settings: Windows and thresholds.
        twist_cmd: Commanded camera twist of each period (K, 6), OpenCV frame; None: no
            jitter indices.
    """
    t = np.asarray(t, dtype=float)
    f = np.asarray(features, dtype=float)
    d = np.asarray(desired, dtype=float)
    tw = np.asarray(twist_measured, dtype=float)
    e = mean_pixel_error(f, d)
    t0 = t - t[0]
    rt = response_time(t0, e, settings)

    win = (t0 <= settings.itae_window_s) & np.isfinite(e)
    itae = float(np.trapezoid(t0[win] * e[win], t0[win])) if win.sum() > 1 else float("nan")

    jitter = (float("nan"), float("nan"))
    if np.isfinite(rt):
        sel = (t0 >= rt) & (t0 <= rt + settings.mse_window_s)
        sq = (f[sel] - d[None]) ** 2
        mse = float(np.nanmean(sq)) if sq.size else float("nan")
        if twist_cmd is not None:
            jitter = command_jitter(np.asarray(twist_cmd, dtype=float), sel)
    else:
        mse = float("nan")

    last = t0 >= t0[-1] - settings.final_window_s
    final = float(np.nanmean(e[last])) if np.any(np.isfinite(e[last])) else float("nan")

    dt = np.diff(t)
    acc = np.diff(tw, axis=0) / dt[:, None] if len(t) > 1 else np.zeros((0, 6))
    return RunMetrics(
        converged=bool(np.isfinite(final) and final < settings.converged_px),
        rt_s=rt,
        itae=itae,
        mse=mse,
        final_error_px=final,
        visibility_violation_px=violation_px(f, u_bounds, v_bounds),
        settle_s=_settling_time(t0, e, settings.converged_px),
        max_linear_speed=_absmax(tw[:, :3]),
        max_angular_speed=_absmax(tw[:, 3:]),
        max_linear_accel=_absmax(acc[:, :3]),
        max_angular_accel=_absmax(acc[:, 3:]),
        jitter_linear=jitter[0],
        jitter_angular=jitter[1],
    )


def command_jitter(
    twist_cmd: NDArray[np.float64], window: NDArray[np.bool_]
) -> tuple[float, float]:
    """RMS change of the commanded twist between consecutive periods inside ``window``.

    Args:
        twist_cmd: Commanded twist of each period (K, 6): m/s then rad/s.
        window: Which samples (K,) count; a change counts when both of its periods do.

    Returns:
        ``(linear m/s, angular rad/s)``; nan when fewer than two samples count.
    """
    both = window[1:] & window[:-1]
    du = np.diff(twist_cmd, axis=0)[both]
    du = du[np.all(np.isfinite(du), axis=1)]
    if not len(du):
        return float("nan"), float("nan")
    lin = float(np.sqrt(np.mean(np.sum(du[:, :3] ** 2, axis=1))))
    ang = float(np.sqrt(np.mean(np.sum(du[:, 3:] ** 2, axis=1))))
    return lin, ang


def cut_windows(
    sim_time_s: float, rt_s: float, settings: MetricSettings = MetricSettings()
) -> dict[str, float]:
    """The indices whose window ends after the run does, with the time the window ends.

    Args:
        sim_time_s: Simulated length of the run (s): the number of steps times Ts.
        rt_s: The run's RT (s), nan when it did not settle (MSE is then undefined, not cut).
        settings: Windows and thresholds.

    Returns:
        ``{"itae": end_s, "mse": end_s}`` (s from the start), only the cut ones, in that
        order; empty when the run covers every window.
    """
    out: dict[str, float] = {}
    tol = 1e-9
    if sim_time_s + tol < settings.itae_window_s:
        out["itae"] = settings.itae_window_s
    if math.isfinite(rt_s) and sim_time_s + tol < rt_s + settings.mse_window_s:
        out["mse"] = rt_s + settings.mse_window_s
    return out

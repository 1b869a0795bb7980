"""Exposure and rolling shutter: which instants of the scene each image row integrates.

A frame that starts at ``t0`` exposes row r (top row 0 of H) during
``[t0 + r/H * readout_s, t0 + r/H * readout_s + exposure_s]``: a rolling shutter starts the
rows one after the other, the exposure integrates the scene over each row's window (motion
blur). The scene is rendered at ``n`` instants spread evenly over the whole frame
``[t0, t0 + readout_s + exposure_s]`` (:func:`subframe_times`) and read as the linear
interpolation between them in time; a row's value is that interpolant's average over its
window (its value at the window's start for a zero exposure), so each row is a weighted sum
of the renders (:func:`row_weights`). The frame's time (``frame_time_s``) is the middle of
the middle row's exposure: ``t0 + readout_s / 2 + exposure_s / 2``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def frame_span_s(exposure_s: float, readout_s: float) -> float:
    """Seconds from the first row's exposure start to the last row's exposure end."""
    return float(readout_s + exposure_s)


def frame_time_s(t0: float, exposure_s: float, readout_s: float) -> float:
    """The frame's time (s): the middle of the middle row's exposure."""
    return float(t0 + 0.5 * readout_s + 0.5 * exposure_s)


def row_starts_s(height: int, t0: float, readout_s: float) -> NDArray[np.float64]:
    """Start of each row's exposure (H,), s."""
    return t0 + np.arange(height) / height * readout_s


def subframe_times(t0: float, exposure_s: float, readout_s: float, n: int) -> NDArray[np.float64]:
    """The ``n`` instants (s) the scene is rendered at: evenly over the frame's span (its
    middle for ``n = 1`` or a frame that spans no time)."""
    span = frame_span_s(exposure_s, readout_s)
    if n == 1 or span <= 0.0:
        return np.array([t0 + 0.5 * span])
    return t0 + np.linspace(0.0, span, n)


def _hat_integral(times: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Integral from ``times[0]`` to each ``t`` (R,) of each hat function (R, n) of the
    piecewise-linear interpolation through ``times`` (n,), t clipped to the knots."""
    n = times.size
    t = np.clip(t, times[0], times[-1])[:, None]
    out = np.zeros((t.shape[0], n))
    for i in range(n):
        if i > 0:  # rising half on [times[i-1], times[i]]
            a, b = times[i - 1], times[i]
            s = np.clip((t[:, 0] - a) / (b - a), 0.0, 1.0)
            out[:, i] += 0.5 * (b - a) * s * s
        if i < n - 1:  # falling half on [times[i], times[i+1]]
            a, b = times[i], times[i + 1]
            s = np.clip((t[:, 0] - a) / (b - a), 0.0, 1.0)
            out[:, i] += (b - a) * (s - 0.5 * s * s)
    return out


def _hat_value(times: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each hat function (R, n) of the interpolation through ``times`` at each ``t`` (R,)."""
    n = times.size
    eye = np.eye(n)
    return np.stack([np.interp(t, times, eye[i]) for i in range(n)], axis=1)


def row_weights(
    height: int, exposure_s: float, readout_s: float, times: NDArray[np.float64], t0: float
) -> NDArray[np.float64]:
    """Weights (H, n) of the renders at ``times`` (n,) in each row; each row sums to 1.

    Row r is the average over its exposure window of the renders' linear interpolation in
    time (the interpolation at its start for a zero exposure).
    """
    return weights_at_rows(np.arange(height), height, exposure_s, readout_s, times, t0)


def weights_at_rows(
    rows: NDArray[np.floating],
    height: int,
    exposure_s: float,
    readout_s: float,
    times: NDArray[np.float64],
    t0: float,
) -> NDArray[np.float64]:
    """Weights (R, n) of the renders at ``times`` (n,) at image rows ``rows`` (R,), any
    real number (a row's window starts ``rows / height * readout_s`` after ``t0``): as
    :func:`row_weights`, for points between rows too. Each row of weights sums to 1."""
    times = np.asarray(times, dtype=np.float64)
    rows = np.asarray(rows, dtype=np.float64).reshape(-1)
    if times.size == 1:
        return np.ones((rows.size, 1))
    start = t0 + rows / height * readout_s
    if exposure_s > 0.0:
        w = (_hat_integral(times, start + exposure_s) - _hat_integral(times, start)) / exposure_s
    else:
        w = _hat_value(times, start)
    return w / w.sum(axis=1, keepdims=True)


def depth_subframe(
    height: int, exposure_s: float, readout_s: float, times: NDArray[np.float64], t0: float
) -> NDArray[np.int64]:
    """Index (H,) of the render nearest each row's exposure middle (its depth row)."""
    mid = row_starts_s(height, t0, readout_s) + 0.5 * exposure_s
    return np.abs(mid[:, None] - np.asarray(times)[None, :]).argmin(axis=1)


def row_spans(mask: NDArray[np.bool_]) -> list[tuple[int, int] | None]:
    """For each column of ``mask`` (H, n), the rows ``(first, last + 1)`` where it is true
    (None where it is nowhere true): the rows a render contributes to."""
    out: list[tuple[int, int] | None] = []
    for k in range(mask.shape[1]):
        rows = np.flatnonzero(mask[:, k])
        out.append(None if rows.size == 0 else (int(rows[0]), int(rows[-1]) + 1))
    return out


def integrate_rows(frames: list[NDArray], weights: NDArray[np.float64]) -> NDArray[np.float32]:
    """The rows of ``frames`` (n of (H, W) or (H, W, C)) mixed with ``weights`` (H, n):
    float32, in the frames' units."""
    first = frames[0]
    extra = (slice(None),) + (None,) * (first.ndim - 1)
    out = np.zeros(first.shape, dtype=np.float32)
    for i, f in enumerate(frames):
        wi = weights[:, i].astype(np.float32)
        if np.any(wi):
            out += wi[extra] * f
    return out


def pick_rows(frames: list[NDArray], index: NDArray[np.int64]) -> NDArray:
    """Row r of ``frames[index[r]]`` for each row r (the depth of a rolling shutter)."""
    stack = np.stack(frames)
    return stack[index, np.arange(index.size)]


__all__ = [
    "depth_subframe",
    "frame_span_s",
    "frame_time_s",
    "integrate_rows",
    "pick_rows",
    "row_spans",
    "row_starts_s",
    "row_weights",
    "subframe_times",
    "weights_at_rows",
]

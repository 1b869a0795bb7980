"""Sub-pixel corners of a dark quadrilateral on a light background, from its straight edges.

A corner is where two edges meet, so it is located better by fitting lines to many
points along each edge and intersecting them than by looking at the corner itself
(OpenCV's ``cornerSubPix`` is biased by about 0.2 px inward on a dark square's outer
corner). Edge points come from intensity profiles taken along image rows (edges closer
to vertical) or columns (edges closer to horizontal), so no interpolation is needed:
with a pixel value proportional to the white area it covers, the sum of the normalized
values from the outer end of a profile is the distance from that end to the edge.
Perspective maps straight edges to straight lines, so the intersection is exact for an
undistorted pinhole image.

Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.tag_geometry import MARKER_CELLS
from ibvs_sim.vision.robust import NEXT, PREV


@dataclass(frozen=True)
class EdgeFit:
    """Result of :func:`refine_corners_by_edges`; side k joins corner k to corner k+1.

    Attributes:
        corners: Refined corners (4, 2), px, in the input order; a corner whose two
            edges could not both be fitted keeps its input value.
        side_ok: Whether each side (4,) had enough inlier edge points and contrast.
        n_expected: Number of profiles each side (4,) should have had inside the image.
        n_inliers: Edge points (4,) kept by the robust line fit.
        rms_px: RMS distance (4,) of the inliers from their line (px); NaN if not fitted.
    """

    corners: NDArray[np.float64]
    side_ok: NDArray[np.bool_]
    n_expected: NDArray[np.int64]
    n_inliers: NDArray[np.int64]
    rms_px: NDArray[np.float64]


def _masked_median(a: NDArray, mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per-row median (upper for even counts) of ``a`` (S, L) over ``mask``; 0 if empty."""
    vals = np.sort(np.where(mask, a, np.inf), axis=1)
    count = mask.sum(axis=1)
    med = vals[np.arange(a.shape[0]), np.minimum(count // 2, a.shape[1] - 1)]
    return np.where(count > 0, med, 0.0)


def _fit_lines(
    s: NDArray, pos: NDArray, usable: NDArray[np.bool_], iterations: int
) -> tuple[NDArray, NDArray, NDArray[np.bool_], NDArray]:
    """Robust fits ``pos = a*s + b`` of each row (S, L) over its ``usable`` points.

    Each row is refitted after dropping points further than the larger of 0.25 px and
    4.5 median absolute residuals, until its inliers stop changing, would drop below half
    of them (or two), or ``iterations`` fits were made. The least-squares sums of all
    rows come from one contraction of the moments ``[1, s, pos, s^2, s*pos]`` (``s``
    centred per row).

    Returns:
        Slopes ``a`` (S,), intercepts ``b`` (S,), inlier masks (S, L), inlier RMS (S,) px.
    """
    n_rows = s.shape[0]
    n_use = usable.sum(axis=1)
    s_ref = np.where(usable, s, 0.0).sum(axis=1) / np.maximum(n_use, 1)
    sc = np.where(usable, s - s_ref[:, None], 0.0)
    moments = np.stack([np.ones_like(sc), sc, pos, sc * sc, sc * pos], axis=-1)  # (S, L, 5)
    keep = usable.copy()
    active = n_use > 0
    a = np.zeros(n_rows)
    b = np.zeros(n_rows)
    r = np.zeros_like(pos)
    for _ in range(iterations):
        if not active.any():
            break
        n, s1, p1, s2, sp = np.einsum("kl,klm->mk", keep.astype(np.float64), moments)
        var = n * s2 - s1 * s1
        a_new = (n * sp - s1 * p1) / np.where(var > 0, var, np.inf)
        b_new = (p1 - a_new * s1) / np.maximum(n, 1.0)
        a = np.where(active, a_new, a)
        b = np.where(active, b_new, b)
        r = np.where(active[:, None], pos - (a[:, None] * sc + b[:, None]), r)
        ar = np.abs(r)
        thresh = np.maximum(0.25, 4.5 * _masked_median(ar, keep))
        new_keep = usable & (ar <= thresh[:, None])
        stop = (new_keep.sum(axis=1) < np.maximum(2, keep.sum(axis=1) // 2)) | np.all(
            new_keep == keep, axis=1
        )
        update = active & ~stop
        keep = np.where(update[:, None], new_keep, keep)
        active = update
    n_in = keep.sum(axis=1)
    rms = np.sqrt(np.where(keep, r * r, 0.0).sum(axis=1) / np.maximum(n_in, 1))
    return a, b - a * s_ref, keep, np.where(n_in > 0, rms, np.nan)


def refine_corners_by_edges(
    gray: NDArray,
    corners: NDArray[np.float64],
    *,
    max_half_width: int = 4,
    end_fraction: float = 0.1,
    min_points: int = 4,
    min_contrast: float = 20.0,
    iterations: int = 3,
) -> EdgeFit:
    """Refine the corners of a dark convex quadrilateral by intersecting fitted edge lines.

    The four sides are processed together as the rows of padded arrays.

    Args:
        gray: Grayscale image (H, W), any real dtype.
        corners: Approximate corners (4, 2) in px, in cyclic order (either direction),
            accurate to about a pixel.
        max_half_width: Largest half-length of a profile (px); the actual one is half a
            border cell, at least 2, so profiles stay within the marker's black border
            and its white margin.
        end_fraction: Fraction of each side left out at either end (near the corners
            profiles would cross the neighbouring edge).
        min_points: Fewest edge points a side needs to be fitted.
        min_contrast: Smallest white-minus-black level (gray levels) of a usable side.
        iterations: Robust line-fit iterations (refit after dropping outliers).

    Returns:
        The refined corners and per-side fit statistics.
    """
    g = np.asarray(gray)  # only the profiles are converted to float
    h, w = g.shape
    c = np.asarray(corners, dtype=float).reshape(4, 2)
    d = c[NEXT] - c
    lengths = np.sqrt((d * d).sum(axis=1))
    half = min(max_half_width, max(2, math.floor(0.5 * float(lengths.min()) / MARKER_CELLS)))
    offsets = np.arange(-half, half + 1)
    # Scan rows (ax = 1, positions along u) for steep edges, columns (ax = 0) otherwise.
    rows = np.abs(d[:, 0]) <= np.abs(d[:, 1])
    ax = rows.astype(np.int64)
    k4 = np.arange(4)
    a_ax, a_oth = c[k4, ax], c[k4, 1 - ax]
    d_ax, d_oth = d[k4, ax], d[k4, 1 - ax]
    b_ax = a_ax + d_ax
    lo, hi = np.minimum(a_ax, b_ax), np.maximum(a_ax, b_ax)
    trim = np.maximum(end_fraction * (hi - lo), half + 1.0)
    s0, s1 = np.ceil(lo + trim), np.floor(hi - trim)
    n_s = int(max(0.0, float((s1 - s0).max()) + 1.0))
    limit_s = np.where(rows, h, w)
    limit_p = np.where(rows, w, h)
    s = s0[:, None] + np.arange(max(n_s, 1))[None, :]
    valid = (s <= s1[:, None]) & (s >= 0) & (s < limit_s[:, None]) & (n_s > 0)
    d_ax_safe = np.where(d_ax != 0, d_ax, np.inf)  # a degenerate side has no positions
    p0 = a_oth[:, None] + (s - a_ax[:, None]) / d_ax_safe[:, None] * d_oth[:, None]
    valid &= np.isfinite(p0)
    base = np.round(np.where(valid, p0, 0.0)).astype(np.int64)
    n_expected = valid.sum(axis=1).astype(np.int64)
    inside = valid & (base - half >= 0) & (base + half < limit_p[:, None])
    # Outward normal (-d[1], d[0]) or its opposite; its sign along the scan axis. Each
    # profile runs from its outer (white) end to its inner (black) end.
    mid = 0.5 * (c + c[NEXT]) - c.mean(axis=0)
    flip = -d[:, 1] * mid[:, 0] + d[:, 0] * mid[:, 1] < 0
    normal_other = np.where(rows, -d[:, 1], d[:, 0]) * np.where(flip, -1.0, 1.0)
    outer_high = normal_other > 0
    step = np.where(outer_high, -1, 1)
    # Flat pixel index of each profile sample: row s, column base + t (scanning rows) or
    # row base + t, column s (scanning columns).
    along, across = np.where(rows, w, 1), np.where(rows, 1, w)
    start = along[:, None] * s.astype(np.int64) + across[:, None] * base  # (4, L)
    flat = start[:, :, None] + (across * step)[:, None, None] * offsets[None, None, :]
    prof = g.ravel().take(flat, mode="clip").astype(np.float64)  # (4, L, W)
    enough = inside.sum(axis=1) >= min_points
    ends = _masked_median(np.vstack([prof[:, :, 0], prof[:, :, -1]]), np.vstack([inside, inside]))
    white, black = ends[:4], ends[4:]
    contrast = white - black
    enough &= contrast >= min_contrast
    clean = (
        inside
        & enough[:, None]
        & (np.abs(prof[:, :, 0] - white[:, None]) <= 0.25 * contrast[:, None])
        & (np.abs(prof[:, :, -1] - black[:, None]) <= 0.25 * contrast[:, None])
    )
    enough &= clean.sum(axis=1) >= min_points
    clean &= enough[:, None]
    c_safe = np.where(enough, contrast, 1.0)
    white_len = (prof @ np.ones(offsets.size) - offsets.size * black[:, None]) / c_safe[:, None]
    pos = base - step[:, None] * (half + 0.5 - white_len)
    pos = np.where(clean, pos, 0.0)
    slope, icpt, keep, rms = _fit_lines(s, pos, clean, iterations)
    n_inliers = keep.sum(axis=1).astype(np.int64)
    side_ok = enough & (n_inliers >= min_points)
    rms = np.where(enough, rms, np.nan)
    # Homogeneous lines through (u, v): pos - slope*s - icpt = 0.
    la = np.where(rows, 1.0, -slope)
    lb = np.where(rows, -slope, 1.0)
    lc = -icpt
    refined = c.copy()
    a1, b1, c1 = la[PREV], lb[PREV], lc[PREV]
    den = a1 * lb - la * b1  # the intersection is the cross product of the lines
    both = side_ok[PREV] & side_ok & (np.abs(den) > 1e-12)
    den = np.where(both, den, 1.0)
    refined[both, 0] = ((b1 * lc - lb * c1) / den)[both]
    refined[both, 1] = ((la * c1 - a1 * lc) / den)[both]
    return EdgeFit(refined, side_ok, n_expected, n_inliers, rms)

"""Sub-pixel corners of a dark quadrilateral on a light background, from its straight edges.

A corner is where two edges meet, so it is located better by fitting lines to many
points along each edge and intersecting them than by looking at the corner itself
(OpenCV's ``cornerSubPix`` is biased by about 0.2 px inward on a dark square's outer
corner). Edge points come from intensity profiles taken along image rows (edges closer
to vertical) or columns (edges closer to horizontal), so no interpolation is needed:
with a pixel value proportional to the white area it covers, the sum of the normalized
values from the outer end of a profile is the distance from that end to the edge.
Perspective maps straight edges to straight lines, so the intersection is exact for an
undistorted pinhole image. Through a lens the edges curve: given the lens's ``undistort``
map, the edge points found in the distorted image are mapped to ideal pinhole pixels first
and the lines fitted and intersected there, so the corners come out as ideal pixels.

Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.tag_geometry import MARKER_CELLS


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
    """Per-row median (upper for even counts) over axis 1 of ``a`` (S, L) or (S, L, M)
    where ``mask`` (S, L) is set: (S,) or (S, M); 0 where the mask is empty."""
    extra = (slice(None), slice(None)) + (None,) * (a.ndim - 2)
    vals = np.sort(np.where(mask[extra], a, np.inf), axis=1)
    count = mask.sum(axis=1)
    med = vals[np.arange(a.shape[0]), np.minimum(count // 2, a.shape[1] - 1)]
    return np.where(count[extra[1:]] > 0, med, 0.0)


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
    n_use = usable.sum(axis=1)
    s_ref = np.where(usable, s, 0).sum(axis=1) / np.maximum(n_use, 1)
    sc = np.where(usable, s - s_ref[:, None], 0.0)
    moments = np.empty((5, *sc.shape))
    moments[0] = 1.0
    moments[1] = sc
    moments[2] = pos
    np.multiply(sc, sc, out=moments[3])
    np.multiply(sc, pos, out=moments[4])
    keep = usable
    active = n_use > 0
    a = b = np.zeros(s.shape[0])
    r = np.zeros_like(pos)
    for _ in range(iterations):
        if not active.any():
            break
        n, s1, p1, s2, sp = np.einsum("kl,mkl->mk", keep.astype(np.float64), moments)
        var = n * s2 - s1 * s1
        a_new = (n * sp - s1 * p1) / np.where(var > 0, var, np.inf)
        b_new = (p1 - a_new * s1) / np.maximum(n, 1.0)
        if active.all():  # the usual case: every row is refitted
            a, b = a_new, b_new
            r = pos - (a[:, None] * sc + b[:, None])
        else:
            a = np.where(active, a_new, a)
            b = np.where(active, b_new, b)
            r = np.where(active[:, None], pos - (a[:, None] * sc + b[:, None]), r)
        ar = np.abs(r)
        thresh = np.maximum(0.25, 4.5 * _masked_median(ar, keep))
        new_keep = usable & (ar <= thresh[:, None])
        stop = (new_keep.sum(axis=1) < np.maximum(2, keep.sum(axis=1) // 2)) | np.all(
            new_keep == keep, axis=1
        )
        active = active & ~stop
        keep = np.where(active[:, None], new_keep, keep)
    n_in = keep.sum(axis=1)
    rms = np.sqrt(np.where(keep, r * r, 0.0).sum(axis=1) / np.maximum(n_in, 1))
    return a, b - a * s_ref, keep, np.where(n_in > 0, rms, np.nan)


@dataclass(frozen=True)
class _Sides:
    """Scan geometry of the four sides (4,) of a quad, see :func:`_side_geometry`."""

    rows: NDArray[np.bool_]
    s0: NDArray[np.int64]
    s1: NDArray[np.int64]
    a_ax: NDArray[np.float64]
    a_oth: NDArray[np.float64]
    d_ax: NDArray[np.float64]
    d_oth: NDArray[np.float64]
    limit_p: NDArray[np.int64]
    step: NDArray[np.int64]
    along: NDArray[np.int64]
    across: NDArray[np.int64]


def _side_geometry(c: list[list[float]], half: int, end_fraction: float, h: int, w: int) -> _Sides:
    """Where each side of the quad ``c`` (4 corners ``[u, v]`` px) is scanned.

    A side closer to vertical is scanned along image rows (scan coordinate ``s`` = v,
    positions along u), one closer to horizontal along columns. Its first and last scan
    line leave ``end_fraction`` of the side (at least ``half + 1`` px) out at either end;
    ``step`` (+-1) points a profile from the outer (white) side to the inner one; a
    profile sample's flat index is ``along * s + across * position``. Computed with
    Python floats: four sides need no array operations.
    """
    cen_u = (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4.0
    cen_v = (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4.0
    cols: list[tuple] = []
    for k in range(4):
        (au, av), (bu, bv) = c[k], c[(k + 1) % 4]
        du, dv = bu - au, bv - av
        rows = abs(du) <= abs(dv)
        a_ax, a_oth, d_ax, d_oth = (av, au, dv, du) if rows else (au, av, du, dv)
        b_ax = a_ax + d_ax
        lo, hi = min(a_ax, b_ax), max(a_ax, b_ax)
        trim = max(end_fraction * (hi - lo), half + 1.0)
        s0, s1 = lo + trim, hi - trim
        limit_s = h if rows else w
        s0 = max(0, math.ceil(s0)) if math.isfinite(s0) else 0  # scan lines in the image
        s1 = min(limit_s - 1, math.floor(s1)) if math.isfinite(s1) else -1
        # Outward normal (-dv, du) or its opposite, from the side's midpoint.
        mid_u, mid_v = 0.5 * (au + bu) - cen_u, 0.5 * (av + bv) - cen_v
        flip = -dv * mid_u + du * mid_v < 0
        normal_other = (-dv if rows else du) * (-1.0 if flip else 1.0)
        cols.append(
            (
                rows,
                s0,
                s1,
                a_ax,
                a_oth,
                d_ax if d_ax != 0 else math.inf,  # a degenerate side has no positions
                d_oth,
                w if rows else h,
                -1 if normal_other > 0 else 1,
                w if rows else 1,
                1 if rows else w,
            )
        )
    t = list(zip(*cols, strict=True))
    ints = np.array(t[1:3] + t[7:], dtype=np.int64)
    floats = np.array(t[3:7], dtype=np.float64)
    return _Sides(
        np.array(t[0], dtype=bool),
        ints[0],
        ints[1],
        floats[0],
        floats[1],
        floats[2],
        floats[3],
        ints[2],
        ints[3],
        ints[4],
        ints[5],
    )


def _intersect(
    c: list[list[float]],
    rows: list[bool],
    slope: list[float],
    icpt: list[float],
    side_ok: list[bool],
) -> NDArray[np.float64]:
    """Corners where consecutive fitted lines meet; the input corner where one is missing.

    Side k's line is ``pos = slope*s + icpt`` (``pos`` = u for a row-scanned side, else
    v), i.e. the homogeneous line ``(la, lb, lc)`` in ``(u, v, 1)``; corner k is the
    cross product of the lines of sides k-1 and k.
    """
    lines = [
        (1.0, -slope[k], -icpt[k]) if rows[k] else (-slope[k], 1.0, -icpt[k]) for k in range(4)
    ]
    out = [list(p) for p in c]
    for k in range(4):
        p = (k - 1) % 4
        (a1, b1, c1), (la, lb, lc) = lines[p], lines[k]
        den = a1 * lb - la * b1
        if side_ok[p] and side_ok[k] and abs(den) > 1e-12:
            out[k] = [(b1 * lc - lb * c1) / den, (la * c1 - a1 * lc) / den]
    return np.array(out, dtype=np.float64)


def _undistorted(
    s: NDArray,
    pos: NDArray,
    rows: NDArray[np.bool_],
    corners: list[list[float]],
    undistort: Callable[[NDArray[np.float64]], NDArray[np.float64]],
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[list[float]]]:
    """Edge points ``(s, pos)`` (4, L) and ``corners`` mapped through ``undistort``, in
    the same scan roles (``s`` = v and ``pos`` = u for a row-scanned side)."""
    r = rows[:, None]
    s = np.broadcast_to(s, pos.shape).astype(np.float64)
    u = np.where(r, pos, s)
    v = np.where(r, s, pos)
    ideal = undistort(np.column_stack([u.ravel(), v.ravel()])).reshape(*pos.shape, 2)
    s_new = np.where(r, ideal[..., 1], ideal[..., 0])
    pos_new = np.where(r, ideal[..., 0], ideal[..., 1])
    c_new = undistort(np.asarray(corners, dtype=np.float64)).tolist()
    return s_new, pos_new, c_new


def refine_corners_by_edges(
    gray: NDArray,
    corners: NDArray[np.float64],
    *,
    max_half_width: int = 4,
    end_fraction: float = 0.1,
    min_points: int = 4,
    min_contrast: float = 20.0,
    iterations: int = 3,
    undistort: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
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
        undistort: Maps pixels (N, 2) of ``gray`` to ideal pinhole pixels (a lens's
            inverse): the edge points are mapped before the lines are fitted, and the
            corners (and the RMS) are then in those ideal pixels. None: a pinhole image.

    Returns:
        The refined corners and per-side fit statistics.
    """
    g = np.asarray(gray)  # only the profiles are converted to float
    h, w = g.shape
    c = np.asarray(corners, dtype=float).reshape(4, 2).tolist()
    shortest = min(math.dist(c[k], c[(k + 1) % 4]) for k in range(4))
    half = min(max_half_width, max(2, math.floor(0.5 * shortest / MARKER_CELLS)))
    offsets = np.arange(-half, half + 1)
    sd = _side_geometry(c, half, end_fraction, h, w)
    n_s = max(0, int((sd.s1 - sd.s0).max()) + 1)
    s = sd.s0[:, None] + np.arange(max(n_s, 1))  # (4, L) scan lines
    valid = s <= sd.s1[:, None]  # s0 and s1 are inside the image
    p0 = sd.a_oth[:, None] + (s - sd.a_ax[:, None]) / sd.d_ax[:, None] * sd.d_oth[:, None]
    valid &= np.isfinite(p0)
    base = np.round(np.where(valid, p0, 0.0)).astype(np.int64)
    n_expected = valid.sum(axis=1)
    inside = valid & (base >= half) & (base < sd.limit_p[:, None] - half)
    # Profiles (4, L, 2 half + 1) from the outer (white) to the inner (black) end: row s,
    # column base + t (scanning rows) or row base + t, column s (scanning columns).
    start = sd.along[:, None] * s + sd.across[:, None] * base
    flat = start[:, :, None] + (sd.across * sd.step)[:, None, None] * offsets
    prof = g.ravel().take(flat, mode="clip").astype(np.float64)
    first, last = prof[:, :, 0], prof[:, :, -1]
    white, black = _masked_median(prof[:, :, :: 2 * half], inside).T  # (4, 2): the ends
    contrast = white - black
    enough = (inside.sum(axis=1) >= min_points) & (contrast >= min_contrast)
    tol = 0.25 * contrast[:, None]
    clean = (
        inside
        & enough[:, None]
        & (np.abs(first - white[:, None]) <= tol)
        & (np.abs(last - black[:, None]) <= tol)
    )
    enough &= clean.sum(axis=1) >= min_points
    clean &= enough[:, None]
    c_safe = np.where(enough, contrast, 1.0)
    white_len = (prof.sum(axis=2) - offsets.size * black[:, None]) / c_safe[:, None]
    pos = np.where(clean, base - sd.step[:, None] * (half + 0.5 - white_len), 0.0)
    if undistort is not None:
        s, pos, c = _undistorted(s, pos, sd.rows, c, undistort)
    slope, icpt, keep, rms = _fit_lines(s, pos, clean, iterations)
    n_inliers = keep.sum(axis=1)
    side_ok = enough & (n_inliers >= min_points)
    refined = _intersect(c, sd.rows.tolist(), slope.tolist(), icpt.tolist(), side_ok.tolist())
    return EdgeFit(
        refined,
        side_ok,
        n_expected.astype(np.int64),
        n_inliers.astype(np.int64),
        np.where(enough, rms, np.nan),
    )

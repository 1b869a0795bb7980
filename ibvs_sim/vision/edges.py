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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.tag_geometry import MARKER_CELLS
from ibvs_sim.vision.robust import NEXT, median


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


def _fit_line(s: NDArray, pos: NDArray, iterations: int) -> tuple[float, float, NDArray, float]:
    """Robust fit of ``pos = a*s + b``; returns ``a``, ``b``, inlier mask, inlier RMS (px)."""
    keep = np.ones(s.shape, dtype=bool)
    a = b = 0.0
    r = np.zeros_like(pos)
    for _ in range(iterations):
        ss, pp = s[keep], pos[keep]
        sm, pm = float(ss.mean()), float(pp.mean())
        ds = ss - sm
        var = float(ds @ ds)
        a = float(ds @ (pp - pm)) / var if var > 0 else 0.0
        b = pm - a * sm
        r = pos - (a * s + b)
        ar = np.abs(r)
        new_keep = ar <= max(0.25, 4.5 * median(ar[keep]))
        if new_keep.sum() < max(2, ss.size // 2) or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    rms = float(np.sqrt(np.mean(r[keep] ** 2))) if keep.any() else float("nan")
    return a, b, keep, rms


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
    lengths = np.linalg.norm(c[NEXT] - c, axis=1)
    half = int(np.clip(np.floor(0.5 * lengths.min() / MARKER_CELLS), 2, max_half_width))
    offsets = np.arange(-half, half + 1)
    centroid = c.mean(axis=0)

    lines: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * 4
    side_ok = np.zeros(4, dtype=bool)
    n_expected = np.zeros(4, dtype=np.int64)
    n_inliers = np.zeros(4, dtype=np.int64)
    rms = np.full(4, np.nan)
    for k in range(4):
        a_pt, b_pt = c[k], c[NEXT[k]]
        d = b_pt - a_pt
        # Scan rows (ax = 1, positions along u) for steep edges, columns otherwise.
        ax = 1 if abs(d[0]) <= abs(d[1]) else 0
        other = 1 - ax
        lo, hi = sorted((a_pt[ax], b_pt[ax]))
        trim = max(end_fraction * (hi - lo), half + 1.0)
        s = np.arange(np.ceil(lo + trim), np.floor(hi - trim) + 1.0)
        limit_s, limit_p = (h, w) if ax == 1 else (w, h)
        s = s[(s >= 0) & (s < limit_s)]
        if s.size == 0:
            continue
        p0 = a_pt[other] + (s - a_pt[ax]) / d[ax] * d[other]
        base = np.round(p0).astype(np.int64)
        n_expected[k] = s.size
        inside = (base - half >= 0) & (base + half < limit_p)
        s, base = s[inside], base[inside]
        if s.size < min_points:
            continue
        idx = base[:, None] + offsets[None, :]
        si = s.astype(np.int64)[:, None]
        prof = (g[si, idx] if ax == 1 else g[idx, si]).astype(np.float32)
        # Outward normal (-d[1], d[0]) or its opposite; its sign along the scan axis.
        mid = 0.5 * (a_pt + b_pt) - centroid
        flip = -d[1] * mid[0] + d[0] * mid[1] < 0
        normal_other = (d[0] if ax == 0 else -d[1]) * (-1.0 if flip else 1.0)
        outer_high = normal_other > 0
        if outer_high:
            prof = prof[:, ::-1]
        white = median(prof[:, 0])
        black = median(prof[:, -1])
        contrast = white - black
        if contrast < min_contrast:
            continue
        # Only clean steps count: white at the outer end, black at the inner end.
        clean = (np.abs(prof[:, 0] - white) <= 0.25 * contrast) & (
            np.abs(prof[:, -1] - black) <= 0.25 * contrast
        )
        if clean.sum() < min_points:
            continue
        prof, idx, s = prof[clean], idx[clean], s[clean]
        white_len = ((prof - black) / contrast).sum(axis=1)
        pos = idx[:, -1] + 0.5 - white_len if outer_high else idx[:, 0] - 0.5 + white_len
        slope, icpt, keep, rms[k] = _fit_line(s, pos, iterations)
        n_inliers[k] = int(keep.sum())
        side_ok[k] = n_inliers[k] >= min_points
        # Homogeneous line through (u, v): pos - slope*s - icpt = 0.
        if ax == 1:
            lines[k] = (1.0, -slope, -icpt)
        else:
            lines[k] = (-slope, 1.0, -icpt)

    refined = c.copy()
    for k in range(4):
        if side_ok[k - 1] and side_ok[k]:
            (a1, b1, c1), (a2, b2, c2) = lines[k - 1], lines[k]
            den = a1 * b2 - a2 * b1  # the intersection is the cross product of the lines
            if abs(den) > 1e-12:
                refined[k] = ((b1 * c2 - b2 * c1) / den, (a2 * c1 - a1 * c2) / den)
    return EdgeFit(refined, side_ok, n_expected, n_inliers, rms)

"""Corner depths from a depth image: a robust plane fit over the tag, read on each corner ray.

A plane ``n . P = d`` in the OpenCV camera frame has an inverse depth that is affine in
the normalized image coordinates: ``1/Z = a*x + b*y + c``. The fit uses the valid depth
pixels inside the tag quadrilateral (shrunk toward its centroid so the edges' mixed pixels
stay out): a least-median-of-squares start (robust to an occluder covering up to about half
the tag), then a few rounds of least squares on the points within a robust threshold; when
the least-squares plane of all the pixels already explains each within the trimming floor
(a clean view), that plane is the result and the robust rounds are skipped. Each
corner's depth is the planar Z where the ray through the corner pixel meets the plane.
Depth pixels that are NaN, inf, zero or negative are invalid. Through a lens (a
:class:`~ibvs_sim.core.lens.Lens`, the believed one), the quad is the tag's
outline in the distorted image and each depth pixel's ray comes from the lens's inverse.
The same plane tells whether something in front of the tag covers a corner or an edge:
there the depth pixels lie on the tag plane (the printed face has a white margin beyond
the black square), an occluder is nearer.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.vision.robust import NEXT, PREV, median


class DepthImage(Protocol):
    """A planar depth image (H, W), m, read only where indexed.

    A numpy array is one; so is a renderer's lazily converted depth buffer. The depth
    stage reads it only as ``depth.shape`` and ``depth[v, u]`` with integer index arrays.
    """

    @property
    def shape(self) -> tuple[int, ...]:
        """``(H, W)``."""
        ...

    def __getitem__(self, index: Any) -> Any:
        """Depths (m) at integer pixel index arrays ``(v, u)``."""
        ...


def read_depth(depth: DepthImage, v: NDArray, u: NDArray) -> NDArray[np.float64]:
    """Depths (m) at pixels ``(v, u)`` (integer arrays of one shape, inside the image).

    A contiguous array is read through flat indices (about twice as fast as ``depth[v, u]``),
    anything else by indexing.
    """
    if isinstance(depth, np.ndarray) and depth.ndim == 2 and depth.flags.c_contiguous:
        return depth.ravel().take(v * depth.shape[1] + u).astype(np.float64)
    return np.asarray(depth[v, u], dtype=np.float64)


def depth_box(
    corners_px: NDArray, shape: tuple[int, ...], options: DepthOptions
) -> tuple[int, int, int, int] | None:
    """Rectangle ``(v0, v1, u0, u1)`` (ends exclusive, clipped to the image ``shape``)
    holding every pixel :func:`fit_tag_plane` and :func:`check_occlusion` read for the
    quad ``corners_px`` (4, 2) px; None when the corners are not finite or miss the image.
    """
    c = np.asarray(corners_px, dtype=float).reshape(4, 2)
    if not np.isfinite(c).all():
        return None
    d = c[NEXT] - c
    short = float(np.sqrt((d * d).sum(axis=1)).min())
    pad = _window_radius(short, options) + 1  # the occlusion windows and bands, rounded
    (lo_u, lo_v), (hi_u, hi_v) = c.min(axis=0).tolist(), c.max(axis=0).tolist()
    h, w = int(shape[0]), int(shape[1])
    v0, v1 = max(0, math.floor(lo_v) - pad), min(h, math.ceil(hi_v) + pad + 1)
    u0, u1 = max(0, math.floor(lo_u) - pad), min(w, math.ceil(hi_u) + pad + 1)
    if v0 >= v1 or u0 >= u1:
        return None
    return v0, v1, u0, u1


def prefetch_depth(depth: DepthImage, corners_px: NDArray, options: DepthOptions) -> None:
    """Tell a lazily read depth image (one with a ``prefetch(box)`` method, such as a
    renderer's z-buffer) the rectangle :func:`depth_box` of the quad ``corners_px``
    (4, 2) px, so it is read back at once."""
    prefetch = getattr(depth, "prefetch", None)
    box = None if prefetch is None else depth_box(corners_px, depth.shape, options)
    if box is not None:
        prefetch(box)  # type: ignore[misc]


@dataclass(frozen=True)
class DepthOptions:
    """Settings of the plane fit and the occlusion test.

    Attributes:
        shrink: Fraction by which the quadrilateral is pulled toward its centroid before
            sampling (0 = the detected quad, 1 = a point).
        max_samples: Most depth pixels used for the fit (a regular grid thins them).
        min_valid_fraction: Fewest valid depth pixels, as a fraction of the sampled ones.
        min_samples: Fewest valid depth pixels in absolute terms.
        min_inlier_fraction: Fewest plane inliers, as a fraction of the valid pixels.
        candidates: Planes through random point triples tried by the robust start
            (least median of squares).
        iterations: Least-squares refit-and-trim rounds after the robust start.
        inlier_floor_m: Smallest trimming threshold (m); the threshold is the larger of
            this and ``inlier_sigmas`` robust standard deviations of the residuals.
        inlier_sigmas: Trimming threshold in robust standard deviations.
        occlusion_m: A depth pixel this much nearer than the plane (m) belongs to an occluder.
        occluded_fraction: A corner is occluded when more than this fraction of the depth
            pixels in its window, or in the band along either of its edges, belong to an
            occluder (solid patches nearer than the plane by ``occlusion_m``).
        corner_window_cells: Half side of the square window around a corner and half
            width of the band along an edge, in marker cells (one cell is an eighth of the
            side, and the tag's white margin is one cell wide); clipped to 2..8 px.
    """

    shrink: float = 0.15
    max_samples: int = 600
    min_valid_fraction: float = 0.25
    min_samples: int = 30
    min_inlier_fraction: float = 0.5
    candidates: int = 32
    iterations: int = 3
    inlier_floor_m: float = 0.002
    inlier_sigmas: float = 4.0
    occlusion_m: float = 0.01
    occluded_fraction: float = 0.05
    corner_window_cells: float = 0.6

    def __post_init__(self) -> None:
        check_fields("DepthOptions", self, ("shrink",), "[0, 1)")
        fractions = ("min_valid_fraction", "min_inlier_fraction", "occluded_fraction")
        check_fields("DepthOptions", self, fractions, "[0, 1]")
        counts = ("max_samples", "min_samples", "candidates", "iterations")
        check_fields("DepthOptions", self, counts, "int >= 1")
        sizes = ("inlier_floor_m", "inlier_sigmas", "occlusion_m", "corner_window_cells")
        check_fields("DepthOptions", self, sizes, "> 0")


@dataclass(frozen=True)
class PlaneFit:
    """A tag plane fitted to a depth image.

    Attributes:
        coef: ``(a, b, c)`` with ``1/Z = a*x + b*y + c`` in normalized coordinates, or
            None when the fit failed.
        n_sampled: Depth pixels sampled inside the shrunk quadrilateral.
        n_valid: Of those, finite and positive.
        n_inliers: Of those, kept by the trimmed fit.
        rms_m: RMS depth residual of the inliers (m).
        detail: Why the fit failed (empty on success).
    """

    coef: NDArray[np.float64] | None
    n_sampled: int
    n_valid: int
    n_inliers: int
    rms_m: float
    detail: str = ""

    @property
    def ok(self) -> bool:
        """Whether a plane was fitted."""
        return self.coef is not None

    def depth_at(self, intrinsics: Intrinsics, pixels: NDArray) -> NDArray[np.float64]:
        """Planar depth Z (N,) where the rays through ``pixels`` (N, 2) meet the plane (m).

        NaN where the fit failed or a ray misses the plane (it would be behind the camera).
        """
        px = np.atleast_2d(np.asarray(pixels, dtype=float))
        if self.coef is None:
            return np.full(px.shape[0], np.nan)
        xy = intrinsics.pixel_to_normalized(px)
        inv = xy @ self.coef[:2] + self.coef[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = 1.0 / inv
        return np.where(inv > 0, z, np.nan)


def sample_quad(
    shape: tuple[int, int], corners_px: NDArray, shrink: float, max_samples: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Integer pixels ``(u, v)`` on a regular grid inside the shrunk quadrilateral.

    Args:
        shape: Image ``(H, W)``.
        corners_px: Quadrilateral (4, 2), px, cyclic order.
        shrink: Fraction pulled toward the centroid.
        max_samples: The grid stride is chosen so about this many pixels are returned.
    """
    # The corners pulled toward their centroid, in plain floats (four points).
    c = np.asarray(corners_px, dtype=float).reshape(4, 2).tolist()
    cu = (c[0][0] + c[1][0] + c[2][0] + c[3][0]) / 4.0
    cv = (c[0][1] + c[1][1] + c[2][1] + c[3][1]) / 4.0
    keep = 1.0 - shrink
    qu = [cu + keep * (p[0] - cu) for p in c]
    qv = [cv + keep * (p[1] - cv) for p in c]
    empty = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if not all(math.isfinite(x) for x in qu + qv):
        return empty
    h, w = shape
    u0, v0 = max(0, math.floor(min(qu))), max(0, math.floor(min(qv)))
    u1, v1 = min(w - 1, math.ceil(max(qu))), min(h - 1, math.ceil(max(qv)))
    if u1 < u0 or v1 < v0:
        return empty
    eu = [qu[(k + 1) % 4] - qu[k] for k in range(4)]
    ev = [qv[(k + 1) % 4] - qv[k] for k in range(4)]
    area = 0.5 * abs(sum(qu[k] * ev[k] - eu[k] * qv[k] for k in range(4)))  # shoelace
    stride = max(1, math.ceil(math.sqrt(area / max_samples)))
    e = np.array([eu, ev]).T  # (4, 2) side vectors
    q = np.array([qu, qv]).T  # (4, 2) shrunk corners
    gu = np.arange(u0, u1 + 1, stride)
    gv = np.arange(v0, v1 + 1, stride)
    # Side k's cross product e_k x (p - q_k) over the grid, (4, n_v, n_u): one sign inside
    # (all >= 0 or all <= 0, i.e. the smallest >= 0 or the largest <= 0).
    cross = (e[:, 0, None] * gv[None, :] - (e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0])[:, None])[
        :, :, None
    ] - (e[:, 1, None] * gu[None, :])[:, None, :]
    inside = (cross.min(axis=0) >= 0) | (cross.max(axis=0) <= 0)
    vi, ui = np.nonzero(inside)
    return gu[ui], gv[vi]


def _residuals(A: NDArray, z: NDArray, coef: NDArray) -> NDArray[np.float64]:
    """Depth residuals (m) of points ``A = [x, y, 1]`` (N, 3), depths ``z`` (N,), plane ``coef``."""
    inv = A @ coef
    ahead = inv > 0
    return np.where(ahead, z - 1.0 / np.where(ahead, inv, 1.0), np.inf)


def _lmeds_sigma(resid: NDArray) -> float:
    """Robust standard deviation of least-median-of-squares residuals (Rousseeuw's scale)."""
    n = resid.size
    return 1.4826 * (1.0 + 5.0 / max(n - 3, 1)) * median(np.abs(resid))


@functools.lru_cache(maxsize=8)
def _triple_fractions(m: int) -> NDArray[np.float64]:
    """Fixed-seed uniform fractions (m, 3) in [0, 1) that pick the random point triples."""
    out = np.random.default_rng(0).random((m, 3))
    out.setflags(write=False)
    return out


def _lmeds_plane(A: NDArray, z: NDArray, n_candidates: int) -> NDArray[np.float64]:
    """Least-median-of-squares plane among planes through random triples of points.

    Robust to up to half the points being outliers, however clustered. The triples come
    from a fixed-seed generator, so the fit is deterministic.
    """
    n = z.size
    idx = (_triple_fractions(n_candidates) * n).astype(np.int64)  # (M, 3) in [0, n)
    a, b, c = A[idx[:, 0]], A[idx[:, 1]], A[idx[:, 2]]  # (M, 3) rows of each system
    r = 1.0 / z[idx]  # (M, 3) right-hand sides
    # Cramer's rule: x = (r_a (b x c) + r_b (c x a) + r_c (a x b)) / (a . (b x c)).
    bc, ca, ab = _cross(b, c), _cross(c, a), _cross(a, b)
    det = (a * bc).sum(axis=1)
    good = np.abs(det) > 1e-9
    if not good.any():
        return np.linalg.lstsq(A, 1.0 / z, rcond=None)[0]
    coefs = r[good, 0, None] * bc[good] + r[good, 1, None] * ca[good] + r[good, 2, None] * ab[good]
    coefs /= det[good, None]  # (G, 3)
    step = max(1, n // 200)
    As, zs = A[::step], z[::step]
    inv = coefs @ As.T  # (G, S): inverse depths of every candidate at the points
    ahead = inv > 0
    resid = np.where(ahead, np.abs(zs - 1.0 / np.where(ahead, inv, 1.0)), np.inf)
    k = resid.shape[1] // 2
    med = np.partition(resid, k, axis=1)[:, k]
    return coefs[int(np.argmin(med))]


def _cross(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """Row-wise cross products of (M, 3) arrays."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _weighted_plane(
    A: NDArray, z: NDArray, keep: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Least-squares plane ``A c = 1/Z`` over the ``keep`` points (None: all), weighted
    by ``Z^2``.

    The weights make the residuals metres; solved by the normal equations.
    """
    wgt = z * z if keep is None else np.where(keep, z * z, 0.0)
    Aw = A * wgt[:, None]
    rhs = z if keep is None else np.where(keep, z, 0.0)
    try:
        return np.linalg.solve(Aw.T @ Aw, Aw.T @ rhs)
    except np.linalg.LinAlgError:  # the points are collinear: the minimum-norm plane
        return np.linalg.lstsq(Aw, rhs, rcond=None)[0]


class Rays(Protocol):
    """A lens's inverse: the ideal normalized coordinates of distorted pixels."""

    def normalized(self, pixels: Any) -> NDArray[np.float64]:
        """Normalized ``(x, y)`` (N, 2) of pixels (N, 2)."""
        ...


def fit_tag_plane(
    depth: DepthImage,
    corners_px: NDArray,
    intrinsics: Intrinsics,
    options: DepthOptions,
    lens: Rays | None = None,
) -> PlaneFit:
    """Fit the tag plane to the valid depth pixels inside the tag, trimming outliers.

    Args:
        depth: Planar depth image (H, W), m; NaN, inf, zero and negative are invalid.
        corners_px: Tag corners (4, 2), px, cyclic order.
        intrinsics: Camera intrinsics of the depth image.
        options: Fit settings.
        lens: The pixels' rays through a lens (None: the pinhole of ``intrinsics``).

    Returns:
        The plane, or a failed fit whose ``detail`` says why.
    """
    u, v = sample_quad(depth.shape, corners_px, options.shrink, options.max_samples)
    z = read_depth(depth, v, u) if u.size else np.zeros(0)
    valid = np.isfinite(z) & (z > 0)
    n_sampled, n_valid = int(u.size), int(valid.sum())
    need = max(options.min_samples, int(np.ceil(options.min_valid_fraction * n_sampled)))
    if n_valid < need:
        return PlaneFit(
            None,
            n_sampled,
            n_valid,
            0,
            float("nan"),
            f"only {n_valid} of {n_sampled} depth pixels inside the tag are valid (need {need})",
        )
    z = z[valid]
    A = np.empty((n_valid, 3))
    if lens is None:
        A[:, 0] = (u[valid] - intrinsics.cx) / intrinsics.fx
        A[:, 1] = (v[valid] - intrinsics.cy) / intrinsics.fy
    else:
        A[:, :2] = lens.normalized(np.column_stack([u[valid], v[valid]]))
    A[:, 2] = 1.0
    # When the least-squares plane of all the pixels explains every one of them within
    # the trimming floor, the robust start and the trimming would keep them all and end
    # on this same plane: take it directly.
    coef = _weighted_plane(A, z)
    resid = _residuals(A, z, coef)
    if np.abs(resid).max() <= options.inlier_floor_m:
        rms = math.sqrt(float(resid @ resid) / n_valid)
        return PlaneFit(coef, n_sampled, n_valid, n_valid, rms)
    coef = _lmeds_plane(A, z, options.candidates)
    resid = _residuals(A, z, coef)
    # Start from the points the least-median-of-squares plane explains, then refit.
    keep = np.abs(resid) <= max(options.inlier_floor_m, 2.5 * _lmeds_sigma(resid))
    for _ in range(options.iterations):
        if keep.sum() < 3:
            break
        coef = _weighted_plane(A, z, keep)
        resid = _residuals(A, z, coef)
        sigma = 1.4826 * median(np.abs(resid[keep]))
        new_keep = np.abs(resid) <= max(options.inlier_floor_m, options.inlier_sigmas * sigma)
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    n_in = int(keep.sum())
    rms = float(np.sqrt(np.mean(resid[keep] ** 2))) if n_in else float("nan")
    if n_in < options.min_inlier_fraction * n_valid or not np.isfinite(rms):
        return PlaneFit(
            None,
            n_sampled,
            n_valid,
            n_in,
            rms,
            f"no dominant plane: {n_in} of {n_valid} valid depth pixels fit one",
        )
    return PlaneFit(coef, n_sampled, n_valid, n_in, rms)


@dataclass(frozen=True)
class Occlusion:
    """What the depth image says about occluders in front of the tag's corners and edges.

    Attributes:
        corner_fraction: Fraction (4,) of each corner window's depth pixels in front of
            the tag plane.
        side_fraction: The same (4,) for the band along each side (side k joins corner k
            and corner k+1), where the corners' edge evidence comes from.
        corner_occluded: Per corner (4,): its window or one of its two sides exceeds
            ``DepthOptions.occluded_fraction``.
    """

    corner_fraction: NDArray[np.float64]
    side_fraction: NDArray[np.float64]
    corner_occluded: NDArray[np.bool_]


def _nearer_than_plane(
    depth: DepthImage,
    uu: NDArray,
    vv: NDArray,
    intrinsics: Intrinsics,
    coef: NDArray,
    tol: float,
    lens: Rays | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which pixels ``(uu, vv)`` (any shape) are inside the image, and nearer than the
    plane by ``tol`` (m)."""
    h, w = depth.shape
    in_img = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
    # Pixels outside the image read the nearest border pixel (and are not counted).
    z = read_depth(
        depth, np.minimum(np.maximum(vv, 0), h - 1), np.minimum(np.maximum(uu, 0), w - 1)
    )
    if lens is None:
        au, bv, k = _plane_inverse_depth(intrinsics, coef)
        inv = au * uu + bv * vv + k  # 1 / plane Z
    else:
        xy = lens.normalized(np.column_stack([uu.ravel(), vv.ravel()]))
        inv = (xy @ np.asarray(coef[:2], dtype=float) + float(coef[2])).reshape(uu.shape)
    # z < 1/inv - tol, for a plane ahead (inv > 0) and z > 0; NaN and inf compare False.
    near = in_img & (inv > 0) & (z > 0) & (inv * (z + tol) < 1.0)
    return in_img, near


def _plane_inverse_depth(intrinsics: Intrinsics, coef: NDArray) -> tuple[float, float, float]:
    """``(au, bv, k)`` with ``1/Z = au*u + bv*v + k`` of the plane ``coef`` at pixel (u, v)."""
    a, b, c = (float(x) for x in coef)
    au, bv = a / intrinsics.fx, b / intrinsics.fy
    return au, bv, c - au * intrinsics.cx - bv * intrinsics.cy


def _solid_fraction(in_img: NDArray[np.bool_], near: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Fraction of the in-image pixels of grids (4, A, B) covered by an occluder.

    A pixel counts when it is near and so are at least four of its eight grid
    neighbours: an occluder is a solid object, isolated spikes are noise.
    """
    # 3x3 neighbourhood counts (the pixel included), as two separable 3-tap sums.
    padded = np.zeros((4, near.shape[1] + 2, near.shape[2] + 2), dtype=np.int8)
    padded[:, 1:-1, 1:-1] = near
    rows = padded[:, :-2] + padded[:, 1:-1] + padded[:, 2:]
    count = rows[:, :, :-2] + rows[:, :, 1:-1] + rows[:, :, 2:]
    solid = near & (count >= 5)
    return solid.sum(axis=(1, 2)) / np.maximum(in_img.sum(axis=(1, 2)), 1)


@functools.lru_cache(maxsize=16)
def _window_offsets(r: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Column and row offsets (px) of a (2r+1, 2r+1) window's pixels, row-major, flat."""
    offs = np.arange(-r, r + 1)
    du, dv = np.tile(offs, offs.size), np.repeat(offs, offs.size)
    du.setflags(write=False)
    dv.setflags(write=False)
    return du, dv


@functools.lru_cache(maxsize=256)
def _band_steps(r: int, n_t: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Fractions ``t`` (n_t + 1,) along a side and offsets (px) across it of a side band."""
    t = np.arange(n_t + 1) / n_t
    across = np.arange(-r, r + 1, 2)
    t.setflags(write=False)
    across.setflags(write=False)
    return t, across


def _window_radius(short_side_px: float, options: DepthOptions) -> int:
    """Half side (px) of the corner windows and half width of the side bands of
    :func:`check_occlusion`, for a quad whose shortest side is ``short_side_px``."""
    return min(8, max(2, round(options.corner_window_cells * short_side_px / 8.0)))


def check_occlusion(
    depth: DepthImage,
    corners_px: NDArray,
    intrinsics: Intrinsics,
    plane: PlaneFit,
    options: DepthOptions,
    lens: Rays | None = None,
) -> Occlusion:
    """Whether something in front of the tag covers a corner or the edges that locate it.

    The depth pixels of a square window around each corner and of a band along each side
    (both about ``corner_window_cells`` marker cells wide, inside the tag's white margin)
    must lie on the tag plane; solid patches of pixels nearer by more than ``occlusion_m``
    (or four plane RMS residuals) belong to an occluder.

    Args:
        depth: Planar depth image (H, W), m.
        corners_px: Tag corners (4, 2), px, cyclic order.
        intrinsics: Camera intrinsics.
        plane: A successful :func:`fit_tag_plane` result.
        options: Test settings.
        lens: The pixels' rays through a lens (None: the pinhole of ``intrinsics``).
    """
    if plane.coef is None:
        raise ConfigError("check_occlusion needs a successful plane fit")
    c = np.asarray(corners_px, dtype=float).reshape(4, 2)
    d = c[NEXT] - c
    lengths = np.sqrt((d * d).sum(axis=1))
    short, long_ = float(lengths.min()), float(lengths.max())
    r = _window_radius(short, options)
    tol = max(options.occlusion_m, 4.0 * plane.rms_m)
    du, dv = _window_offsets(r)
    n = 2 * r + 1
    shape = (4, n, n)
    # Side bands (4, n_t, n_o): points about every 2 px along each side and across it.
    n_t = math.ceil(long_ / 2.0)
    t, across = _band_steps(r, n_t)
    normal = d[:, ::-1] * (-1.0, 1.0) / np.maximum(lengths, 1e-9)[:, None]  # (-d_v, d_u)
    pts = (
        c[:, None, None, :]
        + t[None, :, None, None] * d[:, None, None, :]
        + across[None, None, :, None] * normal[:, None, None, :]
    )
    band = pts.shape[:3]
    # One depth read for the corner windows (4, 2r+1, 2r+1) and the side bands together.
    n_win = 4 * du.size
    uu = np.empty(n_win + pts[..., 0].size, dtype=np.int64)
    vv = np.empty_like(uu)
    centre = np.round(c).astype(np.int64)
    np.add(centre[:, 0, None], du, out=uu[:n_win].reshape(4, -1))
    np.add(centre[:, 1, None], dv, out=vv[:n_win].reshape(4, -1))
    rounded = np.round(pts)
    uu[n_win:] = rounded[..., 0].ravel()
    vv[n_win:] = rounded[..., 1].ravel()
    in_img, near = _nearer_than_plane(depth, uu, vv, intrinsics, plane.coef, tol, lens)
    if not near.any():  # nothing in front of the plane: no occluder
        none = np.zeros(4)
        return Occlusion(none, none.copy(), np.zeros(4, dtype=bool))
    corner_frac = _solid_fraction(in_img[:n_win].reshape(shape), near[:n_win].reshape(shape))
    band = pts.shape[:3]
    side_frac = _solid_fraction(in_img[n_win:].reshape(band), near[n_win:].reshape(band))
    over = options.occluded_fraction
    corner_occ = (corner_frac > over) | (side_frac > over) | (side_frac[PREV] > over)
    return Occlusion(corner_frac, side_frac, corner_occ)

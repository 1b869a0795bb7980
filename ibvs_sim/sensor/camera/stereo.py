"""Stereo depth: the depth image of an active stereo pair, from the exact one.

A stereo camera measures disparity ``d = f B / Z`` to about ``subpixel_px``; the depth error
is then ``sigma_Z = Z^2 subpixel_px / (f B)`` (Intel's D4xx tuning papers). Each valid pixel
gets an independent Gaussian error of that standard deviation. Pixels read 0 (invalid)
where nothing was hit, outside ``[min_m, max_m]``, and at depth discontinuities: where a
pixel's depth differs from one of its 8 neighbours by more than
:data:`DISCONTINUITY_FRACTION` of the nearer one (the two views see different surfaces
there; the matcher finds no match). A pixel on the image's border counts itself as its
missing neighbours.

A pixel's value depends only on its exact depth, its 8 neighbours' and its own standard
normal, so :func:`stereo_window` gives any window of the image from the exact depths
around it, the same values the whole image gives there (the frame's lazy depth,
:mod:`~ibvs_sim.sensor.camera.depth_frame`, reads only the pixels the detector reads).
Draws (:func:`stereo_depth`): the key of the image's standard normals, two 64-bit
integers; each pixel's normal is fixed by the key
(:func:`~ibvs_sim.sensor.camera.gaussian.keyed_rows`), so a window's normals can be drawn
without the rest of the image's.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera.gaussian import keyed_rows
from ibvs_sim.sensor.camera_config import DepthConfig

#: Relative depth jump between neighbouring pixels that counts as a discontinuity.
DISCONTINUITY_FRACTION = 0.03


def _valid_depth(depth: NDArray[np.floating]) -> NDArray[np.float64]:
    """Depth (float64) with every pixel that is not finite and positive at ``inf``."""
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.inf).astype(np.float64)


def _discontinuities_padded(z: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Discontinuities (h, w) of the inside of ``z`` (h + 2, w + 2): its pixels' depths
    (``inf`` where invalid) with one ring of neighbours."""
    h, w = z.shape[0] - 2, z.shape[1] - 2
    centre = z[1:-1, 1:-1]
    out = np.zeros((h, w), dtype=bool)
    with np.errstate(invalid="ignore"):
        for dv in (-1, 0, 1):
            for du in (-1, 0, 1):
                if dv == 0 and du == 0:
                    continue
                nb = z[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
                near = np.minimum(centre, nb)
                jump = np.abs(centre - nb)
                out |= ~(jump <= DISCONTINUITY_FRACTION * near)
    return out & np.isfinite(centre)


def discontinuities(depth: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Pixels (H, W) with a neighbour (8-connected) whose depth jumps by more than
    :data:`DISCONTINUITY_FRACTION` of the nearer of the two (or one of them is not finite)."""
    return _discontinuities_padded(np.pad(_valid_depth(depth), 1, mode="edge"))


def stereo_window(
    exact: NDArray[np.floating],
    noise: NDArray[np.floating],
    config: DepthConfig,
    fx: float,
) -> NDArray[np.float32]:
    """Stereo depth (h, w) float32, m, 0 where invalid, of a window of the image.

    Args:
        exact: The exact depth (h + 2, w + 2), m (``inf`` or 0 where nothing was hit), of
            the window and one ring of neighbours around it (at the image's border, the
            border pixels repeated).
        noise: The window's standard normals (h, w).
        config: Baseline, matching error, valid range.
        fx: Focal length (px) of the depth image.
    """
    z = _valid_depth(exact)
    zc = z[1:-1, 1:-1]
    finite = np.isfinite(zc)
    zf = np.where(finite, zc, 0.0)
    out = zf + config.depth_std_m(zf, fx) * noise
    valid = finite & (zf >= config.min_m) & (zf <= config.max_m) & ~_discontinuities_padded(z)
    return np.where(valid & (out > 0), out, 0.0).astype(np.float32)


def stereo_depth(
    depth: NDArray[np.floating], config: DepthConfig, fx: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """The stereo depth image (H, W) float32, m, 0 where invalid, from the exact ``depth``.

    Args:
        depth: Exact planar depth (m; ``inf`` where nothing was hit).
        config: Baseline, matching error, valid range.
        fx: Focal length (px) of the depth image.
        rng: The generator drawn (the noise's key, :func:`noise_key`).
    """
    z = np.asarray(depth)
    noise = keyed_rows(noise_key(rng), 0, z.shape[0], z.shape[1])
    return stereo_window(np.pad(z, 1, mode="edge"), noise, config, fx)


def noise_key(rng: np.random.Generator) -> NDArray[np.uint64]:
    """The key (2 uint64) of a depth image's standard normals, drawn from ``rng``."""
    return rng.integers(0, 2**64, size=2, dtype=np.uint64)


__all__ = [
    "DISCONTINUITY_FRACTION",
    "discontinuities",
    "noise_key",
    "stereo_depth",
    "stereo_window",
]

"""Stereo depth: the depth image of an active stereo pair, from the exact one.

A stereo camera measures disparity ``d = f B / Z`` to about ``subpixel_px``; the depth error
is then ``sigma_Z = Z^2 subpixel_px / (f B)`` (Intel's D4xx tuning papers). Each valid pixel
gets an independent Gaussian error of that standard deviation. Pixels read 0 (invalid)
where nothing was hit, outside ``[min_m, max_m]``, and at depth discontinuities: where a
pixel's depth differs from one of its 8 neighbours by more than
:data:`DISCONTINUITY_FRACTION` of the nearer one (the two views see different surfaces
there; the matcher finds no match). Draws: one standard normal per pixel, row-major.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera_config import DepthConfig

#: Relative depth jump between neighbouring pixels that counts as a discontinuity.
DISCONTINUITY_FRACTION = 0.03


def discontinuities(depth: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Pixels (H, W) with a neighbour (8-connected) whose depth jumps by more than
    :data:`DISCONTINUITY_FRACTION` of the nearer of the two (or one of them is not finite)."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth, np.inf).astype(np.float64)
    h, w = z.shape
    pad = np.pad(z, 1, mode="edge")
    out = np.zeros((h, w), dtype=bool)
    with np.errstate(invalid="ignore"):
        for dv in (-1, 0, 1):
            for du in (-1, 0, 1):
                if dv == 0 and du == 0:
                    continue
                nb = pad[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
                near = np.minimum(z, nb)
                jump = np.abs(z - nb)
                out |= ~(jump <= DISCONTINUITY_FRACTION * near)
    return out & np.isfinite(z)


def stereo_depth(
    depth: NDArray[np.floating], config: DepthConfig, fx: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """The stereo depth image (H, W) float32, m, 0 where invalid, from the exact ``depth``.

    Args:
        depth: Exact planar depth (m; ``inf`` where nothing was hit).
        config: Baseline, matching error, valid range.
        fx: Focal length (px) of the depth image.
        rng: The generator drawn (one standard normal per pixel).
    """
    z = np.asarray(depth, dtype=np.float64)
    noise = rng.standard_normal(z.shape)
    finite = np.isfinite(z) & (z > 0)
    zf = np.where(finite, z, 0.0)
    out = zf + config.depth_std_m(zf, fx) * noise
    valid = finite & (zf >= config.min_m) & (zf <= config.max_m) & ~discontinuities(z)
    return np.where(valid & (out > 0), out, 0.0).astype(np.float32)


__all__ = ["DISCONTINUITY_FRACTION", "discontinuities", "stereo_depth"]

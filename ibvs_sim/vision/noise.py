"""Sensor non-idealities: corner pixel noise, depth noise growing with Z^2, dropped frames.

Noise is applied to the *measured features*, not to the images: pixel noise to the
corners, depth noise to the corner depths (sigma_z = k * Z^2, the quadratic growth of a
stereo or structured-light RGB-D sensor's depth error). The controller then sees exactly
the configured statistics, and the rendered and oracle feature sources share one noise
model. :func:`add_depth_image_noise` perturbs a whole depth image instead, for studying
the plane fit (which averages per-pixel noise down).

Randomness comes only from the ``numpy.random.Generator`` passed in. For a fixed config,
every call draws a fixed number of variates whatever the status: one uniform when
``drop_prob > 0``, then (if not dropped) 8 normals when ``pixel_sigma_px > 0`` and 4 when
``depth_k_per_m > 0``. A zero config draws nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.vision.result import TagDetection


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise settings (all zero: an ideal sensor).

    Attributes:
        pixel_sigma_px: Standard deviation of the zero-mean Gaussian noise added to each
            corner coordinate u and v independently (px).
        depth_k_per_m: Depth noise coefficient k (1/m): each corner depth gets zero-mean
            Gaussian noise of standard deviation ``k * Z**2`` (m).
        drop_prob: Probability that a frame is dropped (status "dropped").
    """

    pixel_sigma_px: float = 0.0
    depth_k_per_m: float = 0.0
    drop_prob: float = 0.0

    def __post_init__(self) -> None:
        check_fields("NoiseConfig", self, ("pixel_sigma_px", "depth_k_per_m"), ">= 0")
        check_fields("NoiseConfig", self, ("drop_prob",), "[0, 1]")

    @property
    def is_ideal(self) -> bool:
        """True when no noise and no drops are configured."""
        return self.pixel_sigma_px == 0 and self.depth_k_per_m == 0 and self.drop_prob == 0


def _need_rng(config: NoiseConfig, rng: np.random.Generator | None) -> np.random.Generator:
    if rng is None:
        raise ConfigError(f"{config} is not ideal: pass a numpy.random.Generator as rng")
    return rng


def draw_dropped(config: NoiseConfig, rng: np.random.Generator | None) -> bool:
    """Whether this frame is dropped (draws one uniform when ``drop_prob > 0``)."""
    if config.drop_prob == 0:
        return False
    return bool(_need_rng(config, rng).random() < config.drop_prob)


def apply_noise(
    detection: TagDetection, config: NoiseConfig, rng: np.random.Generator | None
) -> TagDetection:
    """Add corner pixel noise and corner depth noise to a measurement.

    NaN corners and depths stay NaN; status and trust flags are unchanged.

    Args:
        detection: Clean measurement.
        config: Noise settings.
        rng: Source of randomness; may be None only for a noise-free config.

    Returns:
        The noisy measurement (the input when there is nothing to add).
    """
    if config.pixel_sigma_px == 0 and config.depth_k_per_m == 0:
        return detection
    rng = _need_rng(config, rng)
    corners, depths = detection.corners_px, detection.depths
    if config.pixel_sigma_px > 0:
        corners = corners + rng.normal(0.0, config.pixel_sigma_px, size=(4, 2))
    if config.depth_k_per_m > 0:
        depths = depths + config.depth_k_per_m * depths**2 * rng.standard_normal(4)
    return detection.replace(corners_px=corners, depths=depths)


def add_depth_image_noise(
    depth: NDArray, k_per_m: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """Per-pixel depth noise ``N(0, (k * Z**2)**2)`` on the finite pixels of a depth image.

    Args:
        depth: Planar depth image (H, W), m.
        k_per_m: Noise coefficient k (1/m).
        rng: Source of randomness (draws H*W normals).

    Returns:
        A noisy float32 copy; non-finite pixels are left as they were.
    """
    if not np.isfinite(k_per_m) or k_per_m < 0:
        raise ConfigError(f"k_per_m={k_per_m!r} must be a finite number >= 0")
    z = np.asarray(depth, dtype=np.float64)
    noise = rng.standard_normal(z.shape) * k_per_m * np.where(np.isfinite(z), z, 0.0) ** 2
    out = np.where(np.isfinite(z), z + noise, z)
    return out.astype(np.float32)

"""Image noise: shot noise, read noise and 8-bit quantization of a linear image.

The rendered image is read as linear (MuJoCo lights without a gamma curve): a pixel value
``I`` in [0, 255] collects ``S = illumination * full_well_e * I / 255`` electrons over the
exposure. The sensor counts ``Poisson(S)`` of them (shot noise), adds Gaussian read noise
of ``read_noise_e`` electrons RMS, and the gain ``255 / (illumination * full_well_e)`` gray
levels per electron brings a white pixel back to 255 (an auto gain: a dimmer scene reads
as bright, but from fewer electrons, so it is noisier). The result is rounded to 8 bits
(clipped to [0, 255]). The variance of a flat patch of mean level ``I`` is then::

    gain^2 * (S + read_noise_e^2) + 1/12    (gray levels^2)

With ``full_well_e = 0`` there is no shot noise and the read noise is in gray levels.

Exact Poisson draws cost about 160 ms for a 640x480 RGB image, so a sample of
:data:`POISSON_BELOW` electrons or more draws its shot and read noise together as one
Gaussian of variance ``S + read_noise_e^2`` (the Poisson's normal approximation, whose
variance is exact), and only darker samples draw an exact Poisson count. Draws, from the
generator the sensor passes: one standard normal per sample (float32, row-major, channel
last), then the Poisson counts of the dark samples in the same order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera_config import CameraConfig

#: Mean electron count from which shot noise is drawn as a Gaussian.
POISSON_BELOW = 20.0


def gain_per_electron(camera: CameraConfig) -> float:
    """Gray levels per electron (1 without a full well)."""
    if camera.full_well_e <= 0.0:
        return 1.0
    return 255.0 / (camera.illumination * camera.full_well_e)


def predicted_variance(camera: CameraConfig, level: float) -> float:
    """Variance (gray levels^2) of a flat patch of linear level ``level`` (0-255) after
    noise and quantization (the quantization's 1/12 assumes the noise spans levels)."""
    g = gain_per_electron(camera)
    shot = level / g if camera.full_well_e > 0.0 else 0.0  # electrons
    return g * g * (shot + camera.read_noise_e**2) + 1.0 / 12.0


def quantize(image: NDArray) -> NDArray[np.uint8]:
    """Round to the nearest gray level, clipped to [0, 255]."""
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def add_image_noise(
    image: NDArray, camera: CameraConfig, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """The 8-bit image a noisy sensor reads from the linear ``image`` (any shape, 0-255).

    Args:
        image: Linear pixel values (float or uint8).
        camera: Full well, read noise, illumination.
        rng: The generator drawn (shot noise first, then read noise).
    """
    level = np.asarray(image, dtype=np.float32)
    g = gain_per_electron(camera)
    read2 = np.float32(camera.read_noise_e**2)
    z = rng.standard_normal(level.shape, dtype=np.float32)
    if camera.full_well_e <= 0.0:
        return quantize(level + np.sqrt(read2) * z)
    mean = np.maximum(level, 0.0) * np.float32(1.0 / g)  # electrons
    electrons = mean + np.sqrt(mean + read2) * z
    dark = mean < POISSON_BELOW
    if dark.any():
        counts = rng.poisson(mean[dark]).astype(np.float32)
        electrons[dark] = counts + np.sqrt(read2) * z[dark]
    return quantize(electrons * np.float32(g))


__all__ = [
    "POISSON_BELOW",
    "add_image_noise",
    "gain_per_electron",
    "predicted_variance",
    "quantize",
]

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
last, :func:`~ibvs_sim.sensor.camera.gaussian.standard_normal`), then the Poisson counts
of the dark samples in the same order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera.gaussian import standard_normal
from ibvs_sim.sensor.camera.scratch import Scratch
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


def quantize(image: NDArray, scratch: Scratch | None = None) -> NDArray[np.uint8]:
    """Round to the nearest gray level, clipped to [0, 255] (a new array).

    Args:
        image: Pixel values.
        scratch: Where to round (None: a new array; ``image`` is never changed).
    """
    if scratch is None or image.dtype != np.float32:
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)
    work = scratch.get("quantize", image.shape)
    np.rint(image, out=work)
    np.clip(work, 0, 255, out=work)
    return work.astype(np.uint8)


def add_image_noise(
    image: NDArray,
    camera: CameraConfig,
    rng: np.random.Generator,
    scratch: Scratch | None = None,
) -> NDArray[np.uint8]:
    """The 8-bit image a noisy sensor reads from the linear ``image`` (any shape, 0-255).

    Args:
        image: Linear pixel values (float or uint8); not changed.
        camera: Full well, read noise, illumination.
        rng: The generator drawn (module docstring).
        scratch: Where to keep the work arrays between frames (None: new ones).
    """
    scratch = scratch if scratch is not None else Scratch()
    level = np.asarray(image, dtype=np.float32)
    shape = level.shape
    g = gain_per_electron(camera)
    read2 = np.float32(camera.read_noise_e**2)
    z = standard_normal(rng, shape, out=scratch.get("noise.z", shape), scratch=scratch)
    if camera.full_well_e <= 0.0:
        z *= np.sqrt(read2)
        z += level
        return quantize(z, scratch)
    # g * (S + sqrt(S + read^2) z) with S = level / g electrons, as
    # level + sqrt(g level + g^2 read^2) z
    out = scratch.get("noise.out", shape)
    np.maximum(level, np.float32(0.0), out=out)
    out *= np.float32(g)
    out += np.float32(g * g) * read2
    np.sqrt(out, out=out)
    out *= z
    out += level
    dark = np.less(level, np.float32(POISSON_BELOW * g), out=scratch.get("noise.dark", shape, bool))
    if dark.any():
        mean = np.maximum(level[dark], np.float32(0.0)) * np.float32(1.0 / g)  # electrons
        counts = rng.poisson(mean).astype(np.float32)
        out[dark] = (counts + np.sqrt(read2) * z[dark]) * np.float32(g)
    return quantize(out, scratch)


__all__ = [
    "POISSON_BELOW",
    "add_image_noise",
    "gain_per_electron",
    "predicted_variance",
    "quantize",
]

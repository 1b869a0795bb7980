"""Standard normal draws for image-sized noise, from uniforms (Box-Muller).

numpy's ``Generator.standard_normal`` costs about 20 ns a float32 sample on the 2-core
development machine (a 640x480 RGB frame: 20 ms), its float32 uniforms about 2.5 ns. The
Box-Muller transform turns two independent uniforms ``u1, u2`` in [0, 1) into two
independent standard normals ``sqrt(-2 ln(1 - u1)) cos(2 pi u2)`` and
``sqrt(-2 ln(1 - u1)) sin(2 pi u2)``, exactly in distribution (float32 uniforms have 24
bits, so no draw lies farther than 5.77 from 0: a probability of 8e-9 is left out).

Draws: ``2 * ceil(n / 2)`` float32 uniforms; the first half give the radii, the second the
angles; the cosines fill the first half of the samples (row-major), the sines the second.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera.scratch import Scratch


def standard_normal(
    rng: np.random.Generator,
    shape: tuple[int, ...],
    out: NDArray[np.float32] | None = None,
    scratch: Scratch | None = None,
) -> NDArray[np.float32]:
    """Independent standard normals (float32) of ``shape``.

    Args:
        rng: The generator drawn (module docstring).
        shape: The array's shape.
        out: A C-contiguous float32 array of ``shape`` to fill (None: a new one).
        scratch: Where to keep the work array between calls (None: a new one).
    """
    n = math.prod(shape)
    half = (n + 1) // 2
    scratch = scratch if scratch is not None else Scratch()
    u = scratch.get("gaussian.u", (2 * half,))
    rng.random(out=u, dtype=np.float32)
    radius = u[:half]
    np.subtract(np.float32(1.0), radius, out=radius)  # in (0, 1]
    np.log(radius, out=radius)
    radius *= np.float32(-2.0)
    np.sqrt(radius, out=radius)
    angle = u[half:]
    angle *= np.float32(2.0 * math.pi)
    if out is None:
        out = np.empty(shape, dtype=np.float32)
    flat = out.reshape(-1)
    cos_part, sin_part = flat[:half], flat[half:]
    np.cos(angle, out=cos_part)
    cos_part *= radius
    np.sin(angle[: n - half], out=sin_part)
    sin_part *= radius[: n - half]
    return out


#: Rows of an image whose keyed normals come from one counter stream (:func:`keyed_rows`).
BLOCK_ROWS = 16


def keyed_rows(key: NDArray[np.uint64], v0: int, v1: int, width: int) -> NDArray[np.float32]:
    """Standard normals (v1 - v0, width) float32 of rows ``v0 <= v < v1`` of an image
    whose every pixel has its own normal, fixed by ``key`` (2 uint64) alone.

    Each block of :data:`BLOCK_ROWS` rows draws its normals (:func:`standard_normal`)
    from its own Philox stream (the key, and the block's number in the counter's second
    word, so no two blocks share a draw): any rows of the image can be drawn alone, and
    they are the values the whole image has there.
    """
    b0, b1 = v0 // BLOCK_ROWS, (v1 - 1) // BLOCK_ROWS + 1
    blocks = []
    for b in range(b0, b1):
        bitgen = np.random.Philox(key=key, counter=np.array([0, b, 0, 0], dtype=np.uint64))
        blocks.append(standard_normal(np.random.Generator(bitgen), (BLOCK_ROWS, width)))
    rows = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
    start = v0 - b0 * BLOCK_ROWS
    return rows[start : start + (v1 - v0)]


__all__ = ["BLOCK_ROWS", "keyed_rows", "standard_normal"]

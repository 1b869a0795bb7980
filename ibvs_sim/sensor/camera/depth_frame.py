"""A formed frame's depth image, computed only where it is read.

The detector reads a few hundred depth pixels near the tag, so the frame's depth is not
built in full: :class:`FrameDepth` keeps each render's read-back depth rows (the renders
of a rolling shutter give different rows), the lens's nearest-pixel map and, for a stereo
camera, the key of the frame's standard normals, and computes a rectangle of the depth image when
a pixel inside it is first read (the stereo model needs the ring of pixels around it for
its discontinuities). Every value equals the one the whole image has there
(:meth:`FrameDepth.full`), bit for bit, whatever was read before.

Rectangles are ``(v0, v1, u0, u1)``: rows ``v0 <= v < v1``, columns ``u0 <= u < u1``, top row
first, ends exclusive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sensor.camera.gaussian import keyed_rows
from ibvs_sim.sensor.camera.stereo import stereo_window
from ibvs_sim.sensor.camera_config import DepthConfig
from ibvs_sim.sim.zbuffer import Box, ZBufferDepth, index_box


@dataclass(frozen=True)
class DepthRows:
    """The depth of image rows ``v0 <= v < v1``, read from one render's band of rows.

    Attributes:
        v0: First image row it gives.
        v1: Row after the last.
        band: The render's depth rows (a :class:`ZBufferDepth` of the band).
        render_v0: The render row of the band's first row.
    """

    v0: int
    v1: int
    band: ZBufferDepth
    render_v0: int


@dataclass(frozen=True)
class StereoNoise:
    """What the stereo model needs: its settings, the focal length (px) and the key of
    the frame's standard normals (2 uint64; each pixel's normal is fixed by it,
    :func:`~ibvs_sim.sensor.camera.gaussian.keyed_rows`)."""

    config: DepthConfig
    fx: float
    key: NDArray[np.uint64]


class FrameDepth:
    """Planar depth (H, W) of a formed frame, m; ``inf`` (exact model) or 0 (stereo)
    where invalid; computed where read (module docstring).

    Args:
        shape: ``(H, W)``.
        rows: The renders' depth rows, covering every image row once, in order.
        nearest: The lens's map ``(rows, cols)`` int32 (H, W): the render pixel each image
            pixel takes its depth from (None: the render's own pixel).
        stereo: The stereo model (None: the exact depth).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        rows: list[DepthRows],
        nearest: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None,
        stereo: StereoNoise | None = None,
    ) -> None:
        self.shape: tuple[int, int] = (int(shape[0]), int(shape[1]))
        self.dtype = np.dtype(np.float32)
        self._rows = rows
        self._piece = np.empty(self.shape[0], dtype=np.int64)
        for i, r in enumerate(rows):
            self._piece[r.v0 : r.v1] = i
        self._nearest = nearest
        self._stereo = stereo
        self._tile: NDArray[np.float32] | None = None
        self._box: Box | None = None

    @property
    def box(self) -> Box | None:
        """The rectangle computed so far (None: nothing yet)."""
        return self._box

    def _exact(self, v: NDArray[np.int64], u: NDArray[np.int64]) -> NDArray[np.float32]:
        """Exact depths at pixels ``(v, u)`` (integer arrays of one shape, in the image)."""
        out = np.empty(v.shape, dtype=np.float32)
        lo, hi = int(v.min()), int(v.max())
        for r in self._rows[int(self._piece[lo]) : int(self._piece[hi]) + 1]:
            sel = (v >= r.v0) & (v < r.v1)
            vv, uu = v[sel], u[sel]
            if self._nearest is not None:
                vv, uu = self._nearest[0][vv, uu], self._nearest[1][vv, uu]
            out[sel] = r.band[vv.astype(np.int64) - r.render_v0, uu.astype(np.int64)]
        return out

    def _compute(self, box: Box) -> NDArray[np.float32]:
        """The depth image's rectangle ``box``."""
        v0, v1, u0, u1 = box
        if self._stereo is None:
            v, u = np.mgrid[v0:v1, u0:u1]
            return self._exact(v, u)
        h, w = self.shape
        rows = np.clip(np.arange(v0 - 1, v1 + 1), 0, h - 1)  # the ring; the border repeated
        cols = np.clip(np.arange(u0 - 1, u1 + 1), 0, w - 1)
        v, u = np.meshgrid(rows, cols, indexing="ij")
        s = self._stereo
        noise = keyed_rows(s.key, v0, v1, w)[:, u0:u1]
        return stereo_window(self._exact(v, u), noise, s.config, s.fx)

    def prefetch(self, box: Box) -> None:
        """Compute the rectangle ``box`` (clipped to the image) now, with what is held."""
        h, w = self.shape
        v0, v1, u0, u1 = box
        clipped = (max(0, v0), min(h, v1), max(0, u0), min(w, u1))
        if clipped[0] < clipped[1] and clipped[2] < clipped[3]:
            self._cover(clipped)

    def _cover(self, box: Box) -> None:
        held = self._box
        if held is not None:
            if held[0] <= box[0] and box[1] <= held[1] and held[2] <= box[2] and box[3] <= held[3]:
                return
            box = (
                min(held[0], box[0]),
                max(held[1], box[1]),
                min(held[2], box[2]),
                max(held[3], box[3]),
            )
        self._tile = self._compute(box)
        self._box = box

    def full(self) -> NDArray[np.float32]:
        """The whole depth image (H, W), float32 m (computed once)."""
        self._cover((0, self.shape[0], 0, self.shape[1]))
        return self._tile  # type: ignore[return-value]

    def __array__(self, dtype: object = None, copy: bool | None = None) -> NDArray:
        out = self.full()
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, index: object) -> NDArray[np.float32]:
        hit = index_box(index, self.shape)
        if hit is not None:
            v, u, box = hit
            self._cover(box)
            b0, _, c0, _ = self._box  # type: ignore[misc]
            return self._tile[v - b0, u - c0]  # type: ignore[index]
        return self.full()[index]


__all__ = ["DepthRows", "FrameDepth", "StereoNoise"]

"""Metric depth of one rendered frame, read back from GL and converted only where it is read.

The depth stage of the detector reads a few hundred depth pixels near the tag, so a frame's
depth need not be read back and converted in full: :class:`ZBufferDepth` reads back the
window-depth buffer of the smallest rectangle that holds the pixels asked for (or the one
given to :meth:`ZBufferDepth.prefetch`) and converts just those pixels to metres. The values
equal those of a full read-back and conversion, bit for bit.

Rectangles are ``(v0, v1, u0, u1)``: image rows ``v0 <= v < v1`` and columns
``u0 <= u < u1``, top row first (GL's rows run bottom first; the reader handles that).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

#: Image rows and columns ``(v0, v1, u0, u1)``, ends exclusive, top row first.
Box = tuple[int, int, int, int]
#: Reads back the window-depth buffer of a box: float32 (v1 - v0, u1 - u0), bottom row first.
ZReader = Callable[[Box], NDArray[np.float32]]


def index_box(
    index: object, shape: tuple[int, int]
) -> tuple[NDArray[np.intp], NDArray[np.intp], Box] | None:
    """``(v, u, box)`` of an index ``[v, u]`` of integer arrays that lies inside an image of
    ``shape`` (``box = (v0, v1, u0, u1)``, the rows and columns it spans, ends excluded);
    None for any other index (a slice, a mask, an empty or out-of-image one)."""
    if not (isinstance(index, tuple) and len(index) == 2):
        return None
    v, u = (np.asarray(i) for i in index)
    if not (v.dtype.kind in "iu" and u.dtype.kind in "iu" and v.size and u.size):
        return None
    h, w = shape
    v_lo, v_hi, u_lo, u_hi = int(v.min()), int(v.max()), int(u.min()), int(u.max())
    if v_lo < 0 or v_hi >= h or u_lo < 0 or u_hi >= w:
        return None
    return v, u, (v_lo, v_hi + 1, u_lo, u_hi + 1)


class ZBufferDepth:
    """Metric planar depth of one rendered frame, read back and converted where read.

    Indexing with integer pixel arrays ``depth[v, u]`` (top row first) converts only those
    pixels; :meth:`full` (or ``np.asarray(depth)``) converts the whole image once. Both
    give exactly the values of :meth:`RgbdRenderer.render` (float32 m, ``inf`` where
    nothing was hit).

    Args:
        zbuf: The window-depth buffer as read from GL (bottom row first), float32 (H, W),
            kept, not copied; or None to read it back through ``reader`` where needed.
        c: The renderer's reverse-Z constant c of depth = d / (z + c).
        d: The renderer's reverse-Z constant d of depth = d / (z + c) (m).
        shape: ``(H, W)`` of the image (needed without ``zbuf``).
        reader: Reads back the buffer of a box (needed without ``zbuf``); valid until
            :meth:`detach` (the renderer calls it before it draws its next frame).

    Raises:
        ValueError: Neither ``zbuf`` nor both ``shape`` and ``reader`` given.
    """

    def __init__(
        self,
        zbuf: NDArray[np.float32] | None,
        c: float,
        d: float,
        *,
        shape: tuple[int, int] | None = None,
        reader: ZReader | None = None,
    ) -> None:
        if zbuf is None and (shape is None or reader is None):
            raise ValueError("ZBufferDepth needs the z-buffer, or its shape and a reader")
        h, w = (int(x) for x in (zbuf.shape if zbuf is not None else shape))  # type: ignore[union-attr]
        self.shape: tuple[int, int] = (h, w)
        self.dtype = np.dtype(np.float32)
        self._c = c
        self._d = d
        self._reader = reader
        self._full: NDArray[np.float32] | None = None
        #: The part of the z-buffer read back so far, and its box.
        self._tile = zbuf
        self._box: Box | None = None if zbuf is None else (0, h, 0, w)

    @property
    def box(self) -> Box | None:
        """The rectangle of the z-buffer read back so far (None: nothing yet)."""
        return self._box

    def prefetch(self, box: Box) -> None:
        """Read back the z-buffer in ``box`` (clipped to the image) now, with what is
        already held, so that later reads inside it need no further read-back."""
        h, w = self.shape
        v0, v1, u0, u1 = box
        clipped = (max(0, v0), min(h, v1), max(0, u0), min(w, u1))
        if clipped[0] < clipped[1] and clipped[2] < clipped[3]:
            self._cover(clipped)

    def detach(self, reader: ZReader | None = None) -> None:
        """Read back the whole z-buffer and drop the reader (the frame outlives GL's).

        Args:
            reader: Read through this instead of the frame's own reader.
        """
        if self._reader is not None:
            if reader is not None:
                self._reader = reader
            self._cover((0, self.shape[0], 0, self.shape[1]))
            self._reader = None

    def _cover(self, box: Box) -> None:
        """Make the held tile contain ``box`` (inside the image), reading back if needed."""
        held = self._box
        if held is not None and (
            held[0] <= box[0] and box[1] <= held[1] and held[2] <= box[2] and box[3] <= held[3]
        ):
            return
        if held is not None:
            box = (
                min(held[0], box[0]),
                max(held[1], box[1]),
                min(held[2], box[2]),
                max(held[3], box[3]),
            )
        if self._reader is None:
            raise RuntimeError("this frame's depth was not read back and its GL frame is gone")
        self._tile = self._reader(box)
        self._box = box

    def _convert(self, z32: NDArray[np.float32]) -> NDArray[np.float32]:
        z = z32.astype(np.float64)
        with np.errstate(divide="ignore"):
            depth = (self._d / (z + self._c)).astype(np.float32)
        depth[z <= 0.0] = np.inf
        return depth

    def full(self) -> NDArray[np.float32]:
        """The whole depth image (H, W), float32 m, top row first (converted once)."""
        if self._full is None:
            self._cover((0, self.shape[0], 0, self.shape[1]))
            self._full = self._convert(np.flipud(self._tile))
        return self._full

    def __array__(self, dtype: object = None, copy: bool | None = None) -> NDArray:
        out = self.full()
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, index: object) -> NDArray[np.float32]:
        hit = index_box(index, self.shape) if self._full is None else None
        if hit is not None:
            v, u, box = hit
            self._cover(box)
            _, v1, u0, _ = self._box  # type: ignore[misc]
            return self._convert(self._tile[v1 - 1 - v, u - u0])  # type: ignore[index]
        return self.full()[index]

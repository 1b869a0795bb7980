"""Work arrays kept from one frame to the next.

A fresh image-sized array costs page faults on its first write (about 2-5 ms per
megabyte on the 2-core development machine, more than the arithmetic on it), so the
frame formation computes in arrays it keeps. Nothing kept here leaves the formation: the
frame's own images are new arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import DTypeLike, NDArray


class Scratch:
    """Named work arrays, made on first use and again only when the shape or type changes."""

    def __init__(self) -> None:
        self._arrays: dict[str, NDArray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: DTypeLike = np.float32) -> NDArray:
        """The array ``name`` of ``shape`` and ``dtype`` (its values are those left in it)."""
        a = self._arrays.get(name)
        if a is None or a.shape != tuple(shape) or a.dtype != np.dtype(dtype):
            a = self._arrays[name] = np.empty(shape, dtype=dtype)
        return a


__all__ = ["Scratch"]

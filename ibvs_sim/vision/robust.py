"""Small robust-statistics helpers shared by the edge and depth fits."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Index of the next and previous corner of a quadrilateral (cyclic order).
NEXT = np.array([1, 2, 3, 0])
PREV = np.array([3, 0, 1, 2])


def median(a: NDArray) -> float:
    """Median of a non-empty 1-D array (the upper one for even sizes).

    A partition, several times cheaper than ``np.median`` on the few hundred values here.
    """
    k = a.size // 2
    return float(np.partition(a, k)[k])

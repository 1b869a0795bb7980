"""numpy's small-array kernels without their Python wrappers, for the control loop.

``np.linalg.inv``, ``solve`` and ``det`` check shapes and types, pick a signature and set
an error state around one call of their LAPACK gufunc; ``np.clip`` dispatches through
three Python functions to one ufunc. On the 6x6 matrices and 6-vectors of one control
period the wrappers cost several times the arithmetic. These call the same gufuncs and
ufunc with the same signature, so the numbers are the same bit for bit; they are meant for
float64 arrays of the right shapes whose matrices are invertible (damped), which the
callers guarantee. A singular matrix gives non-finite numbers here (a warning), not
``LinAlgError``.
"""

from __future__ import annotations

import numpy as np
from numpy.linalg import _umath_linalg
from numpy.typing import NDArray

_inv = _umath_linalg.inv
_solve1 = _umath_linalg.solve1
_det = _umath_linalg.det

#: ``np.clip(a, lo, hi)`` (the ufunc it calls).
clip = np._core.umath.clip
_and_reduce = np.logical_and.reduce
_or_reduce = np.logical_or.reduce
#: ``a.sum(axis=...)`` and ``a.max(axis=...)``: the reductions those methods call, without
#: their Python wrappers (pass ``axis=None`` for the whole array).
add_reduce = np.add.reduce
max_reduce = np.maximum.reduce


def inv(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.linalg.inv(a)`` of a float64 matrix (n, n) (or a stack of them)."""
    return _inv(a, signature="d->d")


def solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.linalg.solve(a, b)`` of a float64 matrix (n, n) and a vector (n,)."""
    return _solve1(a, b, signature="dd->d")


def det(a: NDArray[np.float64]) -> NDArray[np.float64] | float:
    """``np.linalg.det(a)`` of a float64 matrix (n, n) (or a stack of them)."""
    return _det(a, signature="d->d")


def all_true(a: NDArray[np.bool_]) -> bool:
    """``bool(a.all())`` of a boolean array of any shape."""
    return bool(_and_reduce(a, axis=None))


def any_true(a: NDArray[np.bool_]) -> bool:
    """``bool(a.any())`` of a boolean array of any shape."""
    return bool(_or_reduce(a, axis=None))


__all__ = ["add_reduce", "all_true", "any_true", "clip", "det", "inv", "max_reduce", "solve"]

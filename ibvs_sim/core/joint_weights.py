"""Joint-limit weights of a redundant arm's weighted least-norm joint motion.

The weighted least-norm solution (Chan and Dubey, 1995) of ``J qd = xi`` is

    qd = W^-1 J^T (J W^-1 J^T)^-1 xi,

the joint motion of least ``qd^T W qd``. With ``W = diag(w)`` and

    w_i = 1 + |dH/dq_i|,   H(q) = sum_i (u_i - l_i)^2 / (4 (u_i - q_i) (q_i - l_i)),

(``[l_i, u_i]`` the joint's range) a joint in the middle of its range has weight 1 and
one near either end a weight that grows without bound, so the other joints take over its
share of the twist before it gets there. ``H`` is Tsai's joint-range criterion; its
gradient is

    dH/dq_i = (u_i - l_i)^2 (2 q_i - u_i - l_i) / (4 (u_i - q_i)^2 (q_i - l_i)^2).

On a six-joint arm the twist fixes ``qd`` and the weights change nothing; the plants use
them on redundant arms only. Units: rad; the weights are dimensionless.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core import small_linalg
from ibvs_sim.core.errors import ConfigError

#: Smallest distance (rad) to a range end used in the gradient, so that a joint at (or
#: numerically past) its end keeps a large, finite weight.
MIN_DISTANCE_RAD = 1e-3


class JointLimitWeights:
    """``w(q)`` (n,) of the module docstring for joints with ranges ``[lower, upper]``.

    Args:
        lower: Lower ends (n,) rad (``-inf``: unlimited; weight 1).
        upper: Upper ends (n,) rad.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
        if lo.shape != hi.shape or np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(hi <= lo):
            raise ConfigError(f"joint ranges must be (n,) lower < upper, got {lo} and {hi}")
        self.limited = np.isfinite(lo) & np.isfinite(hi)
        self.lower = np.where(self.limited, lo, 0.0)
        self.upper = np.where(self.limited, hi, 1.0)
        self._span2 = (self.upper - self.lower) ** 2

    def criterion(self, q: ArrayLike) -> float:
        """``H(q)``, the joint-range criterion (dimensionless): 1 per limited joint at
        the middle of its range, growing without bound toward either end."""
        q = np.asarray(q, dtype=float)
        du = np.maximum(self.upper - q, MIN_DISTANCE_RAD)
        dl = np.maximum(q - self.lower, MIN_DISTANCE_RAD)
        return float(np.sum(np.where(self.limited, self._span2 / (4.0 * du * dl), 0.0)))

    def gradient(self, q: ArrayLike) -> NDArray[np.float64]:
        """``dH/dq`` (n,) per rad."""
        q = np.asarray(q, dtype=float)
        du = np.maximum(self.upper - q, MIN_DISTANCE_RAD)
        dl = np.maximum(q - self.lower, MIN_DISTANCE_RAD)
        g = self._span2 * (dl - du) / (4.0 * du**2 * dl**2)
        return np.where(self.limited, g, 0.0)

    def __call__(self, q: ArrayLike) -> NDArray[np.float64]:
        """The weights ``w(q) = 1 + |dH/dq|`` (n,), at least 1."""
        return 1.0 + np.abs(self.gradient(q))


def weighted_inverse(
    J: NDArray[np.float64], weights: NDArray[np.float64], damping: float = 1e-6
) -> NDArray[np.float64]:
    """``W^-1 J^T (J W^-1 J^T + d^2 I)^-1`` (n, m): the weighted least-norm map from a
    twist (m,) to joint velocities (n,) (``d``: ``damping``, keeps it finite at a
    singularity; ``W = diag(weights)``)."""
    JWi = J.T / weights[:, None]  # W^-1 J^T
    A = J @ JWi
    A[np.diag_indices_from(A)] += damping**2
    return JWi @ small_linalg.inv(A)


__all__ = ["MIN_DISTANCE_RAD", "JointLimitWeights", "weighted_inverse"]

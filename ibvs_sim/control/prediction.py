"""Output prediction over the horizon for the successively linearized IBVS model.

Two forms of the same prediction ``Y = F_k x(k) + G_k u(k-1) + Phi_k U + Gamma_k``
(Eq. 13-14, ``Y`` stacking ``y(k+1|k) .. y(k+Np|k)``, ``U`` stacking ``du(k) .. du(k+Nc-1)``):

* :func:`prediction_matrices`: the paper's matrices from any discrete model
  ``(A_k, B_k, M_k)``, dense; the reference form.
* :class:`HorizonPredictor`: the fast form used by the controllers. With the
  linearization at ``(x(k), u(k-1))`` the affine term is ``K = -A_J x(k)``, which gives
  ``x(k+i) = x(k) + Psi_i B_J u`` for a twist held over ``i`` periods, with
  ``Psi_i = int_0^{i Ts} e^{A_J t} dt``. Hence ``G_k`` stacks ``C Psi_i B_J``, the free
  response is ``y(k) + (G_k u(k-1))_i`` and ``Phi_k`` is block Toeplitz in the same blocks.
  Everything is computed per point on 2x2 (or 3x3) blocks.
"""

from __future__ import annotations

import functools
from math import factorial

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.small_linalg import add_reduce, max_reduce

#: Series used for ``Psi_i`` over the whole horizon when ``||A_J||_1 Np Ts`` is at most this.
_HORIZON_SERIES_MAX_NORM = 1.0
_HORIZON_SERIES_ORDER = 18  # truncation 1/19! < 1e-17 at the largest norm
#: Series used for one period when ``||A_J||_1 Ts`` is at most this (else scipy's expm).
_STEP_SERIES_MAX_NORM = 0.5
_STEP_SERIES_ORDER = 13  # truncation 0.5^14/14! < 1e-15


def prediction_matrices(
    A_k: ArrayLike,
    B_k: ArrayLike,
    M_k: ArrayLike,
    Np: int,
    Nc: int,
    C: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Prediction matrices of Eq. 14 for a discrete model ``x+ = A_k x + B_k u + M_k``.

    Args:
        A_k: State matrix (n, n).
        B_k: Input matrix (n, m).
        M_k: Affine term (n,) (``D_k`` of Eq. 13).
        Np: Prediction horizon (>= 1).
        Nc: Control horizon (1 <= Nc <= Np); ``du`` is zero beyond it (Eq. 12).
        C: Output matrix (ny, n); identity when None.

    Returns:
        ``F`` (ny Np, n), ``G`` (ny Np, m), ``Phi`` (ny Np, m Nc) and ``Gamma`` (ny Np,)
        (the affine column, i.e. the paper's ``Gamma_k`` applied to the stacked ``D_k``).
    """
    Np, Nc = _check_horizons(Np, Nc)
    A = np.asarray(A_k, dtype=float)
    B = np.asarray(B_k, dtype=float)
    Md = np.asarray(M_k, dtype=float).reshape(-1)
    n, m = B.shape
    Cm = np.eye(n) if C is None else np.asarray(C, dtype=float)
    ny = Cm.shape[0]
    powers = [np.eye(n)]
    for _ in range(Np):
        powers.append(powers[-1] @ A)
    # S[i] = sum_{j<i} A^j, so that Theta(i, n) = S[i - n] B.
    S = [np.zeros((n, n))]
    for i in range(1, Np + 1):
        S.append(S[-1] + powers[i - 1])
    F = np.vstack([Cm @ powers[i] for i in range(1, Np + 1)])
    G = np.vstack([Cm @ S[i] @ B for i in range(1, Np + 1)])
    Gamma = np.concatenate([Cm @ S[i] @ Md for i in range(1, Np + 1)])
    Phi = np.zeros((ny * Np, m * Nc))
    for i in range(1, Np + 1):
        for j in range(min(i, Nc)):
            Phi[(i - 1) * ny : i * ny, j * m : (j + 1) * m] = Cm @ S[i - j] @ B
    return F, G, Phi, Gamma


def stack_phi(G_steps: ArrayLike, Nc: int) -> NDArray[np.float64]:
    """Block-Toeplitz ``Phi`` (ny Np, m Nc) from the per-step blocks ``G_steps`` (Np, ny, m).

    ``Phi(i, n) = G_steps[i - n - 1]`` for ``i > n`` (block indices from 1 for ``i``).
    """
    G = np.asarray(G_steps, dtype=float)
    Np, ny, m = G.shape
    if Nc == 1:
        return G.reshape(Np * ny, m)
    Phi = np.zeros((Np, ny, Nc, m))
    for j in range(Nc):
        Phi[j:, :, j, :] = G[: Np - j]
    return Phi.reshape(Np * ny, Nc * m)


def _check_horizons(Np: int, Nc: int) -> tuple[int, int]:
    if int(Np) != Np or Np < 1:
        raise ConfigError(f"Np={Np!r} must be an integer >= 1")
    if int(Nc) != Nc or not 1 <= Nc <= Np:
        raise ConfigError(f"Nc={Nc!r} must be an integer with 1 <= Nc <= Np={Np}")
    return int(Np), int(Nc)


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.flags.writeable = False
    return a


@functools.cache
def _eye(b: int) -> NDArray[np.float64]:
    """``np.eye(b)``, made once per size (read only)."""
    return _frozen(np.eye(b))


@functools.cache
def _ones(n: int) -> NDArray[np.float64]:
    """``np.ones(n)``, made once per size (read only)."""
    return _frozen(np.ones(n))


def _batched_powers(X: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """``[I, X, X^2, ..., X^(count-1)]`` (count, N, b, b) by repeated doubling."""
    n, b, _ = X.shape
    P = np.empty((count, n, b, b))
    P[0] = _eye(b)
    if count == 1:
        return P
    P[1] = X
    have = 2
    while have < count:
        new = min(have - 1, count - have)
        # X^j X^(have-1) = X^(j + have - 1) for j = 1..new
        P[have : have + new] = P[1 : 1 + new] @ P[have - 1]
        have += new
    return P


class _FastJacobians:
    """Per-point Jacobian blocks as ``phi @ coefficients`` (fewer array operations).

    Every entry of ``A_J`` and ``B_J`` is a polynomial in ``(ub, vb, 1/Z, Z)``, linear in
    the twist, so both come from one feature row ``phi`` per point and constant tables.
    The depth coordinate of the propagated state is ``zeta = sigma Z`` (``sigma = fx``),
    which keeps the block entries of like magnitude.
    """

    def __init__(self, k: Intrinsics, propagate_depth: bool) -> None:
        fx, fy = k.fx, k.fy
        self.cx, self.cy = k.cx, k.cy
        self.propagate_depth = propagate_depth
        self.sigma = sig = fx
        nb = 3 if propagate_depth else 2
        nphi = 15 if propagate_depth else 9
        self.nb = nb
        L = np.zeros((nphi, nb, 6))
        T = np.zeros((6, nphi, nb, nb))
        # phi: 0 one, 1 iz, 2 ub, 3 vb, 4 ub iz, 5 vb iz, 6 ub vb, 7 ub^2, 8 vb^2,
        #      9 iz^2, 10 ub iz^2, 11 vb iz^2, 12 Z, 13 ub Z, 14 vb Z
        L[1, 0, 0] = -fx
        L[4, 0, 2] = 1.0
        L[6, 0, 3] = 1.0 / fy
        L[0, 0, 4] = -fx
        L[7, 0, 4] = -1.0 / fx
        L[3, 0, 5] = fx / fy
        L[1, 1, 1] = -fy
        L[5, 1, 2] = 1.0
        L[0, 1, 3] = fy
        L[8, 1, 3] = 1.0 / fy
        L[6, 1, 4] = -1.0 / fx
        L[2, 1, 5] = -fy / fx
        T[2, 1, 0, 0] = 1.0
        T[3, 3, 0, 0] = 1.0 / fy
        T[4, 2, 0, 0] = -2.0 / fx
        T[3, 2, 0, 1] = 1.0 / fy
        T[5, 0, 0, 1] = fx / fy
        T[4, 3, 1, 0] = -1.0 / fx
        T[5, 0, 1, 0] = -fy / fx
        T[2, 1, 1, 1] = 1.0
        T[3, 3, 1, 1] = 2.0 / fy
        T[4, 2, 1, 1] = -1.0 / fx
        if propagate_depth:
            L[0, 2, 2] = -sig
            L[14, 2, 3] = -sig / fy
            L[13, 2, 4] = sig / fx
            T[0, 9, 0, 2] = fx / sig
            T[2, 10, 0, 2] = -1.0 / sig
            T[1, 9, 1, 2] = fy / sig
            T[2, 11, 1, 2] = -1.0 / sig
            T[4, 12, 2, 0] = sig / fx
            T[3, 12, 2, 1] = -sig / fy
            T[4, 2, 2, 2] = 1.0 / fx
            T[3, 3, 2, 2] = -1.0 / fy
        self._L = L.reshape(nphi, nb * 6)
        self._T = T.reshape(6, nphi * nb * nb)
        self._nphi = nphi

    def __call__(
        self, p: NDArray[np.float64], Z: NDArray[np.float64], u: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Blocks ``A`` (N, nb, nb) and ``B`` (N, nb, 6) in the scaled state."""
        n = p.shape[0]
        nb = self.nb
        ub = p[:, 0] - self.cx
        vb = p[:, 1] - self.cy
        iz = 1.0 / Z
        if self.propagate_depth:
            iz2 = iz * iz
            cols = (_ones(n), iz, ub, vb, ub * iz, vb * iz, ub * vb, ub * ub, vb * vb)
            cols += (iz2, ub * iz2, vb * iz2, Z, ub * Z, vb * Z)
        else:
            cols = (_ones(n), iz, ub, vb, ub * iz, vb * iz, ub * vb, ub * ub, vb * vb)
        phi = np.array(cols).T  # (N, nphi)
        B = (phi @ self._L).reshape(n, nb, 6)
        A = (phi @ (u @ self._T).reshape(self._nphi, nb * nb)).reshape(n, nb, nb)
        return A, B


class HorizonPredictor:
    """Fast horizon prediction of the features for the linearized model.

    Built once per controller (it holds the series coefficients and Jacobian tables);
    :meth:`predict` is called every step.

    Args:
        intrinsics: Camera intrinsics.
        Ts: Sample time (s).
        Np: Prediction horizon (steps).
        propagate_depth: Predict with the depth-propagating state ``(u, v, Z)`` per point
            instead of holding the measured depths fixed.
    """

    def __init__(
        self, intrinsics: Intrinsics, Ts: float, Np: int, *, propagate_depth: bool = False
    ) -> None:
        if not (np.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"Ts={Ts!r} must be a positive, finite sample time in seconds")
        _check_horizons(Np, 1)
        self.intrinsics = intrinsics
        self.Ts = float(Ts)
        self.Np = int(Np)
        self.propagate_depth = bool(propagate_depth)
        self._jac = _FastJacobians(intrinsics, self.propagate_depth)
        self._nb = self._jac.nb
        self._eye = np.eye(self._nb)
        # Psi_i = sum_k A^k t_i^(k+1) / (k+1)!  for t_i = i Ts, i = 1..Np
        t = self.Ts * np.arange(1, self.Np + 1)
        K = _HORIZON_SERIES_ORDER
        self._hcoef = np.array(
            [[ti ** (k + 1) / factorial(k + 1) for k in range(K + 1)] for ti in t]
        )
        # sum_k X^k / (k+1)!  with X = A Ts (one period)
        self._scoef = np.array([1.0 / factorial(k + 1) for k in range(_STEP_SERIES_ORDER + 1)])
        #: Which evaluation the last call used: "horizon-series", "step-series" or "expm".
        self.last_path = ""

    def one_step(
        self, A_blocks: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``e^{A Ts}`` and ``int_0^Ts e^{A t} dt`` (N, nb, nb) of blocks ``A`` (N, nb, nb)."""
        Ts = self.Ts
        X = A_blocks * Ts
        if float(max_reduce(add_reduce(np.abs(X), axis=1), axis=None)) <= _STEP_SERIES_MAX_NORM:
            P = _batched_powers(X, _STEP_SERIES_ORDER + 1)
            S = (self._scoef @ P.reshape(P.shape[0], -1)).reshape(X.shape)
            return self._eye + X @ S, Ts * S
        return self._expm_step(A_blocks)

    def horizon_integrals(
        self, A_blocks: NDArray[np.float64], *, force: str | None = None
    ) -> NDArray[np.float64]:
        """``Psi_i = int_0^{i Ts} e^{A t} dt`` (Np, N, nb, nb) for ``i = 1..Np``.

        Args:
            A_blocks: Per-point blocks (N, nb, nb), 1/s.
            force: ``"horizon-series"``, ``"step-series"`` or ``"expm"`` to choose the
                evaluation (tests); by default the cheapest accurate one.
        """
        norm = float(max_reduce(add_reduce(np.abs(A_blocks), axis=1), axis=None)) * self.Ts
        path = force
        if path is None:
            if norm * self.Np <= _HORIZON_SERIES_MAX_NORM:
                path = "horizon-series"
            elif norm <= _STEP_SERIES_MAX_NORM:
                path = "step-series"
            else:
                path = "expm"
        self.last_path = path
        shape = A_blocks.shape
        if path == "horizon-series":
            P = _batched_powers(A_blocks, _HORIZON_SERIES_ORDER + 1)
            return (self._hcoef @ P.reshape(P.shape[0], -1)).reshape((self.Np, *shape))
        if path == "step-series":
            Ad, Psi1 = self.one_step(A_blocks)
        elif path == "expm":
            Ad, Psi1 = self._expm_step(A_blocks)
        else:
            raise ConfigError(
                f"force={force!r}; allowed: None, 'horizon-series', 'step-series', 'expm'"
            )
        Q = _batched_powers(Ad, self.Np)  # Ad^0 .. Ad^(Np-1)
        return np.cumsum(Q, axis=0) @ Psi1

    def _expm_step(
        self, A_blocks: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact one-period blocks by scipy's ``expm`` of ``[[A Ts, I Ts], [0, 0]]``."""
        nb = A_blocks.shape[1]
        Ad = np.empty_like(A_blocks)
        Psi1 = np.empty_like(A_blocks)
        aug = np.zeros((2 * nb, 2 * nb))
        aug[:nb, nb:] = self.Ts * np.eye(nb)
        for i in range(A_blocks.shape[0]):
            aug[:nb, :nb] = A_blocks[i] * self.Ts
            E = scipy.linalg.expm(aug)
            Ad[i] = E[:nb, :nb]
            Psi1[i] = E[:nb, nb:]
        return Ad, Psi1

    def predict(
        self,
        points_px: NDArray[np.float64],
        depths: NDArray[np.float64],
        u_prev: NDArray[np.float64],
        *,
        force: str | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Step responses and free response of the features over the horizon.

        Args:
            points_px: Current features (N, 2), px (validated by the caller).
            depths: Current depths (N,), m, all > 0.
            u_prev: Previous twist ``u(k-1)`` (6,), the linearization point.
            force: Evaluation path (see :meth:`horizon_integrals`); None picks one.

        Returns:
            ``G`` (Np, 2N, 6): ``G[i-1] = C Psi_i B_J``, the feature change after ``i``
            periods per unit of twist held constant; and ``Y0`` (Np, 2N): the predicted
            features when ``u(k-1)`` is held (``du = 0``), px.
        """
        n = points_px.shape[0]
        A, B = self._jac(points_px, depths, u_prev)
        Psi = self.horizon_integrals(A, force=force)  # (Np, N, nb, nb)
        G = (Psi[:, :, :2, :] @ B).reshape(self.Np, 2 * n, 6)
        Y0 = points_px.reshape(-1) + G @ u_prev
        return G, Y0

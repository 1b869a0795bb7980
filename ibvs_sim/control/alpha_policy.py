"""Sources of the MPC's input weight ``alpha``: fixed (MPC-L, MPC-H) or scheduled (FAMPC).

A policy maps the predicted error level ``S(k)`` (px, Eq. 22) to ``(alpha, M)``, with
``M = |S(k) - S(k-1)| / Ts`` (px/s) its rate; the fuzzy schedule is
:class:`ibvs_sim.control.fampc.FuzzyAlpha`.
"""

from __future__ import annotations

import abc
import math

from ibvs_sim.core.errors import ConfigError


class AlphaPolicy(abc.ABC):
    """Source of the input weight ``alpha`` from the predicted error level ``S`` (px)."""

    def __init__(self, Ts: float) -> None:
        self.Ts = float(Ts)
        self._s_prev = math.nan

    def reset(self) -> None:
        """Forget the previous error level."""
        self._s_prev = math.nan

    def rate(self, S: float) -> float:
        """``M = |S(k) - S(k-1)| / Ts`` (px/s), 0 on the first call; remembers ``S``."""
        M = 0.0 if math.isnan(self._s_prev) else abs(S - self._s_prev) / self.Ts
        self._s_prev = S
        return M

    @abc.abstractmethod
    def __call__(self, S: float) -> tuple[float, float]:
        """``(alpha, M)`` for the current error level."""


class FixedAlpha(AlphaPolicy):
    """A constant ``alpha`` (MPC-L, MPC-H); ``M`` is still reported."""

    def __init__(self, alpha: float, Ts: float) -> None:
        super().__init__(Ts)
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ConfigError(f"alpha={alpha!r} must be a finite number >= 0")
        self.alpha = float(alpha)

    def __call__(self, S: float) -> tuple[float, float]:
        return self.alpha, self.rate(S)


__all__ = ["AlphaPolicy", "FixedAlpha"]

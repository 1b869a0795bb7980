"""Fuzzy adaptive MPC: the linear MPC with ``alpha`` scheduled by the fuzzy system."""

from __future__ import annotations

from ibvs_sim.control.alpha_policy import AlphaPolicy, FixedAlpha
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.fuzzy import FuzzyAlphaTable, FuzzyScheduler
from ibvs_sim.control.mpc import LinearMPC
from ibvs_sim.core.camera import Intrinsics


class FuzzyAlpha(AlphaPolicy):
    """``alpha`` from Table 1 given ``S(k)`` and ``M(k)`` (see :class:`FuzzyScheduler`)."""

    def __init__(self, config: ControllerConfig, table: FuzzyAlphaTable | None = None) -> None:
        super().__init__(config.Ts)
        self.scheduler = FuzzyScheduler(config, table)

    def reset(self) -> None:
        super().reset()
        self.scheduler.reset()

    def __call__(self, S: float) -> tuple[float, float]:
        alpha, M, _, _ = self.scheduler.update(S)
        return alpha, M


class FuzzyAdaptiveMPC(LinearMPC):
    """FAMPC: linear MPC whose input weight follows the fuzzy schedule every step."""

    name = "fampc"
    #: Its weight follows the fuzzy (S, M) surface (plots draw it).
    has_alpha_surface = True

    def __init__(
        self, config: ControllerConfig, intrinsics: Intrinsics, *, n_points: int = 4
    ) -> None:
        super().__init__(config, intrinsics, FuzzyAlpha(config), n_points=n_points)


def mpc_low(config: ControllerConfig, intrinsics: Intrinsics, *, n_points: int = 4) -> LinearMPC:
    """MPC-L: the linear MPC with the fixed low weight ``config.alpha_low``."""
    return LinearMPC(
        config, intrinsics, FixedAlpha(config.alpha_low, config.Ts), name="mpc-l", n_points=n_points
    )


def mpc_high(config: ControllerConfig, intrinsics: Intrinsics, *, n_points: int = 4) -> LinearMPC:
    """MPC-H: the linear MPC with the fixed high weight ``config.alpha_high``."""
    return LinearMPC(
        config,
        intrinsics,
        FixedAlpha(config.alpha_high, config.Ts),
        name="mpc-h",
        n_points=n_points,
    )

"""The step every predictive controller takes, once (a template method).

Each control period a predictive controller (the linear MPCs, the NMPC), like every
built-in controller (:meth:`~ibvs_sim.control.base.Controller.step`):

1. parses the measurement (:meth:`~ibvs_sim.control.base.Controller._parse`);
2. carries it forward to the current step and feeds a moving target's image motion
   forward (delay compensation and feed-forward,
   :meth:`~ibvs_sim.control.base.Controller._feedforward_step`); an unusable one gives
   the safe fallback;

and then, in :meth:`PredictiveController._command` (the measurement as a
:class:`~ibvs_sim.control.step_input.StepInput`):

3. predicts the free response (the features with ``u(k-1)`` held), ``Y0``;
4. evaluates the error level ``S(k)`` of Eq. 22 on it and asks its policy for ``alpha``;
5. solves its problem (unless a solver fault is injected), with the arm's joint rows;
6. clips the first move into the speed and velocity-change bounds (solver tolerance) and
   commits it with the prediction under the applied command.

Subclasses fill in steps 3 and 5 and how they predict under a command
(:meth:`PredictiveController._free_response`, :meth:`~PredictiveController._solve`,
:meth:`~PredictiveController._predicted`, :meth:`~PredictiveController._fallback_prediction`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.alpha_policy import AlphaPolicy
from ibvs_sim.control.base import Controller
from ibvs_sim.control.output import INJECTED_FAILURE, ControlOutput
from ibvs_sim.control.step_input import StepInput
from ibvs_sim.core.small_linalg import add_reduce

#: The problems' output bounds sit this far inside the nominal ones (px): more than the
#: solvers' primal tolerance, and room for the small slack an inexact penalty may leave.
OUTPUT_MARGIN_PX = 0.1
#: Room above the least violation when the slack is capped and the problem solved again (px).
SLACK_CAP_PX = 0.03


@dataclass
class FreeResponse:
    """The prediction with ``u(k-1)`` held: ``Y0`` (Np, 2N) px, and what the subclass needs
    again to solve and predict (the linearization, the state)."""

    Y0: NDArray[np.float64]
    data: Any = None


@dataclass(frozen=True)
class Solution:
    """A solve's result: ``x = [z; eps]`` (None when it failed), its status, iterations."""

    x: NDArray[np.float64] | None
    status: str
    iterations: int

    @property
    def ok(self) -> bool:
        """Whether there is a solution to apply."""
        return self.x is not None


class PredictiveController(Controller):
    """A controller that predicts the features over ``Np`` steps and optimizes ``Nc`` moves.

    The decision variables are ``z = du / du_max`` (6 Nc, dimensionless) and the
    output-bound slack ``eps`` (px).
    """

    solves_online = True
    wants_arm = True
    uses_feedforward = True
    compensates_latency = True
    Np: int
    Nc: int
    alpha_policy: AlphaPolicy

    def _command(self, s: StepInput) -> ControlOutput:
        """One step after the measurement (see the module docstring)."""
        t0, ref = s.t0, s.ref
        free = self._free_response(s.p, s.Z, s.d)
        S = float(add_reduce(np.abs(ref - free.Y0), axis=None)) / self.Np
        alpha, M = self.alpha_policy(S)
        if self._solver_fault_active():
            self._forget_solver()
            return self._fallback(t0, INJECTED_FAILURE, free, alpha, S, M)
        sol = self._solve(free, s, alpha)
        if sol.x is None:
            return self._fallback(t0, sol.status, free, alpha, S, M, sol.iterations)
        x = sol.x
        up = self._u_prev
        # violation of the nominal bounds (the problem's bounds sit the margin inside them)
        slack = max(0.0, float(x[6 * self.Nc]) - OUTPUT_MARGIN_PX)
        u_cmd, clip = self._clip_command(up + self._du_max * x[:6])
        predicted = self._predicted(free, u_cmd, x)
        return self._commit(
            u_cmd, "solved", t0, predicted, alpha, S, M, slack, sol.status, sol.iterations, clip
        )

    def _fallback(
        self,
        t0: float,
        reason: str,
        free: FreeResponse | None,
        alpha: float,
        S: float,
        M: float,
        iterations: int = 0,
    ) -> ControlOutput:
        """The safe fallback, with the prediction under it when there is a free response."""
        predict = None if free is None else self._fallback_prediction(free)
        return self._fallback_output(
            t0, reason, predict, (self.Np, 2 * self.n_points), alpha, S, M, iterations
        )

    @abc.abstractmethod
    def _free_response(
        self, p: NDArray[np.float64], Z: NDArray[np.float64], d: NDArray[np.float64] | None
    ) -> FreeResponse:
        """The features over the horizon with ``u(k-1)`` held, from the current features
        (N, 2) px, depths (N,) m and the target-induced feature velocity ``d`` (2N,) px/s."""

    @abc.abstractmethod
    def _solve(self, free: FreeResponse, s: StepInput, alpha: float) -> Solution:
        """Solve this step's problem for the reference ``s.ref`` (Np, 2N) px; on failure
        return ``Solution(None, reason, iterations)`` with the solver's state forgotten."""

    @abc.abstractmethod
    def _predicted(
        self, free: FreeResponse, u_cmd: NDArray[np.float64], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The prediction (Np, 2N) px under the applied first move ``u_cmd`` (6,) and the
        solution's later moves ``x``."""

    @abc.abstractmethod
    def _fallback_prediction(
        self, free: FreeResponse
    ) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
        """The prediction (Np, 2N) px as a function of the command ``u(k)`` (6,), later
        moves zero."""

    @abc.abstractmethod
    def _forget_solver(self) -> None:
        """Drop warm starts (a failed or faulted solve must not seed the next one)."""


__all__ = ["OUTPUT_MARGIN_PX", "SLACK_CAP_PX", "FreeResponse", "PredictiveController", "Solution"]

"""Camera twist -> joint velocities with mink, singularity-aware (manipulability term).

The IK solves, at each control step, the QP (in joint velocities ``qd``, rad/s)

    min  1/2 * lam * ||J(q) qd - xi||^2  +  1/2 * mu(q) * ||qd||^2  -  w(q) * grad M(q) . qd
    s.t. joint velocity limits, joint position limits (one step ahead)

where ``J`` is the body Jacobian of the camera frame (6 x nv, OpenCV camera frame),
``xi`` the commanded camera twist ``[v; w]`` in that frame, and
``M(q) = sqrt(det(J J^T))`` the manipulability. The term's weight is
``w(q) = weight * a(q)^2`` with the activation ``a(q) = max(0, 1 - M / m_threshold)``:
zero away from singularities, so a reachable twist is tracked exactly there, and growing
as the arm nears one, where it pulls the motion toward better-conditioned configurations.
The damping ``mu(q) = damping_max * a(q)^2`` is gated the same way (damped least squares
near singularities only): without it the linear term, facing an almost singular
Hessian, would drive the joints from one velocity limit to the other. mink works in displacements
``dq = qd * dt``; the objective above is scaled by ``dt^2`` to match.

The solver keeps its own ``MjData`` (inside ``mink.Configuration``), never the simulation's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from mink.tasks import BaseTask, Objective
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.errors import ConfigError


@dataclass(frozen=True)
class IkConfig:
    """IK settings.

    Attributes:
        tracking_gain: ``lam``, weight of the twist-tracking residual (dimensionless).
        manipulability_weight: ``weight`` of the manipulability gradient term.
        manipulability_threshold: ``m_threshold``: below it the term is active.
        damping: Constant Levenberg-Marquardt damping (keeps the QP strictly convex).
        damping_max: Extra damping ``mu`` at a singularity (same units as ``lam``).
        position_limit_gain: mink's configuration-limit gain in (0, 1].
        solver: qpsolvers backend.
        fd_step: Finite-difference step (rad) of the manipulability gradient.
    """

    tracking_gain: float = 1.0
    manipulability_weight: float = 20.0
    manipulability_threshold: float = 0.005
    damping: float = 1e-9
    damping_max: float = 1.0
    position_limit_gain: float = 0.95
    solver: str = "daqp"
    fd_step: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("tracking_gain", "manipulability_threshold", "fd_step"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ConfigError(f"ik.{name}={v!r} must be a positive number")
        if not np.isfinite(self.damping_max) or self.damping_max < 0:
            raise ConfigError(f"ik.damping_max={self.damping_max!r} must be >= 0")
        if not np.isfinite(self.manipulability_weight) or self.manipulability_weight < 0:
            raise ConfigError(
                f"ik.manipulability_weight={self.manipulability_weight!r} must be >= 0"
            )
        if not 0 < self.position_limit_gain <= 1:
            raise ConfigError(
                f"ik.position_limit_gain={self.position_limit_gain!r} must be in (0, 1]"
            )


def site_body_jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, site_id: int
) -> NDArray[np.float64]:
    """Body Jacobian (6, nv) of a site: ``[v; w]`` in the site's own frame per unit qd."""
    jp = np.empty((3, model.nv))
    jr = np.empty((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, site_id)
    R = data.site_xmat[site_id].reshape(3, 3)
    return np.vstack([R.T @ jp, R.T @ jr])


def manipulability(J: ArrayLike) -> float:
    """Yoshikawa manipulability ``sqrt(det(J J^T))`` of a Jacobian (m, n), m <= n."""
    J = np.asarray(J, dtype=float)
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


class _TwistTask(mink.Task):
    """Track a body twist of a site over one step: error ``-xi dt``, Jacobian the body one."""

    def __init__(self, site: str, cost: float) -> None:
        super().__init__(cost=np.full(6, np.sqrt(cost)), gain=1.0)
        self.site = site
        self.displacement = np.zeros(6)  # xi * dt, body frame

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return -self.displacement

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return configuration.get_frame_jacobian(self.site, "site")


class _LinearTerm(BaseTask):
    """A linear objective ``c . dq`` (no Hessian)."""

    def __init__(self, nv: int) -> None:
        self.c = np.zeros(nv)
        self._H = np.zeros((nv, nv))

    def compute_qp_objective(self, configuration: mink.Configuration) -> Objective:
        return Objective(self._H, self.c)


class CameraTwistIK:
    """Joint velocities that realise a camera twist, with limits and singularity avoidance.

    Args:
        model: Robot model (the IK makes its own ``MjData``).
        site: Site whose frame is the OpenCV camera frame.
        velocity_limits: Joint name -> speed limit (rad/s).
        config: IK settings.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        velocity_limits: Mapping[str, float],
        config: IkConfig | None = None,
    ) -> None:
        self.config = config or IkConfig()
        self.model = model
        self.site = site
        self.site_id = model.site(site).id
        self.configuration = mink.Configuration(model)
        self._fd_data = mujoco.MjData(model)
        self._twist = _TwistTask(site, self.config.tracking_gain)
        self._manip = _LinearTerm(model.nv)
        self.limits = [
            mink.ConfigurationLimit(model, gain=self.config.position_limit_gain),
            mink.VelocityLimit(model, dict(velocity_limits)),
        ]
        self._vmax = np.full(model.nv, np.inf)
        for name, vmax in velocity_limits.items():
            self._vmax[model.joint(name).dofadr[0]] = vmax
        self.last_manipulability = float("nan")
        self.last_term_weight = 0.0

    def _manipulability_at(self, q: NDArray[np.float64]) -> float:
        d = self._fd_data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        return manipulability(site_body_jacobian(self.model, d, self.site_id))

    def manipulability_gradient(self, q: ArrayLike, m0: float | None = None) -> NDArray[np.float64]:
        """Gradient (nv,) of ``M`` at ``q`` by forward finite differences (``m0 = M(q)``)."""
        q = np.asarray(q, dtype=float)
        m0 = self._manipulability_at(q) if m0 is None else m0
        h = self.config.fd_step
        grad = np.empty(self.model.nv)
        for i in range(self.model.nv):
            qq = q.copy()
            qq[i] += h
            grad[i] = (self._manipulability_at(qq) - m0) / h
        return grad

    def manipulability_and_gradient(self, q: ArrayLike) -> tuple[float, NDArray[np.float64]]:
        """``M(q)`` and its gradient (nv,) by forward finite differences."""
        q = np.asarray(q, dtype=float)
        m0 = self._manipulability_at(q)
        return m0, self.manipulability_gradient(q, m0)

    def solve(self, q: ArrayLike, xi_cv: ArrayLike, dt: float) -> NDArray[np.float64]:
        """Joint velocities (nv,) rad/s for the camera twist ``xi_cv`` held over ``dt`` s.

        Args:
            q: Current joint positions (nq,), rad.
            xi_cv: Camera twist ``[v; w]`` (6,) in the OpenCV camera frame, m/s and rad/s.
            dt: Control period (s).
        """
        q = np.asarray(q, dtype=float)
        xi = np.asarray(xi_cv, dtype=float)
        self.configuration.update(q)
        self._twist.displacement = xi * dt
        # M from the Jacobian mink already has at q; its gradient only where the term acts
        m = manipulability(self.configuration.get_frame_jacobian(self.site, "site"))
        act = max(0.0, 1.0 - m / self.config.manipulability_threshold)
        w = self.config.manipulability_weight * act**2
        self.last_manipulability = m
        self.last_term_weight = w
        if w > 0:
            self._manip.c = -w * dt * self.manipulability_gradient(q, m)
        mu = self.config.damping + self.config.damping_max * act**2
        tasks: list[BaseTask] = [self._twist]
        if w > 0:
            tasks.append(self._manip)
        qd = mink.solve_ik(
            self.configuration,
            tasks,
            dt,
            solver=self.config.solver,
            damping=mu,
            limits=self.limits,
            safety_break=False,
        )
        # The QP meets the limits to solver precision; make them exact.
        return np.clip(qd, -self._vmax, self._vmax)

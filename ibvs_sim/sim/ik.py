"""Camera twist -> joint velocities with mink, singularity-aware (manipulability term).

The IK solves, at each control step, the QP (in joint velocities ``qd``, rad/s)

    min  1/2 * lam * ||J(q) qd - xi||^2  +  1/2 * mu(q) * ||qd||^2  -  w(q) * grad M(q) . qd
    s.t. joint position limits (one step ahead)

where ``J`` is the body Jacobian of the camera frame (6 x nv, OpenCV camera frame),
``xi`` the commanded camera twist ``[v; w]`` in that frame, and
``M(q) = sqrt(det(J J^T))`` the manipulability. The term's weight is
``w(q) = weight * a(q)^2`` with the activation ``a(q) = max(0, 1 - M / m_threshold)``:
zero away from singularities, so a reachable twist is tracked exactly there, and growing
as the arm nears one, where it pulls the motion toward better-conditioned configurations.
The damping ``mu(q) = damping_max * a(q)^2`` is gated the same way (damped least squares
near singularities only): without it the linear term, facing an almost singular
Hessian, would drive the joints from one velocity limit to the other. Both gates are
``a^2``: continuous with a continuous slope at the threshold, so the joint velocities do
not jump when the terms switch on. mink works in displacements ``dq = qd * dt``; the
objective above is scaled by ``dt^2`` to match.

The joint speed limits and the joint acceleration limits (``|qd - qd_prev| <= a_max``
over one period) are then met by scaling the solution uniformly (:func:`uniform_scale`):
the realized camera twist keeps the commanded direction, so the image moves along the
planned path, only slower; the scale and the limiting joint are reported.

On a redundant arm (more joints than the twist's six components, the Panda) the QP has a
null space: joint motions ``N qd`` (``N = n n^T``, ``n`` the unit null vector of ``J``)
that leave the camera still. A posture term ``1/2 ||N qd - qd_c||^2`` fills it with joint
centring, ``qd_c = N (-k (q - q_mid))`` (``k``: :attr:`IkConfig.nullspace_gain`, 1/s;
``q_mid`` the middle of each limited joint's range), capped so that no joint's share
exceeds :attr:`IkConfig.nullspace_speed_fraction` of its speed limit: the part of the
limits the controllers leave free (they plan with 95 %). The term acts only in the null
space, so the camera twist is tracked as without it; it keeps the joints away from their
position limits (Liegeois' joint-range criterion). On a six-joint arm it is absent.

The solver keeps its own ``MjData`` (inside ``mink.Configuration``), never the simulation's.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import qpsolvers
from mink.limits import Constraint
from mink.tasks import BaseTask, Objective
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core import small_linalg
from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import body_twist_between, make_T
from ibvs_sim.core.joint_weights import JointLimitWeights, weighted_inverse
from ibvs_sim.sim.robots import RobotSpec

#: Settings passed to an iterative qpsolvers backend, so that its solution has the
#: precision of the active-set ones (daqp, quadprog); OSQP's own tolerance (1e-3) leaves
#: the camera's twist visibly off its command.
SOLVER_SETTINGS: dict[str, dict[str, float | bool]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 20000, "raise_error": False},
}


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
        solver: qpsolvers backend, one that is installed (``daqp``, the default, is
            called directly; ``quadprog``, ``osqp`` (with tolerance 1e-9) go through mink
            and give the same joint velocities).
        fd_step: Finite-difference step (rad) of the manipulability gradient.
        nullspace_gain: ``k`` (1/s) of the joint centring in the Jacobian's null space
            (a redundant arm only; 0 turns it off).
        nullspace_speed_fraction: Largest joint speed of that centring, as a fraction
            of each joint's speed limit.
        nullspace_manipulability_gain: ``k_m`` (1/s) of the ascent of ``log M`` in the
            same null space, added to the centring before its speed cap (a redundant arm
            only; 0, the default, leaves it out).
        joint_limit_weighting: On a redundant arm, add to the centring the null-space
            part of the twist's weighted least-norm motion
            (:mod:`ibvs_sim.core.joint_weights`), so the joints near a range end move
            least, and give the controllers' joint rows the same map; False (default):
            the minimum-norm motion.
        manipulability_floor: Floor of the controllers' manipulability damper
            (:mod:`ibvs_sim.control.arm`) for a camera at its speed bound: they keep the
            arm above it, so the IK's own singularity terms (below
            ``manipulability_threshold``) stay a safety net. For a slower camera the
            floor falls linearly to ``manipulability_threshold`` at rest.
    """

    tracking_gain: float = 1.0
    manipulability_weight: float = 20.0
    manipulability_threshold: float = 0.005
    damping: float = 1e-9
    damping_max: float = 1.0
    position_limit_gain: float = 0.95
    solver: str = "daqp"
    fd_step: float = 1e-6
    manipulability_floor: float = 0.0125
    nullspace_gain: float = 1.0
    nullspace_speed_fraction: float = 0.05
    nullspace_manipulability_gain: float = 0.0
    joint_limit_weighting: bool = False

    def __post_init__(self) -> None:
        check_fields("ik", self, ("tracking_gain", "manipulability_threshold", "fd_step"), "> 0")
        nonnegative = ("manipulability_floor", "damping", "damping_max", "manipulability_weight")
        check_fields(
            "ik", self, (*nonnegative, "nullspace_gain", "nullspace_manipulability_gain"), ">= 0"
        )
        check_fields("ik", self, ("nullspace_speed_fraction",), "[0, 1]")
        if not 0 < self.position_limit_gain <= 1:
            raise ConfigError(
                f"ik.position_limit_gain={self.position_limit_gain!r} must be in (0, 1]"
            )
        if self.solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"ik.solver={self.solver!r} is not an installed qpsolvers backend; installed: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}"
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
    return math.sqrt(max(small_linalg.det(J @ J.T), 0.0))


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
        accel_limits: Joint name -> acceleration limit (rad/s^2); none when None.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        velocity_limits: Mapping[str, float],
        config: IkConfig | None = None,
        accel_limits: Mapping[str, float] | None = None,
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
        self._neg_vmax = -self._vmax
        self._amax = np.full(model.nv, np.inf)
        for name, amax in (accel_limits or {}).items():
            self._amax[model.joint(name).dofadr[0]] = amax
        self._accel = _AccelerationLimit(self._amax)
        self._direct = _DirectQP.for_model(model, self.limits[0], self.config)
        # the camera site's kinematics on the finite-difference data, and its last point
        d = self._fd_data
        self._fd_qpos = d.qpos
        self._fd_R = d.site_xmat[self.site_id].reshape(3, 3)
        self._fd_p = d.site_xpos[self.site_id]
        self._jp = np.empty((3, model.nv))
        self._jr = np.empty((3, model.nv))
        self._at: _Kinematics | None = None
        self._eye = np.eye(model.nv)
        self._posture = _NullSpacePosture(model, self._vmax, self.config)
        self.last_manipulability = float("nan")
        self.last_term_weight = 0.0
        self.reset()

    @classmethod
    def for_robot(
        cls, model: mujoco.MjModel, robot: RobotSpec, config: IkConfig | None = None
    ) -> CameraTwistIK:
        """The IK of an arm's camera site, with the arm's speed and acceleration limits."""
        names = robot.joint_names
        return cls(
            model,
            robot.camera_site,
            dict(zip(names, robot.speed_limit_array(), strict=True)),
            config,
            accel_limits=dict(zip(names, robot.accel_limit_array(), strict=True)),
        )

    def joint_weights(self, q: ArrayLike) -> NDArray[np.float64] | None:
        """The joint-limit weights (nv,) at ``q`` (rad) that the null-space term uses, or
        None where it does not weight (a six-joint arm, or weighting off)."""
        w = self._posture.weights
        return None if w is None else w(np.asarray(q, dtype=float))

    def _manipulability_at(self, q: NDArray[np.float64]) -> float:
        return manipulability(self.jacobian_at(q))

    def _jacobian_into(self, q: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        """:meth:`jacobian_at` written into ``out`` (6, nv); the site's pose is left in the
        finite-difference data."""
        d = self._fd_data
        self._fd_qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_jacSite(self.model, d, self._jp, self._jr, self.site_id)
        Rt = self._fd_R.T
        np.matmul(Rt, self._jp, out=out[:3])
        np.matmul(Rt, self._jr, out=out[3:])

    def jacobian_at(self, q: ArrayLike) -> NDArray[np.float64]:
        """Camera body Jacobian (6, nv) at joint angles ``q`` (nq,) rad, OpenCV frame."""
        J = np.empty((6, self.model.nv))
        self._jacobian_into(np.asarray(q, dtype=float), J)
        return J

    def kinematics(self, q: ArrayLike) -> _Kinematics:
        """The camera's Jacobian, pose and manipulability at ``q`` (nq,) rad, computed once
        per ``q`` (the arm's state and the IK's solve at the same angles share them)."""
        q = np.asarray(q, dtype=float)
        at = self._at
        if at is not None and np.array_equal(at.q, q):
            return at
        J = np.empty((6, self.model.nv))
        self._jacobian_into(q, J)
        at = self._at = _Kinematics(self, q.copy(), J, make_T(self._fd_R, self._fd_p))
        return at

    def _perturbed_manipulabilities(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``M(q + h e_i)`` (nv,) for the forward differences of the gradient."""
        nv = self.model.nv
        Js = np.empty((nv, 6, nv))
        h = self.config.fd_step
        qq = q.copy()
        for i in range(nv):
            qq[i] = q[i] + h
            self._jacobian_into(qq, Js[i])
            qq[i] = q[i]
        return np.sqrt(np.maximum(small_linalg.det(Js @ Js.transpose(0, 2, 1)), 0.0))

    def manipulability_gradient(self, q: ArrayLike, m0: float | None = None) -> NDArray[np.float64]:
        """Gradient (nv,) of ``M`` at ``q`` by forward finite differences (``m0 = M(q)``)."""
        at = self.kinematics(q)
        m0 = at.manipulability if m0 is None else m0
        return (at.perturbed_manipulabilities() - m0) / self.config.fd_step

    def manipulability_and_gradient(self, q: ArrayLike) -> tuple[float, NDArray[np.float64]]:
        """``M(q)`` and its gradient (nv,) by forward finite differences."""
        at = self.kinematics(q)
        m0 = at.manipulability
        return m0, self.manipulability_gradient(q, m0)

    def reset(self, joint_velocity: ArrayLike | None = None) -> None:
        """Forget the last joint velocity (zero, or the given one (nv,) rad/s)."""
        self._qd_prev = (
            np.zeros(self.model.nv)
            if joint_velocity is None
            else np.asarray(joint_velocity, dtype=float).reshape(self.model.nv).copy()
        )
        self.last_scale = 1.0
        self.last_limiting_joint = -1
        self.last_twist_realized = np.zeros(6)
        self.last_twist_held = np.zeros(6)

    @property
    def scaled(self) -> bool:
        """Whether the last solve had to scale the twist down (:attr:`last_scale` < 1)."""
        return self.last_scale < 1.0 - 1e-9

    @property
    def last_joint_velocity(self) -> NDArray[np.float64]:
        """The joint velocities (nv,) of the last solve (rad/s), zero after :meth:`reset`."""
        return self._qd_prev.copy()

    def solve(self, q: ArrayLike, xi_cv: ArrayLike, dt: float) -> NDArray[np.float64]:
        """Joint velocities (nv,) rad/s for the camera twist ``xi_cv`` held over ``dt`` s.

        The QP of the module docstring is solved without the speed and acceleration
        limits; when its solution breaks them, it is scaled uniformly by the largest
        ``s`` in [0, 1] that meets them, so the realized twist keeps the commanded
        direction (and the image moves the way the controller planned, only slower).
        Only when no uniform scaling meets the acceleration limits (the last joint
        velocity is far off the new direction) is the QP solved again with every limit,
        which bends the direction. :attr:`last_scale`, :attr:`last_limiting_joint` and
        :attr:`last_twist_realized` (``J(q) qd`` at the period's start) and
        :attr:`last_twist_held` (the twist the period realizes: the target of the
        hold-over correction) report the outcome.

        Args:
            q: Current joint positions (nq,), rad.
            xi_cv: Camera twist ``[v; w]`` (6,) in the OpenCV camera frame, m/s and rad/s.
            dt: Control period (s).
        """
        q = np.asarray(q, dtype=float)
        xi = np.asarray(xi_cv, dtype=float)
        self._twist.displacement = xi * dt
        # J and M at q, shared with the arm's state at the same q; the gradient only where
        # the term acts
        at = self.kinematics(q)
        J = at.jacobian
        m = at.manipulability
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
        if self._posture.active:
            grad = None
            if self._posture.manipulability_gain > 0 and m > 0:
                grad = self.manipulability_gradient(q, m) / m
            self._posture.update(q, J, dt, xi, grad)
            tasks.append(self._posture)
        if self._direct is not None:
            posture = self._posture
            qd_free = self._direct.solve(
                q,
                J,
                self._twist.displacement,
                self._manip.c,
                w > 0,
                dt,
                mu,
                posture.objective if posture.active else None,
            )
        else:
            self.configuration.update(q)
            qd_free = self._solve_qp(tasks, dt, mu, self.limits[:1])
        s, joint = uniform_scale(qd_free, self._qd_prev, self._vmax, self._amax * dt)
        if s is not None:
            qd = s * qd_free
            # what holding qd over the period moves the camera by, per second (the
            # correction below makes the period realize it instead of drifting from it)
            held = J @ qd
            qd = self._hold_over_period(q, qd, dt, J, mu)
            # the correction is O(dt): it may nudge a joint that was at its limit
            s2, j2 = uniform_scale(qd, self._qd_prev, self._vmax, self._amax * dt)
            if s2 is not None and s2 < 1.0:
                qd, s, joint = qd * s2, s * s2, j2
                held = held * s2
        else:
            self._accel.qd_prev = self._qd_prev
            self.configuration.update(q)
            try:
                qd = self._solve_qp(tasks, dt, mu, [*self.limits, self._accel])
            except mink.NoSolutionFound:  # the position limits leave nothing: slow down
                qd = self._qd_prev - np.clip(self._qd_prev, -self._amax * dt, self._amax * dt)
            joint = int(np.argmax(np.abs(qd - self._qd_prev) / (self._amax * dt)))
        # The limits hold to solver precision; make them exact.
        qd = small_linalg.clip(qd, self._neg_vmax, self._vmax)
        realized = J @ qd
        if s is None:
            held = realized  # no correction on this path: the twist at the start it is
        if s is not None:
            self.last_scale = float(s)
        else:
            nxi = float(xi @ xi)
            self.last_scale = 1.0 if nxi == 0.0 else float(np.clip(realized @ xi / nxi, 0.0, 1.0))
        self.last_limiting_joint = joint
        self.last_twist_realized = realized
        self.last_twist_held = held
        self._qd_prev = qd
        return qd

    def _site_pose(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        d = self._fd_data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        return make_T(d.site_xmat[self.site_id].reshape(3, 3), d.site_xpos[self.site_id])

    def _hold_over_period(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        dt: float,
        J: NDArray[np.float64],
        damping: float,
    ) -> NDArray[np.float64]:
        """One Newton step so that holding ``qd`` for ``dt`` moves the camera by ``J qd dt``.

        ``J qd`` is the twist at the start of the period only; the Jacobian changes while
        the joints move, and the twist realized over the period (the measured one)
        drifts by O(dt) from it (3 % at 0.3 rad/s about three axes). The step corrects
        ``qd`` by the displacement it actually produces, leaving O(dt^2). It is damped
        like the QP, so it stays continuous where the singularity terms switch on.
        """
        target = J @ qd
        T0 = self.kinematics(q).site_pose
        realized = body_twist_between(T0, self._site_pose(q + qd * dt), dt)
        H = J.T @ J + damping * self._eye
        return qd + small_linalg.solve(H, J.T @ (target - realized))

    def _solve_qp(
        self, tasks: list[BaseTask], dt: float, damping: float, limits: list[mink.Limit]
    ) -> NDArray[np.float64]:
        solver = self.config.solver
        with warnings.catch_warnings():
            # qpsolvers warns on every call that a sparse solver gets dense matrices
            warnings.filterwarnings("ignore", message="Converted matrix .* to scipy.sparse")
            return mink.solve_ik(
                self.configuration,
                tasks,
                dt,
                solver=solver,
                damping=damping,
                limits=limits,
                safety_break=False,
                **SOLVER_SETTINGS.get(solver, {}),
            )


class _Kinematics:
    """The camera site at one ``q``: its body Jacobian (6, nv), pose ``T_world_site`` (4, 4)
    and manipulability, with the perturbed manipulabilities of the gradient made on first
    use."""

    __slots__ = ("_ik", "_perturbed", "jacobian", "manipulability", "q", "site_pose")

    def __init__(
        self,
        ik: CameraTwistIK,
        q: NDArray[np.float64],
        jacobian: NDArray[np.float64],
        site_pose: NDArray[np.float64],
    ) -> None:
        self._ik = ik
        self.q = q
        self.jacobian = jacobian
        self.site_pose = site_pose
        self.manipulability = manipulability(jacobian)
        self._perturbed: NDArray[np.float64] | None = None

    def perturbed_manipulabilities(self) -> NDArray[np.float64]:
        """``M(q + h e_i)`` (nv,), ``h`` the IK's ``fd_step``."""
        if self._perturbed is None:
            self._perturbed = self._ik._perturbed_manipulabilities(self.q)
        return self._perturbed


class _DirectQP:
    """The IK's first QP (the twist task, the linear term, the null-space term, the
    position limits) as mink builds it, solved by DAQP called directly: the same
    arithmetic as ``mink.solve_ik`` with the ``daqp`` backend of qpsolvers (its dense
    objectives summed in the tasks' order, then added), without rebuilding the
    constraint matrix and the task objects every step. Only for arms of hinge and slide
    joints.
    """

    def __init__(self, limit: mink.ConfigurationLimit, tracking_gain: float, nv: int) -> None:
        import daqp

        self._daqp = daqp.solve
        idx = limit.indices
        P = limit.projection_matrix
        self._idx = idx
        self._gain = limit.gain
        self._upper = limit.upper[idx]
        self._lower = limit.lower[idx]
        self._G = np.vstack([P, -P])
        self._h = np.empty(2 * idx.size)
        self._blower = np.full(2 * idx.size, -1e30)
        self._sense = np.zeros(2 * idx.size, dtype=np.intc)
        self._cost = np.full(6, np.sqrt(tracking_gain))  # as _TwistTask's
        self._zeros = np.zeros((nv, nv))
        self._diag = slice(None, None, nv + 1)

    @classmethod
    def for_model(
        cls, model: mujoco.MjModel, limit: mink.ConfigurationLimit, config: IkConfig
    ) -> _DirectQP | None:
        """The direct QP of ``model``, or None where mink's own path must run (another
        solver, joints other than hinges and slides, no position limits)."""
        simple = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if (
            config.solver != "daqp"
            or model.nq != model.nv
            or any(int(t) not in simple for t in model.jnt_type)
            or limit.projection_matrix is None
        ):
            return None
        return cls(limit, config.tracking_gain, model.nv)

    def solve(
        self,
        q: NDArray[np.float64],
        J: NDArray[np.float64],
        displacement: NDArray[np.float64],
        linear: NDArray[np.float64],
        with_linear: bool,
        dt: float,
        damping: float,
        posture: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> NDArray[np.float64]:
        """Joint velocities (nv,) rad/s: the QP in the step ``dq`` of the module docstring
        at ``q``, ``J`` the Jacobian, the twist task's ``displacement`` (6,), the linear
        term's ``linear`` (nv,) when ``with_linear``, the null-space term's objective
        ``(H, c)`` when given (:class:`_NullSpacePosture`, after the linear term).

        Raises:
            mink.NoSolutionFound: DAQP found no solution.
        """
        cost = self._cost
        # the twist task's weighted residual: error -displacement, gain 1, no LM term
        weighted_error = cost * (-1.0 * -displacement)
        W = cost[:, None] * J
        H = W.T @ W
        c = -(weighted_error @ W)
        H.flat[self._diag] += damping + 0.0
        # the dense objectives, summed in the tasks' order before they are added (mink)
        dense: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        if with_linear:
            dense = (self._zeros, linear)
        if posture is not None:
            dense = posture if dense is None else (dense[0] + posture[0], dense[1] + posture[1])
        if dense is not None:
            H += dense[0]
            c += dense[1]
        # position limits: -gain (q - lower) <= dq <= gain (upper - q), rows +I and -I
        qi = q[self._idx]
        h = self._h
        n = qi.size
        h[:n] = self._gain * (self._upper - qi)
        h[n:] = self._gain * (qi - self._lower)
        x, _, exitflag, _ = self._daqp(H, c, self._G, h, self._blower, self._sense)
        if exitflag <= 0:
            raise mink.NoSolutionFound("daqp")
        return x / dt


class _NullSpacePosture(BaseTask):
    """Joint centring in the null space of a redundant arm's Jacobian (module docstring).

    Its objective in the step ``dq = qd dt`` is ``1/2 ||N dq - qd_c dt||^2``, i.e.
    ``H = N`` and ``c = -qd_c dt`` (``N`` is a projector and ``N qd_c = qd_c``).
    """

    def __init__(self, model: mujoco.MjModel, vmax: NDArray[np.float64], config: IkConfig) -> None:
        nv = model.nv
        redundant = nv > 6
        speed = config.nullspace_speed_fraction > 0
        centring = speed and (config.nullspace_gain > 0 or config.nullspace_manipulability_gain > 0)
        self.gain = config.nullspace_gain
        self.manipulability_gain = config.nullspace_manipulability_gain if speed else 0.0
        self.cap = config.nullspace_speed_fraction * vmax
        self.mid = np.zeros(nv)
        self.limited = np.zeros(nv, dtype=bool)
        lower, upper = np.full(nv, -np.inf), np.full(nv, np.inf)
        for j in range(model.njnt):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and model.jnt_limited[j]:
                dof = model.jnt_dofadr[j]
                self.mid[dof] = 0.5 * (model.jnt_range[j, 0] + model.jnt_range[j, 1])
                self.limited[dof] = True
                lower[dof], upper[dof] = model.jnt_range[j]
        #: The joint-limit weights of the weighted least-norm motion (None: minimum norm).
        self.weights = (
            JointLimitWeights(lower, upper) if redundant and config.joint_limit_weighting else None
        )
        #: Whether the term is in the IK's QP (a redundant arm with centring or weights);
        #: without centring (gain or speed fraction 0) its centring share is zero.
        self.active = redundant and (centring or self.weights is not None)
        self._H = np.zeros((nv, nv))
        self.c = np.zeros(nv)
        self.velocity = np.zeros(nv)

    def update(
        self,
        q: NDArray[np.float64],
        J: NDArray[np.float64],
        dt: float,
        xi: NDArray[np.float64],
        log_m_gradient: NDArray[np.float64] | None = None,
    ) -> None:
        """Set the term for joint angles ``q`` (rad), camera Jacobian ``J`` (6, nv), the
        commanded twist ``xi`` (6,) and the gradient (nv,) of ``log M`` at ``q`` (1/rad;
        used where the manipulability gain is positive)."""
        n = np.linalg.svd(J)[2][-1]  # right singular vector of the smallest singular value
        N = np.outer(n, n)
        target = np.where(self.limited, -self.gain * (q - self.mid), 0.0)
        if self.manipulability_gain > 0 and log_m_gradient is not None:
            target = target + self.manipulability_gain * log_m_gradient
        qd = N @ target
        with np.errstate(divide="ignore"):
            s = float(np.min(np.where(np.abs(qd) > 0, self.cap / np.abs(qd), np.inf)))
        self.velocity = qd * min(1.0, s)
        if self.weights is not None:
            # the null-space part of the weighted least-norm motion of xi
            self.velocity = self.velocity + N @ (weighted_inverse(J, self.weights(q)) @ xi)
        self._H = N
        self.c = -self.velocity * dt

    @property
    def objective(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(H, c)`` in the step ``dq`` (set by :meth:`update`)."""
        return self._H, self.c

    def compute_qp_objective(self, configuration: mink.Configuration) -> Objective:
        del configuration
        return Objective(*self.objective)


class _AccelerationLimit(mink.Limit):
    """``|qd - qd_prev| <= a_max`` per joint, as a bound on the step ``dq = qd dt``."""

    def __init__(self, accel_limits: NDArray[np.float64]) -> None:
        self.accel_limits = accel_limits
        self.qd_prev = np.zeros_like(accel_limits)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del configuration
        n = self.accel_limits.size
        G = np.vstack([np.eye(n), -np.eye(n)])
        lo = (self.qd_prev - self.accel_limits * dt) * dt
        hi = (self.qd_prev + self.accel_limits * dt) * dt
        return Constraint(G=G, h=np.concatenate([hi, -lo]))


def uniform_scale(
    qd: NDArray[np.float64],
    qd_prev: NDArray[np.float64],
    speed_limits: NDArray[np.float64],
    max_change: NDArray[np.float64],
) -> tuple[float | None, int]:
    """Largest ``s`` in [0, 1] with ``|s qd| <= vmax`` and ``|s qd - qd_prev| <= max_change``.

    Args:
        qd: Joint velocities of the full command (n,), rad/s.
        qd_prev: Joint velocities of the last period (n,), rad/s.
        speed_limits: Joint speed limits (n,), rad/s.
        max_change: Largest change of each joint velocity in one period (n,), rad/s.

    Returns:
        ``(s, joint)``: the scale (None when no ``s`` in [0, 1] meets every bound) and the
        joint whose bound sets it (-1 when ``s = 1``).
    """
    lo = np.zeros_like(qd)
    hi = np.ones_like(qd)
    aqd = np.abs(qd)
    moving = aqd > 1e-12
    if moving.all():  # no division by zero: the same numbers without the error state
        spd = speed_limits / aqd
        a = (qd_prev - max_change) / qd
        b = (qd_prev + max_change) / qd
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            spd = np.where(moving, speed_limits / aqd, np.inf)
            a = np.where(moving, (qd_prev - max_change) / qd, -np.inf)
            b = np.where(moving, (qd_prev + max_change) / qd, np.inf)
    hi = np.minimum(hi, np.minimum(spd, np.maximum(a, b)))
    lo = np.maximum(lo, np.minimum(a, b))
    # a joint that does not move must already be within reach of zero
    if np.any(~moving & (np.abs(qd_prev) > max_change * (1 + 1e-12))):
        return None, int(np.argmax(np.where(moving, 0.0, np.abs(qd_prev) / max_change)))
    s_lo, s_hi = float(lo.max()), float(hi.min())
    if s_lo > s_hi + 1e-12:
        return None, int(np.argmax(lo))
    return s_hi, (int(np.argmin(hi)) if s_hi < 1.0 else -1)

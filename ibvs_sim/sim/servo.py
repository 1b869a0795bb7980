"""Joint-velocity servo: the simulated counterpart of a UR ``speedj`` interface.

Each joint has a MuJoCo velocity actuator (force ``kv (qdot_cmd - qdot)``, limited to the
joint effort) and gravity compensation through the actuators, so a held command is
tracked without sag. Commands are joint velocities (rad/s) in the robot's
:attr:`~ibvs_sim.sim.robots.RobotSpec.joint_names` order.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sim.robots import DEFAULT_ROBOT, RobotSpec, robot_spec


class VelocityServo:
    """Applies joint-velocity commands to an arm and advances the physics.

    Args:
        model: Compiled scene containing the arm (:func:`ibvs_sim.sim.scene.build_scene`).
        data: The simulation's state; the servo steps it in place.
        ramp_s: Time (s) over which each new command is ramped in from the previous one.
        feedforward: Feed forward the ramp's inertial torque ``M(q) qdd`` while it
            lasts, and the Coriolis and centrifugal torques and the joint damping at the
            set-point throughout (computed-torque feed-forward: the joints then follow
            the set-point closely, and the camera's measured twist its command).
        robot: The arm (a name or a spec).

    Attributes:
        speed_limits: Joint speed limits (n,) rad/s; commands are clipped to them.
        dt: Physics timestep (s).
        saturated: Whether the last command had to be clipped.
        on_substep: Called with ``data`` after every physics step of :meth:`step` (a
            state history, :mod:`ibvs_sim.plant.state_history`); None: nothing is called.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        ramp_s: float = 0.006,
        feedforward: bool = True,
        *,
        robot: str | RobotSpec = DEFAULT_ROBOT,
    ) -> None:
        self.feedforward = bool(feedforward)
        if not np.isfinite(ramp_s) or ramp_s < 0:
            raise ConfigError(f"ramp_s={ramp_s!r} must be a number of seconds >= 0")
        self.ramp_s = float(ramp_s)
        self.model = model
        self.data = data
        self.robot = arm = robot_spec(robot)
        self.speed_limits = arm.speed_limit_array()
        self.dt = float(model.opt.timestep)
        self.saturated = False
        self.on_substep: Callable[[mujoco.MjData], None] | None = None
        self._act = arm.actuator_indices(model)
        self._dof = arm.dof_indices(model)
        self._qpos = arm.qpos_indices(model)
        self._damping = model.dof_damping[self._dof].copy()
        self._dof_is_all = bool(np.array_equal(self._dof, np.arange(model.nv)))
        # views of the state's arrays (valid as long as ``data``), taken once
        self._ctrl = data.ctrl
        self._bias = data.qfrc_bias
        self._applied = data.qfrc_applied

    def command(self, qdot_cmd: ArrayLike) -> NDArray[np.float64]:
        """Set the velocity set-point (n,) rad/s without stepping; returns the clipped command."""
        qd = np.asarray(qdot_cmd, dtype=float).reshape(-1)
        if qd.shape != self.speed_limits.shape or not np.all(np.isfinite(qd)):
            n = self.speed_limits.size
            raise ConfigError(f"qdot_cmd must hold {n} finite joint velocities (rad/s), got {qd}")
        clipped = np.clip(qd, -self.speed_limits, self.speed_limits)
        self.saturated = bool(np.any(clipped != qd))
        self.data.ctrl[self._act] = clipped
        return clipped

    def n_steps(self, duration: float) -> int:
        """Number of physics steps in ``duration`` (s); it must be a multiple of :attr:`dt`."""
        n = round(duration / self.dt)
        if n < 1 or abs(n * self.dt - duration) > 1e-9:
            raise ConfigError(
                f"duration={duration!r} s must be a positive multiple of the timestep {self.dt} s"
            )
        return n

    def step(self, qdot_cmd: ArrayLike, duration: float) -> NDArray[np.float64]:
        """Hold ``qdot_cmd`` (n,) rad/s for ``duration`` s of physics, then update kinematics.

        Afterwards every kinematic quantity in ``data`` (body and camera poses) matches
        ``data.qpos``, so the state can be rendered directly.

        Returns:
            The command actually applied (clipped to the speed limits), rad/s.
        """
        n = self.n_steps(duration)
        act = self._act
        start = self.data.ctrl[act].copy()
        applied = self.command(qdot_cmd)
        # Move the set-point to the new command over ramp_s (as a robot's speed command
        # interpolates): a step would excite the coupled links at every period boundary.
        n_ramp = max(1, round(self.ramp_s / self.dt))
        # Feed the ramp's acceleration forward through the joint-space inertia, so the
        # coupled links follow the set-point instead of being jolted by each other.
        qdd = np.zeros(self.model.nv)
        qdd[self._dof] = (applied - start) / (n_ramp * self.dt)
        ff = np.zeros(self.model.nv)
        model, d = self.model, self.data
        ctrl, bias, qfrc = self._ctrl, self._bias, self._applied
        gravity = self._gravity() if self.feedforward else None
        held: NDArray[np.float64] | None = None  # the damping torque once the ramp is over
        on_substep = self.on_substep
        step = mujoco.mj_step
        for i in range(n):
            if i < n_ramp:
                ctrl[act] = start + (i + 1) / n_ramp * (applied - start)
            if gravity is not None:
                # Coriolis and centrifugal torques: the bias (of the last step) less gravity
                np.subtract(bias, gravity, out=qfrc)
                # and the joints' viscous damping at the set-point, which the servo would
                # otherwise hold against with a steady velocity error (d qd / kv)
                if i < n_ramp:
                    qfrc[self._dof] += self._damping * ctrl[act]
                    mujoco.mj_mulM(model, d, ff, qdd)
                    qfrc[:] += ff
                else:
                    if held is None:
                        held = self._damping * ctrl[act]  # the set-point holds from here on
                    if self._dof_is_all:
                        np.add(qfrc, held, out=qfrc)
                    else:
                        qfrc[self._dof] += held
            step(model, d)
            if on_substep is not None:
                on_substep(d)
        qfrc[:] = 0.0
        mujoco.mj_forward(model, d)
        return applied

    def _gravity(self) -> NDArray[np.float64]:
        """Gravity torques at the current q (the bias at zero joint velocity)."""
        d = self.data
        qvel = d.qvel.copy()
        d.qvel[:] = 0.0
        gravity = np.empty(self.model.nv)
        mujoco.mj_rne(self.model, d, 0, gravity)
        d.qvel[:] = qvel
        return gravity

    def hold(self, duration: float) -> None:
        """Command zero joint velocity for ``duration`` s."""
        self.step(np.zeros_like(self.speed_limits), duration)

    @property
    def q(self) -> NDArray[np.float64]:
        """Measured joint angles (n,) rad."""
        return self.data.qpos[self._qpos].copy()

    @property
    def qdot(self) -> NDArray[np.float64]:
        """Measured joint velocities (n,) rad/s."""
        return self.data.qvel[self._dof].copy()

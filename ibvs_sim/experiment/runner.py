"""The multi-rate closed loop: physics at 2 ms, camera and controller at Ts.

One control step k (time ``t = k Ts``):

1. the sensor takes a measurement of the current state (rendered RGB-D + detection, or the
   exact projection) and queues it;
2. the controller gets the measurement taken ``latency_steps`` periods earlier (the
   oldest one during the first steps); a lost or invalid one is passed as NaN, so the
   controller decelerates its previous command to zero within the velocity-change bounds
   and resumes servoing when the tag is seen again. With feed-forward on (a moving
   target by default), the controller's estimator
   (:mod:`ibvs_sim.control.target_motion_estimator`) knows that latency, and a few
   missing frames in a row (``controller.feedforward_max_missing``) are bridged by its
   prediction before the controller decelerates;
   Controllers that predict also get the arm's state (camera Jacobian, joint velocities
   and limits, :class:`~ibvs_sim.control.arm.ArmState`) and keep their command within
   the joint limits;
3. the IK turns the camera twist into joint velocities, scaling the twist uniformly when
   the joint speed or acceleration limits cannot realize it (the realized twist then
   becomes the controller's previous command);
4. the velocity servo holds them for Ts of physics (Ts / 2 ms steps);
5. the stall detector (:mod:`ibvs_sim.experiment.stall`) flags a run whose error stopped shrinking
   while the arm's limits held the command back, or while the camera kept moving.

Everything is recorded in a :class:`~ibvs_sim.experiment.trajectory.Trajectory`.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, wait
from dataclasses import asdict

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.arm import ArmState, limiting_joint, lookahead_time
from ibvs_sim.control.config import feedforward_enabled
from ibvs_sim.control.guard import checked_reset, checked_step
from ibvs_sim.control.protocol import (
    ServoController,
    compensates_latency,
    uses_feedforward,
    wants_arm,
)
from ibvs_sim.control.resolve import build_controller
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import T_world_cv_from_mjcam, body_twist_between
from ibvs_sim.experiment.feature_sources import Frame, OracleFeatureSource, RenderedFeatureSource
from ibvs_sim.experiment.metrics import mean_pixel_error
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.setup_pose import initial_state
from ibvs_sim.experiment.stall import StallDetector
from ibvs_sim.experiment.target_motion import motion_function
from ibvs_sim.experiment.trajectory import LIMIT_NAMES, STEP_FIELDS, Trajectory
from ibvs_sim.sim.ik import CameraTwistIK, site_body_jacobian
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, build_scene, set_joint_positions, set_tag_pose, tag_pose
from ibvs_sim.sim.servo import VelocityServo
from ibvs_sim.sim.target import TagSpec
from ibvs_sim.sim.ur3 import (
    CAMERA_SITE,
    JOINT_NAMES,
    joint_accel_limits,
    joint_ranges,
    joint_speed_limits,
)
from ibvs_sim.vision import DetectorOptions, NoiseConfig, TagDetection

#: The ``limiting_joint`` code of a no-progress stall's steps.
NO_PROGRESS = LIMIT_NAMES.index("no_progress")
#: Called after every step with (step index, number of steps).
ProgressFn = Callable[[int, int], None]
#: Target motion: time (s) -> ``T_world_tag`` (4, 4), or None for a fixed target.
TargetMotion = Callable[[float], NDArray[np.float64]]
#: Called after every step with the loop and the step index (recording hooks).
StepHook = Callable[["ServoLoop", int], None]


class ServoLoop:
    """The simulated robot, its sensor and a controller, wired together.

    Args:
        scenario: The scenario to run.
        controller: A controller spec (a built-in name, ``package.module:Class`` or an
            entry-point name; see :mod:`ibvs_sim.control.resolve`), built from the
            scenario's controller config and intrinsics, or a controller instance (used as
            it is; see :mod:`ibvs_sim.control.protocol`).
        oracle: Use the exact projection instead of rendering and detecting.
        seed: Seed of the sensor noise (the scenario's when None).
        target_motion: Optional moving-target trajectory; the scenario's
            ``[target.motion]`` when None (a static target when that is "none").
    """

    def __init__(
        self,
        scenario: Scenario,
        controller: str | ServoController = "fampc",
        *,
        oracle: bool | None = None,
        seed: int | None = None,
        target_motion: TargetMotion | None = None,
    ) -> None:
        self.scenario = scenario
        self.controller, self.controller_name = build_controller(
            controller, scenario.controller, scenario.intrinsics
        )
        #: Whether the controller feeds the target's estimated image motion forward
        #: (``controller.feedforward``; "auto": when the scenario's target moves; only
        #: controllers with ``uses_feedforward``, as every built-in one has).
        self.feedforward = feedforward_enabled(
            scenario.controller, scenario.target.motion.moving
        ) and uses_feedforward(self.controller)
        if self.feedforward:
            self.controller.enable_feedforward(scenario.sensor.latency_steps)
        elif hasattr(self.controller, "disable_feedforward"):
            self.controller.disable_feedforward()
        if compensates_latency(self.controller):
            # the controller carries the late features forward to the current step
            self.controller.set_latency(scenario.sensor.latency_steps)
        self.oracle = scenario.sensor.source == "oracle" if oracle is None else bool(oracle)
        self.seed = scenario.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.Ts = scenario.controller.Ts
        T_world_tag, q0 = initial_state(scenario)
        if target_motion is None:
            target_motion = motion_function(scenario.target.motion, T_world_tag)
        self.target_motion = target_motion
        self.T_world_tag0 = T_world_tag
        self.q0 = q0
        self.tag = TagSpec(side_m=scenario.target.side_m)
        self.model = build_scene(self.tag, T_world_tag, intrinsics=scenario.intrinsics)
        self.data = mujoco.MjData(self.model)
        self.servo = VelocityServo(self.model, self.data)
        self.servo.n_steps(self.Ts)  # Ts must be a multiple of the physics step
        self.speed_limits = joint_speed_limits(self.model)
        self.accel_limits = joint_accel_limits(self.model)
        limited = self.model.jnt_limited[[self.model.joint(j).id for j in JOINT_NAMES]]
        self.position_limits = np.where(
            limited[:, None].astype(bool), joint_ranges(self.model), [[-np.inf, np.inf]]
        )
        self.ik = CameraTwistIK(
            self.model,
            CAMERA_SITE,
            dict(zip(JOINT_NAMES, self.speed_limits, strict=True)),
            scenario.ik,
            accel_limits=dict(zip(JOINT_NAMES, self.accel_limits, strict=True)),
        )
        c = scenario.controller
        self._lookahead_s = lookahead_time(c.v_max, c.w_max, c.a_lin_max, c.a_ang_max)
        self._site_id = self.model.site(CAMERA_SITE).id
        self._dof = np.array([self.model.joint(j).dofadr[0] for j in JOINT_NAMES])
        self.stall = StallDetector(scenario.stall, noise_px=scenario.sensor.pixel_noise_px)
        self._moving_fraction = scenario.stall.moving_fraction
        self._takes_arm = wants_arm(self.controller)
        s = scenario.sensor
        noise = NoiseConfig(s.pixel_noise_px, s.depth_noise_k_per_m, s.drop_probability)
        self.renderer: RgbdRenderer | None = None
        if self.oracle:
            self.source = OracleFeatureSource(
                self.model, CAMERA, self.tag.side_m, scenario.intrinsics, noise
            )
        else:
            self.renderer = RgbdRenderer(self.model, CAMERA)
            self.source = RenderedFeatureSource(
                self.renderer, self.tag.side_m, DetectorOptions(backend=s.detector), noise
            )
        self._exact = OracleFeatureSource(self.model, CAMERA, self.tag.side_m, scenario.intrinsics)
        self._cam_id = self.model.camera(CAMERA).id
        self.last_measurement: TagDetection | None = None
        self.last_output = None
        #: The arm state given to the controller at the latest step.
        self.last_arm: ArmState | None = None
        #: The trajectory row of the latest step (field -> value), for ``on_step`` hooks.
        self.last_row: dict[str, object] = {}
        #: Extra entries for the trajectory's meta (e.g. the fault log of
        #: ibvs_sim.experiment.faults).
        self.extra_meta: dict[str, object] = {}
        self._queue: deque[TagDetection] = deque(maxlen=scenario.sensor.latency_steps + 1)
        #: Let :meth:`run` render each frame while the previous step computes, where that
        #: gives the same results (see ``_renders_ahead``); False: one after the other.
        self.render_ahead = True
        #: The frame rendering while :meth:`run` computes a step (see ``_observe_ahead``).
        self._inflight: Future[Frame] | None = None
        self.k = 0
        self.reset()

    def reset(self, seed: int | None = None, q0: NDArray[np.float64] | None = None) -> None:
        """Back to the initial state: joints at ``q0`` (the scenario's by default), target
        at its start pose, empty sensor queue, controller reset, noise reseeded."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        mujoco.mj_resetData(self.model, self.data)
        set_tag_pose(self.model, self.data, self.T_world_tag0)
        set_joint_positions(self.model, self.data, self.q0 if q0 is None else q0)
        if self.target_motion is not None:
            set_tag_pose(self.model, self.data, self.target_motion(0.0))
        checked_reset(self.controller, self.controller_name)
        self.ik.reset()
        self.stall.reset()
        self._drop_inflight()
        if isinstance(self.source, RenderedFeatureSource):
            self.source.reset()
        self._queue.clear()
        self.k = 0
        self.last_measurement = None
        self.last_output = None

    @property
    def t(self) -> float:
        """Time of the current control step (s)."""
        return self.k * self.Ts

    def observe(self) -> TagDetection:
        """Take this step's measurement and return the one the controller may use now
        (taken ``latency_steps`` periods earlier; the oldest one at the start)."""
        if self.target_motion is not None:
            set_tag_pose(self.model, self.data, self.target_motion(self.t))
        self._queue.append(self.source.measure(self.data, self.rng))
        self.last_measurement = self._queue[0]
        return self._queue[0]

    def _renders_ahead(self, on_step: StepHook | None = None) -> bool:
        """Whether :meth:`run` may render each frame while the step before it computes.

        Only for the loop's own rendered source with a latency of at least one period (a
        frame is then first used one step after it is taken), without an ``on_step`` hook
        (which may look at the source between steps), and only when nothing has wrapped
        the source's ``measure`` or the renderer's ``render_lazy`` (recordings, videos and
        scripted faults do): all of those keep the sequential path.
        """
        src = self.source
        return (
            self.render_ahead
            and on_step is None
            and type(src) is RenderedFeatureSource
            and self.scenario.sensor.latency_steps >= 1
            and "measure" not in vars(src)
            and src.renderer is self.renderer
            and "render_lazy" not in vars(src.renderer)
        )

    def _observe_ahead(self) -> TagDetection:
        """:meth:`observe`, with this step's frame left rendering on the GL thread.

        This step's frame is submitted, then the previous step's frame (rendered while that
        step computed) is measured: drop decision, detection, noise, in the order
        :meth:`observe` draws the generator, so the measurements are the same, bit for bit.
        """
        src: RenderedFeatureSource = self.source  # type: ignore[assignment]
        previous, self._inflight = self._inflight, None
        if self.target_motion is not None:
            set_tag_pose(self.model, self.data, self.target_motion(self.t))
        frame = src.submit(self.data)
        if previous is not None:
            self._queue.append(src.measure_rendered(previous, self.rng))
        if self._queue:
            self._inflight = frame
        else:  # the first step uses its own frame
            self._queue.append(src.measure_rendered(frame, self.rng))
        # the queue holds the measurements up to the previous step's
        lag = self.scenario.sensor.latency_steps
        meas = self._queue[len(self._queue) - lag if len(self._queue) > lag else 0]
        self.last_measurement = meas
        return meas

    def _drop_inflight(self, collect: bool = False) -> None:
        """Finish the frame in flight: measure and queue it (``collect``), or wait it out."""
        frame, self._inflight = self._inflight, None
        if frame is None:
            return
        if collect:
            src: RenderedFeatureSource = self.source  # type: ignore[assignment]
            self._queue.append(src.measure_rendered(frame, self.rng))
        else:
            wait([frame])

    def arm_state(self) -> ArmState:
        """The arm now: camera Jacobian (OpenCV frame) here and one look-ahead time on
        at the last joint velocities, those velocities, limits, manipulability."""
        J = site_body_jacobian(self.model, self.data, self._site_id)[:, self._dof]
        q = self.servo.q
        ik = self.ik.config
        m, grad = self.ik.manipulability_and_gradient(q)
        q_ahead = q + self.ik.last_joint_velocity * self._lookahead_s
        return ArmState(
            J,
            self.ik.last_joint_velocity,
            self.speed_limits,
            self.accel_limits,
            manipulability=m,
            manipulability_gradient=grad,
            manipulability_min=ik.manipulability_floor,
            manipulability_min_at_rest=min(ik.manipulability_threshold, ik.manipulability_floor),
            joint_positions=q,
            position_limits=self.position_limits,
            jacobian_ahead=self.ik.jacobian_at(q_ahead)[:, self._dof],
            lookahead_s=self._lookahead_s,
        )

    def exact_corners(self) -> NDArray[np.float64]:
        """Exact corners p1..p4 (4, 3) in the camera's OpenCV frame now (m)."""
        return self._exact.true_corners(self.data)

    def act(self, twist_cv: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Realise a camera twist for one period: IK, then Ts of physics.

        Returns:
            ``(qdot, twist_measured)``: the joint velocities applied (rad/s) and the camera
            twist achieved over the period (OpenCV frame, from the simulated poses).
        """
        T0 = self.camera_pose()
        qdot = self.ik.solve(self.servo.q, twist_cv, self.Ts)
        applied_hook = getattr(self.controller, "set_applied", None)
        if self.ik.scaled and applied_hook is not None:
            # the arm moves slower than commanded: the next step starts from what it does
            applied_hook(self.ik.last_twist_realized)
        applied = self.servo.step(qdot, self.Ts)
        self.k += 1
        return applied, body_twist_between(T0, self.camera_pose(), self.Ts)

    def close(self) -> None:
        """Free the renderer's GL context (after the frame in flight, if any)."""
        self._drop_inflight()
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self) -> ServoLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def camera_pose(self) -> NDArray[np.float64]:
        """``T_world_cam`` (4, 4) of the wrist camera's OpenCV frame now."""
        return T_world_cv_from_mjcam(
            self.data.cam_xpos[self._cam_id], self.data.cam_xmat[self._cam_id]
        )

    def run(
        self,
        duration_s: float | None = None,
        progress: ProgressFn | None = None,
        on_step: StepHook | None = None,
    ) -> Trajectory:
        """Run the loop and return its trajectory.

        Args:
            duration_s: Simulated time (s); the scenario's when None.
            progress: Progress callback.
            on_step: Called after each step (e.g. to record it).
        """
        sc = self.scenario
        duration = sc.duration_s if duration_s is None else float(duration_s)
        if not np.isfinite(duration) or duration < self.Ts:
            raise ConfigError(f"duration={duration!r} s must be at least one period ({self.Ts} s)")
        n = round(duration / self.Ts)
        desired = sc.desired_px
        rec: dict[str, list] = {k: [] for k in _FIELDS}
        self.reset()
        ahead = self._renders_ahead(on_step)
        if self.renderer is not None:
            # a one-off cost, outside the loop's wall time; a GL thread to render ahead on
            self.renderer.open(threaded=ahead)
        observe = self._observe_ahead if ahead else self.observe
        wall0 = time.perf_counter()
        try:
            self._run_steps(n, observe, rec, progress, on_step)
            self._drop_inflight(collect=True)
        finally:
            self._drop_inflight()
        wall = time.perf_counter() - wall0
        meta = {
            **self.static_meta(),
            "sim_time_s": n * self.Ts,
            "wall_time_s": wall,
            **self.extra_meta,
        }
        arrays = {k: np.array(v) for k, v in rec.items()}
        return Trajectory(desired=np.asarray(desired, dtype=float), meta=meta, **arrays)

    def _run_steps(
        self,
        n: int,
        observe: Callable[[], TagDetection],
        rec: dict[str, list],
        progress: ProgressFn | None,
        on_step: StepHook | None,
    ) -> None:
        """The ``n`` control steps of :meth:`run`, appended to ``rec``."""
        sc = self.scenario
        Np = sc.controller.Np
        desired = sc.desired_px
        for k in range(n):
            t = self.t
            meas = observe()
            if meas.status == "ok":
                feats, deps = meas.corners_px, meas.depths
            else:
                feats, deps = np.full((4, 2), np.nan), np.full(4, np.nan)
            arm = self.last_arm = self.arm_state()
            out = checked_step(
                self.controller,
                self.controller_name,
                feats,
                deps,
                desired,
                arm if self._takes_arm else None,
            )
            self.last_output = out
            q = self.servo.q.copy()
            T0 = self.camera_pose()
            exact = self.exact_corners()
            tag = tag_pose(self.model, self.data)
            applied, twist_measured = self.act(out.twist)
            joint = self.ik.last_limiting_joint
            if joint < 0:
                joint = limiting_joint(
                    arm, out.twist, du_max=sc.controller.du_max, twist_max=sc.controller.twist_max
                )
            limited = self.ik.scaled or joint >= 0
            err = float(mean_pixel_error(feats[None], desired)[0])
            arm_status = "limited" if limited else "ok"
            # a static goal has a best error to beat: the no-progress test applies
            moving = (
                bool(np.max(np.abs(out.twist) / sc.controller.twist_max) > self._moving_fraction)
                if self.target_motion is None
                else None
            )
            if self.stall.update(t, err, limited, moving):
                arm_status = "stalled"
                if self.stall.reason == "no_progress" and joint < 0:
                    joint = NO_PROGRESS
            pred = out.predicted if out.predicted is not None else np.full((Np, 8), np.nan)
            row = {
                "t": t,
                "features": feats,
                "depths": deps,
                "features_true": sc.intrinsics.project(exact),
                "depths_true": exact[:, 2],
                "detection_status": meas.status,
                "control_status": out.status,
                "twist_cmd": out.twist,
                "twist_measured": twist_measured,
                "alpha": out.alpha,
                "S": out.S,
                "M": out.M,
                "predicted": pred,
                "solve_time_s": out.solve_time_s,
                "slack": out.slack,
                "q": q,
                "qdot": applied,
                "twist_realized": self.ik.last_twist_realized,
                "ik_scale": self.ik.last_scale,
                "limiting_joint": joint,
                "arm_status": arm_status,
                # the IK evaluated it at this very q while solving
                "manipulability": self.ik.last_manipulability,
                "T_world_cam": T0,
                "T_world_tag": tag,
            }
            for name in _FIELDS:
                rec[name].append(row[name])
            self.last_row = row
            if on_step is not None:
                on_step(self, k)
            if progress is not None:
                progress(k + 1, n)

    def static_meta(self) -> dict[str, object]:
        """The trajectory meta entries known before the run (scenario, bounds, sensor)."""
        sc, cfg = self.scenario, self.scenario.controller
        return {
            "scenario": sc.name,
            "controller": self.controller_name,
            "seed": self.seed,
            "oracle": self.oracle,
            "Ts": self.Ts,
            "u_min_px": cfg.u_min_px,
            "u_max_px": cfg.u_max_px,
            "v_min_px": cfg.v_min_px,
            "v_max_px": cfg.v_max_px,
            "v_max": cfg.v_max,
            "w_max": cfg.w_max,
            "a_lin_max": cfg.a_lin_max,
            "a_ang_max": cfg.a_ang_max,
            "latency_steps": sc.sensor.latency_steps,
            "feedforward": self.feedforward,
            "sensor": asdict(sc.sensor),
        }


_FIELDS = STEP_FIELDS


def run_scenario(
    scenario: Scenario,
    controller: str | ServoController = "fampc",
    *,
    oracle: bool | None = None,
    seed: int | None = None,
    duration_s: float | None = None,
    progress: ProgressFn | None = None,
    target_motion: TargetMotion | None = None,
    on_step: StepHook | None = None,
    render_ahead: bool = True,
) -> Trajectory:
    """Build the loop, run it, free it: one episode.

    ``render_ahead``: see :attr:`ServoLoop.render_ahead` (the same trajectory either way;
    rendering ahead is faster where a core is free, and costs a little more CPU time).
    """
    with ServoLoop(
        scenario, controller, oracle=oracle, seed=seed, target_motion=target_motion
    ) as loop:
        loop.render_ahead = render_ahead
        return loop.run(duration_s, progress, on_step)


__all__ = ["ServoLoop", "run_scenario"]

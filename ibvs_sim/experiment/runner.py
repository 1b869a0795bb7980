"""The multi-rate closed loop: physics at 2 ms, camera and controller at Ts.

The loop sequences three parts and keeps the trajectory:

* the **plant** (:class:`~ibvs_sim.plant.arm_plant.ArmPlant`): the robot
  (:class:`~ibvs_sim.sim.robots.RobotSpec`), its scene, its velocity servo and its IK;
* the **sensor** (:class:`~ibvs_sim.sensor.pipeline.SensorPipeline`): the feature source
  (rendered or oracle), drops and noise, wrapping stages, the latency buffer; the rendered
  source's frames may be drawn one step ahead (:mod:`ibvs_sim.sensor.render_ahead`);
* the **controller** (:mod:`ibvs_sim.control`).

One control step k (time ``t = k Ts``):

1. the target moves to its pose at ``t``; the sensor takes a measurement of the current
   state (rendered RGB-D + detection, or the exact projection) and queues it;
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
3. the plant turns the camera twist into joint velocities, scaling the twist uniformly
   when the joint speed or acceleration limits cannot realize it (the realized twist then
   becomes the controller's previous command), and holds them for Ts of physics;
4. the stall detector (:mod:`ibvs_sim.experiment.stall`) flags a run whose error stopped
   shrinking while the arm's limits held the command back, or while the camera kept
   moving.

A camera with its own frame rate (``[camera] frame_rate_hz``, or a frame that spans time:
``exposure_s``, ``readout_s``) takes its frames on its own clock
(:mod:`ibvs_sim.sensor.frame_clock`): at step 1 the controller gets the newest frame
complete ``latency_steps`` periods before ``t``, measured from the plant's state history
at the frame's exposure middle (:meth:`~ibvs_sim.plant.state_history.StateHistory.scene_at`),
and a controller that tracks frame ages is told its age. What the controller and the IK
believe of the camera (``[calibration]``) is theirs: the controller is built with the
believed intrinsics, the IK maps its twist through the believed mount, the oracle
undistorts with the believed lens; the measured motion, the true features and every bound
check use the true camera. Each row records the frame's time and age (``frame_time_s``,
``frame_age_s``).

Observers (recordings, videos) attach as :class:`~ibvs_sim.experiment.loop_hooks.LoopHook`
objects, sensor faults as wrapping stages of the pipeline. Everything is recorded in a
:class:`~ibvs_sim.experiment.trajectory.Trajectory`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.arm import ArmState, limiting_joint, lookahead_time
from ibvs_sim.control.config import feedforward_enabled
from ibvs_sim.control.guard import checked_reset, checked_step
from ibvs_sim.control.output import ControlOutput
from ibvs_sim.control.protocol import (
    ServoController,
    compensates_latency,
    tracks_frame_age,
    uses_feedforward,
    wants_arm,
)
from ibvs_sim.control.resolve import build_controller
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.lens import Lens, LensBelief
from ibvs_sim.experiment.loop_hooks import LoopHook
from ibvs_sim.experiment.metrics import mean_pixel_error
from ibvs_sim.experiment.reachability import plan_start
from ibvs_sim.experiment.robust_bounds import robust_controller_config
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.stall import StallDetector
from ibvs_sim.experiment.step_record import StepRecord, trajectory_from
from ibvs_sim.experiment.target_motion import motion_function
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.plant.arm_plant import ArmPlant
from ibvs_sim.plant.plant import Actuation
from ibvs_sim.sensor.camera_source import CameraFeatureSource
from ibvs_sim.sensor.feature_source import FeatureSource
from ibvs_sim.sensor.frame_clock import FrameClock
from ibvs_sim.sensor.oracle_source import OracleFeatureSource
from ibvs_sim.sensor.pipeline import SensorPipeline
from ibvs_sim.sensor.render_ahead import RenderAhead, can_render_ahead
from ibvs_sim.sensor.rendered_source import RenderedFeatureSource
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.robots import robot_spec
from ibvs_sim.sim.scene import CAMERA
from ibvs_sim.sim.target import TagSpec
from ibvs_sim.utils.closing import ClosesOnExit
from ibvs_sim.utils.loop_timer import ARM, CONTROLLER, FEATURES, LoopTimer
from ibvs_sim.vision import DetectorOptions, NoiseConfig, TagDetection

#: Called after every step with (step index, number of steps).
ProgressFn = Callable[[int, int], None]
#: Target motion: time (s) -> ``T_world_tag`` (4, 4), or None for a fixed target.
TargetMotion = Callable[[float], NDArray[np.float64]]
#: Called after every step with the loop and the step index (recording hooks).
StepHook = Callable[["ServoLoop", int], None]


class ServoLoop(ClosesOnExit):
    """A plant, its sensor and a controller, built from a scenario and run in sequence.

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
        cam, cal = scenario.camera, scenario.calibration
        #: The intrinsics the controller believes (the true ones unless ``[calibration]``).
        self.believed_intrinsics = cal.believed_intrinsics(scenario.intrinsics)
        self.controller, self.controller_name = build_controller(
            controller,
            robust_controller_config(scenario.controller, cal),
            self.believed_intrinsics,
        )
        #: The camera's frame clock (None: one frame per control step, at the step).
        self.clock = frame_clock(scenario)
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
        self._tracks_age = self.clock is not None and tracks_frame_age(self.controller)
        if self._tracks_age:
            # frames of varying age: the controller is told each one's
            self.controller.set_frame_ages(scenario.sensor.latency_steps, self.clock.max_age_s)  # type: ignore[union-attr]
        elif compensates_latency(self.controller):
            # the controller carries the late features forward to the current step
            self.controller.set_latency(scenario.sensor.latency_steps)
        self.oracle = scenario.sensor.source == "oracle" if oracle is None else bool(oracle)
        self.seed = scenario.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.Ts = scenario.controller.Ts
        self.robot = robot_spec(scenario.robot.model)
        start = plan_start(scenario)  # refuses a task out of the arm's reach
        T_world_tag, q0 = start.T_world_tag, start.q0
        if target_motion is None:
            target_motion = motion_function(scenario.target.motion, T_world_tag)
        self.target_motion = target_motion
        self.T_world_tag0 = T_world_tag
        self.q0 = q0
        self.tag = TagSpec(side_m=scenario.target.side_m)
        c = scenario.controller
        #: The arm in its scene (model, state, servo, IK).
        self.plant = ArmPlant.build(
            self.robot,
            self.tag,
            T_world_tag,
            scenario.intrinsics,
            self.Ts,
            scenario.ik,
            lookahead_s=lookahead_time(c.v_max, c.w_max, c.a_lin_max, c.a_ang_max),
        )
        if self.clock is not None:
            self.plant.keep_history(self.target_motion)
        self.stall = StallDetector(scenario.stall, noise_px=scenario.sensor.pixel_noise_px)
        self._moving_fraction = scenario.stall.moving_fraction
        #: The ``limiting_joint`` code of a no-progress stall's steps (after the joints and
        #: the manipulability damper, :meth:`Trajectory.limit_names`).
        self.no_progress_code = self.robot.n_joints + 1
        self._takes_arm = wants_arm(self.controller)
        self._set_applied = getattr(self.controller, "set_applied", None)
        s = scenario.sensor
        self.renderer: RgbdRenderer | None = None
        source: FeatureSource
        if self.oracle:
            lens = LensBelief(
                Lens(scenario.intrinsics, cam.distortion),
                Lens(self.believed_intrinsics, cal.believed_distortion(cam)),  # type: ignore[arg-type]
            )
            source = OracleFeatureSource(
                self.model, CAMERA, self.tag.side_m, scenario.intrinsics, lens=lens
            )
        elif not scenario.camera.is_ideal:
            camera_source = CameraFeatureSource(
                self.model,
                CAMERA,
                scenario.camera,
                scenario.calibration,
                self.tag.side_m,
                DetectorOptions(backend=s.detector),
            )
            self.renderer, source = camera_source.renderer, camera_source
        else:
            self.renderer = RgbdRenderer(self.model, CAMERA)
            source = RenderedFeatureSource(
                self.renderer, self.tag.side_m, DetectorOptions(backend=s.detector)
            )
        noise = NoiseConfig(s.pixel_noise_px, s.depth_noise_k_per_m, s.drop_probability)
        #: Feature source -> drops and noise -> stages -> latency buffer.
        self.sensor = SensorPipeline(source, noise, s.latency_steps)
        self.last_measurement: TagDetection | None = None
        self.last_output: ControlOutput | None = None
        #: The arm state given to the controller at the latest step.
        self.last_arm: ArmState | None = None
        #: The trajectory row of the latest step (a mapping field -> value), for hooks.
        self.last_row: StepRecord | dict[str, object] = {}
        #: Extra entries for the trajectory's meta (e.g. the fault log of
        #: ibvs_sim.experiment.faults).
        self.extra_meta: dict[str, object] = {}
        #: Let :meth:`run` render each frame while the previous step computes, where that
        #: gives the same results (see :meth:`renders_ahead`); False: one after the other.
        self.render_ahead = True
        self._hooks: list[LoopHook] = []
        self._ahead: RenderAhead | None = None
        self._timer: LoopTimer | None = None
        self.k = 0
        #: The frame the controller uses at the current step: its index on the clock, its
        #: time (exposure middle, s) and its measurement.
        self.frame_index = 0
        self.frame_time_s = 0.0
        self._frame: tuple[int, TagDetection] | None = None
        self.reset()
        if cal.has_mount_error:
            self.plant.set_mount_error(cal.mount_error(self._R_flange_cam()))

    # ------------------------------------------------------------------ the parts

    @property
    def source(self) -> FeatureSource:
        """The sensor's feature source."""
        return self.sensor.source

    @property
    def model(self) -> mujoco.MjModel:
        """The simulated scene."""
        return self.plant.model

    @property
    def data(self) -> mujoco.MjData:
        """The simulation's state."""
        return self.plant.data

    @property
    def hooks(self) -> tuple[LoopHook, ...]:
        """The hooks attached, in the order they are called."""
        return tuple(self._hooks)

    @property
    def timer(self) -> LoopTimer | None:
        """The per-stage timer of :meth:`run`'s periods (None: not timed); the plant's
        IK and physics report to it too."""
        return self._timer

    @timer.setter
    def timer(self, timer: LoopTimer | None) -> None:
        self._timer = timer
        self.plant.timer = timer

    def add_hook(self, hook: LoopHook) -> None:
        """Attach an observer (see :mod:`ibvs_sim.experiment.loop_hooks`)."""
        if hook in self._hooks:
            raise ConfigError(f"{type(hook).__name__} is already attached to the loop")
        self._hooks.append(hook)

    def remove_hook(self, hook: LoopHook) -> None:
        """Detach an observer (nothing happens if it is not attached)."""
        if hook in self._hooks:
            self._hooks.remove(hook)

    # ------------------------------------------------------------------ state

    def reset(self, seed: int | None = None, q0: NDArray[np.float64] | None = None) -> None:
        """Back to the initial state: joints at ``q0`` (the scenario's by default), target
        at its start pose, empty sensor queue, controller reset, noise reseeded."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.plant.reset(self.q0 if q0 is None else q0, self.T_world_tag0)
        if self.target_motion is not None:
            self.plant.set_target_pose(self.target_motion(0.0))
        checked_reset(self.controller, self.controller_name)
        self.stall.reset()
        self._finish_ahead()
        self.sensor.reset()
        self._frame = None
        self.k = 0
        self.last_measurement = None
        self.last_output = None

    @property
    def t(self) -> float:
        """Time of the current control step (s)."""
        return self.k * self.Ts

    def _R_flange_cam(self) -> NDArray[np.float64]:
        """The camera frame's orientation (3, 3) in the flange frame (a rigid mount)."""
        d, m = self.data, self.model
        R_wf = d.site_xmat[m.site(self.robot.flange_site).id].reshape(3, 3)
        R_wc = d.site_xmat[m.site(self.robot.camera_site).id].reshape(3, 3)
        return R_wf.T @ R_wc

    @property
    def frame_age_s(self) -> float:
        """Age (s) of the frame the controller uses at the current step."""
        return self.t - self.frame_time_s

    def arm_state(self) -> ArmState:
        """The arm now (see :meth:`ArmPlant.arm_state`)."""
        return self.plant.arm_state()

    def exact_corners(self) -> NDArray[np.float64]:
        """Exact corners p1..p4 (4, 3) in the camera's OpenCV frame now (m)."""
        return self.plant.exact_corners()

    def camera_pose(self) -> NDArray[np.float64]:
        """``T_world_cam`` (4, 4) of the wrist camera's OpenCV frame now."""
        return self.plant.camera_pose()

    # ------------------------------------------------------------------ one step's parts

    def observe(self) -> TagDetection:
        """Take this step's measurement and return the one the controller may use now
        (taken ``latency_steps`` periods earlier; the oldest one at the start)."""
        if self.target_motion is not None:
            self.plant.set_target_pose(self.target_motion(self.t))
        if self.clock is not None:
            return self._observe_clocked(self.clock)
        fresh = self.sensor.measure(self.data, self.rng)
        for hook in self._hooks:
            hook.on_measure(self, fresh)
        meas = self.last_measurement = self.sensor.deliver(self.k, fresh)
        self._frame_of_step()
        return meas

    def _frame_of_step(self) -> None:
        """One frame per step: the one of step ``max(0, k - latency_steps)``."""
        self.frame_index = max(0, self.k - self.sensor.latency_steps)
        self.frame_time_s = self.frame_index * self.Ts

    def _observe_clocked(self, clock: FrameClock) -> TagDetection:
        """The newest frame complete ``latency_steps`` periods ago, measured once from the
        state history at its exposure middle (the hooks' ``on_measure`` sees each frame
        measured; frames no step uses are not measured)."""
        n = clock.newest(self.t)
        self.frame_index, self.frame_time_s = n, clock.middle(n)
        if self._frame is None or self._frame[0] != n:
            history = self.plant.history
            scene = history.scene_at(self.frame_time_s)  # type: ignore[union-attr]
            if getattr(self.sensor.source, "forms_over_time", False):
                # the frame integrates the scene over its exposure and readout
                self.sensor.source.expose(history.scene_at, clock.start(n))  # type: ignore[attr-defined,union-attr]
            fresh = self.sensor.measure(scene, self.rng)
            for hook in self._hooks:
                hook.on_measure(self, fresh)
            self._frame = (n, fresh)
        meas = self.last_measurement = self._frame[1]
        return meas

    def _observe_ahead(self) -> TagDetection:
        """:meth:`observe`, with this step's frame left rendering on the GL thread."""
        if self.target_motion is not None:
            self.plant.set_target_pose(self.target_motion(self.t))
        meas = self.last_measurement = self._ahead.take(self.k, self.data, self.rng)  # type: ignore[union-attr]
        self._frame_of_step()
        return meas

    def act(self, twist_cv: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Realise a camera twist for one period (IK, then Ts of physics).

        Returns:
            ``(qdot, twist_measured)``: the joint velocities applied (rad/s) and the camera
            twist achieved over the period (OpenCV frame, from the simulated poses).
        """
        a = self._act(twist_cv)
        return a.qdot, a.twist_measured

    def _act(self, twist_cv: NDArray[np.float64]) -> Actuation:
        for hook in self._hooks:
            hook.before_act(self)
        a = self.plant.act(twist_cv, self.Ts)
        if a.scaled and self._set_applied is not None:
            # the arm moves slower than commanded: the next step starts from what it does
            self._set_applied(a.twist_realized if a.twist_held is None else a.twist_held)
        self.k += 1
        return a

    def renders_ahead(self, on_step: StepHook | None = None) -> bool:
        """Whether :meth:`run` renders each frame while the step before it computes.

        Only with :attr:`render_ahead` on, for a sensor that allows it
        (:func:`~ibvs_sim.sensor.render_ahead.can_render_ahead`: the loop's own rendered
        source, no wrapping stages or frame filters, a latency of at least one period) and
        without hooks or an ``on_step`` callback (which may look at the source between
        steps): all others measure each frame in turn.
        """
        return (
            self.render_ahead
            and self.clock is None
            and on_step is None
            and not self._hooks
            and self.renderer is not None
            and can_render_ahead(self.sensor, self.renderer)
        )

    def _finish_ahead(self, collect: bool = False) -> None:
        """Finish the frame in flight: measure and queue it (``collect``), or wait it out."""
        if self._ahead is not None:
            self._ahead.finish(self.rng, collect=collect)

    def close(self) -> None:
        """Free the renderer's GL context (after the frame in flight, if any)."""
        self._finish_ahead()
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    # ------------------------------------------------------------------ the run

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
            on_step: Called after each step (after the hooks' ``on_step``).
        """
        sc = self.scenario
        duration = sc.duration_s if duration_s is None else float(duration_s)
        if not np.isfinite(duration) or duration < self.Ts:
            where = f"{sc.path}: " if sc.path else ""
            raise ConfigError(
                f"{where}duration {duration!r} s is shorter than one control period "
                f"(controller.Ts = {self.Ts} s)"
            )
        n = round(duration / self.Ts)
        rows: list[StepRecord] = []
        self.reset()
        ahead = self.renders_ahead(on_step)
        if ahead and self._ahead is None:
            self._ahead = RenderAhead(self.sensor)
        if self.renderer is not None:
            # a one-off cost, outside the loop's wall time; a GL thread to render ahead on
            self.renderer.open(threaded=ahead)
        observe = self._observe_ahead if ahead else self.observe
        wall0 = time.perf_counter()
        try:
            self._run_steps(n, observe, rows, progress, on_step)
            self._finish_ahead(collect=True)
        finally:
            self._finish_ahead()
        wall = time.perf_counter() - wall0
        meta = {
            **self.static_meta(),
            "sim_time_s": n * self.Ts,
            "wall_time_s": wall,
            **self.extra_meta,
        }
        return trajectory_from(rows, sc.desired_px, meta)

    def _run_steps(
        self,
        n: int,
        observe: Callable[[], TagDetection],
        rows: list[StepRecord],
        progress: ProgressFn | None,
        on_step: StepHook | None,
    ) -> None:
        """The ``n`` control steps of :meth:`run`, appended to ``rows``."""
        sc = self.scenario
        cfg = sc.controller
        desired = sc.desired_px
        K = sc.intrinsics
        plant = self.plant
        no_prediction = np.full((cfg.Np, 8), np.nan)
        timer = self._timer
        for k in range(n):
            if timer is not None:
                timer.start_period()
            t = self.t
            meas = observe()
            if meas.status == "ok":
                feats, deps = meas.corners_px, meas.depths
            else:
                feats, deps = np.full((4, 2), np.nan), np.full(4, np.nan)
            if timer is not None:
                timer.mark(FEATURES)
            arm = self.last_arm = self.arm_state()
            if timer is not None:
                timer.mark(ARM)
            if self._tracks_age:
                self.controller.set_frame_age(self.frame_age_s)  # type: ignore[attr-defined]
            out = checked_step(
                self.controller,
                self.controller_name,
                feats,
                deps,
                desired,
                arm if self._takes_arm else None,
            )
            self.last_output = out
            if timer is not None:
                timer.mark(CONTROLLER)
            q = plant.q
            T0 = plant.camera_pose()
            exact = plant.exact_corners()
            tag = plant.target_pose()
            a = self._act(out.twist)
            joint = a.limiting_joint
            if joint < 0:
                joint = limiting_joint(arm, out.twist, du_max=cfg.du_max, twist_max=cfg.twist_max)
            limited = a.scaled or joint >= 0
            err = float(mean_pixel_error(feats[None], desired)[0])
            arm_status = "limited" if limited else "ok"
            # a static goal has a best error to beat: the no-progress test applies
            moving = (
                bool(np.max(np.abs(out.twist) / cfg.twist_max) > self._moving_fraction)
                if self.target_motion is None
                else None
            )
            if self.stall.update(t, err, limited, moving):
                arm_status = "stalled"
                if self.stall.reason == "no_progress" and joint < 0:
                    joint = self.no_progress_code
            row = self.last_row = StepRecord(
                t=t,
                features=feats,
                depths=deps,
                features_true=K.project(exact),
                depths_true=exact[:, 2],
                detection_status=meas.status,
                control_status=out.status,
                twist_cmd=out.twist,
                twist_measured=a.twist_measured,
                alpha=out.alpha,
                S=out.S,
                M=out.M,
                predicted=out.predicted if out.predicted is not None else no_prediction,
                solve_time_s=out.solve_time_s,
                slack=out.slack,
                q=q,
                qdot=a.qdot,
                twist_realized=a.twist_realized,
                ik_scale=a.scale,
                limiting_joint=joint,
                arm_status=arm_status,
                # the IK evaluated it at this very q while solving
                manipulability=a.manipulability,
                T_world_cam=T0,
                T_world_tag=tag,
                frame_time_s=self.frame_time_s,
                frame_age_s=t - self.frame_time_s,
            )
            rows.append(row)
            for hook in self._hooks:
                hook.on_step(self, k)
            if on_step is not None:
                on_step(self, k)
            if progress is not None:
                progress(k + 1, n)
            if timer is not None:
                timer.end_period()

    def static_meta(self) -> dict[str, object]:
        """The trajectory meta entries known before the run (scenario, bounds, sensor)."""
        sc, cfg = self.scenario, self.scenario.controller
        return {
            "scenario": sc.name,
            "controller": self.controller_name,
            "robot": self.robot.name,
            "joint_names": list(self.robot.joint_names),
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
            **self._camera_meta(),
        }

    def _camera_meta(self) -> dict[str, object]:
        """The camera and calibration entries of the meta (none for the ideal camera known
        exactly, whose meta stays as it was)."""
        sc = self.scenario
        out: dict[str, object] = {}
        if not sc.camera.is_ideal:
            out["camera"] = asdict(sc.camera)
        if not sc.calibration.is_exact:
            out["calibration"] = asdict(sc.calibration)
        return out


def frame_clock(scenario: Scenario) -> FrameClock | None:
    """The scenario camera's frame clock; None for one instantaneous frame per control
    step (no ``frame_rate_hz``, no exposure or readout)."""
    cam, Ts = scenario.camera, scenario.controller.Ts
    if cam.frame_rate_hz is None and not cam.integrates_time:
        return None
    return FrameClock(
        period_s=cam.frame_period_s(Ts),
        exposure_s=cam.exposure_s,
        readout_s=cam.readout_s,
        latency_s=scenario.sensor.latency_steps * Ts,
    )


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


__all__ = ["ServoLoop", "frame_clock", "run_scenario"]

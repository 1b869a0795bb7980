"""Gymnasium environment ``ibvs_sim/ArmServo-v0`` (``ibvs_sim/UR3Servo-v0``): bring the
tag's corners to their goal.

One :class:`~ibvs_sim.experiment.runner.ServoLoop` per environment (built once, reused across
resets): a step applies a camera twist for one control period Ts (IK, velocity servo,
Ts of physics), then takes the next measurement.

**Action** (6,): the camera twist ``[vx vy vz wx wy wz]`` in the OpenCV camera frame, in
``[-1, 1]^6`` scaled by the scenario's velocity limits ``(v_max, v_max, v_max, w_max,
w_max, w_max)``; with ``raw_action=True`` the twist itself (m/s, rad/s) within those
limits. Actions outside the space are clipped into it.

**Defaults** differ from the command line's: the environment measures the features by
the exact projection of the tag corners (``oracle=True``; fast, with the scenario's
sensor noise and latency on top), where ``ibvs-sim run`` renders the wrist camera and
detects the tag unless given ``--oracle``. ``oracle=False`` renders and detects here too
(several times slower per step). The start is drawn around the scenario's
(``random_start=True``), where ``ibvs-sim run`` starts from the scenario's own pose.

**Observation** (dict, float32): ``features`` (8,) the measured corners
``[u1 v1 .. u4 v4]`` (px) the controller may use now (taken ``latency_steps`` periods
earlier, as in the runner), ``desired`` (8,) px, ``depths`` (4,) m, ``held`` (1,) int8
(``MultiBinary(1)``): 1 when this step's measurement was not "ok" (lost, dropped, partial
or invalid), so ``features`` and ``depths`` hold their last valid values (stale), 0 when
they are this step's; with ``image_obs=True`` also ``image`` (H, W, 3) uint8, the wrist
image of this step. ``info["detection_status"]`` says why a measurement was held.

With ``flat_obs=True`` the observation is instead one ``Box`` (21,) float32, for
policies that take a vector (stable-baselines3's ``MlpPolicy``; a ``Dict`` needs its
``MultiInputPolicy``): the ``Dict`` flattened as gymnasium's ``FlattenObservation`` does
it, keys in sorted order, ``depths`` (4) m, ``desired`` (8) px, ``features`` (8) px,
``held`` (1); :attr:`UR3ServoEnv.flat_slices` gives each key's slice. It excludes
``image_obs``. ``gymnasium.wrappers.FlattenObservation`` over the ``Dict`` environment
gives the same vectors.

**Reward**: the sum of the terms reported in ``info["reward_terms"]`` (weights
:class:`RewardWeights`), with ``e`` the mean pixel distance of the exact corners to the
desired ones after the step, ``a`` the twist divided by the velocity limits:

* ``error = -w_error * e / error_scale_px``;
* ``action = -w_action * mean(a^2)``;
* ``smoothness = -w_smoothness * mean((a - a_prev)^2)``;
* ``bounds = -w_bounds * (sum over corners of their distance beyond the output bounds) / 10 px``;
* ``success = +w_success`` on the step that succeeds, ``lost = -w_lost`` on the step the
  target is declared lost.

**Termination**: success at the first step with ``e < success_px`` (1 px by default,
the threshold of the command line's "converged" and settling time, which run on for the
scenario's whole duration instead); target loss when the measurement is not "ok" for
``lost_steps`` (3) consecutive steps.
**Truncation**: ``gym.make`` wraps the environment in ``TimeLimit`` with the registered
:data:`~ibvs_sim.gym.registration.MAX_EPISODE_STEPS` (300 steps, 12 s; ``gym.make(...,
max_episode_steps=N)`` to change it); the environment itself truncates only with an
explicit ``max_steps``.

**Initial pose**: with ``random_start`` (default), the scenario's initial camera pose moved
by :func:`ibvs_sim.experiment.perturb.sample_initial_features` (body-frame displacement, each
translation component ~ N(0, sigma_t^2), each rotation-vector component ~ N(0, sigma_r^2),
redrawn until the corners lie ``margin_px`` inside the output bounds and the arm reaches
the pose; :class:`~ibvs_sim.experiment.perturb.PoseNoise`); otherwise the scenario's
``initial_px``. With ``reach_check`` (default), every start goes through the loop's reach
check (:func:`ibvs_sim.experiment.reachability.plan_start`: the straight camera path to the
goal within the joints' ranges and clear of the table, from the start posture it picks):
a random start out of reach is drawn again (up to :data:`REACH_DRAWS` times, then a
one-line ``ConfigError``), a given ``initial_px`` out of reach is refused in one line. It
costs 0.05-0.3 s per reset on the UR arms and up to seconds on the Panda's hardest
starts; ``reach_check=False`` starts from the least-squares posture unchecked, as before.
``reset(options={"initial_px": (4, 2)})`` fixes one episode's start and
``options={"random_start": bool}`` overrides the default for one episode. Every draw
(initial pose, sensor-noise seed) comes from the environment's ``np_random``, so
``reset(seed=s)`` reproduces an episode.

**Controller** (optional ``controller=``, a spec or a controller instance, see
:mod:`ibvs_sim.control.protocol`): the environment resets it with every episode, tells it
the twist the arm realized when the IK scaled an action down (``set_applied``), as the
closed-loop runner does, and :meth:`ArmServoEnv.controller_action` returns its command for
the current measurement as an action (with the arm's state when it ``wants_arm``).

**Rendering** (``render_mode="rgb_array"``): the wrist camera (``render_camera="wrist"``)
or a fixed camera looking at the arm (``"overview"``), (480, 640, 3) uint8.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.guard import checked_step
from ibvs_sim.control.protocol import ServoController, wants_arm
from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError, OutOfReachError, ScenarioError
from ibvs_sim.core.extras import require_extra
from ibvs_sim.experiment.perturb import PoseNoise, sample_initial_features
from ibvs_sim.experiment.reachability import plan_start
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import Scenario, load_scenario
from ibvs_sim.experiment.setup_pose import initial_state
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, VIEW_CAMERAS

gym = require_extra("gymnasium", "gym")
spaces = require_extra("gymnasium.spaces", "gym")

#: Id under which :func:`ibvs_sim.gym.registration.register_envs` registers the environment.
ENV_ID = "ibvs_sim/UR3Servo-v0"
#: Cameras ``render()`` can show.
RENDER_CAMERAS = VIEW_CAMERAS
#: Random starts drawn at most per reset until one is within the arm's reach.
REACH_DRAWS = 20


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring)."""

    error: float = 1.0
    error_scale_px: float = 100.0
    action: float = 0.01
    smoothness: float = 0.1
    bounds: float = 1.0
    success: float = 10.0
    lost: float = 10.0

    def __post_init__(self) -> None:
        terms = ("error", "action", "smoothness", "bounds", "success", "lost")
        check_fields("RewardWeights", self, terms, ">= 0")
        check_fields("RewardWeights", self, ("error_scale_px",), "> 0")


class ArmServoEnv(gym.Env[Any, NDArray[np.float32]]):
    """Image-based visual servoing of the scenario's simulated arm as a gymnasium environment.

    Args:
        scenario: Built-in name, TOML path or :class:`~ibvs_sim.experiment.scenario.Scenario`.
        render_mode: None or "rgb_array".
        render_camera: "wrist" or "overview".
        oracle: Exact projected features (fast) instead of rendering and detecting; the
            scenario's sensor noise and latency apply either way.
        image_obs: Add the wrist RGB image to the observation.
        raw_action: Actions are the twist in m/s and rad/s instead of ``[-1, 1]^6``.
        random_start: Draw the initial pose around the scenario's (see the module docstring).
        pose_noise: Distribution of the initial pose (default :class:`PoseNoise`).
        success_px: Mean pixel error below which the episode succeeds.
        lost_steps: Consecutive steps without an "ok" measurement that end the episode.
        max_steps: Steps before the environment truncates by itself (default: never; the
            ``TimeLimit`` that ``gym.make`` adds truncates at the registered length).
        reward_weights: Reward weights (default :class:`RewardWeights`).
        controller: A controller spec or instance to act with (see the module docstring);
            None: none (the loop holds the classic law, which it never calls).
        flat_obs: The observation as one flat ``Box`` vector instead of the ``Dict``
            (see the module docstring); not with ``image_obs``.
        robot: Run the scenario on this arm (a key of
            :data:`~ibvs_sim.sim.robots.ROBOTS`) with its default set-up, instead of the
            scenario's own (:func:`~ibvs_sim.experiment.scenario.with_robot`).
        reach_check: Put every start through the reach check (see the module docstring).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        scenario: str | Scenario = "test1",
        *,
        render_mode: str | None = None,
        render_camera: str = "wrist",
        oracle: bool = True,
        image_obs: bool = False,
        raw_action: bool = False,
        random_start: bool = True,
        pose_noise: PoseNoise | None = None,
        success_px: float = 1.0,
        lost_steps: int = 3,
        max_steps: int | None = None,
        reward_weights: RewardWeights | None = None,
        controller: str | ServoController | None = None,
        flat_obs: bool = False,
        robot: str | None = None,
        reach_check: bool = True,
    ) -> None:
        if flat_obs and image_obs:
            raise ConfigError(
                "flat_obs=True flattens the vector observation; it cannot hold the image "
                "(image_obs=True): use the Dict observation for images"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode={render_mode!r}; valid: None, {self.metadata['render_modes']}"
            )
        if render_camera not in RENDER_CAMERAS:
            raise ConfigError(f"render_camera={render_camera!r}; valid: {sorted(RENDER_CAMERAS)}")
        if not np.isfinite(success_px) or success_px <= 0:
            raise ConfigError(f"success_px={success_px!r} must be a positive number of pixels")
        if int(lost_steps) != lost_steps or lost_steps < 1:
            raise ConfigError(f"lost_steps={lost_steps!r} must be a positive integer")
        if isinstance(scenario, Scenario):
            sc = scenario
            if robot is not None and robot != sc.robot.model:
                sc = load_scenario(sc.path, robot=robot) if sc.path else sc
                if sc.robot.model != robot:
                    raise ConfigError(
                        f"robot={robot!r} needs a scenario loaded from a file (or by name)"
                    )
        else:
            sc = load_scenario(scenario, robot=robot)
        self.scenario = sc
        self.render_mode = render_mode
        self.render_camera = render_camera
        self.image_obs = bool(image_obs)
        self.raw_action = bool(raw_action)
        self.random_start = bool(random_start)
        self.reach_check = bool(reach_check)
        self.pose_noise = pose_noise or PoseNoise()
        self.success_px = float(success_px)
        self.lost_steps = int(lost_steps)
        self.weights = reward_weights or RewardWeights()
        cfg = sc.controller
        if max_steps is not None and (int(max_steps) != max_steps or max_steps < 1):
            raise ConfigError(f"max_steps={max_steps!r} must be a positive integer")
        #: Steps after which the environment truncates by itself (None: never).
        self.max_steps = None if max_steps is None else int(max_steps)
        #: Velocity limits (6,) that scale a normalized action (m/s, rad/s).
        self.twist_scale = np.asarray(cfg.twist_max, dtype=np.float64).copy()
        # without a controller: the classic law, the cheapest to build, which is never called
        self.has_controller = controller is not None
        self.loop = ServoLoop(sc, "ibvs" if controller is None else controller, oracle=bool(oracle))
        self._K = sc.intrinsics
        self._desired = np.asarray(sc.desired_px, dtype=np.float64).reshape(4, 2)
        self._bounds = ((cfg.u_min_px, cfg.u_max_px), (cfg.v_min_px, cfg.v_max_px))
        self._renderers: dict[str, RgbdRenderer] = {}

        W, H = self._K.width, self._K.height
        lo = np.tile(np.array([-W, -H], dtype=np.float32), 4)
        hi = np.tile(np.array([2 * W, 2 * H], dtype=np.float32), 4)
        obs: dict[str, spaces.Space[Any]] = {
            "features": spaces.Box(lo, hi, dtype=np.float32),
            "desired": spaces.Box(lo, hi, dtype=np.float32),
            "depths": spaces.Box(0.0, 10.0, shape=(4,), dtype=np.float32),
            "held": spaces.MultiBinary(1),
        }
        if self.image_obs:
            obs["image"] = spaces.Box(0, 255, shape=(H, W, 3), dtype=np.uint8)
        self.dict_space = spaces.Dict(obs)
        self.flat_obs = bool(flat_obs)
        #: Each key's slice of the flat observation (``flat_obs=True``), in its order.
        self.flat_slices: dict[str, slice] = {}
        at = 0
        for key, space in self.dict_space.spaces.items():
            n = spaces.flatdim(space)
            self.flat_slices[key] = slice(at, at + n)
            at += n
        self.observation_space: spaces.Space[Any] = (
            spaces.flatten_space(self.dict_space) if self.flat_obs else self.dict_space
        )
        if self.raw_action:
            s = self.twist_scale.astype(np.float32)
            self.action_space = spaces.Box(-s, s, dtype=np.float32)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        self._obs_lo, self._obs_hi = lo, hi
        self._features = np.zeros(8)
        self._depths = np.zeros(4)
        self._a_prev = np.zeros(6)
        self._n_lost = 0
        self._held = False
        self._initial_px = np.asarray(sc.initial_px, dtype=np.float64)

    def _start_posture(self, px: NDArray[np.float64]) -> NDArray[np.float64]:
        """The joint angles (n,) rad an episode from the corners ``px`` (4, 2) starts at.

        Raises:
            OutOfReachError: With :attr:`reach_check`, the start's straight camera path to
                the goal leaves the arm's reach.
            ScenarioError: The start itself is refused (the checks of a scenario file's
                ``initial_px``, :mod:`ibvs_sim.experiment.task_check`).
        """
        sc = self.scenario
        if np.array_equal(px, sc.initial_px):
            return self.loop.q0
        start = sc.replace(initial_px=px, path="")
        if self.reach_check:
            return plan_start(start).q0
        return initial_state(start)[1]

    # ------------------------------------------------------------------ gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode (see the module docstring for the initial pose)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"initial_px", "random_start"}
        if unknown:
            raise ConfigError(
                f"unknown reset options {sorted(unknown)}; valid: initial_px, random_start"
            )
        rng = self.np_random
        sc = self.scenario
        given = options.get("initial_px") is not None
        if given:
            px = np.asarray(options["initial_px"], dtype=np.float64)
            if px.shape != (4, 2) or not np.all(np.isfinite(px)):
                raise ConfigError(f"options['initial_px'] must be 4 finite (u, v) pixels, got {px}")
        random = not given and bool(options.get("random_start", self.random_start))
        for draw in range(REACH_DRAWS if random else 1):
            if random:
                px = sample_initial_features(sc, rng, self.pose_noise)
            elif not given:
                px = np.asarray(sc.initial_px, dtype=np.float64)
            what = "reset options['initial_px']" if given else "the random start"
            try:
                q0 = self._start_posture(px)
                break
            except OutOfReachError as exc:
                if not random:
                    raise ConfigError(f"{what} refused: {exc}") from None
                if draw == REACH_DRAWS - 1:
                    raise ConfigError(
                        f"no random start within the arm's reach in {REACH_DRAWS} draws "
                        f"(the last: {exc}); use a smaller pose_noise or reach_check=False"
                    ) from None
            except ScenarioError as exc:
                raise ConfigError(f"{what} refused: {exc}") from None
        self._initial_px = px.copy()
        self.loop.reset(seed=int(rng.integers(2**31 - 1)), q0=q0)
        self._a_prev = np.zeros(6)
        self._n_lost = 0
        self._features = px.reshape(8).copy()
        self._depths = self.loop.exact_corners()[:, 2].copy()
        det = self.loop.observe()
        self._take(det)
        e = self._error_px()
        info = {
            "step": 0,
            "t": 0.0,
            "initial_px": px.copy(),
            "mean_error_px": e,
            "detection_status": str(det.status),
        }
        return self._obs(), info

    def step(self, action: NDArray[np.float32]) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply the camera twist for one period and measure again."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (6,) or not np.all(np.isfinite(a)):
            raise ConfigError(f"action must be 6 finite numbers, got {action!r}")
        low = np.asarray(self.action_space.low, dtype=np.float64)
        high = np.asarray(self.action_space.high, dtype=np.float64)
        a = np.clip(a, low, high)
        twist = a if self.raw_action else a * self.twist_scale
        a_n = twist / self.twist_scale
        _, twist_measured = self.loop.act(twist)
        det = self.loop.observe()
        self._take(det)
        self._n_lost = 0 if det.status == "ok" else self._n_lost + 1
        f_true = self._true_features()
        e = self._error_px(f_true)
        success = bool(e < self.success_px)
        lost = self._n_lost >= self.lost_steps and not success
        w = self.weights
        err_term = -w.error * (e if np.isfinite(e) else 10 * w.error_scale_px) / w.error_scale_px
        viol = np.nan_to_num(f_true, nan=1e4)
        out_px = self._outside_px(viol)
        terms = {
            "error": float(err_term),
            "action": float(-w.action * np.mean(a_n**2)),
            "smoothness": float(-w.smoothness * np.mean((a_n - self._a_prev) ** 2)),
            "bounds": float(-w.bounds * out_px / 10.0),
            "success": float(w.success if success else 0.0),
            "lost": float(-w.lost if lost else 0.0),
        }
        reward = float(sum(terms.values()))
        self._a_prev = a_n
        k = self.loop.k
        truncated = bool(
            self.max_steps is not None and k >= self.max_steps and not (success or lost)
        )
        info = {
            "step": k,
            "t": k * self.loop.Ts,
            "mean_error_px": e,
            "detection_status": str(det.status),
            "is_success": success,
            "target_lost": lost,
            "reward_terms": terms,
            "twist_cmd": twist.copy(),
            "twist_measured": np.asarray(twist_measured, dtype=np.float64).copy(),
            "features_true": f_true.reshape(8).copy(),
        }
        return self._obs(), reward, bool(success or lost), truncated, info

    @property
    def controller(self) -> ServoController | None:
        """The controller given to the environment (None without one)."""
        return self.loop.controller if self.has_controller else None

    def controller_action(self) -> NDArray[np.float32]:
        """The controller's command for the current measurement, as an action.

        A measurement that is not "ok" is passed as NaN (the controller decelerates), as in
        the closed-loop runner; the twist is scaled into the action space.

        Raises:
            ConfigError: The environment has no controller, or no episode started.
        """
        if not self.has_controller:
            raise ConfigError("controller_action() needs ArmServoEnv(controller=...)")
        det = self.loop.last_measurement
        if det is None:
            raise ConfigError("controller_action() before reset()")
        if det.status == "ok":
            feats, deps = det.corners_px, det.depths
        else:
            feats, deps = np.full((4, 2), np.nan), np.full(4, np.nan)
        ctrl = self.loop.controller
        arm = self.loop.arm_state() if wants_arm(ctrl) else None
        out = checked_step(ctrl, self.loop.controller_name, feats, deps, self._desired, arm)
        twist = np.asarray(out.twist, dtype=np.float64).reshape(6)
        a = twist if self.raw_action else twist / self.twist_scale
        low = np.asarray(self.action_space.low, dtype=np.float64)
        high = np.asarray(self.action_space.high, dtype=np.float64)
        return np.clip(a, low, high).astype(np.float32)

    def render(self) -> NDArray[np.uint8] | None:
        """The wrist or overview view (H, W, 3) uint8 in "rgb_array" mode; None otherwise."""
        if self.render_mode != "rgb_array":
            return None
        return self._rgb(RENDER_CAMERAS[self.render_camera])

    def close(self) -> None:
        """Free the GL contexts (idempotent)."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        if getattr(self, "loop", None) is not None:
            self.loop.close()

    # ------------------------------------------------------------------ helpers

    def _take(self, det: Any) -> None:
        """Hold the latest valid measurement (and say whether this step's was held)."""
        self._held = det.status != "ok"
        if det.status == "ok":
            self._features = np.asarray(det.corners_px, dtype=np.float64).reshape(8).copy()
            self._depths = np.asarray(det.depths, dtype=np.float64).copy()

    def _true_features(self) -> NDArray[np.float64]:
        P = self.loop.exact_corners()
        if np.any(P[:, 2] <= 1e-6):
            return np.full((4, 2), np.nan)
        return self._K.project(P)

    def _error_px(self, f_true: NDArray[np.float64] | None = None) -> float:
        f = self._true_features() if f_true is None else f_true
        return float(np.linalg.norm(f - self._desired, axis=1).mean())

    def _outside_px(self, f: NDArray[np.float64]) -> float:
        (u0, u1), (v0, v1) = self._bounds
        exc = np.maximum.reduce(
            [np.zeros(4), u0 - f[:, 0], f[:, 0] - u1, v0 - f[:, 1], f[:, 1] - v1]
        )
        return float(exc.sum())

    def _rgb(self, camera: str) -> NDArray[np.uint8]:
        frame = self.loop.source.last_frame
        if camera == CAMERA and frame is not None and self.loop.renderer is not None:
            return frame[0].copy()
        r = self._renderers.get(camera)
        if r is None:
            r = self._renderers[camera] = RgbdRenderer(self.loop.model, camera)
        return r.render(self.loop.data)[0]

    def _obs(self) -> Any:
        obs = self._dict_obs()
        return spaces.flatten(self.dict_space, obs) if self.flat_obs else obs

    def _dict_obs(self) -> dict[str, NDArray[Any]]:
        obs: dict[str, NDArray[Any]] = {
            "features": np.clip(self._features, self._obs_lo, self._obs_hi).astype(np.float32),
            "desired": np.clip(self._desired.reshape(8), self._obs_lo, self._obs_hi).astype(
                np.float32
            ),
            "depths": np.clip(self._depths, 0.0, 10.0).astype(np.float32),
            "held": np.array([self._held], dtype=np.int8),
        }
        if self.image_obs:
            obs["image"] = self._rgb(CAMERA)
        return obs


#: The environment's first name (the scenarios' default robot is a UR3).
UR3ServoEnv = ArmServoEnv

__all__ = ["ENV_ID", "RENDER_CAMERAS", "ArmServoEnv", "RewardWeights", "UR3ServoEnv"]

"""Scenario files: TOML, validated on load into frozen dataclasses.

A scenario fixes the image-space task (initial and desired features), the target, the
sensor, the controller and IK settings, and the run length. The robot's initial
configuration is *derived*: the camera pose that sees the initial features is found by
PnP on the tag corners, then reached by inverse kinematics from ``robot.q_seed``.
See the README's "Scenario files" section for the schema.

Every problem (missing file, invalid TOML, unknown key, wrong type, out-of-range value,
an ill-posed task: see :mod:`ibvs_sim.experiment.task_check`) raises
:class:`~ibvs_sim.core.errors.ScenarioError` naming the file, the key, the value and what is
allowed. A :class:`Scenario` built or changed in code is checked the same way.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.experiment.arm_bounds import camera_speed_limits
from ibvs_sim.experiment.stall import StallConfig
from ibvs_sim.experiment.target_motion import TargetMotionConfig
from ibvs_sim.experiment.task_check import check_task
from ibvs_sim.sensor.camera_config import (
    PROFILE_NAMES,
    PROFILES,
    CalibrationConfig,
    CameraConfig,
    DepthConfig,
)
from ibvs_sim.sim.ik import IkConfig
from ibvs_sim.sim.robots import DEFAULT_ROBOT, ROBOTS
from ibvs_sim.utils.resources import scenarios_dir
from ibvs_sim.utils.toml_files import (
    builtin_tomls,
    name_and_description,
    parse_toml,
    read_text,
    resolve_toml,
)
from ibvs_sim.vision.backends import BACKENDS

FEATURE_SOURCES = ("rendered", "oracle")
#: Largest magnitude of any number in a scenario file. About the reciprocal of float64's
#: precision (2.2e-16): a setting beyond it swamps every quantity it is added to (a weight
#: of 1e308 overflows the QP's matrices), and no length, time, pixel or weight of a
#: scenario comes near it.
MAX_MAGNITUDE = 1e15
#: Longest run (s) of simulated time. The trajectory stays in memory, about 1.5 kB per
#: control step: an hour at 25 Hz is about 130 MB; a servoing task lasts seconds.
MAX_DURATION_S = 3600.0


@dataclass(frozen=True)
class TargetConfig:
    """Where the tag is.

    Attributes:
        side_m: Side of the tag's black square (m).
        position_m: Centre of the tag face in the world (m); the table top is z = 0.
        rpy_deg: Roll, pitch, yaw of the tag frame in the world (deg, fixed axes x-y-z).
        motion: How the tag moves about that start pose (the ``[target.motion]`` table;
            static by default), see :mod:`ibvs_sim.experiment.target_motion`.
    """

    side_m: float = 0.065
    position_m: tuple[float, float, float] = (0.543, 0.0, 0.042)
    rpy_deg: tuple[float, float, float] = (31.576, 18.702, -87.951)
    motion: TargetMotionConfig = field(default_factory=TargetMotionConfig)


@dataclass(frozen=True)
class SensorConfig:
    """How features are measured.

    Attributes:
        source: "rendered" (render RGB-D, detect the tag) or "oracle" (exact projection).
        pixel_noise_px: Standard deviation of the corner pixel noise (px).
        depth_noise_k_per_m: Depth noise coefficient k: sigma_Z = k Z^2 (m).
        drop_probability: Probability that a frame is lost.
        latency_steps: The image used at step k was taken this many control periods earlier.
        detector: Tag decoder of the rendered source, a key of
            :data:`ibvs_sim.vision.BACKENDS`: "opencv" or "apriltag3" (AprilTag 3, needs
            the optional extra ``ibvs_sim[apriltag]``).
    """

    source: str = "rendered"
    pixel_noise_px: float = 0.1
    depth_noise_k_per_m: float = 0.002
    drop_probability: float = 0.0
    latency_steps: int = 1
    detector: str = "opencv"


@dataclass(frozen=True)
class RobotConfig:
    """Robot settings.

    Attributes:
        model: The arm, a key of :data:`ibvs_sim.sim.robots.ROBOTS`.
        q_seed: Joint angles (rad) that seed the IK for the initial configuration; they
            pick the arm's branch (elbow up, wrist down). Empty: the robot's default
            (:attr:`~ibvs_sim.sim.robots.RobotSpec.q_seed`).
    """

    model: str = DEFAULT_ROBOT
    q_seed: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.model not in ROBOTS:
            raise ConfigError(f"robot.model={self.model!r} is unknown; valid: {', '.join(ROBOTS)}")
        spec = ROBOTS[self.model]
        if not self.q_seed:
            object.__setattr__(self, "q_seed", spec.q_seed)
        elif len(self.q_seed) != spec.n_joints:
            raise ConfigError(
                f"robot.q_seed must hold {spec.n_joints} joint angles for {self.model!r}, "
                f"got {len(self.q_seed)}"
            )


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    name: str
    description: str
    duration_s: float
    seed: int
    initial_px: NDArray[np.float64]  # (4, 2)
    desired_px: NDArray[np.float64]  # (4, 2)
    target: TargetConfig = field(default_factory=TargetConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    ik: IkConfig = field(default_factory=IkConfig)
    stall: StallConfig = field(default_factory=StallConfig)
    intrinsics: Intrinsics = PAPER_INTRINSICS
    camera: CameraConfig = field(default_factory=CameraConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    path: str = ""

    def __post_init__(self) -> None:
        """Refuse an ill-posed task (see :mod:`ibvs_sim.experiment.task_check`) and speed
        bounds the arm can never reach (see :mod:`ibvs_sim.experiment.arm_bounds`), however
        it was built."""
        c = self.controller
        _check_speed_bounds(c, self.path, self.robot.model)
        try:
            self.camera.check_timing(c.Ts)
        except ConfigError as exc:
            raise ScenarioError(f"{self.path}: {exc}" if self.path else str(exc)) from exc
        check_task(
            self.initial_px,
            self.desired_px,
            self.target.side_m,
            self.intrinsics,
            (c.u_min_px, c.u_max_px, c.v_min_px, c.v_max_px),
            where=self.path,
        )

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (nested configs are replaced whole)."""
        return dataclasses.replace(self, **changes)


def _check_speed_bounds(c: ControllerConfig, where: str, robot: str) -> None:
    """Refuse a speed bound above the largest camera speed the robot can produce."""
    v_cap, w_cap = camera_speed_limits(robot)
    for key, value, cap, unit in (
        ("controller.v_max", c.v_max, v_cap, "m/s"),
        ("controller.w_max", c.w_max, w_cap, "rad/s"),
    ):
        if value > cap:
            prefix = f"{where}: " if where else ""
            label = ROBOTS[robot].label
            raise ScenarioError(
                f"{prefix}{key} = {value!r} is invalid: the {label} cannot move its camera "
                f"faster than {cap:.3g} {unit} in any configuration (every joint at its "
                f"speed limit, every lever arm at its longest); {key.split('.')[1]} bounds "
                f"each component of the camera twist, in {unit}"
            )


# ----------------------------------------------------------------------------- loading

_TOP_KEYS = {
    "name",
    "description",
    "duration_s",
    "seed",
    "features",
    "target",
    "sensor",
    "robot",
    "controller",
    "ik",
    "stall",
    "camera",
    "calibration",
}


class _Ctx:
    """Error context: the file being read."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, key: str, value: Any, allowed: str) -> ScenarioError:
        return ScenarioError(f"{self.where}: {key} = {value!r} is invalid: {allowed}")


def _number(
    ctx: _Ctx,
    key: str,
    v: Any,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
    integer: bool = False,
) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ctx.fail(key, v, "expected " + ("an integer" if integer else "a number"))
    if integer and not isinstance(v, int):
        raise ctx.fail(key, v, "expected an integer")
    if not math.isfinite(v):
        raise ctx.fail(key, v, "expected a finite number")
    if abs(v) > MAX_MAGNITUDE:
        raise ctx.fail(key, v, f"expected a number of magnitude at most {MAX_MAGNITUDE:g}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ctx.fail(key, v, f"must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and v > hi:
        raise ctx.fail(key, v, f"must be <= {hi}")
    return v


def _vector(ctx: _Ctx, key: str, v: Any, n: int) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise ctx.fail(key, v, f"expected a list of {n} numbers")
    return tuple(float(_number(ctx, f"{key}[{i}]", x)) for i, x in enumerate(v))


def _points(ctx: _Ctx, key: str, v: Any, K: Intrinsics) -> NDArray[np.float64]:
    if not isinstance(v, list) or len(v) != 4:
        raise ctx.fail(key, v, "expected 4 pixel points [[u, v], ...] in order p1..p4")
    pts = np.array([_vector(ctx, f"{key}[{i}]", p, 2) for i, p in enumerate(v)])
    inside = K.in_image(pts)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise ctx.fail(
            f"{key}[{i}]", pts[i].tolist(), f"must lie inside the {K.width}x{K.height} image"
        )
    return pts


def _table(ctx: _Ctx, key: str, v: Any) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ctx.fail(key, v, "expected a table")
    return v


def _check_keys(ctx: _Ctx, section: str, table: dict[str, Any], allowed: set[str]) -> None:
    for k in table:
        if k not in allowed:
            name = f"{section}.{k}" if section else k
            raise ScenarioError(
                f"{ctx.where}: unknown key {name!r}; allowed: {', '.join(sorted(allowed))}"
            )


def _dataclass_from(
    ctx: _Ctx, section: str, cls: type, table: dict[str, Any], defaults: Any = None
) -> Any:
    """Build a frozen config dataclass from a TOML table, checking keys and types against
    the ``defaults`` instance (``cls()`` when None)."""
    fdefs = {f.name: f for f in dataclasses.fields(cls)}
    _check_keys(ctx, section, table, set(fdefs))
    defaults = cls() if defaults is None else defaults
    kwargs: dict[str, Any] = {}
    for k, v in table.items():
        default = getattr(defaults, k)
        key = f"{section}.{k}"
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise ctx.fail(key, v, "expected true or false")
        elif isinstance(default, str):
            if not isinstance(v, str):
                raise ctx.fail(key, v, "expected a string")
        elif isinstance(default, tuple):
            v = _vector(ctx, key, v, len(default))
        elif isinstance(default, int):
            v = int(_number(ctx, key, v, integer=True))
        elif isinstance(default, float):
            v = float(_number(ctx, key, v))
        kwargs[k] = v
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ScenarioError(f"{ctx.where}: [{section}] {exc}") from exc


def _parse(raw: dict[str, Any], where: str, default_name: str) -> Scenario:
    ctx = _Ctx(where)
    _check_keys(ctx, "", raw, _TOP_KEYS)
    K = PAPER_INTRINSICS
    name, desc = name_and_description(raw, default_name, ctx.fail)
    duration = float(
        _number(
            ctx, "duration_s", raw.get("duration_s", 12.0), lo=0.0, lo_open=True, hi=MAX_DURATION_S
        )
    )
    seed = int(_number(ctx, "seed", raw.get("seed", 0), lo=0, integer=True))

    if "features" not in raw:
        raise ScenarioError(f"{where}: missing table [features] with initial_px and desired_px")
    feats = _table(ctx, "features", raw["features"])
    _check_keys(ctx, "features", feats, {"initial_px", "desired_px"})
    for k in ("initial_px", "desired_px"):
        if k not in feats:
            raise ScenarioError(f"{where}: missing key features.{k} (4 pixel points)")
    initial = _points(ctx, "features.initial_px", feats["initial_px"], K)
    desired = _points(ctx, "features.desired_px", feats["desired_px"], K)

    robot_raw = _table(ctx, "robot", raw.get("robot", {}))
    model = robot_raw.get("model", DEFAULT_ROBOT)
    if not isinstance(model, str) or model not in ROBOTS:
        raise ctx.fail("robot.model", model, f"allowed: {', '.join(ROBOTS)}")
    robot = _dataclass_from(ctx, "robot", RobotConfig, robot_raw, RobotConfig(model=model))
    target_raw = dict(_table(ctx, "target", raw.get("target", {})))
    spec = ROBOTS[model]
    target_raw.setdefault("position_m", list(spec.target_position_m))
    target_raw.setdefault("rpy_deg", list(spec.target_rpy_deg))
    motion_raw = target_raw.pop("motion", {})
    target = _dataclass_from(ctx, "target", TargetConfig, target_raw)
    motion = _dataclass_from(
        ctx, "target.motion", TargetMotionConfig, _table(ctx, "target.motion", motion_raw)
    )
    target = dataclasses.replace(target, motion=motion)
    _number(ctx, "target.side_m", target.side_m, lo=0.0, lo_open=True, hi=1.0)
    sensor = _dataclass_from(
        ctx, "sensor", SensorConfig, _table(ctx, "sensor", raw.get("sensor", {}))
    )
    if sensor.source not in FEATURE_SOURCES:
        raise ctx.fail("sensor.source", sensor.source, f"allowed: {', '.join(FEATURE_SOURCES)}")
    _number(ctx, "sensor.pixel_noise_px", sensor.pixel_noise_px, lo=0.0)
    _number(ctx, "sensor.depth_noise_k_per_m", sensor.depth_noise_k_per_m, lo=0.0)
    _number(ctx, "sensor.drop_probability", sensor.drop_probability, lo=0.0, hi=1.0)
    _number(ctx, "sensor.latency_steps", sensor.latency_steps, lo=0, hi=50, integer=True)
    if sensor.detector not in BACKENDS:
        raise ctx.fail("sensor.detector", sensor.detector, f"allowed: {', '.join(BACKENDS)}")
    controller_raw = dict(_table(ctx, "controller", raw.get("controller", {})))
    feedforward = controller_raw.pop("feedforward", "auto")
    if not (isinstance(feedforward, bool) or feedforward == "auto"):
        raise ctx.fail("controller.feedforward", feedforward, 'expected "auto", true or false')
    controller = _dataclass_from(ctx, "controller", ControllerConfig, controller_raw)
    controller = dataclasses.replace(controller, feedforward=feedforward)
    ik = _dataclass_from(ctx, "ik", IkConfig, _table(ctx, "ik", raw.get("ik", {})))
    stall = _dataclass_from(ctx, "stall", StallConfig, _table(ctx, "stall", raw.get("stall", {})))
    camera = _camera(ctx, _table(ctx, "camera", raw.get("camera", {})))
    calibration = _calibration(ctx, _table(ctx, "calibration", raw.get("calibration", {})))
    if duration < controller.Ts:
        raise ctx.fail(
            "duration_s", duration, f"must cover at least one period ({controller.Ts} s)"
        )
    return Scenario(
        name=name,
        description=desc,
        duration_s=duration,
        seed=seed,
        initial_px=initial,
        desired_px=desired,
        target=target,
        sensor=sensor,
        robot=robot,
        controller=controller,
        ik=ik,
        stall=stall,
        intrinsics=K,
        camera=camera,
        calibration=calibration,
        path=where,
    )


def _camera(ctx: _Ctx, table: dict[str, Any]) -> CameraConfig:
    """``[camera]``: the profile's values, then the keys set beside it."""
    table = dict(table)
    profile = table.pop("profile", "ideal")
    if not isinstance(profile, str) or profile not in PROFILE_NAMES:
        raise ctx.fail("camera.profile", profile, f"allowed: {', '.join(PROFILE_NAMES)}")
    base = PROFILES[profile]
    depth_raw = _table(ctx, "camera.depth", table.pop("depth", {}))
    rate = table.pop("frame_rate_hz", base.frame_rate_hz)
    if rate is not None:
        rate = float(_number(ctx, "camera.frame_rate_hz", rate, lo=0.0, lo_open=True))
    _check_keys(ctx, "camera", table, {f.name for f in dataclasses.fields(CameraConfig)})
    cam = _dataclass_from(ctx, "camera", CameraConfig, table, base)
    typed = _dataclass_from(ctx, "camera.depth", DepthConfig, depth_raw, base.depth)
    changes = {f: getattr(cam, f) for f in table}
    try:
        depth = dataclasses.replace(base.depth, **{f: getattr(typed, f) for f in depth_raw})
        return dataclasses.replace(base, **changes, frame_rate_hz=rate, depth=depth)
    except ConfigError as exc:
        raise ScenarioError(f"{ctx.where}: {exc}") from exc


def _calibration(ctx: _Ctx, table: dict[str, Any]) -> CalibrationConfig:
    """``[calibration]``: what the detector, the controller and the IK believe."""
    table = dict(table)
    dist = table.pop("distortion", None)
    if dist is not None:
        dist = _vector(ctx, "calibration.distortion", dist, 5)
    cal = _dataclass_from(ctx, "calibration", CalibrationConfig, table)
    try:
        return dataclasses.replace(cal, distortion=dist)
    except ConfigError as exc:
        raise ScenarioError(f"{ctx.where}: {exc}") from exc


#: Folder of the generality suite's tasks, under the scenarios folder; also the prefix
#: of their qualified names (``suite/rot_p045``).
SUITE_FOLDER = "suite"


def builtin_scenarios() -> dict[str, Path]:
    """Names and paths of the scenarios shipped with the package (not the suite's tasks)."""
    return builtin_tomls(scenarios_dir())


def suite_scenarios() -> dict[str, Path]:
    """Names (file stems) and paths of the generality suite's tasks."""
    return builtin_tomls(scenarios_dir() / SUITE_FOLDER)


def named_scenarios() -> dict[str, Path]:
    """Every scenario that runs by name: the built-in ones, then the suite's tasks.

    A suite task is named ``suite/NAME``, and plain ``NAME`` too unless a built-in
    scenario has that name (the suite's ``test1``, ``test2`` and ``visibility`` are its
    own versions of them: ``test1`` is the built-in one, ``suite/test1`` the suite's).
    """
    out = dict(builtin_scenarios())
    for name, path in suite_scenarios().items():
        out.setdefault(name, path)
    for name, path in suite_scenarios().items():
        out[f"{SUITE_FOLDER}/{name}"] = path
    return out


def scenario_listing() -> list[tuple[str, Path, str]]:
    """``(name, path, group)`` of every scenario, each once under its shortest name: the
    built-in ones (group "scenario"), then the suite's tasks (group "suite"; ``suite/NAME``
    where a built-in scenario has the plain name)."""
    top = builtin_scenarios()
    out = [(name, path, "scenario") for name, path in top.items()]
    for name, path in suite_scenarios().items():
        out.append((f"{SUITE_FOLDER}/{name}" if name in top else name, path, "suite"))
    return out


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """Path of a scenario given by name (``"test1"``, ``"rot_p045"``, ``"suite/test1"``;
    see :func:`named_scenarios`) or by a file path."""
    return resolve_toml(
        name_or_path,
        named_scenarios(),
        "scenario",
        ScenarioError,
        list_hint="; 'ibvs-sim scenarios' lists them",
        shown=[name for name, _, _ in scenario_listing()],
    )


def load_scenario(
    name_or_path: str | Path, robot: str | None = None, camera: str | None = None
) -> Scenario:
    """Load and validate a scenario by built-in name or path.

    Args:
        name_or_path: A built-in name or a file.
        robot: Run it on this robot instead of its own (:func:`with_robot`).
        camera: Take this camera profile (``[camera] profile``) instead of the file's
            ``[camera]`` table.

    Raises:
        ScenarioError: With the file, the key, the value and what is allowed.
    """
    path = resolve_scenario_path(name_or_path)
    text = read_text(path, "scenario", ScenarioError)
    if robot is None and camera is None:
        return loads_scenario(text, where=str(path), default_name=path.stem)
    raw = parse_toml(text, str(path), ScenarioError)
    if robot is not None:
        raw = with_robot(raw, robot)
    if camera is not None:
        raw = {**raw, "camera": {"profile": camera}}
    return scenario_from_table(raw, str(path), default_name=path.stem)


def with_robot(raw: dict[str, Any], robot: str) -> dict[str, Any]:
    """A parsed scenario table moved onto another robot.

    The image-space task stays; the set-up follows the robot: ``[robot]`` becomes
    ``model = robot`` (the file's ``q_seed`` picks a branch of its own robot, so it goes),
    and a target pose that is the file robot's default set-up (absent, or equal to it)
    becomes the new robot's. Any other target pose is a place in the world and stays.

    Raises:
        ScenarioError: ``robot`` is not a shipped robot.
    """
    if robot not in ROBOTS:
        raise ScenarioError(f"robot {robot!r} is unknown; valid: {', '.join(ROBOTS)}")
    out = dict(raw)
    own_raw = raw.get("robot", {})
    own = own_raw.get("model", DEFAULT_ROBOT) if isinstance(own_raw, dict) else DEFAULT_ROBOT
    if own == robot or own not in ROBOTS:
        out["robot"] = {**(own_raw if isinstance(own_raw, dict) else {}), "model": robot}
        return out
    out["robot"] = {"model": robot}
    target = raw.get("target", {})
    if isinstance(target, dict):
        target = dict(target)
        spec = ROBOTS[own]
        for key, default in (
            ("position_m", spec.target_position_m),
            ("rpy_deg", spec.target_rpy_deg),
        ):
            value = target.get(key)
            if isinstance(value, list) and len(value) == 3 and _same_vector(value, default):
                del target[key]
        out["target"] = target
    return out


def _same_vector(value: list[Any], default: tuple[float, ...]) -> bool:
    try:
        return bool(np.allclose(np.asarray(value, dtype=float), default, rtol=0, atol=1e-9))
    except (TypeError, ValueError):
        return False


def loads_scenario(text: str, where: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse and validate a scenario from TOML text."""
    return _parse(parse_toml(text, where, ScenarioError), where, default_name)


def scenario_table(name_or_path: str | Path) -> tuple[dict[str, Any], Path]:
    """The parsed TOML table of a scenario file (not yet validated) and its path."""
    path = resolve_scenario_path(name_or_path)
    return parse_toml(read_text(path, "scenario", ScenarioError), str(path), ScenarioError), path


def scenario_from_table(
    raw: dict[str, Any], where: str = "<table>", default_name: str = "scenario"
) -> Scenario:
    """Validate a scenario given as a parsed TOML table (the checks of :func:`load_scenario`)."""
    return _parse(raw, where, default_name)

"""Render one view of a scene (``ibvs-sim render``): a check that the stack works.

The default scene (the default robot at its home joint angles, default tag), or a
scenario's start (its tag, the arm at the joint angles that see ``initial_px``), from the
wrist or the overview camera. Writes ``{view}_rgb.png`` and ``{view}_depth.png``, the
metric depth with a colour bar in metres.

The wrist view of a scenario whose ``[camera]`` is not ideal, or of a camera moving at a
twist (``camera_twist``), is formed as that camera takes it (lens, exposure, rolling
shutter, noise, stereo depth: :class:`~ibvs_sim.sensor.camera.formation.FrameFormer`),
and its depth is also written as ``wrist_depth.npy`` (m, 0 or inf = invalid). The arm
moves the camera at the twist with constant joint velocities ``qdot = J^+ xi`` (exact to
first order over the frame's few milliseconds); the frame's middle row is exposed at the
start pose.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import mujoco
import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, transform_points
from ibvs_sim.sim.render import RgbdRenderer, intrinsics_from_model
from ibvs_sim.sim.robots import DEFAULT_ROBOT, robot_spec
from ibvs_sim.sim.scene import (
    VIEW_CAMERAS,
    build_scene,
    reset_scene,
    set_joint_positions,
    set_tag_pose,
)
from ibvs_sim.sim.target import TagSpec, corners_world

if TYPE_CHECKING:
    import matplotlib.figure

    from ibvs_sim.experiment.scenario import Scenario


#: Share of the valid pixels :func:`depth_range_m` may leave outside the scale at each end.
DEPTH_OUTLIER_SHARE = 1e-4
#: Margin added beyond the robust extremes, as a share of their span (of their log span
#: on a log scale).
DEPTH_MARGIN = 0.03
#: Smallest span of the scale (m), for a view of one flat surface.
DEPTH_MIN_SPAN_M = 0.002
#: Above this ratio of the farthest to the nearest depth the scale is logarithmic.
DEPTH_LOG_RATIO = 2.0
_LOG_TICKS_M = tuple(m * 10.0**e for e in range(-2, 3) for m in (1, 2, 3, 5))


def depth_range_m(depth: np.ndarray) -> tuple[float, float]:
    """Colour-scale limits of a depth map (m) that clip none of its surfaces.

    Over the valid pixels (finite, > 0): from the 0.01th to the 99.99th percentile, so a
    few stray pixels do not stretch the scale, widened by 3 % of that span at both ends
    (of the log span where :func:`depth_log_scale` holds) and to at least 2 mm, so the
    nearest and the farthest surface keep their colour instead of sitting at the scale's
    end. Every surface covering more than 0.01 % of the image lies inside the scale.
    """
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size == 0:
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.quantile(valid, [DEPTH_OUTLIER_SHARE, 1 - DEPTH_OUTLIER_SHARE]))
    if hi / lo > DEPTH_LOG_RATIO:
        f = (hi / lo) ** DEPTH_MARGIN
        return lo / f, hi * f
    pad = DEPTH_MARGIN * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if hi - lo < DEPTH_MIN_SPAN_M:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - DEPTH_MIN_SPAN_M / 2, mid + DEPTH_MIN_SPAN_M / 2
    return max(lo, 0.0), hi


def depth_log_scale(lo: float, hi: float) -> bool:
    """Whether a depth scale from ``lo`` to ``hi`` (m) is drawn logarithmically: where the
    farthest surface is more than :data:`DEPTH_LOG_RATIO` times as far as the nearest (a
    view of the table with the floor behind it), so the near surfaces keep their contrast.
    """
    return lo > 0 and hi / lo > DEPTH_LOG_RATIO


def depth_figure(depth: np.ndarray, title: str = "") -> matplotlib.figure.Figure:
    """The depth map (m) in colour (near = warm, no surface = black) with a colour bar in m.

    The scale is :func:`depth_range_m`, logarithmic where :func:`depth_log_scale` says so;
    the bar's ends are arrows when stray pixels lie beyond it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize

    lo, hi = depth_range_m(depth)
    norm = LogNorm(lo, hi) if depth_log_scale(lo, hi) else Normalize(lo, hi)
    h, w = depth.shape
    fig, ax = plt.subplots(figsize=(w / 100 + 1.4, h / 100 + 0.5), dpi=100)
    cmap = matplotlib.colormaps["turbo_r"].with_extremes(bad="black")
    im = ax.imshow(np.ma.masked_invalid(depth), cmap=cmap, norm=norm)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    valid = depth[np.isfinite(depth) & (depth > 0)]
    below, above = bool(np.any(valid < lo)), bool(np.any(valid > hi))
    extend = {(False, False): "neither", (True, False): "min", (False, True): "max"}
    bar = fig.colorbar(
        im, ax=ax, fraction=0.05, pad=0.02, extend=extend.get((below, above), "both")
    )
    bar.set_label("depth (m)" + (", log scale" if isinstance(norm, LogNorm) else ""))
    if isinstance(norm, LogNorm):  # ticks in plain metres: 0.1, 0.2, 0.5, 1, ...
        ticks = [t for t in _LOG_TICKS_M if lo <= t <= hi]
        bar.ax.minorticks_off()
        bar.set_ticks(ticks, labels=[f"{t:g}" for t in ticks])
    fig.tight_layout()
    return fig


def _scenario_scene(scenario: Scenario) -> tuple[mujoco.MjModel, mujoco.MjData, TagSpec]:
    """The scene at a scenario's start: its tag where it starts, the arm at ``q0``."""
    from ibvs_sim.experiment.setup_pose import initial_state
    from ibvs_sim.experiment.target_motion import motion_function

    tag = TagSpec(side_m=scenario.target.side_m)
    T_world_tag, q0 = initial_state(scenario)
    robot = scenario.robot.model
    model = build_scene(tag, T_world_tag, intrinsics=scenario.intrinsics, robot=robot)
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    motion = motion_function(scenario.target.motion, T_world_tag)
    set_tag_pose(model, data, T_world_tag if motion is None else motion(0.0), forward=False)
    set_joint_positions(model, data, q0, robot=robot)
    return model, data, tag


def render_snapshot(
    out_dir: Path,
    tag: TagSpec | None = None,
    *,
    scenario: Scenario | None = None,
    camera: str = "wrist",
    camera_twist: tuple[float, ...] | None = None,
    robot: str | None = None,
) -> dict[str, Any]:
    """Render a view and write its RGB and depth PNGs into ``out_dir``.

    Args:
        out_dir: Output folder (created).
        tag: Tag of the default scene (ignored with a scenario, which has its own).
        scenario: Render this scenario's start instead of the default scene.
        camera: "wrist" or "overview".
        camera_twist: ``(vx, vy, vz, wx, wy, wz)`` of the wrist camera during the frame
            (m/s, rad/s, OpenCV camera frame); None: still.
        robot: The default scene's arm (a name in :data:`~ibvs_sim.sim.robots.ROBOTS`), at
            its home posture over its default tag; None: the default robot. Ignored with a
            scenario, which names its own.

    Returns:
        A JSON-ready summary: file paths, the view and MuJoCo camera name, its intrinsics
        (px), the tag corners p1..p4 projected from ground truth (px), the depth at the
        image centre and the colour bar's range (m).
    """
    if camera not in VIEW_CAMERAS:
        raise ConfigError(f"camera {camera!r}; valid: {', '.join(VIEW_CAMERAS)}")
    if scenario is None:
        tag = tag or TagSpec()
        arm = robot_spec(DEFAULT_ROBOT if robot is None else robot)
        model = build_scene(tag, arm.home_tag_pose_array(), robot=arm)
        data = mujoco.MjData(model)
        reset_scene(model, data, robot=arm)
        name = "default scene" if arm.name == DEFAULT_ROBOT else f"{arm.name}'s default scene"
    else:
        model, data, tag = _scenario_scene(scenario)
        arm, name = robot_spec(scenario.robot.model), scenario.name
    cam = VIEW_CAMERAS[camera]
    camera_cfg = scenario.camera if scenario is not None else None
    formed = camera_twist is not None or (camera_cfg is not None and not camera_cfg.is_ideal)
    if formed and camera != "wrist":
        raise ConfigError("--camera-twist and a scenario's [camera] apply to the wrist view only")
    if formed:
        info = _formed_snapshot(out_dir, model, data, tag, scenario, camera_twist, name)
        return {**info, "robot": arm.name}
    with RgbdRenderer(model, cam) as renderer:
        rgb, depth = renderer.render(data)
        T_world_cam = renderer.T_world_cam(data)
        K = renderer.intrinsics
    out_dir.mkdir(parents=True, exist_ok=True)
    rgb_path, depth_path = out_dir / f"{camera}_rgb.png", out_dir / f"{camera}_depth.png"
    cv2.imwrite(str(rgb_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    import matplotlib.pyplot as plt

    fig = depth_figure(depth, f"{name}: {camera} camera depth")
    fig.savefig(depth_path)
    plt.close(fig)
    corners_cam = transform_points(inv_T(T_world_cam), corners_world(model, data, tag.side_m))
    return {
        "rgb_png": str(rgb_path),
        "depth_png": str(depth_path),
        "scenario": None if scenario is None else scenario.name,
        "robot": arm.name,
        "view": camera,
        "camera": cam,
        "intrinsics": asdict(K),
        "tag_corners_px": np.round(K.project(corners_cam), 2).tolist(),
        "center_depth_m": float(depth[K.height // 2, K.width // 2]),
        "depth_range_m": list(depth_range_m(depth)),
    }


def _arm_qdot(
    model: mujoco.MjModel, data: mujoco.MjData, cam: str, twist: np.ndarray
) -> np.ndarray:
    """Joint velocities (nv,) that move camera ``cam`` at the body ``twist`` (OpenCV frame):
    the least-squares solution through the camera's Jacobian."""
    from ibvs_sim.core.frames import T_world_cv_from_mjcam

    mujoco.mj_forward(model, data)
    cid = model.camera(cam).id
    T = T_world_cv_from_mjcam(data.cam_xpos[cid], data.cam_xmat[cid])
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, jacr, data.cam_xpos[cid], model.cam_bodyid[cid])
    R = T[:3, :3]
    xi_world = np.concatenate([R @ twist[:3], R @ twist[3:]])
    return np.linalg.pinv(np.vstack([jacp, jacr])) @ xi_world


def _formed_snapshot(
    out_dir: Path,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tag: TagSpec,
    scenario: Scenario | None,
    camera_twist: tuple[float, ...] | None,
    name: str,
) -> dict[str, Any]:
    """The wrist view formed by the scenario's camera while it moves at ``camera_twist``
    (``name``: the scene's, for the depth figure's title)."""
    from ibvs_sim.core.frames import T_world_cv_from_mjcam
    from ibvs_sim.core.lens import Lens
    from ibvs_sim.sensor.camera.formation import FrameFormer
    from ibvs_sim.sensor.camera_config import CameraConfig

    cam = VIEW_CAMERAS["wrist"]
    camera_cfg = scenario.camera if scenario is not None else CameraConfig()
    twist = np.zeros(6) if camera_twist is None else np.asarray(camera_twist, dtype=float)
    if twist.shape != (6,) or not np.isfinite(twist).all():
        raise ConfigError(f"--camera-twist {list(twist)!r} must be 6 finite numbers")
    mujoco.mj_forward(model, data)
    qdot = _arm_qdot(model, data, cam, twist)
    q_start = data.qpos.copy()
    t_mid = 0.5 * (camera_cfg.exposure_s + camera_cfg.readout_s)

    def scene_at(t: float) -> mujoco.MjData:
        data.qpos[:] = q_start
        mujoco.mj_integratePos(model, data.qpos, qdot, t - t_mid)  # keeps quaternions valid
        mujoco.mj_forward(model, data)
        return data

    former = FrameFormer(model, cam, camera_cfg)
    try:
        seed = scenario.seed if scenario is not None else 0
        frame = former.form(scene_at, 0.0, np.random.default_rng(seed))
        depth = np.asarray(frame.depth)  # the whole image (formed where read)
    finally:
        former.close()
    scene_at(t_mid)  # the pose at the frame's time
    cid = model.camera(cam).id
    T_world_cam = T_world_cv_from_mjcam(data.cam_xpos[cid], data.cam_xmat[cid])
    K = intrinsics_from_model(model, cam)
    lens = Lens(K, tuple(float(c) for c in camera_cfg.distortion))  # type: ignore[arg-type]
    out_dir.mkdir(parents=True, exist_ok=True)
    rgb_path, depth_path = out_dir / "wrist_rgb.png", out_dir / "wrist_depth.png"
    npy_path = out_dir / "wrist_depth.npy"
    cv2.imwrite(str(rgb_path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    np.save(npy_path, depth)
    import matplotlib.pyplot as plt

    fig = depth_figure(depth, f"{name}: wrist camera depth ({camera_cfg.profile})")
    fig.savefig(depth_path)
    plt.close(fig)
    corners_cam = transform_points(inv_T(T_world_cam), corners_world(model, data, tag.side_m))
    px = K.project(corners_cam)
    centre = float(depth[K.height // 2, K.width // 2])
    return {
        "rgb_png": str(rgb_path),
        "depth_png": str(depth_path),
        "depth_npy": str(npy_path),
        "scenario": None if scenario is None else scenario.name,
        "view": "wrist",
        "camera": cam,
        "camera_profile": camera_cfg.profile,
        "camera_twist": twist.tolist(),
        "frame_time_s": frame.frame_time_s,
        "intrinsics": asdict(K),
        "tag_corners_px": np.round(px, 2).tolist(),
        "tag_corners_distorted_px": np.round(lens.distort(px), 2).tolist(),
        "center_depth_m": centre,
        "depth_range_m": list(depth_range_m(depth)),
    }

"""The video of a recorded run (``ibvs-sim replay FILE.rrd --video FILE.mp4``).

Everything comes from the recording: the wrist images are its JPEG frames (oracle
recordings have none: the wrist view is then rendered from the recorded joint angles and
tag pose, which the recording holds exactly), the corners detected in each frame, the
features used, the predictions and the exact errors are its per-step values; the overview
camera is rendered from the recorded state. The layout is that of :mod:`ibvs_sim.video.writer`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ibvs_sim.video.writer import FrameInfo, VideoComposer

if TYPE_CHECKING:
    from ibvs_sim.record.replay import RecordedEpisode, RecordingContents


def _blobs(rb: Any, column: str) -> list[bytes]:
    """The encoded image of each row of an ``EncodedImage`` record batch."""
    col = rb.column(column)
    out = []
    for i in range(len(col)):
        inner = col[i].values  # the row's batch of blobs (one image)
        out.append(inner[0].values.to_numpy(zero_copy_only=False).tobytes())
    return out


def recorded_frames(
    path: str | Path, controller: str
) -> tuple[dict[int, bytes], dict[int, np.ndarray]]:
    """The JPEG wrist image and the detected corners (n, 2) px of each step, by step."""
    from ibvs_sim.core.extras import require_extra

    rr = require_extra("rerun", "record")
    img = f"/{rr.escape_entity_path_part(controller)}/world/camera/image"
    jpegs: dict[int, bytes] = {}
    detected: dict[int, np.ndarray] = {}
    for ch in rr.chunk.RrdReader(str(path)).stream():
        if ch.is_static or not ch.entity_path.startswith(img):
            continue
        rb = ch.to_record_batch()
        steps = rb.column("step").to_pylist()
        if ch.entity_path == f"{img}/rgb" and "EncodedImage:blob" in rb.schema.names:
            for k, blob in zip(steps, _blobs(rb, "EncodedImage:blob"), strict=True):
                jpegs.setdefault(k, blob)
        elif ch.entity_path == f"{img}/features/detected":
            for k, pts in zip(steps, rb.column("Points2D:positions").to_pylist(), strict=True):
                detected.setdefault(k, np.asarray(pts or [], dtype=float).reshape(-1, 2))
    return jpegs, detected


def _tag_side_m(setup: dict[str, Any]) -> float:
    """The tag side of a recorded run (from its setup, else its scenario, else the default)."""
    if "tag_side_m" in setup:
        return float(setup["tag_side_m"])
    from ibvs_sim.experiment.scenario import load_scenario

    for ref in (setup.get("scenario_path"), setup.get("scenario")):
        if ref:
            try:
                return float(load_scenario(ref).target.side_m)
            except Exception:  # the file moved, or a name no longer built in
                continue
    from ibvs_sim.sim.target import TagSpec

    return TagSpec().side_m


class _StateRenderer:
    """Renders the wrist and overview cameras of a recorded state (q, tag pose)."""

    def __init__(self, ep: RecordedEpisode) -> None:
        import mujoco

        from ibvs_sim.core.camera import Intrinsics
        from ibvs_sim.sim.render import RgbdRenderer
        from ibvs_sim.sim.robots import DEFAULT_ROBOT
        from ibvs_sim.sim.scene import CAMERA, OVERVIEW_CAMERA, build_scene
        from ibvs_sim.sim.target import TagSpec

        tr = ep.trajectory
        K = Intrinsics(**ep.setup["intrinsics"])
        tag = TagSpec(side_m=_tag_side_m(ep.setup))
        self.robot = str(ep.setup.get("robot", DEFAULT_ROBOT))
        self.model = build_scene(tag, tr.T_world_tag[0], intrinsics=K, robot=self.robot)
        self.data = mujoco.MjData(self.model)
        self.wrist = RgbdRenderer(self.model, CAMERA)
        self.overview = RgbdRenderer(self.model, OVERVIEW_CAMERA)

    def set_state(self, q: np.ndarray, T_world_tag: np.ndarray) -> None:
        from ibvs_sim.sim.scene import set_joint_positions, set_tag_pose

        set_tag_pose(self.model, self.data, T_world_tag, forward=False)
        set_joint_positions(self.model, self.data, q, robot=self.robot)

    def close(self) -> None:
        self.wrist.close()
        self.overview.close()


def _episode_frames(path: Path, ep: RecordedEpisode, scale: float) -> Any:
    """Yield the :class:`FrameInfo` of every recorded step of one episode."""
    import cv2

    tr = ep.trajectory
    setup = ep.setup
    cfg = setup.get("controller_config", {})
    bounds = tuple(float(cfg[k]) for k in ("u_min_px", "u_max_px", "v_min_px", "v_max_px"))
    desired = np.asarray(setup["desired"], dtype=float).reshape(4, 2)
    jpegs, detected = recorded_frames(path, ep.controller)
    scene = _StateRenderer(ep)
    label = f"{setup.get('scenario', '')} / {ep.controller}"
    size = (int(setup["intrinsics"]["width"]), int(setup["intrinsics"]["height"]))
    try:
        for k in range(len(tr.t)):
            scene.set_state(tr.q[k], tr.T_world_tag[k])
            if k in jpegs:
                bgr = cv2.imdecode(np.frombuffer(jpegs[k], np.uint8), cv2.IMREAD_COLOR)
                wrist = np.ascontiguousarray(bgr[..., ::-1])
            else:
                wrist = scene.wrist.render_rgb(scene.data, scale)
            det = detected.get(k, np.zeros((0, 2)))
            pred = tr.predicted[k]
            yield FrameInfo(
                label=label,
                t=float(tr.t[k]),
                error_px=float(np.linalg.norm(tr.features_true[k] - desired, axis=1).mean()),
                wrist=wrist,
                overview=scene.overview.render_rgb(scene.data, scale),
                desired=desired,
                detected=det,
                used=np.asarray(tr.features[k], dtype=float),
                predicted=pred.reshape(-1, 4, 2) if np.all(np.isfinite(pred)) else None,
                bounds=bounds,  # type: ignore[arg-type]
                status="ok" if len(det) == 4 else "no detection",
                image_size=size,
            )
    finally:
        scene.close()


def write_replay_video(contents: RecordingContents, out: str | Path) -> int:
    """Write the video of every recorded episode in ``contents``; returns the frame count.

    Raises:
        ConfigError: The file cannot be written, or the recording holds no step.
    """
    from ibvs_sim.core.errors import ConfigError

    eps = [
        contents.episodes[c]
        for c in contents.controllers
        if c in contents.episodes and contents.episodes[c].trajectory is not None
    ]
    if not eps:
        raise ConfigError(f"{str(contents.path)!r} holds no recorded step to make a video of")
    fps = 1.0 / float(eps[0].setup["Ts"])
    with VideoComposer(out, [ep.controller for ep in eps], fps) as video:
        for ep in eps:
            for fi in _episode_frames(contents.path, ep, video.scale):
                video.add(ep.controller, fi)
    return video.n_frames


__all__ = ["recorded_frames", "write_replay_video"]

"""Videos of episodes (``ibvs-sim run|compare|replay --video FILE.mp4``).

Each frame shows, per controller, the wrist image with the features drawn on it (the
output bounds, the desired features as rings, the corners detected in this frame as dots,
the predicted feature paths over the horizon as lines) beside the overview camera, with
the controller, the time and the mean pixel error of the exact features overlaid. One
controller: the two views side by side at full size (1280 x 480); several (``compare``):
one column per controller, the wrist view above the overview at half size (320 x 480
each). One frame per control step, so the video plays in real time (25 fps at Ts = 0.04 s).

Encoding is H.264 (yuv420p) through imageio's ffmpeg writer (the ffmpeg binary ships with
imageio-ffmpeg), with the ``veryfast`` preset: ffmpeg encodes in its own process while the
loop runs. Several controllers are buffered as JPEG tiles (about 25 kB a step each) and
joined at the end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.extras import require_extra
from ibvs_sim.experiment.loop_hooks import LoopHook
from ibvs_sim.utils.closing import ClosesOnExit

if TYPE_CHECKING:
    from ibvs_sim.experiment.runner import ServoLoop

#: Accepted file suffixes.
VIDEO_SUFFIXES = (".mp4",)
#: Point colours p1..p4 (RGB), as in the figures and the rerun recording.
POINT_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180), (255, 127, 14))
_BOUNDS_COLOR = (255, 220, 0)
_TEXT_COLOR = (255, 255, 255)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_JPEG_QUALITY = 90


def check_video_path(path: str | Path) -> Path:
    """Check, before a run, that a video can be written there; returns the path.

    Raises:
        ConfigError: Wrong suffix, a folder, a missing folder, or no ffmpeg.
    """
    p = Path(path)
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError(f"video file {str(p)!r} must end in {' or '.join(VIDEO_SUFFIXES)}")
    if p.is_dir():
        raise ConfigError(f"video file {str(p)!r} is a folder")
    if not p.parent.is_dir():
        raise ConfigError(f"video file {str(p)!r}: folder {str(p.parent)!r} does not exist")
    require_extra("imageio", "video")
    imageio_ffmpeg = require_extra("imageio_ffmpeg", "video")
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except Exception as exc:  # no binary for this platform
        raise ConfigError(f"no ffmpeg for writing {str(p)!r} ({exc})") from None
    return p


@dataclass
class FrameInfo:
    """What one frame shows of one controller's episode at one control step.

    Attributes:
        label: Controller (and scenario) shown in the overlay.
        t: Time of the step (s).
        error_px: Mean pixel error of the exact features (px).
        wrist: Wrist image (H, W, 3) uint8 RGB.
        overview: Overview-camera image (H, W, 3) uint8 RGB (None: left blank).
        desired: Desired features (4, 2), px.
        detected: Corners detected in this frame (n, 2), px (n = 0 when none).
        used: Features the controller was given this step (4, 2), px (NaN when lost).
        predicted: Predicted features over the horizon (Np, 4, 2), px, or None.
        bounds: Output bounds ``(u_min, u_max, v_min, v_max)``, px.
        status: Detection status of this frame.
        image_size: ``(W, H)`` of the wrist camera (px), the frame of the features; the
            images may be smaller (rendered at the video's scale).
    """

    label: str
    t: float
    error_px: float
    wrist: NDArray[np.uint8]
    overview: NDArray[np.uint8] | None
    desired: NDArray[np.float64]
    detected: NDArray[np.float64]
    used: NDArray[np.float64]
    predicted: NDArray[np.float64] | None
    bounds: tuple[float, float, float, float]
    status: str = "ok"
    image_size: tuple[int, int] = (640, 480)


def _pt(p: NDArray[np.float64], s: float) -> tuple[int, int]:
    return round(float(p[0]) * s), round(float(p[1]) * s)


def _text(img: NDArray[np.uint8], text: str, org: tuple[int, int], scale: float) -> None:
    """White text on a darkened box (readable on any background)."""
    th = max(1, round(1.6 * scale))
    (w, h), base = cv2.getTextSize(text, _FONT, scale, th)
    x, y = org
    y0, y1 = max(0, y - h - 3), min(img.shape[0], y + base + 1)
    x0, x1 = max(0, x - 3), min(img.shape[1], x + w + 3)
    img[y0:y1, x0:x1] = img[y0:y1, x0:x1] // 3
    cv2.putText(img, text, org, _FONT, scale, _TEXT_COLOR, th, cv2.LINE_AA)


def draw_wrist(fi: FrameInfo, scale: float = 1.0) -> NDArray[np.uint8]:
    """The wrist image at ``scale`` times the camera's size, with bounds, desired,
    predicted and detected features drawn."""
    img = fi.wrist
    size = (round(fi.image_size[0] * scale), round(fi.image_size[1] * scale))
    if img.shape[1::-1] != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    img = np.ascontiguousarray(img).copy()
    u0, u1, v0, v1 = fi.bounds
    cv2.rectangle(img, _pt((u0, v0), scale), _pt((u1, v1), scale), _BOUNDS_COLOR, 1)
    r = max(3, round(8 * scale))
    lw = max(1, round(2 * scale))
    if (
        fi.predicted is not None
        and np.all(np.isfinite(fi.predicted))
        and np.all(np.isfinite(fi.used))
    ):
        for i in range(4):
            path = np.vstack([fi.used[i], fi.predicted[:, i]]) * scale
            pts = np.round(path).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [pts], False, POINT_COLORS[i], lw, cv2.LINE_AA)
    for i in range(4):
        cv2.circle(img, _pt(fi.desired[i], scale), r, POINT_COLORS[i], lw, cv2.LINE_AA)
    for i, p in enumerate(np.asarray(fi.detected, dtype=float).reshape(-1, 2)):
        if np.all(np.isfinite(p)):
            c = POINT_COLORS[i] if len(fi.detected) == 4 else (255, 255, 255)
            cv2.circle(img, _pt(p, scale), max(2, round(5 * scale)), c, -1, cv2.LINE_AA)
    fs = 0.55 * scale if scale >= 1 else 0.38
    h = img.shape[0]
    _text(img, "o desired   * detected   - predicted", (6, h - 8), fs)
    if fi.status != "ok":
        _text(img, f"measurement: {fi.status}", (6, h - round(30 * max(scale, 0.7))), fs)
    return img


def _overview(fi: FrameInfo, size: tuple[int, int]) -> NDArray[np.uint8]:
    w, h = size
    if fi.overview is None:
        return np.full((h, w, 3), 40, np.uint8)
    img = fi.overview
    if img.shape[:2] != (h, w):
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img).copy()


def _overlay(img: NDArray[np.uint8], fi: FrameInfo, scale: float) -> None:
    fs = 0.6 if scale >= 1 else 0.42
    e = f"{fi.error_px:.1f} px" if np.isfinite(fi.error_px) else "-"
    _text(img, fi.label, (6, round(22 * max(scale, 0.75))), fs)
    _text(img, f"t = {fi.t:5.2f} s   e = {e}", (6, round(46 * max(scale, 0.75))), fs)


def compose_row(fi: FrameInfo) -> NDArray[np.uint8]:
    """One controller: wrist view | overview, full size."""
    wrist = draw_wrist(fi, 1.0)
    h, w = wrist.shape[:2]
    over = _overview(fi, (w, h))
    _text(over, "overview", (6, 22), 0.6)
    _overlay(wrist, fi, 1.0)
    return np.hstack([wrist, over])


#: Size of each view relative to the camera's, for one controller and for several.
ROW_SCALE, COLUMN_SCALE = 1.0, 0.5


def compose_column(fi: FrameInfo, scale: float = COLUMN_SCALE) -> NDArray[np.uint8]:
    """One controller of several: wrist view above the overview, scaled."""
    wrist = draw_wrist(fi, scale)
    h, w = wrist.shape[:2]
    over = _overview(fi, (w, h))
    _overlay(wrist, fi, scale)
    return np.vstack([wrist, over])


class VideoComposer(ClosesOnExit):
    """Writes the video of one or several controllers' episodes.

    Args:
        path: The ``.mp4`` file (checked with :func:`check_video_path`).
        controllers: Episodes it will show, in column order (one: the row layout).
        fps: Frames per second (one frame per control step: ``1 / Ts``).

    Call :meth:`add` with each step's :class:`FrameInfo` (per controller, in step order),
    then :meth:`close` (or use it as a context manager): the file is complete after it,
    also after an error (it then holds the frames added so far).
    """

    def __init__(self, path: str | Path, controllers: Sequence[str], fps: float) -> None:
        self.path = check_video_path(path)
        if not controllers or len(set(controllers)) != len(controllers):
            raise ConfigError(f"controllers={list(controllers)!r} must be distinct and not empty")
        if not np.isfinite(fps) or fps <= 0:
            raise ConfigError(f"fps={fps!r} must be a positive number")
        self.controllers = tuple(controllers)
        self.fps = float(fps)
        #: Size of the views in the video relative to the cameras' (render at this size).
        self.scale = ROW_SCALE if len(self.controllers) == 1 else COLUMN_SCALE
        self.n_frames = 0
        self._writer: Any = None
        self._tiles: dict[str, list[bytes]] = {c: [] for c in self.controllers}
        self._closed = False

    def _write(self, frame: NDArray[np.uint8]) -> None:
        if self._writer is None:
            iio = require_extra("imageio.v2", "video")
            self._writer = iio.get_writer(
                str(self.path),
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=16,
                ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-crf", "23"],
            )
        self._writer.append_data(frame)
        self.n_frames += 1

    def add(self, controller: str, fi: FrameInfo) -> None:
        """Add one step of one controller's episode."""
        if controller not in self._tiles:
            raise ConfigError(f"controller {controller!r} was not declared for {self.path}")
        if len(self.controllers) == 1:
            self._write(compose_row(fi))
            return
        tile = compose_column(fi)
        ok, buf = cv2.imencode(
            ".jpg", tile[..., ::-1].copy(), [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY]
        )
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        self._tiles[controller].append(buf.tobytes())

    def _join_columns(self) -> None:
        n = max((len(t) for t in self._tiles.values()), default=0)
        if n == 0:
            return
        last: dict[str, NDArray[np.uint8]] = {}
        shape = None
        for i in range(n):
            cols = []
            for c in self.controllers:
                tiles = self._tiles[c]
                if i < len(tiles):  # an episode that ended early holds its last frame
                    img = cv2.imdecode(np.frombuffer(tiles[i], np.uint8), cv2.IMREAD_COLOR)
                    last[c] = img[..., ::-1]
                    shape = last[c].shape
                cols.append(last.get(c))
            blank = np.full(shape, 40, np.uint8)
            self._write(np.hstack([blank if c is None else c for c in cols]))

    def close(self) -> None:
        """Write what is buffered and finish the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if len(self.controllers) > 1:
                self._join_columns()
        finally:
            if self._writer is not None:
                self._writer.close()
                self._writer = None


class EpisodeVideo(LoopHook):
    """Feeds a :class:`VideoComposer` from a running :class:`~ibvs_sim.experiment.runner.ServoLoop`.

    A hook of the loop (:class:`~ibvs_sim.experiment.loop_hooks.LoopHook`): each fresh
    measurement also renders the overview camera (and the wrist camera when the source
    renders none: oracle features, dropped frames) of the very state it measures; the
    frame is completed with the step's row (features used, prediction, exact error) when
    the next step starts or the episode ends. Use as a context manager around the run.
    """

    def __init__(self, composer: VideoComposer, loop: ServoLoop, label: str | None = None) -> None:
        from ibvs_sim.sim.render import RgbdRenderer
        from ibvs_sim.sim.scene import CAMERA, OVERVIEW_CAMERA

        self.composer = composer
        self.loop = loop
        self.controller = loop.controller_name
        self.label = label or f"{loop.scenario.name} / {loop.controller_name}"
        self._overview = RgbdRenderer(loop.model, OVERVIEW_CAMERA)
        self._wrist = RgbdRenderer(loop.model, CAMERA)  # its GL context only if used
        self._pending: dict[str, Any] | None = None
        cfg = loop.scenario.controller
        self._bounds = (cfg.u_min_px, cfg.u_max_px, cfg.v_min_px, cfg.v_max_px)
        self._desired = np.asarray(loop.scenario.desired_px, dtype=float).reshape(4, 2)
        K = loop.scenario.intrinsics
        self._size = (int(K.width), int(K.height))

    def __enter__(self) -> EpisodeVideo:
        self.loop.add_hook(self)
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._finish_pending()
        finally:
            self.loop.remove_hook(self)
            self._overview.close()
            self._wrist.close()

    def on_measure(self, loop: ServoLoop, measurement: Any) -> None:
        """Finish the last step's frame; capture this one's views of the measured state."""
        self._finish_pending()
        self._capture(loop.data, measurement)

    def _capture(self, data: Any, det: Any) -> None:
        frame = self.loop.source.last_frame
        scale = self.composer.scale
        wrist = frame[0] if frame is not None else self._wrist.render_rgb(data, scale)
        corners = np.asarray(det.corners_px, dtype=float).reshape(-1, 2)
        detected = corners[np.all(np.isfinite(corners), axis=1)]
        self._pending = {
            "t": self.loop.t,
            "wrist": wrist,
            "overview": self._overview.render_rgb(data, scale),
            "detected": detected if len(detected) else np.zeros((0, 2)),
            "status": str(det.status),
        }

    def _finish_pending(self) -> None:
        p, self._pending = self._pending, None
        row = self.loop.last_row
        if p is None or not row or abs(float(row["t"]) - p["t"]) > 1e-9:
            return  # the step did not complete (interrupted): no frame for it
        f_true = np.asarray(row["features_true"], dtype=float).reshape(4, 2)
        pred = np.asarray(row["predicted"], dtype=float)
        fi = FrameInfo(
            label=self.label,
            t=p["t"],
            error_px=float(np.linalg.norm(f_true - self._desired, axis=1).mean()),
            wrist=p["wrist"],
            overview=p["overview"],
            desired=self._desired,
            detected=p["detected"],
            used=np.asarray(row["features"], dtype=float).reshape(4, 2),
            predicted=pred.reshape(-1, 4, 2) if np.all(np.isfinite(pred)) else None,
            bounds=self._bounds,
            status=p["status"],
            image_size=self._size,
        )
        self.composer.add(self.controller, fi)


__all__ = [
    "POINT_COLORS",
    "VIDEO_SUFFIXES",
    "EpisodeVideo",
    "FrameInfo",
    "VideoComposer",
    "check_video_path",
    "compose_column",
    "compose_row",
    "draw_wrist",
]

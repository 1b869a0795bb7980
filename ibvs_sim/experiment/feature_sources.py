"""Feature sources: one interface for measured (rendered + detected) and exact (oracle) features.

Both sources turn a simulator state into a :class:`~ibvs_sim.vision.result.TagDetection`
with the same statuses, feature order and noise model, so a loop can switch between the
realistic pipeline and a fast, exact one (for long runs and learning) without other
changes. Call ``measure(data, rng)`` on a forwarded ``MjData``.

The oracle mirrors the detector's statuses where it can: "partial" when a corner is
behind the camera or not at least ``border_margin_px`` inside the image, "not_found" when
the tag faces away from the camera or no corner is visible. Differences remain: the
detector decodes a tag with a corner a few pixels outside the image ("partial") but not
one cut further ("not_found"), while the oracle reports "partial" with the projected
(out-of-image) corners as long as one corner is visible; the oracle ignores occluders,
image resolution (a tag too small to decode) and depth-sensor failures.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.frames import T_world_cv_from_mjcam, inv_T, transform_points
from ibvs_sim.sim.render import RgbdRenderer, ZBufferDepth, intrinsics_from_model
from ibvs_sim.sim.target import TAG_BODY, corners_world
from ibvs_sim.vision.detector import DetectorOptions, TagDetector
from ibvs_sim.vision.noise import NoiseConfig, apply_noise, draw_dropped
from ibvs_sim.vision.result import TagDetection
from ibvs_sim.vision.tracking import TagTracker

#: A rendered frame: RGB uint8 (H, W, 3) and its depth, top row first.
Frame = tuple[np.ndarray, ZBufferDepth]


@runtime_checkable
class FeatureSource(Protocol):
    """Anything that measures the tag's corner features from a simulator state."""

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> TagDetection:
        """Measure the features for the (forwarded) state ``data``."""
        ...


class RenderedFeatureSource:
    """Renders the camera's RGB-D image and detects the tag in it.

    With ``track=True`` (the default) the tag is searched in a window around its predicted
    corners (:class:`~ibvs_sim.vision.tracking.TagTracker`), in the full frame on the
    first frame, after a loss or when the window search fails. Depth is read back from GL
    and converted only near the pixels the depth stage reads.

    Args:
        renderer: Renderer of the camera that sees the tag.
        tag_side_m: Side of the tag's black square (m), used to check the 3D corner
            geometry; None keeps the one in ``options`` (which may be None: no check).
        options: Detector settings.
        noise: Sensor noise and drops.
        track: Search near the previous corners first.

    Raises:
        ConfigError: The detector backend is not available.
    """

    def __init__(
        self,
        renderer: RgbdRenderer,
        tag_side_m: float | None,
        options: DetectorOptions | None = None,
        noise: NoiseConfig | None = None,
        track: bool = True,
    ) -> None:
        options = options if options is not None else DetectorOptions()
        self.renderer = renderer
        if tag_side_m is not None:
            options = dataclasses.replace(options, tag_side_m=float(tag_side_m))
        self.detector = TagDetector(options)
        self.tracker = TagTracker(self.detector) if track else None
        self.noise = noise if noise is not None else NoiseConfig()
        self._frame: tuple[np.ndarray, ZBufferDepth | np.ndarray] | None = None

    @property
    def last_frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(rgb, depth)`` of the latest rendered frame (None before the first frame and
        after a dropped one); the full depth image is converted on first access."""
        if self._frame is None:
            return None
        rgb, depth = self._frame
        return rgb, np.asarray(depth)

    def reset(self) -> None:
        """Forget the tracked tag and the last frame (a new episode)."""
        self._frame = None
        if self.tracker is not None:
            self.tracker.reset()

    @property
    def intrinsics(self) -> Intrinsics:
        """Intrinsics of the rendered camera."""
        return self.renderer.intrinsics

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> TagDetection:
        """Render, detect and add noise; a dropped frame is not rendered.

        Args:
            data: Forwarded simulator state.
            rng: Source of randomness; may be None only for an ideal noise config.
        """
        # On the renderer's thread, where its lazy depth reads need no hand-over.
        return self.renderer.call(lambda: self._measure(data, rng))

    def _measure(self, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        # Let go of the last frame first: a frame nothing else holds needs no full
        # read-back of its depth when the next one is drawn.
        self._frame = None
        if draw_dropped(self.noise, rng):
            return self._dropped()
        return self._detect(*self.renderer.render_lazy(data), rng)

    def submit(self, data: mujoco.MjData) -> Future[Frame]:
        """Start rendering the camera for ``data`` (see :meth:`RgbdRenderer.submit`);
        :meth:`measure_rendered` turns the frame into the measurement."""
        return self.renderer.submit(data)

    def measure_rendered(
        self, frame: Future[Frame], rng: np.random.Generator | None = None
    ) -> TagDetection:
        """What :meth:`measure` gives for the state a submitted frame was rendered from.

        The generator is drawn exactly as :meth:`measure` draws it (the drop decision,
        then the noise), so measuring submitted frames in turn gives the measurements of
        :meth:`measure`, bit for bit; a dropped frame was rendered for nothing.

        Args:
            frame: The future :meth:`submit` returned.
            rng: Source of randomness; may be None only for an ideal noise config.
        """
        self._frame = None
        if draw_dropped(self.noise, rng):
            return self._dropped()
        return self._detect(*frame.result(), rng)

    def _dropped(self) -> TagDetection:
        if self.tracker is not None:
            self.tracker.skip()
        return TagDetection.empty("dropped", self.detector.options.tag_id, "frame dropped")

    def _detect(
        self, rgb: np.ndarray, depth: ZBufferDepth, rng: np.random.Generator | None
    ) -> TagDetection:
        """Detect the tag in a frame (kept as :attr:`last_frame`) and add noise."""
        self._frame = (rgb, depth)
        K = self.renderer.intrinsics
        if self.tracker is not None:
            det = self.tracker.detect(rgb, depth, K)
        else:
            det = self.detector.detect(rgb, depth, K)
        return apply_noise(det, self.noise, rng)


class OracleFeatureSource:
    """Projects the true tag corners from the simulator state (no rendering).

    Args:
        model: Compiled model holding the tag body and the camera.
        camera_name: Name of the MuJoCo camera.
        tag_side_m: Side of the tag's black square (m).
        intrinsics: Camera intrinsics; read from the model when None.
        noise: Sensor noise and drops (the same model as the rendered source).
        border_margin_px: Corners closer than this to the image border are not trusted
            (the detector's default when None).
        tag_id: Id reported in the measurements.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_name: str,
        tag_side_m: float,
        intrinsics: Intrinsics | None = None,
        noise: NoiseConfig | None = None,
        border_margin_px: float | None = None,
        tag_id: int = 0,
    ) -> None:
        self.model = model
        self.cam_id = model.camera(camera_name).id
        self.tag_body_id = model.body(TAG_BODY).id
        self.tag_side_m = float(tag_side_m)
        self.intrinsics = intrinsics or intrinsics_from_model(model, camera_name)
        self.noise = noise if noise is not None else NoiseConfig()
        self.border_margin_px = (
            DetectorOptions().border_margin_px if border_margin_px is None else border_margin_px
        )
        self.tag_id = tag_id

    def T_world_cam(self, data: mujoco.MjData) -> np.ndarray:
        """Pose (4, 4) of the OpenCV camera frame in the world."""
        return T_world_cv_from_mjcam(data.cam_xpos[self.cam_id], data.cam_xmat[self.cam_id])

    def true_corners(self, data: mujoco.MjData) -> np.ndarray:
        """Exact corners p1..p4 (4, 3) in the OpenCV camera frame (m)."""
        T_cv_world = inv_T(self.T_world_cam(data))
        return transform_points(T_cv_world, corners_world(self.model, data, self.tag_side_m))

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> TagDetection:
        """Project the true corners, classify them like the detector and add noise.

        Args:
            data: Forwarded simulator state.
            rng: Source of randomness; may be None only for an ideal noise config.
        """
        if draw_dropped(self.noise, rng):
            return TagDetection.empty("dropped", self.tag_id, "frame dropped")
        cam_pos = data.cam_xpos[self.cam_id]
        normal_world = data.xmat[self.tag_body_id].reshape(3, 3)[:, 2]  # out of the face
        if float(normal_world @ (cam_pos - data.xpos[self.tag_body_id])) <= 0.0:
            return TagDetection.empty("not_found", self.tag_id, "tag faces away from the camera")
        P = self.true_corners(data)  # (4, 3), camera frame
        in_front = P[:, 2] > 1e-6
        px = np.full((4, 2), np.nan)
        px[in_front] = self.intrinsics.project(P[in_front])
        ok = in_front & self.intrinsics.in_image(np.nan_to_num(px, nan=-1e9), self.border_margin_px)
        visible = in_front & self.intrinsics.in_image(np.nan_to_num(px, nan=-1e9))
        if not visible.any():
            return TagDetection.empty("not_found", self.tag_id, "no corner in the image")
        reasons = [
            f"p{k + 1} "
            + (
                "behind the camera"
                if not in_front[k]
                else f"outside the image or within {self.border_margin_px:g} px of its border"
            )
            for k in np.flatnonzero(~ok)
        ]
        det = TagDetection(
            status="ok" if ok.all() else "partial",
            corners_px=px,
            depths=np.where(in_front, P[:, 2], np.nan),
            corner_ok=ok,
            tag_id=self.tag_id,
            detail="; ".join(reasons),
        )
        return apply_noise(det, self.noise, rng)

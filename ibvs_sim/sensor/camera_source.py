"""The rendered feature source of a camera that is not ideal (``[camera]`` other than ideal).

Each frame is formed by :class:`~ibvs_sim.sensor.camera.formation.FrameFormer` (lens,
exposure, rolling shutter, image noise, stereo depth) and the tag is detected in it through
the *believed* calibration (``[calibration]``): the corners come back as ideal pinhole pixels
of the believed intrinsics, and the plane fit unprojects the depth through the believed lens.

The frame spans time: :meth:`CameraFeatureSource.measure_frame` takes ``scene_at(t)`` (a
forwarded ``MjData`` of the scene at simulated time t) and the frame's start ``t0``. A loop
that keeps no state history calls :meth:`measure` with the current state, which forms the
frame of a scene that stands still during it (one render). The generator the sensor passes
is drawn by the image noise, then by the depth noise (nothing for a camera without noise).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.lens import Lens
from ibvs_sim.sensor.camera.formation import FormedFrame, FrameFormer, SceneAt
from ibvs_sim.sensor.camera_config import CalibrationConfig, CameraConfig
from ibvs_sim.vision.detector import DetectorOptions, TagDetector
from ibvs_sim.vision.result import TagDetection
from ibvs_sim.vision.tracking import TagTracker


class CameraFeatureSource:
    """Forms the camera's frame and detects the tag in it with the believed calibration.

    Args:
        model: The scene's compiled model.
        camera_name: The camera that sees the tag.
        camera: The true camera.
        calibration: What the detector believes of the camera.
        tag_side_m: Side of the tag's black square (m) for the 3D check (None: none).
        options: Detector settings.
        track: Search near the previous corners first.

    Attributes:
        last_formed: The latest frame (None before the first and after a dropped one).
    """

    #: A detector that ran draws its noise whatever it found.
    lost_draws_noise = True
    #: :meth:`measure` takes the sensor's generator (image and depth noise).
    takes_rng = True
    #: A frame spans time: a loop with a frame clock calls :meth:`expose` before measuring.
    forms_over_time = True

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_name: str,
        camera: CameraConfig,
        calibration: CalibrationConfig | None = None,
        tag_side_m: float | None = None,
        options: DetectorOptions | None = None,
        track: bool = True,
    ) -> None:
        self.former = FrameFormer(model, camera_name, camera)
        self.camera = camera
        self.calibration = calibration if calibration is not None else CalibrationConfig()
        true = self.former.intrinsics
        believed = self.calibration.believed_intrinsics(true)
        #: The lens the detector undistorts with (believed intrinsics and distortion).
        self.believed_lens = Lens(
            believed,
            tuple(float(c) for c in self.calibration.believed_distortion(camera)),  # type: ignore[arg-type]
        )
        options = options if options is not None else DetectorOptions()
        if tag_side_m is not None:
            options = dataclasses.replace(options, tag_side_m=float(tag_side_m))
        self.detector = TagDetector(options)
        self.tracker = TagTracker(self.detector) if track else None
        self.last_formed: FormedFrame | None = None
        self._span: tuple[SceneAt, float] | None = None

    @property
    def intrinsics(self) -> Intrinsics:
        """The believed intrinsics: the pixels the corners are given in."""
        return self.believed_lens.intrinsics

    @property
    def renderer(self):
        """The renderer that draws the frames."""
        return self.former.renderer

    @property
    def last_frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(rgb, depth)`` of the latest frame (depth m; inf or 0 where invalid); the
        whole depth image is computed on first access."""
        f = self.last_formed
        return None if f is None else (f.rgb, np.asarray(f.depth))

    @property
    def last_frame_time_s(self) -> float | None:
        """The latest frame's time (s, the middle row's exposure middle)."""
        return None if self.last_formed is None else self.last_formed.frame_time_s

    def reset(self) -> None:
        """Forget the tracked tag and the last frame (a new episode)."""
        self.last_formed = None
        self._span = None
        if self.tracker is not None:
            self.tracker.reset()

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> TagDetection:
        """The frame of the forwarded state ``data``, standing still during the frame,
        starting at ``data.time``; after :meth:`expose`, the frame it announced."""
        span, self._span = self._span, None
        if span is not None:
            return self.measure_frame(span[0], span[1], rng)
        return self.measure_frame(lambda _t: data, float(data.time), rng, still=True)

    def expose(self, scene_at: SceneAt, t0: float) -> None:
        """Have the next :meth:`measure` form the frame whose row 0 starts its exposure at
        ``t0`` (s), from the scene at each subframe's time (``scene_at``), instead of a
        still scene. A loop with a frame clock announces each frame so; the ``data`` that
        measure then gets is the scene at the frame's middle, and only names the frame."""
        self._span = (scene_at, float(t0))

    def measure_frame(
        self,
        scene_at: SceneAt,
        t0: float,
        rng: np.random.Generator | None = None,
        *,
        still: bool = False,
    ) -> TagDetection:
        """Form the frame that starts at ``t0`` (s) from ``scene_at`` and detect the tag.

        Args:
            scene_at: The scene at a simulated time (s).
            t0: Start of row 0's exposure (s).
            rng: The sensor's generator (image noise, then depth noise).
            still: The scene does not move during the frame (one render suffices).
        """
        self.last_formed = None
        if still and self.camera.integrates_time:
            data = scene_at(t0)
            frame = self.former.form(lambda _t: data, t0, rng, renders=1)
        else:
            frame = self.former.form(scene_at, t0, rng)
        self.last_formed = frame
        K, lens = self.intrinsics, self.believed_lens
        if self.tracker is not None:
            return self.tracker.detect(frame.rgb, frame.depth, K, lens=lens)
        return self.detector.detect(frame.rgb, frame.depth, K, lens=lens)

    def drop(self) -> TagDetection:
        """The frame was lost: no last frame, the tracker skips it, "dropped"."""
        self.last_formed = None
        if self.tracker is not None:
            self.tracker.skip()
        return TagDetection.empty("dropped", self.detector.options.tag_id, "frame dropped")

    def close(self) -> None:
        """Free the renderer."""
        self.former.close()


__all__ = ["CameraFeatureSource"]

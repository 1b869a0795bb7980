"""The rendered feature source: render the wrist camera's RGB-D image, detect the tag in it.

With ``track=True`` (the default) the tag is searched in a window around its predicted
corners (:class:`~ibvs_sim.vision.tracking.TagTracker`), in the full frame on the first
frame, after a loss or when the window search fails. Depth is read back from GL and
converted only near the pixels the depth stage reads. Corners in px (u right, v down),
depths Z in m along the optical axis (OpenCV camera frame).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from concurrent.futures import Future

import mujoco
import numpy as np

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.sensor.feature_source import Frame
from ibvs_sim.sim.render import RgbdRenderer, ZBufferDepth
from ibvs_sim.vision.detector import DetectorOptions, TagDetector
from ibvs_sim.vision.result import TagDetection
from ibvs_sim.vision.tracking import TagTracker

#: A frame's depth: converted lazily from the z-buffer, or an array (m).
Depth = ZBufferDepth | np.ndarray
#: Changes a rendered frame before detection: ``(rgb, depth) -> (rgb, depth)``.
FrameFilter = Callable[[np.ndarray, Depth], tuple[np.ndarray, Depth]]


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
        track: Search near the previous corners first.

    Attributes:
        frame_filters: Functions ``(rgb, depth) -> (rgb, depth)`` applied in turn to each
            rendered frame before detection (a scripted occlusion, a depth failure); the
            filtered frame is :attr:`last_frame`.

    Raises:
        ConfigError: The detector backend is not available.
    """

    def __init__(
        self,
        renderer: RgbdRenderer,
        tag_side_m: float | None,
        options: DetectorOptions | None = None,
        track: bool = True,
    ) -> None:
        options = options if options is not None else DetectorOptions()
        self.renderer = renderer
        if tag_side_m is not None:
            options = dataclasses.replace(options, tag_side_m=float(tag_side_m))
        self.detector = TagDetector(options)
        self.tracker = TagTracker(self.detector) if track else None
        self.frame_filters: list[FrameFilter] = []
        self._frame: tuple[np.ndarray, Depth] | None = None

    #: A detector that ran draws its noise whatever it found.
    lost_draws_noise = True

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

    def measure(self, data: mujoco.MjData) -> TagDetection:
        """Render the forwarded state ``data`` and detect the tag in the frame."""
        # On the renderer's thread, where its lazy depth reads need no hand-over.
        return self.renderer.call(lambda: self._measure(data))

    def _measure(self, data: mujoco.MjData) -> TagDetection:
        # Let go of the last frame first: a frame nothing else holds needs no full
        # read-back of its depth when the next one is drawn.
        self._frame = None
        return self._detect(*self.renderer.render_lazy(data))

    def submit(self, data: mujoco.MjData) -> Future[Frame]:
        """Start rendering the camera for ``data`` (see :meth:`RgbdRenderer.submit`);
        :meth:`measure_rendered` turns the frame into the measurement."""
        return self.renderer.submit(data)

    def measure_rendered(self, frame: Future[Frame]) -> TagDetection:
        """What :meth:`measure` gives for the state a submitted frame was rendered from
        (bit for bit, so measuring submitted frames in turn gives :meth:`measure`'s).

        Args:
            frame: The future :meth:`submit` returned.
        """
        self._frame = None
        return self._detect(*frame.result())

    def drop(self) -> TagDetection:
        """The frame was lost: no last frame, the tracker skips it, "dropped"."""
        self._frame = None
        if self.tracker is not None:
            self.tracker.skip()
        return TagDetection.empty("dropped", self.detector.options.tag_id, "frame dropped")

    def _detect(self, rgb: np.ndarray, depth: Depth) -> TagDetection:
        """Detect the tag in a frame (filtered, then kept as :attr:`last_frame`)."""
        for spoil in self.frame_filters:
            rgb, depth = spoil(rgb, depth)
        self._frame = (rgb, depth)
        K = self.renderer.intrinsics
        if self.tracker is not None:
            return self.tracker.detect(rgb, depth, K)
        return self.detector.detect(rgb, depth, K)


__all__ = ["FrameFilter", "RenderedFeatureSource"]

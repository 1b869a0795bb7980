"""Tracking: detect the tag in a window around where it is predicted to be.

Between two control periods the tag moves a few pixels in the image, so the decoder
need not search the whole frame. :class:`TagTracker` predicts this frame's corners from
the last two measured ones (constant image velocity) and asks the detector to search a
window around the prediction and the last corners; the detector falls back to the full
frame when the tag is not found well inside the window, and takes only a measurement
whose every check passes (status "ok") from the window: anything flagged is judged on
the full frame. After a lost tag (or before the first frame) the full frame is searched.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.vision.depth import DepthImage
from ibvs_sim.vision.detector import DetectorOptions, TagDetector
from ibvs_sim.vision.result import TagDetection

if TYPE_CHECKING:
    from ibvs_sim.core.lens import Lens


class TagTracker:
    """A :class:`TagDetector` with memory of the last corners (one per image stream).

    Args:
        detector: The detector to run.

    Attributes:
        windowed: Frames in which the tag was found inside the search window.
        full_frame: Frames searched in the full frame (first frame, after a loss, or
            because the window search failed).
    """

    def __init__(self, detector: TagDetector) -> None:
        self.detector = detector
        self._last: NDArray[np.float64] | None = None
        self._prev: NDArray[np.float64] | None = None
        self._gap = 0
        self.windowed = 0
        self.full_frame = 0

    @property
    def options(self) -> DetectorOptions:
        """The detector's options."""
        return self.detector.options

    def reset(self) -> None:
        """Forget the tag: the next frame is searched in full."""
        self._last = self._prev = None
        self._gap = 0

    def skip(self) -> None:
        """A frame passed without an image (dropped): predict one period further."""
        self._gap += 1

    def predict(self) -> NDArray[np.float64] | None:
        """Corners (N, 2) the search window must cover: last and predicted, or None."""
        if self._last is None:
            return None
        if self._prev is None:
            return self._last
        ahead = self._last + (1 + self._gap) * (self._last - self._prev)
        return np.concatenate([self._last, ahead])

    def detect(
        self,
        image: NDArray[np.uint8],
        depth: DepthImage | None,
        intrinsics: Intrinsics,
        lens: Lens | None = None,
    ) -> TagDetection:
        """Detect the tag near its predicted corners (full frame when needed); ``lens``
        as :meth:`TagDetector.detect` takes it."""
        if lens is None:
            det = self.detector.detect(image, depth, intrinsics, near=self.predict())
        else:
            det = self.detector.detect(image, depth, intrinsics, near=self.predict(), lens=lens)
        if self.detector.last_windowed:
            self.windowed += 1
        else:
            self.full_frame += 1
        corners = det.corners_px
        if det.status in ("ok", "partial", "depth_invalid") and np.all(np.isfinite(corners)):
            moved = self._last is not None and self._gap == 0
            self._prev = self._last if moved else None
            self._last = corners.copy()
            self._gap = 0
        else:
            self.reset()
        return det

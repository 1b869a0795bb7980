"""Tag finders: decode one AprilTag 36h11 id in a grayscale image and return its quad.

Two backends, one interface (:class:`QuadFinder`):

* ``"opencv"``: OpenCV's ArUco detector with its ``DICT_APRILTAG_36h11`` dictionary,
  corners refined by OpenCV's ``cornerSubPix`` (or the method ``refinement`` names).
* ``"apriltag3"``: the AprilTag 3 reference detector through ``pupil-apriltags`` (the
  optional extra ``ibvs_sim[apriltag]``). AprilTag puts the centre of the top-left pixel
  at (0.5, 0.5); its corners are shifted by -0.5 px into the OpenCV convention used
  everywhere here (centre of the top-left pixel at (0, 0)).

Each finder returns the corners in the OpenCV pixel convention together with the order
the backend believes is the marker's bottom-left, bottom-right, top-right, top-left
(AprilTag's order); the detector checks that order against the canonical bitmap.
"""

from __future__ import annotations

from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.extras import require_extra

#: Detector backends (``DetectorOptions.backend``), with what each is.
BACKENDS: dict[str, str] = {
    "opencv": "OpenCV ArUco, DICT_APRILTAG_36h11",
    "apriltag3": "AprilTag 3 reference detector (pupil-apriltags)",
}

#: ``DetectorOptions.refinement`` choices and OpenCV's refinement method behind each.
OPENCV_REFINEMENTS: dict[str, int] = {
    "edges": cv2.aruco.CORNER_REFINE_SUBPIX,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    "none": cv2.aruco.CORNER_REFINE_NONE,
}
#: Refinements the AprilTag 3 backend offers: its own corners, or the edge-line refinement.
APRILTAG3_REFINEMENTS = ("edges", "none")

#: Number of ids in tag36h11.
N_IDS = 587

# OpenCV lists a marker's corners TL, TR, BR, BL of its stored bitmap; as AprilTag's
# BL, BR, TR, TL these are indices 3, 2, 1, 0.
_OPENCV_NATIVE_ORDER = np.array([3, 2, 1, 0])
_APRILTAG_NATIVE_ORDER = np.array([0, 1, 2, 3])
#: AprilTag's pixel centres are at +0.5 px against OpenCV's.
APRILTAG_PIXEL_OFFSET = 0.5


class QuadFinder(Protocol):
    """Finds a tag's four corners in a grayscale image."""

    def find(self, gray: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray] | None:
        """``(corners (4, 2) px, native_order (4,))`` of the largest instance, or None."""
        ...

    def find_window(
        self, gray: NDArray[np.uint8], side_px: float
    ) -> tuple[NDArray[np.float64], NDArray] | None:
        """Like :meth:`find`, in a small window where the tag is about ``side_px`` wide."""
        ...


def _largest(quads: list[NDArray]) -> NDArray[np.float64]:
    return max(quads, key=lambda q: abs(cv2.contourArea(q.astype(np.float32)))).astype(float)


class OpenCvFinder:
    """OpenCV's ArUco detector for one tag36h11 id.

    Args:
        tag_id: Id to look for.
        refinement: A key of :data:`OPENCV_REFINEMENTS`.
        win_size: OpenCV's ``cornerRefinementWinSize`` (px).
        relative_win_size: OpenCV's ``relativeCornerRefinmentWinSize``.
        max_iterations: OpenCV's ``cornerRefinementMaxIterations``.
        min_accuracy: OpenCV's ``cornerRefinementMinAccuracy`` (px).
    """

    def __init__(
        self,
        tag_id: int,
        refinement: str,
        win_size: int,
        relative_win_size: float,
        max_iterations: int,
        min_accuracy: float,
    ) -> None:
        self.tag_id = int(tag_id)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = OPENCV_REFINEMENTS[refinement]
        params.cornerRefinementWinSize = int(win_size)
        params.relativeCornerRefinmentWinSize = float(relative_win_size)
        params.cornerRefinementMaxIterations = int(max_iterations)
        params.cornerRefinementMinAccuracy = float(min_accuracy)
        # Decode tags touching the border too; the border margin check flags them.
        params.minDistanceToBorder = 0
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._dictionary = dictionary
        self._aruco = cv2.aruco.ArucoDetector(dictionary, params)
        self._refinement = refinement
        self._win_size = int(win_size)
        self._relative_win_size = float(relative_win_size)
        self._criteria = (
            cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER,
            int(max_iterations),
            float(min_accuracy),
        )
        self._window_arucos: dict[int, tuple[Any, Any]] = {}

    def _pick(self, corners: Any, ids: Any) -> NDArray[np.float64] | None:
        if ids is None:
            return None
        found = [
            c.reshape(4, 2) for c, i in zip(corners, ids.ravel(), strict=True) if i == self.tag_id
        ]
        return _largest(found) if found else None

    def find(self, gray: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray] | None:
        """Corners (4, 2) in OpenCV's stored order and that order as AprilTag indices."""
        quad = self._pick(*self._aruco.detectMarkers(gray)[:2])
        return None if quad is None else (quad, _OPENCV_NATIVE_ORDER)

    def _window_aruco(self, thresh_win: int, min_perimeter_rate: float) -> Any:
        """The window detector of one threshold window (px), set to skip contours
        shorter than ``min_perimeter_rate`` times the image's longer side."""
        if thresh_win not in self._window_arucos:
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
            params.adaptiveThreshWinSizeMin = thresh_win
            params.adaptiveThreshWinSizeMax = thresh_win
            params.minDistanceToBorder = 0
            aruco = cv2.aruco.ArucoDetector(self._dictionary, params)
            self._window_arucos[thresh_win] = (aruco, params)
        aruco, params = self._window_arucos[thresh_win]
        params.minMarkerPerimeterRate = min_perimeter_rate
        aruco.setDetectorParameters(params)
        return aruco

    def find_window(
        self, gray: NDArray[np.uint8], side_px: float
    ) -> tuple[NDArray[np.float64], NDArray] | None:
        """Decode on the window subsampled to a tag about 48 px wide, one threshold pass
        of about two cells; then ``cornerSubPix`` at full resolution, with the window
        OpenCV's own refinement would use (for "edges" and "subpix"; the other
        refinements search the window at full resolution).

        Contours of fewer points than ``side_px`` are not decoded (the data cells inside
        the tag would be candidates otherwise): the tag's outer contour has at least
        about 2.8 times as many (four sides, 8-connected).
        """
        if self._refinement not in ("edges", "subpix"):
            return self.find(gray)
        step = max(1, int(side_px // 48.0))
        small = gray[::step, ::step] if step > 1 else gray
        cell = side_px / step / 8.0
        thresh_win = min(23, max(5, 2 * round(cell) + 1))
        rate = min(1.0, side_px / step / max(small.shape))
        quad = self._pick(*self._window_aruco(thresh_win, rate).detectMarkers(small)[:2])
        if quad is None:
            return None
        quad = quad * step
        win = int(max(1, min(self._win_size, round(self._relative_win_size * side_px / 8.0))))
        refined = cv2.cornerSubPix(
            gray, quad.astype(np.float32).reshape(-1, 1, 2), (win, win), (-1, -1), self._criteria
        )
        return refined.reshape(4, 2).astype(float), _OPENCV_NATIVE_ORDER


def _import_pupil_apriltags() -> Any:
    return require_extra("pupil_apriltags", "apriltag", "detector backend 'apriltag3'")


class AprilTag3Finder:
    """The AprilTag 3 reference detector (``pupil_apriltags``) for one tag36h11 id.

    Args:
        tag_id: Id to look for.
        quad_decimate: AprilTag's ``quad_decimate`` (1 = full resolution quad search).

    Raises:
        ConfigError: ``pupil-apriltags`` is not installed.
    """

    def __init__(self, tag_id: int, quad_decimate: float = 1.0) -> None:
        self.tag_id = int(tag_id)
        self._detector = _import_pupil_apriltags().Detector(
            families="tag36h11",
            nthreads=1,
            quad_decimate=float(quad_decimate),
            quad_sigma=0.0,
            refine_edges=1,
            decode_sharpening=0.25,
        )

    def __del__(self) -> None:
        # pupil_apriltags' Detector.__del__ frees its tag families before the detector,
        # whose destructor then reads them again (quick_decode_uninit: a use after free,
        # heap corruption or a crash at random; pupil-labs/apriltags issues 34 and 46).
        # Detaching the families first leaves it nothing to read.
        det = getattr(self, "_detector", None)
        try:  # noqa: SIM105 (at interpreter shutdown contextlib may be gone)
            det.libc.apriltag_detector_clear_families(det.tag_detector_ptr)
        except Exception:
            pass

    def find(self, gray: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray] | None:
        """Corners (4, 2) in AprilTag's order (BL, BR, TR, TL), OpenCV pixel convention."""
        found = [
            np.asarray(d.corners, dtype=float) - APRILTAG_PIXEL_OFFSET
            for d in self._detector.detect(np.ascontiguousarray(gray))
            if d.tag_id == self.tag_id
        ]
        if not found:
            return None
        return _largest(found), _APRILTAG_NATIVE_ORDER

    def find_window(
        self, gray: NDArray[np.uint8], side_px: float
    ) -> tuple[NDArray[np.float64], NDArray] | None:
        """:meth:`find` on the window (AprilTag's quad search is cheap on small images)."""
        return self.find(gray)

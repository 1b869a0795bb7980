"""AprilTag 36h11 corner detection with sub-pixel refinement, corner depths and trust checks.

Pipeline of :meth:`TagDetector.detect`:

1. OpenCV's ArUco detector (AprilTag 36h11 dictionary) decodes the tag and gives its
   corners in the canonical TL, TR, BR, BL order, refined by ``cornerSubPix`` (or the
   method named by ``DetectorOptions.refinement``).
2. With ``refinement="edges"`` (the default) the corners are re-located as intersections of
   lines fitted to the four edges (:mod:`ibvs_sim.vision.edges`): about 0.01 px error on
   clean renders, against about 0.2 px for ``cornerSubPix`` alone. The edge fit runs for
   every method, as a check.
3. A plane fitted to the depth pixels inside the tag gives each corner's depth on its ray
   (:mod:`ibvs_sim.vision.depth`).
4. Each corner is trusted only if it is at least ``border_margin_px`` inside the image,
   both its edges are straight and well supported, the refined and the detector's corner
   agree, no occluder is in front of it in the depth image and, when the tag side is
   known, the 3D side lengths match it.

Corners come back in the feature order p1..p4 (bottom-right, top-right, top-left,
bottom-left of the marker, see :mod:`ibvs_sim.vision.result`), whatever the tag's in-plane
rotation in the image.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.camera import Intrinsics
from ibvs_sim.errors import ConfigError
from ibvs_sim.vision.depth import DepthOptions, check_occlusion, fit_tag_plane
from ibvs_sim.vision.edges import EdgeFit, refine_corners_by_edges
from ibvs_sim.vision.result import OPENCV_TO_FEATURE, TagDetection
from ibvs_sim.vision.robust import NEXT, PREV

#: ``DetectorOptions.refinement`` choices and OpenCV's refinement method behind each.
REFINEMENTS: dict[str, int] = {
    "edges": cv2.aruco.CORNER_REFINE_SUBPIX,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    "none": cv2.aruco.CORNER_REFINE_NONE,
}

_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11


def _dictionary_size() -> int:
    return int(cv2.aruco.getPredefinedDictionary(_DICTIONARY).bytesList.shape[0])


@dataclass(frozen=True)
class DetectorOptions:
    """Settings of :class:`TagDetector` (hashable, so detectors can be cached per options).

    Attributes:
        tag_id: AprilTag 36h11 id to look for.
        refinement: Corner refinement: "edges" (``cornerSubPix``, then edge-line
            intersection), or OpenCV's "subpix", "contour", "apriltag", "none".
        subpix_win_size: ``cornerRefinementWinSize`` (px, half window).
        subpix_relative_win_size: ``relativeCornerRefinmentWinSize``: OpenCV caps the
            window at this fraction of a marker cell.
        subpix_max_iterations: ``cornerRefinementMaxIterations``.
        subpix_min_accuracy: ``cornerRefinementMinAccuracy`` (px).
        edge_half_width_px: Longest half-length of an edge profile (px).
        border_margin_px: A corner closer than this to the image border is not trusted.
        max_refine_shift_px: Largest allowed distance between OpenCV's corner and the
            edge-line corner (px); larger means a cut or occluded corner.
        max_edge_rms_px: Largest RMS distance of edge points from their fitted line (px).
        min_edge_inlier_fraction: Fewest edge inliers, as a fraction of the profiles a
            side should have had.
        tag_side_m: Side of the black square (m); when given, the 3D side lengths from
            corners and depths must match it.
        side_tolerance: Largest relative error of a 3D side length.
        depth: Plane-fit and occlusion settings.
    """

    tag_id: int = 0
    refinement: str = "edges"
    subpix_win_size: int = 5
    subpix_relative_win_size: float = 0.3
    subpix_max_iterations: int = 30
    subpix_min_accuracy: float = 0.01
    edge_half_width_px: int = 4
    border_margin_px: float = 3.0
    max_refine_shift_px: float = 1.5
    max_edge_rms_px: float = 0.5
    min_edge_inlier_fraction: float = 0.6
    tag_side_m: float | None = None
    side_tolerance: float = 0.05
    depth: DepthOptions = field(default_factory=DepthOptions)

    def __post_init__(self) -> None:
        n_ids = _dictionary_size()
        if int(self.tag_id) != self.tag_id or not 0 <= self.tag_id < n_ids:
            raise ConfigError(f"tag_id={self.tag_id!r} must be an integer in [0, {n_ids - 1}]")
        if self.refinement not in REFINEMENTS:
            raise ConfigError(f"refinement={self.refinement!r} is not one of {sorted(REFINEMENTS)}")
        for name in ("subpix_win_size", "subpix_max_iterations", "edge_half_width_px"):
            val = getattr(self, name)
            if int(val) != val or val < 1:
                raise ConfigError(f"DetectorOptions.{name}={val!r} must be a positive integer")
        if self.edge_half_width_px < 2:
            raise ConfigError(f"edge_half_width_px={self.edge_half_width_px!r} must be >= 2")
        for name in (
            "subpix_relative_win_size",
            "subpix_min_accuracy",
            "max_refine_shift_px",
            "max_edge_rms_px",
            "side_tolerance",
        ):
            val = getattr(self, name)
            if not np.isfinite(val) or val <= 0:
                raise ConfigError(f"DetectorOptions.{name}={val!r} must be a positive number")
        if not np.isfinite(self.border_margin_px) or self.border_margin_px < 0:
            raise ConfigError(f"border_margin_px={self.border_margin_px!r} must be >= 0")
        if not 0.0 <= self.min_edge_inlier_fraction <= 1.0:
            raise ConfigError(
                f"min_edge_inlier_fraction={self.min_edge_inlier_fraction!r} must be in [0, 1]"
            )
        if self.tag_side_m is not None and (
            not np.isfinite(self.tag_side_m) or self.tag_side_m <= 0
        ):
            raise ConfigError(f"tag_side_m={self.tag_side_m!r} must be a positive length or None")
        if not isinstance(self.depth, DepthOptions):
            raise ConfigError(f"depth={self.depth!r} must be a DepthOptions")


def _feature(k_cv: int) -> str:
    """Name ``p<i>`` of the feature at OpenCV corner index ``k_cv``."""
    return f"p{OPENCV_TO_FEATURE.index(int(k_cv)) + 1}"


def _edge(k_cv: int) -> str:
    """Name ``p<i>-p<j>`` of the edge from OpenCV corner ``k_cv`` to the next one."""
    return f"{_feature(k_cv)}-{_feature(NEXT[k_cv])}"


class TagDetector:
    """Finds one AprilTag 36h11 and measures its corner features (built once, reused).

    Args:
        options: Detector settings.
    """

    def __init__(self, options: DetectorOptions | None = None) -> None:
        self.options = options if options is not None else DetectorOptions()
        o = self.options
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = REFINEMENTS[o.refinement]
        params.cornerRefinementWinSize = int(o.subpix_win_size)
        params.relativeCornerRefinmentWinSize = float(o.subpix_relative_win_size)
        params.cornerRefinementMaxIterations = int(o.subpix_max_iterations)
        params.cornerRefinementMinAccuracy = float(o.subpix_min_accuracy)
        # Decode tags touching the border too; the border margin check flags them.
        params.minDistanceToBorder = 0
        self._aruco = cv2.aruco.ArucoDetector(
            cv2.aruco.getPredefinedDictionary(_DICTIONARY), params
        )

    def find_corners(self, gray: NDArray[np.uint8]) -> NDArray[np.float64] | None:
        """OpenCV's corners (4, 2) of the tag, TL, TR, BR, BL, px; None if not decoded.

        When the id is decoded more than once, the largest instance is taken.
        """
        corners, ids, _ = self._aruco.detectMarkers(gray)
        if ids is None:
            return None
        found = [
            c.reshape(4, 2)
            for c, i in zip(corners, ids.ravel(), strict=True)
            if i == self.options.tag_id
        ]
        if not found:
            return None
        return max(found, key=lambda q: cv2.contourArea(q.astype(np.float32))).astype(float)

    def detect(
        self, image: NDArray[np.uint8], depth: NDArray | None, intrinsics: Intrinsics
    ) -> TagDetection:
        """Detect the tag and measure its four corner features.

        Args:
            image: RGB (H, W, 3) or grayscale (H, W) uint8 image, top row first.
            depth: Planar depth image (H, W), m (NaN/inf/0 where unknown), registered to
                ``image``; None gives status "depth_invalid" for an otherwise good tag.
            intrinsics: Camera intrinsics of ``image``.

        Returns:
            The measurement; see :data:`ibvs_sim.vision.result.STATUSES`.

        Raises:
            ConfigError: Image or depth shape does not match the intrinsics.
        """
        o = self.options
        gray = _to_gray(image, intrinsics)
        if depth is not None and np.shape(depth) != gray.shape:
            raise ConfigError(
                f"depth image shape {np.shape(depth)} differs from the image {gray.shape}"
            )
        cv_corners = self.find_corners(gray)
        if cv_corners is None:
            return TagDetection.empty("not_found", o.tag_id, f"tag id {o.tag_id} not decoded")
        fit = refine_corners_by_edges(gray, cv_corners, max_half_width=o.edge_half_width_px)
        corners = fit.corners if o.refinement == "edges" else cv_corners

        bad_image, reasons = self._check_image_evidence(fit, cv_corners, corners, intrinsics)
        depths, bad_depth, depth_reasons, depth_detail = self._measure_depth(
            depth, corners, intrinsics
        )
        ok = ~(bad_image | bad_depth)
        if not ok.all():
            status = "partial"
        elif depth_detail:
            status = "depth_invalid"
        else:
            status = "ok"
        notes = [*dict.fromkeys(reasons + depth_reasons), *([depth_detail] if depth_detail else [])]
        order = list(OPENCV_TO_FEATURE)
        return TagDetection(
            status=status,
            corners_px=corners[order],
            depths=depths[order],
            corner_ok=ok[order],
            tag_id=o.tag_id,
            detail="; ".join(notes),
        )

    def _check_image_evidence(
        self, fit: EdgeFit, cv_corners: NDArray, corners: NDArray, intrinsics: Intrinsics
    ) -> tuple[NDArray[np.bool_], list[str]]:
        """Untrusted corners (4,), OpenCV order, from the edges and the image border."""
        o = self.options
        bad = np.zeros(4, dtype=bool)
        reasons: list[str] = []
        edge_good = (
            fit.side_ok
            & (fit.n_inliers >= o.min_edge_inlier_fraction * fit.n_expected)
            & (fit.rms_px <= o.max_edge_rms_px)
        )
        for k in np.flatnonzero(~edge_good):
            bad[[k, NEXT[k]]] = True
            reasons.append(
                f"edge {_edge(k)} not straight or not supported "
                f"({fit.n_inliers[k]}/{fit.n_expected[k]} points, rms {fit.rms_px[k]:.2f} px)"
            )
        shift = np.linalg.norm(fit.corners - cv_corners, axis=1)
        for k in np.flatnonzero(edge_good & edge_good[PREV] & (shift > o.max_refine_shift_px)):
            bad[k] = True
            reasons.append(f"{_feature(k)} moved {shift[k]:.1f} px in edge refinement")
        for k in np.flatnonzero(~intrinsics.in_image(corners, margin=o.border_margin_px)):
            bad[k] = True
            reasons.append(
                f"{_feature(k)} outside the image or within {o.border_margin_px:g} px of its border"
            )
        return bad, reasons

    def _measure_depth(
        self, depth: NDArray | None, corners: NDArray, intrinsics: Intrinsics
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], list[str], str]:
        """Corner depths (4,), untrusted corners (4,) with reasons, and why depth failed.

        All in OpenCV corner order; the last item is empty when the depths are valid.
        """
        o = self.options
        depths = np.full(4, np.nan)
        bad = np.zeros(4, dtype=bool)
        reasons: list[str] = []
        if depth is None:
            return depths, bad, reasons, "no depth image"
        plane = fit_tag_plane(depth, corners, intrinsics, o.depth)
        if not plane.ok:
            return depths, bad, reasons, plane.detail
        occ = check_occlusion(depth, corners, intrinsics, plane, o.depth)
        limit = o.depth.occluded_fraction
        bad |= occ.corner_occluded
        for k in range(4):
            if occ.corner_fraction[k] > limit:
                reasons.append(
                    f"{_feature(k)} occluded ({100 * occ.corner_fraction[k]:.0f} % of its "
                    "depth window is in front of the tag)"
                )
            if occ.side_fraction[k] > limit:
                reasons.append(
                    f"edge {_edge(k)} occluded ({100 * occ.side_fraction[k]:.0f} % of its "
                    "depth band is in front of the tag)"
                )
        depths = plane.depth_at(intrinsics, corners)
        if not np.all(np.isfinite(depths)):
            return np.full(4, np.nan), bad, reasons, "a corner ray misses the tag plane"
        if o.tag_side_m is not None:
            pts = intrinsics.unproject(corners, depths)
            side = np.linalg.norm(pts[NEXT] - pts, axis=1)
            for k in np.flatnonzero(np.abs(side / o.tag_side_m - 1.0) > o.side_tolerance):
                bad[[k, NEXT[k]]] = True
                reasons.append(f"edge {_edge(k)} is {side[k]:.4f} m in 3D, not {o.tag_side_m:g} m")
        return depths, bad, reasons, ""


def _to_gray(image: NDArray, intrinsics: Intrinsics) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.shape[:2] != (intrinsics.height, intrinsics.width):
        raise ConfigError(
            f"image shape {img.shape} does not match the intrinsics "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    if img.dtype != np.uint8:
        raise ConfigError(f"image dtype {img.dtype} must be uint8")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    raise ConfigError(f"image shape {img.shape} must be (H, W) or (H, W, 3)")


@functools.lru_cache(maxsize=16)
def _cached_detector(options: DetectorOptions) -> TagDetector:
    return TagDetector(options)


_OPTION_NAMES = frozenset(f.name for f in dataclasses.fields(DetectorOptions)) - {"tag_id"}


def detect_tag(
    rgb: NDArray[np.uint8],
    depth: NDArray | None,
    intrinsics: Intrinsics,
    tag_id: int = 0,
    **options: Any,
) -> TagDetection:
    """Detect AprilTag 36h11 ``tag_id`` and measure its corners p1..p4 and their depths.

    A convenience over :class:`TagDetector`: detectors are built once per distinct options
    and reused.

    Args:
        rgb: RGB (H, W, 3) or grayscale (H, W) uint8 image, top row first.
        depth: Registered planar depth image (H, W), m.
        intrinsics: Camera intrinsics.
        tag_id: Tag id to look for.
        **options: Any :class:`DetectorOptions` field except ``tag_id``.

    Returns:
        The measurement: ``.status`` ("ok" when all four corners are good),
        ``.corners_px`` (4, 2) and ``.depths`` (4,), in the order p1..p4.

    Raises:
        ConfigError: Unknown or invalid option, or image shapes not matching.
    """
    unknown = set(options) - _OPTION_NAMES
    if unknown:
        raise ConfigError(
            f"unknown detector option(s) {sorted(unknown)}; valid: {sorted(_OPTION_NAMES)}"
        )
    return _cached_detector(DetectorOptions(tag_id=tag_id, **options)).detect(
        rgb, depth, intrinsics
    )

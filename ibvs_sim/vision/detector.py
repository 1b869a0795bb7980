"""AprilTag 36h11 corner detection with sub-pixel refinement, corner depths and trust checks.

Pipeline of :meth:`TagDetector.detect`:

1. A backend (:mod:`ibvs_sim.vision.backends`: OpenCV's ArUco detector, or the AprilTag 3
   reference detector) decodes the tag and gives its four corners. With a window hint
   (``near``: the predicted corners, see :class:`ibvs_sim.vision.tracking.TagTracker`) it
   searches only a window around them and falls back to the full frame when the tag is
   not found well inside that window, or when the window's measurement is not "ok".
2. The tag's rotation is read from its data cells against AprilTag's canonical bitmap
   (:mod:`ibvs_sim.vision.orientation`), so the corner order does not depend on how a
   backend's dictionary stores the code.
3. With ``refinement="edges"`` (the default) the corners are re-located as intersections of
   lines fitted to the four edges (:mod:`ibvs_sim.vision.edges`): about 0.01 px error on
   clean renders. The edge fit runs for every method, as a check.
4. A plane fitted to the depth pixels inside the tag gives each corner's depth on its ray
   (:mod:`ibvs_sim.vision.depth`); only the depth pixels the fit and the occlusion test
   sample are read.

Through a lens (``detect(..., lens=)``, the believed one) the tag is decoded in the
distorted image, its edge points are undistorted before the lines are fitted, and the
corners come back as ideal pinhole pixels of the lens's intrinsics (``cv2.undistortPoints``
with ``P = K``); the plane fit reads the depth pixels inside the distorted outline and
unprojects them through the lens.
5. Each corner is trusted only if it is at least ``border_margin_px`` inside the image,
   both its edges are straight and well supported, the refined and the backend's corner
   agree, no occluder is in front of it in the depth image and, when the tag side is
   known, the 3D side lengths match it.

Corners come back in the feature order p1..p4 (bottom-right, top-right, top-left,
bottom-left of the upright canonical marker, see :mod:`ibvs_sim.vision.result`), whatever
the tag's in-plane rotation in the image.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.tag_geometry import MARKER_CELLS
from ibvs_sim.vision.backends import (
    APRILTAG3_REFINEMENTS,
    BACKENDS,
    N_IDS,
    OPENCV_REFINEMENTS,
    AprilTag3Finder,
    OpenCvFinder,
    QuadFinder,
)
from ibvs_sim.vision.depth import (
    DepthImage,
    DepthOptions,
    check_occlusion,
    fit_tag_plane,
    prefetch_depth,
)
from ibvs_sim.vision.edges import EdgeFit, refine_corners_by_edges
from ibvs_sim.vision.orientation import orient_quad, reference_bits
from ibvs_sim.vision.result import APRILTAG_TO_FEATURE, TagDetection
from ibvs_sim.vision.robust import NEXT, PREV

if TYPE_CHECKING:
    from ibvs_sim.core.lens import Lens

#: ``DetectorOptions.refinement`` choices (OpenCV's method behind each for "opencv").
REFINEMENTS = OPENCV_REFINEMENTS


@dataclass(frozen=True)
class DetectorOptions:
    """Settings of :class:`TagDetector` (hashable, so detectors can be cached per options).

    Attributes:
        tag_id: AprilTag 36h11 id to look for.
        backend: Tag decoder, a key of :data:`ibvs_sim.vision.backends.BACKENDS`:
            "opencv" (OpenCV ArUco) or "apriltag3" (AprilTag 3 via pupil-apriltags).
        refinement: Corner refinement: "edges" (the backend's corners, then edge-line
            intersection), "none" (the backend's corners), or for "opencv" also OpenCV's
            "subpix", "contour", "apriltag".
        subpix_win_size: ``cornerRefinementWinSize`` (px, half window; "opencv").
        subpix_relative_win_size: ``relativeCornerRefinmentWinSize``: OpenCV caps the
            window at this fraction of a marker cell.
        subpix_max_iterations: ``cornerRefinementMaxIterations``.
        subpix_min_accuracy: ``cornerRefinementMinAccuracy`` (px).
        apriltag_quad_decimate: AprilTag 3's ``quad_decimate`` ("apriltag3"; 1 = the
            quad search runs at full resolution).
        edge_half_width_px: Longest half-length of an edge profile (px).
        border_margin_px: A corner closer than this to the image border is not trusted.
        max_refine_shift_px: Largest allowed distance between the backend's corner and
            the edge-line corner (px); larger means a cut or occluded corner.
        max_edge_rms_px: Largest RMS distance of edge points from their fitted line (px).
        min_edge_inlier_fraction: Fewest edge inliers, as a fraction of the profiles a
            side should have had.
        tag_side_m: Side of the black square (m); when given, the 3D side lengths from
            corners and depths must match it.
        side_tolerance: Largest relative error of a 3D side length.
        window_pad_sides: Half the extra size of the search window around the predicted
            corners, in tag sides (the window is their bounding box grown by this much,
            and by ``window_pad_px``, on every side).
        window_pad_px: Extra growth of the window (px).
        depth: Plane-fit and occlusion settings.
    """

    tag_id: int = 0
    backend: str = "opencv"
    refinement: str = "edges"
    subpix_win_size: int = 5
    subpix_relative_win_size: float = 0.3
    subpix_max_iterations: int = 30
    subpix_min_accuracy: float = 0.01
    apriltag_quad_decimate: float = 1.0
    edge_half_width_px: int = 4
    border_margin_px: float = 3.0
    max_refine_shift_px: float = 1.5
    max_edge_rms_px: float = 0.5
    min_edge_inlier_fraction: float = 0.6
    tag_side_m: float | None = None
    side_tolerance: float = 0.05
    window_pad_sides: float = 0.3
    window_pad_px: float = 12.0
    depth: DepthOptions = field(default_factory=DepthOptions)

    def __post_init__(self) -> None:
        if int(self.tag_id) != self.tag_id or not 0 <= self.tag_id < N_IDS:
            raise ConfigError(f"tag_id={self.tag_id!r} must be an integer in [0, {N_IDS - 1}]")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend={self.backend!r} is not one of {sorted(BACKENDS)}")
        allowed = REFINEMENTS if self.backend == "opencv" else APRILTAG3_REFINEMENTS
        if self.refinement not in allowed:
            raise ConfigError(
                f"refinement={self.refinement!r} is not one of {sorted(allowed)} "
                f"for backend {self.backend!r}"
            )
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
        if not np.isfinite(self.apriltag_quad_decimate) or self.apriltag_quad_decimate < 1:
            raise ConfigError(
                f"apriltag_quad_decimate={self.apriltag_quad_decimate!r} must be a number >= 1"
            )
        for name in ("border_margin_px", "window_pad_sides", "window_pad_px"):
            val = getattr(self, name)
            if not np.isfinite(val) or val < 0:
                raise ConfigError(f"DetectorOptions.{name}={val!r} must be a number >= 0")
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


def _feature(k: int) -> str:
    """Name ``p<i>`` of feature index ``k``."""
    return f"p{int(k) + 1}"


def _edge(k: int) -> str:
    """Name ``p<i>-p<j>`` of the edge from feature ``k`` to the next one."""
    return f"{_feature(k)}-{_feature(NEXT[k])}"


@dataclass(frozen=True)
class _Found:
    """A decoded tag: corners p1..p4 (4, 2) in full-image px, the gray crop they were
    found in and the crop's top-left pixel ``(u0, v0)``."""

    corners: NDArray[np.float64]
    gray: NDArray[np.uint8]
    offset: NDArray[np.float64]
    windowed: bool


class TagDetector:
    """Finds one AprilTag 36h11 and measures its corner features (built once, reused).

    Args:
        options: Detector settings.

    Raises:
        ConfigError: The backend is not available (pupil-apriltags not installed).

    Attributes:
        last_windowed: Whether the latest :meth:`detect` found the tag inside its search
            window (False: full frame, or not found).
    """

    def __init__(self, options: DetectorOptions | None = None) -> None:
        self.options = options if options is not None else DetectorOptions()
        o = self.options
        self._finder: QuadFinder
        if o.backend == "apriltag3":
            self._finder = AprilTag3Finder(o.tag_id, o.apriltag_quad_decimate)
        else:
            self._finder = OpenCvFinder(
                o.tag_id,
                o.refinement,
                o.subpix_win_size,
                o.subpix_relative_win_size,
                o.subpix_max_iterations,
                o.subpix_min_accuracy,
            )
        self._bits = reference_bits(o.tag_id)
        self.last_windowed = False

    def find_corners(self, gray: NDArray[np.uint8]) -> NDArray[np.float64] | None:
        """The backend's corners p1..p4 (4, 2) of the tag in ``gray``, px; None if not found.

        Ordered by the canonical bitmap (the backend's own order for ids whose code word
        is not known here). When the id is decoded more than once, the largest instance
        is taken.
        """
        found = self._find_in(gray, np.zeros(2))
        return None if found is None else found.corners

    def _find_in(
        self, gray: NDArray[np.uint8], offset: NDArray, side_px: float | None = None
    ) -> _Found | None:
        """Decode the tag in ``gray`` (a crop at ``offset``); corners in full-image px.

        With ``side_px`` (the expected tag side) ``gray`` is a search window.
        """
        finder = self._finder
        hit = finder.find(gray) if side_px is None else finder.find_window(gray, side_px)
        if hit is None:
            return None
        quad, native = hit
        order = native
        if self._bits is not None:
            orient = orient_quad(gray, quad, self._bits)
            if not orient.ok:
                return None
            order = orient.order
        corners = quad[np.asarray(order)[list(APRILTAG_TO_FEATURE)]] + offset
        return _Found(corners, gray, np.asarray(offset, dtype=float), False)

    def _window(
        self, near: NDArray, shape: tuple[int, int]
    ) -> tuple[tuple[int, int, int, int], float] | None:
        """Search window ``(u0, v0, u1, v1)`` (exclusive ends) around corners ``near``,
        and the shortest side (px) of their first quad; None when no window helps."""
        pts = np.asarray(near, dtype=float).reshape(-1, 2).tolist()
        if len(pts) < 4 or not all(math.isfinite(x) and math.isfinite(y) for x, y in pts):
            return None
        sides = [math.dist(pts[k], pts[(k + 1) % 4]) for k in range(4)]
        o = self.options
        pad = o.window_pad_sides * max(sides) + o.window_pad_px
        us, vs = [p[0] for p in pts], [p[1] for p in pts]
        h, w = shape
        u0, v0 = max(0, math.floor(min(us) - pad)), max(0, math.floor(min(vs) - pad))
        u1, v1 = min(w, math.ceil(max(us) + pad) + 1), min(h, math.ceil(max(vs) + pad) + 1)
        if u1 - u0 < 16 or v1 - v0 < 16 or (u1 - u0) * (v1 - v0) > 0.5 * h * w:
            return None  # too small to hold a tag, or no cheaper than the full frame
        return (u0, v0, u1, v1), min(sides)

    def _inside_window(self, corners: NDArray, box: tuple[int, int, int, int]) -> bool:
        """Whether the tag, its white margin and its edge profiles lie inside the window.

        Also where the window ends at the image border: a tag near the border is left to
        the full-frame search, so the window never decides a cut tag's status.
        """
        u0, v0, u1, v1 = box
        pts = corners.tolist()
        side = min(math.dist(pts[k], pts[(k + 1) % 4]) for k in range(4))
        need = side / MARKER_CELLS + self.options.edge_half_width_px + 2.0
        us, vs = [p[0] for p in pts], [p[1] for p in pts]
        return (
            min(us) - u0 >= need
            and min(vs) - v0 >= need
            and u1 - 1 - max(us) >= need
            and v1 - 1 - max(vs) >= need
        )

    def _locate(self, image: NDArray[np.uint8], near: NDArray | None) -> _Found | None:
        """Decode the tag: in the window around ``near`` first, then in the full frame."""
        window = None if near is None else self._window(near, image.shape[:2])
        if window is not None:
            box, side = window
            u0, v0, u1, v1 = box
            gray = _gray(image[v0:v1, u0:u1])
            found = self._find_in(gray, np.array([u0, v0], dtype=float), side)
            if found is not None and self._inside_window(found.corners, box):
                return _Found(found.corners, found.gray, found.offset, True)
        return self._find_in(_gray(image), np.zeros(2))

    def detect(
        self,
        image: NDArray[np.uint8],
        depth: DepthImage | None,
        intrinsics: Intrinsics,
        near: NDArray | None = None,
        lens: Lens | None = None,
    ) -> TagDetection:
        """Detect the tag and measure its four corner features.

        Args:
            image: RGB (H, W, 3) or grayscale (H, W) uint8 image, top row first.
            depth: Planar depth image (H, W), m (NaN/inf/0 where unknown), registered to
                ``image``: an array or any :class:`~ibvs_sim.vision.depth.DepthImage`;
                None gives status "depth_invalid" for an otherwise good tag.
            intrinsics: Camera intrinsics of ``image``.
            near: Where the corners are expected (N, 2) px, the first four a quad (e.g.
                the previous frame's corners, then the predicted ones): the tag is
                searched in a window around them first. None: full frame. Ideal pixels
                when ``lens`` is given.
            lens: The lens of ``image`` (with ``intrinsics`` as its intrinsics): the
                corners come back as ideal pinhole pixels. None: a pinhole image.

        Returns:
            The measurement; see :data:`ibvs_sim.vision.result.STATUSES`.

        Raises:
            ConfigError: Image or depth shape does not match the intrinsics.
        """
        o = self.options
        image = np.asarray(image)
        _check_image(image, intrinsics)
        shape = image.shape[:2]
        if depth is not None and not hasattr(depth, "shape"):
            depth = np.asarray(depth)
        if depth is not None and tuple(getattr(depth, "shape", ())) != shape:
            raise ConfigError(
                f"depth image shape {getattr(depth, 'shape', None)} differs from the image {shape}"
            )
        if lens is not None and near is not None:
            near = lens.distort(np.asarray(near, dtype=float).reshape(-1, 2))
        found = self._locate(image, near)
        self.last_windowed = found is not None and found.windowed
        if found is None:
            return TagDetection.empty("not_found", o.tag_id, f"tag id {o.tag_id} not decoded")
        det = self._measure(found, depth, intrinsics, lens)
        if found.windowed and det.status != "ok":
            # Only a clean measurement is taken from the window; anything the checks flag
            # is judged on the full frame, as without tracking.
            self.last_windowed = False
            full = self._find_in(_gray(image), np.zeros(2))
            if full is None:
                return TagDetection.empty("not_found", o.tag_id, f"tag id {o.tag_id} not decoded")
            det = self._measure(full, depth, intrinsics, lens)
        return det

    def _measure(
        self,
        found: _Found,
        depth: DepthImage | None,
        intrinsics: Intrinsics,
        lens: Lens | None = None,
    ) -> TagDetection:
        """Refine a decoded tag's corners, measure their depths and check them."""
        o = self.options
        raw = found.corners
        if lens is None:
            fit = refine_corners_by_edges(
                found.gray, raw - found.offset, max_half_width=o.edge_half_width_px
            )
            fit.corners[:] += found.offset  # back to full-image pixels
            corners = fit.corners if o.refinement == "edges" else raw
            seen = corners
        else:
            offset = found.offset
            fit = refine_corners_by_edges(
                found.gray,
                raw - offset,
                max_half_width=o.edge_half_width_px,
                undistort=lambda p: lens.undistort(p + offset, to=intrinsics),
            )
            raw = lens.undistort(raw, to=intrinsics)
            corners = fit.corners if o.refinement == "edges" else raw
            seen = lens.distort(corners)  # where the corners are in the image

        bad_image, reasons = self._check_image_evidence(fit, raw, corners, intrinsics, seen)
        depths, bad_depth, depth_reasons, depth_detail = self._measure_depth(
            depth, corners, intrinsics, lens, seen
        )
        ok = ~(bad_image | bad_depth)
        if not ok.all():
            status = "partial"
        elif depth_detail:
            status = "depth_invalid"
        else:
            status = "ok"
        notes = [*dict.fromkeys(reasons + depth_reasons), *([depth_detail] if depth_detail else [])]
        return TagDetection(
            status=status,
            corners_px=corners,
            depths=depths,
            corner_ok=ok,
            tag_id=o.tag_id,
            detail="; ".join(notes),
        )

    def _check_image_evidence(
        self,
        fit: EdgeFit,
        cv_corners: NDArray,
        corners: NDArray,
        intrinsics: Intrinsics,
        seen: NDArray,
    ) -> tuple[NDArray[np.bool_], list[str]]:
        """Untrusted corners (4,), OpenCV order, from the edges and the image border
        (``seen``: where the corners are in the image)."""
        o = self.options
        edge_good = (
            fit.side_ok
            & (fit.n_inliers >= o.min_edge_inlier_fraction * fit.n_expected)
            & (fit.rms_px <= o.max_edge_rms_px)
        ).tolist()
        diff = fit.corners - cv_corners
        shift = np.sqrt((diff * diff).sum(axis=1)).tolist()
        inside = intrinsics.in_image(seen, margin=o.border_margin_px).tolist()
        bad = [False] * 4
        reasons: list[str] = []
        for k in range(4):
            if not edge_good[k]:
                bad[k] = bad[NEXT[k]] = True
                reasons.append(
                    f"edge {_edge(k)} not straight or not supported "
                    f"({fit.n_inliers[k]}/{fit.n_expected[k]} points, rms {fit.rms_px[k]:.2f} px)"
                )
        for k in range(4):
            if edge_good[k] and edge_good[PREV[k]] and shift[k] > o.max_refine_shift_px:
                bad[k] = True
                reasons.append(f"{_feature(k)} moved {shift[k]:.1f} px in edge refinement")
        for k in range(4):
            if not inside[k]:
                bad[k] = True
                reasons.append(
                    f"{_feature(k)} outside the image or within {o.border_margin_px:g} px "
                    "of its border"
                )
        return np.array(bad), reasons

    def _measure_depth(
        self,
        depth: DepthImage | None,
        corners: NDArray,
        intrinsics: Intrinsics,
        lens: Lens | None,
        seen: NDArray,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], list[str], str]:
        """Corner depths (4,), untrusted corners (4,) with reasons, and why depth failed.

        All in OpenCV corner order; the last item is empty when the depths are valid.
        ``seen``: the corners in the (distorted) depth image.
        """
        o = self.options
        depths = np.full(4, np.nan)
        bad = np.zeros(4, dtype=bool)
        reasons: list[str] = []
        if depth is None:
            return depths, bad, reasons, "no depth image"
        prefetch_depth(depth, seen, o.depth)
        if lens is None:
            plane = fit_tag_plane(depth, seen, intrinsics, o.depth)
        else:
            plane = fit_tag_plane(depth, seen, intrinsics, o.depth, lens)
        if not plane.ok:
            return depths, bad, reasons, plane.detail
        if lens is None:
            occ = check_occlusion(depth, seen, intrinsics, plane, o.depth)
        else:
            occ = check_occlusion(depth, seen, intrinsics, plane, o.depth, lens)
        limit = o.depth.occluded_fraction
        bad |= occ.corner_occluded
        if bad.any():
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
        # Planar depth on each corner's ray, 1/Z = a x + b y + c (normalized x, y).
        xy = (corners - (intrinsics.cx, intrinsics.cy)) / (intrinsics.fx, intrinsics.fy)
        inv = xy @ plane.coef[:2] + plane.coef[2]
        if not np.all(inv > 0):
            return np.full(4, np.nan), bad, reasons, "a corner ray misses the tag plane"
        depths = 1.0 / inv
        if o.tag_side_m is not None:
            pts = np.column_stack([xy * depths[:, None], depths])
            gap = pts[NEXT] - pts
            side = np.sqrt((gap * gap).sum(axis=1))
            wrong = np.abs(side / o.tag_side_m - 1.0) > o.side_tolerance
            if wrong.any():
                for k in np.flatnonzero(wrong):
                    bad[[k, NEXT[k]]] = True
                    reasons.append(
                        f"edge {_edge(k)} is {side[k]:.4f} m in 3D, not {o.tag_side_m:g} m"
                    )
        return depths, bad, reasons, ""


def _check_image(image: NDArray, intrinsics: Intrinsics) -> None:
    """Raise ConfigError unless ``image`` is a uint8 (H, W) or (H, W, 3) of the intrinsics' size."""
    img = image
    if img.shape[:2] != (intrinsics.height, intrinsics.width):
        raise ConfigError(
            f"image shape {img.shape} does not match the intrinsics "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    if img.dtype != np.uint8:
        raise ConfigError(f"image dtype {img.dtype} must be uint8")
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ConfigError(f"image shape {img.shape} must be (H, W) or (H, W, 3)")


def _gray(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Grayscale of an RGB (H, W, 3) or gray (H, W) uint8 image or crop (contiguous).

    A crop is copied into one block first: OpenCV converts a strided view several times
    slower than the copy costs.
    """
    image = np.ascontiguousarray(image)
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


@functools.lru_cache(maxsize=16)
def _cached_detector(options: DetectorOptions) -> TagDetector:
    return TagDetector(options)


_OPTION_NAMES = frozenset(f.name for f in dataclasses.fields(DetectorOptions)) - {
    "tag_id",
    "backend",
}


def detect_tag(
    rgb: NDArray[np.uint8],
    depth: DepthImage | None,
    intrinsics: Intrinsics,
    tag_id: int = 0,
    backend: str = "opencv",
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
        backend: "opencv" (OpenCV ArUco) or "apriltag3" (AprilTag 3 through
            pupil-apriltags, the optional extra ``ibvs_sim[apriltag]``).
        **options: Any :class:`DetectorOptions` field except ``tag_id``.

    Returns:
        The measurement: ``.status`` ("ok" when all four corners are good),
        ``.corners_px`` (4, 2) and ``.depths`` (4,), in the order p1..p4.

    Raises:
        ConfigError: Unknown or invalid option, image shapes not matching, or the
            "apriltag3" backend asked for without pupil-apriltags installed.
    """
    unknown = set(options) - _OPTION_NAMES
    if unknown:
        raise ConfigError(
            f"unknown detector option(s) {sorted(unknown)}; valid: {sorted(_OPTION_NAMES)}"
        )
    return _cached_detector(DetectorOptions(tag_id=tag_id, backend=backend, **options)).detect(
        rgb, depth, intrinsics
    )

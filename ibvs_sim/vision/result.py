"""The value every feature measurement returns: corners, depths and a status.

Feature order p1..p4 is the bottom-right, top-right, top-left and bottom-left corner of
the upright canonical tag36h11 marker (AprilTag's corner indices 1, 2, 3, 0; AprilTag
lists bottom-left, bottom-right, top-right, top-left). Seen upright, p1 is at the bottom
right of the image, so the paper's desired features (380, 300), (380, 180), (260, 180),
(260, 300) are p1..p4 in this order.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.tag_geometry import CORNER_NAMES

Status = Literal["ok", "partial", "not_found", "depth_invalid", "dropped"]

#: Every status, with its meaning.
STATUSES: dict[str, str] = {
    "ok": "all four corners located and trusted, depths valid",
    "partial": "tag decoded, but at least one corner is outside or near the image border, "
    "occluded or inconsistent (see corner_ok)",
    "not_found": "the tag id was not decoded in the image",
    "depth_invalid": "corners trusted, but too few valid depth pixels to fit the tag plane",
    "dropped": "the sensor delivered no frame",
}

#: Position in AprilTag's corner order (BL, BR, TR, TL) of each feature p1..p4.
APRILTAG_TO_FEATURE: tuple[int, int, int, int] = (1, 2, 3, 0)
#: Names of p1..p4 on the canonical marker.
FEATURE_NAMES = CORNER_NAMES


def _frozen(a: ArrayLike, shape: tuple[int, ...], dtype: type) -> NDArray:
    arr = np.array(a, dtype=dtype).reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class TagDetection:
    """One measurement of the tag's four corner features.

    Attributes:
        status: One of :data:`STATUSES`.
        corners_px: Corners p1..p4 (4, 2) in pixels (u right, v down); NaN where unknown.
            For "partial" the untrusted corners are still the best estimate.
        depths: Planar depths Z (4,) of p1..p4 in the OpenCV camera frame (m); NaN where
            unknown.
        corner_ok: Whether each corner (4,) is trusted.
        tag_id: AprilTag 36h11 id that was looked for.
        detail: Human-readable reason for the status (empty when nothing to say).
    """

    status: Status
    corners_px: NDArray[np.float64]
    depths: NDArray[np.float64]
    corner_ok: NDArray[np.bool_]
    tag_id: int = 0
    detail: str = field(default="")

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ConfigError(f"status={self.status!r} is not one of {sorted(STATUSES)}")
        object.__setattr__(self, "corners_px", _frozen(self.corners_px, (4, 2), np.float64))
        object.__setattr__(self, "depths", _frozen(self.depths, (4,), np.float64))
        object.__setattr__(self, "corner_ok", _frozen(self.corner_ok, (4,), np.bool_))

    @property
    def ok(self) -> bool:
        """True when the status is "ok"."""
        return self.status == "ok"

    @property
    def features(self) -> NDArray[np.float64]:
        """Corners as the feature vector (8,): ``[u1, v1, u2, v2, u3, v3, u4, v4]`` (px)."""
        return self.corners_px.reshape(8).copy()

    def replace(self, **changes: object) -> TagDetection:
        """Copy with some fields changed."""
        return replace(self, **changes)

    @classmethod
    def empty(cls, status: Status, tag_id: int = 0, detail: str = "") -> TagDetection:
        """A measurement with no corners and no depths (e.g. "not_found", "dropped")."""
        return cls(
            status=status,
            corners_px=np.full((4, 2), np.nan),
            depths=np.full(4, np.nan),
            corner_ok=np.zeros(4, dtype=bool),
            tag_id=tag_id,
            detail=detail,
        )

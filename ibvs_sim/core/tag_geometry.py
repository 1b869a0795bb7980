"""Corner geometry of the square AprilTag target, free of any simulator dependency.

Tag frame ("tag"): origin at the centre of the printed face, +x to the marker's right,
+y to the marker's top, +z out of the face toward a camera that sees it. A camera sees
the tag upright when its OpenCV frame is rotated by ``R_tag_cv = diag(1, -1, -1)``.
Corner order p1..p4 is the marker's bottom-right, top-right, top-left, bottom-left.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError

#: Feature order used everywhere in the project.
CORNER_NAMES: tuple[str, str, str, str] = ("bottom_right", "top_right", "top_left", "bottom_left")
#: Cells across the black square of a 36h11 marker (6 data + 2 border), and across the
#: printed face (a one-cell white margin on each side): the face is 10/8 of the side.
MARKER_CELLS = 8
TEXTURE_CELLS = 10

#: Rotation of an OpenCV camera frame that sees the tag upright, expressed in the tag frame.
R_TAG_CV_UPRIGHT: NDArray[np.float64] = np.diag([1.0, -1.0, -1.0])


def corners_in_tag(side_m: float) -> NDArray[np.float64]:
    """Corners p1..p4 (4, 3) of a tag of side ``side_m`` (m) in the tag frame, on z = 0."""
    try:
        side = float(side_m)
    except (TypeError, ValueError):
        side = math.nan
    if not (math.isfinite(side) and side > 0.0):
        raise ConfigError(f"tag side_m={side_m!r} must be a positive, finite length in metres")
    h = 0.5 * side
    return np.array([[h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]])

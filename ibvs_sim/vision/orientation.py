"""Which corner of a detected quadrilateral is which corner of the canonical marker.

A detector gives the tag's four corners in some cyclic order; the order it uses depends
on how its dictionary stores the code (OpenCV's ``DICT_APRILTAG_36h11`` stores id 0 turned
by 180 degrees). Here the 6x6 data cells are read back from the image through the
homography of the quadrilateral and compared with the canonical bitmap at all four
rotations: the rotation with the fewest differing cells says where the upright marker's
bottom-left, bottom-right, top-right and top-left corners (AprilTag's order) are.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.tag_geometry import MARKER_CELLS
from ibvs_sim.vision.tag36h11 import DATA_CELLS, canonical_marker, has_code_word

#: Most differing data cells accepted for the best rotation (tag36h11 codes, rotations
#: included, differ in at least 11 cells, so up to 5 errors still name one rotation).
MAX_BIT_ERRORS = 5

# Corner labels of the 2x2 corner grid [[TL, TR], [BL, BR]] as AprilTag indices
# (0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left).
_CORNER_GRID = np.array([[3, 2], [0, 1]])
# Grid positions (row, col) of a clockwise (on screen) quad's corners TL, TR, BR, BL.
_GRID_POS = ((0, 0), (0, 1), (1, 1), (1, 0))
# Marker-cell coordinates (x right, y down) of those corners and of the data-cell centres.
_QUAD_CELLS = np.array(
    [[0.0, 0.0], [MARKER_CELLS, 0.0], [MARKER_CELLS, MARKER_CELLS], [0.0, MARKER_CELLS]],
    dtype=np.float32,
)
_centres = np.arange(1, 1 + DATA_CELLS) + 0.5
_DATA_XY = np.stack(np.meshgrid(_centres, _centres), axis=-1).reshape(-1, 2)  # row-major
_DATA_H = np.column_stack([_DATA_XY, np.ones(len(_DATA_XY))])  # homogeneous
_CW = np.arange(4)
_CCW = np.array([0, 3, 2, 1])


def _order_from_rotation(k: int) -> NDArray[np.int64]:
    """Positions in a clockwise quad (TL, TR, BR, BL of the sampled grid) of the
    canonical BL, BR, TR, TL corners when the grid shows the marker turned by
    ``np.rot90(., k)``."""
    labels = np.rot90(_CORNER_GRID, k)
    order = np.zeros(4, dtype=np.int64)
    for i, (r, c) in enumerate(_GRID_POS):
        order[labels[r, c]] = i
    return order


_ORDER_FROM_ROTATION = [_order_from_rotation(k) for k in range(4)]


@functools.lru_cache(maxsize=64)
def reference_bits(tag_id: int) -> NDArray[np.bool_] | None:
    """The 6x6 data cells (True = white) of the upright marker, or None when unknown.

    From AprilTag's code word where it is known (:mod:`ibvs_sim.vision.tag36h11`).
    """
    if not has_code_word(tag_id):
        return None
    bits = canonical_marker(tag_id)[1:-1, 1:-1].copy()
    bits.setflags(write=False)
    return bits


@dataclass(frozen=True)
class Orientation:
    """Result of :func:`orient_quad`.

    Attributes:
        order: Indices (4,) into the input quadrilateral of the marker's bottom-left,
            bottom-right, top-right and top-left corner (AprilTag's order).
        bit_errors: Data cells (of 36) that differ from the canonical bitmap at the best
            rotation.
        margin: Differing cells of the second-best rotation minus ``bit_errors``.
    """

    order: NDArray[np.int64]
    bit_errors: int
    margin: int

    @property
    def ok(self) -> bool:
        """Whether the best rotation matches closely and unambiguously."""
        return self.bit_errors <= MAX_BIT_ERRORS and self.margin > 0


def clockwise_order(quad: NDArray) -> NDArray[np.int64]:
    """Indices that list a convex quadrilateral (4, 2) clockwise on screen (v down)."""
    (u0, v0), (u1, v1), (u2, v2), (u3, v3) = np.asarray(quad, dtype=float).reshape(4, 2).tolist()
    area2 = (u0 * v1 - u1 * v0) + (u1 * v2 - u2 * v1) + (u2 * v3 - u3 * v2) + (u3 * v0 - u0 * v3)
    return _CW if area2 >= 0 else _CCW


def sample_data_cells(gray: NDArray, quad_cw: NDArray) -> NDArray:
    """Gray levels (36,) at the data-cell centres (row-major) of a quad given clockwise
    from its top-left corner.

    The quad's first corner is taken as the marker's top-left cell corner; each value is
    the pixel nearest the cell centre (px outside the image read the nearest edge pixel).
    """
    H = cv2.getPerspectiveTransform(_QUAD_CELLS, np.asarray(quad_cw, dtype=np.float32))
    p = _DATA_H @ H.T
    h, w = gray.shape
    u = np.minimum(np.maximum(np.rint(p[:, 0] / p[:, 2]), 0), w - 1).astype(np.int64)
    v = np.minimum(np.maximum(np.rint(p[:, 1] / p[:, 2]), 0), h - 1).astype(np.int64)
    return np.asarray(gray)[v, u]


@functools.lru_cache(maxsize=64)
def _rotations(bits_bytes: bytes) -> NDArray[np.bool_]:
    """The canonical data cells turned by 0..3 quarter turns (np.rot90), (4, 36)."""
    bits = np.frombuffer(bits_bytes, dtype=bool).reshape(DATA_CELLS, DATA_CELLS)
    return np.stack([np.rot90(bits, k).ravel() for k in range(4)])


def orient_quad(gray: NDArray, quad: NDArray, bits: NDArray[np.bool_]) -> Orientation:
    """Find the marker's canonical corners in a detected quadrilateral.

    Args:
        gray: Grayscale image (H, W).
        quad: The tag's corners (4, 2), px, in any cyclic order.
        bits: Canonical 6x6 data cells (True = white), row 0 at the top of the upright
            marker (:func:`reference_bits`).

    Returns:
        Where each canonical corner is in ``quad`` and how well the bits match.
    """
    cw = clockwise_order(quad)
    levels = sample_data_cells(gray, np.asarray(quad, dtype=float)[cw])
    lo, hi = int(levels.min()), int(levels.max())
    seen = levels > 0.5 * (lo + hi)
    rots = _rotations(np.ascontiguousarray(bits, dtype=bool).tobytes())
    errors = (rots != seen).sum(axis=1).tolist()
    k = errors.index(min(errors))  # the first of the smallest, as argmin
    second = sorted(errors)[1]
    order = cw[_ORDER_FROM_ROTATION[k]]
    return Orientation(order=order, bit_errors=errors[k], margin=second - errors[k])

"""AprilTag's own tag36h11 code word and bit layout: the canonical, upright marker.

A tag36h11 marker is 8x8 cells: a one-cell black border around 6x6 data cells (the
printed face adds a one-cell white margin, 10x10 cells in all). AprilTag stores each id
as a 36-bit code word; bit ``i`` (counted from the most significant) is the data cell at
column ``BIT_X[i]``, row ``BIT_Y[i]`` of the 8x8 marker (row 0 at the top of the upright
tag, column 0 at its left; 1 = white). This is the layout AprilTag 3 renders and decodes,
so a marker built from it equals an officially printed tag (OpenCV's
``DICT_APRILTAG_36h11`` stores some ids, id 0 among them, turned by 180 degrees).

AprilTag reports a tag's corners counter-clockwise (as seen in the image) from the
bottom-left corner of the upright marker: bottom-left, bottom-right, top-right, top-left.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.tag_geometry import MARKER_CELLS

#: AprilTag tag36h11 code words by id (the ids whose canonical orientation is known here).
CODE_WORDS: dict[int, int] = {0: 0x0000000D7E00984B}
#: Bits per code word and data cells across.
N_BITS = 36
DATA_CELLS = 6
#: Marker-cell column and row of code bit i (most significant first), AprilTag's layout.
BIT_X: tuple[int, ...] = (
    1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4,
    6, 5, 4, 3, 2, 5, 4, 3, 4, 1, 1, 1, 1, 1, 2, 2, 2, 3,
)  # fmt: skip
BIT_Y: tuple[int, ...] = (
    1, 1, 1, 1, 1, 2, 2, 2, 3, 1, 2, 3, 4, 5, 2, 3, 4, 3,
    6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2, 5, 4, 3, 4,
)  # fmt: skip
#: Names of AprilTag's corner indices 0..3 on the upright marker.
APRILTAG_CORNERS: tuple[str, str, str, str] = (
    "bottom_left",
    "bottom_right",
    "top_right",
    "top_left",
)


def has_code_word(tag_id: int) -> bool:
    """Whether the canonical code word of ``tag_id`` is known here."""
    return int(tag_id) in CODE_WORDS


def canonical_marker(tag_id: int = 0) -> NDArray[np.bool_]:
    """The upright 8x8-cell marker (True = white), row 0 at its top, from the code word.

    Raises:
        ConfigError: The id's code word is not known here.
    """
    if not has_code_word(tag_id):
        raise ConfigError(
            f"tag36h11 id {tag_id!r}: canonical code word unknown (known: {sorted(CODE_WORDS)})"
        )
    code = CODE_WORDS[int(tag_id)]
    marker = np.zeros((MARKER_CELLS, MARKER_CELLS), dtype=bool)
    for i, (x, y) in enumerate(zip(BIT_X, BIT_Y, strict=True)):
        marker[y, x] = bool((code >> (N_BITS - 1 - i)) & 1)
    return marker


def canonical_data_bits(tag_id: int = 0) -> NDArray[np.bool_]:
    """The 6x6 data cells (True = white) of the upright marker, row 0 at its top."""
    return canonical_marker(tag_id)[1:-1, 1:-1]

"""Generate the AprilTag 36h11 texture used by the target (``assets/tag36h11_id0.png``).

The marker comes from AprilTag's own tag36h11 code word and bit layout
(:mod:`ibvs_sim.vision.tag36h11`), upright, so the simulated tag equals an officially
printed one. The PNG holds the 8x8-cell marker (6x6 data cells inside a one-cell black
border) with a one-cell white margin around it: 10x10 cells in all. The tag's *side
length* in this project is the side of the black square (8 cells), which is what the
detector's corners span; the textured face is therefore ``10/8`` of the side. Row 0 of
the PNG is the top of the upright tag, which the target maps to the tag frame's +y.

Usage:
    python tools/make_tag_texture.py [--id 0] [--cell-px 80] [--out assets/tag36h11_id0.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from ibvs_sim.core.tag_geometry import MARKER_CELLS, TEXTURE_CELLS
from ibvs_sim.vision.tag36h11 import canonical_marker


def make_texture(tag_id: int = 0, cell_px: int = 80) -> np.ndarray:
    """Return the texture as a grayscale uint8 image (TEXTURE_CELLS * cell_px square)."""
    cells = np.ones((TEXTURE_CELLS, TEXTURE_CELLS), dtype=np.uint8) * 255
    pad = (TEXTURE_CELLS - MARKER_CELLS) // 2
    cells[pad : pad + MARKER_CELLS, pad : pad + MARKER_CELLS] = 255 * canonical_marker(tag_id)
    return np.kron(cells, np.ones((cell_px, cell_px), dtype=np.uint8))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", type=int, default=0)
    ap.add_argument("--cell-px", type=int, default=80)
    default_out = Path(__file__).resolve().parents[1] / "assets" / "tag36h11_id0.png"
    ap.add_argument("--out", type=Path, default=default_out)
    args = ap.parse_args()
    img = make_texture(args.id, args.cell_px)
    # Stored as RGB so MuJoCo's texture loader needs no conversion.
    cv2.imwrite(str(args.out), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    print(f"wrote {args.out} ({img.shape[1]}x{img.shape[0]} px, id {args.id})")


if __name__ == "__main__":
    main()

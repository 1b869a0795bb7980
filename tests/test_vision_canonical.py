"""The canonical tag36h11 marker, and a corner order that does not depend on the decoder.

Oracles: the AprilTag 3 reference detector (pupil-apriltags) decodes the project's bitmap
and texture, and synthetic images warped from the canonical bitmap with OpenCV (no
renderer) put each canonical corner at a known pixel.
"""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import cv2
import numpy as np
import pupil_apriltags
import pytest
from vision_scenes import SIDE, truth, view_pose

from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.tag_geometry import MARKER_CELLS, TEXTURE_CELLS
from ibvs_sim.sim.freecam_scene import set_camera_pose
from ibvs_sim.utils.resources import asset_path
from ibvs_sim.vision import detect_tag
from ibvs_sim.vision.orientation import orient_quad, reference_bits
from ibvs_sim.vision.tag36h11 import canonical_marker

K = PAPER_INTRINSICS
BACKENDS = ("opencv", "apriltag3")
#: AprilTag's corner index of each feature p1..p4 (bottom-right, top-right, top-left,
#: bottom-left of the upright marker; AprilTag lists BL, BR, TR, TL).
P_FROM_APRILTAG = [1, 2, 3, 0]


def face_image(cell_px: int) -> np.ndarray:
    """The printed face (10x10 cells) from the canonical bitmap, uint8, upright."""
    cells = np.full((TEXTURE_CELLS, TEXTURE_CELLS), 255, dtype=np.uint8)
    cells[1:-1, 1:-1] = 255 * canonical_marker(0)
    return np.kron(cells, np.ones((cell_px, cell_px), dtype=np.uint8))


def black_square_corners(cell_px: int) -> np.ndarray:
    """Canonical BL, BR, TR, TL corners of the black square in :func:`face_image` px."""
    lo, hi = cell_px - 0.5, (MARKER_CELLS + 1) * cell_px - 0.5
    return np.array([[lo, hi], [hi, hi], [hi, lo], [lo, lo]])


def apriltag3(gray: np.ndarray) -> list:
    return pupil_apriltags.Detector(families="tag36h11", quad_decimate=1.0).detect(gray)


def test_bitmap_decodes_as_apriltag_id0_upright():
    """AprilTag 3 reads the bitmap as id 0 with no bit error, corner 0 at the bottom left."""
    c = 40
    img = cv2.copyMakeBorder(face_image(c), 60, 60, 60, 60, cv2.BORDER_CONSTANT, value=255)
    (det,) = apriltag3(img)
    assert (det.tag_id, det.hamming) == (0, 0)
    expected = black_square_corners(c) + 60
    assert np.abs(det.corners - 0.5 - expected).max() < 1.0


def test_texture_asset_is_the_canonical_tag():
    """The shipped texture is the upright canonical marker (AprilTag decodes it upright)."""
    tex = cv2.imread(str(asset_path("tag36h11_id0.png")), cv2.IMREAD_GRAYSCALE)
    c = tex.shape[0] // TEXTURE_CELLS
    assert np.array_equal(tex, face_image(c))
    (det,) = apriltag3(cv2.copyMakeBorder(tex, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255))
    assert (det.tag_id, det.hamming) == (0, 0)
    assert np.abs(det.corners - 0.5 - (black_square_corners(c) + 40)).max() < 1.5


def warped_tag(rng: np.random.Generator, quarter_turns: int) -> tuple[np.ndarray, np.ndarray]:
    """A 640x480 gray image of the canonical face under a random homography.

    The marker is turned by ``quarter_turns`` * 90 degrees plus up to +-30 degrees in the
    image, with a random perspective. Returns the image and the BL, BR, TR, TL corners.
    """
    c = 16
    src = black_square_corners(c)
    ang = np.radians(90.0 * quarter_turns + rng.uniform(-30.0, 30.0))
    side = rng.uniform(110.0, 200.0)
    centre = np.array([320.0, 240.0]) + rng.uniform(-80.0, 80.0, size=2)
    # Upright unit square BL, BR, TR, TL (v down), turned, scaled, perspective jitter.
    unit = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])
    rot = np.array([[np.cos(ang), np.sin(ang)], [-np.sin(ang), np.cos(ang)]])
    dst = centre + side * (unit @ rot.T) + rng.uniform(-0.08, 0.08, size=(4, 2)) * side
    H = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))
    img = cv2.warpPerspective(face_image(c), H, (640, 480), flags=cv2.INTER_LINEAR, borderValue=128)
    return img, dst


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_corner_order_from_the_bits_at_every_rotation(backend, quarter_turns):
    """p1..p4 land on the canonical BR, TR, TL, BL corners whatever the rotation."""
    rng = np.random.default_rng(100 + quarter_turns)
    for _ in range(3):
        img, dst = warped_tag(rng, quarter_turns)
        det = detect_tag(img, None, K, backend=backend)
        assert det.status == "depth_invalid", det.detail
        err = np.linalg.norm(det.corners_px - dst[P_FROM_APRILTAG], axis=1)
        assert err.max() < 0.3, err


def test_orientation_reads_the_rotation_not_the_input_order():
    """The same quad given from any starting corner and direction gives the same corners."""
    img, dst = warped_tag(np.random.default_rng(7), 1)
    bits = reference_bits(0)
    for start in range(4):
        for step in (1, -1):
            idx = [(start + step * i) % 4 for i in range(4)]
            o = orient_quad(img, dst[idx], bits)
            assert o.ok and o.bit_errors == 0
            assert np.allclose(dst[idx][o.order], dst)


def test_wrong_bits_are_rejected():
    """A marker whose data cells do not match the code word is not accepted."""
    img, dst = warped_tag(np.random.default_rng(3), 0)
    o = orient_quad(255 - img, dst, reference_bits(0))
    assert not o.ok


@pytest.mark.parametrize(("roll", "tilt"), [(0.0, 0.0), (75.0, 30.0), (200.0, 20.0)])
def test_rendered_named_corners_match_apriltag3(scene, roll, tilt):
    """On a rendered view, p1..p4 are AprilTag 3's BR, TR, TL, BL corners of the tag.

    AprilTag's corners come from the reference library directly, shifted by -0.5 px to
    the OpenCV pixel convention; both sit on the exact projection of the tag frame's
    corners (+x, -y), (+x, +y), (-x, +y), (-x, -y).
    """
    model, data, renderer = scene
    set_camera_pose(model, data, view_pose(0.35, tilt_deg=tilt, roll_deg=roll))
    rgb, depth = renderer.render(data)
    (ref,) = apriltag3(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    assert (ref.tag_id, ref.hamming) == (0, 0)
    april = ref.corners - 0.5
    det = detect_tag(rgb, depth, renderer.intrinsics, tag_side_m=SIDE)
    assert det.ok, det.detail
    assert np.abs(det.corners_px - april[P_FROM_APRILTAG]).max() < 0.3
    px, _ = truth(model, data, renderer)
    assert np.abs(april[P_FROM_APRILTAG] - px).max() < 0.3

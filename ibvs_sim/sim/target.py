"""The AprilTag 36h11 target: MJCF assembly and ground-truth corner geometry.

Target body frame ("tag"): origin at the centre of the tag's printed face, +z out of the
face (toward a camera that sees it), +x to the marker's right, +y to the marker's top.
A camera sees the tag *upright* when its OpenCV frame is ``R_tag_cv = diag(1, -1, -1)``.

The side length ``side_m`` is the side of the black square (the span of the detected
corners); the textured face adds a one-cell white margin, so it is ``10/8 * side_m``
across. Corner order p1..p4 is the marker's bottom-right, top-right, top-left,
bottom-left corner (see :data:`CORNER_NAMES`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.tag_geometry import CORNER_NAMES, MARKER_CELLS, TEXTURE_CELLS, corners_in_tag
from ibvs_sim.utils.resources import asset_path

#: Thickness of the target plate (m).
PLATE_THICKNESS = 0.004

TAG_BODY = "tag"
TAG_GEOM = "tag_face"


@dataclass(frozen=True)
class TagSpec:
    """Target description.

    Attributes:
        side_m: Side of the black square (m).
        tag_id: AprilTag 36h11 id printed on the texture (only id 0 ships).
        texture: Asset file name of the texture.
    """

    side_m: float = 0.10
    tag_id: int = 0
    texture: str = "tag36h11_id0.png"

    def __post_init__(self) -> None:
        if not np.isfinite(self.side_m) or self.side_m <= 0:
            raise ConfigError(f"tag side_m={self.side_m!r} must be a positive number of metres")
        if not asset_path(self.texture).is_file():
            raise ConfigError(f"tag texture {self.texture!r} not found in {asset_path('')}")

    @property
    def face_half(self) -> float:
        """Half side of the printed face including the white margin (m)."""
        return 0.5 * self.side_m * TEXTURE_CELLS / MARKER_CELLS


def add_tag(
    spec: mujoco.MjSpec,
    tag: TagSpec,
    pos: NDArray[np.float64] | tuple[float, float, float] = (0.0, 0.0, 0.0),
    quat_wxyz: NDArray[np.float64] | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    *,
    mocap: bool = True,
) -> mujoco.MjsBody:
    """Add the target to ``spec`` as a (mocap) body named ``"tag"`` at a world pose.

    The body origin is the centre of the printed face; the plate extends behind it (-z).

    Args:
        spec: Spec to modify.
        tag: Target description.
        pos: Position of the tag frame in the world (m).
        quat_wxyz: Orientation of the tag frame in the world (MuJoCo order).
        mocap: Make the body a mocap body so its pose can be set (or moved) at run time.

    Returns:
        The added body.
    """
    spec.add_texture(
        name="tag_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        file=str(asset_path(tag.texture)),
    )
    mat = spec.add_material(name="tag_mat", rgba=[1, 1, 1, 1], specular=0.0, shininess=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "tag_tex"
    body = spec.worldbody.add_body(name=TAG_BODY, pos=list(pos), quat=list(quat_wxyz), mocap=mocap)
    half_t = 0.5 * PLATE_THICKNESS
    body.add_geom(
        name=TAG_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[tag.face_half, tag.face_half, half_t],
        pos=[0.0, 0.0, -half_t],
        material="tag_mat",
        contype=0,
        conaffinity=0,
    )
    return body


def corners_world(model: mujoco.MjModel, data: mujoco.MjData, side_m: float) -> NDArray[np.float64]:
    """Ground-truth corners p1..p4 (4, 3) in the world frame (m) from the simulator state."""
    bid = model.body(TAG_BODY).id
    R = data.xmat[bid].reshape(3, 3)
    return corners_in_tag(side_m) @ R.T + data.xpos[bid]


__all__ = [
    "CORNER_NAMES",
    "PLATE_THICKNESS",
    "TAG_BODY",
    "TAG_GEOM",
    "TagSpec",
    "add_tag",
    "corners_in_tag",
    "corners_world",
]

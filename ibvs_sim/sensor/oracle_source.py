"""The oracle feature source: the true tag corners projected from the simulator state.

No rendering: the corners' exact pinhole projections (px) and depths (m, along the
camera's optical axis, OpenCV frame). The oracle mirrors the detector's statuses where it
can: "partial" when a corner is behind the camera or not at least ``border_margin_px``
inside the image, "not_found" when the tag faces away from the camera or no corner is
visible. Differences remain: the detector decodes a tag with a corner a few pixels
outside the image ("partial") but not one cut further ("not_found"), while the oracle
reports "partial" with the projected (out-of-image) corners as long as one corner is
visible; the oracle ignores occluders, image resolution (a tag too small to decode) and
depth-sensor failures.

With a lens that distorts, or a calibration the controller believes that is not the true
one (:class:`~ibvs_sim.core.lens.LensBelief`), the corners go where a real camera would put
them and back through what it is told: the exact projection through the true intrinsics
and lens (OpenCV's Brown-Conrady model) is the image point, whose visibility is
classified, and the measurement is that point undistorted with the believed lens and
intrinsics (``cv2.undistortPoints`` with ``P`` = the believed camera matrix, iterated to
1e-12).
An ideal lens known exactly skips the round trip: the exact projection as it is.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.frames import T_world_cv_from_mjcam, inv_T, transform_points
from ibvs_sim.core.lens import LensBelief
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.sim.render import intrinsics_from_model
from ibvs_sim.sim.target import TAG_BODY
from ibvs_sim.vision.detector import DetectorOptions
from ibvs_sim.vision.result import TagDetection


class OracleFeatureSource:
    """Projects the true tag corners from the simulator state (no rendering).

    Args:
        model: Compiled model holding the tag body and the camera.
        camera_name: Name of the MuJoCo camera.
        tag_side_m: Side of the tag's black square (m).
        intrinsics: Camera intrinsics; read from the model when None.
        border_margin_px: Corners closer than this to the image border are not trusted
            (the detector's default when None).
        tag_id: Id reported in the measurements.
        lens: The true lens and the believed calibration (None: an ideal lens known
            exactly).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_name: str,
        tag_side_m: float,
        intrinsics: Intrinsics | None = None,
        border_margin_px: float | None = None,
        tag_id: int = 0,
        lens: LensBelief | None = None,
    ) -> None:
        self.model = model
        self.cam_id = model.camera(camera_name).id
        self.tag_body_id = model.body(TAG_BODY).id
        self.tag_side_m = float(tag_side_m)
        self._corners_tag = corners_in_tag(self.tag_side_m)
        self.intrinsics = intrinsics or intrinsics_from_model(model, camera_name)
        self.border_margin_px = (
            DetectorOptions().border_margin_px if border_margin_px is None else border_margin_px
        )
        self.tag_id = tag_id
        #: The lens round trip (None: the exact projection as it is).
        self.lens = None if lens is None or lens.is_exact_pinhole else lens

    #: The tag out of view is not measured: nothing to add noise to.
    lost_draws_noise = False

    @property
    def last_frame(self) -> None:
        """None: the oracle renders no image."""
        return None

    def reset(self) -> None:
        """Nothing to forget."""

    def drop(self) -> TagDetection:
        """The "dropped" measurement."""
        return TagDetection.empty("dropped", self.tag_id, "frame dropped")

    def T_world_cam(self, data: mujoco.MjData) -> np.ndarray:
        """Pose (4, 4) of the OpenCV camera frame in the world."""
        return T_world_cv_from_mjcam(data.cam_xpos[self.cam_id], data.cam_xmat[self.cam_id])

    def true_corners(self, data: mujoco.MjData) -> np.ndarray:
        """Exact corners p1..p4 (4, 3) in the OpenCV camera frame (m)."""
        T_cv_world = inv_T(self.T_world_cam(data))
        # corners_world(model, data, side) with the tag's corners made once
        R = data.xmat[self.tag_body_id].reshape(3, 3)
        corners = self._corners_tag @ R.T + data.xpos[self.tag_body_id]
        return transform_points(T_cv_world, corners)

    def measure(self, data: mujoco.MjData) -> TagDetection:
        """Project the true corners of the forwarded state ``data`` and classify them like
        the detector."""
        cam_pos = data.cam_xpos[self.cam_id]
        normal_world = data.xmat[self.tag_body_id].reshape(3, 3)[:, 2]  # out of the face
        if float(normal_world @ (cam_pos - data.xpos[self.tag_body_id])) <= 0.0:
            return TagDetection.empty("not_found", self.tag_id, "tag faces away from the camera")
        P = self.true_corners(data)  # (4, 3), camera frame
        in_front = P[:, 2] > 1e-6
        if self.lens is None and in_front.all():  # the usual case (the same numbers)
            px = self.intrinsics.project(P)
            ok = self.intrinsics.in_image(px, self.border_margin_px)
            if ok.all():
                return TagDetection(
                    status="ok",
                    corners_px=px,
                    depths=P[:, 2].copy(),
                    corner_ok=ok,
                    tag_id=self.tag_id,
                    detail="",
                )
        px = np.full((4, 2), np.nan)
        lens = self.lens
        if lens is None:
            px[in_front] = self.intrinsics.project(P[in_front])
        elif in_front.any():
            px[in_front] = lens.image_points(P[in_front])
        ok = in_front & self.intrinsics.in_image(np.nan_to_num(px, nan=-1e9), self.border_margin_px)
        visible = in_front & self.intrinsics.in_image(np.nan_to_num(px, nan=-1e9))
        if not visible.any():
            return TagDetection.empty("not_found", self.tag_id, "no corner in the image")
        reasons = [
            f"p{k + 1} "
            + (
                "behind the camera"
                if not in_front[k]
                else f"outside the image or within {self.border_margin_px:g} px of its border"
            )
            for k in np.flatnonzero(~ok)
        ]
        if lens is not None and in_front.any():
            px[in_front] = lens.undistort(px[in_front])
        return TagDetection(
            status="ok" if ok.all() else "partial",
            corners_px=px,
            depths=np.where(in_front, P[:, 2], np.nan),
            corner_ok=ok,
            tag_id=self.tag_id,
            detail="; ".join(reasons),
        )


__all__ = ["OracleFeatureSource"]

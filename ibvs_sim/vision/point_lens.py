"""A lens for points: where camera-frame points fall in a distorted image, and back.

The true camera projects through its intrinsics and lens (OpenCV's Brown-Conrady model
``[k1, k2, p1, p2, k3]``, ``cv2.projectPoints``); what the controller is told undistorts
the image points with the believed intrinsics and lens (``cv2.undistortPoints`` with
``P`` = the believed camera matrix, iterated to 1e-12), giving believed pixels. Points in
px (u right, v down), camera frame OpenCV (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics

#: ``cv2.undistortPoints``'s iterations: to well below 1e-6 px for |k1| <= 1 in the image.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True)
class Lens:
    """The true lens and what the measurement is undistorted with.

    Attributes:
        distortion: The true lens ``[k1, k2, p1, p2, k3]`` (OpenCV).
        believed_intrinsics: The intrinsics the corners are undistorted with.
        believed_distortion: The lens they are undistorted with.
    """

    distortion: tuple[float, ...]
    believed_intrinsics: Intrinsics
    believed_distortion: tuple[float, ...]

    def is_exact_pinhole(self, true: Intrinsics) -> bool:
        """Whether the round trip is the identity: no distortion, known exactly."""
        zero = (0.0,) * 5
        return (
            tuple(self.distortion) == zero
            and tuple(self.believed_distortion) == zero
            and self.believed_intrinsics == true
        )

    def image_points(self, true: Intrinsics, P: NDArray[np.float64]) -> NDArray[np.float64]:
        """Where points (N, 3) in the camera frame (in front of it) fall in the image (N, 2)."""
        px, _ = cv2.projectPoints(
            np.ascontiguousarray(P, dtype=np.float64),
            np.zeros(3),
            np.zeros(3),
            true.K,
            np.asarray(self.distortion, dtype=np.float64),
        )
        return px.reshape(-1, 2)

    def undistort(self, px: NDArray[np.float64]) -> NDArray[np.float64]:
        """Image points (N, 2) undistorted with the believed lens, in believed pixels."""
        K = self.believed_intrinsics.K
        out = cv2.undistortPoints(
            np.ascontiguousarray(px, dtype=np.float64).reshape(-1, 1, 2),
            K,
            np.asarray(self.believed_distortion, dtype=np.float64),
            None,
            K,
            criteria=_UNDISTORT_CRITERIA,
        )
        return out.reshape(-1, 2)


__all__ = ["Lens"]

"""Camera pose from point features (PnP): the camera math that sets up tasks.

Frames: ``T_cam_obj`` maps object coordinates into the OpenCV camera frame (m); features
are pixels in the OpenCV convention.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, transform_points


def pose_from_features(
    features_px: ArrayLike, points_obj: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """``T_cam_obj`` (4, 4) that best projects ``points_obj`` (N, 3) onto ``features_px`` (N, 2).

    OpenCV's iterative PnP (Levenberg-Marquardt on the reprojection error) from its own
    start. Its local minimum can put points behind the camera or fit worse than the other
    view of a plane; for coplanar points the two IPPE solutions, refined the same way,
    are tried too, and the pose with every point in front of the camera (Z > 0) and the
    smallest sum of squared reprojection errors is returned (the iterative one unless
    another is better by more than 0.1 %).

    Raises:
        ConfigError: No pose at all (degenerate points).
    """
    import cv2  # imported here: only scenario building needs it

    obj = np.asarray(points_obj, dtype=np.float64).reshape(-1, 3)
    img = np.asarray(features_px, dtype=np.float64).reshape(-1, 2)
    K = intrinsics.K
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error:
        ok = False
    candidates = [make_T(cv2.Rodrigues(rvec)[0], tvec.reshape(3))] if ok else []
    try:
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        rvecs, tvecs = (), ()
    for r, t in zip(rvecs, tvecs, strict=True):
        r, t = cv2.solvePnPRefineLM(obj, img, K, None, r.copy(), t.copy())
        candidates.append(make_T(cv2.Rodrigues(r)[0], t.reshape(3)))

    def badness(T: NDArray[np.float64]) -> tuple[bool, float]:
        X = transform_points(T, obj)
        if not np.isfinite(X).all() or np.any(X[:, 2] <= 0.0):
            return True, np.inf
        return False, float(np.sum((intrinsics.project(X) - img) ** 2))

    if not candidates:
        raise ConfigError(f"no camera pose reproduces the features {img.tolist()}")
    scores = [badness(T) for T in candidates]
    best = 0
    for i, (behind, err) in enumerate(scores[1:], start=1):
        b_behind, b_err = scores[best]
        # a tie within 0.1 % (the iterative solver's own tolerance) keeps the earlier pose
        if (b_behind and not behind) or (behind == b_behind and err < b_err * 0.999 - 1e-9):
            best = i
    return candidates[best]

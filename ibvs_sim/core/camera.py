"""Pinhole camera intrinsics, projection and unprojection.

Pixel coordinates ``(u, v)`` follow OpenCV: the centre of the top-left pixel is (0, 0),
u grows to the right, v downwards. Points are in the OpenCV camera frame (x right,
y down, z forward), metres. Normalized coordinates are ``x = X/Z``, ``y = Y/Z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels.

    Attributes:
        fx: Focal length along u (px).
        fy: Focal length along v (px).
        cx: Principal point u (px).
        cy: Principal point v (px).
        width: Image width (px).
        height: Image height (px).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            val = getattr(self, name)
            if not np.isfinite(val):
                raise ConfigError(f"Intrinsics.{name}={val!r} must be finite")
        if self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ConfigError(f"image size must be > 0, got {self.width}x{self.height}")

    @property
    def K(self) -> NDArray[np.float64]:
        """Camera matrix (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view (degrees), as MuJoCo's ``fovy``."""
        return float(np.degrees(2.0 * np.arctan(0.5 * self.height / self.fy)))

    def project(self, points_cv: ArrayLike) -> NDArray[np.float64]:
        """Project points (N, 3) in the OpenCV camera frame (m) to pixels (N, 2)."""
        P = np.atleast_2d(np.asarray(points_cv, dtype=float))
        Z = P[:, 2]
        out = np.empty((P.shape[0], 2))
        out[:, 0] = self.fx * P[:, 0] / Z + self.cx
        out[:, 1] = self.fy * P[:, 1] / Z + self.cy
        return out

    def unproject(self, pixels: ArrayLike, depths: ArrayLike) -> NDArray[np.float64]:
        """Points (N, 3) in the OpenCV camera frame from pixels (N, 2) and planar depths Z (N,)."""
        p = np.atleast_2d(np.asarray(pixels, dtype=float))
        Z = np.asarray(depths, dtype=float).reshape(-1)
        out = np.empty((p.shape[0], 3))
        # the normalized coordinates of pixel_to_normalized, times Z
        out[:, 0] = (p[:, 0] - self.cx) / self.fx * Z
        out[:, 1] = (p[:, 1] - self.cy) / self.fy * Z
        out[:, 2] = Z
        return out

    def pixel_to_normalized(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Normalized image coordinates (N, 2) of pixels (N, 2)."""
        p = np.atleast_2d(np.asarray(pixels, dtype=float))
        return np.column_stack([(p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy])

    def normalized_to_pixel(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Pixels (N, 2) of normalized image coordinates (N, 2)."""
        q = np.atleast_2d(np.asarray(xy, dtype=float))
        return np.column_stack([self.fx * q[:, 0] + self.cx, self.fy * q[:, 1] + self.cy])

    def in_image(self, pixels: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether each pixel (N, 2) lies inside the image, at least ``margin`` px from its edge."""
        p = np.atleast_2d(np.asarray(pixels, dtype=float))
        return (
            (p[:, 0] >= -0.5 + margin)
            & (p[:, 0] <= self.width - 0.5 - margin)
            & (p[:, 1] >= -0.5 + margin)
            & (p[:, 1] <= self.height - 0.5 - margin)
        )


#: The wrist camera of the paper (Table 2): 640x480, f = 383.57 px, principal point at the centre.
PAPER_INTRINSICS = Intrinsics(fx=383.57, fy=383.57, cx=320.0, cy=240.0, width=640, height=480)

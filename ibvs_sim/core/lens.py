"""A lens: pinhole intrinsics and OpenCV's Brown-Conrady distortion ``[k1, k2, p1, p2, k3]``.

An *ideal* pixel is where the pinhole camera of the same intrinsics would image a point; the
lens moves it to its *distorted* pixel. With normalized coordinates ``(x, y)`` of the ideal
pixel and ``r^2 = x^2 + y^2`` (OpenCV's model)::

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

MuJoCo renders an ideal pinhole, so a distorted frame is rendered by a wider pinhole camera
(:meth:`Lens.render_intrinsics`) and remapped (:meth:`Lens.remap_maps`): every pixel of the
distorted image reads the render where its ray lands, so the frame has no black border.
Pixels follow OpenCV (the centre of the top-left pixel is (0, 0)).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics

#: Iterations and tolerance (normalized units) of the inverse of the distortion.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)


@dataclass(frozen=True)
class Lens:
    """A camera's intrinsics and lens distortion.

    Attributes:
        intrinsics: The pinhole intrinsics (px) of the ideal pixels.
        distortion: OpenCV's ``(k1, k2, p1, p2, k3)``.
    """

    intrinsics: Intrinsics
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def is_pinhole(self) -> bool:
        """Whether the lens does not distort."""
        return not any(self.distortion)

    @property
    def coeffs(self) -> NDArray[np.float64]:
        """The coefficients as OpenCV takes them (5,)."""
        return np.asarray(self.distortion, dtype=np.float64)

    def distort_normalized(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Distorted pixels (N, 2) of ideal normalized coordinates ``xy`` (N, 2)."""
        q = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        k1, k2, p1, p2, k3 = self.distortion
        x, y = q[:, 0], q[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return self.intrinsics.normalized_to_pixel(np.column_stack([xd, yd]))

    def distort(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Distorted pixels (N, 2) of ideal pixels (N, 2) of this lens's intrinsics."""
        return self.distort_normalized(self.intrinsics.pixel_to_normalized(pixels))

    def normalized(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Ideal normalized coordinates (N, 2) of distorted pixels (N, 2): the rays."""
        p = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
        if self.is_pinhole:
            return self.intrinsics.pixel_to_normalized(p)
        out = cv2.undistortPoints(
            p.reshape(-1, 1, 2), self.intrinsics.K, self.coeffs, criteria=_UNDISTORT_CRITERIA
        )
        return out.reshape(-1, 2)

    def undistort(self, pixels: ArrayLike, to: Intrinsics | None = None) -> NDArray[np.float64]:
        """Ideal pixels (N, 2) of distorted pixels (N, 2), in the intrinsics ``to`` (this
        lens's by default), as ``cv2.undistortPoints`` with ``P = to.K``."""
        return (to or self.intrinsics).normalized_to_pixel(self.normalized(pixels))

    def render_intrinsics(self, margin_px: int = 3) -> Intrinsics:
        """The pinhole camera (same focal lengths) whose image holds every ray of this
        lens's image, with ``margin_px`` to spare on each side (for the interpolation)."""
        return _render_intrinsics(self, margin_px)

    def remap_maps(self, render: Intrinsics) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """``cv2.remap`` maps (H, W) float32: the pixel of a ``render`` (a pinhole image
        from :meth:`render_intrinsics`) that each pixel of the distorted image reads."""
        return _remap_maps(self, render)


@dataclass(frozen=True)
class LensBelief:
    """A camera's true lens and the one its user believes: where points fall in the image,
    and the believed ideal pixels the measurement becomes.

    Attributes:
        true: The camera's intrinsics and lens.
        believed: The intrinsics and lens the image points are undistorted with.
    """

    true: Lens
    believed: Lens

    @property
    def is_exact_pinhole(self) -> bool:
        """Whether the round trip is the identity: no distortion, known exactly."""
        return self.true.is_pinhole and self.believed == self.true

    def image_points(self, points_cv: ArrayLike) -> NDArray[np.float64]:
        """Where points (N, 3) in the OpenCV camera frame (m, in front) fall in the image
        (N, 2): the true intrinsics' projection, moved by the true lens."""
        return self.true.distort(self.true.intrinsics.project(points_cv))

    def undistort(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Image points (N, 2) undistorted with the believed lens, in believed pixels."""
        return self.believed.undistort(pixels)


@functools.lru_cache(maxsize=16)
def _ideal_grid(lens: Lens) -> NDArray[np.float64]:
    """Ideal pixels (H, W, 2) of every pixel centre of the lens's image."""
    K = lens.intrinsics
    u, v = np.meshgrid(np.arange(K.width, dtype=np.float64), np.arange(K.height, dtype=np.float64))
    ideal = lens.undistort(np.column_stack([u.ravel(), v.ravel()]))
    out = ideal.reshape(K.height, K.width, 2)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=16)
def _render_intrinsics(lens: Lens, margin_px: int) -> Intrinsics:
    K = lens.intrinsics
    w, h = K.width, K.height
    ideal = _ideal_grid(lens).reshape(-1, 2)
    lo = np.floor(ideal.min(axis=0)) - margin_px
    hi = np.ceil(ideal.max(axis=0)) + margin_px
    lo = np.minimum(lo, 0.0)  # never smaller than the pinhole image itself
    hi = np.maximum(hi, (w - 1.0, h - 1.0))
    width, height = (int(x) for x in (hi - lo + 1.0))
    return Intrinsics(
        fx=K.fx, fy=K.fy, cx=K.cx - float(lo[0]), cy=K.cy - float(lo[1]), width=width, height=height
    )


@functools.lru_cache(maxsize=16)
def _remap_maps(lens: Lens, render: Intrinsics) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    K = lens.intrinsics
    xy = (_ideal_grid(lens) - (K.cx, K.cy)) / (K.fx, K.fy)  # normalized rays
    map_x = (xy[..., 0] * render.fx + render.cx).astype(np.float32)
    map_y = (xy[..., 1] * render.fy + render.cy).astype(np.float32)
    if not (
        map_x.min() >= 0
        and map_y.min() >= 0
        and map_x.max() <= render.width - 1
        and map_y.max() <= render.height - 1
    ):
        raise ValueError("the render does not hold every ray of the lens's image")
    map_x.setflags(write=False)
    map_y.setflags(write=False)
    return map_x, map_y


def remap_rgb(
    rgb: NDArray,
    maps: tuple[NDArray[np.float32], NDArray[np.float32]],
    dst: NDArray | None = None,
) -> NDArray:
    """The distorted image of a render (bilinear; any dtype OpenCV remaps), written into
    ``dst`` when given (of the maps' shape, ``rgb``'s channels and dtype)."""
    return cv2.remap(
        rgb, maps[0], maps[1], cv2.INTER_LINEAR, dst=dst, borderMode=cv2.BORDER_REPLICATE
    )


def remap_depth(
    depth: NDArray[np.float32], maps: tuple[NDArray[np.float32], NDArray[np.float32]]
) -> NDArray[np.float32]:
    """The distorted depth image of a render's depth: each pixel takes the nearest render
    pixel's depth, so no depth is mixed across a discontinuity."""
    return cv2.remap(depth, maps[0], maps[1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def render_pixels_in_image(lens: Lens, render: Intrinsics) -> NDArray[np.float64]:
    """Where (Hr, Wr, 2) each pixel centre of a ``render`` (a pinhole image from
    :meth:`Lens.render_intrinsics`) lands in the lens's distorted image, px (the forward
    model: the inverse of :meth:`Lens.remap_maps`' reading)."""
    u, v = np.meshgrid(
        np.arange(render.width, dtype=np.float64), np.arange(render.height, dtype=np.float64)
    )
    xy = np.column_stack([(u.ravel() - render.cx) / render.fx, (v.ravel() - render.cy) / render.fy])
    return lens.distort_normalized(xy).reshape(render.height, render.width, 2)


def nearest_pixels(
    maps: tuple[NDArray[np.float32], NDArray[np.float32]],
) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """The render pixel ``(rows, cols)`` (H, W) int32 that :func:`remap_depth` gives each
    pixel of the distorted image (found by remapping images of the row and column indices
    with the same call, so the rounding is OpenCV's)."""
    h = int(np.ceil(maps[1].max())) + 2
    w = int(np.ceil(maps[0].max())) + 2
    rows = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).copy()
    cols = np.broadcast_to(np.arange(w, dtype=np.float32)[None, :], (h, w)).copy()
    return remap_depth(rows, maps).astype(np.int32), remap_depth(cols, maps).astype(np.int32)


def max_displacement_px(lens: Lens) -> float:
    """Largest distance (px) between a pixel of the image and its ideal pixel."""
    K = lens.intrinsics
    u, v = np.meshgrid(np.linspace(0, K.width - 1, 33), np.linspace(0, K.height - 1, 25))
    px = np.column_stack([u.ravel(), v.ravel()])
    d = lens.undistort(px) - px
    return float(math.sqrt(float((d * d).sum(axis=1).max())))


__all__ = [
    "Lens",
    "max_displacement_px",
    "nearest_pixels",
    "remap_depth",
    "remap_rgb",
    "render_pixels_in_image",
]

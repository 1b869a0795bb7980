"""Frame formation: the image a non-ideal camera takes of a scene that moves during the frame.

:class:`FrameFormer` turns a scene over time into one RGB-D frame, in this order:

1. **Renders**: the scene at the frame's subframe instants
   (:func:`~ibvs_sim.sensor.camera.exposure.subframe_times`, one render when the frame spans
   no time), each through a pinhole camera wide enough to hold the lens's rays;
2. **Lens**: each render remapped to the distorted image (RGB bilinear, in linear floats;
   depth nearest, so no depth is mixed across an edge), :mod:`~ibvs_sim.core.lens`;
3. **Exposure and rolling shutter**: each image row the average of the renders over its
   exposure window; each depth row from the render nearest its exposure middle
   (:mod:`~ibvs_sim.sensor.camera.exposure`);
4. **Image noise**: shot and read noise, 8-bit quantization
   (:mod:`~ibvs_sim.sensor.camera.image_noise`);
5. **Depth**: exact (``inf`` where nothing was hit) or stereo (noise, 0 where invalid,
   :mod:`~ibvs_sim.sensor.camera.stereo`).

The scene is given as ``scene_at(t)``: a forwarded ``MjData`` of the scene at simulated
time ``t`` (s); the frame starts (row 0's exposure) at ``t0``. The generator is drawn for the
image noise, then for the depth noise, and not at all by a camera without either.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

import ibvs_sim.sensor.camera.exposure as ex
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.lens import Lens, remap_depth, remap_rgb
from ibvs_sim.sensor.camera.image_noise import add_image_noise, quantize
from ibvs_sim.sensor.camera.stereo import stereo_depth
from ibvs_sim.sensor.camera_config import CameraConfig
from ibvs_sim.sim.render import RgbdRenderer, intrinsics_from_model, model_with_camera

#: The scene at a simulated time (s): a forwarded ``MjData`` (kinematics done).
SceneAt = Callable[[float], mujoco.MjData]


@dataclass(frozen=True)
class FormedFrame:
    """One frame of the camera.

    Attributes:
        rgb: uint8 (H, W, 3), top row first, the lens's (distorted) image.
        depth: float32 (H, W), planar depth (m) registered to ``rgb``; ``inf`` (exact
            model) or 0 (stereo) where invalid.
        t0: Start of row 0's exposure (s).
        frame_time_s: The middle of the middle row's exposure (s).
        times: The instants rendered (s).
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    t0: float
    frame_time_s: float
    times: NDArray[np.float64]


class FrameFormer:
    """Forms a camera's frames from renders of a scene (module docstring).

    Args:
        model: The scene's compiled model (its ``MjData`` is what ``scene_at`` returns).
        camera_name: The camera to render.
        camera: The true camera.
        renderer: A renderer of ``camera_name`` to use when the lens does not distort
            (None: one is made).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_name: str,
        camera: CameraConfig,
        renderer: RgbdRenderer | None = None,
    ) -> None:
        self.camera = camera
        self.intrinsics: Intrinsics = intrinsics_from_model(model, camera_name)
        self.lens = Lens(self.intrinsics, tuple(float(c) for c in camera.distortion))  # type: ignore[arg-type]
        if self.lens.is_pinhole:
            self.render_intrinsics = self.intrinsics
            self.maps = None
            self.renderer = renderer if renderer is not None else RgbdRenderer(model, camera_name)
        else:
            self.render_intrinsics = self.lens.render_intrinsics()
            self.maps = self.lens.remap_maps(self.render_intrinsics)
            wide = model_with_camera(model, camera_name, self.render_intrinsics)
            self.renderer = RgbdRenderer(wide, camera_name)

    def times(self, t0: float, renders: int | None = None) -> NDArray[np.float64]:
        """The instants (s) a frame starting at ``t0`` renders (``renders`` of them;
        ``camera.subframes`` by default, one for a frame that spans no time)."""
        c = self.camera
        if not c.integrates_time:
            return np.array([float(t0)])
        n = c.subframes if renders is None else int(renders)
        return ex.subframe_times(t0, c.exposure_s, c.readout_s, n)

    def frame_time_s(self, t0: float) -> float:
        """The time (s) of the frame starting at ``t0`` (its middle row's exposure middle)."""
        return ex.frame_time_s(t0, self.camera.exposure_s, self.camera.readout_s)

    def form(
        self,
        scene_at: SceneAt,
        t0: float,
        rng: np.random.Generator | None = None,
        renders: int | None = None,
    ) -> FormedFrame:
        """The frame whose first row starts its exposure at ``t0`` (s).

        Args:
            scene_at: The scene at a time (s); called once per render, in time order.
            t0: Start of row 0's exposure (s).
            rng: The generator of the image and depth noise (needed only with noise).
            renders: Renders over the frame (``camera.subframes`` by default; 1 for a
                scene that stands still during the frame).
        """
        return self.renderer.call(lambda: self._form(scene_at, float(t0), rng, renders))

    def _form(
        self,
        scene_at: SceneAt,
        t0: float,
        rng: np.random.Generator | None,
        renders: int | None,
    ) -> FormedFrame:
        c = self.camera
        times = self.times(t0, renders)
        rgbs: list[NDArray] = []
        depths: list[NDArray[np.float32]] = []
        blend = times.size > 1 or c.has_image_noise
        for t in times:
            rgb, depth = self.renderer.render(scene_at(float(t)))
            if self.maps is not None:
                rgb = remap_rgb(rgb.astype(np.float32) if blend else rgb, self.maps)
                depth = remap_depth(depth, self.maps)
            rgbs.append(rgb)
            depths.append(depth)
        H = self.intrinsics.height
        if times.size > 1:
            weights = ex.row_weights(H, c.exposure_s, c.readout_s, times, t0)
            linear: NDArray = ex.integrate_rows(rgbs, weights)
            depth = ex.pick_rows(depths, ex.depth_subframe(H, c.exposure_s, c.readout_s, times, t0))
        else:
            linear, depth = rgbs[0], depths[0]
        if c.has_image_noise:
            if rng is None:
                raise ValueError("a camera with image noise needs a generator")
            rgb_out = add_image_noise(linear, c, rng)
        else:
            rgb_out = linear if linear.dtype == np.uint8 else quantize(linear)
        if c.depth.model == "stereo":
            if rng is None:
                raise ValueError("a stereo depth camera needs a generator")
            depth = stereo_depth(depth, c.depth, self.intrinsics.fx, rng)
        return FormedFrame(rgb_out, depth, t0, self.frame_time_s(t0), times)

    def close(self) -> None:
        """Free the renderer."""
        self.renderer.close()


__all__ = ["FormedFrame", "FrameFormer", "SceneAt"]

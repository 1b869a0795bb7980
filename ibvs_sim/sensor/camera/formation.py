"""Frame formation: the image a non-ideal camera takes of a scene that moves during the frame.

:class:`FrameFormer` turns a scene over time into one RGB-D frame, in this order:

1. **Renders**: the scene at the frame's subframe instants
   (:func:`~ibvs_sim.sensor.camera.exposure.subframe_times`, one render when the frame spans
   no time), each through a pinhole camera wide enough to hold the lens's rays. A render
   draws only the rows that some image row takes from it (a rolling shutter's first and
   last renders give only the first and last rows; :meth:`RgbdRenderer.render_rows`),
   and a render no row takes from is not drawn;
2. **Lens**: each render remapped to the distorted image (RGB bilinear, in linear floats;
   depth nearest, so no depth is mixed across an edge), :mod:`~ibvs_sim.core.lens`;
3. **Exposure and rolling shutter**: each image row the average of the renders over its
   exposure window, a weighted sum of the rows the renders give
   (:mod:`~ibvs_sim.sensor.camera.exposure`); each depth row from the render nearest its
   exposure middle;
4. **Image noise**: shot and read noise, 8-bit quantization
   (:mod:`~ibvs_sim.sensor.camera.image_noise`);
5. **Depth**: exact (``inf`` where nothing was hit) or stereo (noise, 0 where invalid,
   :mod:`~ibvs_sim.sensor.camera.stereo`), computed only where it is read
   (:class:`~ibvs_sim.sensor.camera.depth_frame.FrameDepth`): the renders' depth rows are
   kept as read back, the lens's map and the stereo noise are applied to the pixels read.

The scene is given as ``scene_at(t)``: a forwarded ``MjData`` of the scene at simulated
time ``t`` (s); the frame starts (row 0's exposure) at ``t0``. The generator is drawn for the
image noise, then for the depth noise, and not at all by a camera without either. A camera
with no lens, no exposure or readout, no noise and exact depth renders its frame as
:meth:`RgbdRenderer.render` does (the ideal render, arrays).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

import ibvs_sim.sensor.camera.exposure as ex
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.lens import Lens, nearest_pixels, remap_rgb, render_pixels_in_image
from ibvs_sim.sensor.camera.depth_frame import DepthRows, FrameDepth, StereoNoise
from ibvs_sim.sensor.camera.image_noise import add_image_noise, quantize
from ibvs_sim.sensor.camera.scratch import Scratch
from ibvs_sim.sensor.camera.stereo import noise_key
from ibvs_sim.sensor.camera_config import CameraConfig
from ibvs_sim.sim.render import RgbdRenderer, intrinsics_from_model, model_with_camera

#: The scene at a simulated time (s): a forwarded ``MjData`` (kinematics done).
SceneAt = Callable[[float], mujoco.MjData]


@dataclass(frozen=True)
class FormedFrame:
    """One frame of the camera.

    Attributes:
        rgb: uint8 (H, W, 3), top row first, the lens's (distorted) image.
        depth: Planar depth (H, W), m, registered to ``rgb``; ``inf`` (exact model) or 0
            (stereo) where invalid: a float32 array (the plain camera) or a
            :class:`FrameDepth` computed where read (``np.asarray`` or ``.full()`` gives
            the array).
        t0: Start of row 0's exposure (s).
        frame_time_s: The middle of the middle row's exposure (s).
        times: The instants rendered (s).
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32] | FrameDepth
    t0: float
    frame_time_s: float
    times: NDArray[np.float64]


@dataclass(frozen=True)
class _Render:
    """One render of a frame: which rows it draws and what they give.

    Attributes:
        index: The subframe (its instant in :meth:`FrameFormer.times`).
        rows: The render's rows ``(r0, r1)`` drawn.
        weights: Its weight in each drawn pixel, float32 (r1 - r0, 1, 1) per row (no
            lens) or (r1 - r0, Wr, 3) per pixel; None: it gives no image rows.
        depth_rows: The image rows ``(a, b)`` whose depth it gives (None: none).
    """

    index: int
    rows: tuple[int, int]
    weights: NDArray[np.float32] | None
    depth_rows: tuple[int, int] | None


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
        #: The lens's nearest render pixel of each image pixel (the depth's remap).
        self._nearest = None if self.maps is None else nearest_pixels(self.maps)
        #: A camera that renders as the ideal one (no lens, time, noise or depth model).
        self._plain = (
            self.maps is None
            and not camera.integrates_time
            and not camera.has_image_noise
            and camera.depth.model == "exact"
        )
        self._plans: dict[int, list[_Render]] = {}
        self._scratch = Scratch()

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
            scene_at: The scene at a time (s); called once per render drawn, in time order.
            t0: Start of row 0's exposure (s).
            rng: The generator of the image and depth noise (needed only with noise).
            renders: Renders over the frame (``camera.subframes`` by default; 1 for a
                scene that stands still during the frame).
        """
        return self.renderer.call(lambda: self._form(scene_at, float(t0), rng, renders))

    def plan(self, n: int) -> list[_Render]:
        """The renders drawn for a frame of ``n`` subframes (the same for every frame:
        the weights depend on the times only relative to the frame's start)."""
        plan = self._plans.get(n)
        if plan is None:
            plan = self._plans[n] = self._make_plan(n)
        return plan

    def _make_plan(self, n: int) -> list[_Render]:
        c = self.camera
        H = self.intrinsics.height
        times = self.times(0.0, n) if n > 1 else np.zeros(1)
        timing = (H, c.exposure_s, c.readout_s, times, 0.0)
        depth_index = ex.depth_subframe(*timing) if n > 1 else np.zeros(H, dtype=np.int64)
        depth_spans = ex.row_spans(depth_index[:, None] == np.arange(n)[None, :])
        if self.maps is None:
            # a render row is an image row: its weights are the row's
            read = (0, H)
            weights = ex.row_weights(*timing) if n > 1 else np.ones((H, 1))
        else:
            # each render pixel weighted at the image row where the lens puts it
            ys = self.maps[1]
            read = (int(np.floor(ys.min())), min(self.renderer.height, int(np.floor(ys.max())) + 2))
            rows_in_image = render_pixels_in_image(self.lens, self.render_intrinsics)[..., 1]
            at = rows_in_image[read[0] : read[1]]
            weights = ex.weights_at_rows(at, *timing).reshape(*at.shape, n)
        out: list[_Render] = []
        for k in range(n):
            drawn = np.flatnonzero((weights[..., k] > 0.0).reshape(weights.shape[0], -1).any(1))
            needed = []
            if drawn.size:
                needed.append((read[0] + int(drawn[0]), read[0] + int(drawn[-1]) + 1))
            dspan = depth_spans[k]
            if dspan is not None:
                if self._nearest is None:
                    needed.append(dspan)
                else:
                    rows = self._nearest[0][dspan[0] : dspan[1]]
                    needed.append((int(rows.min()), int(rows.max()) + 1))
            if not needed:
                continue
            r0, r1 = min(r[0] for r in needed), max(r[1] for r in needed)
            w = None
            if drawn.size:
                # the weights of the drawn rows; 0 on those outside the rows the lens reads
                w = np.zeros(
                    (r1 - r0, 1, 1) if self.maps is None else (r1 - r0, weights.shape[1], 3),
                    dtype=np.float32,
                )
                lo, hi = max(r0, read[0]), min(r1, read[1])
                wk = weights[lo - read[0] : hi - read[0], ..., k]
                w[lo - r0 : hi - r0] = wk[:, None, None] if self.maps is None else wk[..., None]
            out.append(_Render(k, (r0, r1), w, dspan))
        return out

    def _form(
        self,
        scene_at: SceneAt,
        t0: float,
        rng: np.random.Generator | None,
        renders: int | None,
    ) -> FormedFrame:
        c = self.camera
        times = self.times(t0, renders)
        if self._plain:
            rgb, depth = self.renderer.render(scene_at(float(times[0])))
            return FormedFrame(rgb, depth, t0, self.frame_time_s(t0), times)
        if (c.has_image_noise or c.depth.model == "stereo") and rng is None:
            raise ValueError("a camera with image or depth noise needs a generator")
        H, W = self.intrinsics.height, self.intrinsics.width
        Hr, Wr = self.renderer.height, self.renderer.width
        blend = times.size > 1 or c.has_image_noise
        scratch = self._scratch
        if blend:  # the weighted sum of the renders, in the render's pixels
            summed = scratch.get("summed", (Hr, Wr, 3))
            summed.fill(0.0)
            term_all = scratch.get("term", (Hr, Wr, 3))
        rgb_out: NDArray[np.uint8] | None = None
        depth_rows: list[DepthRows] = []
        for r in self.plan(times.size):
            (r0, r1), weights = r.rows, r.weights
            rgb, zband = self.renderer.render_rows(
                scene_at(float(times[r.index])), r0, r1, depth=r.depth_rows is not None
            )
            if zband is not None and r.depth_rows is not None:
                depth_rows.append(DepthRows(*r.depth_rows, zband, r0))
            if weights is None:
                continue
            if not blend:  # one render, no noise: the 8-bit image remapped as it is
                if self.maps is None:
                    rgb_out = rgb
                else:
                    maps = (self.maps[0], self.maps[1] - np.float32(r0))
                    rgb_out = remap_rgb(rgb, maps)
                continue
            term = np.multiply(rgb, weights, out=term_all[: r1 - r0])
            summed[r0:r1] += term
        if blend:
            if self.maps is None:
                linear = summed
            else:
                linear = remap_rgb(summed, self.maps, scratch.get("linear", (H, W, 3)))
            if c.has_image_noise:
                rgb_out = add_image_noise(linear, c, rng, scratch)  # type: ignore[arg-type]
            else:
                rgb_out = quantize(linear, scratch)
        stereo = None
        if c.depth.model == "stereo":
            stereo = StereoNoise(c.depth, self.intrinsics.fx, noise_key(rng))  # type: ignore[arg-type]
        depth = FrameDepth((H, W), depth_rows, self._nearest, stereo)
        return FormedFrame(rgb_out, depth, t0, self.frame_time_s(t0), times)  # type: ignore[arg-type]

    def close(self) -> None:
        """Free the renderer."""
        self.renderer.close()


__all__ = ["FormedFrame", "FrameFormer", "SceneAt"]

"""Offscreen RGB-D rendering of a MuJoCo camera in one pass.

Images are top row first. RGB is uint8 (H, W, 3); depth is float32 (H, W), metric planar
depth (the camera-frame Z of the surface, m), ``inf`` where nothing was hit. Shadows and
reflections are off (they cost 5x and add nothing to the corner features).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.camera import Intrinsics
from ibvs_sim.errors import ConfigError, RenderBackendError
from ibvs_sim.frames import T_world_cv_from_mjcam
from ibvs_sim.sim.backend import GL_HELP, create_gl_context

#: Id of the process that created this process's first GL context (inherited by a fork).
_GL_PID: int | None = None
#: GL objects a forked child inherited: kept alive, never freed (their owner is the parent).
_INHERITED: list[object] = []

FORK_HELP = (
    "this process was forked from one that had already rendered, and EGL cannot create a "
    "context in such a child (it hangs); start worker processes with the 'forkserver' or "
    "'spawn' method, or fork before the first frame is rendered"
)


def intrinsics_from_model(model: mujoco.MjModel, camera: str) -> Intrinsics:
    """Read a camera's pinhole intrinsics back from the compiled model.

    MuJoCo stores ``cam_intrinsic = [fx, fy, cx, cy]`` in sensor units (m) with the
    principal point as an offset from the sensor centre, in pixel-corner coordinates;
    this converts to OpenCV pixels (centre of the top-left pixel at 0).
    """
    cid = model.camera(camera).id
    w, h = (int(x) for x in model.cam_resolution[cid])
    sw, sh = model.cam_sensorsize[cid]
    if sw <= 0 or sh <= 0:
        raise ConfigError(f"camera {camera!r} has no sensorsize; intrinsics are undefined")
    fxl, fyl, cxl, cyl = model.cam_intrinsic[cid]
    su, sv = w / sw, h / sh
    return Intrinsics(
        fx=float(fxl * su),
        fy=float(fyl * sv),
        cx=float(w / 2 - cxl * su - 0.5),
        cy=float(h / 2 - cyl * sv - 0.5),
        width=w,
        height=h,
    )


class ZBufferDepth:
    """Metric planar depth of one rendered frame, converted from the z-buffer where read.

    Indexing with integer pixel arrays ``depth[v, u]`` (top row first) converts only those
    pixels; :meth:`full` (or ``np.asarray(depth)``) converts the whole image once. Both
    give exactly the values of :meth:`RgbdRenderer.render` (float32 m, ``inf`` where
    nothing was hit).

    Args:
        zbuf: The window-depth buffer as read from GL (bottom row first), float32 (H, W);
            kept, not copied.
        c, d: The renderer's reverse-Z constants: depth = d / (z + c).
    """

    def __init__(self, zbuf: NDArray[np.float32], c: float, d: float) -> None:
        self._zbuf = zbuf
        self._c = c
        self._d = d
        self._full: NDArray[np.float32] | None = None
        self.shape: tuple[int, int] = (int(zbuf.shape[0]), int(zbuf.shape[1]))
        self.dtype = np.dtype(np.float32)

    def _convert(self, z32: NDArray[np.float32]) -> NDArray[np.float32]:
        z = z32.astype(np.float64)
        with np.errstate(divide="ignore"):
            depth = (self._d / (z + self._c)).astype(np.float32)
        depth[z <= 0.0] = np.inf
        return depth

    def full(self) -> NDArray[np.float32]:
        """The whole depth image (H, W), float32 m, top row first (converted once)."""
        if self._full is None:
            self._full = self._convert(np.flipud(self._zbuf))
        return self._full

    def __array__(self, dtype: object = None, copy: bool | None = None) -> NDArray:
        out = self.full()
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, index: object) -> NDArray[np.float32]:
        if self._full is None and isinstance(index, tuple) and len(index) == 2:
            v, u = (np.asarray(i) for i in index)
            h, w = self.shape
            if (
                v.dtype.kind in "iu"
                and u.dtype.kind in "iu"
                and v.size
                and u.size
                and v.min() >= 0
                and v.max() < h
                and u.min() >= 0
                and u.max() < w
            ):
                return self._convert(self._zbuf[h - 1 - v, u])
        return self.full()[index]


class RgbdRenderer:
    """Renders one MuJoCo camera to RGB and metric depth in a single GL pass.

    The GL context is created at the first :meth:`render`, in the process that renders
    (so objects that own a renderer can be built in a parent that forks workers).

    Args:
        model: Compiled model; its offscreen buffer must be at least the camera's resolution.
        camera: Name of the camera to render.

    Raises:
        RenderBackendError: No usable GL backend (message says how to get one).
    """

    #: Number of renderers whose GL context is alive in this process (a leak check).
    live_contexts: int = 0

    def __init__(self, model: mujoco.MjModel, camera: str) -> None:
        self.model = model
        self.camera_name = camera
        self.cam_id = model.camera(camera).id
        self.intrinsics = intrinsics_from_model(model, camera)
        self.width, self.height = self.intrinsics.width, self.intrinsics.height
        self._gl = None
        self._ctx = None
        self._pid = os.getpid()
        self._closed = False
        from mujoco import gl_context

        if getattr(gl_context, "GLContext", None) is None:
            raise RenderBackendError(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {GL_HELP}")
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        extent = model.stat.extent
        znear = np.float32(model.vis.map.znear * extent)
        zfar = np.float32(model.vis.map.zfar * extent)
        # Reverse-Z perspective mapping, as in mujoco.Renderer.
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        self._c = float(np.float32(-0.5) * c - np.float32(0.5))
        self._d = float(np.float32(-0.5) * d)

    @property
    def has_context(self) -> bool:
        """Whether the GL context exists (it is created by the first :meth:`render`)."""
        return self._ctx is not None

    def _open_context(self) -> None:
        """Create the GL context, in the process that renders.

        Deferred to the first frame so that building a renderer (or a loop, or an
        environment that owns one) touches no GL state: a process may build one and then
        fork workers that each render with their own context.
        """
        global _GL_PID
        if _GL_PID is not None and os.getpid() != _GL_PID:
            self.close()
            raise RenderBackendError(FORK_HELP)
        model = self.model
        # a failed context is never left to MuJoCo's noisy finalizer (sim.backend)
        self._gl = create_gl_context(self.width, self.height)
        try:
            self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as exc:  # a context without GL functions fails here
            self.close()
            raise RenderBackendError(
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed ({exc}); {GL_HELP}"
            ) from None
        RgbdRenderer.live_contexts += 1
        self._pid = os.getpid()
        _GL_PID = self._pid if _GL_PID is None else _GL_PID
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.cam_id

    def render(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """Render the camera for the (forwarded) state in ``data``.

        Returns:
            ``(rgb, depth)``: uint8 (H, W, 3) and float32 (H, W) metres, top row first.
        """
        rgb, depth = self.render_lazy(data)
        return rgb, depth.full()

    def render_lazy(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8], ZBufferDepth]:
        """Render like :meth:`render`, but convert depth only where it is read.

        Returns:
            ``(rgb, depth)``: uint8 (H, W, 3), and a :class:`ZBufferDepth` that gives the
            same metric depths as :meth:`render` (``depth[v, u]``, ``depth.full()``).
        """
        self._draw(data, self._rect)
        zbuf = np.empty((self.height, self.width), dtype=np.float32)  # owned by the frame
        mujoco.mjr_readPixels(self._rgb, zbuf, self._rect, self._ctx)
        rgb = np.flipud(self._rgb).copy()
        return rgb, ZBufferDepth(zbuf, self._c, self._d)

    def render_rgb(self, data: mujoco.MjData, scale: float = 1.0) -> NDArray[np.uint8]:
        """The RGB image alone (no depth read back), optionally at a smaller size.

        Args:
            data: Forwarded simulator state.
            scale: Image size relative to the camera's resolution, in (0, 1] (the same
                view: the viewport keeps the aspect ratio).

        Returns:
            uint8 (round(H scale), round(W scale), 3), top row first.
        """
        if not 0.0 < scale <= 1.0:
            raise ConfigError(f"scale={scale!r} must be in (0, 1]")
        w, h = round(self.width * scale), round(self.height * scale)
        rect = mujoco.MjrRect(0, 0, w, h)
        self._draw(data, rect)
        rgb = np.empty((h, w, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, self._ctx)
        return np.flipud(rgb).copy()

    def _draw(self, data: mujoco.MjData, rect: mujoco.MjrRect) -> None:
        """Render the scene of ``data`` into ``rect`` of the offscreen buffer."""
        if self._closed:
            raise RuntimeError("renderer is closed")
        if self._ctx is None:
            self._open_context()
        elif self._pid != os.getpid():  # a context inherited through fork is unusable
            raise RenderBackendError(FORK_HELP)
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(rect, self._scene, self._ctx)

    def T_world_cam(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """Pose (4, 4) of the OpenCV camera frame in the world for the state in ``data``."""
        return T_world_cv_from_mjcam(data.cam_xpos[self.cam_id], data.cam_xmat[self.cam_id])

    def close(self) -> None:
        """Free the GL resources (idempotent); a closed renderer renders no more."""
        self._closed = True
        if self._pid != os.getpid() and (self._ctx is not None or self._gl is not None):
            # inherited through fork: the parent owns it, and freeing it here could hang
            _INHERITED.append((self._gl, self._ctx))
            if self._ctx is not None:
                RgbdRenderer.live_contexts -= 1
            self._gl = self._ctx = None
            return
        if self._ctx is not None:
            if self._gl is not None:
                self._gl.make_current()
            self._ctx.free()
            self._ctx = None
            RgbdRenderer.live_contexts -= 1
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> RgbdRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # At interpreter shutdown the GL library (and module globals) may already be gone;
        # nothing to report then.
        try:  # noqa: SIM105 (contextlib may be gone too)
            self.close()
        except Exception:
            pass

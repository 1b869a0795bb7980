"""Offscreen RGB-D rendering of a MuJoCo camera in one pass.

Images are top row first. RGB is uint8 (H, W, 3); depth is float32 (H, W), metric planar
depth (the camera-frame Z of the surface, m), ``inf`` where nothing was hit. Shadows and
reflections are off (they cost 5x and add nothing to the corner features).
"""

from __future__ import annotations

import atexit
import contextlib
import copy
import os
import threading
import weakref
from collections.abc import Callable
from concurrent.futures import Future, wait
from typing import Any, TypeVar

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError, RenderBackendError
from ibvs_sim.core.frames import T_world_cv_from_mjcam
from ibvs_sim.sim.backend import GL_HELP, create_gl_context
from ibvs_sim.sim.gl_thread import GLThread, run_now
from ibvs_sim.sim.zbuffer import Box, ZBufferDepth, ZReader
from ibvs_sim.utils.closing import ClosesOnExit

__all__ = [
    "FORK_HELP",
    "RgbdRenderer",
    "ZBufferDepth",
    "intrinsics_from_model",
    "model_with_camera",
]

#: Id of the process that created this process's first GL context (inherited by a fork).
_GL_PID: int | None = None
#: GL objects a forked child inherited: kept alive, never freed (their owner is the parent).
_INHERITED: list[object] = []

T = TypeVar("T")
#: Contexts closed in a thread they are not current in: (owning thread id, GL, MjrContext).
_DEFERRED: list[tuple[int, Any, Any]] = []
#: Renderers with a GL context, closed at exit: while GL threads still run, and before the
#: interpreter's teardown, where a finalizer could free a context after its GL library.
_LIVE: weakref.WeakSet[RgbdRenderer] = weakref.WeakSet()

FORK_HELP = (
    "this process was forked from one that had already rendered, and EGL cannot create a "
    "context in such a child (it hangs); start worker processes with the 'forkserver' or "
    "'spawn' method, or fork before the first frame is rendered"
)


@atexit.register
def _close_live_renderers() -> None:
    """Free every context still open (atexit runs while daemon threads still do)."""
    for renderer in list(_LIVE):
        with contextlib.suppress(Exception):
            renderer.close()
    _free_deferred()


def _free_deferred() -> None:
    """Free the contexts closed in a thread other than theirs that this thread owns."""
    me = threading.get_ident()
    mine = [item for item in _DEFERRED if item[0] == me]
    for item in mine:
        _DEFERRED.remove(item)
        _, gl, ctx = item
        with contextlib.suppress(Exception):
            gl.make_current()
            if ctx is not None:
                ctx.free()
            gl.free()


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


def model_with_camera(model: mujoco.MjModel, camera: str, intrinsics: Intrinsics) -> mujoco.MjModel:
    """A copy of ``model`` whose camera ``camera`` has other pinhole ``intrinsics`` (e.g. a
    wider view to remap through a lens); its offscreen buffer is grown to fit. The copy
    renders the states of ``model``'s ``MjData`` (the same bodies and cameras).
    """
    out = copy.deepcopy(model)
    cid = out.camera(camera).id
    w, h = intrinsics.width, intrinsics.height
    # A sensor of 1 mm per pixel, as add_pinhole_camera sets it (intrinsics_from_model).
    out.cam_resolution[cid] = (w, h)
    out.cam_sensorsize[cid] = (w * 1e-3, h * 1e-3)
    out.cam_intrinsic[cid] = (
        intrinsics.fx * 1e-3,
        intrinsics.fy * 1e-3,
        (w / 2 - 0.5 - intrinsics.cx) * 1e-3,
        (h / 2 - 0.5 - intrinsics.cy) * 1e-3,
    )
    out.vis.global_.offwidth = max(int(out.vis.global_.offwidth), w)
    out.vis.global_.offheight = max(int(out.vis.global_.offheight), h)
    return out


class RgbdRenderer(ClosesOnExit):
    """Renders one MuJoCo camera to RGB and metric depth in a single GL pass.

    The GL context is created at the first :meth:`render`, in the process that renders
    (so objects that own a renderer can be built in a parent that forks workers), current
    in the calling thread, or on a thread of the renderer's own (``open(threaded=True)``)
    that then makes every GL call, so that frames can render while the caller works.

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
        self._pending: weakref.ref[ZBufferDepth] | None = None
        #: The thread that runs every GL call (made with the context), and the frame in
        #: flight there (see :meth:`submit`).
        self._worker: GLThread | None = None
        self._inflight: Future[object] | None = None
        self._gl_thread_id: int | None = None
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

    @property
    def gl_thread_id(self) -> int | None:
        """Id of the thread that runs this renderer's GL calls (None before the context)."""
        return self._gl_thread_id

    def open(self, threaded: bool = False) -> None:
        """Create the GL context now, in this process, if it does not exist yet (the
        first :meth:`render` would; a timed loop opens it before it starts its clock).

        Args:
            threaded: Make the context on a thread of this renderer's own that then runs
                all its GL calls, so that :meth:`submit` renders while the caller works
                (each call then hands over to that thread: about 0.1 ms). Otherwise the
                context is current in the calling thread, which must make every call.
        """
        if self._ctx is None:
            self._open_context(threaded)

    def _open_context(self, threaded: bool = False) -> None:
        """Create the GL context, in the process that renders (see :meth:`open`).

        Deferred to the first frame so that building a renderer (or a loop, or an
        environment that owns one) touches no GL state: a process may build one and then
        fork workers that each render with their own context.
        """
        if _GL_PID is not None and os.getpid() != _GL_PID:
            self.close()
            raise RenderBackendError(FORK_HELP)
        if threaded:
            worker = GLThread(f"gl-{self.camera_name}")
            try:
                worker.call(self._open_gl)
            except BaseException:
                worker.stop()
                raise
            self._worker = worker
            self._gl_thread_id = worker.ident
        else:
            self._open_gl()
            self._gl_thread_id = threading.get_ident()
        _LIVE.add(self)
        model = self.model
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.cam_id

    def _open_gl(self) -> None:
        """The GL part of :meth:`_open_context` (on the GL thread)."""
        global _GL_PID
        # a failed context is never left to MuJoCo's noisy finalizer (sim.backend)
        self._gl = create_gl_context(self.width, self.height)
        try:
            self._ctx = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as exc:  # a context without GL functions fails here
            self._closed = True
            self._close_gl()
            raise RenderBackendError(
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed ({exc}); {GL_HELP}"
            ) from None
        RgbdRenderer.live_contexts += 1
        self._pid = os.getpid()
        _GL_PID = self._pid if _GL_PID is None else _GL_PID
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR

    def render(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """Render the camera for the (forwarded) state in ``data``.

        Returns:
            ``(rgb, depth)``: uint8 (H, W, 3) and float32 (H, W) metres, top row first.
        """
        self._prepare(data)
        return self._on_gl(self._render_gl)

    def _render_gl(self) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        self._draw_gl(self._rect)
        zbuf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(self._rgb, zbuf, self._rect, self._ctx)
        return np.flipud(self._rgb).copy(), ZBufferDepth(zbuf, self._c, self._d).full()

    def render_lazy(self, data: mujoco.MjData) -> tuple[NDArray[np.uint8], ZBufferDepth]:
        """Render like :meth:`render`, but read back and convert depth only where it is read.

        The depth is read back from GL where it is first indexed (or prefetched); before
        this renderer draws its next frame (or closes) a frame's depth that is still
        referenced is read back in full, so it stays valid.

        Returns:
            ``(rgb, depth)``: uint8 (H, W, 3), and a :class:`ZBufferDepth` that gives the
            same metric depths as :meth:`render` (``depth[v, u]``, ``depth.full()``).
        """
        self._prepare(data)
        return self._on_gl(self._render_lazy_gl)

    def call(self, fn: Callable[[], T]) -> T:
        """Run ``fn()`` where this renderer's context is current (on its GL thread, if it
        was opened ``threaded``; the context is created first if need be) and return its
        result: this renderer's calls inside ``fn`` then need no hand-over each."""
        if self._closed:
            raise RuntimeError("renderer is closed")
        if self._ctx is None:
            self._open_context()
        elif self._pid != os.getpid():
            raise RenderBackendError(FORK_HELP)
        return self._on_gl(fn)

    def submit(self, data: mujoco.MjData) -> Future[tuple[NDArray[np.uint8], ZBufferDepth]]:
        """Start rendering ``data`` and return at once: the frame renders on the GL thread
        (opened ``threaded``; otherwise it is rendered now and the future is done).

        The scene is taken from ``data`` now, in the calling thread, so ``data`` may change
        as soon as this returns. The frame's whole z-buffer is read back with its RGB (a
        read-back costs the same for any size), so its depth stays valid whatever this
        renderer draws next, and is converted to metres only where it is read. The next
        call that renders waits until this frame is done.

        Returns:
            A future of ``(rgb, depth)`` as :meth:`render_lazy` gives them.
        """
        self._prepare(data)
        if self._worker is None:  # no thread to render on: rendered now
            return run_now(self._render_detached_gl)
        fut = self._worker.submit(self._render_detached_gl)
        self._inflight = fut
        return fut

    def _on_gl(self, fn: Callable[[], T]) -> T:
        """Run ``fn()`` where this renderer's context is current."""
        worker = self._worker
        if worker is not None:
            return worker.call(fn)
        if _DEFERRED:
            _free_deferred()
        return fn()

    def _render_detached_gl(self) -> tuple[NDArray[np.uint8], ZBufferDepth]:
        self._draw_gl(self._rect)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        zbuf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(rgb, zbuf, self._rect, self._ctx)
        return np.flipud(rgb).copy(), ZBufferDepth(zbuf, self._c, self._d)

    def _render_lazy_gl(self) -> tuple[NDArray[np.uint8], ZBufferDepth]:
        self._draw_gl(self._rect)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        rgb = np.flipud(self._rgb).copy()
        depth = ZBufferDepth(
            None, self._c, self._d, shape=(self.height, self.width), reader=self._zbuffer_reader()
        )
        self._pending = weakref.ref(depth)
        return rgb, depth

    def _zbuffer_reader(self) -> ZReader:
        """A read-back function for the current frame that does not keep ``self`` alive."""
        ref = weakref.ref(self)

        def read(box: Box) -> NDArray[np.float32]:
            renderer = ref()
            if renderer is None:  # its close() detaches every frame first
                raise RuntimeError("the renderer of this frame is gone")
            return renderer._read_zbuffer(box)

        return read

    def _read_zbuffer(self, box: Box) -> NDArray[np.float32]:
        """The window-depth buffer of ``box`` of the frame last drawn, bottom row first."""
        if self._pid != os.getpid():
            raise RenderBackendError(FORK_HELP)
        if self._ctx is None or self._gl is None:
            # close() reads pending frames first
            raise RuntimeError("renderer is closed")

        def read() -> NDArray[np.float32]:
            v0, v1, u0, u1 = box
            out = np.empty((v1 - v0, u1 - u0), dtype=np.float32)
            self._gl.make_current()  # type: ignore[union-attr]
            rect = mujoco.MjrRect(u0, self.height - v1, u1 - u0, v1 - v0)
            mujoco.mjr_readPixels(None, out, rect, self._ctx)
            return out

        return self._on_gl(read)

    def _detach_pending(self) -> None:
        """Read back in full the last lazy frame's depth if anything still holds it."""
        depth = self._pending() if self._pending is not None else None
        self._pending = None
        if depth is not None:
            depth.detach(self._read_zbuffer)

    def render_rows(
        self, data: mujoco.MjData, v0: int, v1: int, depth: bool = True
    ) -> tuple[NDArray[np.uint8], ZBufferDepth | None]:
        """Render only the image rows ``v0 <= v < v1`` (top row 0) of the camera's view.

        The frustum is cut to those rows (the same projection: the pixel centres are those
        of the full image), so a band costs about its share of a full frame. Its pixels
        equal the full render's rows but for a rare 1-level difference where an edge
        falls on a pixel centre (the projection is rounded differently).

        Args:
            data: Forwarded simulator state.
            v0: First row.
            v1: Row after the last (``0 <= v0 < v1 <= height``).
            depth: Read the band's depth back too.

        Returns:
            ``(rgb, depth)``: uint8 (v1 - v0, W, 3) top row first, and the band's depth
            (a :class:`ZBufferDepth` of shape (v1 - v0, W), read back, converted where
            read) or None.
        """
        if not 0 <= v0 < v1 <= self.height:
            raise ValueError(f"rows {v0}:{v1} are not inside the image's {self.height}")
        self._prepare(data)
        return self._on_gl(lambda: self._render_rows_gl(v0, v1, depth))

    def _render_rows_gl(
        self, v0: int, v1: int, depth: bool
    ) -> tuple[NDArray[np.uint8], ZBufferDepth | None]:
        h, w = v1 - v0, self.width
        if h < self.height:  # the whole image: the frustum as it is
            for cam in self._scene.camera:  # both eyes of a stereo scene
                # mjr_render sets left and right from the viewport's aspect: unchanged here
                top, bottom = cam.frustum_top, cam.frustum_bottom
                step = (top - bottom) / self.height
                cam.frustum_top = top - v0 * step
                cam.frustum_bottom = top - v1 * step
        rect = mujoco.MjrRect(0, 0, w, h)
        self._draw_gl(rect)
        rgb = np.empty((h, w, 3), dtype=np.uint8)
        zbuf = np.empty((h, w), dtype=np.float32) if depth else None
        mujoco.mjr_readPixels(rgb, zbuf, rect, self._ctx)
        band = None if zbuf is None else ZBufferDepth(zbuf, self._c, self._d)
        return np.flipud(rgb).copy(), band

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

        def draw() -> NDArray[np.uint8]:
            self._draw_gl(rect)
            rgb = np.empty((h, w, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(rgb, None, rect, self._ctx)
            return np.flipud(rgb).copy()

        self._prepare(data)
        return self._on_gl(draw)

    def _prepare(self, data: mujoco.MjData) -> None:
        """The caller's part of a frame: checks, the context, and the scene of ``data``
        (after the frame in flight, if any, is done with the scene)."""
        if self._closed:
            raise RuntimeError("renderer is closed")
        if self._ctx is None:
            self._open_context()
        elif self._pid != os.getpid():  # a context inherited through fork is unusable
            raise RenderBackendError(FORK_HELP)
        fut, self._inflight = self._inflight, None
        if fut is not None and self._worker is not None and not self._worker.on_thread():
            wait([fut])
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )

    def _draw_gl(self, rect: mujoco.MjrRect) -> None:
        """Draw the prepared scene into ``rect`` of the offscreen buffer (on the GL thread)."""
        self._detach_pending()
        self._gl.make_current()  # type: ignore[union-attr]
        mujoco.mjr_render(rect, self._scene, self._ctx)

    def T_world_cam(self, data: mujoco.MjData) -> NDArray[np.float64]:
        """Pose (4, 4) of the OpenCV camera frame in the world for the state in ``data``."""
        return T_world_cv_from_mjcam(data.cam_xpos[self.cam_id], data.cam_xmat[self.cam_id])

    def close(self) -> None:
        """Free the GL resources (idempotent); a closed renderer renders no more. A frame
        still in flight is finished first (its future keeps its result)."""
        self._closed = True
        self._inflight = None
        if self._pid != os.getpid() and (self._ctx is not None or self._gl is not None):
            # inherited through fork: the parent owns it, and freeing it here could hang
            # (and the parent's GL thread does not exist here)
            _INHERITED.append((self._gl, self._ctx, self._worker))
            if self._ctx is not None:
                RgbdRenderer.live_contexts -= 1
            self._gl = self._ctx = self._worker = None
            return
        worker = self._worker
        if worker is None:
            owner = self._gl_thread_id
            if owner is not None and owner != threading.get_ident() and self._gl is not None:
                # e.g. collected in another renderer's GL thread, where another context is
                # current: freed by the thread that owns it, at its next GL call
                _DEFERRED.append((owner, self._gl, self._ctx))
                if self._ctx is not None:
                    RgbdRenderer.live_contexts -= 1
                self._gl = self._ctx = None
                return
            self._close_gl()
            return
        try:
            worker.call(self._close_gl)
        finally:
            self._worker = None
            worker.stop()

    def _close_gl(self) -> None:
        """Free the context and its GL objects (on the GL thread)."""
        if self._ctx is not None:
            self._detach_pending()
            if self._gl is not None:
                self._gl.make_current()
            self._ctx.free()
            self._ctx = None
            RgbdRenderer.live_contexts -= 1
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:
        # At interpreter shutdown the GL library (and module globals) may already be gone;
        # nothing to report then.
        try:  # noqa: SIM105 (contextlib may be gone too)
            self.close()
        except Exception:
            pass

"""Import MuJoCo with its GL backend, turning a broken backend into one actionable error.

MuJoCo loads the GL backend named by ``MUJOCO_GL`` while it is imported. How a broken
backend shows depends on PyOpenGL: with 3.1.x an unknown name raises RuntimeError and a
backend whose system library is missing (e.g. osmesa) fails inside PyOpenGL at import;
with 4.0 the platform library is bound lazily, so the import succeeds and the failure
comes with the first GL call. :func:`check_backend` makes both look the same (one
:class:`~ibvs_sim.core.errors.RenderBackendError`), and :func:`create_gl_context` builds a
context so that a failed one is never left to MuJoCo's finalizer (which, on a half-made
context, raises ``AttributeError`` at interpreter exit).
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

from ibvs_sim.core.errors import RenderBackendError

GL_HELP = (
    "offscreen rendering needs an OpenGL backend: set MUJOCO_GL=egl and install the EGL "
    "runtime (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri)"
)

try:
    import mujoco  # noqa: F401
except (ImportError, RuntimeError, AttributeError, OSError) as _exc:
    if isinstance(_exc, ModuleNotFoundError) and _exc.name == "mujoco":
        raise
    raise RenderBackendError(
        f"importing mujoco with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed "
        f"({type(_exc).__name__}: {_exc}); {GL_HELP}"
    ) from _exc

#: The PyOpenGL entry point that each headless backend needs, checked without a context.
_ENTRY_POINTS: dict[str, tuple[str, str]] = {
    "egl": ("OpenGL.EGL", "eglGetDisplay"),
    "osmesa": ("OpenGL.osmesa", "OSMesaCreateContextExt"),
}


def _backend_name() -> str:
    return os.environ.get("MUJOCO_GL", "").strip().lower()


def check_backend() -> None:
    """Raise if the selected headless backend's system library cannot be loaded.

    Cheap (no context is created): it asks PyOpenGL whether the backend's context
    creation function is bound. Backends other than ``egl`` and ``osmesa`` are left to
    the first render.

    Raises:
        RenderBackendError: The backend's library is missing (message says how to fix it).
    """
    name = _backend_name()
    if name not in _ENTRY_POINTS:
        return
    module_name, function = _ENTRY_POINTS[name]
    try:
        import importlib

        bound = bool(getattr(importlib.import_module(module_name), function))
    except Exception as exc:  # a missing library fails in several ways across versions
        raise RenderBackendError(
            f"MUJOCO_GL={name!r}: loading {module_name} failed ({type(exc).__name__}: {exc}); "
            f"{GL_HELP}"
        ) from exc
    if not bound:
        raise RenderBackendError(
            f"MUJOCO_GL={name!r}: the system library providing {function} was not found; {GL_HELP}"
        )


def create_gl_context(width: int, height: int) -> Any:
    """A current MuJoCo ``GLContext`` of at least ``width`` x ``height`` pixels.

    The context object is made with its handle preset to ``None`` before its constructor
    runs, so when construction fails its finalizer finds nothing to free and stays quiet.

    Raises:
        RenderBackendError: No usable GL backend (message says how to get one).
    """
    from mujoco import gl_context

    cls = getattr(gl_context, "GLContext", None)
    if cls is None:
        raise RenderBackendError(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {GL_HELP}")
    ctx = cls.__new__(cls)
    ctx._context = None  # what every MuJoCo backend's free() tests first
    ctx._buffer = None
    try:
        ctx.__init__(width, height)
        ctx.make_current()
    except Exception as exc:  # any GL/EGL failure becomes one actionable message
        _free_quietly(ctx)
        raise RenderBackendError(
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed ({exc}); {GL_HELP}"
        ) from None
    return ctx


def _free_quietly(ctx: Any) -> None:
    """Free a (possibly half-made) context and disarm its finalizer."""
    with contextlib.suppress(Exception):  # a half-made context may fail to free
        ctx.free()
    ctx._context = None

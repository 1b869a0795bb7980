"""Import MuJoCo with its GL backend, turning a broken backend into one actionable error.

MuJoCo loads the GL backend named by ``MUJOCO_GL`` while it is imported: an unknown name
raises RuntimeError, a backend whose system library is missing (e.g. osmesa) fails inside
PyOpenGL. Either way the fix is the same, so the error says it.
"""

from __future__ import annotations

import os

from ibvs_sim.errors import RenderBackendError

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

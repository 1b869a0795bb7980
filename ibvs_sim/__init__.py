"""ibvs_sim: image-based visual servoing of a simulated arm with fuzzy adaptive MPC.

Importing the package selects MuJoCo's headless EGL backend when ``MUJOCO_GL`` is unset,
so offscreen rendering works on machines without a display.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

__version__ = "0.1.0"

__all__ = ["__version__"]

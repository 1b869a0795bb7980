"""Simulation layer: MJCF scene assembly, offscreen RGB-D rendering, velocity servo.

Importing it imports MuJoCo through :mod:`ibvs_sim.sim.backend`, so a broken GL backend
surfaces as one :class:`~ibvs_sim.core.errors.RenderBackendError`, whichever module comes first.
"""

from ibvs_sim.sim import backend

__all__ = ["backend"]

"""The feature source interface: a simulator state -> the ideal measurement of the tag.

A source measures without noise or drops (those are the
:class:`~ibvs_sim.sensor.corruption.SensorCorruption` stage's): the rendered source
renders the wrist camera's RGB-D image and detects the tag in it, the oracle projects the
true corners. Both give a :class:`~ibvs_sim.vision.result.TagDetection` with the same
statuses and feature order (corners p1..p4 in px, depths Z in m along the camera's optical
axis), so a loop can switch between the realistic pipeline and the fast, exact one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.sim.render import ZBufferDepth
from ibvs_sim.vision.result import TagDetection

#: A rendered frame: RGB uint8 (H, W, 3) and its depth, top row first.
Frame = tuple[np.ndarray, ZBufferDepth]


@runtime_checkable
class FeatureSource(Protocol):
    """Anything that measures the tag's corner features from a simulator state.

    Attributes:
        intrinsics: The intrinsics of the camera it measures with.
        lost_draws_noise: Whether a "not_found" measurement still gets (and draws) its
            noise: a detector that ran and found nothing does, as a sensor does; a
            projection that saw the tag out of view has nothing to perturb.
    """

    intrinsics: Intrinsics
    lost_draws_noise: bool

    def measure(self, data: mujoco.MjData) -> TagDetection:
        """The measurement (without noise) of the forwarded state ``data``."""
        ...

    def drop(self) -> TagDetection:
        """The frame was lost before it was measured: the "dropped" measurement."""
        ...

    @property
    def last_frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(rgb, depth)`` of the latest measured frame (None: no image, or none yet)."""
        ...

    def reset(self) -> None:
        """Forget everything of the last episode (tracked tag, last frame)."""
        ...


__all__ = ["FeatureSource", "Frame"]

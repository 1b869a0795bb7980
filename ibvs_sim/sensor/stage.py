"""A stage of the sensor pipeline, and the base of the stages that wrap the inner ones.

A stage turns a forwarded simulator state into a measurement (corners p1..p4 in px,
depths Z in m along the camera's optical axis), drawing noise from the generator passed
in. :class:`WrappingStage` sees the state before its inner stages measure it and their
measurement after, as a gymnasium wrapper sees an environment's step.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.vision.result import TagDetection


@runtime_checkable
class MeasurementStage(Protocol):
    """A stage of the pipeline: the measurement of a forwarded state, noise included."""

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        """The measurement of ``data`` (drawing from ``rng`` as the inner stages do)."""
        ...

    def reset(self) -> None:
        """Forget the last episode."""
        ...


class WrappingStage:
    """A stage around the inner ones; by itself it passes their measurement through.

    Subclasses override :meth:`measure` (calling ``self.inner.measure``) and, if they keep
    state, :meth:`reset`.
    """

    def __init__(self) -> None:
        self.inner: MeasurementStage | None = None

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        """The inner stages' measurement."""
        return self._inner.measure(data, rng)

    def reset(self) -> None:
        """Reset the inner stages."""
        self._inner.reset()

    @property
    def _inner(self) -> MeasurementStage:
        if self.inner is None:
            raise ConfigError(f"{type(self).__name__} is not in a pipeline (SensorPipeline.wrap)")
        return self.inner


__all__ = ["MeasurementStage", "WrappingStage"]

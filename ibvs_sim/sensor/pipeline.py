"""The sensor pipeline: feature source -> drops and noise -> wrapping stages -> latency buffer.

:class:`SensorPipeline` measures the state at every control step (the *fresh*
measurement) and delivers the one the controller may use now (taken ``latency_steps``
periods earlier, :class:`~ibvs_sim.sensor.latency_buffer.LatencyBuffer`). Between the
corrupted source and the buffer sit the wrapping stages
(:class:`~ibvs_sim.sensor.stage.WrappingStage`), added
and removed with :meth:`SensorPipeline.wrap` and :meth:`SensorPipeline.unwrap`, as
gymnasium's wrappers compose an environment: a stage sees the state before the inner
stages measure it and their measurement after (a scripted fault shifts the tag, replaces
the status). Nothing replaces a method on an instance.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sensor.corruption import SensorCorruption
from ibvs_sim.sensor.feature_source import FeatureSource
from ibvs_sim.sensor.latency_buffer import LatencyBuffer
from ibvs_sim.sensor.stage import MeasurementStage, WrappingStage
from ibvs_sim.vision.noise import NoiseConfig
from ibvs_sim.vision.result import TagDetection


class SensorPipeline:
    """The sensor of one servo loop.

    Args:
        source: The feature source (oracle or rendered).
        noise: Pixel and depth noise, drop probability.
        latency_steps: Control periods between taking a measurement and using it.
    """

    def __init__(
        self, source: FeatureSource, noise: NoiseConfig | None, latency_steps: int
    ) -> None:
        self.source = source
        self.corruption = SensorCorruption(source, noise)
        self.buffer = LatencyBuffer(latency_steps)
        self._stages: tuple[WrappingStage, ...] = ()
        self._front: MeasurementStage = self.corruption

    @property
    def latency_steps(self) -> int:
        """Control periods between taking a measurement and using it."""
        return self.buffer.latency_steps

    @property
    def stages(self) -> tuple[WrappingStage, ...]:
        """The wrapping stages, innermost first."""
        return self._stages

    def wrap(self, stage: WrappingStage) -> WrappingStage:
        """Add ``stage`` around the others (outermost); returns it."""
        if stage in self._stages:
            raise ConfigError(f"{type(stage).__name__} is already in the pipeline")
        self._link((*self._stages, stage))
        return stage

    def unwrap(self, stage: WrappingStage) -> None:
        """Take ``stage`` out of the pipeline (the stages around it then wrap its inner)."""
        if stage in self._stages:
            stage.inner = None
            self._link(tuple(s for s in self._stages if s is not stage))

    def _link(self, stages: tuple[WrappingStage, ...]) -> None:
        """Chain ``stages`` around the corrupted source, innermost first."""
        front: MeasurementStage = self.corruption
        for st in stages:
            st.inner = front
            front = st
        self._stages, self._front = stages, front

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        """The fresh measurement of the forwarded state ``data`` (through every stage)."""
        return self._front.measure(data, rng)

    def deliver(self, k: int, fresh: TagDetection) -> TagDetection:
        """Queue step ``k``'s fresh measurement; the one the controller may use at step ``k``."""
        self.buffer.push(k, fresh)
        return self.buffer.deliver(k)

    def reset(self) -> None:
        """A new episode: every stage and the source forget theirs, the buffer empties."""
        self._front.reset()
        self.buffer.clear()


__all__ = ["SensorPipeline"]

"""Dropped frames and measurement noise: the stage between a feature source and the loop.

As dm_control's observables carry a corruptor, the pipeline's first stage corrupts the
source's ideal measurement with the sensor model of :mod:`ibvs_sim.vision.noise`: a frame
is dropped with probability ``drop_prob`` (decided before the source measures, so a
dropped frame is not rendered), otherwise the source measures it and noise is added to its
corners (px) and depths (m). The generator is drawn in that order (the drop decision, then
the noise), the same for every source and whether the frame was rendered now or ahead; a
source that forms a noisy image (``takes_rng``) draws it between the two.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future

import mujoco
import numpy as np

from ibvs_sim.sensor.feature_source import FeatureSource, Frame
from ibvs_sim.vision.noise import NoiseConfig, apply_noise, draw_dropped
from ibvs_sim.vision.result import TagDetection


class SensorCorruption:
    """A feature source with drops and noise: ``measure(data, rng)`` -> the measurement.

    Args:
        source: The ideal measurement.
        noise: Pixel and depth noise, drop probability (none by default).
    """

    def __init__(self, source: FeatureSource, noise: NoiseConfig | None = None) -> None:
        self.source = source
        self.noise = noise if noise is not None else NoiseConfig()

    def measure(self, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        """The measurement of the forwarded state ``data`` (``rng`` may be None only for
        an ideal noise config)."""
        if getattr(self.source, "takes_rng", False):  # a camera with image or depth noise
            return self._corrupt(lambda: self.source.measure(data, rng), rng)  # type: ignore[call-arg]
        return self._corrupt(lambda: self.source.measure(data), rng)

    def measure_rendered(
        self, frame: Future[Frame], rng: np.random.Generator | None
    ) -> TagDetection:
        """:meth:`measure` of the state a frame was submitted for (a rendered source's
        ``submit``); a dropped frame was rendered for nothing."""
        return self._corrupt(lambda: self.source.measure_rendered(frame), rng)  # type: ignore[attr-defined]

    def _corrupt(
        self, measure: Callable[[], TagDetection], rng: np.random.Generator | None
    ) -> TagDetection:
        if draw_dropped(self.noise, rng):
            return self.source.drop()
        det = measure()
        if det.status == "not_found" and not self.source.lost_draws_noise:
            return det
        return apply_noise(det, self.noise, rng)

    def reset(self) -> None:
        """Forget the source's episode (the noise has no state)."""
        self.source.reset()


__all__ = ["SensorCorruption"]

"""Render-ahead: the rendered source's next frame drawn on the GL thread while a step computes.

With a latency of at least one period the frame taken at step k is first used at step
k + 1. :class:`RenderAhead` therefore submits step k's frame to the renderer's GL thread
and, meanwhile, measures step k - 1's frame (drop decision, detection, noise, in the order
the sequential pipeline draws the generator): the delivered measurements are the same, bit
for bit, while rendering overlaps the controller, the IK and the physics. It applies to a
pipeline of a :class:`~ibvs_sim.sensor.rendered_source.RenderedFeatureSource` without
wrapping stages or frame filters (:func:`can_render_ahead`).
"""

from __future__ import annotations

from concurrent.futures import Future, wait

import mujoco
import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sensor.feature_source import Frame
from ibvs_sim.sensor.pipeline import SensorPipeline
from ibvs_sim.sensor.rendered_source import RenderedFeatureSource
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.vision.result import TagDetection


def can_render_ahead(pipeline: SensorPipeline, renderer: RgbdRenderer | None = None) -> bool:
    """Whether :class:`RenderAhead` gives ``pipeline``'s measurements: a rendered source
    (drawing with ``renderer``, when given) without frame filters, no wrapping stages, a
    latency of at least one period."""
    src = pipeline.source
    return (
        type(src) is RenderedFeatureSource
        and (renderer is None or src.renderer is renderer)
        and not src.frame_filters
        and not pipeline.stages
        and pipeline.latency_steps >= 1
    )


class RenderAhead:
    """Takes and delivers a pipeline's measurements one frame ahead (module docstring).

    Args:
        pipeline: The sensor; :func:`can_render_ahead` must hold.
    """

    def __init__(self, pipeline: SensorPipeline) -> None:
        if not can_render_ahead(pipeline):
            raise ConfigError("render-ahead needs a rendered source, no stages, latency >= 1")
        self.pipeline = pipeline
        self.source: RenderedFeatureSource = pipeline.source  # type: ignore[assignment]
        #: Step and frame rendering while the step computes (None between runs).
        self.inflight: tuple[int, Future[Frame]] | None = None

    def take(self, k: int, data: mujoco.MjData, rng: np.random.Generator | None) -> TagDetection:
        """Submit step ``k``'s frame of ``data``; the measurement to use at step ``k``."""
        p = self.pipeline
        previous, self.inflight = self.inflight, None
        frame = self.source.submit(data)
        if previous is not None:
            p.buffer.push(previous[0], p.corruption.measure_rendered(previous[1], rng))
        if len(p.buffer):
            self.inflight = (k, frame)
        else:  # the first step uses its own frame
            p.buffer.push(k, p.corruption.measure_rendered(frame, rng))
        # the buffer holds the measurements up to the previous step's (this one's at k = 0)
        return p.buffer.deliver(k)

    def finish(self, rng: np.random.Generator | None = None, collect: bool = False) -> None:
        """Finish the frame in flight: measure and queue it (``collect``: the generator and
        the last frame end as the sequential pipeline leaves them), or wait it out."""
        inflight, self.inflight = self.inflight, None
        if inflight is None:
            return
        if collect:
            self.pipeline.buffer.push(
                inflight[0], self.pipeline.corruption.measure_rendered(inflight[1], rng)
            )
        else:
            wait([inflight[1]])


__all__ = ["RenderAhead", "can_render_ahead"]

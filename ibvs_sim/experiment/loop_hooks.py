"""Hooks: how recordings, videos and other observers follow a running servo loop.

A :class:`LoopHook` is added to a :class:`~ibvs_sim.experiment.runner.ServoLoop` with
``loop.add_hook`` and taken off with ``loop.remove_hook``; the loop calls its methods at
fixed points of every control step, so an observer needs to replace nothing. Each method
is optional (the base class does nothing). Within step k (time ``loop.t``):

1. :meth:`LoopHook.on_measure`: the sensor has measured the current state (``loop.data``
   is that state; the source's ``last_frame`` is its image); with a camera on its own
   frame clock, once per frame measured, of the scene at ``loop.frame_time_s`` (the
   plant's state history), and not at steps that reuse a frame;
2. :meth:`LoopHook.before_act`: the controller has decided; the plant is about to move
   (``loop.data`` is the state the step's row records);
3. :meth:`LoopHook.on_step`: the step is done; ``loop.last_row`` is its trajectory row.

A loop with hooks measures each frame in turn (never rendering ahead), so a hook sees the
source as each measurement left it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ibvs_sim.vision.result import TagDetection

if TYPE_CHECKING:
    from ibvs_sim.experiment.runner import ServoLoop


class LoopHook:
    """Observes a running loop (see the module docstring); override what you need."""

    def on_measure(self, loop: ServoLoop, measurement: TagDetection) -> None:
        """Step ``loop.k``'s fresh measurement (before the latency buffer)."""

    def before_act(self, loop: ServoLoop) -> None:
        """The plant is about to act on step ``loop.k``'s command."""

    def on_step(self, loop: ServoLoop, k: int) -> None:
        """Step ``k`` is done (``loop.last_row``)."""


__all__ = ["LoopHook"]

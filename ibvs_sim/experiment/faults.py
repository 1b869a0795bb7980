"""Scripted faults in the loop: occlusion, bad depth, the tag leaving the view, QP failure.

A fault is active over ``[start_s, end_s)`` of loop time (step k is at ``k Ts``):

* ``occlusion``: the camera sees nothing of the tag (rendered source: the image is
  blanked, so the detector reports "not_found"; oracle source: the measurement is
  "not_found");
* ``nan_depth`` / ``zero_depth``: every depth pixel is NaN / 0 (rendered), or the corner
  depths are (oracle): the measurement is "depth_invalid";
* ``tag_shift``: the tag is moved by ``shift_m`` (world frame, m) and put back at the end,
  so it can leave the image;
* ``qp_failure``: the MPC's solve fails (OSQP and its least-violation LP, or IPOPT for
  NMPC), through the controller's public hook
  :meth:`~ibvs_sim.control.base.Controller.set_solver_fault`, so the controller takes
  its safe fallback (decelerate toward zero within the velocity-change bounds).

:func:`inject_faults` adds a wrapping stage to the loop's sensor pipeline (and a frame
filter to a rendered source, and sets the controller's fault hook); the start and end of
every fault are logged in ``loop.extra_meta["faults"]`` and so in the
trajectory's ``meta``. The loop's own statuses (detection, control) record the effects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.sensor.rendered_source import RenderedFeatureSource
from ibvs_sim.sensor.stage import WrappingStage
from ibvs_sim.sim.scene import set_tag_pose
from ibvs_sim.vision.result import TagDetection

FAULT_KINDS = ("occlusion", "nan_depth", "zero_depth", "tag_shift", "qp_failure")


@dataclass(frozen=True)
class Fault:
    """One scripted fault.

    Attributes:
        kind: One of :data:`FAULT_KINDS`.
        start_s: Loop time at which it starts (s).
        end_s: Loop time at which it ends (s), after ``start_s``.
        shift_m: Displacement of the tag for ``tag_shift`` (world frame, m).
    """

    kind: str
    start_s: float
    end_s: float
    shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                f"fault kind {self.kind!r} is unknown; valid: {', '.join(FAULT_KINDS)}"
            )
        if (
            not (np.isfinite(self.start_s) and np.isfinite(self.end_s))
            or self.end_s <= self.start_s
        ):
            raise ConfigError(
                f"fault {self.kind}: start_s={self.start_s!r}, end_s={self.end_s!r} must be "
                "finite with end_s > start_s"
            )

    def active(self, t: float) -> bool:
        """Whether the fault is on at loop time ``t`` (s)."""
        return self.start_s <= t + 1e-9 < self.end_s


class FaultInjector(WrappingStage):
    """Applies faults to one :class:`~ibvs_sim.experiment.runner.ServoLoop` (see the module
    docstring): a wrapping stage of its sensor, a frame filter of its rendered source and
    the controller's solver-fault hook. :meth:`remove` takes them all out again."""

    def __init__(self, loop: ServoLoop, faults: Sequence[Fault]) -> None:
        super().__init__()
        self.loop = loop
        self.faults = list(faults)
        self.events: list[dict[str, Any]] = []
        self._on: set[int] = set()
        kinds = {f.kind for f in self.faults}
        if "qp_failure" in kinds and not getattr(loop.controller, "solves_online", False):
            raise ConfigError(
                f"qp_failure needs a controller that solves a QP or NLP online (an MPC); "
                f"{loop.controller_name!r} has none"
            )
        src = loop.source
        self._filters = src.frame_filters if isinstance(src, RenderedFeatureSource) else None
        self._install()

    def _active(self, kind: str) -> list[Fault]:
        t = self.loop.t
        return [f for f in self.faults if f.kind == kind and f.active(t)]

    def _log_transitions(self) -> None:
        t = self.loop.t
        for i, f in enumerate(self.faults):
            on = f.active(t)
            if on and i not in self._on:
                self._on.add(i)
                self.events.append({"t": round(t, 9), "kind": f.kind, "event": "start"})
            elif not on and i in self._on:
                self._on.discard(i)
                self.events.append({"t": round(t, 9), "kind": f.kind, "event": "end"})
        self.loop.extra_meta["faults"] = list(self.events)

    def _install(self) -> None:
        self.loop.sensor.wrap(self)
        if self._filters is not None:  # a rendered source: spoil its images
            self._filters.append(self._spoil)
        if any(f.kind == "qp_failure" for f in self.faults):
            self.loop.controller.set_solver_fault(lambda: bool(self._active("qp_failure")))

    def remove(self) -> None:
        """Take the faults out of the loop (its sensor, source and controller)."""
        self.loop.sensor.unwrap(self)
        if self._filters is not None and self._spoil in self._filters:
            self._filters.remove(self._spoil)
        if any(f.kind == "qp_failure" for f in self.faults):
            self.loop.controller.set_solver_fault(None)

    def _spoil(self, rgb: np.ndarray, depth: Any) -> tuple[np.ndarray, Any]:
        """The rendered frame under the active image faults."""
        if self._active("occlusion"):
            rgb = np.zeros_like(rgb)
        if self._active("nan_depth"):
            depth = np.full(depth.shape, np.nan, dtype=np.float32)
        if self._active("zero_depth"):
            depth = np.zeros(depth.shape, dtype=np.float32)
        return rgb, depth

    def measure(self, data: Any, rng: np.random.Generator | None) -> TagDetection:
        """The sensor's measurement under the active faults (the stage's own step)."""
        loop = self.loop
        self._log_transitions()
        shifts = self._active("tag_shift")
        base = loop.target_motion(loop.t) if loop.target_motion else loop.T_world_tag0
        T = base.copy()
        for f in shifts:
            T[:3, 3] += np.asarray(f.shift_m, dtype=float)
        set_tag_pose(loop.model, data, T)
        det = self._inner.measure(data, rng)
        if self._filters is None:  # the oracle: the faults act on its measurement
            if self._active("occlusion"):
                det = det.replace(status="not_found", detail="occluded (scripted fault)")
            elif self._active("nan_depth") or self._active("zero_depth"):
                bad = np.nan if self._active("nan_depth") else 0.0
                det = det.replace(
                    status="depth_invalid", depths=np.full(4, bad), detail="scripted fault"
                )
        return det


def inject_faults(loop: ServoLoop, faults: Sequence[Fault]) -> FaultInjector:
    """Install scripted faults on ``loop`` (in place); returns the injector with its log."""
    return FaultInjector(loop, faults)

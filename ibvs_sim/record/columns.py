"""Per-step rerun data held back a few steps and sent as columns.

One ``rr.log`` call costs tens of microseconds; a control step logs some thirty entities.
:class:`StepBuffer` keeps each step's values and sends every entity's rows with one
``send_columns`` call per flush, on the timelines ``step`` (sequence) and ``sim_time``
(duration, s). Kinds of values (``(kind, value)`` per entity and step):

* ``"scalars"``: float or 1D array; ``"transform"``: ``(translation (3,), R (3, 3))``;
* ``"points2d"``: (m, 2) array (m may be 0); ``"strips2d"`` / ``"strips3d"``: list of
  (n, 2) / (n, 3) arrays;
* ``"jpeg"`` / ``"depth_png"``: encoded image bytes;
* ``"any"``: dict of name -> float, 1D float array or str (rerun ``AnyValues``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ibvs_sim.core.extras import require_extra

rr = require_extra("rerun", "record")

#: Items of one step: entity path -> (kind, value).
StepItems = dict[str, tuple[str, Any]]


def _lengths(arrays: list[np.ndarray]) -> list[int]:
    return [len(a) for a in arrays]


def _scalars(values: list[Any]) -> Any:
    arrs = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in values]
    return rr.Scalars.columns(scalars=np.concatenate(arrs)).partition(_lengths(arrs))


def _transform(values: list[Any]) -> Any:
    return rr.Transform3D.columns(
        translation=np.array([v[0] for v in values], dtype=np.float64),
        mat3x3=np.array([v[1] for v in values], dtype=np.float64),
    )


def _points2d(values: list[Any]) -> Any:
    arrs = [np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in values]
    return rr.Points2D.columns(positions=np.concatenate(arrs)).partition(_lengths(arrs))


def _strips(archetype: Any) -> Callable[[list[Any]], Any]:
    def build(values: list[Any]) -> Any:
        flat = [np.asarray(s, dtype=np.float64) for v in values for s in v]
        return archetype.columns(strips=flat).partition([len(v) for v in values])

    return build


def _jpeg(values: list[Any]) -> Any:
    return rr.EncodedImage.columns(blob=values, media_type=["image/jpeg"] * len(values))


def _depth_png(values: list[Any]) -> Any:
    return rr.EncodedDepthImage.columns(blob=values, media_type=["image/png"] * len(values))


def _any(values: list[Any]) -> list[Any]:
    cols: list[Any] = []
    for key in values[0]:
        vs = [v[key] for v in values]
        if isinstance(vs[0], str):
            cols.extend(rr.AnyValues.columns(**{key: [str(x) for x in vs]}))
        else:
            arrs = [np.atleast_1d(np.asarray(x, dtype=np.float64)).reshape(-1) for x in vs]
            part = rr.AnyValues.columns(**{key: np.concatenate(arrs)}).partition(_lengths(arrs))
            cols.extend(part)
    return cols


_BUILDERS: dict[str, Callable[[list[Any]], Any]] = {
    "scalars": _scalars,
    "transform": _transform,
    "points2d": _points2d,
    "strips2d": _strips(rr.LineStrips2D),
    "strips3d": _strips(rr.LineStrips3D),
    "jpeg": _jpeg,
    "depth_png": _depth_png,
    "any": _any,
}


class StepBuffer:
    """Holds up to ``flush_every`` steps, then sends them as columns.

    Args:
        stream: Recording to send to.
        flush_every: Steps held before a flush (1 sends every step at once).
    """

    def __init__(self, stream: rr.RecordingStream, flush_every: int = 25) -> None:
        if int(flush_every) < 1:
            raise ValueError(f"flush_every={flush_every!r} must be >= 1")
        self.stream = stream
        self.flush_every = int(flush_every)
        self._rows: list[tuple[int, float, StepItems]] = []
        # Entities built but not yet sent: a flush interrupted half-way resumes here.
        self._pending: dict[str, tuple[str, list[int], list[float], list[Any]]] = {}

    def add(self, step: int, t: float, items: StepItems) -> None:
        """Queue the items of step ``step`` at time ``t`` (s); flushes when full."""
        if any(kind not in _BUILDERS for kind, _ in items.values()):
            bad = sorted({k for k, _ in items.values()} - set(_BUILDERS))
            raise ValueError(f"unknown kinds {bad}; valid: {sorted(_BUILDERS)}")
        self._rows.append((int(step), float(t), items))
        if len(self._rows) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Send every queued step."""
        if self._rows:
            pending = dict(self._pending)
            for step, t, items in self._rows:
                for ent, (kind, value) in items.items():
                    e = pending.setdefault(ent, (kind, [], [], []))
                    e[1].append(step)
                    e[2].append(t)
                    e[3].append(value)
            self._pending, self._rows = pending, []
        while self._pending:
            ent = next(iter(self._pending))
            kind, steps, times, values = self._pending[ent]
            idx = [
                rr.TimeColumn("step", sequence=np.asarray(steps, dtype=np.int64)),
                rr.TimeColumn("sim_time", duration=np.asarray(times, dtype=np.float64)),
            ]
            self.stream.send_columns(ent, idx, _BUILDERS[kind](values))
            del self._pending[ent]


__all__ = ["StepBuffer", "StepItems"]

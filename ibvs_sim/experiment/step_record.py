"""One control step's row of the trajectory, and the trajectory built from the rows.

A :class:`StepRecord` holds the values of :data:`~ibvs_sim.experiment.trajectory.STEP_FIELDS`
for one step (units and frames as in :class:`~ibvs_sim.experiment.trajectory.Trajectory`);
it reads as a mapping too (``row["t"]``, ``row.items()``), which is how step hooks see
``ServoLoop.last_row``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ibvs_sim.experiment.trajectory import Trajectory


@dataclass(slots=True, eq=False)
class StepRecord(Mapping[str, Any]):
    """The trajectory's row of one step (:class:`~ibvs_sim.experiment.trajectory.Trajectory`)."""

    t: float
    features: np.ndarray
    depths: np.ndarray
    features_true: np.ndarray
    depths_true: np.ndarray
    detection_status: str
    control_status: str
    twist_cmd: np.ndarray
    twist_measured: np.ndarray
    alpha: float
    S: float
    M: float
    predicted: np.ndarray
    solve_time_s: float
    slack: float
    q: np.ndarray
    qdot: np.ndarray
    twist_realized: np.ndarray
    ik_scale: float
    limiting_joint: int
    arm_status: str
    manipulability: float
    T_world_cam: np.ndarray
    T_world_tag: np.ndarray
    frame_time_s: float = float("nan")
    frame_age_s: float = float("nan")

    def __getitem__(self, name: str) -> Any:
        if name not in _NAMES:
            raise KeyError(name)
        return getattr(self, name)

    def __iter__(self) -> Iterator[str]:
        return iter(_NAMES)

    def __len__(self) -> int:
        return len(_NAMES)


_NAMES: tuple[str, ...] = tuple(f.name for f in fields(StepRecord))


def trajectory_from(
    rows: Sequence[StepRecord], desired: np.ndarray, meta: dict[str, Any]
) -> Trajectory:
    """The trajectory of ``rows`` (one per step), with the desired features (4, 2) px."""
    arrays = {name: np.array([getattr(r, name) for r in rows]) for name in _NAMES}
    return Trajectory(desired=np.asarray(desired, dtype=float), meta=meta, **arrays)


__all__ = ["StepRecord", "trajectory_from"]

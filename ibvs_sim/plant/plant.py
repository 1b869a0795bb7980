"""The plant interface: a camera moved by twists, and what one period of motion did.

Frames: poses ``T_world_cam`` of the camera's OpenCV frame (x right, y down, z along the
optical axis) in the world, m; twists ``[v; w]`` in that camera frame, m/s and rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.arm import ArmState


@dataclass(frozen=True, slots=True)
class Actuation:
    """What one control period of actuation did.

    Attributes:
        qdot: Joint velocities applied (n,), rad/s (empty for a plant without joints).
        twist_measured: Camera twist achieved over the period (6,), from the camera's
            poses at its start and end.
        twist_realized: Twist the applied joint velocities realize at the period's start
            (6,), ``J(q) qdot`` (the command itself for a plant without joints).
        scale: Uniform scale the plant applied to the command (1: realized as commanded).
        limiting_joint: Joint whose limit set the scale (-1: none).
        manipulability: Manipulability of the camera Jacobian at the period's start
            (nan for a plant without joints).
        twist_held: Twist the plant meant the period to realize (6,): for the arm, the
            one its IK's hold-over correction aims the period at (``twist_realized`` less
            that correction); None: ``twist_realized``.
    """

    qdot: NDArray[np.float64]
    twist_measured: NDArray[np.float64]
    twist_realized: NDArray[np.float64]
    scale: float = 1.0
    limiting_joint: int = -1
    manipulability: float = float("nan")
    twist_held: NDArray[np.float64] | None = None

    @property
    def scaled(self) -> bool:
        """Whether the command was scaled down (:attr:`scale` < 1)."""
        return self.scale < 1.0 - 1e-9


@runtime_checkable
class Plant(Protocol):
    """A camera on something that moves it: what the servo loop drives."""

    def camera_pose(self) -> NDArray[np.float64]:
        """``T_world_cam`` (4, 4) of the camera's OpenCV frame now."""
        ...

    def arm_state(self) -> ArmState | None:
        """The arm under the camera now (Jacobian, joint velocities, limits), or None
        for a camera without one."""
        ...

    def act(self, twist_cv: ArrayLike, dt: float) -> Actuation:
        """Move the camera under the twist ``twist_cv`` (6,) held for ``dt`` s."""
        ...


__all__ = ["Actuation", "Plant"]

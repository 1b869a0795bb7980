"""The makers' published kinematics and joint limits of the UR5e and the Franka Panda.

Sources: Universal Robots' "DH parameters for calculations of kinematics and dynamics"
(UR5e, standard DH) and the UR5e data sheet (joint ranges and speeds); Franka Emika's
"Robot and interface specifications" (Panda, modified DH after Craig; joint position,
speed, acceleration and torque limits). Both tables have no angle offsets, so the joint
angles are the ones the makers' controllers report.

The wrist camera sits on the flange as on the UR3 (:data:`ibvs_sim.sim.ur3_dh.P_FLANGE_CAM`):
axes parallel to the flange's, 0.06 m out along the tool axis and 0.04 m toward -y.
"""

from __future__ import annotations

import math

import numpy as np

from ibvs_sim.sim.dh import DHTable, flange_camera
from ibvs_sim.sim.ur3_dh import P_FLANGE_CAM

_PI = math.pi
_TWO_PI = 2 * math.pi

#: UR5e, standard DH (UR's table): a (m), d (m), alpha (rad).
UR5E = DHTable(
    name="UR5e",
    a=(0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
    d=(0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
    alpha=(_PI / 2, 0.0, 0.0, _PI / 2, -_PI / 2, 0.0),
    modified=False,
    T_flange_cam=flange_camera(P_FLANGE_CAM),
)
#: UR5e joint ranges (rad): +-360 deg on every joint (data sheet).
UR5E_RANGES = ((-_TWO_PI, _TWO_PI),) * 6
#: UR5e joint speed limits (rad/s): 180 deg/s on every joint (data sheet).
UR5E_SPEEDS = (_PI,) * 6
#: UR5e joint torque limits (N m): size 3 joints 150, size 1 (wrists) 28.
UR5E_EFFORTS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)

#: Panda, modified DH (Franka's table: a_{i-1}, d_i, alpha_{i-1}); the flange 0.107 m
#: along the last axis.
PANDA = DHTable(
    name="Panda",
    a=(0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088),
    d=(0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0),
    alpha=(0.0, -_PI / 2, _PI / 2, _PI / 2, -_PI / 2, _PI / 2, _PI / 2),
    modified=True,
    T_last_flange=flange_camera((0.0, 0.0, 0.107)),
    T_flange_cam=flange_camera(P_FLANGE_CAM),
)
#: Panda joint position limits (rad), Franka's specification.
PANDA_RANGES = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)
#: Panda joint speed limits (rad/s).
PANDA_SPEEDS = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
#: Panda joint acceleration limits (rad/s^2).
PANDA_ACCELS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
#: Panda joint torque limits (N m).
PANDA_EFFORTS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


def ur5e_fk_camera(q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """The UR5e's camera pose ``T_world_cam`` (4, 4) (:meth:`DHTable.fk_camera`)."""
    return UR5E.fk_camera(q, T_world_base)


def panda_fk_camera(q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """The Panda's camera pose ``T_world_cam`` (4, 4) (:meth:`DHTable.fk_camera`)."""
    return PANDA.fk_camera(q, T_world_base)


__all__ = [
    "PANDA",
    "PANDA_ACCELS",
    "PANDA_EFFORTS",
    "PANDA_RANGES",
    "PANDA_SPEEDS",
    "UR5E",
    "UR5E_EFFORTS",
    "UR5E_RANGES",
    "UR5E_SPEEDS",
    "panda_fk_camera",
    "ur5e_fk_camera",
]

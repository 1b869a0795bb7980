"""Names in the UR3 model (``assets/ur3.xml``) and readers for its limits.

Joint angles follow the UR / DH convention (see :mod:`ibvs_sim.sim.ur3_dh`), rad.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.utils.resources import asset_path

#: MJCF file of the arm, table and camera mount.
UR3_XML = "ur3.xml"
#: Hinge joints in kinematic order (actuators carry the same names).
JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
#: Body whose frame is DH frame 0; its world pose is the robot's base pose.
BASE_BODY = "base"
#: Body and site at DH frame 6 (tool flange).
FLANGE_BODY = "flange"
FLANGE_SITE = "flange_site"
#: Body and site whose frame is the wrist camera's OpenCV frame.
CAMERA_BODY = "camera_mount"
CAMERA_SITE = "camera_site"
#: Name of the ``<numeric>`` holding the joint speed limits (rad/s).
SPEED_LIMITS_NUMERIC = "joint_speed_limits"
#: Name of the ``<numeric>`` holding the joint acceleration limits (rad/s^2).
ACCEL_LIMITS_NUMERIC = "joint_accel_limits"


def ur3_xml_path() -> str:
    """Path of the shipped UR3 MJCF file."""
    return str(asset_path(UR3_XML))


def _joint_numeric(model: mujoco.MjModel, name: str) -> NDArray[np.float64]:
    try:
        data = np.array(model.numeric(name).data, dtype=float)
    except KeyError as exc:
        raise ConfigError(f"model has no <numeric name={name!r}>; load it from {UR3_XML}") from exc
    if data.shape != (len(JOINT_NAMES),) or np.any(data <= 0):
        raise ConfigError(f"{name} must hold 6 positive values, got {data}")
    return data


def joint_speed_limits(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Joint speed limits (6,) rad/s, in :data:`JOINT_NAMES` order, from the model's custom data."""
    return _joint_numeric(model, SPEED_LIMITS_NUMERIC)


def joint_accel_limits(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Joint acceleration limits (6,) rad/s^2, in :data:`JOINT_NAMES` order."""
    return _joint_numeric(model, ACCEL_LIMITS_NUMERIC)


def joint_ranges(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Position limits (6, 2) rad, ``[lower, upper]`` per joint."""
    return np.array([model.joint(n).range for n in JOINT_NAMES], dtype=float)


def effort_limits(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Joint effort limits (6,) N m: the upper actuator force bound of each joint."""
    jids = [model.joint(n).id for n in JOINT_NAMES]
    return np.array(model.jnt_actfrcrange[jids, 1], dtype=float)


def qpos_indices(model: mujoco.MjModel) -> NDArray[np.intp]:
    """Indices (6,) of the arm joints in ``data.qpos``."""
    return np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES], dtype=np.intp)


def dof_indices(model: mujoco.MjModel) -> NDArray[np.intp]:
    """Indices (6,) of the arm joints in ``data.qvel`` (and every dof-sized array)."""
    return np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES], dtype=np.intp)


def actuator_indices(model: mujoco.MjModel) -> NDArray[np.intp]:
    """Indices (6,) of the velocity actuators in ``data.ctrl``, in joint order."""
    out = []
    for n in JOINT_NAMES:
        jid = model.joint(n).id
        hits = np.flatnonzero(
            (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
            & (model.actuator_trnid[:, 0] == jid)
        )
        if hits.size != 1:
            raise ConfigError(f"joint {n!r} needs exactly one actuator, found {hits.size}")
        out.append(int(hits[0]))
    return np.array(out, dtype=np.intp)

# ruff: noqa: E501  (the lines of MJCF it writes are kept whole, as they appear in the file)
"""Write the MJCF files of the UR5e and the Panda from the makers' DH tables.

Every link body carries its joint about its own z axis, through its origin, and its frame
is the DH frame the joint turns (standard DH: frame i-1 turned by theta_i; modified DH:
frame i), so the joint angle is the DH theta with no offset. A child body sits at

* standard DH (UR): ``pos = (a_i, 0, d_i)``, ``quat = Rx(alpha_i)`` in its parent;
* modified DH (Franka): ``pos = (a_{i-1}, -sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i)``,
  ``quat = Rx(alpha_{i-1})``.

Visual geometry: a cylinder about each joint axis and capsules along the DH offsets; the
arm's geoms collide with the table and floor only (not with each other), as on the UR3.
Inertias: the maker's link masses on solid capsules along the links (approximate; every
link is gravity compensated). Each joint's velocity servo gain is chosen from the
smallest joint-space inertia met over random configurations (``kv dt / I <= 1.8``), the
UR3's rule for a stable clipped servo at the 2 ms step (without the UR3's cap of 100).

    python tools/make_arm_mjcf.py            # writes assets/ur5e.xml, assets/panda.xml
    python tools/make_arm_mjcf.py --check    # exit 1 when a file differs from its table
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ibvs_sim.sim import dh_tables as tb
from ibvs_sim.sim.dh import DHTable

ASSETS = Path(__file__).resolve().parents[1] / "assets"
DT = 0.002
#: Height of the base plate (m): the arm stands on it, the table top is z = 0.
BASE_PLATE_M = 0.01


@dataclass(frozen=True)
class ArmSheet:
    """What the file needs beyond the DH table."""

    file: str
    model: str
    table: DHTable
    joints: tuple[str, ...]
    ranges: tuple[tuple[float, float], ...]
    speeds: tuple[float, ...]
    accels: tuple[float, ...]
    efforts: tuple[float, ...]
    masses: tuple[float, ...]
    radii: tuple[float, ...]
    armature: tuple[float, ...]
    colour: str
    accel_note: str


SHEETS = (
    ArmSheet(
        file="ur5e.xml",
        model="ur5e",
        table=tb.UR5E,
        joints=("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"),
        ranges=tb.UR5E_RANGES,
        speeds=tb.UR5E_SPEEDS,
        accels=(15.0,) * 6,
        efforts=tb.UR5E_EFFORTS,
        masses=(3.761, 8.058, 2.846, 1.37, 1.3, 0.365),
        radii=(0.060, 0.055, 0.045, 0.038, 0.038, 0.038),
        armature=(0.2, 0.2, 0.1, 0.05, 0.05, 0.05),
        colour="0.35 0.62 0.82 1",
        accel_note="UR publishes no joint acceleration limit; 15 rad/s^2 as on the UR3",
    ),
    ArmSheet(
        file="panda.xml",
        model="panda",
        table=tb.PANDA,
        joints=tuple(f"joint{i}" for i in range(1, 8)),
        ranges=tb.PANDA_RANGES,
        speeds=tb.PANDA_SPEEDS,
        accels=tb.PANDA_ACCELS,
        efforts=tb.PANDA_EFFORTS,
        masses=(4.971, 0.647, 3.229, 3.588, 1.226, 1.667, 0.736),
        radii=(0.060, 0.060, 0.055, 0.055, 0.050, 0.045, 0.040),
        armature=(0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05),
        colour="0.92 0.92 0.92 1",
        accel_note="Franka's joint acceleration limits",
    ),
)


def _f(x: float) -> str:
    return repr(float(x)) if abs(x) > 1e-12 else "0"


def _v(xs: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(_f(float(x)) for x in xs)


def _quat_rx(alpha: float) -> str:
    return _v((math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0))


def _child_pose(t: DHTable, i: int) -> tuple[np.ndarray, float]:
    """Position and x-twist of body i+1 in body i (modified: of body i in body i-1)."""
    if t.modified:
        al = t.alpha[i]
        return np.array([t.a[i], -math.sin(al) * t.d[i], math.cos(al) * t.d[i]]), al
    return np.array([t.a[i], 0.0, t.d[i]]), t.alpha[i]


def _segments(t: DHTable, i: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The straight pieces (body i's frame) from joint i's origin to the next joint's."""
    o = np.zeros(3)
    if t.modified:
        if i + 1 < t.n:
            al = t.alpha[i + 1]
            mid = np.array([t.a[i + 1], 0.0, 0.0])
            end = mid + np.array([0.0, -math.sin(al), math.cos(al)]) * t.d[i + 1]
        else:
            mid = end = t.T_last_flange[:3, 3].copy()
        return [(o, mid), (mid, end)]
    mid = np.array([0.0, 0.0, t.d[i]])
    return [(o, mid), (mid, np.array([t.a[i], 0.0, t.d[i]]))]


def _inertial(mass: float, segs: list[tuple[np.ndarray, np.ndarray]], r: float) -> str:
    pts = [p for s in segs for p in s]
    com = np.mean(pts, axis=0)
    L = sum(float(np.linalg.norm(b - a)) for a, b in segs)
    i_ax = 0.5 * mass * r**2
    i_perp = mass * (3 * r**2 + L**2) / 12
    return (
        f'<inertial pos="{_v(com)}" mass="{_f(mass)}" diaginertia="{_v((i_perp, i_perp, i_ax))}"/>'
    )


def _geoms(
    name: str, segs: list[tuple[np.ndarray, np.ndarray]], r: float, floor: float | None = None
) -> list[str]:
    """The housing about the joint and the capsules along ``segs`` (body frame, m).

    ``floor``: the height (body z, m) the geoms must stay above, for a link whose origin
    is on the mounting face (standard DH's first link): its housing then stands on it and
    its capsules start one radius above it, so the turning link never rubs the table.
    """
    hpos = ""
    if floor is not None:
        hpos = f' pos="0 0 {_f(floor + 0.9 * r)}"'
        lift = np.array([0.0, 0.0, floor + 0.75 * r])
        segs = [(np.maximum(a, lift) if k == 0 else a, b) for k, (a, b) in enumerate(segs)]
    out = [
        f'<geom name="{name}_housing" class="accent" type="cylinder" size="{_f(r)} {_f(0.9 * r)}"{hpos}/>'
    ]
    for k, (a, b) in enumerate(segs):
        if np.linalg.norm(b - a) > 1e-6:
            out.append(
                f'<geom name="{name}_link_{k}" type="capsule" size="{_f(0.75 * r)}" '
                f'fromto="{_v(a)} {_v(b)}"/>'
            )
    return out


def mjcf(sheet: ArmSheet, kv: tuple[float, ...]) -> str:
    """The MJCF text of an arm with velocity gains ``kv``."""
    t = sheet.table
    n = t.n
    conv = "modified (Craig)" if t.modified else "standard"
    rows = "\n".join(
        f"    {i + 1}   {t.a[i]: .4f}   {t.d[i]: .4f}   {t.alpha[i]: .6f}" for i in range(n)
    )
    head = f"""<!--
{t.name} with a flange-mounted wrist camera, on a table, built from primitives.
Written by tools/make_arm_mjcf.py from the maker's {conv} DH table
(ibvs_sim/sim/dh_tables.py); edit the table or the tool, not this file.
    i   a [m]      d [m]      alpha [rad]
{rows}
Body "base" is DH frame 0 (the mounting face, z up). Every link body carries its joint
about its own z axis; the joint angle is the DH theta with no offset (the maker's
convention). Body "flange" is the tool flange (z out of the face).

Wrist camera: body "camera_mount" (site "camera_site") is the camera's OpenCV frame, axes
parallel to the flange's, at (0, -0.04, 0.06) m in the flange frame, as on the UR3.

Limits: joint ranges, speeds and torques from the maker's data; accelerations:
{sheet.accel_note}. One velocity servo per joint (kv {_v(kv)}: kv dt / I <= 1.8 for the
smallest joint inertia I met), ctrl limited to the speed limits, force to the torques;
gravity compensation through the actuators. Arm geoms collide with the table and floor,
not with each other. World: the table top is z = 0, the floor 0.75 m below.
-->
"""
    lines = [
        f'<mujoco model="{sheet.model}">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        '  <option timestep="0.002" integrator="implicitfast"/>',
        '  <statistic center="0.25 0 0" extent="1.8"/>',
        "  <custom>",
        f'    <numeric name="joint_speed_limits" data="{_v(sheet.speeds)}"/>',
        f'    <numeric name="joint_accel_limits" data="{_v(sheet.accels)}"/>',
        "  </custom>",
        "  <asset>",
        f'    <material name="arm" rgba="{sheet.colour}" specular="0.3" shininess="0.4"/>',
        '    <material name="arm_accent" rgba="0.22 0.23 0.25 1" specular="0.1" shininess="0.2"/>',
        '    <material name="cam_black" rgba="0.08 0.08 0.09 1" specular="0.1"/>',
        '    <material name="table_top" rgba="0.52 0.45 0.37 1" specular="0.0" shininess="0.0"/>',
        '    <material name="table_leg" rgba="0.30 0.30 0.32 1" specular="0.1"/>',
        '    <material name="floor" rgba="0.33 0.35 0.38 1" specular="0.0"/>',
        "  </asset>",
        "  <default>",
        '    <default class="arm">',
        '      <joint axis="0 0 1" damping="0.1" actuatorgravcomp="true"/>',
        '      <geom contype="2" conaffinity="1" group="2" material="arm"/>',
        '      <default class="accent"><geom material="arm_accent"/></default>',
        "    </default>",
        '    <default class="world"><geom contype="1" conaffinity="2" group="1"/></default>',
        "  </default>",
        "  <worldbody>",
        '    <geom name="floor" class="world" type="plane" size="3 3 0.05" pos="0 0 -0.75" material="floor"/>',
        '    <geom name="table_top" class="world" type="box" size="0.55 0.5 0.02" pos="0.25 0 -0.02" material="table_top"/>',
    ]
    for k, (x, y) in enumerate(((-0.25, -0.45), (-0.25, 0.45), (0.75, -0.45), (0.75, 0.45))):
        lines.append(
            f'    <geom name="table_leg_{k + 1}" class="world" type="box" size="0.025 0.025 0.355" '
            f'pos="{_f(x)} {_f(y)} -0.395" material="table_leg"/>'
        )
    r0 = sheet.radii[0]
    lines.append('    <body name="base" childclass="arm">')
    lines.append(
        f'      <geom name="base_plate" class="accent" type="cylinder" size="{_f(r0 + 0.01)} {_f(BASE_PLATE_M / 2)}" pos="0 0 {_f(BASE_PLATE_M / 2)}"/>'
    )
    if t.modified and t.d[0] > 0:
        lines.append(
            f'      <geom name="base_column" type="capsule" size="{_f(0.75 * r0)}" '
            f'fromto="0 0 0.005 0 0 {_f(t.d[0])}"/>'
        )
    indent = "      "
    closers = ["    </body>"]
    for i in range(n):
        name = sheet.joints[i]
        body = f"link{i + 1}"
        if t.modified:
            pos, al = _child_pose(t, i)
        elif i == 0:
            pos, al = np.zeros(3), 0.0
        else:
            pos, al = _child_pose(t, i - 1)
        segs = _segments(t, i)
        r = sheet.radii[i]
        rng = sheet.ranges[i]
        lines.append(
            f'{indent}<body name="{body}" pos="{_v(pos)}" quat="{_quat_rx(al)}" gravcomp="1">'
        )
        ind2 = indent + "  "
        lines.append(ind2 + _inertial(sheet.masses[i], segs, r))
        lines.append(
            f'{ind2}<joint name="{name}" range="{_f(rng[0])} {_f(rng[1])}" '
            f'armature="{_f(sheet.armature[i])}" actuatorfrcrange="{_f(-sheet.efforts[i])} {_f(sheet.efforts[i])}"/>'
        )
        # standard DH: link 1's origin is on the mounting face, above the base plate
        floor = BASE_PLATE_M if (i == 0 and not t.modified) else None
        lines.extend(ind2 + g for g in _geoms(body, segs, r, floor))
        closers.append(indent + "</body>")
        indent = ind2
    if t.modified:
        fpos = t.T_last_flange[:3, 3]
    else:
        fpos, _ = _child_pose(t, n - 1)
        fquat = _quat_rx(t.alpha[n - 1])
    flange_attr = f'pos="{_v(fpos)}"' + ("" if t.modified else f' quat="{fquat}"')
    lines += [
        f'{indent}<body name="flange" {flange_attr}>',
        f'{indent}  <site name="flange_site" size="0.005" rgba="1 0.5 0 1" group="4"/>',
        f'{indent}  <geom name="flange_disc" class="accent" type="cylinder" size="0.0315 0.003" pos="0 0 -0.003"/>',
        f'{indent}  <body name="camera_bracket" gravcomp="1">',
        f'{indent}    <inertial pos="0 -0.025 0.02" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>',
        f'{indent}    <geom name="camera_bracket" class="accent" type="box" size="0.02 0.027 0.0175" pos="0 -0.025 0.0175"/>',
        f"{indent}  </body>",
        f'{indent}  <body name="camera_mount" pos="0 -0.04 0.06" gravcomp="1">',
        f'{indent}    <inertial pos="0 0 -0.0125" mass="0.07" diaginertia="5e-5 1e-5 5e-5"/>',
        f'{indent}    <site name="camera_site" size="0.004" rgba="0 1 0 1" group="4"/>',
        f'{indent}    <geom name="camera_housing" type="box" size="0.045 0.0125 0.0125" pos="0 0 -0.0135" material="cam_black"/>',
        f"{indent}  </body>",
        f"{indent}</body>",
    ]
    lines += reversed(closers)
    lines += ["  </worldbody>", "  <actuator>"]
    for i, name in enumerate(sheet.joints):
        s, e = sheet.speeds[i], sheet.efforts[i]
        lines.append(
            f'    <velocity name="{name}" joint="{name}" kv="{_f(kv[i])}" '
            f'ctrlrange="{_f(-s)} {_f(s)}" forcerange="{_f(-e)} {_f(e)}"/>'
        )
    lines += ["  </actuator>", "</mujoco>", ""]
    return head + "\n".join(lines)


def servo_gains(sheet: ArmSheet, samples: int = 400, seed: int = 0) -> tuple[float, ...]:
    """``kv`` per joint: ``1.8 I_min / dt`` (whole numbers), ``I_min`` the smallest
    joint-space inertia of the joint over random configurations in its range: the stiffest
    servo the clipped update keeps stable (``kv dt / I < 2``). The UR3's file caps its gains
    at 100; on these heavier arms that cap let the shoulder and elbow lag their commands by
    about 1 % while accelerating (``I qdd / kv``), which their long links turn into
    camera speeds 2 % above the bounds."""
    model = mujoco.MjModel.from_xml_string(mjcf(sheet, (1.0,) * sheet.table.n))
    data = mujoco.MjData(model)
    lo, hi = np.array(sheet.ranges).T
    rng = np.random.default_rng(seed)
    i_min = np.full(model.nv, np.inf)
    for q in rng.uniform(lo, hi, size=(samples, model.nv)):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        diag = np.empty(model.nv)
        res = np.empty(model.nv)
        for j in range(model.nv):
            e = np.zeros(model.nv)
            e[j] = 1.0
            mujoco.mj_mulM(model, data, res, e)
            diag[j] = res[j]
        i_min = np.minimum(i_min, diag)
    return tuple(float(math.floor(1.8 * i / DT)) for i in i_min)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare, do not write")
    args = p.parse_args(argv)
    bad = 0
    for sheet in SHEETS:
        text = mjcf(sheet, servo_gains(sheet))
        path = ASSETS / sheet.file
        if args.check:
            if not path.exists() or path.read_text() != text:
                print(f"{path} differs from its table", file=sys.stderr)
                bad = 1
        else:
            path.write_text(text)
            print(f"wrote {path}")
    return bad


if __name__ == "__main__":
    raise SystemExit(main())

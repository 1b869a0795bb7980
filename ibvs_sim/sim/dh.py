"""Denavit-Hartenberg tables of serial arms: forward kinematics and lever arms, pure numpy.

A :class:`DHTable` holds a maker's published table in either convention:

* **standard** (Universal Robots): link i is ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``;
  joint i turns about the z axis of frame i-1;
* **modified** (Craig; Franka Emika): link i is ``Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``,
  with ``a_i, alpha_i`` the maker's ``a_{i-1}, alpha_{i-1}``; joint i turns about the z
  axis of frame i.

``theta_i`` is the joint angle plus no offset: both makers' tables have none, so the
angles are the ones their controllers report. The flange is a fixed transform after the
last frame (the Panda's 0.107 m; identity for a UR). Independent of MuJoCo: the arms'
MJCF files are written from these tables (``tools/make_arm_mjcf.py``) and tested against
an independent model of the same tables.

Frames: ``base`` is DH frame 0 (the mounting face, z up along the first axis);
``flange`` the tool flange, z out of its face; ``cam`` the wrist camera's OpenCV frame,
``T_flange_cam`` from the flange. Lengths m, angles rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _rx(alpha: float) -> NDArray[np.float64]:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(theta: float) -> NDArray[np.float64]:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class DHTable:
    """A maker's DH table (see the module docstring for the two conventions).

    Attributes:
        name: The arm, for messages.
        a: Link lengths (n,) m (``a_{i-1}`` of the modified convention).
        d: Link offsets (n,) m.
        alpha: Link twists (n,) rad (``alpha_{i-1}`` of the modified convention).
        modified: Craig's modified convention (else the standard one).
        T_last_flange: Flange pose (4, 4) in the last DH frame.
        T_flange_cam: Camera (OpenCV) pose (4, 4) in the flange frame.
    """

    name: str
    a: tuple[float, ...]
    d: tuple[float, ...]
    alpha: tuple[float, ...]
    modified: bool
    T_last_flange: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    T_flange_cam: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.a)

    def link(self, i: int, theta: float) -> NDArray[np.float64]:
        """Transform (4, 4) of link i (0-based) from frame i-1 to frame i at angle ``theta``."""
        a, d, al = self.a[i], self.d[i], self.alpha[i]
        if self.modified:
            return _rx(al) @ _trans(a, 0.0, 0.0) @ _rz(theta) @ _trans(0.0, 0.0, d)
        return _rz(theta) @ _trans(0.0, 0.0, d) @ _trans(a, 0.0, 0.0) @ _rx(al)

    def _check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,):
            raise ValueError(f"{self.name} joint vector must have {self.n} entries, got {q.shape}")
        return q

    def fk_frames(self, q: ArrayLike) -> list[NDArray[np.float64]]:
        """Poses ``T_base_i`` (4, 4) of the DH frames 1..n for joint angles ``q`` (n,) rad."""
        q = self._check_q(q)
        T = np.eye(4)
        out = []
        for i in range(self.n):
            T = T @ self.link(i, q[i])
            out.append(T)
        return out

    def fk_flange(self, q: ArrayLike, T_world_base: ArrayLike | None = None) -> NDArray[np.float64]:
        """Flange pose ``T_world_flange`` (4, 4); the world is the base frame when omitted."""
        T = self.fk_frames(q)[-1] @ self.T_last_flange
        if T_world_base is not None:
            T = np.asarray(T_world_base, dtype=float) @ T
        return T

    def fk_camera(self, q: ArrayLike, T_world_base: ArrayLike | None = None) -> NDArray[np.float64]:
        """Wrist camera pose ``T_world_cam`` (4, 4, OpenCV frame) for joint angles ``q``."""
        return self.fk_flange(q, T_world_base) @ self.T_flange_cam

    def _offsets_after(self, i: int) -> list[float]:
        """Lengths (m) of the rigid offsets from joint i's axis out to the flange, the offset
        along joint i's own axis left out (it moves no point off that axis)."""
        out: list[float] = []
        for j in range(i, self.n):
            if self.modified:
                # frame j: Rx Tx(a_j) then joint j about z then Tz(d_j)
                if j > i:
                    out.append(abs(self.a[j]))
                    out.append(abs(self.d[j]))
            else:
                # frame j-1 -> j: joint j about z, Tz(d_j), Tx(a_j)
                if j > i:
                    out.append(abs(self.d[j]))
                out.append(abs(self.a[j]))
        if self.modified:
            # the flange transform runs along the last axis
            last = self.T_last_flange[:3, 3]
            out.append(
                float(np.hypot(last[0], last[1]))
                if i == self.n - 1
                else float(np.linalg.norm(last))
            )
        else:
            out.append(float(np.linalg.norm(self.T_last_flange[:3, 3])))
        return out

    def camera_lever_arms(self) -> NDArray[np.float64]:
        """Upper bounds (n,) m of the camera's distance from each joint's axis, any ``q``.

        The camera is at most the summed lengths of the chain beyond joint i's axis from
        it (the offset along that axis adds nothing), plus the camera's offset from the
        flange; for the last joint only the offsets across its axis count.
        """
        p = self.T_flange_cam[:3, 3]
        cam = float(np.linalg.norm(p))
        out = np.empty(self.n)
        for i in range(self.n):
            out[i] = sum(self._offsets_after(i)) + cam
        # the last joint turns the flange about its own axis (the flange's z for both makers)
        out[-1] = sum(self._offsets_after(self.n - 1)) + float(np.hypot(p[0], p[1]))
        return out


def flange_camera(p_flange_cam: ArrayLike) -> NDArray[np.float64]:
    """``T_flange_cam`` (4, 4) of a camera with axes parallel to the flange's, at ``p`` m."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(p_flange_cam, dtype=float)
    return T


__all__ = ["DHTable", "flange_camera"]

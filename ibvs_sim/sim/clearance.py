"""How far the arm's links are from the table, the table legs and the floor, and how fast
that distance changes with the joint velocities.

For every moving collision geom of the arm (the geoms that move with the second joint and
after: the base and the first joint's housing stand on the table by design) whose bounding
sphere comes within :attr:`Clearance.reach_m` of a fixed world geom's box (the table top,
its legs, the floor), MuJoCo's ``mj_geomDistance`` gives its signed distance ``d`` to the
nearest fixed geom and the nearest points ``a`` (on the arm) and ``b`` (on the world
geom). The distance changes at

    dd/dt = n . J_a(q) qd,        n = (a - b) / |a - b|

(``J_a`` the translational Jacobian (3, n) of the point ``a`` of the arm's body, world
frame), so that a row ``n . J_a`` (1, n) per geom is the distance rate per joint velocity
(m/s per rad/s). The controllers turn these rows into velocity dampers (as for the joint
positions, :mod:`ibvs_sim.control.arm`): a link may approach a fixed geom no faster than
exponentially. Distances are in metres, world frame (table top z = 0).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sim.robots import RobotSpec

#: The number of rows :meth:`Clearance.rows` returns: the nearest geoms first.
CLEARANCE_ROWS = 3


def moving_bodies(model: mujoco.MjModel, robot: RobotSpec) -> NDArray[np.bool_]:
    """Which bodies (nbody,) move with the arm's second joint and after: the base and what
    turns with the first joint in place stand on the table by design."""
    second = model.joint(robot.joint_names[1]).bodyid[0] if robot.n_joints > 1 else 0
    moving = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        a = b
        while a > 0 and a != second:
            a = model.body_parentid[a]
        moving[b] = a == second and second > 0
    return moving


class Clearance:
    """Distances of an arm's moving geoms to the scene's fixed geoms.

    Args:
        model: The compiled scene (the arm on its table).
        robot: The arm.
        reach_m: Links farther than this from every fixed geom get no row (m).
    """

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, reach_m: float = 0.1) -> None:
        self.model = model
        self.reach_m = float(reach_m)
        self._dof = robot.dof_indices(model)
        moving = moving_bodies(model, robot)
        arm_type = 2  # the arms' collision class: contype 2, conaffinity 1 (assets/*.xml)
        geoms = np.arange(model.ngeom)
        collides = (model.geom_contype & arm_type) > 0
        self.arm_geoms = geoms[moving[model.geom_bodyid] & collides]
        fixed = (model.geom_bodyid == 0) & ((model.geom_conaffinity & arm_type) > 0)
        self.world_geoms = geoms[fixed]
        # the fixed geoms' world boxes (lower and upper corners, (w, 3) each), for the
        # pairs' first test; a plane reaches infinitely far sideways and down. A geom of
        # the world body is posed by geom_pos and geom_quat themselves.
        lo = np.empty((self.world_geoms.size, 3))
        hi = np.empty((self.world_geoms.size, 3))
        R = np.empty(9)
        for i, w in enumerate(self.world_geoms):
            c = model.geom_pos[w]
            if model.geom_type[w] == mujoco.mjtGeom.mjGEOM_PLANE:
                lo[i], hi[i] = (-np.inf, -np.inf, -np.inf), (np.inf, np.inf, c[2])
            elif model.geom_type[w] == mujoco.mjtGeom.mjGEOM_BOX:
                mujoco.mju_quat2Mat(R, model.geom_quat[w])
                half = np.abs(R.reshape(3, 3)) @ model.geom_size[w]
                lo[i], hi[i] = c - half, c + half
            else:
                r = model.geom_rbound[w]
                lo[i], hi[i] = c - r, c + r
        self._world_lo = lo - self.reach_m
        self._world_hi = hi + self.reach_m
        # the coefficients of _lowest's depth per arm geom (zero where they do not apply)
        t = model.geom_type[self.arm_geoms]
        size = model.geom_size[self.arm_geoms]
        G = mujoco.mjtGeom
        sphere, capsule = t == G.mjGEOM_SPHERE, t == G.mjGEOM_CAPSULE
        cylinder, box = t == G.mjGEOM_CYLINDER, t == G.mjGEOM_BOX
        other = ~(sphere | capsule | cylinder | box)
        aabb = model.geom_aabb[self.arm_geoms]
        self._box = np.where(box[:, None], size, np.where(other[:, None], aabb[:, 3:], 0.0))
        self._offset = np.where(other[:, None], aabb[:, :3], 0.0)
        self._half = np.where(capsule | cylinder, size[:, 1], 0.0)
        self._round = np.where(sphere | capsule, size[:, 0], 0.0)
        self._rim = np.where(cylinder, size[:, 0], 0.0)
        self._aabb_c = aabb[:, :3]
        self._aabb_h = aabb[:, 3:]
        self._clear_above = float(self._world_hi[:, 2].max())  # above it, nothing is near
        self._fromto = np.empty(6)
        self._jacp = np.empty((3, model.nv))

    def _lowest(self, data: mujoco.MjData, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lowest world z (a,) of each arm geom (m): exact for spheres, capsules, cylinders
        and boxes, MuJoCo's bounding box for other shapes; ``X`` their ``geom_xmat`` rows.

        With ``Rz`` the world z row of a geom's frame and ``c = |Rz_z|`` (the vertical
        component of its axis), the depth below its centre is ``r`` (sphere), ``c h + r``
        (capsule), ``c h + r sqrt(1 - c^2)`` (cylinder), ``|Rz| . size`` (box).
        """
        Rz = X[:, 6:9]
        a = np.abs(Rz)
        c = a[:, 2]
        depth = np.einsum("ij,ij->i", a, self._box) - np.einsum("ij,ij->i", Rz, self._offset)
        depth += c * self._half + self._round
        depth += self._rim * np.sqrt(np.maximum(0.0, 1.0 - c * c))
        return data.geom_xpos[self.arm_geoms, 2] - depth

    def rows(self, data: mujoco.MjData) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The :data:`CLEARANCE_ROWS` nearest moving geoms' distance rates (k, n) (m/s per
        rad/s) and distances (k,) (m) at ``data``'s kinematics, nearest first, or None
        when no geom is within :attr:`reach_m`. Fewer near geoms: the rest are zero rows
        at an infinite distance.

        ``data`` must hold the kinematics of its ``qpos`` (``mj_kinematics``).
        """
        m = self.model
        g = self.arm_geoms
        # first the arm geoms' lowest points, for the geoms that can be near at all
        X = data.geom_xmat[g]  # (a, 9), rows of R
        cand = np.flatnonzero(self._lowest(data, X) <= self._clear_above)
        if cand.size == 0:
            return None
        R = X[cand].reshape(-1, 3, 3)
        c = data.geom_xpos[g[cand]] + (R @ self._aabb_c[cand, :, None])[:, :, 0]
        r = (np.abs(R) @ self._aabb_h[cand, :, None])[:, :, 0]
        # pairs whose boxes (the arm geom's, the world geom's grown by reach_m) overlap
        pairs = np.all(
            (c[:, None, :] + r[:, None, :] >= self._world_lo[None])
            & (c[:, None, :] - r[:, None, :] <= self._world_hi[None]),
            axis=2,
        )  # (candidates, w)
        if not pairs.any():
            return None
        found: list[tuple[float, int, NDArray[np.float64]]] = []
        fromto = self._fromto
        for ia in np.flatnonzero(pairs.any(axis=1)):
            a = g[cand[ia]]
            best = np.inf
            best_ft = None
            for w in self.world_geoms[pairs[ia]]:
                d = mujoco.mj_geomDistance(m, data, int(a), int(w), self.reach_m, fromto)
                if d < best:
                    best, best_ft = d, fromto.copy()
            if best_ft is not None and best < self.reach_m:
                found.append((best, int(a), best_ft))
        if not found:
            return None
        found.sort(key=lambda f: f[0])
        k = CLEARANCE_ROWS
        C = np.zeros((k, self._dof.size))
        dist = np.full(k, np.inf)
        for i, (d, a, ft) in enumerate(found[:k]):
            gap = ft[:3] - ft[3:]
            norm = float(np.linalg.norm(gap))
            # touching or overlapping: the normal from the world geom's centre side
            n = gap / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
            if d < 0:
                n = -n  # the segment runs from the arm's deepest point out of the world geom
            mujoco.mj_jac(m, data, self._jacp, None, ft[:3], int(m.geom_bodyid[a]))
            C[i] = n @ self._jacp[:, self._dof]
            dist[i] = d
        return C, dist


__all__ = ["CLEARANCE_ROWS", "Clearance", "moving_bodies"]

"""Which camera poses that look at the tag can the arm reach, and how well.

A *viewing pose* puts the wrist camera's optical axis through the tag centre. It is
parametrized, in the tag frame (:mod:`ibvs_sim.core.tag_geometry`), by

* ``depth`` (m): distance from the camera origin to the tag centre along the optical axis;
* ``roll`` (deg): rotation of the camera about its optical axis; 0 sees the tag upright
  (camera x along tag +x, camera y along tag -y);
* ``tilt`` (deg) and ``direction``: the angle between the optical axis and the tag normal,
  the camera displaced toward the tag's +x (direction 0 deg), +y (90), -x (180) or -y (270).

For each *branch* of the arm's inverse kinematics (the distinct solutions of the reference
pose, found from many seeds by
:func:`ibvs_sim.experiment.setup_pose.solve_joint_angles`), every grid pose is solved by
continuation: Gauss-Newton on the arm's kinematics read from its MuJoCo model
(:mod:`ibvs_sim.sim.kinematics`), warm-started from a neighbouring grid pose (tilt, then depth,
then roll away from the reference), vectorized over all chains of the grid. A pose counts
as reachable on the branch when the pose error is below
:data:`ibvs_sim.experiment.setup_pose.REACH_TOL`, the joints stay inside the model's position
limits, no joint moved by more than ``max_joint_step`` rad from its grid neighbour (so the
arm moves between them without changing branch), every point of the chain back to the
reference pose was reachable too, and the origins of the robot's ``clearance_bodies`` and the
camera stay above the table top.
Poses the Newton continuation misses are retried with ``solve_joint_angles`` from the same
seed (``exact=True``); on a redundant arm with the minimum-norm Gauss-Newton whose joints
are clamped to their ranges (:meth:`ibvs_sim.experiment.reachability.ArmReach.solve`),
which stays near the seed on the self-motion and is two orders of magnitude faster than
the least squares there. On a redundant arm a branch is a class of the signs of its
branch joints, with one root each (:func:`find_branches`).

At each pose the manipulability ``sqrt(det(J J^T))`` of the camera Jacobian (the
definition of :mod:`ibvs_sim.sim.ik`) and the smallest joint-limit margin (rad) are stored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import inv_T, make_T
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT
from ibvs_sim.experiment.reachability import ArmReach
from ibvs_sim.experiment.setup_pose import REACH_TOL, solve_joint_angles
from ibvs_sim.sim.kinematics import ChainKinematics, arm_kinematics, manipulability_batch
from ibvs_sim.sim.robots import DEFAULT_ROBOT, RobotSpec, robot_spec

#: Tilt directions (deg in the tag's x-y plane) and their names.
DIRECTION_NAMES: dict[float, str] = {0.0: "+x", 90.0: "+y", 180.0: "-x", 270.0: "-y"}

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class WorkspaceGrid:
    """The viewing poses to analyse.

    Attributes:
        depths_m: Depths along the optical axis (m), increasing.
        rolls_deg: Rotations about the optical axis (deg), increasing, containing 0.
        tilts_deg: Tilts of the optical axis from the tag normal (deg), increasing from 0.
        directions_deg: Directions of the tilt in the tag's x-y plane (deg).
    """

    depths_m: tuple[float, ...] = tuple(np.round(np.arange(0.15, 0.601, 0.05), 4))
    rolls_deg: tuple[float, ...] = tuple(np.arange(-180.0, 180.1, 15.0))
    tilts_deg: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0)
    directions_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)

    def __post_init__(self) -> None:
        for name in ("depths_m", "rolls_deg", "tilts_deg", "directions_deg"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
                raise ConfigError(f"workspace grid {name} must be a non-empty list of numbers")
            if name != "directions_deg" and np.any(np.diff(v) <= 0):
                raise ConfigError(f"workspace grid {name} must be increasing")
        if min(self.depths_m) <= 0:
            raise ConfigError("workspace grid depths_m must be positive")
        if 0.0 not in self.rolls_deg:
            raise ConfigError("workspace grid rolls_deg must contain 0")
        if self.tilts_deg[0] != 0.0 or max(self.tilts_deg) >= 90.0:
            raise ConfigError("workspace grid tilts_deg must start at 0 and stay below 90")

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(directions, tilts, depths, rolls)``."""
        return (
            len(self.directions_deg),
            len(self.tilts_deg),
            len(self.depths_m),
            len(self.rolls_deg),
        )


@dataclass
class BranchMap:
    """One IK branch's maps over the grid, arrays of shape :attr:`WorkspaceGrid.shape`.

    Attributes:
        q_root: Joint angles (n,) rad at the reference pose (the branch's seed).
        reachable: Reached, within limits, connected to the reference without a branch change.
        manipulability: ``sqrt(det(J J^T))`` of the camera Jacobian (NaN where unreachable).
        margin_rad: Smallest distance of a joint to its position limit (NaN where unreachable).
        q: Joint angles (..., n) rad (NaN where unreachable).
    """

    q_root: NDArray[np.float64]
    reachable: NDArray[np.bool_]
    manipulability: NDArray[np.float64]
    margin_rad: NDArray[np.float64]
    q: NDArray[np.float64]
    label: str = ""


@dataclass
class WorkspaceResult:
    """Maps of every branch for one set-up."""

    grid: WorkspaceGrid
    T_world_tag: NDArray[np.float64]
    ref_depth_m: float
    threshold: float
    branches: list[BranchMap] = field(default_factory=list)


# ------------------------------------------------------------------ batched kinematics


def _pose_error(T: NDArray[np.float64], T_target: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-frame pose error (N, 6) of camera poses (N, 4, 4): ``[R^T (p* - p); log(R^T R*)]``."""
    R = T[:, :3, :3]
    Rt = np.swapaxes(R, 1, 2)
    e = np.empty((T.shape[0], 6))
    e[:, :3] = np.einsum("nij,nj->ni", Rt, T_target[:, :3, 3] - T[:, :3, 3])
    e[:, 3:] = Rotation.from_matrix(Rt @ T_target[:, :3, :3]).as_rotvec()
    return e


def solve_batch(
    T_base_cam: NDArray[np.float64],
    q0: NDArray[np.float64],
    q_range: NDArray[np.float64],
    chain: ChainKinematics,
    iterations: int = 40,
    max_step: float = 0.3,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Damped Gauss-Newton for many camera poses at once.

    Args:
        T_base_cam: Target camera poses (N, 4, 4) in the base frame.
        q0: Seeds (N, n) rad.
        q_range: Joint position limits (n, 2) rad; iterates are clipped to them.
        chain: The arm's kinematics (:func:`arm_kinematics`).
        iterations: Most Newton steps.
        max_step: Largest joint step per iteration (rad).

    Returns:
        ``(q, err)``: joint angles (N, n) and the final pose-error norms (N,).
    """
    q = np.array(q0, dtype=float)
    err = np.full(q.shape[0], np.inf)
    active = np.ones(q.shape[0], dtype=bool)
    for it in range(iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        fr = chain.poses(q[idx])
        e = _pose_error(fr[:, -1], T_base_cam[idx])
        prev = err[idx]
        err[idx] = np.linalg.norm(e, axis=1)
        # converged, or (after a few steps) stuck far from the pose: out of reach from here
        done = (err[idx] < 1e-10) | ((it >= 8) & (err[idx] > 1e-4) & (err[idx] > 0.5 * prev))
        active[idx[done]] = False
        idx, e, fr = idx[~done], e[~done], fr[~done]
        if idx.size == 0:
            break
        J = chain.camera_jacobian(fr)
        JJt = J @ np.swapaxes(J, 1, 2) + 1e-8 * np.eye(6)
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, e[..., None])[..., 0])
        scale = np.minimum(1.0, max_step / np.maximum(np.abs(dq).max(axis=1), 1e-300))
        q[idx] = np.clip(q[idx] + scale[:, None] * dq, q_range[:, 0], q_range[:, 1])
    err = np.linalg.norm(_pose_error(chain.camera_poses(q), T_base_cam), axis=1)
    return q, err


# ----------------------------------------------------------------------------- poses


def viewing_pose(
    depth_m: float, roll_deg: float, tilt_deg: float, direction_deg: float
) -> NDArray[np.float64]:
    """``T_tag_cam`` (4, 4) of a viewing pose (see the module docstring)."""
    R0 = R_TAG_CV_UPRIGHT @ Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()
    T0 = make_T(R0, [0.0, 0.0, depth_m])
    phi = np.radians(direction_deg)
    axis = np.array([-np.sin(phi), np.cos(phi), 0.0])
    Rt = Rotation.from_rotvec(np.radians(tilt_deg) * axis).as_matrix()
    return make_T(Rt, np.zeros(3)) @ T0


def grid_poses(grid: WorkspaceGrid) -> NDArray[np.float64]:
    """``T_tag_cam`` of every grid pose, shape ``grid.shape + (4, 4)``."""
    out = np.empty((*grid.shape, 4, 4))
    for a, di in enumerate(grid.directions_deg):
        for b, ti in enumerate(grid.tilts_deg):
            for c, de in enumerate(grid.depths_m):
                for r, ro in enumerate(grid.rolls_deg):
                    out[a, b, c, r] = viewing_pose(de, ro, ti, di)
    return out


def joint_margin(q: NDArray[np.float64], q_range: NDArray[np.float64]) -> NDArray[np.float64]:
    """Smallest distance (rad) of any joint to its position limit, for ``q`` (..., n)."""
    return np.minimum(q - q_range[:, 0], q_range[:, 1] - q).min(axis=-1)


def model_joint_ranges(robot: str | RobotSpec = DEFAULT_ROBOT) -> NDArray[np.float64]:
    """Joint position ranges (n, 2) rad of an arm."""
    return robot_spec(robot).range_array()


# ----------------------------------------------------------------------------- branches


def _wrap(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return (np.asarray(q) + np.pi) % (2 * np.pi) - np.pi


def branch_label(q: NDArray[np.float64], robot: str | RobotSpec = DEFAULT_ROBOT) -> str:
    """Short name of an IK branch of ``q`` (n,) rad: the base joint's angle, then the sign
    of ``sin`` of each joint the robot names in :attr:`RobotSpec.branch_joints` (e.g. a
    UR's elbow and wrist 2), the joints whose sign picks the branch."""
    arm = robot_spec(robot)
    q = np.asarray(q, dtype=float)
    signs = [f"{name}{'+' if np.sin(q[j]) > 0 else '-'}" for name, j in arm.branch_joints]
    return " ".join([f"q1={_wrap(q[0]):+.2f}", *signs])


def find_branches(
    T_base_cam: NDArray[np.float64],
    q_seed: NDArray[np.float64] | None,
    q_range: NDArray[np.float64],
    n_seeds: int = 48,
    rng_seed: int = 0,
    fast: bool = False,
    robot: str | RobotSpec = DEFAULT_ROBOT,
) -> list[NDArray[np.float64]]:
    """The distinct IK solutions of one camera pose, each with joints wrapped to (-pi, pi].

    The solution from ``q_seed`` (unwrapped) comes first when it exists; the others come
    from ``n_seeds`` random seeds, deduplicated modulo 2 pi. ``fast`` solves them with
    :func:`solve_batch` instead of ``solve_joint_angles``. On a redundant arm a branch
    is a class of signs, with one root each (:func:`_redundant_branches`).
    """
    arm = robot_spec(robot)
    out: list[NDArray[np.float64]] = []
    seeds = [] if q_seed is None else [np.asarray(q_seed, dtype=float)]
    rng = np.random.default_rng(rng_seed)
    seeds += list(rng.uniform(-np.pi, np.pi, size=(n_seeds, arm.n_joints)))
    bounds = np.asarray(q_range, dtype=float)
    if arm.n_joints > 6:
        return _redundant_branches(T_base_cam, seeds, q_seed is not None, bounds, arm)
    if fast:
        targets = np.repeat(T_base_cam[None], len(seeds), 0)
        qs, errs = solve_batch(targets, np.array(seeds), q_range, arm_kinematics(arm))
    for k, s in enumerate(seeds):
        if fast:
            if errs[k] > REACH_TOL:
                continue
            q = qs[k]
        else:
            try:
                q = solve_joint_angles(T_base_cam, s, q_bounds=bounds, robot=arm)
            except ScenarioError:
                continue
        if k > 0 or q_seed is None:
            w = _wrap(q)  # the same pose; kept where the range allows it
            q = np.where((w >= q_range[:, 0]) & (w <= q_range[:, 1]), w, q)
        if all(np.abs(_wrap(q - o)).max() > 1e-3 for o in out):
            out.append(q)
    return out


def _redundant_branches(
    T_base_cam: NDArray[np.float64],
    seeds: list[NDArray[np.float64]],
    seeded: bool,
    q_range: NDArray[np.float64],
    arm: RobotSpec,
) -> list[NDArray[np.float64]]:
    """:func:`find_branches` of a redundant arm: its solutions of one pose form continua
    (the self-motion), not isolated points, so a branch is a class of the signs the robot
    names (:attr:`RobotSpec.branch_joints`), and each class gets one root, the first
    solution found in it. The scenario's seed (first when ``seeded``) is solved by least
    squares, the random ones together by :func:`solve_batch`."""
    found: dict[str, NDArray[np.float64]] = {}
    rest = seeds
    if seeded:
        rest = seeds[1:]
        try:
            q = solve_joint_angles(T_base_cam, seeds[0], q_bounds=q_range, robot=arm)
            found[branch_label(q, arm).split(" ", 1)[1]] = q
        except ScenarioError:
            pass
    if rest:
        targets = np.repeat(T_base_cam[None], len(rest), 0)
        qs, errs = solve_batch(targets, np.array(rest), q_range, arm_kinematics(arm))
        for q, e in zip(qs, errs, strict=True):
            if e <= REACH_TOL:
                found.setdefault(branch_label(q, arm).split(" ", 1)[1], q)
    return list(found.values())


# ----------------------------------------------------------------------------- analysis


def analyse_workspace(
    T_world_tag: NDArray[np.float64],
    q_seed: NDArray[np.float64] | None,
    grid: WorkspaceGrid | None = None,
    threshold: float = 0.005,
    ref_depth_m: float = 0.2,
    q_range: NDArray[np.float64] | None = None,
    T_world_base: NDArray[np.float64] | None = None,
    max_joint_step: float = 0.75,
    clearance_m: float = 0.03,
    exact: bool = True,
    branches: list[NDArray[np.float64]] | None = None,
    progress: Progress | None = None,
    robot: str | RobotSpec = DEFAULT_ROBOT,
) -> WorkspaceResult:
    """Reachability, manipulability and joint-limit margin of every branch over the grid.

    Args:
        T_world_tag: Tag pose (4, 4) in the world.
        q_seed: The scenario's IK seed (its branch comes first), or None.
        grid: The viewing poses (default :class:`WorkspaceGrid`).
        threshold: The IK's manipulability threshold (reported with the maps).
        ref_depth_m: Depth of the reference pose (roll 0, tilt 0); the nearest grid depth.
        q_range: Joint position limits (n, 2) rad (default: the robot's ranges).
        T_world_base: Robot base pose (default identity).
        max_joint_step: Largest joint change (rad) between grid neighbours on one branch.
        clearance_m: The origins of the robot's ``clearance_bodies`` and the camera stay
            this far above z = 0.
        exact: Retry poses the continuation misses with ``solve_joint_angles``.
        branches: Root joint angles to use instead of :func:`find_branches`.
        progress: Called with ``(done, total)`` as chains are solved.
        robot: The arm (a name in :data:`~ibvs_sim.sim.robots.ROBOTS` or a spec).
    """
    arm = robot_spec(robot)
    grid = grid or WorkspaceGrid()
    q_range = arm.range_array() if q_range is None else np.asarray(q_range, dtype=float)
    T_wb = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    T_base_tag = inv_T(T_wb) @ np.asarray(T_world_tag, dtype=float)
    T_tag_cam = grid_poses(grid)
    targets = np.einsum("ij,...jk->...ik", T_base_tag, T_tag_cam)
    depths = np.asarray(grid.depths_m)
    c0 = int(np.argmin(np.abs(depths - ref_depth_m)))
    r0 = grid.rolls_deg.index(0.0)
    root_T = targets[0, 0, c0, r0]
    if branches is None:
        branches = find_branches(root_T, q_seed, q_range, fast=not exact, robot=arm)
    res = WorkspaceResult(grid, np.asarray(T_world_tag, dtype=float), float(depths[c0]), threshold)
    setting = _Setting(arm, arm_kinematics(arm), q_range, max_joint_step, exact)
    _, nT, nC, nR = grid.shape
    steps = nT + nC - 1 + nR - 1
    total = len(branches) * steps
    for k, q_root in enumerate(branches):
        tick = None
        if progress:

            def tick(i: int, k: int = k) -> None:
                progress(k * steps + i, total)

        bm = _analyse_branch(
            setting, np.asarray(q_root, dtype=float), targets, (c0, r0), T_wb, clearance_m, tick
        )
        bm.label = branch_label(bm.q_root, arm)
        res.branches.append(bm)
    if progress and total == 0:
        progress(0, 0)
    return res


@dataclass(frozen=True)
class _Setting:
    """What every continuation step of one analysis shares."""

    arm: RobotSpec
    chain: ChainKinematics
    q_range: NDArray[np.float64]
    max_joint_step: float
    exact: bool

    def solve(
        self, targets: NDArray[np.float64], seeds: NDArray[np.float64], parent_ok: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Solve flat batches of targets (N, 4, 4) from seeds (N, n): ``(q, ok)``."""
        q_range = self.q_range
        q, err = solve_batch(targets, seeds, q_range, self.chain)
        if self.exact:
            bounds = np.asarray(q_range, dtype=float)
            clamped = _clamped_solver(self.arm, bounds) if self.arm.n_joints > 6 else None
            for i in np.flatnonzero(parent_ok & (err > REACH_TOL)):
                if clamped is not None:
                    qi, ok, _ = clamped.solve(seeds[i], targets[i])
                    if ok:
                        q[i], err[i] = qi, 0.0
                    continue
                try:
                    q[i] = solve_joint_angles(targets[i], seeds[i], q_bounds=bounds, robot=self.arm)
                    err[i] = 0.0
                except ScenarioError:
                    pass
        within = np.all((q >= q_range[:, 0] - 1e-9) & (q <= q_range[:, 1] + 1e-9), axis=1)
        continuous = np.abs(q - seeds).max(axis=1) <= self.max_joint_step
        return q, parent_ok & (err <= REACH_TOL) & within & continuous


def _clamped_solver(arm: RobotSpec, q_range: NDArray[np.float64]) -> ArmReach:
    """The retry solver of a redundant arm: minimum-norm Gauss-Newton from the seed with
    each joint clamped to ``q_range`` (n, 2) rad (:meth:`ArmReach.solve`), in the base
    frame. Least squares from the seed, as for a six-joint arm, wanders along the
    self-motion and takes about a hundred times as long."""
    reach = ArmReach(arm)
    reach.limits = np.asarray(q_range, dtype=float)
    return reach


def _analyse_branch(
    setting: _Setting,
    q_root: NDArray[np.float64],
    targets: NDArray[np.float64],
    ref: tuple[int, int],
    T_wb: NDArray[np.float64],
    clearance_m: float,
    tick: Callable[[int], None] | None = None,
) -> BranchMap:
    nD, nT, nC, nR = targets.shape[:4]
    nq = setting.arm.n_joints
    step = 0

    def advance() -> None:
        nonlocal step
        step += 1
        if tick:
            tick(step)

    c0, r0 = ref
    q = np.full((nD, nT, nC, nR, nq), np.nan)
    ok = np.zeros((nD, nT, nC, nR), dtype=bool)
    # spine 1: tilt 0 -> max at the reference depth and roll 0, all directions at once
    seed = np.tile(q_root, (nD, 1))
    pok = np.ones(nD, dtype=bool)
    for b in range(nT):
        qs, oks = setting.solve(targets[:, b, c0, r0], seed, pok)
        q[:, b, c0, r0], ok[:, b, c0, r0] = qs, oks
        seed = np.where(oks[:, None], qs, seed)
        pok = oks
        advance()
    # spine 2: depth away from the reference at roll 0, every (direction, tilt) at once
    for rng_c in (range(c0 + 1, nC), range(c0 - 1, -1, -1)):
        seed = q[:, :, c0, r0].reshape(-1, nq).copy()
        pok = ok[:, :, c0, r0].reshape(-1).copy()
        seed[~pok] = q_root
        for c in rng_c:
            qs, oks = setting.solve(targets[:, :, c, r0].reshape(-1, 4, 4), seed, pok)
            q[:, :, c, r0], ok[:, :, c, r0] = qs.reshape(nD, nT, nq), oks.reshape(nD, nT)
            seed = np.where(oks[:, None], qs, seed)
            pok = oks
            advance()
    # chains: roll away from 0 in both senses, every (direction, tilt, depth) at once
    for rng_r in (range(r0 + 1, nR), range(r0 - 1, -1, -1)):
        seed = q[:, :, :, r0].reshape(-1, nq).copy()
        pok = ok[:, :, :, r0].reshape(-1).copy()
        seed[~pok] = q_root
        for r in rng_r:
            qs, oks = setting.solve(targets[:, :, :, r].reshape(-1, 4, 4), seed, pok)
            q[:, :, :, r], ok[:, :, :, r] = qs.reshape(nD, nT, nC, nq), oks.reshape(nD, nT, nC)
            seed = np.where(oks[:, None], qs, seed)
            pok = oks
            advance()
    flat = q.reshape(-1, nq)
    fr = setting.chain.poses(np.nan_to_num(flat))
    points = np.concatenate(
        [setting.chain.origins(fr, setting.arm.clearance_bodies), fr[:, -1:, :3, 3]], axis=1
    )
    z_world = points @ T_wb[2, :3] + T_wb[2, 3]
    clear = (z_world >= clearance_m).all(axis=1).reshape(ok.shape)
    ok &= clear
    man = manipulability_batch(setting.chain.camera_jacobian(fr)).reshape(ok.shape)
    margin = joint_margin(np.nan_to_num(flat), setting.q_range).reshape(ok.shape)
    q[~ok] = np.nan
    return BranchMap(
        q_root=q_root,
        reachable=ok,
        manipulability=np.where(ok, man, np.nan),
        margin_rad=np.where(ok, margin, np.nan),
        q=q,
    )


# ----------------------------------------------------------------------------- summaries


def envelope_mask(
    grid: WorkspaceGrid, max_depth_m: float, max_tilt_deg: float, min_depth_m: float = 0.0
) -> NDArray[np.bool_]:
    """Grid points (``grid.shape``) with ``min_depth <= depth <= max_depth``, tilt <= max_tilt."""
    d = np.asarray(grid.depths_m)
    t = np.asarray(grid.tilts_deg)
    m_d = (d >= min_depth_m - 1e-9) & (d <= max_depth_m + 1e-9)
    m_t = t <= max_tilt_deg + 1e-9
    return np.broadcast_to(m_t[None, :, None, None] & m_d[None, None, :, None], grid.shape)


def branch_summary(
    res: WorkspaceResult, bm: BranchMap, envelope: NDArray[np.bool_], factor: float = 2.0
) -> dict[str, float]:
    """Coverage numbers of one branch over an envelope mask (``grid.shape``).

    Returns:
        ``reachable``: fraction of envelope poses reachable; ``good``: fraction reachable
        with manipulability >= ``factor`` x threshold; ``min_manipulability`` and
        ``min_margin_rad`` over the reachable envelope poses (NaN if none).
    """
    n = max(int(envelope.sum()), 1)
    reach = bm.reachable & envelope
    good = reach & (np.nan_to_num(bm.manipulability) >= factor * res.threshold)
    return {
        "reachable": float(reach.sum()) / n,
        "good": float(good.sum()) / n,
        "min_manipulability": float(np.nanmin(bm.manipulability[reach])) if reach.any() else np.nan,
        "min_margin_rad": float(np.nanmin(bm.margin_rad[reach])) if reach.any() else np.nan,
    }


def measured_envelope(
    res: WorkspaceResult, bm: BranchMap, factor: float = 2.0, min_depth_m: float | None = None
) -> dict[str, float]:
    """The largest ``depth_min..depth_max x all rolls x tilt <= t`` box fully good on a branch.

    Good means reachable with manipulability >= ``factor`` x threshold, in every direction.
    Searches boxes whose depth range contains the reference depth; returns the one with the
    most grid points (``max_tilt_deg`` is NaN when not even the reference depth is good)
    and, in ``by_tilt``, ``[max tilt, min depth, max depth]`` of the box for each tilt.
    """
    g = res.grid
    good = bm.reachable & (np.nan_to_num(bm.manipulability) >= factor * res.threshold)
    col = good.all(axis=(0, 3))  # (tilts, depths): good for every direction and roll
    d = np.asarray(g.depths_m)
    c0 = int(np.argmin(np.abs(d - res.ref_depth_m)))
    best: dict = {
        "min_depth_m": np.nan,
        "max_depth_m": np.nan,
        "max_tilt_deg": np.nan,
        "points": 0,
        "by_tilt": [],
    }
    by_tilt = []
    for b in range(len(g.tilts_deg)):
        ok_d = col[: b + 1].all(axis=0)
        if not ok_d[c0]:
            break
        lo = c0
        while lo > 0 and ok_d[lo - 1] and (min_depth_m is None or d[lo - 1] >= min_depth_m):
            lo -= 1
        hi = c0
        while hi < len(d) - 1 and ok_d[hi + 1]:
            hi += 1
        by_tilt.append([float(g.tilts_deg[b]), float(d[lo]), float(d[hi])])
        best["by_tilt"] = list(by_tilt)
        pts = (b + 1) * (hi - lo + 1)
        if pts >= best["points"]:
            best = {
                "min_depth_m": float(d[lo]),
                "max_depth_m": float(d[hi]),
                "max_tilt_deg": float(g.tilts_deg[b]),
                "points": pts,
                "by_tilt": list(by_tilt),
            }
    return best

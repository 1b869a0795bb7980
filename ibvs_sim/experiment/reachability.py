"""Whether an image-space task is within an arm's reach, decided before the episode.

The check knows nothing of the controller. It takes the camera pose of the scenario's
start (``features.initial_px``) and of its goal (``features.desired_px``), both in the
world through the target's pose at t = 0, and follows the *straight camera path*
between them: the camera centre on the line segment, its orientation on the shortest
rotation (slerp), in steps of at most :attr:`ReachSettings.step_m` and
:attr:`ReachSettings.step_deg`. At every step the joint angles are continued from the
step before (damped Gauss-Newton on the arm's MuJoCo kinematics, minimum-norm steps, so
the arm stays on the start's branch), each joint kept inside its *usable range*: its
position range less :data:`~ibvs_sim.control.arm.POSITION_MARGIN` at each end, where
the controllers' position dampers stop it. On a redundant arm the remaining freedom
centres the joints a little per step (as the null-space term of :mod:`ibvs_sim.sim.ik`
does) and, where a joint would leave its usable range, the others make up the pose
while it is clamped there. The task is **within reach** when every step's pose is met
(error below :data:`~ibvs_sim.experiment.setup_pose.REACH_TOL`) with no joint at an end
of its usable range, and every moving geom of the arm stays
:attr:`ReachSettings.clearance_m` clear of the table and the floor all along (MuJoCo's
collision detection on the arm's own model).

On a redundant arm the start pose leaves one joint motion free (the self-motion), and
where on it the arm starts decides how far each joint can turn. :func:`plan_start`
keeps the least-squares start of :func:`~ibvs_sim.experiment.setup_pose.initial_state`
when its path is within reach; otherwise it tries start postures along the self-motion
(nearest first, then from seeds with the last joint turned across its range) and takes
the first whose path keeps every joint :attr:`ReachSettings.keep_margin_deg` inside its
usable range, else the one with the largest margin. A six-joint arm has one posture per
branch and keeps its usual start. A task that no posture reaches is refused with
:class:`~ibvs_sim.core.errors.OutOfReachError`, one line naming the arm and the reason:
the joint and the angle the goal pose needs when continued along the path with that
joint's range lifted, or the link that meets the table.

A moving target is checked at its pose at t = 0.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from ibvs_sim.control.arm import POSITION_MARGIN
from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import OutOfReachError, ScenarioError
from ibvs_sim.core.frames import so3_log
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.setup_pose import (
    REACH_TOL,
    camera_pose_for_features,
    initial_state,
    solve_joint_angles,
    target_pose,
)
from ibvs_sim.sim.clearance import moving_bodies
from ibvs_sim.sim.robots import RobotSpec, robot_spec


@dataclass(frozen=True)
class ReachSettings:
    """Settings of the check (module docstring).

    Attributes:
        step_m: Largest camera displacement between two path steps (m).
        step_deg: Largest camera rotation between two path steps (deg).
        clearance_m: Smallest distance (m) of the arm's moving geoms from the table and floor.
        centring: Null-space joint centring per path step on a redundant arm: the fraction
            of each joint's distance from the middle of its range removed per step (in the
            null space only).
        postures: Most start postures sampled on a redundant arm's self-motion.
        roll_seeds: Extra start solutions on a redundant arm: the scenario's seed with
            its last joint at this many angles spread over its range.
        posture_step_rad: Joint-space distance (rad) between two sampled postures.
        iterations: Most Gauss-Newton iterations per path step.
        keep_margin_deg: The least-squares start is kept when its path keeps every joint
            inside its usable range (never at its end); otherwise the first other posture
            (the nearest along the self-motion first) whose path keeps every joint this
            far inside is taken.
        tie_margin_deg: Otherwise the posture whose path keeps the largest margin; a later
            one must beat an earlier one by more than this.
    """

    step_m: float = 0.005
    step_deg: float = 1.0
    clearance_m: float = 0.005
    centring: float = 0.02
    postures: int = 32
    roll_seeds: int = 5
    posture_step_rad: float = 0.25
    iterations: int = 25
    keep_margin_deg: float = 5.0
    tie_margin_deg: float = 1.0


def _check_settings(s: ReachSettings) -> None:
    """Refuse settings a check cannot run with, in one line naming the field."""
    check_fields("ReachSettings", s, ("step_m", "step_deg", "clearance_m"), "> 0")
    check_fields("ReachSettings", s, ("posture_step_rad",), "> 0")
    check_fields("ReachSettings", s, ("postures", "roll_seeds", "iterations"), "int >= 1")
    check_fields("ReachSettings", s, ("centring", "keep_margin_deg", "tie_margin_deg"), ">= 0")


@dataclass
class PathResult:
    """The straight camera path followed from one start posture.

    Attributes:
        q: Joint angles (K, n) rad of the steps reached (the first is the start).
        fraction: How far along the path the last reached step lies, in [0, 1].
        reached: Whether the goal was reached.
        joint: Index of the joint whose limit stopped the path (-1: none).
        contact: ``(arm geom's body, world geom)`` names where the arm met the table or
            floor, or None.
        min_margin_rad: Smallest joint-limit margin (rad) over the steps reached.
        needed_rad: The angle (rad) the stopping joint needs at the goal when its range
            is not enforced (NaN: unknown).
        beaten: Given up because another start posture's path keeps a larger margin.
    """

    q: NDArray[np.float64]
    fraction: float
    reached: bool
    joint: int = -1
    contact: tuple[str, str] | None = None
    min_margin_rad: float = float("nan")
    needed_rad: float = float("nan")
    beaten: bool = False


def camera_path(
    T_start: NDArray[np.float64], T_goal: NDArray[np.float64], step_m: float, step_deg: float
) -> NDArray[np.float64]:
    """Camera poses (K, 4, 4) from ``T_start`` to ``T_goal`` (both included): the centre on
    the segment, the orientation by slerp, steps of at most ``step_m`` m and ``step_deg``."""
    dp = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
    R = Rotation.from_matrix(np.stack([T_start[:3, :3], T_goal[:3, :3]]))
    angle = float((R[0].inv() * R[1]).magnitude())
    k = max(1, int(np.ceil(max(dp / step_m, np.degrees(angle) / step_deg))))
    s = np.linspace(0.0, 1.0, k + 1)
    out = np.tile(np.eye(4), (k + 1, 1, 1))
    out[:, :3, :3] = Slerp([0.0, 1.0], R)(s).as_matrix()
    out[:, :3, 3] = T_start[:3, 3] + s[:, None] * (T_goal[:3, 3] - T_start[:3, 3])
    return out


class ArmReach:
    """An arm's own model (table and floor, no target) for the check's kinematics and
    clearances. Poses are in the world frame, the base at the origin.

    Args:
        robot: The arm.
        settings: The check's settings.
    """

    def __init__(self, robot: str | RobotSpec, settings: ReachSettings | None = None) -> None:
        self.arm = robot_spec(robot)
        if settings is not None:
            _check_settings(settings)
        self.settings = settings or ReachSettings()
        m = mujoco.MjModel.from_xml_path(self.arm.mjcf_path())
        m.geom_margin[:] = self.settings.clearance_m
        self.model = m
        self.data = mujoco.MjData(m)
        self.site = m.site(self.arm.camera_site).id
        self.qadr = self.arm.qpos_indices(m)
        self.dadr = self.arm.dof_indices(m)
        # the usable ranges: the controllers' position dampers stop this far short
        self.limits = self.arm.position_limits() + np.array([POSITION_MARGIN, -POSITION_MARGIN])
        lim = np.isfinite(self.limits).all(axis=1)
        self.mid = np.where(lim, np.nan_to_num(self.limits).mean(axis=1), 0.0)
        self.limited = lim
        # the geoms that move with a joint after the first
        self.moving_geom = moving_bodies(m, self.arm)[m.geom_bodyid]
        self.world_geom = m.geom_bodyid == 0
        self._jp = np.empty((3, m.nv))
        self._jr = np.empty((3, m.nv))

    # ------------------------------------------------------------------ kinematics

    def _set(self, q: NDArray[np.float64]) -> None:
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def pose_jacobian(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray]:
        """Camera pose ``T_world_cam`` (4, 4) and body Jacobian (6, n) at ``q`` (rad)."""
        self._set(q)
        d = self.data
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_jacSite(self.model, d, self._jp, self._jr, self.site)
        R = d.site_xmat[self.site].reshape(3, 3)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = d.site_xpos[self.site]
        J = np.vstack([R.T @ self._jp[:, self.dadr], R.T @ self._jr[:, self.dadr]])
        return T, J

    def contact(self, q: NDArray[np.float64]) -> tuple[str, str] | None:
        """``(body, geom)`` names of a moving arm geom closer than the clearance to a world
        geom (table top, floor) at ``q``, or None."""
        self._set(q)
        d = self.data
        low = d.geom_xpos[self.moving_geom, 2] - self.model.geom_rbound[self.moving_geom]
        if float(low.min()) > self.settings.clearance_m:  # all above the table top: no contact
            return None
        mujoco.mj_collision(self.model, d)
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if self.moving_geom[g2] and self.world_geom[g1]:
                g1, g2 = g2, g1
            if self.moving_geom[g1] and self.world_geom[g2]:
                m = self.model
                return m.body(int(m.geom_bodyid[g1])).name, m.geom(g2).name
        return None

    def margin(self, q: NDArray[np.float64]) -> float:
        """Smallest distance (rad) of a limited joint from its range's ends."""
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        m = np.minimum(q - lo, hi - q)
        return float(np.min(np.where(self.limited, m, np.inf), initial=np.inf))

    # ------------------------------------------------------------------ one pose

    def solve(
        self,
        q: NDArray[np.float64],
        T_goal: NDArray[np.float64],
        centring: float = 0.0,
        free_joint: int = -1,
    ) -> tuple[NDArray[np.float64], bool, int]:
        """Joint angles near ``q`` that put the camera at ``T_goal`` within the ranges.

        Returns:
            ``(q, ok, joint)``: the angles, whether the pose error fell below
            ``REACH_TOL``, and a joint that had to be clamped at an end of its range on
            the way (-1: none).
            ``free_joint``'s range is not enforced (to ask what angle a pose needs).
        """
        lo, hi = self.limits[:, 0].copy(), self.limits[:, 1].copy()
        if free_joint >= 0:
            lo[free_joint], hi[free_joint] = -np.inf, np.inf
        n = q.size
        q = q.copy()
        clamped = -1
        nudge = None
        if centring > 0 and n > 6:
            nudge = np.where(self.limited, -centring * (q - self.mid), 0.0)
        for _ in range(self.settings.iterations):
            T, J = self.pose_jacobian(q)
            e = _pose_error(T, T_goal)
            if float(np.linalg.norm(e)) < REACH_TOL * 0.1:
                return q, True, clamped
            fixed = np.zeros(n, dtype=bool)
            dq = np.zeros(n)
            for _ in range(n):
                free = ~fixed
                Jf = J[:, free]
                r = e - J[:, fixed] @ dq[fixed]
                Jp = _min_norm(Jf)
                step = Jp @ r
                if nudge is not None:
                    step += nudge[free] - Jp @ (Jf @ nudge[free])
                dq[free] = step
                qn = q + dq
                out = free & ((qn < lo) | (qn > hi))
                if not out.any():
                    break
                fixed |= out
                dq[out] = np.clip(qn[out], lo[out], hi[out]) - q[out]
                clamped = int(np.flatnonzero(out)[0])
            big = float(np.abs(dq).max())
            if big > 0.3:
                dq *= 0.3 / big
            q = np.clip(q + dq, lo, hi)
            nudge = None  # centre once per pose, on its first step
        T, _ = self.pose_jacobian(q)
        ok = float(np.linalg.norm(_pose_error(T, T_goal))) < REACH_TOL
        return q, ok, clamped

    # ------------------------------------------------------------------ a path

    def follow(
        self, q0: NDArray[np.float64], poses: NDArray[np.float64], above: float = -np.inf
    ) -> PathResult:
        """Follow camera poses (K, 4, 4) from joint angles ``q0`` (the first pose's).

        ``above``: give up (a result that is not ``reached``, ``joint`` -1) as soon as the
        joint-limit margin falls to it (rad): a path that cannot beat a better one.
        """
        s = self.settings
        qs = [np.asarray(q0, dtype=float)]
        K = len(poses)
        margin = self.margin(qs[0])
        hit = self.contact(qs[0])
        if hit is not None:
            return PathResult(np.array(qs), 0.0, False, contact=hit, min_margin_rad=margin)
        for k in range(1, K):
            q, ok, joint = self.solve(qs[-1], poses[k], s.centring)
            frac = (k - 1) / (K - 1)
            if not ok:
                r = PathResult(np.array(qs), frac, False, joint=joint, min_margin_rad=margin)
                if joint >= 0:
                    r.needed_rad = self._needed(qs[-1], poses[k:], joint)
                return r
            hit = self.contact(q)
            if hit is not None:
                return PathResult(np.array(qs), frac, False, contact=hit, min_margin_rad=margin)
            at_end = joint if joint >= 0 else self._at_end(q)
            if at_end >= 0:  # held at the end of its usable range: the path needs it beyond
                r = PathResult(np.array(qs), frac, False, joint=at_end, min_margin_rad=0.0)
                r.needed_rad = self._needed(qs[-1], poses[k:], at_end)
                return r
            margin = min(margin, self.margin(q))
            qs.append(q)
            if margin <= above:
                return PathResult(np.array(qs), frac, False, min_margin_rad=margin, beaten=True)
        return PathResult(np.array(qs), 1.0, True, min_margin_rad=margin)

    def _at_end(self, q: NDArray[np.float64]) -> int:
        """A limited joint at an end of its usable range at ``q`` (-1: none)."""
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        m = np.where(self.limited, np.minimum(q - lo, hi - q), np.inf)
        j = int(np.argmin(m))
        return j if m[j] <= 1e-9 else -1

    def _needed(self, q: NDArray[np.float64], poses: NDArray[np.float64], joint: int) -> float:
        """The angle (rad) ``joint`` reaches at the last of ``poses`` when its range is not
        enforced (NaN when even then the path is lost)."""
        for T in poses:
            q, ok, _ = self.solve(q, T, self.settings.centring, free_joint=joint)
            if not ok:
                return float("nan")
        return float(q[joint])

    # ------------------------------------------------------------------ start postures

    def postures(
        self, q0: NDArray[np.float64], T_start: NDArray[np.float64], most: int
    ) -> list[NDArray[np.float64]]:
        """Start postures (rad) of the same camera pose: ``q0`` first, then samples along
        the self-motion of a redundant arm both ways from it, alternating, inside the
        ranges (a six-joint arm: ``q0`` only)."""
        s = self.settings
        out = [np.asarray(q0, dtype=float)]
        if self.arm.n_joints <= 6 or most <= 1:
            return out
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        ways: list[list[NDArray]] = []
        for sign in (1.0, -1.0):
            q = out[0].copy()
            prev_n = None
            found: list[NDArray] = []
            for _ in range(int(2 * np.pi / s.posture_step_rad) + 1):
                _, J = self.pose_jacobian(q)
                n = np.linalg.svd(J)[2][-1]
                if prev_n is None:
                    n = sign * n
                elif n @ prev_n < 0:
                    n = -n
                prev_n = n
                q_try = q + s.posture_step_rad * n
                if np.any(q_try < lo) or np.any(q_try > hi):
                    break
                q_new, ok, _ = self.solve(q_try, T_start)
                if not ok or np.any(q_new <= lo) or np.any(q_new >= hi):
                    break
                q = q_new
                found.append(q)
                if len(found) * 2 >= most:
                    break
            ways.append(found)
        for a, b in zip(ways[0] + [None] * 99, ways[1] + [None] * 99, strict=False):
            if a is None and b is None:
                break
            out.extend(x for x in (a, b) if x is not None)
        return out[:most]


def _pose_error(T: NDArray[np.float64], T_goal: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-frame pose error (6,) ``[R^T (p* - p); log(R^T R*)]``."""
    R = T[:3, :3]
    e = np.empty(6)
    e[:3] = R.T @ (T_goal[:3, 3] - T[:3, 3])
    e[3:] = so3_log(R.T @ T_goal[:3, :3])
    return e


def _min_norm(J: NDArray[np.float64]) -> NDArray[np.float64]:
    """The minimum-norm right inverse (n, 6) of ``J`` (6, n), damped by 1e-10 so that a
    rank-deficient ``J`` (joints clamped) gives its least-squares steps."""
    return np.linalg.solve(J @ J.T + 1e-10 * _EYE6, J).T


_EYE6 = np.eye(6)


@lru_cache(maxsize=4)
def arm_reach(robot: str) -> ArmReach:
    """The check's model of a shipped arm (one per process)."""
    return ArmReach(robot)


@dataclass
class StartPlan:
    """The outcome of :func:`plan_start`.

    Attributes:
        T_world_tag: Target pose at t = 0 (4, 4).
        q0: Joint angles (n,) rad the episode starts from.
        path: The straight camera path followed from ``q0``.
        postures: How many start postures were tried.
    """

    T_world_tag: NDArray[np.float64]
    q0: NDArray[np.float64]
    path: PathResult
    postures: int


def task_poses(scenario: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(T_world_cam_start, T_world_cam_goal)`` (4, 4) of a scenario, the target at t = 0."""
    T_world_tag = target_pose(scenario.target)
    T0 = T_world_tag @ camera_pose_for_features(scenario, scenario.initial_px)
    T1 = T_world_tag @ camera_pose_for_features(scenario, scenario.desired_px)
    return T0, T1


#: Plans of the latest tasks (default settings), by what decides them: a suite runs each
#: task once per controller.
_PLANS: dict[tuple[object, ...], StartPlan | str] = {}
_MAX_PLANS = 64


def _plan_key(scenario: Scenario) -> tuple[object, ...]:
    t = scenario.target
    return (
        scenario.name,
        scenario.robot.model,
        tuple(scenario.robot.q_seed),
        np.asarray(scenario.initial_px, dtype=float).tobytes(),
        np.asarray(scenario.desired_px, dtype=float).tobytes(),
        tuple(t.position_m),
        tuple(t.rpy_deg),
        t.side_m,
        repr(scenario.intrinsics),
    )


def plan_start(scenario: Scenario, settings: ReachSettings | None = None) -> StartPlan:
    """The episode's start (target pose, joint angles) after the reach check.

    Raises:
        OutOfReachError: No start posture follows the straight camera path to the goal
            (module docstring); the message is one line naming the arm and the reason.
        ScenarioError: The start itself is out of reach (from :func:`initial_state`).
    """
    key = _plan_key(scenario) if settings is None else None
    hit = None if key is None else _PLANS.get(key)
    if isinstance(hit, str):
        raise OutOfReachError(hit)
    if hit is not None:
        return StartPlan(hit.T_world_tag.copy(), hit.q0.copy(), hit.path, hit.postures)
    try:
        plan = _plan_start(scenario, settings)
    except OutOfReachError as exc:
        if key is not None:
            _remember(key, str(exc))
        raise
    if key is not None:
        _remember(key, plan)
    return StartPlan(plan.T_world_tag.copy(), plan.q0.copy(), plan.path, plan.postures)


def _remember(key: tuple[object, ...], value: StartPlan | str) -> None:
    if len(_PLANS) >= _MAX_PLANS:
        _PLANS.pop(next(iter(_PLANS)))
    _PLANS[key] = value


def _plan_start(scenario: Scenario, settings: ReachSettings | None) -> StartPlan:
    T_world_tag, q_ls = initial_state(scenario)
    reach = (
        arm_reach(scenario.robot.model)
        if settings is None
        else ArmReach(scenario.robot.model, settings)
    )
    T0, T1 = task_poses(scenario)
    poses = camera_path(T0, T1, reach.settings.step_m, reach.settings.step_deg)
    tried = 0
    best: tuple[NDArray[np.float64], PathResult] | None = None
    furthest: PathResult | None = None
    keep = np.radians(reach.settings.keep_margin_deg)
    tie = np.radians(reach.settings.tie_margin_deg)
    for q in start_postures(scenario, reach, q_ls, poses[0]):
        tried += 1
        r = reach.follow(q, poses, -np.inf if best is None else best[1].min_margin_rad + tie)
        if r.reached:
            best = (q, r)
            if r.min_margin_rad >= (keep if tried > 1 else 1e-9):  # the first with room
                break
        elif not r.beaten and (furthest is None or r.fraction > furthest.fraction):
            furthest = r
    if best is None:
        assert furthest is not None
        raise OutOfReachError(out_of_reach_message(scenario, reach, furthest, tried))
    return StartPlan(T_world_tag, best[0], best[1], tried)


def start_postures(
    scenario: Scenario, reach: ArmReach, q_ls: NDArray[np.float64], T_start: NDArray[np.float64]
) -> Iterator[NDArray[np.float64]]:
    """The start postures :func:`plan_start` tries, in order: ``q_ls`` (the least-squares
    start) and, on a redundant arm, samples of its self-motion (nearest first), then the
    solutions from the scenario's seed with its last joint (the flange's roll) set across
    its range, each with samples of its own self-motion. Made as they are asked for."""
    yield q_ls
    if reach.arm.n_joints <= 6:
        return
    s = reach.settings
    per_root = max(1, s.postures // (s.roll_seeds + 1))
    seen = [q_ls]
    lo, hi = reach.limits[-1]
    seed = np.asarray(scenario.robot.q_seed, dtype=float)
    roots = [None, *np.linspace(lo, hi, s.roll_seeds + 2)[1:-1]]
    for a in roots:
        if a is None:
            root = q_ls
        else:
            trial = seed.copy()
            trial[-1] = a
            try:
                root = solve_joint_angles(T_start, trial, robot=reach.arm)
            except ScenarioError:
                continue
        for q in reach.postures(root, T_start, per_root):
            if all(float(np.abs(q - o).max()) > 1e-3 for o in seen):
                seen.append(q)
                yield q


def out_of_reach_message(scenario: Scenario, reach: ArmReach, r: PathResult, postures: int) -> str:
    """The one-line refusal of a task (see :func:`plan_start`)."""
    arm = reach.arm
    where = f"{round(100 * r.fraction)} % of the way"
    if r.contact is not None:
        body, geom = r.contact
        why = (
            f"on the straight camera path to the goal its {body} comes within "
            f"{reach.settings.clearance_m * 1000:g} mm of the {geom.replace('_', ' ')} at {where}"
        )
    elif r.joint >= 0:
        lo, hi = np.degrees(arm.position_limits()[r.joint])
        name = f"joint {r.joint + 1}"
        if arm.joint_names[r.joint].replace("_", "") != f"joint{r.joint + 1}":
            name += f" ({arm.joint_names[r.joint]})"
        rng = (
            f"range {lo:.0f} to {hi:.0f} deg, of which the controllers keep "
            f"{np.degrees(POSITION_MARGIN):.1f} deg at each end"
        )
        if np.isfinite(r.needed_rad):
            why = (
                f"the goal camera pose needs {name} at {np.degrees(r.needed_rad):.0f} deg "
                f"({rng}) when continued from the start along the straight camera path"
            )
        else:
            why = f"on the straight camera path to the goal {name} reaches its limit ({rng}) "
            why += f"at {where}"
    else:
        why = f"the straight camera path to the goal leaves the arm's workspace at {where}"
    tried = f" from any of {postures} start postures" if postures > 1 else ""
    return f"{scenario.name} is out of the {arm.label}'s reach{tried}: {why}"

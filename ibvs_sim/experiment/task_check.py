"""Checks that an image-space task (initial and desired tag corners) is well posed.

A scenario's ``initial_px`` and ``desired_px`` are four pixel points p1..p4, the tag's
bottom-right, top-right, top-left and bottom-left corners. Each set must be something the
wrist camera can see of the square tag:

1. **distinct**: every two corners at least :data:`MIN_SEPARATION_PX` apart;
2. **not collinear**: every corner at least :data:`MIN_TURN_PX` from the line through its
   two neighbours (every three of four corners are such a triple);
3. **convex**: the outline p1-p2-p3-p4 turns the same way at every corner (a
   self-intersecting "bow-tie" or dented outline fails);
4. **order**: the outline runs counter-clockwise on the screen (u right, v down), as the
   documented order does for a tag seen from the front; clockwise is the tag seen from
   behind (a mirrored order);
5. **inside**: the initial corners inside the image, the desired ones inside the
   controller's output bounds ``[u_min_px, u_max_px] x [v_min_px, v_max_px]``;
6. **a square**: some camera pose projects a square of the scenario's side ``side_m``
   onto the corners with every corner within :data:`MAX_SQUARE_RESIDUAL_PX` of its
   projection and every corner in front of the camera (Z > 0). Any convex quadrilateral
   is a homography of a square, but with the intrinsics known only the quadrilaterals a
   real view produces fit; a 160 x 100 px rectangle at the image centre does not.

Pixel rounding of the corners (0.5 px per coordinate) and the paper's Table 3 (whose
Test 2 start fits a square to 1.24 px) pass rule 6.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import transform_points
from ibvs_sim.core.pose import pose_from_features
from ibvs_sim.core.tag_geometry import corners_in_tag

#: Smallest distance between two corners (px).
MIN_SEPARATION_PX = 2.0
#: Smallest distance of a corner from the line through its two neighbours (px).
MIN_TURN_PX = 1.0
#: Largest distance of a corner from the best projection of the square tag (px).
MAX_SQUARE_RESIDUAL_PX = 2.0

_NAMES = ("p1", "p2", "p3", "p4")


def _fmt(p: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{x:g}" for x in np.round(p, 2)) + "]"


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def outline_problem(points_px: ArrayLike) -> str | None:
    """What is wrong with the outline p1..p4 (rules 1 to 4), or None when nothing is.

    Args:
        points_px: Four pixel points (4, 2) in order p1..p4.
    """
    P = np.asarray(points_px, dtype=float).reshape(4, 2)
    for i in range(4):
        for j in range(i + 1, 4):
            d = float(np.linalg.norm(P[i] - P[j]))
            if d < MIN_SEPARATION_PX:
                return (
                    f"{_NAMES[i]} {_fmt(P[i])} and {_NAMES[j]} {_fmt(P[j])} are {d:.3g} px "
                    f"apart; the four corners must be distinct (at least {MIN_SEPARATION_PX:g} "
                    "px apart)"
                )
    turns = []
    for i in range(4):
        a, b, c = P[i - 1], P[i], P[(i + 1) % 4]
        z = _cross(b - a, c - b)
        off = abs(_cross(c - a, b - a)) / float(np.linalg.norm(c - a))
        if off < MIN_TURN_PX:
            trio = ", ".join(_NAMES[k] for k in sorted(((i - 1) % 4, i, (i + 1) % 4)))
            return (
                f"{trio} are collinear ({_NAMES[i]} is {off:.3g} px from the line through "
                f"its neighbours, at least {MIN_TURN_PX:g} px needed); no three corners of "
                "a square's view lie on one line"
            )
        turns.append(z)
    signs = np.sign(turns)
    if not (np.all(signs > 0) or np.all(signs < 0)):
        if int(signs.sum()) == 0:
            return (
                "the outline p1-p2-p3-p4 crosses itself (a bow-tie order); give the corners "
                "in order around the tag"
            )
        odd = [_NAMES[i] for i in range(4) if signs[i] != np.sign(signs.sum())]
        return (
            f"the outline p1-p2-p3-p4 is not convex (dented at {', '.join(odd)}); a "
            "square's view is a convex quadrilateral"
        )
    if signs[0] > 0:
        return (
            "p1-p2-p3-p4 run clockwise on the screen, i.e. the tag seen from behind (a "
            "mirrored order); the order is p1 bottom-right, p2 top-right, p3 top-left, "
            "p4 bottom-left of the tag, counter-clockwise on the screen"
        )
    return None


def square_fit(
    points_px: ArrayLike, side_m: float, intrinsics: Intrinsics
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Residuals (4,) px and depths Z (4,) m of the best view of the square tag.

    The view is the PnP pose used to place the camera
    (:func:`ibvs_sim.core.pose.pose_from_features`).

    Raises:
        ConfigError: No pose at all (degenerate points).
    """
    P = np.asarray(points_px, dtype=float).reshape(4, 2)
    corners = corners_in_tag(side_m)
    T_cam_tag = pose_from_features(P, corners, intrinsics)
    X = transform_points(T_cam_tag, corners)
    Z = X[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.linalg.norm(intrinsics.project(X) - P, axis=1)
    return np.where(np.isfinite(res), res, np.inf), Z


def square_problem(points_px: ArrayLike, side_m: float, intrinsics: Intrinsics) -> str | None:
    """Why no view of a square of side ``side_m`` (m) fits the corners (rule 6), or None."""
    try:
        res, Z = square_fit(points_px, side_m, intrinsics)
    except ConfigError:
        return f"no camera pose sees a {side_m:g} m square tag at these corners"
    behind = [_NAMES[i] for i in range(4) if not Z[i] > 0.0]
    if behind:
        return (
            f"the only views of a {side_m:g} m square that fit put {', '.join(behind)} "
            "behind the camera"
        )
    worst = int(np.argmax(res))
    if res[worst] > MAX_SQUARE_RESIDUAL_PX:
        return (
            f"no view of a {side_m:g} m square tag (target.side_m) projects onto these "
            f"corners: the best one misses {_NAMES[worst]} by {res[worst]:.3g} px (at most "
            f"{MAX_SQUARE_RESIDUAL_PX:g} px); give corners of a square seen by the camera"
        )
    return None


def outside_problem(
    points_px: ArrayLike, box: tuple[float, float, float, float], what: str
) -> str | None:
    """Which corner lies outside ``box = (u_min, u_max, v_min, v_max)`` px, or None."""
    P = np.asarray(points_px, dtype=float).reshape(4, 2)
    u0, u1, v0, v1 = box
    for i, (u, v) in enumerate(P):
        if not (u0 <= u <= u1 and v0 <= v <= v1):
            return (
                f"{_NAMES[i]} {_fmt(P[i])} lies outside {what} u in [{u0:g}, {u1:g}], "
                f"v in [{v0:g}, {v1:g}] px"
            )
    return None


def task_problems(
    initial_px: ArrayLike,
    desired_px: ArrayLike,
    side_m: float,
    intrinsics: Intrinsics,
    bounds_px: tuple[float, float, float, float],
) -> list[tuple[str, str]]:
    """Every broken rule of a task, as ``(key, reason)`` pairs (empty when well posed).

    Args:
        initial_px: Corners seen at t = 0 (4, 2), px.
        desired_px: Goal corners (4, 2), px.
        side_m: Side of the tag's black square, m.
        intrinsics: The camera.
        bounds_px: Output bounds ``(u_min, u_max, v_min, v_max)``, px.
    """
    K = intrinsics
    image = (-0.5, K.width - 0.5, -0.5, K.height - 0.5)
    out = []
    for key, pts, box, what in (
        ("features.initial_px", initial_px, image, f"the {K.width}x{K.height} image"),
        ("features.desired_px", desired_px, bounds_px, "the output bounds (controller.*_px)"),
    ):
        P = np.asarray(pts, dtype=float)
        if P.shape != (4, 2) or not np.isfinite(P).all():
            out.append((key, "expected 4 finite pixel points [[u, v], ...] in order p1..p4"))
            continue
        why = outside_problem(P, box, what) or outline_problem(P)
        why = why or square_problem(P, side_m, K)
        if why:
            out.append((key, why))
    return out


def check_task(
    initial_px: ArrayLike,
    desired_px: ArrayLike,
    side_m: float,
    intrinsics: Intrinsics,
    bounds_px: Sequence[float],
    where: str = "",
) -> None:
    """Raise :class:`ScenarioError` naming the first broken rule (see the module docstring)."""
    u0, u1, v0, v1 = (float(b) for b in bounds_px)
    problems = task_problems(initial_px, desired_px, side_m, intrinsics, (u0, u1, v0, v1))
    if problems:
        key, why = problems[0]
        prefix = f"{where}: " if where else ""
        raise ScenarioError(f"{prefix}{key}: {why}")

"""Load-time checks of a scenario's task: real views of the square tag pass, ill-posed ones fail.

Views are made independently of the checks: the tag's corners projected through the
project's pinhole model (``Intrinsics.project``) from random camera poses. Each is then
mutated into every ill-posed kind, and each mutation must be refused by its own rule.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import inv_T, make_T, transform_points
from ibvs_sim.core.pose import pose_from_features
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT, corners_in_tag
from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario, loads_scenario
from ibvs_sim.experiment.task_check import (
    MAX_SQUARE_RESIDUAL_PX,
    MIN_SEPARATION_PX,
    MIN_TURN_PX,
    square_fit,
    task_problems,
)

K = PAPER_INTRINSICS
BOUNDS = (40.0, 600.0, 30.0, 450.0)
IMAGE = (-0.5, K.width - 0.5, -0.5, K.height - 0.5)
GOAL = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
START = np.array([[210.0, 370.0], [194.0, 292.0], [141.0, 313.0], [152.0, 387.0]])
SIDE = 0.065


def _inside(px: np.ndarray, box: tuple[float, float, float, float], margin: float = 0.0) -> bool:
    u0, u1, v0, v1 = box
    return bool(
        np.all((px[:, 0] >= u0 + margin) & (px[:, 0] <= u1 - margin))
        and np.all((px[:, 1] >= v0 + margin) & (px[:, 1] <= v1 - margin))
    )


def random_views(
    n: int, rng: np.random.Generator, box: tuple[float, float, float, float], margin: float = 0.0
) -> list[tuple[np.ndarray, float]]:
    """``n`` (corners (4, 2) px, side m) of a square tag seen from random camera poses.

    Tilt of the optical axis from the tag normal up to 70 deg about a random in-plane
    axis, any turn about the optical axis, sides 3 to 15 cm at distances giving 25 to
    250 px wide views, and the tag anywhere in ``box``.
    """
    out: list[tuple[np.ndarray, float]] = []
    while len(out) < n:
        side = rng.uniform(0.03, 0.15)
        span_px = rng.uniform(25.0, 250.0)
        dist = K.fx * side / span_px
        tilt = np.radians(rng.uniform(0.0, 70.0))
        axis_angle = rng.uniform(0.0, 2 * np.pi)
        axis = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
        R_tilt = Rotation.from_rotvec(tilt * axis).as_matrix()
        R_roll = Rotation.from_euler("z", rng.uniform(0.0, 2 * np.pi)).as_matrix()
        # the optical axis through a random point of the tag plane near its centre, then the
        # camera panned so the tag lands anywhere in the image
        R = R_tilt @ R_TAG_CV_UPRIGHT @ R_roll
        R_pan = Rotation.from_euler("xy", rng.uniform(-0.6, 0.6, 2)).as_matrix()
        T_tag_cam = make_T(R @ R_pan, -dist * R[:, 2])
        X = transform_points(inv_T(T_tag_cam), corners_in_tag(side))
        if np.any(X[:, 2] <= 0.02):
            continue
        px = K.project(X)
        if _inside(px, box, margin):
            out.append((px, side))
    return out


def _rules(initial: np.ndarray, desired: np.ndarray, side: float = SIDE) -> list[tuple[str, str]]:
    return task_problems(initial, desired, side, K, BOUNDS)


def test_random_views_of_the_square_are_accepted_as_start_and_goal() -> None:
    rng = np.random.default_rng(7)
    starts = random_views(300, rng, IMAGE, margin=1.0)
    goals = random_views(300, rng, BOUNDS)
    for (s, side_s), (g, side_g) in zip(starts, goals, strict=True):
        assert _rules(s, GOAL, side_s) == [], s.tolist()
        assert _rules(START, g, side_g) == [], g.tolist()


def test_rounded_and_jittered_views_are_accepted() -> None:
    rng = np.random.default_rng(11)
    for px, side in random_views(200, rng, BOUNDS, margin=1.0):
        # whole pixels (as scenario files give them) or 0.5 px of noise: the true pose is
        # within 0.71 px of every corner, so the best fit is too
        jittered = px + rng.uniform(-0.5, 0.5, px.shape)
        assert task_problems(START, np.round(px), side, K, BOUNDS) == [], px.tolist()
        assert task_problems(jittered, GOAL, side, K, BOUNDS) == [], px.tolist()


def _one(problems: list[tuple[str, str]]) -> tuple[str, str]:
    assert len(problems) == 1, problems
    return problems[0]


def _mutations(px: np.ndarray, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, str]]:
    """Each ill-posed kind made from one real view, with a phrase of the rule it breaks."""
    i = int(rng.integers(4))
    a, b, c = px[(i - 1) % 4], px[i], px[(i + 1) % 4]
    out: dict[str, tuple[np.ndarray, str]] = {}
    m = px.copy()
    m[(i + 1) % 4] = b + rng.uniform(-0.5, 0.5, 2) * MIN_SEPARATION_PX / 2
    out["coincident"] = (m, "distinct")
    m = px.copy()
    d = (c - a) / np.linalg.norm(c - a)
    on_line = a + rng.uniform(0.3, 0.7) * (c - a)
    m[i] = on_line + np.array([-d[1], d[0]]) * rng.uniform(-0.9, 0.9) * MIN_TURN_PX
    out["collinear"] = (m, "collinear")
    m = px.copy()
    m[[i, (i + 1) % 4]] = m[[(i + 1) % 4, i]]
    out["bow-tie"] = (m, "crosses itself")
    out["mirrored"] = (px[::-1].copy(), "seen from behind")
    m = px.copy()
    mid = 0.5 * (a + c)
    m[i] = mid + rng.uniform(0.2, 0.6) * (px[(i + 2) % 4] - mid)
    out["dented"] = (m, "not convex")
    return out


def test_each_ill_posed_kind_is_refused_by_its_rule() -> None:
    rng = np.random.default_rng(3)
    for px, side in random_views(150, rng, BOUNDS, margin=2.0):
        for kind, (bad, phrase) in _mutations(px, rng).items():
            key, why = _one(task_problems(bad, GOAL, side, K, BOUNDS))
            assert key == "features.initial_px" and phrase in why, (kind, why, bad.tolist())
            key, why = _one(task_problems(START, bad, side, K, BOUNDS))
            assert key == "features.desired_px" and phrase in why, (kind, why, bad.tolist())


def test_goal_outside_the_output_bounds_and_start_outside_the_image() -> None:
    rng = np.random.default_rng(5)
    for px, side in random_views(100, rng, BOUNDS, margin=2.0):
        j = int(rng.integers(4))
        # move the view so corner j sits 1 to 20 px beyond the bound it is nearest to
        gaps = np.array(
            [px[j, 0] - BOUNDS[0], BOUNDS[1] - px[j, 0], px[j, 1] - BOUNDS[2], BOUNDS[3] - px[j, 1]]
        )
        k = int(np.argmin(gaps))
        step = gaps[k] + rng.uniform(1.0, 20.0)
        shift = [
            np.array([-step, 0]),
            np.array([step, 0]),
            np.array([0, -step]),
            np.array([0, step]),
        ]
        moved = px + shift[k]
        key, why = _one(task_problems(START, moved, side, K, BOUNDS))
        assert key == "features.desired_px" and "outside the output bounds" in why, why
        far = px + 700.0 * np.sign(shift[k])
        key, why = _one(task_problems(far, GOAL, side, K, BOUNDS))
        assert key == "features.initial_px" and "640x480 image" in why, why


def _oracle_sse(px: np.ndarray, side: float, starts: list[np.ndarray]) -> float:
    """Sum of squared residuals (px^2) of the least-squares view of the square (multi-start)."""
    obj = corners_in_tag(side)

    def res(x: np.ndarray) -> np.ndarray:
        T = make_T(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])
        return (K.project(transform_points(T, obj)) - px).ravel()

    best = np.inf
    for x0 in starts:
        sol = least_squares(res, x0, method="lm", xtol=1e-12, ftol=1e-12)
        T = make_T(Rotation.from_rotvec(sol.x[:3]).as_matrix(), sol.x[3:])
        if np.all(transform_points(T, obj)[:, 2] > 0):
            best = min(best, float(np.sum(sol.fun**2)))
    return best


def test_views_no_square_produces_are_refused_like_an_independent_fit_says() -> None:
    """Stretched views: the check's verdict matches a multi-start least-squares fit."""
    rng = np.random.default_rng(13)
    refused = 0
    views = random_views(60, rng, BOUNDS, margin=30.0)
    for px, side in views:
        c = px.mean(axis=0)
        phi = rng.uniform(0, np.pi)
        d = np.array([np.cos(phi), np.sin(phi)])
        stretched = px + 0.35 * np.outer((px - c) @ d, d)
        if not _inside(stretched, BOUNDS):
            continue
        T0 = pose_from_features(px, corners_in_tag(side), K)  # the unstretched view's pose
        x0 = np.concatenate([Rotation.from_matrix(T0[:3, :3]).as_rotvec(), T0[:3, 3]])
        starts = [
            x0 + np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.02, 3)]) for _ in range(6)
        ]
        oracle = _oracle_sse(stretched, side, [x0, *starts])
        mine, _ = square_fit(stretched, side, K)
        # at least as good a fit as the oracle's (to the 0.1 % the pose solver accepts)
        assert np.sum(mine**2) <= 1.002 * oracle + 1e-9
        problems = task_problems(START, stretched, side, K, BOUNDS)
        if mine.max() > MAX_SQUARE_RESIDUAL_PX:
            _, why = _one(problems)
            assert "no view of a" in why and "square" in why, why
            refused += 1
        else:
            assert problems == []
    assert refused >= 20  # most 35 % stretches are far from any view of a square


def test_the_issue_examples_are_refused_by_name() -> None:
    rect = np.array([[400.0, 290.0], [400.0, 190.0], [240.0, 190.0], [240.0, 290.0]])
    _, why = _one(_rules(START, rect))
    assert "no view of a 0.065 m square" in why and "px" in why
    left = GOAL - [240.0, 0.0]  # left edge at u = 20 < 40
    _, why = _one(_rules(START, left))
    assert "p3 [20, 180] lies outside the output bounds" in why
    bowtie = START[[0, 2, 1, 3]]
    _, why = _one(_rules(bowtie, GOAL))
    assert "crosses itself" in why


def test_a_perspective_trapezoid_goal_loads_and_the_rectangle_does_not(tmp_path: Path) -> None:
    text = (Path(builtin_scenarios()["test1"])).read_text()
    # a real view: the goal square tilted 35 deg about the image's u axis (a trapezoid)
    T = make_T(
        Rotation.from_euler("x", 35, degrees=True).as_matrix() @ R_TAG_CV_UPRIGHT.T,
        [0.0, 0.0, 0.26],
    )
    trap = np.round(K.project(transform_points(T, corners_in_tag(SIDE))), 1)
    widths = trap[[0, 1], 0] - trap[[3, 2], 0]
    assert abs(widths[0] - widths[1]) > 10  # really a trapezoid
    desired_line = "desired_px = [[380, 300], [380, 180], [260, 180], [260, 300]]"
    ok = loads_scenario(text.replace(desired_line, f"desired_px = {trap.tolist()}"))
    np.testing.assert_array_equal(ok.desired_px, trap)
    bad = text.replace(
        desired_line, "desired_px = [[400, 290], [400, 190], [240, 190], [240, 290]]"
    )
    with pytest.raises(ScenarioError, match=r"^bad\.toml: features\.desired_px: no view of a"):
        loads_scenario(bad, where="bad.toml")


def test_builtin_scenarios_load_and_keep_opencvs_pose() -> None:
    """Every built-in task passes, and its start pose is OpenCV's iterative PnP as before."""
    for name in builtin_scenarios():
        sc = load_scenario(name)
        obj = corners_in_tag(sc.target.side_m)
        ok, rvec, tvec = cv2.solvePnP(obj, sc.initial_px, K.K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        T = make_T(cv2.Rodrigues(rvec)[0], tvec.reshape(3))
        np.testing.assert_array_equal(pose_from_features(sc.initial_px, obj, K), T)
    from ibvs_sim.sweep.spec import load_sweep_spec

    assert load_sweep_spec("example").scenarios[0].name == "test1"


def test_a_scenario_changed_in_code_is_checked_too() -> None:
    sc = load_scenario("test1")
    with pytest.raises(ScenarioError, match=r"features\.desired_px: .*crosses itself"):
        sc.replace(desired_px=GOAL[[0, 2, 1, 3]])
    import dataclasses

    narrow = dataclasses.replace(sc.controller, u_min_px=300.0)
    with pytest.raises(ScenarioError, match="outside the output bounds"):
        sc.replace(controller=narrow)


def test_env_refuses_an_ill_posed_start_and_scenario() -> None:
    from ibvs_sim.gym.env import UR3ServoEnv

    env = UR3ServoEnv("test1", oracle=True, random_start=False)
    try:
        env.reset(seed=0)
        with pytest.raises(ConfigError, match=r"options\['initial_px'\].*seen from behind"):
            env.reset(seed=0, options={"initial_px": START[::-1]})
        bad = load_scenario("test1").replace  # a Scenario object is checked when built
        with pytest.raises(ScenarioError, match="crosses itself"):
            UR3ServoEnv(bad(initial_px=START[[0, 2, 1, 3]]), oracle=True)
    finally:
        env.close()


def test_sweep_spec_with_an_ill_posed_scenario_is_one_line(tmp_path: Path) -> None:
    text = Path(builtin_scenarios()["test1"]).read_text()
    bad = text.replace(
        "initial_px = [[210, 370], [194, 292], [141, 313], [152, 387]]",
        "initial_px = [[210, 370], [210, 370], [141, 313], [152, 387]]",
    )
    (tmp_path / "bad.toml").write_text(bad)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nscenarios = ["bad.toml"]\ncontrollers = ["fampc"]\nposes = 1\n')
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "sweep", str(spec), "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ibvs-sim: error: ")
    assert "features.initial_px: p1 [210, 370] and p2 [210, 370]" in lines[0]
    assert "distinct" in lines[0]
    assert not (tmp_path / "sweep_s").exists()  # refused before any work

"""Bounds no arm configuration can exceed, checked against the forward kinematics; and the
scenario keys that ask for the impossible, refused in one line naming the key and file."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from ibvs_sim.cli import main
from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.arm_bounds import (
    camera_reach_m,
    camera_speed_limits,
    joint_speed_limits,
    lever_arms,
)
from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario
from ibvs_sim.sim.ur3_dh import fk_camera, fk_frames

RNG = np.random.default_rng(7)
QS = RNG.uniform(-np.pi, np.pi, size=(300, 6))


def _axes(q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(point, unit direction) of each joint's axis in the base frame: joint i turns about
    z of DH frame i - 1 (the base frame for the first)."""
    frames = [np.eye(4), *fk_frames(q)[:5]]
    return [(T[:3, 3], T[:3, 2]) for T in frames]


def test_the_camera_is_never_farther_from_an_axis_than_its_lever_arm() -> None:
    r = lever_arms()
    worst = np.zeros(6)
    for q in QS:
        p = fk_camera(q)[:3, 3]
        for i, (o, z) in enumerate(_axes(q)):
            d = p - o
            worst[i] = max(worst[i], np.linalg.norm(d - (d @ z) * z))
    assert np.all(worst <= r + 1e-12)
    assert np.all(worst >= 0.6 * r)  # and the bounds are not loose by much
    assert camera_reach_m() == pytest.approx(r[1])


def test_no_configuration_moves_the_camera_faster_than_the_speed_limits() -> None:
    """Finite-difference Jacobians of the DH forward kinematics: every joint at its speed
    limit with the signs that add up gives at most the bounds."""
    qd = np.asarray(joint_speed_limits())
    v_cap, w_cap = camera_speed_limits()
    assert qd.tolist() == pytest.approx([np.pi] * 3 + [2 * np.pi] * 3)  # the UR3's, 180/360 deg/s
    h = 1e-6
    fastest = 0.0
    for q in QS[:100]:
        p0 = fk_camera(q)[:3, 3]
        J = np.stack([(fk_camera(q + h * e)[:3, 3] - p0) / h for e in np.eye(6)], axis=1)
        fastest = max(fastest, float(np.linalg.norm(J, axis=0) @ qd))
    assert fastest <= v_cap
    assert w_cap == pytest.approx(qd.sum())  # unit axes: |w| <= sum of the joint speeds


def _with(text: str, key: str, value: str) -> str:
    out, n = re.subn(rf"(?m)^{key} = [^\n#]*", f"{key} = {value}", text)
    assert n == 1, key
    return out


def _refusal(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str) -> tuple[Path, str]:
    path = tmp_path / "mine.toml"
    path.write_text(text)
    assert main(["run", str(path), "--oracle", "--duration", "0.08"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return path, err[0]


@pytest.mark.parametrize(("key", "value"), [("v_max", "30"), ("w_max", "30.0")])
def test_a_speed_bound_no_arm_reaches_is_refused(
    key: str, value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = builtin_scenarios()["test1"].read_text()
    path, line = _refusal(tmp_path, capsys, _with(text, key, value))
    v_cap, w_cap = camera_speed_limits()
    cap = v_cap if key == "v_max" else w_cap
    assert line.startswith(f"ibvs-sim: error: {path}: controller.{key} = 30.0 is invalid")
    assert f"faster than {cap:.3g} " in line


def test_a_fast_but_possible_bound_loads_and_one_set_in_code_is_refused_too() -> None:
    sc = load_scenario("test1")
    fast = sc.replace(controller=dataclasses.replace(sc.controller, v_max=2.0, w_max=3.0))
    assert fast.controller.v_max == 2.0
    with pytest.raises(ScenarioError, match=r"test1\.toml: controller\.v_max = 10\.0 is invalid"):
        sc.replace(controller=dataclasses.replace(sc.controller, v_max=10.0))


def test_a_tag_too_large_to_see_from_the_arm_names_side_m_and_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = builtin_scenarios()["test1"].read_text()
    path, line = _refusal(tmp_path, capsys, _with(text, "side_m", "0.65"))
    assert line.startswith(f"ibvs-sim: error: {path}: target.side_m = 0.65 is invalid")
    # the distance the message gives is the one OpenCV's PnP finds for that tag
    sc = load_scenario("test1")
    ok, _, t = cv2.solvePnP(corners_in_tag(0.65), sc.initial_px, sc.intrinsics.K, None)
    assert ok and f"must be {np.linalg.norm(t):.2f} m from it" in line
    assert f"({camera_reach_m():.2f} m from its shoulder)" in line


def test_a_target_out_of_reach_names_the_file_and_the_keys_to_change(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = builtin_scenarios()["test1"].read_text()
    path, line = _refusal(tmp_path, capsys, _with(text, "position_m", "[1.5, 0.0, 0.042]"))
    assert line.startswith(f"ibvs-sim: error: {path}: the camera pose at ")
    assert "out of the UR3's reach" in line and "target.position_m" in line


def test_the_known_overflow_of_the_qp_weight_is_one_line_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``output_weight = 1e308`` used to end in OSQP's own 47-line exception."""
    text = builtin_scenarios()["test1"].read_text()
    path, line = _refusal(tmp_path, capsys, _with(text, "output_weight", "1e308"))
    assert line.startswith(f"ibvs-sim: error: {path}: controller.output_weight = 1e+308 ")
    assert "magnitude at most 1e+15" in line


def test_a_run_longer_than_an_hour_is_refused_before_it_fills_the_memory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = builtin_scenarios()["test1"].read_text()
    path, line = _refusal(tmp_path, capsys, _with(text, "duration_s", "4000.0"))
    assert f"{path}: duration_s = 4000.0 is invalid: must be <= 3600" in line
    with pytest.raises(SystemExit) as exc:
        main(["run", "test1", "--oracle", "--duration", "4000"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "longer than the longest run, 3600 s" in err[0]


def test_a_pose_spread_beyond_the_arms_reach_is_refused_in_the_sweep_spec(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "spread.toml"
    spec.write_text(
        'scenarios = ["test1"]\ncontrollers = ["ibvs"]\nposes = 1\n[pose_noise]\nsigma_t_m = 2.0\n'
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{spec}: [pose_noise] PoseNoise.sigma_t_m=2.0 m exceeds" in err[0]
    assert f"({camera_reach_m():.2f} m)" in err[0]


def test_a_pose_noise_built_in_code_is_held_to_the_same_limits() -> None:
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.perturb import PoseNoise

    assert PoseNoise(sigma_t_m=0.5, sigma_r_deg=90.0).sigma_r_deg == 90.0
    with pytest.raises(ConfigError, match=r"sigma_r_deg=200\.0 must be <= 180"):
        PoseNoise(sigma_r_deg=200.0)
    with pytest.raises(ConfigError, match=r"sigma_t_m=1\.0 m exceeds the UR3's whole reach"):
        PoseNoise(sigma_t_m=1.0)

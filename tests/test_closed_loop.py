"""The closed loop on the UR3 with rendered features, default noise and latency."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import initial_state
from ibvs_sim.experiment.summary import JOINTS_KEY, RUN_KEYS, WINDOWS_CUT_KEY
from ibvs_sim.sensor.stage import WrappingStage
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, build_scene, set_joint_positions
from ibvs_sim.sim.target import TagSpec
from ibvs_sim.vision import detect_tag


@pytest.mark.parametrize("name", ["test1", "test2"])
def test_initial_features_are_detected_within_2px_of_table3(name: str) -> None:
    sc = load_scenario(name)
    T_world_tag, q0 = initial_state(sc)
    model = build_scene(TagSpec(sc.target.side_m), T_world_tag)
    data = mujoco.MjData(model)
    set_joint_positions(model, data, q0)
    with RgbdRenderer(model, CAMERA) as r:
        rgb, depth = r.render(data)
        det = detect_tag(rgb, depth, r.intrinsics)
    assert det.status == "ok"
    assert np.abs(det.corners_px - sc.initial_px).max() < 2.0


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], object]:
    out = {}
    for name in ("test1", "test2"):
        sc = load_scenario(name)
        for ctrl in ("mpc-l", "mpc-h", "fampc"):
            out[(name, ctrl)] = run_scenario(sc, ctrl)
    return out


@pytest.mark.parametrize("name", ["test1", "test2"])
@pytest.mark.parametrize("ctrl", ["mpc-l", "mpc-h", "fampc"])
def test_mpc_controllers_converge_within_every_bound(runs: dict, name: str, ctrl: str) -> None:
    tr = runs[(name, ctrl)]
    m = tr.metrics()
    assert not tr.meta["oracle"] and tr.meta["latency_steps"] >= 1
    assert np.all(tr.detection_status == "ok")
    assert m.final_error_px < 1.0
    assert m.visibility_violation_px == 0.0
    # bounds measured on the simulated camera motion, not only on the commands
    assert m.max_linear_speed <= 0.3 * 1.02 and m.max_angular_speed <= 0.3 * 1.02
    assert m.max_linear_accel <= 0.6 * 1.05 and m.max_angular_accel <= 0.6 * 1.05
    du = np.abs(np.diff(tr.twist_cmd, axis=0))
    assert du.max() <= 0.6 * 0.04 + 1e-9


def test_lost_target_decays_the_command_and_servoing_resumes() -> None:
    sc = load_scenario("test2").replace(duration_s=6.0)
    loop = ServoLoop(sc, "fampc", oracle=True)

    class Occluded(WrappingStage):
        def measure(self, data, rng):  # type: ignore[no-untyped-def]
            det = self._inner.measure(data, rng)
            if 1.0 <= data.time < 1.6:
                return det.replace(status="not_found")
            return det

    loop.sensor.wrap(Occluded())
    tr = loop.run()
    lost = (tr.t >= 1.0 + 0.04 * sc.sensor.latency_steps) & (tr.t < 1.6)
    assert np.all(tr.control_status[lost] == "fallback")
    du = np.abs(np.diff(tr.twist_cmd, axis=0))
    assert du.max() <= 0.024 + 1e-9
    # |u| shrinks monotonically while the target is lost
    norms = np.abs(tr.twist_cmd[lost]).max(axis=1)
    assert np.all(np.diff(norms) <= 1e-12)
    assert tr.metrics().final_error_px < 1.0


def test_cli_json_agrees_with_the_recorded_trajectory(tmp_path: Path) -> None:
    npz = tmp_path / "run.npz"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ibvs_sim.cli",
            "run",
            "test2",
            "--oracle",
            "--duration",
            "4",
            "--json",
            "--save",
            str(npz),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        check=True,
    )
    summary = json.loads(r.stdout)
    assert tuple(summary) == (*RUN_KEYS, WINDOWS_CUT_KEY, JOINTS_KEY)
    assert summary[WINDOWS_CUT_KEY] == ["itae", "mse"]  # 4 s < 10 s, and < RT + 5 s
    d = np.load(npz)
    t, f, desired = d["t"], d["features_true"], d["desired"]
    e = np.linalg.norm(f - desired[None], axis=-1).mean(-1)
    assert summary["final_error_px"] == pytest.approx(e[t >= t[-1] - 0.5].mean(), rel=1e-9)
    tw = d["twist_measured"]
    assert summary["max_linear_speed"] == pytest.approx(np.abs(tw[:, :3]).max(), rel=1e-9)
    assert summary["sim_time_s"] == pytest.approx(len(t) * 0.04)
    assert summary["scenario"] == "test2" and summary["controller"] == "fampc"


def test_paper_findings_on_test1(runs: dict) -> None:
    """FAMPC approaches as fast as MPC-L and faster than MPC-H.

    RT (5 % of the initial error) is set by the velocity and acceleration bounds for all
    three MPCs, so the comparison uses the settling time below 1 px. The paper's third
    finding, MSE(FAMPC) < MSE(MPC-L), does not reproduce here (see docs/experiments.md).
    """
    m = {c: runs[("test1", c)].metrics() for c in ("mpc-l", "mpc-h", "fampc")}
    assert m["fampc"].settle_s <= 1.15 * m["mpc-l"].settle_s
    assert m["fampc"].settle_s < m["mpc-h"].settle_s
    assert m["fampc"].rt_s <= 1.15 * m["mpc-l"].rt_s

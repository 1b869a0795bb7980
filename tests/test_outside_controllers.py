"""Controllers from outside the package: the protocol, specs, entry points, every command
with the example PBVS controller (examples/pbvs.py), and every way a spec can be bad."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ibvs_sim.bench.controllers import record_states, solve_sequence
from ibvs_sim.cli import main
from ibvs_sim.control import make_controller, resolve_controller
from ibvs_sim.control.arm import ArmState
from ibvs_sim.control.resolve import entry_point_names
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.gym.env import UR3ServoEnv
from ibvs_sim.studies.suite import suite_files
from ibvs_sim.sweep.run import plan_episodes, run_episode
from ibvs_sim.sweep.spec import loads_sweep_spec

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"

#: A module of controllers that are wrong in every way a spec can be.
BAD_MODULE = '''
import numpy as np
from ibvs_sim.control import Controller, ControlOutput


class NoStep:
    """Has reset() but no step()."""

    def reset(self):
        pass


class Raises(Controller):
    def __init__(self, config, intrinsics):
        raise RuntimeError("calibration file missing")

    def reset(self):
        pass

    def step(self, features, depths, desired):
        return ControlOutput(twist=np.zeros(6), status="ok")


def returns_int(config, intrinsics):
    return 3


NOT_CALLABLE = 42


class BadName(Controller):
    name = "a name/with slash"

    def reset(self):
        pass

    def step(self, features, depths, desired):
        return ControlOutput(twist=np.zeros(6), status="ok")


class Ducky:
    """No base class, no arm argument, no set_applied: the bare protocol."""

    name = "ducky"

    def __init__(self, config, intrinsics):
        self.calls = 0
        self.resets = 0

    def reset(self):
        self.resets += 1

    def step(self, features, depths, desired):
        self.calls += 1
        return ControlOutput(twist=np.zeros(6), status="ok")


class ArmReader(Ducky):
    name = "arm-reader"
    wants_arm = True

    def step(self, features, depths, desired, arm=None):
        self.arm = arm
        return super().step(features, depths, desired)


class OtherPBVS(Ducky):
    name = "pbvs"


class Garbage(Ducky):
    name = "garbage"

    def step(self, features, depths, desired):
        return [0.0] * 6
'''


@pytest.fixture
def on_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """examples/ and a folder with ``badctl.py`` and an installed-looking distribution
    registering entry points of ``ibvs_sim.controllers`` on sys.path."""
    (tmp_path / "badctl.py").write_text(BAD_MODULE)
    dist = tmp_path / "outside_controllers-0.1.dist-info"
    dist.mkdir()
    meta = "Metadata-Version: 2.1\nName: outside-controllers\nVersion: 0.1\n"
    (dist / "METADATA").write_text(meta)
    (dist / "entry_points.txt").write_text(
        "[ibvs_sim.controllers]\n"
        "pbvs-ep = pbvs:PBVS\n"
        "broken-ep = no_such_module_for_ep:Thing\n"
        "int-ep = badctl:NOT_CALLABLE\n"
    )
    monkeypatch.syspath_prepend(str(EXAMPLES))
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("badctl",):
        sys.modules.pop(name, None)
    return tmp_path


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if an episode, a benchmark recording or a sweep starts."""

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the controller was checked")

    import ibvs_sim.sweep.run

    monkeypatch.setattr(ServoLoop, "__init__", forbidden)
    monkeypatch.setattr(ibvs_sim.sweep.run, "run_sweep", forbidden)


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run the CLI; it must exit 2 with exactly one ``ibvs-sim: error:`` line."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: "), err
    return err[0]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(EXAMPLES), "MUJOCO_GL": "egl"}


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args],
        env=_env(),
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


# specs -------------------------------------------------------------------------------


def test_the_three_spec_forms_resolve(on_path: Path) -> None:
    from pbvs import PBVS

    f = resolve_controller(" FAMPC ")
    assert (f.spec, f.name, f.builtin) == ("fampc", "fampc", True)
    f = resolve_controller("pbvs:PBVS")
    assert (f.spec, f.name, f.builtin, f.factory) == ("pbvs:PBVS", "pbvs", False, PBVS)
    f = resolve_controller("pbvs-ep")  # an entry point: its name is the display name
    assert (f.name, f.factory) == ("pbvs-ep", PBVS)
    assert {"pbvs-ep", "broken-ep"} <= set(entry_point_names())
    assert isinstance(make_controller("pbvs:PBVS"), PBVS)


@pytest.mark.parametrize(
    ("spec", "phrase"),
    [
        ("a:b:c", "bad spec"),
        (":PBVS", "bad spec"),
        ("pbvs:", "bad spec"),
        ("1pbvs:PBVS", "bad spec"),
        ("pbvs:PB-VS", "bad spec"),
        ("no_such_module_xyz:Cls", "no module 'no_such_module_xyz'"),
        ("pbvs:Nope", "module 'pbvs' has no 'Nope'"),
        ("badctl:NoStep", "is not a controller"),
        ("badctl:NOT_CALLABLE", "is a int, not a controller class or factory"),
        ("badctl:returns_int", "built a int, which is not a controller"),
        ("badctl:Raises", "its constructor failed: RuntimeError: calibration file missing"),
        ("badctl:BadName", "is not usable"),
        ("broken-ep", "entry point 'no_such_module_for_ep:Thing' of group"),
        ("int-ep", "entry point 'badctl:NOT_CALLABLE' is a int"),
        ("no-such-name", "unknown controller 'no-such-name'; valid: built-in: fampc"),
    ],
)
def test_every_bad_spec_is_one_line_and_status_2_before_work(
    spec: str, phrase: str, on_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _refused(["run", "test1", "--oracle", "--controller", spec], capsys)
    assert phrase in line, line


def test_an_entry_point_name_two_packages_register_is_refused(on_path: Path) -> None:
    dist = on_path / "other_controllers-0.2.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: other-controllers\nVersion: 0.2\n")
    (dist / "entry_points.txt").write_text("[ibvs_sim.controllers]\npbvs-ep = badctl:OtherPBVS\n")
    with pytest.raises(
        ConfigError, match=r"registered more than once \(badctl:OtherPBVS, pbvs:PBVS\)"
    ):
        resolve_controller("pbvs-ep")


def test_the_unknown_name_error_lists_the_entry_points(on_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"entry points: .*pbvs-ep"):
        resolve_controller("nothing-like-this")


@pytest.mark.parametrize(
    "argv",
    [
        ["compare", "test1", "--controller", "SPEC"],
        ["compare", "test1", "--controllers", "ibvs", "SPEC"],
        ["suite", "--tasks", "test1", "--controllers", "SPEC"],
        ["suite", "--tasks", "test1", "--controller", "SPEC"],
        ["bench", "test1", "--controller", "SPEC"],
        ["track", "--controller", "SPEC"],
    ],
)
@pytest.mark.parametrize(
    ("spec", "phrase"),
    [
        ("no_such_module_xyz:Cls", "no module"),
        ("badctl:Raises", "its constructor failed"),
    ],
)
def test_every_command_refuses_a_bad_spec_before_work(
    argv: list[str],
    spec: str,
    phrase: str,
    on_path: Path,
    no_work: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    line = _refused([spec if a == "SPEC" else a for a in argv], capsys)
    assert phrase in line, line


def test_a_sweep_spec_refuses_a_bad_controller_naming_file_and_key(
    on_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    for spec, phrase in [
        ("no_such_module_xyz:Cls", "controllers[1] = 'no_such_module_xyz:Cls' is invalid"),
        ("badctl:Raises", "controllers: controller 'badctl:Raises': its constructor failed"),
        ("badctl:NoStep", "is not a controller"),
    ]:
        path = on_path / "bad_sweep.toml"
        path.write_text(
            f'scenarios = ["test1"]\ncontrollers = ["ibvs", "{spec}"]\nposes = 1\n'
            'features = "oracle"\n'
        )
        line = _refused(["sweep", str(path), "--out", str(on_path / "out")], capsys)
        assert str(path) in line and phrase in line, line


def test_two_controllers_under_one_name_are_refused(
    on_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _refused(["compare", "--controllers", "fampc", "ibvs", "--controller", "FAMPC"], capsys)
    assert "'fampc' is listed twice" in line
    line = _refused(
        ["compare", "--controllers", "pbvs:PBVS", "--controller", "badctl:OtherPBVS"], capsys
    )
    assert "'pbvs:PBVS' and 'badctl:OtherPBVS' have the same name 'pbvs'" in line
    line = _refused(["bench", "--controller", "fampc"], capsys)
    assert "listed twice" in line


# the protocol ------------------------------------------------------------------------


def test_the_arm_goes_only_to_controllers_that_want_it(on_path: Path) -> None:
    import badctl

    sc = load_scenario("test1")
    bare = badctl.Ducky(sc.controller, sc.intrinsics)  # its step takes no arm argument
    with ServoLoop(sc, bare, oracle=True) as loop:
        tr = loop.run(0.4)
        assert loop.controller is bare and loop.controller_name == "ducky"
    assert bare.calls == 10 and bare.resets >= 1 and tr.meta["controller"] == "ducky"
    reader = badctl.ArmReader(sc.controller, sc.intrinsics)
    with ServoLoop(sc, reader, oracle=True) as loop:
        loop.run(0.08)
    assert isinstance(reader.arm, ArmState) and reader.arm.jacobian.shape == (6, 6)


def test_a_step_that_returns_no_control_output_is_an_error(on_path: Path) -> None:
    with (
        ServoLoop(load_scenario("test1"), "badctl:Garbage", oracle=True) as loop,
        pytest.raises(
            ConfigError,
            match=r"'garbage' \(badctl:Garbage\): step\(\) returned list of 6 items, expected a "
            r"ControlOutput$",
        ),
    ):
        loop.run(0.08)


def test_an_instance_that_is_not_a_controller_is_refused() -> None:
    with pytest.raises(ConfigError, match="not a controller instance or spec"):
        ServoLoop(load_scenario("test1"), object(), oracle=True)  # type: ignore[arg-type]


# the example: PBVS -------------------------------------------------------------------


def test_pbvs_pose_is_the_simulated_tag_pose(on_path: Path) -> None:
    """The fitted pose and side equal the simulator's tag corners; the desired pose by
    IPPE reproduces the desired features."""
    from pbvs import _UNIT, PBVS, square_poses

    sc = load_scenario("test2")
    ctrl = PBVS(sc.controller, sc.intrinsics)
    with ServoLoop(sc, ctrl, oracle=True) as loop:
        P = loop.exact_corners()  # (4, 3) camera frame, m: ground truth
    R, t, side = ctrl._current_pose(sc.intrinsics.project(P), P[:, 2])
    assert side == pytest.approx(sc.target.side_m, rel=1e-9)
    np.testing.assert_allclose(side * _UNIT @ R.T + t, P, atol=1e-9)
    R_d, t_d, rms = min(square_poses(sc.desired_px, sc.intrinsics.K), key=lambda g: g[2])
    assert rms < 1e-6
    reproj = sc.intrinsics.project(_UNIT @ R_d.T + t_d)
    np.testing.assert_allclose(reproj, sc.desired_px, atol=1e-6)


def _path_deviation(tr: object) -> float:
    """Largest distance of the camera's path from the chord start-end, over the chord."""
    p = tr.T_world_cam[:, :3, 3]  # type: ignore[attr-defined]
    chord = p[-1] - p[0]
    d = p - p[0]
    perp = d - np.outer(d @ chord / (chord @ chord), chord)
    return float(np.linalg.norm(perp, axis=1).max() / np.linalg.norm(chord))


@pytest.mark.parametrize("task", ["test1", "tilt_060_30"])
def test_pbvs_moves_the_camera_along_a_straight_line(task: str, on_path: Path) -> None:
    """PBVS's error ``c*t_c`` decays along a line: the camera path is far straighter than
    the classic IBVS law's (whose straight lines are in the image)."""
    sc = load_scenario({f.stem: f for f in suite_files()}[task])
    pbvs = run_scenario(sc, "pbvs:PBVS", oracle=True)
    ibvs = run_scenario(sc, "ibvs", oracle=True)
    assert pbvs.metrics().final_error_px < 1.0
    dev_p, dev_i = _path_deviation(pbvs), _path_deviation(ibvs)
    assert dev_p < 0.02 and dev_p < 0.5 * dev_i, (dev_p, dev_i)


def test_run_pbvs_from_outside_the_package_converges() -> None:
    """``PYTHONPATH=examples ibvs-sim run test1 --controller pbvs:PBVS`` in a new process."""
    res = _cli("run", "test1", "--oracle", "--controller", "pbvs:PBVS", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["controller"] == "pbvs" and out["converged"]
    assert out["final_error_px"] < 1.0 and out["visibility_violation_px"] == 0.0


def test_compare_adds_pbvs_and_runs_the_same_episode_as_run(
    on_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    common = ["test2", "--oracle", "--duration", "6", "--json"]
    assert main(["compare", *common, "--controllers", "ibvs", "--controller", "pbvs:PBVS"]) == 0
    cmp = json.loads(capsys.readouterr().out)
    assert list(cmp) == ["ibvs", "pbvs"]
    assert main(["run", *common, "--controller", "pbvs:PBVS"]) == 0
    run = json.loads(capsys.readouterr().out)
    for key in ("itae", "mse", "final_error_px", "max_linear_speed"):
        assert cmp["pbvs"][key] == run[key], key
    assert cmp["pbvs"]["final_error_px"] < 1.0


def test_compare_feedforward_refuses_a_controller_without_it(
    on_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    """PBVS has no feed-forward: comparing without and with it would compare a run to itself."""
    line = _refused(["track", "--controller", "pbvs:PBVS", "--compare-feedforward"], capsys)
    assert "'pbvs' has no feed-forward" in line


def test_compare_seeds_pairs_pbvs_with_the_reference(
    on_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``compare --seeds`` with an outside controller, in worker processes that import it."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(EXAMPLES), str(on_path)]))
    argv = ["compare", "test2", "--oracle", "--duration", "3", "--seeds", "2", "--workers", "2"]
    argv += ["--controllers", "ibvs", "pbvs:PBVS", "--reference", "pbvs:PBVS", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reference"] == "pbvs" and set(out["controllers"]) == {"ibvs", "pbvs"}
    assert set(out["paired"]) == {"ibvs"}
    # the same two episodes as two single runs with those seeds
    for k, seed in enumerate(out["seeds"]):
        assert (
            main(
                [
                    "run",
                    "test2",
                    "--oracle",
                    "--duration",
                    "3",
                    "--seed",
                    str(seed),
                    "--controller",
                    "pbvs:PBVS",
                    "--json",
                ]
            )
            == 0
        )
        single = json.loads(capsys.readouterr().out)
        assert out["runs"]["pbvs"][k]["itae"] == single["itae"]


def test_suite_runs_pbvs_and_names_files_after_it(
    on_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save = tmp_path / "saved"
    argv = ["suite", "--oracle", "--tasks", "test1", "scale_160", "--controllers", "pbvs:PBVS"]
    assert main([*argv, "--json", "--save", str(save)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(r["task"], r["controller"]) for r in out["rows"]] == [
        ("test1", "pbvs"),
        ("scale_160", "pbvs"),
    ]
    assert all(r["converged"] and r["final_error_px"] < 1.0 for r in out["rows"])
    assert sorted(p.name for p in save.iterdir()) == ["scale_160__pbvs.npz", "test1__pbvs.npz"]


def test_bench_gives_pbvs_the_recorded_problems(
    on_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each bench solve is the controller's answer to the recorded state and previous
    command: a fresh PBVS given the same reproduces it."""
    from pbvs import PBVS

    assert main(["bench", "test1", "--controller", "pbvs:PBVS", "--n", "30", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["controllers"] == ["fampc", "pbvs"] and s["pbvs"]["ok"] == 30
    assert "median_cost_excess" not in s["agreement"]  # only NMPC has that objective

    sc = load_scenario("test1")
    states = record_states(sc, duration_s=1.0)
    a, b = make_controller("fampc"), PBVS(sc.controller, sc.intrinsics)
    res = solve_sequence(states, 2 * len(states), {"fampc": a, "pbvs": b}, sc.controller)
    for i in (0, 7, len(states) + 3):
        j = res.index[i]
        fresh = PBVS(sc.controller, sc.intrinsics)
        fresh.set_applied(states.u_prev[j])
        u = fresh.step(states.features[j], states.depths[j], states.desired).twist
        np.testing.assert_array_equal(res.twists["pbvs"][i], u)


def test_bench_refuses_a_controller_it_cannot_give_the_previous_command(
    on_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _refused(["bench", "--controller", "badctl:Ducky", "--n", "5"], capsys)
    assert "'ducky' has no set_applied" in line


def test_a_sweep_runs_pbvs_on_dask_workers_that_import_it(tmp_path: Path) -> None:
    """Local Dask workers (new processes) import ``pbvs`` from PYTHONPATH."""
    spec = tmp_path / "pbvs_sweep.toml"
    spec.write_text(
        'name = "pbvs"\nscenarios = ["test1"]\ncontrollers = ["pbvs:PBVS"]\nposes = 2\n'
        'seeds = [0]\nfeatures = "oracle"\nduration_s = 10.0\n'
    )
    out = tmp_path / "out"
    res = _cli("sweep", str(spec), "--workers", "1", "--out", str(out), "--no-plots", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert (info["rows"], info["failed"]) == (2, 0)
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["controller"] for r in table] == ["pbvs", "pbvs"]
    assert all(r["error"] is None and r["final_error_px"] < 1.0 for r in table)
    assert len({tuple(r["initial_px"]) for r in table}) == 2  # two different random starts


def test_a_worker_without_the_module_gives_an_error_row(on_path: Path) -> None:
    (on_path / "gone_later.py").write_text("from pbvs import PBVS\n")
    spec = loads_sweep_spec(
        'scenarios = ["test1"]\ncontrollers = ["gone_later:PBVS"]\nposes = 1\nfeatures = "oracle"\n'
    )
    (on_path / "gone_later.py").unlink()
    sys.modules.pop("gone_later", None)
    row = run_episode(plan_episodes(spec)[0])
    assert "no module 'gone_later'" in row["error"] and row["rt_s"] is None


# the gymnasium environment -----------------------------------------------------------


def test_the_env_acts_with_a_controller_instance(on_path: Path) -> None:
    from pbvs import PBVS

    sc = load_scenario("test1")
    ctrl = PBVS(sc.controller, sc.intrinsics)
    env = UR3ServoEnv(sc, oracle=True, random_start=False, controller=ctrl)
    try:
        assert env.controller is ctrl
        env.reset(seed=0)
        for _ in range(300):
            _, _, terminated, truncated, info = env.step(env.controller_action())
            if terminated or truncated:
                break
        assert info["is_success"] and info["mean_error_px"] < 1.0
        env.reset(seed=1)  # a new episode resets the controller
        assert np.array_equal(ctrl.u_prev, np.zeros(6))
    finally:
        env.close()
    bare = UR3ServoEnv("test1", oracle=True)
    try:
        bare.reset(seed=0)
        with pytest.raises(ConfigError, match=r"needs ArmServoEnv\(controller=\.\.\.\)"):
            bare.controller_action()
    finally:
        bare.close()


HERE_MODULE = """
import numpy as np
from ibvs_sim.control import ControlOutput


class Still:
    name = "still"

    def __init__(self, config, intrinsics):
        pass

    def reset(self):
        pass

    def step(self, features, depths, desired):
        return ControlOutput(twist=np.zeros(6), status="ok")
"""


def test_a_module_in_the_current_folder_is_found(tmp_path: Path) -> None:
    """``ibvs-sim`` run where the module is, with no PYTHONPATH: the folder is searched too."""
    (tmp_path / "still_here.py").write_text(HERE_MODULE)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    script = Path(sys.executable).with_name("ibvs-sim")  # not -m: that puts the folder first
    assert script.exists(), "the package installs the ibvs-sim console script beside Python"
    cmd = [str(script), "run", "test2", "--oracle", "--duration", "0.4"]
    out = subprocess.run(
        [*cmd, "--controller", "still_here:Still", "--json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["controller"] == "still" and res["max_linear_speed"] < 1e-6
    elsewhere = subprocess.run(
        [*cmd, "--controller", "still_here:Still"],
        cwd=tmp_path.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert elsewhere.returncode == 2 and "no module 'still_here'" in elsewhere.stderr

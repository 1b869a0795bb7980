"""The command line refuses bad output paths before any work, ends on SIGTERM like Ctrl-C,
refuses empty recordings, and reports its version and controllers."""

from __future__ import annotations

import importlib.metadata
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from ibvs_sim.cli import main
from ibvs_sim.control import CONTROLLER_NAMES
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.record.recording import Recording
from ibvs_sim.record.replay import read_recording
from ibvs_sim.sensor.stage import WrappingStage

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if any episode, benchmark, snapshot or sweep starts."""

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before the output path was checked")

    import ibvs_sim.bench.controllers
    import ibvs_sim.experiment.runner
    import ibvs_sim.plots.snapshot
    import ibvs_sim.studies.episode
    import ibvs_sim.sweep.run

    monkeypatch.setattr(ibvs_sim.experiment.runner.ServoLoop, "__init__", forbidden)
    monkeypatch.setattr(ibvs_sim.studies.episode, "run_job", forbidden)
    monkeypatch.setattr(ibvs_sim.bench.controllers, "run_bench", forbidden)
    monkeypatch.setattr(ibvs_sim.plots.snapshot, "render_snapshot", forbidden)
    monkeypatch.setattr(ibvs_sim.sweep.run, "run_sweep", forbidden)


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: "), err
    return err[0]


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    p = tmp_path / "plain.txt"
    p.write_text("not a folder")
    return p


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["render", "--out", "{file}"], "--out"),
        (["render", "--out", "{file}/sub"], "--out"),
        (["run", "--oracle", "--plots", "{file}"], "--plots"),
        (["run", "--oracle", "--save", "{tmp}/missing/x.npz"], "--save"),
        (["run", "--oracle", "--save", "{tmp}"], "--save"),
        (["run", "--oracle", "--save", "{tmp}/x.txt"], "--save"),
        (["run", "--oracle", "--record", "{tmp}/missing/x.rrd"], "--record"),
        (["compare", "--oracle", "--plots", "{file}"], "--plots"),
        (["compare", "--oracle", "--record", "{tmp}/x.npz"], "--record"),
        (["replay", "{tmp}/x.rrd", "--plots", "{file}"], "--plots"),
        (["track", "--oracle", "--plots", "{file}"], "--plots"),
        (["track", "--oracle", "--record", "{tmp}/missing/x.rrd"], "--record"),
        (["bench", "--plots", "{file}"], "--plots"),
        (["bench", "--save", "{tmp}/missing/b.npz"], "--save"),
        (["sweep", "example", "--out", "{file}"], "--out"),
        (["suite", "--oracle", "--plots", "{file}"], "--plots"),
        (["suite", "--oracle", "--save", "{file}"], "--save"),
        (["suite", "--oracle", "--video", "{file}"], "--video"),
        (["workspace", "--plots", "{file}"], "--plots"),
    ],
)
def test_bad_output_paths_are_refused_before_any_work(
    argv: list[str], flag: str, tmp_path: Path, a_file: Path, no_work: None, capsys
) -> None:
    args = [a.format(file=a_file, tmp=tmp_path) for a in argv]
    line = _refused(args, capsys)
    assert f"argument {flag}:" in line
    assert any(
        word in line for word in ("not a folder", "does not exist", "must end in", "folder;")
    )


def test_unwritable_folder_is_refused(
    tmp_path: Path, no_work: None, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.geteuid() == 0:  # root writes through the mode bits: answer as the OS would
        import ibvs_sim.cli.args as cli_args

        real = cli_args.tempfile.TemporaryFile

        def denied(*args: object, dir: object = None, **kwargs: object) -> object:
            if dir is not None and Path(str(dir)) == ro:
                raise PermissionError(13, "Permission denied", str(dir))
            return real(*args, dir=dir, **kwargs)

        monkeypatch.setattr(cli_args.tempfile, "TemporaryFile", denied)
    try:
        assert "cannot write in" in _refused(["run", "--plots", str(ro / "p")], capsys)
    finally:
        ro.chmod(0o700)


def test_proc_is_not_a_place_for_figures(no_work: None, capsys) -> None:
    assert "cannot write in '/proc'" in _refused(["render", "--out", "/proc/x"], capsys)


def test_default_sweep_folder_is_checked_too(
    tmp_path: Path, no_work: None, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sweep_example").write_text("a file where the results folder would go")
    assert main(["sweep", "example"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sweep_example" in err[0] and "--out" in err[0]


def test_a_folder_as_scenario_says_it_is_a_folder(tmp_path: Path, capsys) -> None:
    assert main(["run", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a folder, not a scenario file" in err
    assert "not found" not in err


def test_good_output_paths_pass(tmp_path: Path, capsys) -> None:
    out = tmp_path / "new" / "deeper"
    assert main(["run", "test2", "--oracle", "--duration", "0.2", "--json", "--plots", str(out),
                 "--save", str(tmp_path / "t.npz")]) == 0  # fmt: skip
    assert (out / "image_plane.png").is_file() and (tmp_path / "t.npz").is_file()


def test_version_matches_the_package_metadata(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    printed = capsys.readouterr().out.strip()
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert printed == f"ibvs-sim {meta}" == f"ibvs-sim {importlib.metadata.version('ibvs_sim')}"


@pytest.mark.parametrize("command", ["run", "track"])
def test_help_lists_every_controller(command: str, capsys) -> None:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in CONTROLLER_NAMES:
        assert name in text, name


def _rerun_cli() -> str | None:
    cand = Path(sys.executable).with_name("rerun")
    return str(cand) if cand.exists() else shutil.which("rerun")


def test_sigterm_mid_record_closes_the_file_like_ctrl_c(tmp_path: Path) -> None:
    path = tmp_path / "terminated.rrd"
    cmd = [sys.executable, "-m", "ibvs_sim.cli", "run", "test2", "--oracle", "--record", str(path)]
    proc = subprocess.Popen(
        [*cmd, "--duration", "600"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 90:
            if path.exists() and path.stat().st_size > 300_000:  # some tens of steps written
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert err.decode().strip().splitlines()[-1] == "ibvs-sim: terminated (SIGTERM)"
    rerun = _rerun_cli()
    if rerun is not None:  # the rerun CLI's own check that the file is whole
        env = {**os.environ, "RERUN_ANALYTICS": "0"}
        ok = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, env=env)
        assert ok.returncode == 0, ok.stderr.decode()[-2000:]
    contents = read_recording(path)  # and rerun's reader, always
    assert not contents.truncated
    ep = contents.episodes["fampc"]
    assert ep.status == "interrupted" and ep.detail == "SIGTERM"
    assert ep.n_steps > 20


def test_sigterm_handler_is_restored_after_a_command() -> None:
    before = signal.getsignal(signal.SIGTERM)
    assert main(["scenarios"]) == 0
    assert signal.getsignal(signal.SIGTERM) == before


def _empty_recording(path: Path, with_episode: bool) -> None:
    with Recording(path, ["fampc"]) as rec:
        if not with_episode:
            return
        with ServoLoop(load_scenario("test2"), "fampc", oracle=True) as loop:

            class Interrupted(WrappingStage):
                def measure(self, *args: object) -> None:  # type: ignore[override]
                    raise KeyboardInterrupt

            loop.sensor.wrap(Interrupted())  # stopped before the first step
            with pytest.raises(KeyboardInterrupt):
                rec.record(loop, 1.0)


@pytest.mark.parametrize("with_episode", [False, True])
def test_replay_of_a_recording_without_steps_is_an_error(
    with_episode: bool, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "empty.rrd"
    _empty_recording(path, with_episode)
    eps = read_recording(path).episodes
    assert all(ep.n_steps == 0 for ep in eps.values())
    for extra in (["--summary", "--json"], ["--summary"], ["--plots", str(tmp_path / "p")]):
        assert main(["replay", str(path), *extra]) == 2
        out, err = capsys.readouterr()
        assert out == ""
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "no recorded step" in lines[0], lines
        if with_episode:
            assert "fampc: interrupted" in lines[0]
    assert not (tmp_path / "p").exists()

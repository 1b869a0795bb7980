"""Rerun recordings: what the file holds, that it survives Ctrl-C and failures, and replay."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun as rr

from ibvs_sim.cli import main
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.record.columns import StepBuffer
from ibvs_sim.record.recording import Recording
from ibvs_sim.record.replay import read_recording
from ibvs_sim.studies.episode import run_job


def _chunks(path: Path) -> dict[str, list]:
    """Record batches of every entity (static and temporal), in file order."""
    out: dict[str, list] = {}
    for ch in rr.chunk.RrdReader(str(path)).stream():
        out.setdefault(ch.entity_path, []).append((ch.is_static, ch.to_record_batch()))
    return out


def _temporal(chunks: dict[str, list], entity: str, column: str) -> tuple[np.ndarray, list]:
    """Steps and values of one component of a temporal entity, ordered by step."""
    steps, values = [], []
    for static, rb in chunks.get(entity, []):
        if not static and column in rb.schema.names:
            steps += rb.column("step").to_pylist()
            values += rb.column(column).to_pylist()
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps)[order], [values[i] for i in order]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    sc = load_scenario("test1")
    with Recording(path, ["fampc"]) as rec:
        tr, summary = run_job(
            sc, "fampc", oracle=True, seed=None, duration_s=4.0, recording=rec, progress=False
        )
    return path, tr, summary


def test_recording_rebuilds_the_runners_trajectory_and_metrics_exactly(oracle_run) -> None:
    path, tr, _ = oracle_run
    ep = read_recording(path).episodes["fampc"]
    assert ep.status == "completed" and ep.n_steps == len(tr.t) == 100
    rebuilt = ep.trajectory
    for f in dataclasses.fields(tr):
        if f.name != "meta":
            assert _same(getattr(tr, f.name), getattr(rebuilt, f.name)), f.name
    assert rebuilt.meta == tr.meta
    assert rebuilt.metrics() == tr.metrics()
    m = tr.metrics()
    assert np.isfinite(m.rt_s) and np.isfinite(m.mse)  # the comparison covers every index


def test_replay_summary_prints_the_runners_metrics(oracle_run, capsys) -> None:
    path, _, summary = oracle_run
    assert main(["replay", str(path), "--summary", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got.pop("status") == "completed" and got.pop("steps") == 100
    assert got == summary


def test_recording_holds_the_scene_series_and_layout(oracle_run) -> None:
    path, tr, _ = oracle_run
    ch = _chunks(path)
    reader = rr.chunk.RrdReader(str(path))
    assert reader.blueprints(), "the file carries a viewer layout"
    for ent in (
        "/fampc/world/camera",
        "/fampc/world/tag",
        "/fampc/world/robot/wrist_3_link",
        "/fampc/world/camera_path",
        "/fampc/world/camera/image/features/predicted",
        "/fampc/world/camera/image/features/detected",
        "/fampc/plots/feature_error_px",
        "/fampc/plots/alpha",
        "/fampc/plots/manipulability",
    ):
        steps = set()
        for static, rb in ch[ent]:
            if not static:
                steps.update(rb.column("step").to_pylist())
        assert steps == set(range(len(tr.t))), ent
    assert any(s for s, _ in ch["/fampc/world/camera/image"])  # the pinhole, static
    assert "/fampc/world/camera/image/rgb" not in ch  # --oracle renders nothing
    # the logged camera pose and per-feature errors are the trajectory's
    steps, trans = _temporal(ch, "/fampc/world/camera", "Transform3D:translation")
    np.testing.assert_allclose(np.array([t[0] for t in trans]), tr.T_world_cam[:, :3, 3], atol=1e-6)
    steps, err = _temporal(ch, "/fampc/plots/feature_error_px", "Scalars:scalars")
    np.testing.assert_array_equal(np.array(err), (tr.features_true - tr.desired).reshape(-1, 8))
    # the predicted horizon starts at the features the controller used
    _, strips = _temporal(ch, "/fampc/world/camera/image/features/predicted", "LineStrips2D:strips")
    k = 10
    assert len(strips[k]) == 4
    np.testing.assert_allclose(np.array(strips[k][0])[0], tr.features[k, 0], atol=1e-3)
    np.testing.assert_allclose(
        np.array(strips[k][0])[1:], tr.predicted[k].reshape(-1, 4, 2)[:, 0], atol=1e-3
    )


def test_rendered_recording_holds_the_wrist_image_and_depth(tmp_path: Path) -> None:
    sc = load_scenario("test1")
    path = tmp_path / "rendered.rrd"
    with ServoLoop(sc, "fampc") as loop, Recording(path, ["fampc"]) as rec:
        tr = rec.record(loop, 0.4)
        rgb_last, depth_last = (a.copy() for a in loop.source.last_frame)
    ch = _chunks(path)
    n = len(tr.t)
    steps, jpgs = _temporal(ch, "/fampc/world/camera/image/rgb", "EncodedImage:blob")
    assert list(steps) == list(range(n))
    img = cv2.imdecode(np.frombuffer(bytes(jpgs[-1][0]), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert img.shape == (480, 640, 3)
    assert np.abs(img.astype(float) - rgb_last).mean() < 3.0  # JPEG of the last frame
    steps, pngs = _temporal(ch, "/fampc/world/camera/image/depth", "EncodedDepthImage:blob")
    assert list(steps) == list(range(n))
    mm = cv2.imdecode(np.frombuffer(bytes(pngs[-1][0]), np.uint8), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and mm.shape == (480, 640)
    finite = np.isfinite(depth_last)
    assert np.abs(mm[finite] / 1000.0 - depth_last[finite]).max() <= 0.0005 + 1e-6
    # independent check at the tag centre: its depth is the mean of the corners' exact depths
    c = tr.features_true[-1]
    A = np.array([c[2] - c[0], c[1] - c[3]]).T  # diagonals p1-p3 and p4-p2 meet at the centre
    s = np.linalg.solve(A, c[1] - c[0])
    centre = c[0] + s[0] * (c[2] - c[0])
    u, v = np.rint(centre).astype(int)
    assert abs(mm[v, u] / 1000.0 - tr.depths_true[-1].mean()) < 0.002


def test_sigint_mid_run_leaves_a_complete_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "interrupted.rrd"
    cmd = [sys.executable, "-m", "ibvs_sim.cli", "run", "--oracle", "--record", str(path)]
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
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    contents = read_recording(path)
    assert not contents.truncated
    ep = contents.episodes["fampc"]
    assert ep.status == "interrupted"
    n = ep.n_steps
    assert 20 < n < 15000
    # the recorded steps are those of an uninterrupted run of the same episode
    ref = run_scenario(load_scenario("test1"), "fampc", oracle=True, duration_s=n * 0.04)
    assert _same(ep.trajectory.features_true, ref.features_true)
    assert _same(ep.trajectory.twist_cmd, ref.twist_cmd)


def test_exception_in_a_step_leaves_every_step_before_it(tmp_path: Path) -> None:
    sc = load_scenario("test2")
    path = tmp_path / "failed.rrd"
    with ServoLoop(sc, "mpc-l", oracle=True) as loop:
        ref = loop.run(0.6)
        step = loop.controller.step
        calls = {"n": 0}

        def failing(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == 8:
                raise RuntimeError("injected fault")
            return step(*args, **kwargs)

        loop.controller.step = failing
        with Recording(path, ["mpc-l"]) as rec, pytest.raises(RuntimeError, match="injected"):
            rec.record(loop, 0.6)
    contents = read_recording(path)
    ep = contents.episodes["mpc-l"]
    assert ep.status == "failed" and "injected fault" in ep.detail
    assert ep.n_steps == 7
    # the episode property says how it ended and holds no metrics of a partial run
    assert contents.properties["episode_mpc-l"] == {"status": "failed", "steps": 7}
    for name in ("features_true", "twist_cmd", "q", "T_world_cam"):
        assert _same(getattr(ep.trajectory, name), getattr(ref, name)[:7]), name


def test_compare_records_one_root_per_controller(tmp_path: Path, capsys) -> None:
    path = tmp_path / "compare.rrd"
    argv = ["compare", "test2", "--oracle", "--duration", "0.4", "--json", "--record", str(path)]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    contents = read_recording(path)
    assert contents.controllers == ("mpc-l", "mpc-h", "fampc", "ibvs")
    for name, summary in printed.items():
        ep = contents.episodes[name]
        assert ep.status == "completed" and ep.n_steps == 10
        from ibvs_sim.experiment.summary import compare_summary

        assert compare_summary(ep.trajectory) == summary
        prop = contents.properties[f"episode_{name}"]
        assert prop["status"] == "completed" and prop["steps"] == 10
        assert prop["itae"] == summary["itae"] and prop["converged"] == summary["converged"]
    assert contents.name == "test2 mpc-l+mpc-h+fampc+ibvs seed 0 oracle"
    assert contents.properties["run"]["controllers"] == ["mpc-l", "mpc-h", "fampc", "ibvs"]


def test_recording_name_and_properties_read_back(tmp_path: Path, capsys) -> None:
    import ibvs_sim

    path = tmp_path / "named.rrd"
    argv = ["run", "test1", "--controller", "mpc-h", "--oracle", "--seed", "3"]
    assert main([*argv, "--duration", "3.0", "--json", "--record", str(path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    contents = read_recording(path)
    assert contents.name == "test1 mpc-h seed 3 oracle"
    run = contents.properties["run"]
    assert run["scenario"] == "test1" and run["controllers"] == ["mpc-h"] and run["seed"] == 3
    assert run["feature_source"] == "oracle" and run["duration_s"] == 3.0
    assert run["package"] == "ibvs_sim" and run["package_version"] == ibvs_sim.__version__
    ep = contents.properties["episode_mpc-h"]
    assert ep["status"] == "completed" and ep["steps"] == 75
    for key in ("rt_s", "itae", "mse", "final_error_px", "converged", "max_linear_speed"):
        assert ep[key] == summary[key], key  # the metrics printed at the end of the run
    # the same name, read with rerun's own reader (what the viewer lists)
    names = []
    for ch in rr.chunk.RrdReader(str(path)).stream():
        if ch.entity_path == rr.RECORDING_PROPERTIES_PATH:
            rb = ch.to_record_batch()
            if "RecordingInfo:name" in rb.schema.names:
                names += rb.column("RecordingInfo:name").to_pylist()
    assert names == [["test1 mpc-h seed 3 oracle"]]
    assert main(["replay", str(path), "--summary"]) == 0
    assert "recording: test1 mpc-h seed 3 oracle" in capsys.readouterr().out


def test_replay_plots_redraw_the_runs_figures(tmp_path: Path, capsys) -> None:
    path = tmp_path / "run.rrd"
    a, b = tmp_path / "from_run", tmp_path / "from_replay"
    argv = ["run", "test2", "--oracle", "--duration", "1.0", "--record", str(path)]
    assert main([*argv, "--plots", str(a), "--json"]) == 0
    assert main(["replay", str(path), "--plots", str(b)]) == 0
    capsys.readouterr()
    names = sorted(p.name for p in a.glob("*.png"))
    assert "alpha_surface.png" in names and "image_plane.png" in names
    assert sorted(p.name for p in b.glob("*.png")) == names
    for name in names:  # same data, same figure, byte for byte
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_replay_without_a_display_prints_the_metrics_and_how_to_view(
    oracle_run, monkeypatch, capsys
) -> None:
    path, _, summary = oracle_run
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import ibvs_sim.cli.replay as replay

    def no_viewer(*a, **k):
        raise AssertionError("no viewer without a display")

    monkeypatch.setattr(replay.subprocess, "call", no_viewer)
    assert main(["replay", str(path)]) == 0
    out, err = capsys.readouterr()
    assert "no display" in err and f"run 'rerun {path}' where there is a display" in err
    assert "fampc: completed, 100 steps" in out  # the metrics, as --summary prints them
    rt = next(line for line in out.splitlines() if line.startswith("response time RT"))
    assert rt.split()[3] == f"{summary['rt_s']:.2f}"
    assert main(["replay", str(path), "--summary"]) == 0
    assert capsys.readouterr().out == out
    launched = []
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(replay.subprocess, "call", lambda cmd: launched.append(cmd) or 0)
    assert main(["replay", str(path)]) == 0
    assert launched and launched[0][-1] == str(path) and Path(launched[0][0]).name == "rerun"


def test_bad_files_are_one_line_errors(tmp_path: Path, capsys) -> None:
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    assert main(["replay", str(junk), "--summary"]) == 2
    assert main(["replay", str(tmp_path / "missing.rrd"), "--summary"]) == 2
    with pytest.raises(SystemExit) as exc:  # refused while the command line is read
        main(["run", "--oracle", "--record", str(tmp_path / "run.txt")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("ibvs-sim: error: ") for line in err)


class _FlakyStream:
    """Stands in for a RecordingStream; the n-th send raises KeyboardInterrupt."""

    def __init__(self, fail_at: int) -> None:
        self.sent: dict[str, list[int]] = {}
        self.calls = 0
        self.fail_at = fail_at

    def send_columns(self, entity, indexes, columns) -> None:
        self.calls += 1
        if self.calls == self.fail_at:
            raise KeyboardInterrupt
        self.sent.setdefault(entity, []).extend(indexes[0].as_arrow_array().to_pylist())


def test_a_flush_interrupted_half_way_resumes_without_loss_or_repeats() -> None:
    stream = _FlakyStream(fail_at=2)
    buf = StepBuffer(stream, flush_every=100)  # type: ignore[arg-type]
    for k in range(5):
        items = {"/a": ("scalars", float(k)), "/b": ("scalars", [k, k]), "/c": ("scalars", 1.0)}
        buf.add(k, 0.04 * k, items)
    with pytest.raises(KeyboardInterrupt):
        buf.flush()
    buf.add(5, 0.2, {"/a": ("scalars", 5.0), "/b": ("scalars", [5, 5])})
    buf.flush()
    assert stream.sent == {
        "/a": [0, 1, 2, 3, 4, 5],
        "/b": [0, 1, 2, 3, 4, 5],
        "/c": [0, 1, 2, 3, 4],
    }


def test_record_refuses_an_undeclared_controller(tmp_path: Path) -> None:
    from ibvs_sim.core.errors import ConfigError

    with (
        ServoLoop(load_scenario("test1"), "ibvs", oracle=True) as loop,
        Recording(tmp_path / "x.rrd", ["fampc"]) as rec,
        pytest.raises(ConfigError, match="not declared"),
    ):
        rec.record(loop, 0.08)
    assert os.path.getsize(tmp_path / "x.rrd") > 0

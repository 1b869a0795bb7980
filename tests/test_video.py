"""Videos of runs, comparisons and replays: decoded, counted and compared with their sources."""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

from ibvs_sim.cli import main
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.gym.registration import ENV_ID, register_envs
from ibvs_sim.plots.snapshot import render_snapshot
from ibvs_sim.video.writer import POINT_COLORS, EpisodeVideo, FrameInfo, VideoComposer, draw_wrist

register_envs()


def _frames(path: Path) -> np.ndarray:
    return iio.imread(path, index=None)  # (N, H, W, 3), every frame decoded


def _same_fraction(a: np.ndarray, b: np.ndarray, tol: float = 10.0) -> float:
    """Fraction of pixels whose colours differ by less than ``tol`` (mean over channels)."""
    return float((np.abs(a.astype(int) - b.astype(int)).mean(axis=-1) < tol).mean())


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    ga = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY).astype(float).ravel()
    gb = cv2.cvtColor(b, cv2.COLOR_RGB2GRAY).astype(float).ravel()
    return float(np.corrcoef(ga, gb)[0, 1])


def test_draw_wrist_puts_each_feature_where_it_is() -> None:
    desired = np.array([[380, 300], [380, 180], [260, 180], [260, 300]], float)
    detected = desired + np.array([[-60, 40], [-50, 30], [-40, 20], [-30, 10]])
    fi = FrameInfo(
        label="x",
        t=0.0,
        error_px=1.0,
        wrist=np.full((480, 640, 3), 128, np.uint8),
        overview=None,
        desired=desired,
        detected=detected,
        used=detected,
        predicted=None,
        bounds=(40, 600, 30, 450),
    )
    img = draw_wrist(fi)
    for i in range(4):
        u, v = desired[i].astype(int)
        assert tuple(img[v, u + 8]) == POINT_COLORS[i]  # on the ring (radius 8 px)
        assert tuple(img[v, u]) == (128, 128, 128)  # a ring: its centre is untouched
        u, v = detected[i].astype(int)
        assert tuple(img[v, u]) == POINT_COLORS[i]  # a filled dot
    assert tuple(img[30, 300]) == (255, 220, 0)  # the output bound's top edge


def test_run_video_has_one_frame_per_step_of_both_views(tmp_path: Path, capsys) -> None:
    video = tmp_path / "run.mp4"
    argv = ["run", "test1", "--oracle", "--duration", "0.4", "--video", str(video)]
    assert main(argv) == 0
    assert str(video) in capsys.readouterr().out
    frames = _frames(video)
    assert frames.shape == (10, 480, 1280, 3)  # 0.4 s at Ts = 0.04 s
    # step 0 shows the scenario's start: the same views as `render --scenario test1`
    sc = load_scenario("test1")
    wrist = render_snapshot(tmp_path / "w", scenario=sc, camera="wrist")
    over = render_snapshot(tmp_path / "o", scenario=sc, camera="overview")
    ref_w = cv2.imread(wrist["rgb_png"])[..., ::-1]
    ref_o = cv2.imread(over["rgb_png"])[..., ::-1]
    # (all but the overlays and the compression noise; each half matches its own view far
    # better than the other camera's)
    assert _same_fraction(frames[0][:, :640], ref_w) > 0.85
    assert _same_fraction(frames[0][:, 640:], ref_o) > 0.95
    assert (
        _same_fraction(frames[0][:, :640], ref_o) < _same_fraction(frames[0][:, :640], ref_w) - 0.3
    )


def test_bad_video_paths_are_refused_before_the_run(tmp_path: Path, capsys) -> None:
    for bad in (tmp_path / "run.avi", tmp_path / "missing" / "run.mp4", tmp_path):
        for command in ("run", "track"):
            argv = [command, "--oracle", "--duration", "3.2", "--video", str(bad)]
            assert main(argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("ibvs-sim: error: video file")
    assert main(["replay", str(tmp_path / "none.rrd"), "--video", "x.gif"]) == 2
    assert "must end in .mp4" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.mp4"))


def test_compare_video_puts_the_controllers_side_by_side(tmp_path: Path, capsys) -> None:
    video = tmp_path / "compare.mp4"
    argv = ["compare", "test2", "--oracle", "--duration", "0.4", "--video", str(video)]
    assert main([*argv, "--json"]) == 0
    capsys.readouterr()
    frames = _frames(video)
    assert frames.shape == (10, 480, 4 * 320, 3)
    # the four columns start from the same state: their first frames agree (but for the
    # overlaid labels), and the controllers then move differently
    cols = frames[0].reshape(480, 4, 320, 3).transpose(1, 0, 2, 3)
    assert min(_corr(cols[0][60:], c[60:]) for c in cols[1:]) > 0.95
    last = frames[-1].reshape(480, 4, 320, 3).transpose(1, 0, 2, 3)
    assert _corr(last[0][60:240], last[3][60:240]) < 0.99  # MPC-L vs the classic law


def test_suite_video_is_one_file_per_run(tmp_path: Path, capsys) -> None:
    out = tmp_path / "videos"
    argv = ["suite", "--tasks", "test2", "--controllers", "fampc", "mpc-h", "--oracle"]
    assert main([*argv, "--duration", "0.2", "--video", str(out)]) == 0
    capsys.readouterr()
    for c in ("fampc", "mpc-h"):
        frames = _frames(out / f"test2__{c}.mp4")
        assert frames.shape == (5, 480, 1280, 3)  # 0.2 s at Ts = 0.04 s, wrist | overview
    bad = tmp_path / "file.txt"
    bad.write_text("x")
    with pytest.raises(SystemExit) as e:
        main([*argv, "--video", str(bad)])
    assert e.value.code == 2


@pytest.mark.parametrize("oracle", [False, True], ids=["rendered", "oracle"])
def test_replay_video_matches_the_runs_video(oracle: bool, tmp_path: Path, capsys) -> None:
    rrd, run_mp4, replay_mp4 = tmp_path / "r.rrd", tmp_path / "run.mp4", tmp_path / "replay.mp4"
    argv = ["run", "test2", "--duration", "0.4", "--record", str(rrd), "--video", str(run_mp4)]
    # rendered: the wrist images come from the recording's JPEG frames; oracle: the
    # recording has none, so the wrist view is rendered from the recorded state
    assert main([*argv, *(["--oracle"] if oracle else [])]) == 0
    assert main(["replay", str(rrd), "--video", str(replay_mp4)]) == 0
    assert "(10 frames)" in capsys.readouterr().out
    a, b = _frames(run_mp4), _frames(replay_mp4)
    assert a.shape == b.shape == (10, 480, 1280, 3)
    diff = np.abs(a.astype(int) - b.astype(int))
    assert diff[..., :640, :].mean() < (1.0 if oracle else 4.0)  # JPEG vs raw when rendered
    assert diff[..., 640:, :].mean() < 1.0  # the overview re-rendered from the recorded state


def test_a_failing_episode_leaves_a_complete_video_of_its_steps(tmp_path: Path) -> None:
    path = tmp_path / "failed.mp4"
    sc = load_scenario("test1")
    with ServoLoop(sc, "mpc-l", oracle=True) as loop:
        step = loop.controller.step
        calls = {"n": 0}

        def failing(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == 6:
                raise RuntimeError("injected fault")
            return step(*args, **kwargs)

        loop.controller.step = failing
        with (
            pytest.raises(RuntimeError, match="injected"),
            VideoComposer(path, ["mpc-l"], fps=25) as video,
            EpisodeVideo(video, loop),
        ):
            loop.run(1.0)
    assert _frames(path).shape[0] == 5  # the five completed steps


def test_the_env_works_with_gymnasiums_record_video(tmp_path: Path) -> None:
    from gymnasium.wrappers import RecordVideo

    env = gym.make(ENV_ID, render_mode="rgb_array", random_start=False, max_episode_steps=6)
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda i: True, disable_logger=True)
    try:
        env.reset(seed=0)
        truncated = False
        while not truncated:
            *_, truncated, _ = env.step(np.zeros(6, np.float32))
    finally:
        env.close()
    (video,) = folder.glob("*.mp4")
    frames = _frames(video)
    assert frames.shape[0] == 7 and frames.shape[1:3] == (480, 640)  # reset + 6 steps

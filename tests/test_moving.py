"""The moving target: motion formulas, schema, the runner's use of it, FAMPC tracking.

Oracles: the documented closed forms of the motion (lift height at half a period, yaw
at half a period, distance after the linear phase); the recorded tag poses against the
motion function; the exact corner projections of the simulation for the tracking
indices; a synthetic trajectory with known errors.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.core.frames import make_T
from ibvs_sim.experiment.metrics import mean_pixel_error
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario, loads_scenario
from ibvs_sim.experiment.target_motion import TargetMotionConfig, motion_function
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.studies.tracking import tracking_metrics, tracking_window_start

T0 = make_T(np.eye(3), [0.4, 0.1, 0.004])
CFG = TargetMotionConfig(
    kind="paper_like",
    start_s=1.0,
    lift_m=0.03,
    lift_period_s=4.0,
    velocity_m_s=(0.02, -0.01, 0.0),
    linear_duration_s=3.0,
    yaw_deg=12.0,
    yaw_period_s=6.0,
)


def test_motion_follows_the_documented_closed_forms() -> None:
    f = motion_function(CFG, T0)
    assert f is not None
    assert np.allclose(f(0.0), T0) and np.allclose(f(1.0), T0)
    # half a lift period after the start: at the top of the lift
    T = f(1.0 + 2.0)
    assert T[2, 3] - T0[2, 3] == pytest.approx(0.03, abs=1e-12)
    assert np.allclose(T[:2, 3] - T0[:2, 3], [0.04, -0.02], atol=1e-12)
    # half a yaw period: the largest rotation, about the tag normal only
    T = f(1.0 + 3.0)
    R = T0[:3, :3].T @ T[:3, :3]
    assert math.degrees(math.atan2(R[1, 0], R[0, 0])) == pytest.approx(12.0, abs=1e-9)
    assert np.allclose(R[:, 2], [0, 0, 1], atol=1e-12)
    # after the linear phase: it stays where it stopped; a full lift period is back down
    T = f(1.0 + 8.0)
    assert np.allclose(T[:3, 3] - T0[:3, 3], [0.06, -0.03, 0.0], atol=1e-12)
    # continuous where it starts
    assert np.linalg.norm(f(1.0 + 1e-4)[:3, 3] - T0[:3, 3]) < 1e-5
    assert motion_function(TargetMotionConfig(), T0) is None


def test_scenario_schema_of_the_motion_table() -> None:
    sc = load_scenario("moving")
    assert sc.target.motion.kind == "paper_like" and sc.target.motion.start_s == 3.0
    assert load_scenario("test1").target.motion.kind == "none"
    text = Path(load_scenario("test1").path).read_text(encoding="utf-8")
    good = text.replace("[sensor]", "[target.motion]\nkind = 'paper_like'\nlift_m = 0.01\n[sensor]")
    assert loads_scenario(good).target.motion.lift_m == 0.01
    bad_kind = good.replace("kind = 'paper_like'", "kind = 'wobble'")
    with pytest.raises(ScenarioError, match=r"kind.*paper_like"):
        loads_scenario(bad_kind)
    bad_key = good.replace("lift_m = 0.01", "lift_speed = 0.01")
    with pytest.raises(ScenarioError, match=r"target\.motion\.lift_speed.*allowed"):
        loads_scenario(bad_key)
    bad_value = good.replace("lift_m = 0.01", "lift_period_s = 0.0")
    with pytest.raises(ScenarioError, match="lift_period_s"):
        loads_scenario(bad_value)


def test_runner_moves_the_tag_as_the_scenario_says() -> None:
    sc = load_scenario("moving").replace(duration_s=4.0)
    tr = run_scenario(sc, "fampc", oracle=True)
    f = motion_function(sc.target.motion, tr.T_world_tag[0])
    for k in range(0, len(tr.t), 7):
        assert np.allclose(tr.T_world_tag[k], f(tr.t[k]), atol=1e-9)
    assert np.linalg.norm(tr.T_world_tag[-1, :3, 3] - tr.T_world_tag[0, :3, 3]) > 0.005
    # an explicit motion replaces the scenario's
    fixed = run_scenario(sc, "fampc", oracle=True, target_motion=lambda t: tr.T_world_tag[0])
    assert np.allclose(fixed.T_world_tag, tr.T_world_tag[0], atol=1e-12)


@pytest.fixture(scope="module")
def tracked() -> tuple[Trajectory, float]:
    sc = load_scenario("moving")
    return run_scenario(sc, "fampc"), tracking_window_start(sc)


def test_fampc_keeps_the_moving_tag_in_view_and_tracks_it(tracked) -> None:
    tr, start = tracked
    assert not tr.meta["oracle"]  # rendered and detected every step
    assert np.all(tr.detection_status == "ok") and np.all(tr.control_status == "ok")
    tag = tr.T_world_tag[:, :3, 3]
    assert np.linalg.norm(tag - tag[0], axis=1).max() > 0.08  # the target really moved
    m = tracking_metrics(tr, start)
    assert m.in_view and m.visibility_violation_px == 0.0 and m.min_image_margin_px > 50
    assert m.samples == round((15.0 - start) / 0.04)
    assert m.mean_error_px < 8.0 and m.p95_error_px < 12.0
    # the camera followed: seeing the centred goal square, its optical centre stands on
    # the tag's normal through the tag's centre, before the motion and after it
    assert mean_pixel_error(tr.features_true[-1:], tr.desired)[0] < 3.0
    cam = tr.T_world_cam[:, :3, 3]
    k = int(np.searchsorted(tr.t, start))
    for i in (k, -1):
        R, p = tr.T_world_tag[i, :3, :3], tr.T_world_tag[i, :3, 3]
        cam_in_tag = R.T @ (cam[i] - p)
        assert np.linalg.norm(cam_in_tag[:2]) < 0.01 and cam_in_tag[2] > 0.1
    assert np.linalg.norm(tag[-1, :2] - tag[k, :2]) > 0.08


def test_fampc_tracks_the_moving_tag_without_lag(tracked) -> None:
    # the tracking goal, rendered and detected: the target's image motion fed forward
    tr, start = tracked
    assert tr.meta["feedforward"] is True  # on by default: the scenario's target moves
    m = tracking_metrics(tr, start)
    assert m.mean_error_px <= 1.5 and m.p95_error_px <= 2.5 and m.in_view
    # within the bounds: measured speed <= 1.02x and acceleration <= 1.15x (per component)
    r = tr.metrics()
    c = load_scenario("moving").controller
    assert max(r.max_linear_speed / c.v_max, r.max_angular_speed / c.w_max) <= 1.02
    assert max(r.max_linear_accel / c.a_lin_max, r.max_angular_accel / c.a_ang_max) <= 1.15


def _synthetic(t: np.ndarray, offset: np.ndarray) -> Trajectory:
    K = len(t)
    desired = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
    feats = desired[None] + offset[:, None, :]
    z = np.zeros((K, 6))
    eye = np.tile(np.eye(4), (K, 1, 1))
    return Trajectory(
        t=t,
        features=feats,
        depths=np.ones((K, 4)),
        features_true=feats,
        depths_true=np.ones((K, 4)),
        detection_status=np.array(["ok"] * K),
        control_status=np.array(["ok"] * K),
        twist_cmd=z,
        twist_measured=z,
        alpha=np.zeros(K),
        S=np.zeros(K),
        M=np.zeros(K),
        predicted=np.zeros((K, 10, 8)),
        solve_time_s=np.zeros(K),
        slack=np.zeros(K),
        q=z,
        qdot=z,
        twist_realized=z,
        ik_scale=np.ones(K),
        limiting_joint=np.full(K, -1),
        arm_status=np.array(["ok"] * K),
        manipulability=np.zeros(K),
        T_world_cam=eye,
        T_world_tag=eye,
        desired=desired,
        meta={"controller": "x", "u_min_px": 40, "u_max_px": 600, "v_min_px": 30, "v_max_px": 450},
    )


def test_tracking_metrics_on_known_errors() -> None:
    t = 0.04 * np.arange(200)
    r = np.where(t < 2.0, 100.0, 1.0 + (np.arange(200) % 10))  # 1..10 px after 2 s
    tr = _synthetic(t, np.column_stack([r * 0.6, r * 0.8]))  # |offset| = r
    m = tracking_metrics(tr, 2.0)
    tail = r[t >= 2.0]
    assert m.samples == tail.size == 150
    assert m.mean_error_px == pytest.approx(5.5) and m.max_error_px == pytest.approx(10.0)
    assert m.p95_error_px == pytest.approx(np.percentile(tail, 95))
    # the 100 px offset pushed p1 to u = 440, v = 380: margin 99.5 px to the bottom border
    assert m.min_image_margin_px == pytest.approx(479.5 - 380.0)
    assert m.in_view and m.visibility_violation_px == 0.0
    near = _synthetic(t, np.column_stack([np.full(200, 250.0), np.zeros(200)]))
    m = tracking_metrics(near, 0.0)  # u = 630: beyond the bound, inside the image
    assert m.visibility_violation_px == pytest.approx(30.0) and m.in_view
    out = _synthetic(t, np.column_stack([np.full(200, 270.0), np.zeros(200)]))
    m = tracking_metrics(out, 0.0)  # u = 650: outside the image
    assert m.visibility_violation_px == pytest.approx(50.0) and not m.in_view


def test_dropped_frames_do_not_take_the_tag_out_of_view() -> None:
    """A frame the sensor dropped says nothing about the tag; a frame that missed it does."""
    t = 0.04 * np.arange(100)
    tr = _synthetic(t, np.zeros((100, 2)))
    status = np.array(["ok"] * 100, dtype="<U16")
    status[::7] = "dropped"
    tr.detection_status = status
    assert tracking_metrics(tr, 0.0).in_view
    for missed in ("partial", "not_found"):
        status[50] = missed
        assert not tracking_metrics(tr, 0.0).in_view, missed


def test_cli_track_json() -> None:
    args = ["track", "--oracle", "--duration", "5", "--json"]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args], capture_output=True, text=True, check=True
    )
    out = json.loads(r.stdout)
    assert out["scenario"] == "moving" and out["controller"] == "fampc"
    tm = out["tracking"]
    assert tm["window_start_s"] == 3.0 and tm["samples"] == 50 and tm["in_view"]


@pytest.mark.parametrize(
    ("argv", "needs"),
    [
        (["--duration", "2"], "over 3.04 s"),  # the motion starts at 3 s
        (["--duration", "3"], "over 3.04 s"),  # the last sample is at 2.96 s
        (["--duration", "5", "--start", "6"], "over 6.04 s"),
        (["--duration", "2", "--compare-feedforward"], "over 3.04 s"),
    ],
)
def test_cli_track_refuses_a_window_after_the_run_before_running(
    argv: list[str], needs: str, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """A tracking window that starts after the run's last sample is refused in one line,
    before the episode is run (it used to fail only after the whole run)."""
    import ibvs_sim.studies.episode
    from ibvs_sim.cli import main

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("the episode ran before the window was checked")

    monkeypatch.setattr(ibvs_sim.studies.episode, "run_job", forbidden)
    assert main(["track", "--oracle", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tracking window starts" in err[0] and needs in err[0], err
    assert err[0].endswith("or an earlier --start")


def test_cli_track_records_and_films_the_tracked_episode(tmp_path: Path, capsys) -> None:
    """``track --record/--video``: the recording holds the tracked run (its tracking
    indices recomputed from it are the printed ones) and the video its frames; with
    ``--compare-feedforward`` (two episodes) they are refused in one line."""
    import imageio.v3 as iio

    from ibvs_sim.cli import main
    from ibvs_sim.record.replay import read_recording

    rrd, mp4 = tmp_path / "t.rrd", tmp_path / "t.mp4"
    argv = ["track", "--oracle", "--duration", "3.4", "--robot", "ur5e", "--json"]
    assert main([*argv, "--record", str(rrd), "--video", str(mp4)]) == 0
    tm = json.loads(capsys.readouterr().out)["tracking"]
    ep = read_recording(rrd).episodes["fampc"]
    assert ep.status == "completed" and ep.n_steps == 85
    assert ep.trajectory.meta["robot"] == "ur5e"
    again = tracking_metrics(ep.trajectory, tm["window_start_s"]).as_dict()
    assert again == pytest.approx(tm)
    assert iio.imread(mp4, index=None).shape[0] == 85  # every frame decoded
    assert main(["track", "--oracle", "--compare-feedforward", "--record", str(rrd)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not with --compare-feedforward" in err[0]

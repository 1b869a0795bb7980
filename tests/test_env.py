"""The gymnasium environment ``ibvs_sim/ArmServo-v0`` (also ``ibvs_sim/UR3Servo-v0``)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ibvs_sim.experiment.perturb import PoseNoise
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.gym.env import UR3ServoEnv
from ibvs_sim.gym.registration import ENV_ID, register_envs

register_envs()

ROOT = Path(__file__).resolve().parents[1]


def _no_warnings(fn, *args, **kwargs) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"oracle": True, "render_mode": "rgb_array", "render_camera": "overview"},
        {"oracle": False, "image_obs": True, "render_mode": "rgb_array"},
    ],
    ids=["oracle-overview", "rendered-image"],
)
def test_check_env_passes_without_warnings(kwargs: dict) -> None:
    env = gym.make(ENV_ID, **kwargs)
    try:
        assert _no_warnings(check_env, env.unwrapped) == []
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5
    finally:
        env.close()
    env.close()  # idempotent
    base = env.unwrapped
    assert base.loop.renderer is None and not base._renderers  # GL contexts freed


def test_registration_does_not_import_mujoco() -> None:
    code = (
        "import sys, ibvs_sim.gym.registration as r; r.register_envs(); import gymnasium; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported'; "
        "assert r.ENV_IDS == ('ibvs_sim/ArmServo-v0', 'ibvs_sim/UR3Servo-v0'); "
        "assert all(gymnasium.spec(i).entry_point == 'ibvs_sim.gym.env:ArmServoEnv' "
        "for i in r.ENV_IDS)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_the_package_registers_through_its_entry_point_not_at_import() -> None:
    """``import ibvs_sim`` registers nothing (and loads no gymnasium); the function in the
    ``gymnasium.envs`` entry-point group and ``import ibvs_sim.gym`` register both ids."""
    code = (
        "import sys, ibvs_sim, ibvs_sim.control; assert 'gymnasium' not in sys.modules; "
        "from importlib.metadata import entry_points; "
        "(ep,) = [e for e in entry_points(group='gymnasium.envs') if e.name == 'ibvs_sim']; "
        "import gymnasium; assert 'ibvs_sim/ArmServo-v0' not in gymnasium.registry; "
        "ep.load()(); assert {'ibvs_sim/ArmServo-v0', 'ibvs_sim/UR3Servo-v0'} "
        "<= set(gymnasium.registry); assert 'mujoco' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    make = (
        "import gymnasium as gym; "
        "env = gym.make('ibvs_sim.gym:ibvs_sim/ArmServo-v0', random_start=False); "
        "obs, _ = env.reset(seed=0); assert obs['features'].shape == (8,); env.close()"
    )
    subprocess.run([sys.executable, "-c", make], check=True, cwd=ROOT, timeout=300)


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list:
    obs, info = env.reset(seed=seed)
    out = [(obs, info["initial_px"])]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["features_true"]))
    return out


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return bool(np.array_equal(a, b))


def test_seeded_resets_are_reproducible_and_starts_follow_the_pose_noise() -> None:
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (8, 6)).astype(np.float32)
    env1, env2 = UR3ServoEnv(), UR3ServoEnv()
    try:
        r1, r2 = _rollout(env1, 7, actions), _rollout(env2, 7, actions)
        assert _equal(r1, r2)
        assert _equal(_rollout(env1, 7, actions), r1)  # the same env again, after other resets
        assert not np.array_equal(_rollout(env1, 8, actions)[0][1], r1[0][1])
        sc, c = env1.scenario, env1.scenario.controller
        m = PoseNoise().margin_px
        starts = np.array([env1.reset(seed=s)[1]["initial_px"] for s in range(6)])
        assert np.all(starts[..., 0] >= c.u_min_px + m) and np.all(starts[..., 0] <= c.u_max_px - m)
        assert np.all(starts[..., 1] >= c.v_min_px + m) and np.all(starts[..., 1] <= c.v_max_px - m)
        assert np.abs(starts - sc.initial_px).max() > 5.0  # really random
        # the exact projection at reset matches the drawn start
        obs, info = env1.reset(seed=3)
        np.testing.assert_allclose(
            env1._true_features(), info["initial_px"], atol=1e-5
        )  # pose solved to 1e-6
        # a fixed start: the scenario's, or one given in the options
        obs, info = env1.reset(seed=0, options={"random_start": False})
        np.testing.assert_allclose(obs["features"].reshape(4, 2), sc.initial_px, atol=0.5)
        fixed = starts[2]  # a start drawn above (so a view a camera can have)
        obs, info = env1.reset(seed=0, options={"initial_px": fixed})
        np.testing.assert_allclose(env1._true_features(), fixed, atol=1e-5)
    finally:
        env1.close()
        env2.close()


def test_raw_actions_equal_scaled_normalized_actions() -> None:
    a = np.random.default_rng(1).uniform(-1, 1, (5, 6)).astype(np.float32)
    norm, raw = UR3ServoEnv(), UR3ServoEnv(raw_action=True)
    try:
        np.testing.assert_allclose(raw.action_space.high, norm.twist_scale, rtol=1e-7)
        r_norm = _rollout(norm, 4, a)
        r_raw = _rollout(raw, 4, [x.astype(np.float64) * norm.twist_scale for x in a])
        for s_norm, s_raw in zip(r_norm[1:], r_raw[1:], strict=True):
            np.testing.assert_allclose(s_norm[4], s_raw[4], atol=1e-6)  # same motion
    finally:
        norm.close()
        raw.close()


def test_reward_is_the_sum_of_its_documented_terms() -> None:
    env = UR3ServoEnv(random_start=False)
    try:
        env.reset(seed=0)
        desired = env.scenario.desired_px
        a_prev = np.zeros(6)
        for k in range(6):
            a = np.full(6, 0.1 * (k + 1), dtype=np.float32)
            _, r, _, _, info = env.step(a)
            terms = info["reward_terms"]
            assert r == pytest.approx(sum(terms.values()), abs=1e-12)
            e = np.linalg.norm(info["features_true"].reshape(4, 2) - desired, axis=1).mean()
            assert terms["error"] == pytest.approx(-e / 100.0, rel=1e-12)
            assert terms["action"] == pytest.approx(-0.01 * np.mean(a.astype(float) ** 2))
            smooth = -0.1 * np.mean((a.astype(float) - a_prev) ** 2)
            assert terms["smoothness"] == pytest.approx(smooth)
            assert terms["bounds"] == 0.0 and terms["success"] == 0.0 and terms["lost"] == 0.0
            a_prev = a.astype(float)
            np.testing.assert_allclose(info["twist_cmd"], a * env.twist_scale, rtol=1e-6)
    finally:
        env.close()


def test_losing_the_target_terminates_with_the_lost_penalty() -> None:
    env = UR3ServoEnv(random_start=False)
    try:
        env.reset(seed=0)
        push = np.array([1.0, 0, 0, 0, 0, 0], dtype=np.float32)  # camera moves right: tag leaves
        for _ in range(200):
            _, _, term, trunc, info = env.step(push)
            if term or trunc:
                break
        assert term and not trunc and info["target_lost"] and not info["is_success"]
        assert info["detection_status"] != "ok"
        assert info["reward_terms"]["lost"] == -10.0
        assert info["reward_terms"]["bounds"] < 0.0  # a corner is beyond the output bounds
    finally:
        env.close()


def test_time_limit_truncates() -> None:
    env = gym.make(ENV_ID, max_steps=4, random_start=False)
    try:
        env.reset(seed=0)
        flags = [env.step(np.zeros(6, np.float32))[2:4] for _ in range(4)]
        assert flags == [(False, False)] * 3 + [(False, True)]
    finally:
        env.close()


def _load_example():
    spec = importlib.util.spec_from_file_location("fampc_gym", ROOT / "examples" / "fampc_gym.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("random_start,seed", [(False, 0), (True, 3)])
def test_fampc_drives_the_env_to_convergence_on_test1(random_start: bool, seed: int) -> None:
    example = _load_example()
    env = gym.make(ENV_ID, scenario="test1", random_start=random_start)
    try:
        res = example.run_episode(env, seed=seed)
    finally:
        env.close()
    assert res["success"] and res["final_error_px"] < 1.0
    assert res["t_s"] < load_scenario("test1").duration_s


# ------------------------------------------------------------------ vector envs, spec, held flag

_ASYNC_SCRIPT = """
import json, sys
import gymnasium as gym
import numpy as np
import ibvs_sim
from ibvs_sim.gym.env import UR3ServoEnv
from ibvs_sim.gym.registration import ENV_ID

def main(method):
    actions = np.random.default_rng(2).uniform(-0.3, 0.3, (3, 2, 6)).astype(np.float32)
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": method}, oracle=False)
    try:
        obs, _ = venv.reset(seed=[11, 12])
        vec = [obs["features"].copy()]
        for a in actions:
            obs, *_ = venv.step(a)
            vec.append(obs["features"].copy())
        held = obs["held"].tolist()
    finally:
        venv.close()
    # the parent renders only now, after its workers are gone
    single = []
    for i, seed in enumerate((11, 12)):
        env = UR3ServoEnv(oracle=False)
        try:
            o, _ = env.reset(seed=seed)
            rows = [o["features"]]
            for a in actions[:, i]:
                rows.append(env.step(a)[0]["features"])
        finally:
            env.close()
        single.append(rows)
    diff = float(np.abs(np.array(vec) - np.array(single).transpose(1, 0, 2)).max())
    print(json.dumps({"diff": diff, "held": held}))

if __name__ == "__main__":
    main(sys.argv[1])
"""


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_async_vector_env_renders_under_every_start_method(method: str, tmp_path: Path) -> None:
    # A fresh interpreter per start method (this test process has rendered already, and a
    # fork of it could not render); the timeout turns a hang into a failure.
    script = tmp_path / "async_env.py"
    script.write_text(_ASYNC_SCRIPT)
    try:
        r = subprocess.run(
            [sys.executable, str(script), method],
            capture_output=True,
            text=True,
            timeout=180,
            cwd=ROOT,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"AsyncVectorEnv with rendered features hangs under {method!r}")
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["diff"] < 1e-4  # each worker ran what a single env runs
    assert out["held"] == [[0], [0]]


_FORK_AFTER_RENDER = """
import multiprocessing as mp
import sys
import ibvs_sim
import mujoco
from ibvs_sim.core.errors import RenderBackendError
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, build_scene

def child(model):
    try:
        RgbdRenderer(model, CAMERA).render(mujoco.MjData(model))
    except RenderBackendError as exc:
        print("child:", exc, flush=True)
        sys.exit(3)
    sys.exit(0)

if __name__ == "__main__":
    model = build_scene()
    r = RgbdRenderer(model, CAMERA)
    assert not r.has_context  # building a renderer creates no GL context
    r.render(mujoco.MjData(model))
    assert r.has_context
    p = mp.get_context("fork").Process(target=child, args=(model,))
    p.start()
    p.join(60)
    sys.exit(p.exitcode if p.exitcode is not None else 99)
"""


def test_a_fork_of_a_process_that_rendered_gets_an_error_instead_of_hanging(
    tmp_path: Path,
) -> None:
    script = tmp_path / "fork_after_render.py"
    script.write_text(_FORK_AFTER_RENDER)
    r = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert r.returncode == 3, r.stdout + r.stderr[-2000:]
    assert "forkserver" in r.stdout and "spawn" in r.stdout


def test_the_spec_holds_the_episode_length_and_spec_tools_accept_it() -> None:
    from gymnasium.wrappers import TimeAwareObservation

    from ibvs_sim.gym.registration import MAX_EPISODE_STEPS

    sc = load_scenario("test1")
    assert gym.spec(ENV_ID).max_episode_steps == MAX_EPISODE_STEPS
    assert round(sc.duration_s / sc.controller.Ts) == MAX_EPISODE_STEPS  # the default's 12 s
    env = TimeAwareObservation(gym.make(ENV_ID, random_start=False))
    try:
        assert env.spec.max_episode_steps == MAX_EPISODE_STEPS
        assert env.observation_space.high[-1] == MAX_EPISODE_STEPS  # read from the spec
        obs, _ = env.reset(seed=0)
        assert obs[-1] == 0  # the flattened observation ends with the step count
        obs, *_ = env.step(np.zeros(6, np.float32))
        assert obs[-1] == 1 and obs in env.observation_space
    finally:
        env.close()
    # a made env truncates at the spec's length (shortened here), the bare env never does
    short = gym.make(ENV_ID, random_start=False, max_episode_steps=5)
    bare = UR3ServoEnv(random_start=False)
    try:
        for e in (short, bare):
            e.reset(seed=0)
        flags = [short.step(np.zeros(6, np.float32))[3] for _ in range(5)]
        assert flags == [False] * 4 + [True]
        assert not any(bare.step(np.zeros(6, np.float32))[3] for _ in range(8))
    finally:
        short.close()
        bare.close()


def test_held_flag_marks_exactly_the_steps_whose_measurement_was_not_ok() -> None:
    sc = load_scenario("test1")
    sc = sc.replace(sensor=dataclasses.replace(sc.sensor, drop_probability=0.4))
    env = UR3ServoEnv(sc, random_start=False)
    try:
        assert env.observation_space["held"] == gym.spaces.MultiBinary(1)
        obs, info = env.reset(seed=5)
        seen = set()
        prev = obs
        for _ in range(40):
            obs, _, term, trunc, info = env.step(np.full(6, 0.05, np.float32))
            assert obs in env.observation_space
            held = bool(obs["held"][0])
            assert held == (info["detection_status"] != "ok")
            if held:  # the features and depths are the previous step's, unchanged
                np.testing.assert_array_equal(obs["features"], prev["features"])
                np.testing.assert_array_equal(obs["depths"], prev["depths"])
            else:  # a fresh measurement: close to the exact projection
                f_true = info["features_true"]
                assert np.abs(obs["features"] - f_true).max() < 5.0
            seen.add(held)
            prev = obs
            if term or trunc:
                break
        assert seen == {True, False}  # both cases happened
    finally:
        env.close()

"""The environment's flat observation, and the code of docs/gym.md runs as printed."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import FlattenObservation

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.gym.env import UR3ServoEnv
from ibvs_sim.gym.registration import ENV_ID, register_envs

register_envs()
ROOT = Path(__file__).resolve().parents[1]


def test_the_flat_env_passes_check_env_without_warnings() -> None:
    env = gym.make(ENV_ID, flat_obs=True)
    try:
        space = env.observation_space
        assert isinstance(space, spaces.Box) and space.shape == (21,)
        assert space.dtype == np.float32
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
        assert [str(w.message) for w in caught] == []
    finally:
        env.close()


def test_flat_obs_is_what_flatten_observation_makes_of_the_dict() -> None:
    """The same episode (seed, actions) seen flat and through gymnasium's wrapper."""
    flat = gym.make(ENV_ID, flat_obs=True)
    plain = gym.make(ENV_ID)
    wrapped = FlattenObservation(gym.make(ENV_ID))
    rng = np.random.default_rng(0)
    try:
        a, _ = flat.reset(seed=4)
        b, _ = wrapped.reset(seed=4)
        d, _ = plain.reset(seed=4)
        for _ in range(6):
            assert np.array_equal(a, b)
            assert wrapped.observation_space == flat.observation_space
            for key, sl in flat.unwrapped.flat_slices.items():
                np.testing.assert_array_equal(a[sl], np.asarray(d[key], np.float32).ravel())
            act = rng.uniform(-1, 1, 6).astype(np.float32)
            a, *_ = flat.step(act)
            b, *_ = wrapped.step(act)
            d, *_ = plain.step(act)
    finally:
        for e in (flat, plain, wrapped):
            e.close()
    sl = flat.unwrapped.flat_slices
    assert list(sl) == ["depths", "desired", "features", "held"]
    assert [(s.start, s.stop) for s in sl.values()] == [(0, 4), (4, 12), (12, 20), (20, 21)]


def test_flat_obs_refuses_the_image() -> None:
    with pytest.raises(ConfigError, match=r"flat_obs=True .* \(image_obs=True\)"):
        UR3ServoEnv("test1", flat_obs=True, image_obs=True)


def test_the_defaults_are_as_documented() -> None:
    page = (ROOT / "docs" / "gym.md").read_text()
    env = gym.make(ENV_ID)
    try:
        base = env.unwrapped
        assert base.loop.oracle and base.random_start and base.success_px == 1.0
        assert base.lost_steps == 3 and env.spec.max_episode_steps == 300
    finally:
        env.close()
    for phrase in ("`oracle=True`", "`random_start=True`", "below 1 px", "300 steps"):
        assert phrase in page, phrase


@pytest.mark.parametrize(
    "block", re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "gym.md").read_text(), re.S)
)
def test_the_pages_code_runs(block: str, capsys: pytest.CaptureFixture[str]) -> None:
    exec(compile(block, "docs/gym.md", "exec"), {})
    out = capsys.readouterr().out
    if "controller_action" in block:
        assert out.split()[0] == "True"  # FAMPC succeeds on test1 from its own start

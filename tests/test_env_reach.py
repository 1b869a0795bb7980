"""The gym environment's starts go through the loop's reach check."""

from __future__ import annotations

import numpy as np
import pytest

import ibvs_sim.gym.env as env_module
from ibvs_sim.core.errors import ConfigError, OutOfReachError
from ibvs_sim.experiment.reachability import plan_start
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.gym.env import REACH_DRAWS, ArmServoEnv


def test_a_given_start_out_of_reach_is_refused_in_one_line_naming_the_arm() -> None:
    """rot_p180's start on the Panda: the goal needs joint 7 past its range (the reach
    check's own refusal, as for the scenario file)."""
    env = ArmServoEnv("test1", robot="panda")
    px = load_scenario("rot_p180").initial_px
    with pytest.raises(ConfigError) as err:
        env.reset(options={"initial_px": px})
    msg = str(err.value)
    assert "\n" not in msg and "Panda" in msg and msg.startswith("reset options['initial_px']")
    # unchecked, the same start is taken (the least-squares posture)
    env = ArmServoEnv("test1", robot="panda", reach_check=False)
    _, info = env.reset(options={"initial_px": px})
    assert np.array_equal(info["initial_px"], px)


def test_on_the_ur3_the_check_keeps_the_least_squares_start() -> None:
    """The reach check only refuses on a six-joint arm: checked and unchecked random starts
    are the same draws and the same joint angles."""
    checked = ArmServoEnv("test1", reach_check=True)
    plain = ArmServoEnv("test1", reach_check=False)
    for seed in range(3):
        _, a = checked.reset(seed=seed)
        _, b = plain.reset(seed=seed)
        assert np.array_equal(a["initial_px"], b["initial_px"])
        assert np.array_equal(checked.loop.plant.q, plain.loop.plant.q)


def test_a_random_start_out_of_reach_is_drawn_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first two draws refused by the check: the episode starts from the third, the one
    the check passed; every draw refused: one line saying so."""
    calls: list[np.ndarray] = []

    def refuse_twice(sc):
        calls.append(np.array(sc.initial_px))
        if len(calls) <= 2:
            raise OutOfReachError(f"{sc.name} is out of the UR3's reach (test)")
        return plan_start(sc)

    monkeypatch.setattr(env_module, "plan_start", refuse_twice)
    env = ArmServoEnv("test1")
    _, info = env.reset(seed=4)
    assert len(calls) == 3
    assert np.array_equal(info["initial_px"], calls[2])
    assert not np.array_equal(calls[0], calls[1])

    def refuse(sc):
        raise OutOfReachError(f"{sc.name} is out of the UR3's reach (test)")

    monkeypatch.setattr(env_module, "plan_start", refuse)
    with pytest.raises(ConfigError, match=f"within the arm's reach in {REACH_DRAWS} draws"):
        env.reset(seed=5)

"""Soak: many environment episodes in one process leak neither memory nor GL contexts."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from ibvs_sim.sim.render import RgbdRenderer


@pytest.mark.slow
def test_300_episodes_grow_rss_by_less_than_50_mb_and_close_every_context() -> None:
    path = Path(__file__).resolve().parents[1] / "tools" / "soak_env.py"
    spec = importlib.util.spec_from_file_location("soak_env", path)
    soak_env = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak_env)
    before = RgbdRenderer.live_contexts
    res = soak_env.soak(episodes=300, steps=3, warmup=10)
    for phase in ("reuse", "recreate"):
        assert res[phase]["rss_growth_mb"] < 50.0, res
        assert res[phase]["fd_growth"] <= 0, res
    assert res["reuse"]["gl_contexts_while_open"] >= before + 1
    assert res["recreate"]["gl_contexts_left"] == before

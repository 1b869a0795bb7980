"""Fuzzing the scenario loader: whatever the input, only ScenarioError escapes."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import Scenario, _parse, load_scenario, loads_scenario

BASE = {
    "name": "fuzz",
    "duration_s": 2.0,
    "features": {
        "initial_px": [[210, 370], [194, 292], [141, 313], [152, 387]],
        "desired_px": [[380, 300], [380, 180], [260, 180], [260, 300]],
    },
    "target": {"side_m": 0.065},
    "sensor": {"source": "oracle", "latency_steps": 1},
    "controller": {"Np": 10, "Nc": 1, "Ts": 0.04},
    "ik": {"manipulability_weight": 20.0},
}

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
paths = st.sampled_from(
    [
        ("name",),
        ("duration_s",),
        ("seed",),
        ("features",),
        ("features", "initial_px"),
        ("features", "desired_px"),
        ("target", "side_m"),
        ("target", "position_m"),
        ("sensor", "source"),
        ("sensor", "latency_steps"),
        ("sensor", "pixel_noise_px"),
        ("controller", "Np"),
        ("controller", "Nc"),
        ("controller", "Ts"),
        ("controller", "u_min_px"),
        ("controller", "fuzzy_s_centers"),
        ("ik", "damping_max"),
        ("robot", "q_seed"),
        ("new_key",),
        ("controller", "new_key"),
    ]
)


def _copy(d):
    return {k: _copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def _set(d: dict, path: tuple[str, ...], value: object) -> None:
    for p in path[:-1]:
        nxt = d.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            d[p] = nxt
        d = nxt
    d[path[-1]] = value


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(paths, values), min_size=1, max_size=3))
def test_structured_mutations_give_a_scenario_or_a_scenario_error(edits) -> None:
    raw = _copy(BASE)
    for path, value in edits:
        _set(raw, path, value)
    try:
        sc = _parse(raw, "fuzz.toml", "fuzz")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.toml") or "fuzz.toml" in str(exc)
        return
    assert isinstance(sc, Scenario)
    assert math.isfinite(sc.duration_s) and sc.duration_s > 0
    assert 1 <= sc.controller.Nc <= sc.controller.Np


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_gives_only_scenario_errors(text: str) -> None:
    try:
        sc = loads_scenario(text, where="t.toml")
    except ScenarioError as exc:
        assert "t.toml" in str(exc)
    else:
        assert isinstance(sc, Scenario)


def test_the_base_document_is_valid() -> None:
    assert _parse(_copy(BASE), "fuzz.toml", "fuzz").name == "fuzz"
    assert load_scenario("test1").name == "test1"

"""Fuzzing the scenario loader: whatever the input, only ScenarioError escapes; and every
mutant of a shipped scenario file or sweep spec runs or is refused in one line.

``IBVS_SIM_FUZZ_EXAMPLES=500 python -m pytest tests/test_scenario_fuzz.py`` runs more
mutants than the default."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import re
import tempfile
import tomllib
import warnings
from pathlib import Path
from unittest import mock

import pyarrow as pa
import pytest
from hypothesis import HealthCheck, currently_in_test_context, event, given, settings
from hypothesis import strategies as st

from ibvs_sim.cli import main
from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import (
    Scenario,
    _parse,
    builtin_scenarios,
    load_scenario,
    loads_scenario,
    suite_scenarios,
)
from ibvs_sim.sweep.spec import builtin_sweeps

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


# mutations of the shipped files, through the command line ------------------------------
#
# Each mutant is what a user's edit of a shipped file might produce: a value replaced by
# -1, 0, 1, 1e308, nan, inf, a string, a list, a table; one number of an array replaced; a
# key deleted, duplicated or unknown; a section renamed; the file cut short. Every mutant
# must either run a very short oracle episode or be refused with one line and status 2.

#: Half the draws take a scenario with every section, half a suite task.
SCENARIO_FILES = st.one_of(
    st.sampled_from(list(builtin_scenarios().values())),
    st.sampled_from(list(suite_scenarios().values())),
)
SWEEP_FILES = list(builtin_sweeps().values())
#: Replacement values, as TOML text.
REPLACEMENTS = [
    "-1", "0", "1", "1e308", "-1e308", "nan", "inf", "-inf", "1.5",
    '"x"', '""', "true", "[]", "[1, 2]", "[[1, 2], [3]]", '["a"]', "{}",
]  # fmt: skip
SECTION_NAMES = ["controllerx", "sensor", "target", "target.motion", "grid", "ik", "stall"]
_ASSIGN = re.compile(r"^\s*([A-Za-z0-9_.]+)\s*=")
_SECTION = re.compile(r"^\s*\[([^\]]+)\]")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")

mutation = st.one_of(
    st.tuples(st.just("replace"), st.integers(0, 10**6), st.sampled_from(REPLACEMENTS)),
    st.tuples(
        st.just("element"),
        st.integers(0, 10**6),
        st.integers(0, 30),
        st.sampled_from(REPLACEMENTS[:9]),
    ),
    st.tuples(st.just("delete"), st.integers(0, 10**6)),
    st.tuples(st.just("duplicate"), st.integers(0, 10**6)),
    st.tuples(st.just("unknown"), st.integers(0, 10**6)),
    st.tuples(st.just("rename"), st.integers(0, 10**6), st.sampled_from(SECTION_NAMES)),
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
)


def mutate(text: str, edit: tuple) -> str:
    """``text`` with one edit applied (see the section comment)."""
    lines = text.splitlines()
    assigns = [i for i, ln in enumerate(lines) if _ASSIGN.match(ln)]
    sections = [i for i, ln in enumerate(lines) if _SECTION.match(ln)]
    kind = edit[0]
    if kind == "truncate":
        return text[: int(edit[1] * len(text))]
    if kind == "unknown":
        lines.insert(edit[1] % (len(lines) + 1), "bogus_key = 1")
    elif kind == "rename" and sections:
        i = sections[edit[1] % len(sections)]
        lines[i] = f"[{edit[2]}]"
    elif kind in ("replace", "element", "delete", "duplicate") and assigns:
        i = assigns[edit[1] % len(assigns)]
        key = _ASSIGN.match(lines[i]).group(1)
        value = lines[i].split("=", 1)[1].split("#", 1)[0].strip()
        if kind == "replace":
            lines[i] = f"{key} = {edit[2]}"
        elif kind == "element":
            nums = list(_NUMBER.finditer(value))
            if nums:
                m = nums[edit[2] % len(nums)]
                value = value[: m.start()] + edit[3] + value[m.end() :]
            lines[i] = f"{key} = {value}"
        elif kind == "delete":
            del lines[i]
        else:
            lines.insert(i, lines[i])
    return "\n".join(lines) + "\n"


def _cli(argv: list[str]) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of the command line, Python warnings included (the
    console would print them on stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always")
        rc = main(argv)
    shown = "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)
    return rc, out.getvalue(), err.getvalue() + shown


def _assert_ran_or_refused(rc: int, out: str, err: str, path: Path) -> None:
    if currently_in_test_context():  # --hypothesis-show-statistics counts them
        event("ran" if rc == 0 else "refused")
    lines = err.strip().splitlines()
    if rc == 0:
        json.loads(out)  # one JSON object
        assert all(ln.startswith("ibvs-sim: warning: ") for ln in lines), err
    else:
        assert rc == 2, (rc, err)
        assert len(lines) == 1 and lines[0].startswith("ibvs-sim: error: "), err
        assert str(path) in lines[0] or path.name in lines[0], lines[0]


def test_the_mutator_makes_the_documented_edits() -> None:
    text = '# c\nname = "t"\n[controller]  # x\nv_max = 0.3  # m/s\nq = [1, 2.5]\n'
    assert (
        mutate(text, ("replace", 1, "nan"))
        == '# c\nname = "t"\n[controller]  # x\nv_max = nan\nq = [1, 2.5]\n'
    )
    assert "q = [1, inf]" in mutate(text, ("element", 2, 1, "inf"))
    assert "v_max" not in mutate(text, ("delete", 1))
    assert mutate(text, ("duplicate", 1)).count("v_max = 0.3") == 2
    assert "bogus_key = 1" in mutate(text, ("unknown", 0))
    assert "[sensor]" in mutate(text, ("rename", 0, "sensor"))
    assert mutate(text, ("truncate", 0.5)) == text[: len(text) // 2]  # fmt: skip


@settings(
    max_examples=int(os.environ.get("IBVS_SIM_FUZZ_EXAMPLES", "100")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(SCENARIO_FILES, st.lists(mutation, min_size=1, max_size=2))
def test_a_mutated_scenario_file_runs_or_is_refused_in_one_line(source: Path, edits) -> None:
    text = source.read_text()
    for edit in edits:
        text = mutate(text, edit)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutant.toml"
        path.write_text(text)
        rc, out, err = _cli(["run", str(path), "--oracle", "--duration", "0.08", "--json"])
    _assert_ran_or_refused(rc, out, err, path)


def _short_sweep(spec, out, **kwargs):
    """Stands in for the Dask run: plans every episode and runs the first one here, for
    0.08 s with oracle features."""
    from ibvs_sim.sweep.run import SweepResult, plan_episodes, row_schema, run_episode

    episodes = plan_episodes(spec)
    assert len(episodes) == spec.n_episodes
    row = run_episode(dataclasses.replace(episodes[0], duration_s=0.08, oracle=True))
    assert row["error"] is None or "\n" not in row["error"]
    table = pa.Table.from_pylist([row], schema=row_schema(spec))
    return SweepResult(table=table, path=Path(out) / "results.parquet", ran=1, skipped=0,
                       failures={})  # fmt: skip


@settings(
    max_examples=int(os.environ.get("IBVS_SIM_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(st.sampled_from(SWEEP_FILES), st.lists(mutation, min_size=1, max_size=2))
def test_a_mutated_sweep_spec_runs_or_is_refused_in_one_line(source: Path, edits) -> None:
    text = source.read_text()
    for edit in edits:
        text = mutate(text, edit)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutant.toml"
        path.write_text(text)
        argv = ["sweep", str(path), "--out", str(Path(tmp) / "out"), "--no-plots", "--json"]
        with mock.patch("ibvs_sim.sweep.run.run_sweep", _short_sweep):
            rc, out, err = _cli(argv)
    _assert_ran_or_refused(rc, out, err, path)


def _assignments(path: Path) -> list[tuple[Path, int, str]]:
    lines = path.read_text().splitlines()
    return [
        (path, i, _ASSIGN.match(ln).group(1)) for i, ln in enumerate(lines) if _ASSIGN.match(ln)
    ]


#: Every key of test1 (every section but the target's motion), of moving (the motion) and
#: of both sweep specs, each set to a huge and to a negative value.
EVERY_KEY = [
    *_assignments(builtin_scenarios()["test1"]),
    *[a for a in _assignments(builtin_scenarios()["moving"]) if a[2] not in
      {k for _, _, k in _assignments(builtin_scenarios()["test1"])}],
    *[a for p in SWEEP_FILES for a in _assignments(p)],
]  # fmt: skip


@pytest.mark.parametrize("value", ["1e308", "-1"])
@pytest.mark.parametrize(
    ("source", "line", "key"), EVERY_KEY, ids=[f"{p.stem}.{k}" for p, _, k in EVERY_KEY]
)
def test_every_key_set_to_an_extreme_runs_or_is_refused_in_one_line(
    source: Path, line: int, key: str, value: str, tmp_path: Path
) -> None:
    path = tmp_path / "mutant.toml"
    path.write_text(mutate(source.read_text(), ("replace", _index(source, line), value)))
    if source in SWEEP_FILES:
        argv = ["sweep", str(path), "--out", str(tmp_path / "out"), "--no-plots", "--json"]
        with mock.patch("ibvs_sim.sweep.run.run_sweep", _short_sweep):
            rc, out, err = _cli(argv)
    else:
        rc, out, err = _cli(["run", str(path), "--oracle", "--duration", "0.08", "--json"])
    _assert_ran_or_refused(rc, out, err, path)


def _index(path: Path, line: int) -> int:
    """The position of a line among the file's assignments (what ``mutate`` counts)."""
    return [i for _, i, _ in _assignments(path)].index(line)


# valid values of every documented key, on every arm ------------------------------------
#
# The mutants above are mostly malformed. Here every key of every ``[table]`` gets a value
# of its own type near its default (scaled numbers, flipped switches, the allowed names
# of a string), one to three keys at a time on a random arm: a user's plausible setting.
# Each must run a short oracle episode with finite results or be refused in one line.


def _valid_choices() -> dict[str, tuple]:
    """The allowed values of the string (and mixed) keys, from the code's own lists."""
    import qpsolvers

    from ibvs_sim.control import config as ctl
    from ibvs_sim.experiment.scenario import FEATURE_SOURCES
    from ibvs_sim.experiment.target_motion import MOTION_KINDS
    from ibvs_sim.sensor.camera_config import DEPTH_MODELS, PROFILE_NAMES
    from ibvs_sim.sim.robots import ROBOTS
    from ibvs_sim.vision.backends import BACKENDS

    return {
        "controller.qp_solver": ctl.QP_SOLVERS,
        "controller.ibvs_matrix": ctl.IBVS_MATRICES,
        "controller.feedforward": ctl.FEEDFORWARD_SWITCH,
        "controller.feedforward_model": ctl.FEEDFORWARD_MODELS,
        "robot.model": tuple(ROBOTS),
        "sensor.source": FEATURE_SOURCES,
        "sensor.detector": tuple(BACKENDS),
        "target.motion.kind": MOTION_KINDS,
        "camera.profile": PROFILE_NAMES,
        "camera.depth.model": DEPTH_MODELS,
        "camera.frame_rate_hz": (15.0, 30.0, 60.0),
        "ik.solver": tuple(sorted(qpsolvers.available_solvers)),
    }


def _documented_keys() -> list[tuple[str, object]]:
    """(dotted key, default) of every scalar or array key of every scenario table."""
    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.experiment.scenario import RobotConfig, SensorConfig, TargetConfig
    from ibvs_sim.experiment.stall import StallConfig
    from ibvs_sim.experiment.target_motion import TargetMotionConfig
    from ibvs_sim.sensor.camera_config import CalibrationConfig, CameraConfig, DepthConfig
    from ibvs_sim.sim.ik import IkConfig

    tables = {
        "target": TargetConfig, "target.motion": TargetMotionConfig, "sensor": SensorConfig,
        "robot": RobotConfig, "controller": ControllerConfig, "ik": IkConfig,
        "stall": StallConfig, "camera": CameraConfig, "camera.depth": DepthConfig,
        "calibration": CalibrationConfig,
    }  # fmt: skip
    keys = []
    for section, cls in tables.items():
        default = cls()
        for f in dataclasses.fields(cls):
            value = getattr(default, f.name)
            if not dataclasses.is_dataclass(value) and f"{section}.{f.name}" != "robot.q_seed":
                keys.append((f"{section}.{f.name}", value))
    return keys


VALID_CHOICES = _valid_choices()
DOCUMENTED_KEYS = _documented_keys()
SCALES = (0.0, 0.25, 0.5, 0.9, 1.1, 2.0, 4.0)


@st.composite
def _valid_edit(draw) -> tuple[str, object] | None:
    key, default = draw(st.sampled_from(DOCUMENTED_KEYS))
    if key in VALID_CHOICES:
        return key, draw(st.sampled_from(VALID_CHOICES[key]))
    if isinstance(default, bool):
        return key, not default
    if isinstance(default, int):
        return key, draw(st.integers(max(0, default - 2), 2 * default + 2))
    if isinstance(default, float):
        if default == 0.0:
            return key, draw(st.sampled_from([0.001, 0.01, 0.1, 0.5]))
        return key, default * draw(st.sampled_from(SCALES))
    if isinstance(default, tuple) and default and all(type(x) is float for x in default):
        return key, [x * draw(st.sampled_from(SCALES[2:])) for x in default]
    return None  # a key without a plain value of its own (e.g. a distortion left unset)


def _toml_value(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x)
    return "[" + ", ".join(_toml_value(e) for e in x) + "]"  # type: ignore[union-attr]


def _toml_text(raw: dict, prefix: str = "") -> str:
    plain = [f"{k} = {_toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    text = "\n".join(plain) + "\n"
    for k, v in raw.items():
        if isinstance(v, dict):
            text += f"\n[{prefix}{k}]\n" + _toml_text(v, f"{prefix}{k}.")
    return text


@settings(
    max_examples=int(os.environ.get("IBVS_SIM_FUZZ_EXAMPLES", "30")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    st.sampled_from(list(VALID_CHOICES["robot.model"])),
    st.lists(_valid_edit(), min_size=1, max_size=3),
)
def test_valid_values_of_every_key_run_on_every_arm_or_are_refused_in_one_line(
    robot: str, edits: list
) -> None:
    raw = tomllib.loads(builtin_scenarios()["test2"].read_text())
    raw["robot"] = {"model": robot}  # the arm's own default set-up (no seed of the UR3's)
    for edit in edits:
        if edit is not None:
            _set(raw, tuple(edit[0].split(".")), edit[1])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "valid.toml"
        path.write_text(_toml_text(raw))
        rc, out, err = _cli(["run", str(path), "--oracle", "--duration", "0.4", "--json"])
    if rc == 2 and err.startswith(f"ibvs-sim: error: {raw['name']} is out of"):
        assert err.count("\n") == 1, err  # a task out of the arm's reach goes by its name
        return
    _assert_ran_or_refused(rc, out, err, path)
    if rc == 0:
        assert math.isfinite(json.loads(out)["final_error_px"])


def test_the_valid_value_fuzz_covers_every_key() -> None:
    """Every documented key has a way to get a valid value (a new key needs one here)."""
    keys = {k for k, _ in DOCUMENTED_KEYS}
    plain = {
        k for k, d in DOCUMENTED_KEYS
        if isinstance(d, (bool, int, float)) or (isinstance(d, tuple) and d)
    }  # fmt: skip
    assert keys - plain - set(VALID_CHOICES) <= {"calibration.distortion"}

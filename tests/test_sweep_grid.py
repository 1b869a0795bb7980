"""Sweep grids over scenario fields: expansion, validation, rows carrying their values."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from ibvs_sim.cli import main
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.sweep.run import plan_episodes, row_schema, run_sweep
from ibvs_sim.sweep.spec import load_sweep_spec, loads_sweep_spec
from ibvs_sim.sweep.summary import figure_axes, format_summary, save_grid_figures, summarize
from ibvs_sim.sweep.table import SCHEMA, grid_columns

BASE = """
name = "g"
scenarios = ["test1", "test2"]
controllers = ["fampc", "mpc-h"]
poses = 2
seeds = [0, 1, 2]
features = "oracle"
"""


def _spec(grid: str) -> Any:
    return loads_sweep_spec(BASE + "[grid]\n" + grid)


def test_grid_expands_to_the_crossed_cells_with_their_values() -> None:
    spec = _spec(
        '"controller.alpha_high" = [50, 100, 200]\n'
        '"sensor.pixel_noise_px" = [0.0, 0.5]\n'
        '"controller.Np" = [5, 20]\n'
    )
    want = list(itertools.product([50, 100, 200], [0.0, 0.5], [5, 20]))
    got = [(c["controller.alpha_high"], c["sensor.pixel_noise_px"], c["controller.Np"])
           for c in spec.cells]  # fmt: skip
    assert got == want
    assert spec.n_episodes == 2 * 12 * 2 * 3 * 2
    eps = plan_episodes(spec)
    assert len(eps) == spec.n_episodes and len({e.episode_id for e in eps}) == len(eps)
    for e in eps:
        p = dict(e.params)
        assert e.scenario.controller.alpha_high == p["controller.alpha_high"]
        assert e.scenario.sensor.pixel_noise_px == p["sensor.pixel_noise_px"]
        assert e.scenario.controller.Np == p["controller.Np"]
        # the rest of the scenario is the file's
        assert e.scenario.controller.alpha_low == 10.0 and e.scenario.name in ("test1", "test2")
    # every cell meets the same noise seeds (common random numbers)
    seeds = {}
    for e in eps:
        seeds.setdefault(dict(e.params)["controller.Np"], set()).add(e.noise_seed)
    assert seeds[5] == seeds[20] and len(seeds[5]) == 2 * 2 * 3


def test_a_zipped_key_moves_its_fields_together() -> None:
    spec = _spec('"controller.alpha_high, controller.alpha_max" = [[100, 100], [400, 400]]\n')
    assert [(c["controller.alpha_high"], c["controller.alpha_max"]) for c in spec.cells] == [
        (100, 100),
        (400, 400),
    ]
    v = spec.variant(1, 1)
    assert v.controller.alpha_high == 400.0 and v.controller.alpha_max == 400.0
    names = row_schema(spec).names
    assert names[: len(SCHEMA)] == SCHEMA.names
    assert names[len(SCHEMA) :] == ["controller.alpha_high", "controller.alpha_max"]


@pytest.mark.parametrize(
    ("grid", "words"),
    [
        ('"controller.nope" = [1]', ["grid cell", "unknown key 'controller.nope'", "alpha_high"]),
        ('"nope.x" = [1]', ["unknown key 'nope'"]),
        ('"controller.Np" = [10.5]', ["controller.Np", "integer"]),
        ('"controller.Np" = [0]', ["Np", "1 to 200"]),
        ('"sensor.pixel_noise_px" = ["a"]', ["sensor.pixel_noise_px", "number"]),
        ('"sensor.pixel_noise_px" = [-1.0]', ["sensor.pixel_noise_px", ">= 0"]),
        ('"controller.alpha_high" = [400]', ["alpha_high", "alpha_max"]),
        ('"controller.alpha_high" = []', ["non-empty list"]),
        ('"controller.alpha_high" = 50', ["non-empty list"]),
        ('"controller.alpha_high" = [50, 50]', ["listed twice"]),
        ('"seed" = [1, 2]', ["'seed'", "cannot be varied"]),
        ('"name" = ["x"]', ["'name'", "cannot be varied"]),
        ('"duration_s.x" = [1]', ["'duration_s' is not a table"]),
        ('"controller..Np" = [1]', ["not a dotted field path"]),
        ('"a.b, c.d" = [[1]]', ["expected a list of 2 values"]),
        ('"controller.Np" = [5]\n"controller.Np, controller.Nc" = [[5, 1]]', ["two axes"]),
    ],
)
def test_a_bad_grid_is_one_clear_error(grid: str, words: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        _spec(grid)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("<string>")
    for w in words:
        assert w in msg, (w, msg)


def test_grid_error_on_the_command_line_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import ibvs_sim.sweep.run

    def forbidden(*a: object, **k: object) -> None:
        raise AssertionError("work started")

    monkeypatch.setattr(ibvs_sim.sweep.run, "run_sweep", forbidden)
    spec = tmp_path / "bad.toml"
    spec.write_text(BASE + '[grid]\n"controller.Np" = [3.5]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: ") and "controller.Np" in err[0]


def test_a_grid_sweep_runs_and_its_rows_carry_the_values(tmp_path: Path) -> None:
    spec_file = tmp_path / "np.toml"
    spec_file.write_text(
        'scenarios = ["test1"]\ncontrollers = ["fampc"]\nposes = 1\nseeds = [0]\n'
        'duration_s = 0.4\nfeatures = "oracle"\n[grid]\n"controller.Np" = [3, 12]\n'
        '"sensor.pixel_noise_px" = [0.0, 1.0]\n'
    )
    spec = load_sweep_spec(spec_file)
    res = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert res.failures == {}
    t = res.table
    assert grid_columns(t) == ["controller.Np", "sensor.pixel_noise_px"]
    assert t.schema.field("controller.Np").type == pa.int64()
    rows = t.to_pylist()
    assert [(r["controller.Np"], r["sensor.pixel_noise_px"]) for r in rows] == [
        (3, 0.0),
        (3, 1.0),
        (12, 0.0),
        (12, 1.0),
    ]
    assert all(r["error"] is None for r in rows)
    # the scenario really changed: the horizon and the noise reach the loop ...
    for ep in plan_episodes(spec):
        tr = run_scenario(ep.scenario, "fampc", oracle=True, seed=ep.noise_seed, duration_s=0.12)
        assert tr.predicted.shape[1] == dict(ep.params)["controller.Np"]
    # ... and the rows differ by cell (a 1 px noise vs none; a 3- vs 12-step horizon)
    itae = {(r["controller.Np"], r["sensor.pixel_noise_px"]): r["itae"] for r in rows}
    assert len(set(itae.values())) == 4
    # the summary groups by the values
    s = summarize(t)
    assert list(s) == [
        "fampc Np=3 pixel_noise_px=0.0",
        "fampc Np=3 pixel_noise_px=1.0",
        "fampc Np=12 pixel_noise_px=0.0",
        "fampc Np=12 pixel_noise_px=1.0",
    ]
    e = s["fampc Np=12 pixel_noise_px=1.0"]
    assert e["params"] == {"controller.Np": 12, "sensor.pixel_noise_px": 1.0}
    assert e["episodes"] == 1 and e["itae"]["median"] == itae[(12, 1.0)]
    assert "fampc Np=3 pixel_noise_px=1.0" in format_summary(s)
    figs = save_grid_figures(t, tmp_path / "figs")
    assert [f.name for f in figs] == ["grid_settle_s.png", "grid_rt_s.png", "grid_mse.png"]
    assert all(f.stat().st_size > 1000 for f in figs)
    # a rerun finds every row finished
    again = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert again.ran == 0 and again.skipped == 4


def test_zipped_columns_are_one_figure_axis() -> None:
    rows = [
        {"a": x, "b": 2 * x, "c": y}
        for x, y in itertools.product([1, 2, 3], [0.0, 0.5])  # b moves with a
    ]
    assert figure_axes(rows, ["a", "b", "c"]) == {"a": ["b"], "c": []}


def test_sweep_json_summary_carries_the_params(tmp_path: Path, capsys: Any) -> None:
    spec_file = tmp_path / "a.toml"
    spec_file.write_text(
        'scenarios = ["test2"]\ncontrollers = ["mpc-h"]\nposes = 1\nseeds = [0]\n'
        'duration_s = 0.2\nfeatures = "oracle"\n[grid]\n"controller.alpha_high" = [50, 150]\n'
    )
    assert main(["sweep", str(spec_file), "--workers", "1", "--out", str(tmp_path / "o"),
                 "--json", "--no-plots"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["rows"] == 2
    assert [v["params"] for v in out["summary"].values()] == [
        {"controller.alpha_high": 50},
        {"controller.alpha_high": 150},
    ]


def test_the_shipped_study_loads_with_every_cell_valid() -> None:
    spec = load_sweep_spec("alpha_noise")
    assert len(spec.cells) == 16 and spec.n_episodes == 16 * 3 * 3 * 3
    assert spec.features == "oracle"
    for g, cell in enumerate(spec.cells):
        c = spec.variant(0, g).controller
        assert c.alpha_high == c.alpha_max == cell["controller.alpha_high"]
        assert spec.variant(0, g).sensor.pixel_noise_px == cell["sensor.pixel_noise_px"]


def test_paired_cells_match_episodes_across_controllers() -> None:
    from scipy import stats as sps

    from ibvs_sim.sweep.paired import paired_cells
    from ibvs_sim.sweep.table import spec_schema

    schema = spec_schema([pa.field("controller.alpha_high", pa.int64())])
    rows = []
    settle = {  # (alpha, pose, seed) -> (fampc, mpc-h)
        (50, 0, 0): (2.0, 2.1),
        (50, 1, 0): (3.0, 3.0),
        (50, 2, 0): (2.5, 2.7),
        (400, 0, 0): (2.0, 5.0),
        (400, 1, 0): (3.0, None),  # mpc-h did not settle
        (400, 2, 0): (2.5, 6.5),
        (400, 3, 0): (2.2, 5.9),
    }
    # rows in a shuffled order: the pairing must follow the keys, not the order
    for (a, pose, seed), vals in reversed(list(settle.items())):
        for c, v in zip(("fampc", "mpc-h"), vals, strict=True):
            r = {n: None for n in schema.names}
            r.update(controller=c, scenario="test1", pose_index=pose, seed=seed, settle_s=v)
            r["controller.alpha_high"] = a
            rows.append(r)
    res = paired_cells(pa.Table.from_pylist(rows, schema=schema), "fampc", "mpc-h", "settle_s")
    by = {c["params"]["controller.alpha_high"]: c for c in res}
    assert by[50]["n"] == 3 and by[50]["undefined_other"] == 0
    assert by[50]["mean_diff"] == pytest.approx(np.mean([0.1, 0.0, 0.2]))
    hi = by[400]
    assert hi["n"] == 3 and hi["undefined_other"] == 1 and hi["unmatched"] == 0
    assert hi["p_ttest"] == pytest.approx(sps.ttest_rel([5.0, 6.5, 5.9], [2.0, 2.5, 2.2]).pvalue)

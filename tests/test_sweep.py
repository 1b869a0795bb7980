"""Sweeps on Dask: rows equal to one-by-one runs, resumable, robust to a killed worker."""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import signal
import sys
import time
import tomllib
import zlib
from pathlib import Path

import cloudpickle
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ibvs_sim.cli import main
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.experiment.perturb import PoseNoise, perturbed_scenario
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario
from ibvs_sim.experiment.summary import RUN_KEYS, run_summary
from ibvs_sim.sweep.run import Episode, plan_episodes, run_episode, run_sweep, sweep_client
from ibvs_sim.sweep.spec import builtin_sweeps, load_sweep_spec, loads_sweep_spec
from ibvs_sim.sweep.summary import FIGURES, format_summary, summarize
from ibvs_sim.sweep.table import SCHEMA, TABLE_FILE, part_path, read_parts, write_part

# The slow task of the kill test is defined here; workers get it by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

MASTER_SEED = 3
DURATION = 2.0
CONTROLLERS = ("fampc", "mpc-l")
POSES = 4
SPEC = f"""
name = "t"
seed = {MASTER_SEED}
scenarios = ["test1"]
controllers = ["fampc", "mpc-l"]
poses = {POSES}
seeds = [5]
duration_s = {DURATION}
features = "oracle"
"""


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "t.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def reference() -> dict[tuple[str, int], dict]:
    """The 8 episodes run one by one in this process, seeds derived as documented."""
    sc = load_scenario("test1")
    key = zlib.crc32(b"test1")
    out = {}
    for pose in range(POSES):
        ss = np.random.SeedSequence(MASTER_SEED, spawn_key=(0, key, pose))
        start = perturbed_scenario(sc, np.random.default_rng(ss), PoseNoise())
        ns = np.random.SeedSequence(MASTER_SEED, spawn_key=(1, key, pose, 5))
        noise_seed = int(ns.generate_state(1)[0])
        for c in CONTROLLERS:
            tr = run_scenario(start, c, oracle=True, seed=noise_seed, duration_s=DURATION)
            row = run_summary(tr)
            row.update(initial_px=start.initial_px.reshape(-1).tolist(), noise_seed=noise_seed)
            out[(c, pose)] = row
    return out


@pytest.fixture(scope="module")
def client():
    with sweep_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def finished(spec_path: Path, client, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("sweep")
    return out, run_sweep(load_sweep_spec(spec_path), out, client=client)


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def _assert_rows_match(table: pa.Table, reference: dict) -> None:
    rows = table.to_pylist()
    assert len(rows) == 8
    assert len({r["episode_id"] for r in rows}) == 8
    assert {(r["controller"], r["pose_index"]) for r in rows} == set(reference)
    for r in rows:
        ref = reference[(r["controller"], r["pose_index"])]
        assert r["error"] is None
        assert r["initial_px"] == ref["initial_px"]
        assert r["noise_seed"] == ref["noise_seed"]
        for k in RUN_KEYS:
            if k != "wall_time_s":
                assert _same(r[k], ref[k]), (r["episode_id"], k, r[k], ref[k])


def test_a_two_worker_sweep_equals_the_episodes_run_one_by_one(finished, reference) -> None:
    out, res = finished
    assert (res.ran, res.skipped, res.failures) == (8, 0, {})
    assert res.path == out / TABLE_FILE
    on_disk = pq.read_table(res.path)
    assert on_disk.schema.equals(SCHEMA)
    _assert_rows_match(on_disk, reference)
    # initial poses are random but shared by the controllers
    rows = on_disk.to_pylist()
    starts = {r["pose_index"]: r["initial_px"] for r in rows if r["controller"] == "fampc"}
    assert all(r["initial_px"] == starts[r["pose_index"]] for r in rows)
    assert len({tuple(v) for v in starts.values()}) == POSES


def test_a_rerun_runs_only_the_missing_rows(finished, spec_path, client, reference, tmp_path):
    src, _ = finished
    out = tmp_path / "again"
    shutil.copytree(src, out)
    spec = load_sweep_spec(spec_path)
    gone = [e.episode_id for e in plan_episodes(spec)][2:5]
    for eid in gone:
        part_path(out, eid).unlink()
    res = run_sweep(spec, out, client=client)
    assert (res.ran, res.skipped) == (3, 5)
    _assert_rows_match(res.table, reference)


def test_a_finished_sweep_needs_no_cluster(finished, spec_path, monkeypatch, capsys) -> None:
    out, _ = finished

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started for a finished sweep")

    monkeypatch.setattr("ibvs_sim.sweep.run.sweep_client", no_cluster)
    assert main(["sweep", str(spec_path), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    info = json.loads(captured.out)
    assert (info["rows"], info["ran"], info["skipped"], info["failed"]) == (8, 0, 8, 0)
    assert captured.err.splitlines()[0] == (
        f"ibvs-sim: sweep t: 8 episodes, 8 finished already, 0 to run; rows into {out}/"
    )
    assert set(info["summary"]) == set(CONTROLLERS)
    assert sorted(Path(f).name for f in info["figures"]) == sorted(FIGURES)
    assert all(Path(f).stat().st_size > 1000 for f in info["figures"])


def test_a_sweep_says_what_it_starts_and_reports_progress_off_a_terminal(
    spec_path, client, monkeypatch, capsys, tmp_path
) -> None:
    """The first line: episodes, workers and the folder it creates; then, stderr being no
    terminal, a progress line per tenth of the episodes (here: each of the 8)."""
    from contextlib import contextmanager

    asked = []

    @contextmanager
    def given_client(n, scheduler):
        asked.append((n, scheduler))
        yield client

    monkeypatch.setattr("ibvs_sim.sweep.run.sweep_client", given_client)
    out = tmp_path / "new" / "folder"
    assert main(["sweep", str(spec_path), "--out", str(out), "--workers", "3", "--json"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert asked == [(3, None)]
    assert err[0] == (
        f"ibvs-sim: sweep t: 8 episodes on 3 workers (local Dask cluster); rows into {out}/ "
        "(created)"
    )
    progress = [ln for ln in err[1:] if ln.startswith("sweep t: ")]
    assert [ln.split()[2] for ln in progress] == [f"{k}/8" for k in range(1, 9)]
    assert progress[-1].startswith("sweep t: 8/8 episodes (100 %), ")
    assert "left" in progress[0] and "left" not in progress[-1]


def test_sweep_help_lists_every_builtin_spec(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    for name, path in builtin_sweeps().items():
        desc = tomllib.loads(path.read_text())["description"]
        assert f"  {name}  " in text and desc in " ".join(text.split()), name
    assert set(builtin_sweeps()) >= {"example", "alpha_noise"}


def _slow_episode(log: str, ep: Episode) -> dict:
    with open(log, "a") as f:
        f.write(f"{ep.episode_id} {os.getpid()} {time.time()}\n")
    time.sleep(1.5)
    return run_episode(ep)


def _log(path: Path) -> list[tuple[str, int, float]]:
    if not path.exists():
        return []
    return [
        (a, int(b), float(c))
        for a, b, c in (ln.split() for ln in path.read_text().split("\n") if ln)
    ]


def test_a_killed_worker_loses_no_row_and_duplicates_none(spec_path, reference, tmp_path) -> None:
    log = tmp_path / "starts.log"
    out = tmp_path / "out"
    killed: list[tuple[str, int]] = []
    done: set[str] = set()
    spec = load_sweep_spec(spec_path)
    with sweep_client(workers=2) as c:
        pids = set(c.run(os.getpid).values())
        assert len(pids) == 2

        def on_row(row: dict) -> None:
            done.add(row["episode_id"])
            deadline = time.time() + 10
            while not killed and time.time() < deadline:
                # an episode that started less than 0.5 s ago on a live worker: mid-task
                running = [
                    (e, p)
                    for e, p, t in _log(log)
                    if e not in done and p in pids and time.time() - t < 0.5
                ]
                if running:
                    os.kill(running[-1][1], signal.SIGKILL)
                    killed.append(running[-1])
                time.sleep(0.02)

        res = run_sweep(
            spec,
            out,
            client=c,
            on_row=on_row,
            episode_fn=functools.partial(_slow_episode, str(log)),
        )
        assert killed, "no running task was found to kill"
        assert killed[0][1] not in set(c.run(os.getpid).values())
    assert res.failures == {}
    _assert_rows_match(res.table, reference)
    assert len(list((out / "episodes").glob("*.parquet"))) == 8
    eid, pid = killed[0]
    runs_of_killed = [p for e, p, _ in _log(log) if e == eid]
    assert pid in runs_of_killed and len(set(runs_of_killed)) >= 2  # retried elsewhere


def test_the_example_spec_ships_and_is_not_a_scenario(capsys) -> None:
    assert "example" in builtin_sweeps()
    assert "example" not in builtin_scenarios()
    spec = load_sweep_spec("example")
    assert spec.controllers == ("fampc", "mpc-l") and spec.poses == 4
    assert spec.features == "oracle" and [s.name for s in spec.scenarios] == ["test1"]
    assert len(plan_episodes(spec)) == spec.n_episodes == 8
    assert main(["scenarios", "--json"]) == 0
    listed = {e["name"]: e["group"] for e in json.loads(capsys.readouterr().out)}
    assert listed["example"] == "sweep"  # listed as a sweep spec, not as a scenario
    assert main(["run", "example", "--oracle"]) == 2
    assert "unknown scenario 'example'" in capsys.readouterr().err


def test_episode_ids_are_unique_stable_and_follow_the_configuration() -> None:
    spec = loads_sweep_spec(SPEC)
    a, b = plan_episodes(spec), plan_episodes(loads_sweep_spec(SPEC))
    assert [e.episode_id for e in a] == [e.episode_id for e in b]
    assert len({e.episode_id for e in a}) == 8
    assert [e.controller for e in a[:2]] == list(CONTROLLERS)
    assert a[0].noise_seed == a[1].noise_seed != a[2].noise_seed
    longer = plan_episodes(loads_sweep_spec(SPEC.replace("duration_s = 2.0", "duration_s = 3.0")))
    assert not {e.episode_id for e in a} & {e.episode_id for e in longer}


def test_an_episode_without_a_valid_start_is_a_row_with_its_error(tmp_path) -> None:
    (ep,) = plan_episodes(
        loads_sweep_spec(
            SPEC.replace("poses = 4", "poses = 1").replace(
                'controllers = ["fampc", "mpc-l"]', 'controllers = ["ibvs"]'
            )
            + "[pose_noise]\nmargin_px = 400.0\nmax_tries = 2\n"
        )
    )
    row = run_episode(ep)
    assert "no reachable initial pose" in row["error"]
    assert row["converged"] is None and row["initial_px"] is None
    write_part(tmp_path, row)
    (back,) = read_parts(tmp_path, [ep.episode_id]).to_pylist()
    assert back == row
    s = summarize(read_parts(tmp_path, [ep.episode_id]))
    assert s["ibvs"]["errors"] == 1 and s["ibvs"]["success_rate"] == 0.0


def _row(controller: str, err0: float, converged: bool, rt: float | None, viol: float) -> dict:
    r = {n: None for n in SCHEMA.names}
    r.update(
        episode_id=f"{controller}-{err0}",
        controller=controller,
        initial_error_px=err0,
        converged=converged,
        rt_s=rt,
        itae=10.0 * err0,
        visibility_violation_px=viol,
    )
    return r


def test_summary_statistics_per_controller() -> None:
    rows = [
        _row("a", 10.0, True, 1.0, 0.0),
        _row("a", 20.0, False, None, 5.0),
        _row("a", 30.0, True, 3.0, 0.0),
        _row("a", 40.0, False, None, 2.0),
        _row("b", 10.0, True, 2.0, 0.0),
        _row("b", 40.0, True, 4.0, 0.0),
    ]
    s = summarize(pa.Table.from_pylist(rows, schema=SCHEMA), n_bins=3)
    a, b = s["a"], s["b"]
    assert a["success_rate"] == 0.5 and b["success_rate"] == 1.0
    assert a["rt_s"]["n"] == 2 and a["rt_s"]["median"] == 2.0
    assert a["itae"]["median"] == 250.0 and a["itae"]["p25"] == 175.0
    assert a["visibility_violations"] == 2 and a["max_visibility_violation_px"] == 5.0
    assert b["visibility_violations"] == 0
    # bins 10-20, 20-30, 30-40 (the maximum falls in the last one)
    assert [x["n"] for x in a["success_vs_initial_error"]] == [1, 1, 2]
    assert [x["success"] for x in a["success_vs_initial_error"]] == [1.0, 0.0, 0.5]
    assert [x["success"] for x in b["success_vs_initial_error"]] == [1.0, None, 1.0]
    text = format_summary(s)
    assert "50.0%" in text and "100.0%" in text


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (('"mpc-l"]', '"mpc-x"]'), ["controllers[1]", "'mpc-x'", "fampc, mpc-l, mpc-h, ibvs"]),
        (("poses = 4", "poses = 0"), ["poses", "0", ">= 1"]),
        (("poses = 4", "poses = 2.5"), ["poses", "integer"]),
        (("seeds = [5]", "seeds = [5, 5]"), ["seeds[1]", "twice"]),
        (("seeds = [5]", "seeds = [-1]"), ["seeds[0]", ">= 0"]),
        (('["test1"]', '["nope"]'), ["scenarios[0]", "'nope'", "test1"]),
        (('["test1"]', '["test1", "test1"]'), ["scenarios[1]", "names must differ"]),
        (('"oracle"', '"camera"'), ["features", "'camera'", "rendered, oracle"]),
        (("duration_s = 2.0", "duration_s = 0.01"), ["duration_s", "0.01", "period"]),
        (("name", "nmae"), ["unknown key 'nmae'", "allowed"]),
        (("poses = 4", ""), ["missing key 'poses'", "scenarios, controllers, poses"]),
        (
            ('"oracle"\n', '"oracle"\n[pose_noise]\nsigma = 1.0\n'),
            ["pose_noise.sigma", "sigma_t_m"],
        ),
        (
            ('"oracle"\n', '"oracle"\n[pose_noise]\nsigma_t_m = -1.0\n'),
            ["pose_noise.sigma_t_m", ">= 0"],
        ),
    ],
)
def test_a_bad_spec_names_the_file_key_value_and_what_is_allowed(
    tmp_path: Path, edit: tuple[str, str], words: list[str]
) -> None:
    bad = SPEC.replace(*edit, 1)
    assert bad != SPEC
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    with pytest.raises(ConfigError) as exc:
        load_sweep_spec(p)
    msg = str(exc.value)
    assert str(p) in msg
    for w in words:
        assert w in msg, msg


def test_a_missing_scenario_file_is_a_scenario_error_relative_to_the_spec(tmp_path) -> None:
    p = tmp_path / "s.toml"
    p.write_text(SPEC.replace('["test1"]', '["sub/mine.toml"]'))
    with pytest.raises(ScenarioError, match=r"scenarios\[0\].*sub/mine.toml.*not found"):
        load_sweep_spec(p)
    (tmp_path / "sub").mkdir()
    shutil.copy(builtin_scenarios()["test2"], tmp_path / "sub" / "mine.toml")
    assert load_sweep_spec(p).scenarios[0].name == "test2"


def test_cli_errors_are_one_line_with_status_2(tmp_path, capsys) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(SPEC.replace("poses = 4", "poses = -2"))
    assert main(["sweep", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ibvs-sim: error:") and "poses" in err
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(p), "--workers", "2", "--scheduler", "tcp://h:8786"])
    assert exc.value.code == 2
    assert main(["sweep", "no_such_sweep"]) == 2
    assert "example" in capsys.readouterr().err


def test_a_row_lost_with_its_worker_is_computed_again(spec_path, tmp_path, monkeypatch) -> None:
    """A finished episode whose row died with its worker before the client gathered it
    (Dask reports the future "lost") runs again under a new key; no row is lost."""
    import distributed

    import ibvs_sim.sweep.run as sweep_run

    class Fut:
        def __init__(self, key: str, status: str, row: dict) -> None:
            self.key, self.status, self._row = key, status, row

        def result(self) -> dict:
            return self._row

        def exception(self) -> None:
            return None

        def release(self) -> None:
            pass

    class Stream:
        def __init__(self, futures: list) -> None:
            self.queue = list(futures)

        def add(self, fut: Fut) -> None:
            self.queue.append(fut)

        def __iter__(self):
            while self.queue:
                yield self.queue.pop(0)

    submitted: list[str] = []

    class Client:
        def submit(self, fn, ep, key: str) -> Fut:
            submitted.append(key)
            lost = len(submitted) == 1  # the first episode's first try loses its row
            return Fut(key, "lost" if lost else "finished", {"episode_id": ep.episode_id})

        def cancel(self, futures) -> None:
            pass

    written: list[str] = []
    monkeypatch.setattr(distributed, "as_completed", Stream)
    monkeypatch.setattr(
        sweep_run, "write_part", lambda out, row, schema: written.append(row["episode_id"])
    )
    pending = sweep_run.plan_episodes(load_sweep_spec(spec_path))[:3]
    ran, failures = sweep_run._execute(
        Client(), pending, tmp_path, lambda ep: None, None, lambda i, n: None, 0, len(pending)
    )
    first = pending[0].episode_id
    assert failures == {} and ran == 3
    assert sorted(written) == sorted(e.episode_id for e in pending)
    assert submitted.count(f"episode-{first}-try2") == 1

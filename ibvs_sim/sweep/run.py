"""Monte Carlo sweeps on Dask: one task per episode, rows streamed into a table.

**Episodes.** A :class:`~ibvs_sim.sweep.spec.SweepSpec` expands into scenarios x grid
cells x poses x seeds x controllers episodes, in that nesting order (a grid cell is one
combination of the ``[grid]`` values, :mod:`ibvs_sim.sweep.grid`; its values become
columns of the row). Everything random in an episode is
derived from the spec, never from the worker or the time it runs:

* the initial pose of pose ``i`` of scenario ``name`` is drawn by
  :func:`ibvs_sim.experiment.perturb.perturbed_scenario` from
  ``numpy.random.default_rng(SeedSequence(spec.seed, spawn_key=(0, crc32(name), i)))``;
* its sensor-noise seed for the spec's noise seed ``s`` is
  ``int(SeedSequence(spec.seed, spawn_key=(1, crc32(name), i, s)).generate_state(1)[0])``
  (``crc32`` of the UTF-8 name, :func:`zlib.crc32`).

Every controller, and every grid cell, therefore meets the same initial poses and the
same noise (common random numbers), and ``ibvs-sim run --seed <noise_seed>`` on a
scenario with the row's ``initial_px`` (and grid values) repeats an episode.

**Execution.** Tasks run on a ``dask.distributed`` cluster: a ``LocalCluster`` of worker
processes with one thread each (every episode builds its own MuJoCo model and, with
rendered features, its own EGL context), or an existing cluster given by its scheduler
address. Rows come back to the client, which writes them (see :mod:`ibvs_sim.sweep.table`)
as tasks complete, so workers need no shared file system. A worker that dies loses its
running task; the scheduler runs it again on another worker (up to Dask's
``distributed.scheduler.allowed-failures`` times). A package error inside an episode (e.g.
no reachable initial pose) is deterministic, so it is recorded in the row's ``error``
column instead of retried.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import re
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ibvs_sim.core.errors import IbvsSimError
from ibvs_sim.core.extras import require_extra
from ibvs_sim.experiment.perturb import PoseNoise
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.sweep.grid import column_value, grid_schema_fields
from ibvs_sim.sweep.spec import SweepSpec
from ibvs_sim.sweep.table import (
    SCHEMA,
    TABLE_FILE,
    finished_ids,
    read_parts,
    spec_schema,
    write_part,
    write_table,
)
from ibvs_sim.utils.progress import ProgressBar

pa = require_extra("pyarrow", "sweep")
require_extra("distributed", "sweep")  # the sweep's Dask client and cluster

if TYPE_CHECKING:
    from distributed import Client

#: Bumped when the meaning of a row changes, so old parts are not reused.
ROW_VERSION = 2


class SweepError(IbvsSimError, RuntimeError):
    """A sweep could not run (no cluster) or some of its episodes failed."""


@dataclass(frozen=True, eq=False)
class Episode:
    """One task: everything a worker needs to run an episode (no files are read).

    Attributes:
        episode_id: ``<scenario>-<controller>-p<pose>-s<seed>-<hash>``; the hash covers
            every field below, so an edited spec yields new ids.
        master_seed: The spec's seed.
        seed: The spec's noise seed (a label; the episode uses ``noise_seed``).
        noise_seed: Derived sensor-noise seed (see the module docstring).
        oracle: Exact projected features (True), rendered (False), the scenario's (None).
        duration_s: Simulated time (s), or None for the scenario's.
        controller: The controller's spec (a string: the worker resolves it, so an
            outside controller's module must be importable on every worker).
        scenario: The scenario of the episode's grid cell.
        params: The grid cell, ``(field, column value)`` pairs (empty without a grid).
    """

    episode_id: str
    sweep: str
    scenario: Scenario
    controller: str
    pose_index: int
    seed: int
    noise_seed: int
    master_seed: int
    oracle: bool | None = None
    duration_s: float | None = None
    pose_noise: PoseNoise = field(default_factory=PoseNoise)
    params: tuple[tuple[str, Any], ...] = ()


def name_key(name: str) -> int:
    """The stable integer key of a scenario name in the seed derivation."""
    return zlib.crc32(name.encode("utf-8"))


def pose_rng(master_seed: int, scenario_name: str, pose_index: int) -> np.random.Generator:
    """Generator of the initial-pose draw of one pose of one scenario."""
    ss = np.random.SeedSequence(master_seed, spawn_key=(0, name_key(scenario_name), pose_index))
    return np.random.default_rng(ss)


def noise_seed(master_seed: int, scenario_name: str, pose_index: int, seed: int) -> int:
    """Sensor-noise seed of one episode (the same for every controller)."""
    ss = np.random.SeedSequence(
        master_seed, spawn_key=(1, name_key(scenario_name), pose_index, seed)
    )
    return int(ss.generate_state(1)[0])


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"cannot fingerprint {type(v).__name__}")


def _fingerprint(ep: Episode) -> str:
    sc = dataclasses.asdict(ep.scenario)
    sc.pop("path", None)
    sc.pop("description", None)
    cfg = {
        "version": ROW_VERSION,
        "scenario": sc,
        "controller": ep.controller,
        "pose_index": ep.pose_index,
        "seed": ep.seed,
        "master_seed": ep.master_seed,
        "oracle": ep.oracle,
        "duration_s": ep.duration_s,
        "pose_noise": dataclasses.asdict(ep.pose_noise),
        "params": list(ep.params),
    }
    text = json.dumps(cfg, sort_keys=True, default=_jsonable)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:10]


def _safe(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.]+", "_", s)


def row_schema(spec: SweepSpec) -> pa.Schema:
    """The row schema of a spec: :data:`~ibvs_sim.sweep.table.SCHEMA` plus its grid columns."""
    return spec_schema(grid_schema_fields(spec.grid))


def plan_episodes(spec: SweepSpec) -> list[Episode]:
    """Every episode of a spec: scenarios > grid cells > poses > seeds > controllers."""
    oracle = None if spec.features is None else spec.features == "oracle"
    types = {f.name: f.type for f in grid_schema_fields(spec.grid)}
    out = []
    for k, base in enumerate(spec.scenarios):
        for g, cell in enumerate(spec.cells):
            sc = spec.variant(k, g)
            params = tuple((f, column_value(v, types[f])) for f, v in cell.items())
            tag = f"-g{g:03d}" if spec.grid else ""
            for i in range(spec.poses):
                for s in spec.seeds:
                    for c in spec.controllers:
                        ep = Episode(
                            episode_id="",
                            sweep=spec.name,
                            scenario=sc,
                            controller=c,
                            pose_index=i,
                            seed=s,
                            noise_seed=noise_seed(spec.seed, base.name, i, s),
                            master_seed=spec.seed,
                            oracle=oracle,
                            duration_s=spec.duration_s,
                            pose_noise=spec.pose_noise,
                            params=params,
                        )
                        eid = f"{_safe(base.name)}{tag}-{_safe(c)}-p{i:03d}-s{s}-{_fingerprint(ep)}"
                        out.append(dataclasses.replace(ep, episode_id=eid))
    return out


def run_episode(ep: Episode) -> dict[str, Any]:
    """Run one episode and return its row (configuration + ``run --json`` metrics)."""
    from ibvs_sim.control import resolve_controller
    from ibvs_sim.experiment.metrics import mean_pixel_error
    from ibvs_sim.experiment.perturb import perturbed_scenario
    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.experiment.summary import compare_summary

    sc = ep.scenario
    row: dict[str, Any] = {name: None for name in SCHEMA.names}
    row.update(
        episode_id=ep.episode_id,
        sweep=ep.sweep,
        scenario=sc.name,
        controller=ep.controller,
        pose_index=ep.pose_index,
        seed=ep.seed,
        noise_seed=ep.noise_seed,
        oracle=(sc.sensor.source == "oracle") if ep.oracle is None else ep.oracle,
        duration_s=sc.duration_s if ep.duration_s is None else ep.duration_s,
    )
    row.update(ep.params)
    try:
        # an outside controller's module must be importable here, on the worker
        row["controller"] = resolve_controller(ep.controller).name
        start = perturbed_scenario(
            sc, pose_rng(ep.master_seed, sc.name, ep.pose_index), ep.pose_noise
        )
        row["initial_px"] = start.initial_px.reshape(-1).tolist()
        row["initial_error_px"] = float(mean_pixel_error(start.initial_px[None], sc.desired_px)[0])
        # one worker per core by default keeps the cores busy: rendering ahead would only
        # add CPU time
        tr = run_scenario(
            start,
            ep.controller,
            oracle=ep.oracle,
            seed=ep.noise_seed,
            duration_s=ep.duration_s,
            render_ahead=False,
        )
    except IbvsSimError as exc:
        row["error"] = str(exc)
        return row
    row.update(compare_summary(tr))
    return row


EpisodeFn = Callable[[Episode], dict[str, Any]]
#: Where a local cluster listens: loopback only.
LOCAL_HOST = "127.0.0.1"
RowFn = Callable[[dict[str, Any]], None]


@contextmanager
def sweep_client(
    workers: int | None = None, scheduler: str | None = None, host: str = LOCAL_HOST
) -> Iterator[Client]:
    """A Dask client: on an existing cluster (``scheduler``) or a new ``LocalCluster``.

    Args:
        workers: Worker processes of the local cluster (default: the CPU count).
        scheduler: Address of a running scheduler, e.g. ``tcp://10.0.0.1:8786``.
        host: Interface every listening socket of the local cluster (scheduler, its HTTP
            endpoints, workers, nannies) binds to; loopback by default, so nothing is
            reachable from another machine (the cluster has no authentication).

    Raises:
        SweepError: The scheduler cannot be reached.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(
                f"cannot connect to the Dask scheduler at {scheduler!r} ({exc})"
            ) from exc
        with client:
            yield client
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise SweepError(f"workers={n!r} must be >= 1")
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            silence_logs=logging.ERROR,
            host=host,
            # no dashboard; the scheduler's HTTP endpoints on any free port of ``host``
            scheduler_kwargs={"dashboard": False, "dashboard_address": f"{host}:0"},
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


#: Runs of an episode whose row a dying worker lost before it was gathered (the scheduler
#: reruns tasks that a worker was running when it died by itself).
MAX_TRIES = 3


@dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes:
        table: Every finished row of the spec, in episode order.
        path: The combined table (``results.parquet``).
        ran: Episodes run now.
        skipped: Episodes found finished and not run again.
        failures: Episode id -> error, for tasks that raised (no row was written).
    """

    table: pa.Table
    path: Path
    ran: int
    skipped: int
    failures: dict[str, str]


def _execute(
    client: Client,
    pending: Sequence[Episode],
    out: Path,
    episode_fn: EpisodeFn,
    on_row: RowFn | None,
    bar: Callable[[int, int], None],
    done0: int,
    total: int,
    schema: pa.Schema = SCHEMA,
) -> tuple[int, dict[str, str]]:
    from distributed import as_completed

    by_key = {f"episode-{ep.episode_id}": ep for ep in pending}
    futures = [client.submit(episode_fn, ep, key=key) for key, ep in by_key.items()]
    tries = dict.fromkeys(by_key, 1)
    ran, failures = 0, {}
    stream = as_completed(futures)
    try:
        for fut in stream:
            key = str(fut.key)
            ep = by_key[key]
            eid = ep.episode_id
            if fut.status == "lost" and tries[key] < MAX_TRIES:
                # the row was computed on a worker that died before it was gathered: run
                # the episode again (under a new key: the scheduler has dropped the old one)
                fut.release()
                retry = f"episode-{eid}-try{tries[key] + 1}"
                by_key[retry], tries[retry] = ep, tries[key] + 1
                new = client.submit(episode_fn, ep, key=retry)
                futures.append(new)
                stream.add(new)
                continue
            if fut.status != "finished":
                exc = fut.exception() if fut.status == "error" else fut.status
                failures[eid] = f"{type(exc).__name__}: {exc}"
            else:
                row = fut.result()
                write_part(out, row, schema)
                ran += 1
                if on_row is not None:
                    on_row(row)
            fut.release()
            bar(done0 + ran + len(failures), total)
    except BaseException:
        client.cancel(futures)
        raise
    return ran, failures


def _plan_line(
    name: str,
    total: int,
    pending: int,
    workers: int | None,
    client: Client | None,
    scheduler: str | None,
    out: Path,
    created: bool,
) -> str:
    """``sweep NAME: 432 episodes on 2 workers, rows into DIR (created)`` and the like."""
    count = f"{total} episode{'s' if total != 1 else ''}"
    if pending < total:
        count += f", {total - pending} finished already, {pending} to run"
    if pending == 0:
        where = ""
    elif client is not None:
        where = " on the given Dask client"
    elif scheduler is not None:
        where = f" on the Dask cluster at {scheduler}"
    else:
        where = f" on {workers} worker{'s' if workers != 1 else ''} (local Dask cluster)"
    folder = f"{out}{'/' if not str(out).endswith('/') else ''}"
    return f"sweep {name}: {count}{where}; rows into {folder}{' (created)' if created else ''}"


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    client: Client | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    on_row: RowFn | None = None,
    episode_fn: EpisodeFn = run_episode,
    announce: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run the unfinished episodes of a spec and write the combined table.

    Args:
        spec: The sweep.
        out: Output folder (part files and ``results.parquet``).
        client: A Dask client to use; otherwise one is made by :func:`sweep_client` from
            ``workers`` / ``scheduler`` (only when some episode is unfinished).
        progress: Progress bar on stderr (default: only on a terminal; off a terminal, a
            line at every tenth of the episodes, see :class:`ProgressBar`).
        on_row: Called on the client with each new row, after its part is written.
        episode_fn: The task (default :func:`run_episode`).
        announce: Called once before any episode runs with one line saying how many
            episodes run where (and whether ``out`` was created), e.g. to print it.
    """
    out = Path(out)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    episodes = plan_episodes(spec)
    schema = row_schema(spec)
    done = finished_ids(out)
    pending = [e for e in episodes if e.episode_id not in done]
    skipped = len(episodes) - len(pending)
    n = None if workers is None else min(workers, len(pending))
    if client is None and scheduler is None and n is None:
        n = min(os.cpu_count() or 1, len(pending))
    if announce is not None:
        announce(
            _plan_line(spec.name, len(episodes), len(pending), n, client, scheduler, out, created)
        )
    bar = ProgressBar(f"sweep {spec.name}", enabled=progress, unit="episode", lines=True)
    bar(skipped, len(episodes))
    ran, failures = 0, {}
    if pending:
        args = (pending, out, episode_fn, on_row, bar, skipped, len(episodes), schema)
        if client is not None:
            ran, failures = _execute(client, *args)
        else:
            with sweep_client(n, scheduler) as c:
                ran, failures = _execute(c, *args)
    table = read_parts(out, [e.episode_id for e in episodes], schema)
    path = write_table(table, out / TABLE_FILE)
    return SweepResult(table=table, path=path, ran=ran, skipped=skipped, failures=failures)


__all__ = [
    "Episode",
    "SweepError",
    "SweepResult",
    "noise_seed",
    "plan_episodes",
    "pose_rng",
    "row_schema",
    "run_episode",
    "run_sweep",
    "sweep_client",
]

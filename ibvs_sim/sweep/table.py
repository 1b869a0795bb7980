"""The results table of a sweep: one Parquet part file per finished episode.

Layout under the output folder::

    episodes/<episode_id>.parquet   one row each, written as its episode finishes
    results.parquet                 every row of the spec, in episode order (at the end)

Why one part per episode:

* **streaming and durable**: a row is on disk the moment its task finishes; a Parquet
  file cannot be appended to, and rewriting one growing file after every episode costs
  O(n^2) and can be torn by a crash;
* **atomic**: a part is written to a hidden temporary name and renamed into place
  (``os.replace``), so a part either exists whole or not at all;
* **resumable**: an episode whose part exists is finished; a rerun skips it;
* **no duplicates**: the file name is the episode id (which hashes the episode's whole
  configuration), so a retried or repeated task can only rewrite the same row, and rows of
  an edited spec get new ids instead of being mistaken for finished ones.

Parquet rather than CSV: it keeps the types (booleans, integers, missing values as null
rather than empty strings or ``nan`` text) and the per-episode list column of initial
features, and it is read by pandas, polars, DuckDB and pyarrow alike.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ibvs_sim.core.extras import require_extra
from ibvs_sim.experiment.summary import COMPARE_KEYS

pa = require_extra("pyarrow", "sweep")
pq = require_extra("pyarrow.parquet", "sweep")

PARTS_DIR = "episodes"
TABLE_FILE = "results.parquet"

#: Configuration columns of a row (the metrics of ``run --json`` follow).
CONFIG_FIELDS: tuple[pa.Field, ...] = (
    pa.field("episode_id", pa.string(), nullable=False),
    pa.field("sweep", pa.string()),
    pa.field("scenario", pa.string()),
    pa.field("controller", pa.string()),
    pa.field("pose_index", pa.int64()),
    pa.field("seed", pa.int64()),
    pa.field("noise_seed", pa.int64()),
    pa.field("oracle", pa.bool_()),
    pa.field("duration_s", pa.float64()),
    pa.field("initial_px", pa.list_(pa.float64())),
    pa.field("initial_error_px", pa.float64()),
    pa.field("error", pa.string()),
)
_METRIC_TYPES = {
    "converged": pa.bool_(),
    "stalled": pa.bool_(),
    "stall_limit": pa.string(),
    "scenario": pa.string(),
    "controller": pa.string(),
}
_CONFIG_NAMES = {f.name for f in CONFIG_FIELDS}
#: Schema of a row: configuration, then every ``compare --json`` key not already there
#: (the ``run --json`` keys, the settling time below 1 px and the command jitter). A spec
#: with a ``[grid]``
#: appends one column per grid field (:func:`spec_schema`).
SCHEMA = pa.schema(
    [
        *CONFIG_FIELDS,
        *(
            pa.field(k, _METRIC_TYPES.get(k, pa.float64()))
            for k in COMPARE_KEYS
            if k not in _CONFIG_NAMES
        ),
    ]
)


def spec_schema(grid_fields: Sequence[pa.Field] = ()) -> pa.Schema:
    """The row schema of a spec: :data:`SCHEMA` plus its grid columns (dotted names)."""
    out = SCHEMA
    for f in grid_fields:
        out = out.append(f)
    return out


def grid_columns(table: pa.Table) -> list[str]:
    """The grid columns of a results table (those beyond :data:`SCHEMA`), in order."""
    base = set(SCHEMA.names)
    return [n for n in table.schema.names if n not in base]


def part_path(out: Path, episode_id: str) -> Path:
    """Where the part file of an episode lives."""
    return Path(out) / PARTS_DIR / f"{episode_id}.parquet"


def write_part(out: Path, row: dict[str, Any], schema: pa.Schema = SCHEMA) -> Path:
    """Write one row atomically (temporary file, then rename) and return its path."""
    path = part_path(out, row["episode_id"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(pa.Table.from_pylist([row], schema=schema), tmp)
    os.replace(tmp, path)
    return path


def finished_ids(out: Path) -> set[str]:
    """Ids of the episodes whose part file exists."""
    folder = Path(out) / PARTS_DIR
    if not folder.is_dir():
        return set()
    return {p.stem for p in folder.glob("*.parquet") if not p.name.startswith(".")}


def read_parts(out: Path, ids: Sequence[str], schema: pa.Schema = SCHEMA) -> pa.Table:
    """The rows of the given episodes that are finished, in the given order."""
    done = finished_ids(out)
    tables = [pq.read_table(part_path(out, i), schema=schema) for i in ids if i in done]
    return pa.concat_tables(tables) if tables else schema.empty_table()


def write_table(table: pa.Table, path: Path) -> Path:
    """Write a whole table atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def rows(table: pa.Table, columns: Iterable[str] | None = None) -> list[dict[str, Any]]:
    """The table as a list of row dicts (nulls as None)."""
    return table.select(list(columns)).to_pylist() if columns else table.to_pylist()


__all__ = [
    "PARTS_DIR",
    "SCHEMA",
    "TABLE_FILE",
    "finished_ids",
    "grid_columns",
    "part_path",
    "read_parts",
    "rows",
    "spec_schema",
    "write_part",
    "write_table",
]

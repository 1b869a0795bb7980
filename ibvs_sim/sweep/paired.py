"""Paired differences between two controllers in every grid cell of a sweep's table.

Within a cell every controller meets the same episodes (scenario, initial pose, noise
seed: common random numbers), so two controllers are compared episode by episode: the
differences ``other - reference`` of a metric give its mean, 95 % t interval and the
paired t-test and Wilcoxon p-values of :func:`ibvs_sim.utils.stats.paired`, with the episodes
where the metric is undefined (e.g. did not settle) counted on each side.
"""

from __future__ import annotations

from typing import Any

from ibvs_sim.core.extras import require_extra
from ibvs_sim.sweep.table import grid_columns
from ibvs_sim.utils.stats import paired

pa = require_extra("pyarrow", "sweep")

#: Columns that identify one episode across controllers, within a cell.
EPISODE_KEYS = ("scenario", "pose_index", "seed")


def paired_cells(table: pa.Table, reference: str, other: str, metric: str) -> list[dict[str, Any]]:
    """Per grid cell (in table order): ``params`` and the paired comparison of ``metric``.

    Rows with an ``error`` count as undefined. An episode that only one of the two
    controllers ran is left out and counted in ``unmatched``.
    """
    params = grid_columns(table)
    cells: dict[tuple[Any, ...], dict[str, dict[tuple[Any, ...], Any]]] = {}
    for r in table.to_pylist():
        if r["controller"] not in (reference, other):
            continue
        cell = cells.setdefault(tuple(r[p] for p in params), {reference: {}, other: {}})
        value = None if r["error"] is not None else r[metric]
        cell[r["controller"]][tuple(r[k] for k in EPISODE_KEYS)] = value
    out = []
    for key, by in cells.items():
        common = [e for e in by[reference] if e in by[other]]
        unmatched = len(by[reference]) + len(by[other]) - 2 * len(common)
        res = paired([by[reference][e] for e in common], [by[other][e] for e in common])
        out.append(
            {
                "params": dict(zip(params, key, strict=True)),
                "reference": reference,
                "other": other,
                "metric": metric,
                "unmatched": unmatched,
                **res,
            }
        )
    return out


__all__ = ["EPISODE_KEYS", "paired_cells"]

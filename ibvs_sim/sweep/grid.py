"""Parameter grids of a sweep spec: any scenario field, named by its dotted path.

A spec's ``[grid]`` table maps a field of the scenario file to the values it takes::

    [grid]
    "controller.alpha_high" = [50, 100, 200]
    "sensor.pixel_noise_px" = [0.0, 0.3, 1.0]
    "controller.Np" = [5, 10, 20]
    "controller.alpha_high, controller.alpha_max" = [[100, 100], [400, 400]]

Each key is one axis; the axes are crossed with each other and with the spec's scenarios,
poses, seeds and controllers. A key naming several comma-separated fields is one axis
whose values are lists with one value per field, so those fields change together (e.g. an
input weight and the bound it must stay under).

A field is a key of the scenario file by its path of tables (``sensor.pixel_noise_px`` is
``pixel_noise_px`` of ``[sensor]``; see docs/scenarios.md). Every cell of the
grid, for every scenario of the spec, is written into the scenario's TOML table and goes
through the scenario file's own validation when the spec is loaded, so an unknown field,
a wrong type or an out-of-range combination stops the spec before any episode runs.
The fields ``name`` and ``description``, and those that are columns of the results table
(``seed``, ``duration_s``: the spec's own keys set them), cannot be grid axes.
"""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import dataclass
from typing import Any

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.extras import require_extra
from ibvs_sim.experiment.scenario import (
    Scenario,
    scenario_from_table,
    scenario_table,
    with_robot,
)

pa = require_extra("pyarrow", "sweep")


@dataclass(frozen=True)
class GridAxis:
    """One axis of a grid.

    Attributes:
        fields: Dotted scenario paths that this axis sets (several: they move together).
        values: One tuple per step of the axis, one value per field.
    """

    fields: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


def _key_fields(where: str, key: str) -> tuple[str, ...]:
    out = tuple(f.strip() for f in key.split(","))
    for f in out:
        parts = f.split(".")
        if not f or any(not p.strip() for p in parts) or any(p != p.strip() for p in parts):
            raise ConfigError(
                f"{where}: grid key {key!r}: {f!r} is not a dotted field path "
                "(e.g. 'controller.alpha_high')"
            )
    return out


def parse_grid(table: Any, where: str, reserved: set[str]) -> tuple[GridAxis, ...]:
    """The axes of a ``[grid]`` table (types and shapes only; see :func:`grid_variant`).

    Raises:
        ConfigError: Not a table, an empty or non-list value, a malformed key, a reserved
            or repeated field, a repeated value, or a zipped value of the wrong length.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: grid = {table!r} is invalid: expected a table")
    axes: list[GridAxis] = []
    seen: set[str] = set()
    for key, vals in table.items():
        fields = _key_fields(where, key)
        for f in fields:
            if f in reserved:
                raise ConfigError(
                    f"{where}: grid key {key!r}: {f!r} cannot be varied by a grid "
                    f"(reserved: {', '.join(sorted(reserved))})"
                )
            if f in seen:
                raise ConfigError(f"{where}: grid key {key!r}: {f!r} is on two axes")
            seen.add(f)
        if not isinstance(vals, list) or not vals:
            raise ConfigError(
                f"{where}: grid {key!r} = {vals!r} is invalid: expected a non-empty list of values"
            )
        steps: list[tuple[Any, ...]] = []
        for i, v in enumerate(vals):
            if len(fields) > 1:
                if not isinstance(v, list) or len(v) != len(fields):
                    raise ConfigError(
                        f"{where}: grid {key!r}[{i}] = {v!r} is invalid: expected a list of "
                        f"{len(fields)} values, one per field"
                    )
                step = tuple(v)
            else:
                step = (v,)
            if step in steps:
                raise ConfigError(
                    f"{where}: grid {key!r}[{i}] = {v!r} is listed twice; values must differ"
                )
            steps.append(step)
        axes.append(GridAxis(fields=fields, values=tuple(steps)))
    return tuple(axes)


def grid_fields(axes: tuple[GridAxis, ...]) -> list[str]:
    """Every field the grid sets, in axis order (the extra columns of a result row)."""
    return [f for a in axes for f in a.fields]


def grid_cells(axes: tuple[GridAxis, ...]) -> list[dict[str, Any]]:
    """The crossed cells: one ``{field: value}`` per combination, the last axis fastest.

    No axes give one empty cell (the spec's scenarios unchanged).
    """
    cells = []
    for combo in itertools.product(*(a.values for a in axes)):
        cell: dict[str, Any] = {}
        for axis, step in zip(axes, combo, strict=True):
            cell.update(zip(axis.fields, step, strict=True))
        cells.append(cell)
    return cells


def set_field(raw: dict[str, Any], path: str, value: Any) -> None:
    """Set a dotted field in a parsed scenario table, making missing tables.

    Raises:
        ConfigError: A prefix of the path names a value that is not a table.
    """
    parts = path.split(".")
    node = raw
    for i, p in enumerate(parts[:-1]):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"{'.'.join(parts[: i + 1])!r} is not a table of the scenario")
        node = nxt
    node[parts[-1]] = copy.deepcopy(value)


def grid_variant(base: Scenario, cell: dict[str, Any], where: str) -> Scenario:
    """The scenario ``base`` (loaded from its file) with the cell's fields set, validated.

    Raises:
        ConfigError: The cell does not make a valid scenario (the message names the spec,
            the cell and the scenario's own complaint).
    """
    if not cell:
        return base
    text = ", ".join(f"{k} = {v!r}" for k, v in cell.items())
    try:
        raw, path = scenario_table(base.path)
        raw = copy.deepcopy(raw)
        if "robot.model" in cell:  # the set-up follows the robot
            raw = with_robot(raw, cell["robot.model"])
        for k, v in cell.items():
            set_field(raw, k, v)
        return scenario_from_table(raw, str(path), default_name=path.stem)
    except (ConfigError, ScenarioError) as exc:
        raise ConfigError(f"{where}: grid cell ({text}) of scenario {base.name!r}: {exc}") from None


def column_type(values: list[Any]) -> pa.DataType:
    """Arrow type of a grid column: bool, int64, float64, else string (JSON for lists)."""
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def column_value(v: Any, dtype: pa.DataType) -> Any:
    """A grid value as stored in its column (see :func:`column_type`)."""
    if pa.types.is_string(dtype):
        return v if isinstance(v, str) else json.dumps(v)
    if pa.types.is_floating(dtype):
        return float(v)
    return v


def grid_schema_fields(axes: tuple[GridAxis, ...]) -> list[pa.Field]:
    """The result-table columns of a grid, one per field, named by the dotted path."""
    out = []
    for a in axes:
        for j, f in enumerate(a.fields):
            out.append(pa.field(f, column_type([s[j] for s in a.values])))
    return out


__all__ = [
    "GridAxis",
    "column_type",
    "column_value",
    "grid_cells",
    "grid_fields",
    "grid_schema_fields",
    "grid_variant",
    "parse_grid",
    "set_field",
]

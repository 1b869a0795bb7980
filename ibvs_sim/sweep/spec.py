"""Sweep specs: a TOML file naming a Monte Carlo study, validated on load.

A spec crosses scenarios, random initial poses around each, noise seeds and controllers;
every combination is one episode::

    name = "example"                  # default: the file name
    description = "..."
    seed = 0                          # master seed of the pose draws and noise seeds
    scenarios = ["test1"]             # built-in names or TOML paths (relative to this file)
    controllers = ["fampc", "mpc-l"]  # specs: built-in names, "package.module:Class" or
                                      # entry-point names (ibvs_sim.control.resolve)
    poses = 4                         # random initial poses per scenario
    seeds = [0]                       # noise seeds: each pose runs once per seed
    duration_s = 12.0                 # optional: simulated time (default: the scenario's)
    features = "oracle"               # optional: "oracle" or "rendered" (default: the scenario's)

    [pose_noise]                      # optional: any field of ibvs_sim.experiment.perturb.PoseNoise
    sigma_t_m = 0.03                  # m, per translation component
    sigma_r_deg = 5.0                 # deg, per rotation-vector component
    margin_px = 10.0                  # features start this far inside the output bounds
    max_tries = 100

    [grid]                            # optional: scenario fields by dotted path, crossed
    "controller.alpha_high" = [50, 100, 200]
    "sensor.pixel_noise_px" = [0.0, 0.5]

The grid (see :mod:`ibvs_sim.sweep.grid`) multiplies the episodes by its cells; every
cell of every scenario is validated as a scenario file when the spec is loaded.

Every problem raises :class:`~ibvs_sim.core.errors.ConfigError` (or, for a scenario the spec
names, :class:`~ibvs_sim.core.errors.ScenarioError`) naming the file, the key, the value and
what is allowed. A controller outside the package is imported and built for every
scenario when the spec is loaded; it travels to the workers as its spec string, so its
module must be importable on every worker too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.experiment.perturb import PoseNoise
from ibvs_sim.experiment.scenario import (
    FEATURE_SOURCES,
    MAX_DURATION_S,
    Scenario,
    load_scenario,
    named_scenarios,
)
from ibvs_sim.sweep.grid import GridAxis, grid_cells, grid_variant, parse_grid
from ibvs_sim.utils.resources import scenarios_dir
from ibvs_sim.utils.toml_files import (
    builtin_tomls,
    name_and_description,
    parse_toml,
    read_text,
    resolve_toml,
)

_KEYS = (
    "name",
    "description",
    "seed",
    "scenarios",
    "controllers",
    "poses",
    "seeds",
    "duration_s",
    "features",
    "pose_noise",
    "grid",
)


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the keys).

    Attributes:
        features: "oracle" or "rendered", or None for each scenario's own sensor source.
        duration_s: Simulated time per episode (s), or None for each scenario's.
        grid: The ``[grid]`` axes (none: the scenarios as they are).
        variants: Per scenario, its validated variant for each grid cell (in the order
            of :attr:`cells`).
    """

    name: str
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...]
    poses: int
    seeds: tuple[int, ...] = (0,)
    seed: int = 0
    description: str = ""
    duration_s: float | None = None
    features: str | None = None
    pose_noise: PoseNoise = field(default_factory=PoseNoise)
    path: str = ""
    grid: tuple[GridAxis, ...] = ()
    variants: tuple[tuple[Scenario, ...], ...] = ()

    @property
    def cells(self) -> list[dict[str, Any]]:
        """The grid cells, ``{field: value}`` each (one empty cell without a grid)."""
        return grid_cells(self.grid)

    def variant(self, scenario_index: int, cell_index: int) -> Scenario:
        """The scenario of one grid cell (the scenario itself without a grid)."""
        if not self.variants:
            return self.scenarios[scenario_index]
        return self.variants[scenario_index][cell_index]

    @property
    def n_episodes(self) -> int:
        """Number of episodes: scenarios x grid cells x poses x seeds x controllers."""
        return (
            len(self.scenarios)
            * len(self.cells)
            * self.poses
            * len(self.seeds)
            * len(self.controllers)
        )


class _Ctx:
    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, key: str, value: Any, allowed: str) -> ConfigError:
        return ConfigError(f"{self.where}: {key} = {value!r} is invalid: {allowed}")


def _int(ctx: _Ctx, key: str, v: Any, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ctx.fail(key, v, "expected an integer")
    if v < lo:
        raise ctx.fail(key, v, f"must be >= {lo}")
    return v


def _str_list(ctx: _Ctx, key: str, v: Any) -> list[str]:
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        raise ctx.fail(key, v, "expected a non-empty list of non-empty strings")
    return v


def _unique(ctx: _Ctx, key: str, values: list[Any]) -> None:
    seen = set()
    for i, x in enumerate(values):
        if x in seen:
            raise ctx.fail(f"{key}[{i}]", x, "listed twice; every entry must be distinct")
        seen.add(x)


def _scenario(ctx: _Ctx, key: str, ref: str, base_dir: Path | None) -> Scenario:
    where: str | Path = ref
    path_like = ref.endswith(".toml") or "/" in ref
    # a path is relative to the spec's folder; a bare unknown name lists the built-ins
    if (
        ref not in named_scenarios()
        and base_dir is not None
        and not Path(ref).is_absolute()
        and (path_like or (base_dir / ref).exists())
    ):
        where = base_dir / ref
    try:
        return load_scenario(where)
    except ScenarioError as exc:
        raise ScenarioError(f"{ctx.where}: {key} = {ref!r}: {exc}") from exc


def _pose_noise(ctx: _Ctx, table: Any) -> PoseNoise:
    if not isinstance(table, dict):
        raise ctx.fail("pose_noise", table, "expected a table")
    allowed = {f.name: f for f in fields(PoseNoise)}
    kwargs: dict[str, Any] = {}
    for k, v in table.items():
        key = f"pose_noise.{k}"
        if k not in allowed:
            raise ConfigError(
                f"{ctx.where}: unknown key {key!r}; allowed: {', '.join(sorted(allowed))}"
            )
        if k == "max_tries":
            kwargs[k] = _int(ctx, key, v, 1)
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ctx.fail(key, v, "expected a number")
        if not math.isfinite(v) or v < 0:
            raise ctx.fail(key, v, "must be a finite number >= 0")
        kwargs[k] = float(v)
    return PoseNoise(**kwargs)


def _controllers(ctx: _Ctx, raw: list[str], scenarios: list[Scenario]) -> list[str]:
    """The controller specs, resolved and (outside ones) built for every scenario."""
    from ibvs_sim.control.resolve import canonical_spec, check_controllers, resolve_controller

    specs = [canonical_spec(c) for c in raw]
    for i, c in enumerate(specs):
        try:
            resolve_controller(c)
        except ConfigError as exc:
            raise ctx.fail(f"controllers[{i}]", raw[i], str(exc)) from None
    _unique(ctx, "controllers", specs)
    try:
        check_controllers(specs, [(sc.controller, sc.intrinsics) for sc in scenarios])
    except ConfigError as exc:
        raise ConfigError(f"{ctx.where}: controllers: {exc}") from None
    return specs


def _parse(raw: dict[str, Any], where: str, default_name: str, base_dir: Path | None) -> SweepSpec:
    ctx = _Ctx(where)
    for k in raw:
        if k not in _KEYS:
            raise ConfigError(f"{where}: unknown key {k!r}; allowed: {', '.join(sorted(_KEYS))}")
    for k in ("scenarios", "controllers", "poses"):
        if k not in raw:
            raise ConfigError(
                f"{where}: missing key {k!r}; required: scenarios, controllers, poses"
            )
    name, desc = name_and_description(raw, default_name, ctx.fail)
    seed = _int(ctx, "seed", raw.get("seed", 0), 0)

    controllers_raw = _str_list(ctx, "controllers", raw["controllers"])

    refs = _str_list(ctx, "scenarios", raw["scenarios"])
    scenarios = [_scenario(ctx, f"scenarios[{i}]", r, base_dir) for i, r in enumerate(refs)]
    for i, sc in enumerate(scenarios):
        if any(s.name == sc.name for s in scenarios[:i]):
            raise ctx.fail(
                f"scenarios[{i}]",
                refs[i],
                f"a second scenario named {sc.name!r}; names must differ",
            )

    controllers = _controllers(ctx, controllers_raw, scenarios)
    poses = _int(ctx, "poses", raw["poses"], 1)
    seeds_raw = raw.get("seeds", [0])
    if not isinstance(seeds_raw, list) or not seeds_raw:
        raise ctx.fail("seeds", seeds_raw, "expected a non-empty list of integers >= 0")
    seeds = [_int(ctx, f"seeds[{i}]", s, 0) for i, s in enumerate(seeds_raw)]
    _unique(ctx, "seeds", seeds)

    duration = raw.get("duration_s")
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, (int, float)):
            raise ctx.fail("duration_s", duration, "expected a number (s)")
        Ts = max(sc.controller.Ts for sc in scenarios)
        if not math.isfinite(duration) or duration < Ts:
            raise ctx.fail("duration_s", duration, f"must be finite and cover one period ({Ts} s)")
        if duration > MAX_DURATION_S:
            raise ctx.fail("duration_s", duration, f"must be at most {MAX_DURATION_S:g} s")
        duration = float(duration)
    features = raw.get("features")
    if features is not None and features not in FEATURE_SOURCES:
        raise ctx.fail("features", features, f"allowed: {', '.join(FEATURE_SOURCES)}")
    try:
        noise = _pose_noise(ctx, raw.get("pose_noise", {}))
    except ConfigError as exc:
        if str(exc).startswith(where):
            raise
        raise ConfigError(f"{where}: [pose_noise] {exc}") from exc
    from ibvs_sim.sweep.table import SCHEMA

    grid = parse_grid(raw.get("grid", {}), where, {*SCHEMA.names, "name", "description"})
    cells = grid_cells(grid)
    variants = (
        tuple(tuple(grid_variant(sc, c, where) for c in cells) for sc in scenarios) if grid else ()
    )
    if variants:  # an outside controller must build with every cell's parameters too
        _controllers(ctx, controllers, [v for row in variants for v in row])
    return SweepSpec(
        name=name,
        description=desc,
        seed=seed,
        scenarios=tuple(scenarios),
        controllers=tuple(controllers),
        poses=poses,
        seeds=tuple(seeds),
        duration_s=duration,
        features=features,
        pose_noise=noise,
        path=where,
        grid=grid,
        variants=variants,
    )


def builtin_sweeps() -> dict[str, Path]:
    """Names and paths of the sweep specs shipped with the package."""
    return builtin_tomls(scenarios_dir() / "sweeps")


def resolve_sweep_path(name_or_path: str | Path) -> Path:
    """Path of a sweep spec given by built-in name (``"example"``) or by a file path."""
    return resolve_toml(name_or_path, builtin_sweeps(), "sweep spec", ConfigError)


def load_sweep_spec(name_or_path: str | Path) -> SweepSpec:
    """Load and validate a sweep spec; scenario paths are relative to the spec's folder.

    Raises:
        ConfigError: With the file, the key, the value and what is allowed.
    """
    path = resolve_sweep_path(name_or_path)
    text = read_text(path, "sweep spec", ConfigError)
    return loads_sweep_spec(text, where=str(path), default_name=path.stem, base_dir=path.parent)


def loads_sweep_spec(
    text: str,
    where: str = "<string>",
    default_name: str = "sweep",
    base_dir: Path | None = None,
) -> SweepSpec:
    """Parse and validate a sweep spec from TOML text."""
    return _parse(parse_toml(text, where, ConfigError), where, default_name, base_dir)


__all__ = ["SweepSpec", "builtin_sweeps", "load_sweep_spec", "loads_sweep_spec"]

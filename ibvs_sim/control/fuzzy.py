"""Mamdani fuzzy schedule of the input weight alpha (Table 1, Eq. 22).

Inputs, both normalized to [0, 1]:

* ``s``: the error level ``S(k)`` divided by a reference ``S_ref``;
* ``m``: the error rate ``M(k)`` divided by ``S_ref / m_time_s``.

Each input has three sets (C1..C3 for ``s``, D1..D3 for ``m``): C1/D1 are 1 below the
first core and fall linearly to 0 at the second, C2/D2 are triangles over the three
cores, C3/D3 rise from the second core to 1 at the third. The output ``alpha`` has five
evenly spaced triangles O1..O5 over ``[alpha_min, alpha_max]`` (O1 peaks at
``alpha_min``, O5 at ``alpha_max``). Rules follow Table 1 (min for AND and implication,
max for aggregation), and the crisp value is the centroid of the aggregated set.

:class:`FuzzyAlphaTable` evaluates the inference once on a grid (own vectorized Mamdani
with scikit-fuzzy's membership functions) and answers each query by bilinear
interpolation; :func:`build_skfuzzy_system` builds the same system with scikit-fuzzy's
control API as an independent reference. A table is computed once per fuzzy definition
(the sets, the grids and the scikit-fuzzy version) and kept in a cache file
(:func:`table_cache_dir`), so scikit-fuzzy is imported only when a table must be built.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from bisect import bisect_right
from dataclasses import asdict, dataclass
from importlib import metadata
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.config import ControllerConfig

#: Table 1: output set index (1..5) for rule row D1..D3 (rate M) and column C1..C3 (level S).
RULE_TABLE: tuple[tuple[int, int, int], ...] = ((5, 4, 2), (4, 3, 1), (3, 1, 1))


@dataclass(frozen=True)
class FuzzySets:
    """Shape of the fuzzy sets (see the module docstring).

    Attributes:
        s_centers: Cores of C1, C2, C3 on [0, 1].
        m_centers: Cores of D1, D2, D3 on [0, 1].
        alpha_min: Lower end of the output universe.
        alpha_max: Upper end of the output universe.
        universe_points: Samples of the output universe.
    """

    s_centers: tuple[float, float, float] = (0.0, 0.3, 1.0)
    m_centers: tuple[float, float, float] = (0.0, 0.3, 1.0)
    alpha_min: float = 0.0
    alpha_max: float = 200.0
    universe_points: int = 401

    @classmethod
    def from_config(cls, config: ControllerConfig) -> FuzzySets:
        """Sets of a controller configuration."""
        return cls(
            s_centers=tuple(float(c) for c in config.fuzzy_s_centers),  # type: ignore[arg-type]
            m_centers=tuple(float(c) for c in config.fuzzy_m_centers),  # type: ignore[arg-type]
            alpha_min=float(config.alpha_min),
            alpha_max=float(config.alpha_max),
            universe_points=int(config.fuzzy_universe_points),
        )

    @property
    def universe(self) -> NDArray[np.float64]:
        """Output universe (U,)."""
        return np.linspace(self.alpha_min, self.alpha_max, self.universe_points)

    @property
    def output_peaks(self) -> NDArray[np.float64]:
        """Peaks of O1..O5 (5,)."""
        return np.linspace(self.alpha_min, self.alpha_max, 5)


def input_memberships(x: ArrayLike, centers: tuple[float, float, float]) -> NDArray[np.float64]:
    """Memberships (3, K) of values ``x`` (K,) in [0, 1] to the three sets with ``centers``."""
    import skfuzzy as fuzz  # only where a table is built

    xv = np.atleast_1d(np.asarray(x, dtype=float))
    c0, c1, c2 = centers
    low = fuzz.trapmf(xv, [-1.0, -1.0, c0, c1])
    mid = fuzz.trimf(xv, [c0, c1, c2])
    high = fuzz.trapmf(xv, [c1, c2, 2.0, 2.0])
    return np.vstack([low, mid, high])


def output_memberships(sets: FuzzySets, universe: ArrayLike | None = None) -> NDArray[np.float64]:
    """Memberships (5, U) of O1..O5 on the output universe."""
    import skfuzzy as fuzz  # only where a table is built

    x = sets.universe if universe is None else np.asarray(universe, dtype=float)
    pk = sets.output_peaks
    out = np.empty((5, x.size))
    for o in range(5):
        a = pk[max(o - 1, 0)]
        c = pk[min(o + 1, 4)]
        out[o] = fuzz.trimf(x, [a, pk[o], c])
    return out


def _centroid_piecewise_linear(
    x: NDArray[np.float64], mu: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Centroid of the piecewise-linear functions ``mu`` (K, U) sampled at ``x`` (U,)."""
    x1, x2 = x[:-1], x[1:]
    y1, y2 = mu[:, :-1], mu[:, 1:]
    dx = x2 - x1
    area = (0.5 * dx * (y1 + y2)).sum(axis=1)
    moment = (dx / 6.0 * (x1 * (2.0 * y1 + y2) + x2 * (y1 + 2.0 * y2))).sum(axis=1)
    return moment / area


def mamdani_alpha(s: ArrayLike, m: ArrayLike, sets: FuzzySets) -> NDArray[np.float64]:
    """Crisp ``alpha`` for normalized inputs ``s``, ``m`` (same shape), vectorized.

    Inputs are clipped to [0, 1].
    """
    s_arr = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    m_arr = np.clip(np.asarray(m, dtype=float), 0.0, 1.0)
    shape = np.broadcast(s_arr, m_arr).shape
    sv = np.broadcast_to(s_arr, shape).reshape(-1)
    mv = np.broadcast_to(m_arr, shape).reshape(-1)
    x = sets.universe
    mu_out = output_memberships(sets, x)  # (5, U)
    out = np.empty(sv.size)
    chunk = max(1, 200_000 // (5 * x.size))
    for start in range(0, sv.size, chunk):
        sl = slice(start, start + chunk)
        mc = input_memberships(sv[sl], sets.s_centers)  # (3, K)
        md = input_memberships(mv[sl], sets.m_centers)  # (3, K)
        act = np.zeros((5, mc.shape[1]))
        for j, row in enumerate(RULE_TABLE):
            for i, o in enumerate(row):
                np.maximum(act[o - 1], np.minimum(md[j], mc[i]), out=act[o - 1])
        agg = np.minimum(act[:, :, None], mu_out[:, None, :]).max(axis=0)  # (K, U)
        out[sl] = _centroid_piecewise_linear(x, agg)
    return out.reshape(shape)


def build_skfuzzy_system(sets: FuzzySets, grid_points: int = 101) -> Any:
    """The same inference with scikit-fuzzy's control API (a reference; slow per call).

    The input universes hold ``grid_points`` even samples plus every set breakpoint, so
    scikit-fuzzy's linear interpolation of the memberships is exact.

    Returns:
        A ``skfuzzy.control.ControlSystem`` with antecedents ``"s"``, ``"m"`` and the
        consequent ``"alpha"``; evaluate it with ``ControlSystemSimulation``.
    """
    from skfuzzy import control as ctrl  # networkx-backed, imported only when needed

    even = np.linspace(0.0, 1.0, grid_points)
    s_grid = np.union1d(even, sets.s_centers)
    m_grid = np.union1d(even, sets.m_centers)
    s = ctrl.Antecedent(s_grid, "s")
    m = ctrl.Antecedent(m_grid, "m")
    alpha = ctrl.Consequent(sets.universe, "alpha", defuzzify_method="centroid")
    for var, centers, prefix, grid in (
        (s, sets.s_centers, "C", s_grid),
        (m, sets.m_centers, "D", m_grid),
    ):
        mus = input_memberships(grid, centers)
        for k in range(3):
            var[f"{prefix}{k + 1}"] = mus[k]
    mu_out = output_memberships(sets)
    for o in range(5):
        alpha[f"O{o + 1}"] = mu_out[o]
    rules = [
        ctrl.Rule(m[f"D{j + 1}"] & s[f"C{i + 1}"], alpha[f"O{o}"])
        for j, row in enumerate(RULE_TABLE)
        for i, o in enumerate(row)
    ]
    return ctrl.ControlSystem(rules)


def axis_grid(centers: tuple[float, float, float], size: int) -> NDArray[np.float64]:
    """Grid over [0, 1] holding every breakpoint of the three sets, evenly filled between.

    The memberships are linear between breakpoints, so a grid through them keeps the
    interpolated surface close to the inference even when the cores are close together.
    """
    edges = sorted({0.0, *(float(c) for c in centers), 1.0})
    segs = [(a, b) for a, b in pairwise(edges) if b > a]
    per = max(2, (int(size) - 1) // len(segs) + 1)
    pts = np.concatenate([np.linspace(a, b, per)[:-1] for a, b in segs] + [np.array([1.0])])
    return pts


#: Environment variable naming the folder of the table cache ("" turns the file cache off).
CACHE_ENV = "IBVS_SIM_CACHE_DIR"
#: Version of the table's file format and computation (part of the cache key).
_TABLE_FORMAT = 1
_TABLES: dict[str, NDArray[np.float64]] = {}


def table_cache_dir() -> Path | None:
    """Folder of the cached tables: ``$IBVS_SIM_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/ibvs_sim`` (``~/.cache/ibvs_sim``); None when the variable is set
    empty (tables are then kept in memory only)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return Path(env).expanduser() if env.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ibvs_sim"


def table_key(sets: FuzzySets, s_grid: NDArray[np.float64], m_grid: NDArray[np.float64]) -> str:
    """The cache key of a table: a hash of the sets, the grids and scikit-fuzzy's version."""
    try:
        skfuzzy_version = metadata.version("scikit-fuzzy")
    except metadata.PackageNotFoundError:
        skfuzzy_version = "unknown"
    spec = {
        "format": _TABLE_FORMAT,
        "sets": asdict(sets),
        "s_grid": [float(v).hex() for v in s_grid],
        "m_grid": [float(v).hex() for v in m_grid],
        "scikit-fuzzy": skfuzzy_version,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:32]


def alpha_table(
    sets: FuzzySets, s_grid: NDArray[np.float64], m_grid: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``alpha`` (len(s_grid), len(m_grid)) of the inference on the grid, indexed [s, m]:
    from memory or the cache file when this definition was computed before, else
    computed (:func:`mamdani_alpha`) and stored. A copy the caller may keep."""
    key = table_key(sets, s_grid, m_grid)
    table = _TABLES.get(key)
    if table is None:
        table = _read_table(key, (s_grid.size, m_grid.size))
        if table is None:
            S, M = np.meshgrid(s_grid, m_grid, indexing="ij")
            table = mamdani_alpha(S, M, sets)
            _write_table(key, table)
        _TABLES[key] = table
    return table.copy()


def _read_table(key: str, shape: tuple[int, int]) -> NDArray[np.float64] | None:
    folder = table_cache_dir()
    if folder is None:
        return None
    try:
        table = np.load(folder / f"fuzzy_alpha_{key}.npy", allow_pickle=False)
    except (OSError, ValueError):
        return None
    if table.shape != shape or table.dtype != np.float64 or not np.isfinite(table).all():
        return None
    return table


def _write_table(key: str, table: NDArray[np.float64]) -> None:
    """Store a table (atomically: a reader sees a whole file or none); a folder that
    cannot be written leaves the table in memory only."""
    folder = table_cache_dir()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".npy.tmp")
        with os.fdopen(fd, "wb") as f:
            np.save(f, table, allow_pickle=False)
        os.replace(tmp, folder / f"fuzzy_alpha_{key}.npy")
    except OSError:
        return


class FuzzyAlphaTable:
    """Precomputed fuzzy surface ``alpha(s, m)`` with bilinear interpolation.

    Args:
        sets: Fuzzy set shapes.
        size: About this many grid points per axis over [0, 1] (see :func:`axis_grid`).
    """

    def __init__(self, sets: FuzzySets, size: int = 101) -> None:
        self.sets = sets
        self.s_grid = axis_grid(sets.s_centers, size)
        self.m_grid = axis_grid(sets.m_centers, size)
        #: Table (len(s_grid), len(m_grid)), indexed [s, m].
        self.table = alpha_table(sets, self.s_grid, self.m_grid)
        self._flat = self.table.reshape(-1).tolist()
        self._sg = self.s_grid.tolist()
        self._mg = self.m_grid.tolist()
        self._nm = len(self._mg)

    @classmethod
    def from_config(cls, config: ControllerConfig) -> FuzzyAlphaTable:
        """Table for the fuzzy settings of a controller configuration."""
        return cls(FuzzySets.from_config(config), config.fuzzy_table_size)

    def __call__(self, s: float, m: float) -> float:
        """``alpha`` at normalized inputs (clipped to [0, 1])."""
        sg, mg = self._sg, self._mg
        xs = 0.0 if s <= 0.0 else 1.0 if s >= 1.0 else s
        xm = 0.0 if m <= 0.0 else 1.0 if m >= 1.0 else m
        i = min(bisect_right(sg, xs), len(sg) - 1) - 1
        j = min(bisect_right(mg, xm), len(mg) - 1) - 1
        fs = (xs - sg[i]) / (sg[i + 1] - sg[i])
        fm = (xm - mg[j]) / (mg[j + 1] - mg[j])
        t = self._flat
        n = self._nm
        k = i * n + j
        a00, a01 = t[k], t[k + 1]
        a10, a11 = t[k + n], t[k + n + 1]
        return (1.0 - fs) * ((1.0 - fm) * a00 + fm * a01) + fs * ((1.0 - fm) * a10 + fm * a11)


class FuzzyScheduler:
    """Turns the predicted error level ``S(k)`` into ``alpha(k)`` through Eq. 22.

    Normalization: ``S_ref`` is the largest ``S`` seen since :meth:`reset` (at least
    ``s_floor_px``), the paper's range ``[0, max S(k)]``; ``s = S / S_ref`` and
    ``m = M m_time_s / S_ref`` with ``M(k) = |S(k) - S(k-1)| / Ts`` (``M = 0`` on the
    first step). Both are clipped to [0, 1].
    """

    def __init__(self, config: ControllerConfig, table: FuzzyAlphaTable | None = None) -> None:
        self.table = table if table is not None else FuzzyAlphaTable.from_config(config)
        self.Ts = float(config.Ts)
        self.s_floor = float(config.fuzzy_s_floor_px)
        self.m_time = float(config.fuzzy_m_time_s)
        self.reset()

    def reset(self) -> None:
        """Forget the reference and the previous ``S``."""
        self.s_ref = math.nan
        self.s_prev = math.nan

    def update(self, S: float) -> tuple[float, float, float, float]:
        """``(alpha, M, s_norm, m_norm)`` for the current ``S`` (px)."""
        if math.isnan(self.s_ref):
            self.s_ref = max(S, self.s_floor)
            M = 0.0
        else:
            self.s_ref = max(self.s_ref, S)
            M = abs(S - self.s_prev) / self.Ts
        self.s_prev = S
        s_n = S / self.s_ref
        m_n = M * self.m_time / self.s_ref
        return self.table(s_n, m_n), M, s_n, m_n

"""``ibvs-sim bench``: FAMPC against NMPC (or another controller) on the same problems (Sec. 4.4).

1. **Record**: one closed-loop run of a scenario (Test 1 by default) with FAMPC; every
   step where the controller got a usable measurement gives one problem: the features
   (4, 2) px and depths (4,) m it was given, the command in force before the step,
   ``u(k-1)`` (6,) (the previous step's command; zero at the first step), and the arm's
   state (Jacobian, joint velocities, manipulability: the joint-limit rows).
2. **Solve**: FAMPC then NMPC, or the controller given by ``--controller SPEC`` (each
   built once, before timing) solve ``n`` problems:
   problem ``i`` is recorded state ``i mod K`` (``K`` states), so when ``n > K`` the
   sequence is cycled, and both controllers are reset at the start of every cycle (warm
   starts and the fuzzy rate ``M`` then follow the recorded sequence as in a run). Before
   each solve the controller's previous command is set to the recorded ``u(k-1)``
   (through its ``set_applied``, which a controller needs here), so both controllers
   always answer exactly the same problem, whatever they commanded the step before.
   Controllers whose ``wants_arm`` is True get the recorded arm state.
   FAMPC solves the same problems once more without the arm's rows, which gives the
   cost of the joint constraints.
3. **Report**: per controller the mean, median, 99th percentile and largest wall time of
   one ``step()`` (everything the controller does for one period) in ms; the ratio of the
   means (and of the medians); how close the two commands are on the same problem
   and, for NMPC, how much more the FAMPC command costs in the NMPC's objective.

Command agreement is measured on the velocity change ``du = u - u(k-1)``, which both
controllers bound by ``a Ts`` per component: ``d = max_j |du_nmpc_j - du_fampc_j| / (a_j Ts)``
is 0 for identical commands and at most 2.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control import ControllerConfig, ServoController
from ibvs_sim.control.arm import ArmState
from ibvs_sim.control.guard import call_failed, check_output, checked_reset, is_outside
from ibvs_sim.control.protocol import wants_arm
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.paper import SOLVE_TIME_MS
from ibvs_sim.experiment.scenario import Scenario

#: The two controllers compared by default, in order (the first is the reference).
BENCH_CONTROLLERS = ("fampc", "nmpc")
#: FAMPC timed again without the arm's joint-limit rows.
FREE = "fampc_without_arm"


@dataclass(frozen=True)
class RecordedStates:
    """The problems of a recorded run.

    Attributes:
        features: Features given to the controller (K, 4, 2), px.
        depths: Depths given to the controller (K, 4), m.
        u_prev: Command in force before each step (K, 6), OpenCV camera frame.
        desired: Desired features (4, 2), px.
        scenario: Scenario name.
        oracle: Whether the run used exact projections instead of rendering.
        arms: The arm's state at each step (K,), or None (a free-flying camera).
        robot: The arm's name (None: not recorded).
    """

    features: NDArray[np.float64]
    depths: NDArray[np.float64]
    u_prev: NDArray[np.float64]
    desired: NDArray[np.float64]
    scenario: str
    oracle: bool
    arms: tuple[ArmState, ...] | None = None
    robot: str | None = None

    def __len__(self) -> int:
        return int(self.features.shape[0])


def record_states(
    scenario: Scenario,
    *,
    oracle: bool = True,
    duration_s: float | None = None,
    seed: int | None = None,
    controller: str = "fampc",
) -> RecordedStates:
    """Run the scenario once and keep every step with a usable measurement."""
    from ibvs_sim.experiment.runner import ServoLoop

    arms: list[ArmState] = []
    with ServoLoop(scenario, controller, oracle=oracle, seed=seed) as loop:
        tr = loop.run(duration_s, on_step=lambda lp, k: arms.append(lp.last_arm))
    u_prev = np.vstack([np.zeros((1, 6)), tr.twist_cmd[:-1]])
    ok = np.isfinite(tr.features).all(axis=(1, 2)) & np.isfinite(tr.depths).all(axis=1)
    return RecordedStates(
        features=tr.features[ok].copy(),
        depths=tr.depths[ok].copy(),
        u_prev=u_prev[ok].copy(),
        desired=np.asarray(tr.desired, dtype=float).copy(),
        scenario=scenario.name,
        oracle=bool(tr.meta["oracle"]),
        arms=tuple(a for a, keep in zip(arms, ok, strict=True) if keep),
        robot=scenario.robot.model,
    )


@dataclass
class BenchResult:
    """Per-solve records of a benchmark (``n`` solves per controller).

    Attributes:
        states: The recorded problems.
        index: Recorded state of each solve (n,).
        times_ms: Wall time of each solve (n,) per controller, ms.
        twists: Returned command of each solve (n, 6) per controller.
        statuses: Returned status of each solve (n,) per controller.
        alphas: Input weight of each solve (n,) per controller.
        cost_excess: Per solve (n,), how much more the FAMPC command costs than the NMPC
            command in the NMPC's own objective (nonlinear model, NMPC's alpha), relative
            to the latter: 0 when FAMPC found the nonlinear optimum too.
        du_max: Velocity-change bound per component (6,).
        twist_max: Speed bound per component (6,).
        names: The compared controllers' names, the reference (FAMPC) first; the
            agreement and the ratios compare the reference with the last one.
    """

    states: RecordedStates
    index: NDArray[np.int64]
    times_ms: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    twists: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    statuses: dict[str, NDArray[np.str_]] = field(default_factory=dict)
    alphas: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    cost_excess: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    du_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    twist_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    names: tuple[str, ...] = BENCH_CONTROLLERS

    @property
    def n(self) -> int:
        """Solves per controller."""
        return int(self.index.shape[0])

    @property
    def u_prev(self) -> NDArray[np.float64]:
        """Previous command given to each solve (n, 6)."""
        return self.states.u_prev[self.index]

    def agreement(self) -> NDArray[np.float64]:
        """``max_j |du_other_j - du_fampc_j| / (a_j Ts)`` per solve (n,), in [0, 2]."""
        a, b = (self.twists[name] for name in (self.names[0], self.names[-1]))
        return (np.abs(a - b) / self.du_max).max(axis=1)

    def summary(self) -> dict[str, Any]:
        """The ``bench --json`` object."""
        out: dict[str, Any] = {
            "scenario": self.states.scenario,
            "robot": self.states.robot,
            "oracle": self.states.oracle,
            "n": self.n,
            "states": len(self.states),
            "controllers": list(self.names),
        }
        for name in self.names:
            out[name] = {
                **time_stats(self.times_ms[name]),
                "ok": int(np.sum(self.statuses[name] == "ok")),
            }
        if FREE in self.times_ms:
            out[FREE] = time_stats(self.times_ms[FREE])
            ref = out[self.names[0]]["median_ms"]
            out["arm_rows_ms_median"] = ref - out[FREE]["median_ms"]
        f, m = (out[name] for name in (self.names[0], self.names[-1]))
        out["ratio_mean"] = m["mean_ms"] / f["mean_ms"]
        out["ratio_median"] = m["median_ms"] / f["median_ms"]
        d = self.agreement()
        a, b = (self.twists[name] for name in (self.names[0], self.names[-1]))
        diff = np.abs(a - b)
        out["agreement"] = {
            "median_du_diff": float(np.median(d)),
            "p95_du_diff": float(np.percentile(d, 95)),
            "max_du_diff": float(d.max()),
            "share_below_0.1": float(np.mean(d < 0.1)),
            "max_linear_diff_m_s": float(diff[:, :3].max()),
            "max_angular_diff_rad_s": float(diff[:, 3:].max()),
        }
        if self.cost_excess.size:
            out["agreement"].update(
                median_cost_excess=float(np.median(self.cost_excess)),
                p95_cost_excess=float(np.percentile(self.cost_excess, 95)),
                max_cost_excess=float(self.cost_excess.max()),
            )
        out["paper_ms"] = SOLVE_TIME_MS
        return out

    def save(self, path: str | Path) -> Path:
        """Write the per-solve records to a compressed ``.npz`` file."""
        path = Path(path)
        arrays: dict[str, Any] = {"index": self.index, "u_prev": self.u_prev}
        for name in self.names:
            key = name.replace("-", "_")
            arrays[f"{key}_times_ms"] = self.times_ms[name]
            arrays[f"{key}_twists"] = self.twists[name]
            arrays[f"{key}_statuses"] = self.statuses[name].astype(str)
            arrays[f"{key}_alphas"] = self.alphas[name]
        arrays["cost_excess"] = self.cost_excess
        arrays["du_max"], arrays["twist_max"] = self.du_max, self.twist_max
        np.savez_compressed(path, **arrays)
        return path


def time_stats(ms: NDArray[np.float64]) -> dict[str, float]:
    """Mean, median, 99th percentile (linear interpolation) and largest value (ms)."""
    ms = np.asarray(ms, dtype=float)
    return {
        "mean_ms": float(ms.mean()),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
    }


def solve_sequence(
    states: RecordedStates,
    n: int,
    controllers: dict[str, ServoController],
    config: ControllerConfig | None = None,
) -> BenchResult:
    """Time ``n`` solves of the recorded problems with each controller (see module docstring).

    Args:
        states: The recorded problems.
        n: Solves per controller.
        controllers: Two controllers by name, the reference (FAMPC) first; each needs
            ``set_applied`` (to be given the recorded previous command).
        config: The bounds' source (default: the first controller's ``config``).

    Raises:
        ConfigError: Bad ``n``, no state, or a controller without ``set_applied``.
    """
    if int(n) != n or n < 1:
        raise ConfigError(f"n={n!r} must be a positive integer")
    K = len(states)
    if K == 0:
        raise ConfigError("the recorded run has no usable states to solve")
    _check_settable(controllers)
    index = np.arange(int(n)) % K
    cfg = config if config is not None else next(iter(controllers.values())).config  # type: ignore[attr-defined]
    res = BenchResult(
        states=states,
        index=index,
        du_max=cfg.du_max,
        twist_max=cfg.twist_max,
        names=tuple(controllers),
    )
    runs = [(name, ctrl, True) for name, ctrl in controllers.items()]
    ref = controllers[res.names[0]]
    if states.arms is not None and wants_arm(ref):  # the reference again, without the arm
        runs.append((FREE, ref, False))
    for name, ctrl, with_arm in runs:
        give_arm = with_arm and states.arms is not None and wants_arm(ctrl)
        times = np.empty(n)
        twists = np.empty((n, 6))
        statuses = []
        alphas = np.empty(n)
        for i, j in enumerate(index):
            if j == 0:
                checked_reset(ctrl, name)
            # the same previous command for every controller (reset() would also clear
            # the warm start and the fuzzy memory, which must follow the sequence)
            ctrl.set_applied(states.u_prev[j])  # type: ignore[attr-defined]
            args = (states.features[j], states.depths[j], states.desired)
            try:  # only the call itself is timed; its result is checked after
                if give_arm:
                    t0 = time.perf_counter()
                    out = ctrl.step(*args, arm=states.arms[j])
                else:
                    t0 = time.perf_counter()
                    out = ctrl.step(*args)
                times[i] = time.perf_counter() - t0
            except Exception as exc:
                if not is_outside(ctrl):
                    raise
                raise call_failed(ctrl, name, "step()", exc) from exc
            out = check_output(out, ctrl, name)
            twists[i] = out.twist
            alphas[i] = out.alpha
            statuses.append(out.status)
        res.times_ms[name] = times * 1e3
        res.twists[name] = twists
        res.statuses[name] = np.array(statuses)
        res.alphas[name] = alphas
    other = controllers[res.names[-1]]
    if len(res.names) > 1 and callable(getattr(other, "objective", None)):
        # a controller that exposes its objective scores the reference's commands too
        res.cost_excess = _cost_excess(res, other)
    return res


def _check_settable(controllers: dict[str, ServoController]) -> None:
    """Refuse a controller that cannot be given the recorded previous command."""
    for name, ctrl in controllers.items():
        if not callable(getattr(ctrl, "set_applied", None)):
            raise ConfigError(
                f"controller {name!r} has no set_applied(twist), so the benchmark cannot give "
                "it the recorded previous command (subclass ibvs_sim.control.Controller)"
            )


def _cost_excess(res: BenchResult, nmpc: Any) -> NDArray[np.float64]:
    """Relative excess, in the last controller's objective (its ``objective``), of the
    reference's command over its own per solve."""
    st = res.states
    out = np.empty(res.n)
    for i, j in enumerate(res.index):
        args = (st.features[j], st.depths[j], st.u_prev[j])
        a = res.alphas[res.names[-1]][i]
        if not np.isfinite(a):
            out[i] = np.nan
            continue
        jn = nmpc.objective(*args, res.twists[res.names[-1]][i], st.desired, a)
        jf = nmpc.objective(*args, res.twists[res.names[0]][i], st.desired, a)
        out[i] = (jf - jn) / max(jn, 1e-12)
    return out


def run_bench(
    scenario: Scenario,
    n: int = 5000,
    *,
    oracle: bool = True,
    duration_s: float | None = None,
    seed: int | None = None,
    controller: str = "nmpc",
) -> BenchResult:
    """Record the scenario's states, then time FAMPC and ``controller`` (a spec) on them.

    Raises:
        ConfigError: A bad spec, or one with FAMPC's name (see :func:`solve_sequence`).
    """
    from ibvs_sim.control.resolve import check_controllers

    setup = (scenario.controller, scenario.intrinsics)
    factories = check_controllers(["fampc", controller], [setup])
    ctrls = {f.name: f.build(*setup) for f in factories}
    _check_settable(ctrls)  # before the recorded run
    states = record_states(scenario, oracle=oracle, duration_s=duration_s, seed=seed)
    return solve_sequence(states, n, ctrls, scenario.controller)


def _on(s: dict[str, Any]) -> str:
    """ "on the ROBOT " for a summary that names its arm (older saved ones do not)."""
    return f"on the {s['robot']} " if s.get("robot") else ""


def format_summary(s: dict[str, Any]) -> str:
    """Text table of a summary."""
    src = "exact projections" if s["oracle"] else "rendered features"
    lines = [
        f"{s['n']} solves per controller over {s['states']} states of a {s['scenario']} run "
        f"{_on(s)}({src}), ms per solve:",
        f"{'controller':<10} {'mean':>8} {'median':>8} {'p99':>8} {'max':>8} {'ok':>6}",
    ]
    names = s["controllers"]
    ref, other = names[0], names[-1]
    for name in names:
        r = s[name]
        lines.append(
            f"{name:<10} {r['mean_ms']:>8.3f} {r['median_ms']:>8.3f} {r['p99_ms']:>8.3f} "
            f"{r['max_ms']:>8.3f} {r['ok']:>6}"
        )
    if FREE in s:
        r = s[FREE]
        lines.append(
            f"{'(no arm)':<10} {r['mean_ms']:>8.3f} {r['median_ms']:>8.3f} {r['p99_ms']:>8.3f} "
            f"{r['max_ms']:>8.3f}    FAMPC without the joint-limit rows: they cost "
            f"{s['arm_rows_ms_median']:+.3f} ms at the median"
        )
    a = s["agreement"]
    paper = ""
    if other in SOLVE_TIME_MS and ref in SOLVE_TIME_MS:  # the paper measured both
        p_n, p_f = SOLVE_TIME_MS[other]["mean_ms"], SOLVE_TIME_MS[ref]["mean_ms"]
        paper = f" (paper: {p_n} / {p_f} ms = {p_n / p_f:.1f}x)"
    lines += [
        f"{other} / {ref}: mean {s['ratio_mean']:.1f}x, median {s['ratio_median']:.1f}x{paper}",
        f"command agreement, max |du_{other} - du_{ref}| / (a Ts) per solve: "
        f"median {a['median_du_diff']:.3f}, p95 {a['p95_du_diff']:.3f}, max {a['max_du_diff']:.3f}"
        f"; below 0.1 in {100 * a['share_below_0.1']:.1f} % of the solves",
    ]
    if "median_cost_excess" in a:
        lines.append(
            f"extra {other} cost of the {ref} command (relative): "
            f"median {a['median_cost_excess']:.2e}, p95 {a['p95_cost_excess']:.2e}, "
            f"max {a['max_cost_excess']:.2e}"
        )
    return "\n".join(lines)


__all__ = [
    "BENCH_CONTROLLERS",
    "BenchResult",
    "RecordedStates",
    "record_states",
    "run_bench",
    "solve_sequence",
    "time_stats",
]

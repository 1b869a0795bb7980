"""``ibvs-sim bench loop``: where a control period's time goes, beside the physics alone.

1. **Run**: the scenario's closed loop (oracle features unless ``rendered``) with a
   :class:`~ibvs_sim.utils.loop_timer.LoopTimer` attached, ``repeat`` times (the first
   run is a warm-up and is not counted unless it is the only one); each period's wall time
   per stage (features, arm, controller, IK, physics, bookkeeping) is kept.
2. **Floor**: the same plant, reset to the run's start, holds the run's joint velocities
   period by period with nothing else around it (the velocity servo and MuJoCo only):
   what a period costs at the least.
3. **Report**: per stage and for the whole period the median, 90th and 99th percentiles
   and mean in ms; the real-time factor (period over the mean total) of the loop and of
   the floor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.utils.loop_timer import STAGES, LoopTimer

#: The percentiles reported, with their keys.
PERCENTILES = (("median_ms", 50.0), ("p90_ms", 90.0), ("p99_ms", 99.0))


@dataclass(frozen=True)
class LoopBench:
    """The timed periods of a loop and of its physics alone.

    Attributes:
        scenario: Scenario name.
        controller: Controller name.
        oracle: Exact features (True) or rendered ones.
        Ts: Control period (s).
        stages: Seconds per stage (periods, len(STAGES)) over every counted run.
        floor: Seconds of the physics alone per period (periods,).
        runs: Number of runs counted.
        robot: The arm's name.
    """

    scenario: str
    controller: str
    oracle: bool
    Ts: float
    stages: NDArray[np.float64]
    floor: NDArray[np.float64]
    runs: int
    robot: str

    def summary(self) -> dict[str, Any]:
        """JSON-ready statistics (ms) per stage, for the whole period and the floor."""
        total = self.stages.sum(axis=1)
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "robot": self.robot,
            "controller": self.controller,
            "oracle": self.oracle,
            "Ts": self.Ts,
            "runs": self.runs,
            "periods": int(self.stages.shape[0]),
            "stages": {name: _stats(self.stages[:, i]) for i, name in enumerate(STAGES)},
            "total": _stats(total),
            "floor": _stats(self.floor),
        }
        out["real_time_factor"] = _rtf(self.Ts, total)
        out["floor_real_time_factor"] = _rtf(self.Ts, self.floor)
        return out


def _stats(seconds: NDArray[np.float64]) -> dict[str, float]:
    ms = 1e3 * np.asarray(seconds, dtype=float)
    out = {key: float(np.percentile(ms, p)) for key, p in PERCENTILES}
    out["mean_ms"] = float(ms.mean())
    return out


def _rtf(Ts: float, seconds: NDArray[np.float64]) -> float:
    mean = float(np.mean(seconds))
    return Ts / mean if mean > 0 else float("inf")


def run_loop_bench(
    scenario: Scenario,
    controller: str = "fampc",
    *,
    oracle: bool = True,
    duration_s: float | None = None,
    repeat: int = 3,
) -> LoopBench:
    """Time ``repeat`` runs of the loop (the first a warm-up when ``repeat`` > 1) and the
    physics alone under the last run's joint velocities (see the module docstring)."""
    with ServoLoop(scenario, controller, oracle=oracle) as loop:
        timer = LoopTimer()
        loop.timer = timer
        tables = []
        tr = None
        for i in range(max(1, int(repeat))):
            timer.clear()
            tr = loop.run(duration_s)
            if i > 0 or repeat <= 1:
                tables.append(timer.table())
        loop.timer = None
        assert tr is not None
        floor = physics_floor(loop, np.asarray(tr.qdot, dtype=float))
        return LoopBench(
            scenario=scenario.name,
            controller=loop.controller_name,
            oracle=loop.oracle,
            Ts=loop.Ts,
            stages=np.concatenate(tables),
            floor=floor,
            runs=len(tables),
            robot=scenario.robot.model,
        )


def physics_floor(loop: ServoLoop, qdot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Seconds per period (len(qdot),) of the loop's servo holding ``qdot`` (periods, n)
    rad/s period by period from the loop's start, nothing else around it."""
    loop.reset()
    servo = loop.plant.servo
    out = np.empty(len(qdot))
    clock = time.perf_counter
    for k, qd in enumerate(qdot):
        t0 = clock()
        servo.step(qd, loop.Ts)
        out[k] = clock() - t0
    loop.reset()
    return out


def format_loop_summary(s: dict[str, Any]) -> str:
    """The summary as a text table."""
    src = "oracle" if s["oracle"] else "rendered"
    lines = [
        f"{s['scenario']} on the {s['robot']}, {s['controller']}, {src} features: "
        f"{s['periods']} periods of "
        f"{1e3 * s['Ts']:g} ms over {s['runs']} run(s)",
        f"{'stage':<12} {'median':>8} {'p90':>8} {'p99':>8} {'mean':>8}  ms per period",
    ]

    def row(name: str, st: dict[str, float]) -> str:
        return (
            f"{name:<12} {st['median_ms']:8.3f} {st['p90_ms']:8.3f} "
            f"{st['p99_ms']:8.3f} {st['mean_ms']:8.3f}"
        )

    lines += [row(name, st) for name, st in s["stages"].items()]
    lines.append(row("total", s["total"]))
    lines.append(row("floor", s["floor"]) + "  (the physics alone)")
    lines.append(
        f"real-time factor {s['real_time_factor']:.1f} "
        f"(the physics alone: {s['floor_real_time_factor']:.1f})"
    )
    return "\n".join(lines)


__all__ = ["LoopBench", "format_loop_summary", "physics_floor", "run_loop_bench"]

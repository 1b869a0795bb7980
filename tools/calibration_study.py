"""Summarize the calibration sweeps: per controller and error, converged and inside the bounds.

Reads the ``results.parquet`` of the four calibration sweeps (``ibvs-sim sweep calib_focal``,
``calib_principal``, ``calib_handeye_rot``, ``calib_handeye_xyz``) and prints, per error
kind and controller, which errors converged (final error < 1 px) and which also passed the
suite's bound checks on the true camera (no stall, inside the image bounds, measured speed
within 1.02x and acceleration within 1.15x the bounds, :func:`ibvs_sim.studies.suite.passes`),
with the largest error on each side of zero up to which every run passed. Writes a figure
(error vs passed, per controller).

    python tools/calibration_study.py --sweeps /tmp/sweeps [--markdown] [--figure OUT.png]

``--sweeps DIR`` holds ``sweep_<name>/results.parquet`` (the sweeps' ``--out``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from ibvs_sim.studies.suite import passes, row_from_metrics

#: Sweep -> (grid column, label, unit, the error's size from a grid value).
KINDS: dict[str, tuple[str, str, str, Any]] = {
    "calib_focal": (
        "calibration.intrinsics_scale",
        "fx, fy error",
        "%",
        lambda v: 100 * (v[0] - 1),
    ),
    "calib_principal": ("calibration.principal_offset_px", "principal point", "px", lambda v: v[0]),
    "calib_handeye_rot": (
        "calibration.hand_eye_rpy_deg",
        "hand-eye rotation",
        "deg",
        lambda v: math.sqrt(3) * v[0],
    ),
    "calib_handeye_xyz": (
        "calibration.hand_eye_xyz_m",
        "hand-eye translation",
        "cm",
        lambda v: 100 * math.sqrt(3) * v[0],
    ),
}
CONTROLLERS = ("fampc", "mpc-l", "mpc-h", "nmpc", "ibvs")
#: The built-in scenarios' bounds (v_max, w_max, a_lin_max, a_ang_max).
BOUNDS = (0.3, 0.3, 0.6, 0.6)


def _row(r: dict[str, Any]) -> dict[str, Any]:
    return row_from_metrics(
        task=r["scenario"],
        controller=r["controller"],
        final_error_px=r["final_error_px"] if r["error"] is None else math.nan,
        settle_s=r["settle_s"],
        violation_px=r["visibility_violation_px"],
        speeds=(r["max_linear_speed"], r["max_angular_speed"]),
        accels=(r["max_linear_accel"], r["max_angular_accel"]),
        bounds=BOUNDS,
        stall=r["stalled"],
    )


def summarize(sweeps: Path) -> dict[str, dict[str, list[tuple[float, bool, bool, float]]]]:
    """Per sweep and controller: (error, all converged, all passed, largest speed ratio)."""
    out: dict[str, dict[str, list[tuple[float, bool, bool, float]]]] = {}
    for name, (col, _, _, size) in KINDS.items():
        path = sweeps / f"sweep_{name}" / "results.parquet"
        if not path.exists():
            continue
        rows = pq.read_table(path).to_pylist()
        per: dict[str, dict[float, list[dict[str, Any]]]] = {}
        for r in rows:
            v = json.loads(r[col]) if isinstance(r[col], str) else r[col]
            e = round(float(size(v)), 6)
            per.setdefault(r["controller"], {}).setdefault(e, []).append(_row(r))
        out[name] = {
            c: [
                (
                    e,
                    all(x["converged"] for x in xs),
                    all(passes(x) for x in xs),
                    max(max(x["speed_ratio_linear"], x["speed_ratio_angular"]) for x in xs),
                )
                for e, xs in sorted(per[c].items())
            ]
            for c in CONTROLLERS
            if c in per
        }
    return out


def largest_passing(cells: list[tuple[float, bool, bool, float]], sign: int, k: int) -> float:
    """The largest |error| on one side of zero up to which every cell's flag ``k`` held."""
    best = 0.0
    for e, *flags in sorted((c for c in cells if sign * c[0] >= 0), key=lambda c: abs(c[0])):
        if not flags[k - 1]:
            break
        best = e
    return best


def _span(cells: list[tuple[float, bool, bool, float]], k: int, unit: str) -> str:
    """The range of errors around zero up to which flag ``k`` held in every cell."""
    hi = largest_passing(cells, +1, k)
    if not any(e < 0 for e, *_ in cells):
        return f"{hi:.3g} {unit}"
    return f"{largest_passing(cells, -1, k):+.3g} .. {hi:+.3g} {unit}"


def markdown(summary: dict[str, dict[str, list[tuple[float, bool, bool, float]]]]) -> str:
    """The table: per error kind and controller, the largest error converged / passed."""
    lines = [
        "| error | controller | converged (every run) up to | inside the bounds up to | "
        "largest speed / bound |",
        "|---|---|---|---|---|",
    ]
    for name, per in summary.items():
        _, label, unit, _ = KINDS[name]
        for c, cells in per.items():
            worst = max(r for *_, r in cells)
            a, b = _span(cells, 1, unit), _span(cells, 2, unit)
            lines.append(f"| {label} | {c} | {a} | {b} | {worst:.3f} |")
    return "\n".join(lines)


def figure(summary: dict[str, dict[str, list[tuple[float, bool, bool, float]]]], out: Path) -> None:
    """One panel per error kind: per controller, converged (hollow) and passed (filled)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summary), figsize=(3.2 * len(summary), 2.8), squeeze=False)
    for ax, (name, per) in zip(axes[0], summary.items(), strict=True):
        _, label, unit, _ = KINDS[name]
        for i, cells in enumerate(per.values()):
            e = np.array([x[0] for x in cells])
            conv = np.array([x[1] for x in cells])
            ok = np.array([x[2] for x in cells])
            ax.scatter(e[conv], np.full(conv.sum(), i), facecolors="none", edgecolors="C0", s=60)
            ax.scatter(e[ok], np.full(ok.sum(), i), color="C0", s=24)
            bad = ~conv
            ax.scatter(e[bad], np.full(bad.sum(), i), marker="x", color="C3", s=30)
        ax.set_yticks(range(len(per)), list(per))
        ax.set_xlabel(f"{label} ({unit})")
        ax.grid(alpha=0.3)
    fig.suptitle(
        "filled: converged inside the bounds; hollow: converged; x: not converged", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sweeps", type=Path, required=True, help="folder of sweep_<name>/ outputs")
    p.add_argument("--markdown", action="store_true", help="print the table as markdown")
    p.add_argument("--figure", type=Path, help="write the figure here (PNG)")
    a = p.parse_args()
    s = summarize(a.sweeps)
    if a.markdown:
        print(markdown(s))
    else:
        for name, per in s.items():
            for c, cells in per.items():
                print(name, c, [(e, conv, ok, round(r, 3)) for e, conv, ok, r in cells])
    if a.figure:
        figure(s, a.figure)


if __name__ == "__main__":
    main()

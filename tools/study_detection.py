"""Detection rate and corner error against camera speed, exposure and rolling shutter,
for each detector backend (:mod:`ibvs_sim.experiment.detection_study`).

    python tools/study_detection.py [--views 24] [--seed 0] [--out study.json]
        [--figure docs/img/detection_motion.png] [--speeds 0 0.05 0.1 0.2 0.3]
        [--exposures 0.002 0.008 0.02] [--readouts 0 0.015] [--backends opencv apriltag3]
    python tools/study_detection.py --replot study.json --figure docs/img/detection_motion.png

Writes the results as JSON (``--out``), the figure (``--figure``) and prints a Markdown
table and the worst cases. A progress bar runs on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import ibvs_sim  # noqa: F401  (selects the EGL backend)

# isort: split
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.detection_study import StudyConfig, run_study, table
from ibvs_sim.plots.detection_study import figure
from ibvs_sim.utils.progress import ProgressBar


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = StudyConfig()
    ap.add_argument("--views", type=int, default=d.views)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--speeds", type=float, nargs="+", default=list(d.speeds))
    ap.add_argument("--exposures", type=float, nargs="+", default=list(d.exposures_s))
    ap.add_argument("--readouts", type=float, nargs="+", default=list(d.readouts_s))
    ap.add_argument("--backends", nargs="+", default=list(d.backends))
    ap.add_argument("--out", default=None, help="JSON results file")
    ap.add_argument("--figure", default=None, help="figure file (PNG)")
    ap.add_argument(
        "--replot", default=None, metavar="JSON", help="draw the figure of a results file"
    )
    args = ap.parse_args()
    if args.replot:
        with open(args.replot) as f:
            results = json.load(f)
        figure(results, args.figure or "detection_motion.png")
        print(table(results))
        return 0
    try:
        config = StudyConfig(
            views=args.views,
            seed=args.seed,
            speeds=tuple(args.speeds),
            exposures_s=tuple(args.exposures),
            readouts_s=tuple(args.readouts),
            backends=tuple(args.backends),
        )
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t = time.perf_counter()
    results = run_study(config, ProgressBar("detection study", unit="frame", lines=True))
    results["elapsed_s"] = time.perf_counter() - t
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)
    if args.figure:
        figure(results, args.figure)
    print(table(results))
    print(f"\n{results['miss_count']} frames without a detection; worst cases:")
    for w in results["worst"]:
        print(
            f"  {w['backend']:9s} view {w['view']:3d} exposure {1e3 * w['exposure_s']:g} ms "
            f"readout {1e3 * w['readout_s']:g} ms speed {w['speed']:g}: "
            f"{w['mean_error_px']:.3f} px (dist {w['dist_m']:.2f} m, tilt {w['tilt_deg']:.0f} deg)"
        )
    for m in results["misses"]:
        print(
            f"  miss: {m['backend']:9s} view {m['view']:3d} exposure {1e3 * m['exposure_s']:g} ms"
            f" readout {1e3 * m['readout_s']:g} ms speed {m['speed']:g}: {m['status']} "
            f"({m['detail']})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

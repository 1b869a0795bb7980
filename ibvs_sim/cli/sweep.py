"""``ibvs-sim sweep SPEC``: a Monte Carlo study on Dask (see :mod:`ibvs_sim.sweep.run`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args
from ibvs_sim.core.errors import ConfigError

HELP = """\
Run every episode of a sweep spec (scenarios x random initial poses x noise seeds x
controllers) on dask.distributed, one task per episode. A first line on stderr says how
many episodes run on how many workers; progress follows (a bar on a terminal, a line per
tenth of the episodes otherwise). Rows stream into OUT/episodes/ as episodes finish; a
rerun skips finished ones. At the end OUT/results.parquet holds every row, a summary is
printed and its figures are written to OUT/figures/.
SPEC is a TOML file or a built-in name ('ibvs-sim scenarios --show NAME' prints one):"""


def _builtin_specs() -> str:
    """The built-in specs, one ``  name  description`` line each (read without importing
    the sweep machinery)."""
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.utils.resources import scenarios_dir
    from ibvs_sim.utils.toml_files import builtin_tomls, parse_toml, read_text

    lines = []
    specs = builtin_tomls(scenarios_dir() / "sweeps")
    width = max((len(n) for n in specs), default=0)
    for name, path in specs.items():
        try:
            raw = parse_toml(read_text(path, "sweep spec", ConfigError), str(path), ConfigError)
            desc = str(raw.get("description", ""))
        except ConfigError:
            desc = ""
        lines.append(f"  {name:<{width}}  {desc}".rstrip())
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser(
        "sweep", help="Monte Carlo study on Dask (scenarios x poses x seeds x controllers)"
    )
    p.description = f"{HELP}\n{_builtin_specs()}"
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("spec", metavar="SPEC", help="sweep spec TOML or built-in name (see above)")
    where = p.add_mutually_exclusive_group()
    cli_args.add_workers(where, "worker processes of a local Dask cluster (default: the CPU count)")
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="use a running Dask cluster, e.g. tcp://10.0.0.1:8786",
    )
    cli_args.add_output_dir(p, "--out", "results folder (default: sweep_<name>)")
    p.add_argument("--no-plots", action="store_true", help="do not write the summary figures")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_sweep)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ibvs_sim.sweep.run import run_sweep
    from ibvs_sim.sweep.spec import load_sweep_spec
    from ibvs_sim.sweep.summary import format_summary, save_summary_figures, summarize

    spec = load_sweep_spec(args.spec)
    out = Path(args.out) if args.out else Path(f"sweep_{spec.name}")
    if not args.out:  # the default folder is checked as --out is, before any work
        try:
            cli_args.output_dir(str(out))
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"default results folder: {exc} (give --out DIR)") from None
    res = run_sweep(
        spec,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        announce=lambda line: sys.stderr.write(f"ibvs-sim: {line}\n"),
    )
    summary = summarize(res.table)
    figures = (
        []
        if args.no_plots or res.table.num_rows == 0
        else save_summary_figures(res.table, out / "figures")
    )
    for eid, err in res.failures.items():
        sys.stderr.write(f"ibvs-sim: episode {eid} failed: {err}\n")
    if res.failures:
        sys.stderr.write(
            f"ibvs-sim: error: {len(res.failures)} of {spec.n_episodes} episodes failed; "
            f"the finished rows are kept, rerun to retry the rest\n"
        )
    if args.json:
        info = {
            "sweep": spec.name,
            "out": str(out),
            "table": str(res.path),
            "episodes": spec.n_episodes,
            "rows": res.table.num_rows,
            "ran": res.ran,
            "skipped": res.skipped,
            "failed": len(res.failures),
            "figures": [str(f) for f in figures],
            "summary": summary,
        }
        print(json.dumps(_clean(info)))
    else:
        print(
            f"sweep {spec.name}: {res.table.num_rows}/{spec.n_episodes} rows "
            f"({res.ran} run now, {res.skipped} already finished) -> {res.path}"
        )
        print(format_summary(summary))
        if figures:
            print(f"figures: {out / 'figures'}")
    return 1 if res.failures else 0

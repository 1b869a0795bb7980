"""Run the same episodes in two checkouts and check that their trajectories are bit-identical.

Each checkout runs the episodes with its own virtual environment (``CHECKOUT/.venv``, the
package installed there with ``pip install -e .``), in one worker process per checkout;
every array of every :class:`~ibvs_sim.experiment.trajectory.Trajectory` is then compared
with ``np.array_equal`` (NaNs equal), except the controller's wall-clock ``solve_time_s``,
and the first difference of each case is reported. A case is a JSON object::

    {"scenario": "test1", "controller": "fampc", "oracle": true, "duration": 2.0,
     "sensor": {"drop_probability": 0.15, "latency_steps": 2}, "seed": null,
     "path": "plain" | "record" | "video" | "faults" | "sequential",
     "faults": [{"kind": "occlusion", "start_s": 0.4, "end_s": 0.8}]}

``path`` picks the way the episode runs: ``run_scenario`` (``plain``), with a rerun
recording (``record``: the trajectory read back from the ``.rrd`` file is compared too),
with a video (``video``: its decoded frames are compared too), with scripted faults
(``faults``), or with rendering ahead turned off (``sequential``).

    python tools/compare_trajectories.py --ref /work/ref-35b5f5e [--cases all|quick|FILE.json]
        [--cache DIR] [--json OUT.json]
    python tools/compare_trajectories.py --ref /work/ref-35b5f5e --timing [--repeat 3]

A reference checkout: ``git worktree add /work/ref-35b5f5e 35b5f5e`` and a venv in it.
``--cache DIR`` keeps the reference's trajectories between calls (keyed by the case and the
reference commit). ``--timing`` measures the loop's cost per step instead (the loop's own
wall time of ``ibvs-sim run test1 --json``, oracle and rendered, best of ``--repeat``,
both checkouts interleaved).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("fampc", "mpc-l", "mpc-h", "nmpc", "ibvs")
#: Arrays that hold wall-clock times, not results.
SKIP = {"solve_time_s"}
#: Step fields added after older references: compared where both have them.
ADDED = {"frame_time_s", "frame_age_s"}
#: Sensor variants: noise, drops, and latencies 0 and 2 (the scenarios' own is 1).
NOISY = {"pixel_noise_px": 0.5, "depth_noise_k_per_m": 0.01, "drop_probability": 0.15}


def _scenarios(root: Path) -> list[str]:
    names = [p.stem for p in sorted((root / "scenarios").glob("*.toml"))]
    names += [str(p.relative_to(root)) for p in sorted((root / "scenarios/suite").glob("*.toml"))]
    return names


def cases_all(root: Path) -> list[dict[str, Any]]:
    """Every built-in scenario with every controller (oracle, full length), the sensor
    variants (oracle and rendered), rendered runs of every scenario, and the recording,
    video, fault and sequential paths."""
    out: list[dict[str, Any]] = []
    scenarios = _scenarios(root)
    for sc in scenarios:
        for c in CONTROLLERS:
            out.append({"scenario": sc, "controller": c, "oracle": True})
    for sc in ("test1", "moving", "visibility", "scenarios/suite/near_left.toml"):
        for lat in (0, 2):
            for c in CONTROLLERS:
                sensor = {**NOISY, "latency_steps": lat}
                out.append({"scenario": sc, "controller": c, "oracle": True, "sensor": sensor})
                dur = 1.0 if c == "nmpc" else 2.0
                out.append(
                    {
                        "scenario": sc,
                        "controller": c,
                        "oracle": False,
                        "duration": dur,
                        "sensor": sensor,
                    }
                )
    for sc in scenarios:  # rendered, the scenario's own sensor (latency 1: renders ahead)
        out.append({"scenario": sc, "controller": "fampc", "oracle": False, "duration": 1.5})
    for c in ("mpc-l", "mpc-h", "nmpc", "ibvs"):
        out.append({"scenario": "test2", "controller": c, "oracle": False, "duration": 1.5})
    out += cases_paths()
    return out


def cases_paths() -> list[dict[str, Any]]:
    """The recording, video, fault and sequential paths, oracle and rendered."""
    faults = [
        {"kind": "occlusion", "start_s": 0.2, "end_s": 0.4},
        {"kind": "nan_depth", "start_s": 0.5, "end_s": 0.6},
        {"kind": "zero_depth", "start_s": 0.7, "end_s": 0.8},
        {"kind": "tag_shift", "start_s": 0.9, "end_s": 1.2, "shift_m": [0.03, -0.02, 0.0]},
        {"kind": "qp_failure", "start_s": 1.3, "end_s": 1.4},
    ]
    out: list[dict[str, Any]] = []
    for oracle in (True, False):
        for lat in (0, 1, 2):
            sensor = {**NOISY, "latency_steps": lat}
            base = {"scenario": "test1", "controller": "fampc", "oracle": oracle, "duration": 1.6}
            out.append({**base, "sensor": sensor, "path": "record"})
            out.append({**base, "sensor": sensor, "path": "video", "duration": 0.8})
            out.append({**base, "sensor": sensor, "path": "faults", "faults": faults})
            out.append({**base, "sensor": sensor, "path": "sequential"})
        out.append(
            {
                "scenario": "moving",
                "controller": "nmpc",
                "oracle": oracle,
                "duration": 1.6,
                "sensor": {**NOISY, "latency_steps": 2},
                "path": "faults",
                "faults": faults,
            }
        )
    return out


def cases_quick(root: Path) -> list[dict[str, Any]]:
    """A few minutes' worth: test1 and moving with every controller, the paths."""
    out = []
    for sc in ("test1", "moving"):
        for c in CONTROLLERS:
            out.append({"scenario": sc, "controller": c, "oracle": True, "duration": 3.0})
            sensor = {**NOISY, "latency_steps": 2}
            rendered = {"scenario": sc, "controller": c, "oracle": False, "duration": 1.0}
            out.append({**rendered, "sensor": sensor})
    return out + cases_paths()


# ----------------------------------------------------------------------------- worker


def _load(case: dict[str, Any]) -> Any:
    import dataclasses

    from ibvs_sim.experiment.scenario import load_scenario

    sc = load_scenario(case["scenario"])
    if case.get("sensor"):
        sc = sc.replace(sensor=dataclasses.replace(sc.sensor, **case["sensor"]))
    return sc


def _run_case(case: dict[str, Any], out: Path, tmp: Path) -> dict[str, Any]:
    """Run one case in this process's checkout; write its arrays to ``out`` (.npz)."""
    from ibvs_sim.experiment.runner import ServoLoop, run_scenario

    sc = _load(case)
    path = case.get("path", "plain")
    kw = {"oracle": case.get("oracle"), "seed": case.get("seed")}
    dur = case.get("duration")
    extra: dict[str, np.ndarray] = {}
    if path == "plain":
        tr = run_scenario(sc, case["controller"], duration_s=dur, **kw)
    elif path == "sequential":
        tr = run_scenario(sc, case["controller"], duration_s=dur, render_ahead=False, **kw)
    elif path == "faults":
        from ibvs_sim.experiment.faults import Fault, inject_faults

        faults = [
            Fault(**{**f, "shift_m": tuple(f.get("shift_m", (0, 0, 0)))}) for f in case["faults"]
        ]
        with ServoLoop(sc, case["controller"], **kw) as loop:
            inject_faults(loop, faults)
            tr = loop.run(dur)
    elif path == "record":
        from ibvs_sim.record.recording import Recording
        from ibvs_sim.record.replay import read_recording

        rrd = tmp / "episode.rrd"
        with (
            ServoLoop(sc, case["controller"], **kw) as loop,
            Recording(rrd, [loop.controller_name]) as rec,
        ):
            tr = rec.record(loop, dur)
        ep = read_recording(rrd).episodes[case["controller"]]
        for name in _fields(ep.trajectory):
            extra[f"recorded.{name}"] = np.asarray(getattr(ep.trajectory, name))
    elif path == "video":
        import imageio.v3 as iio

        from ibvs_sim.studies.episode import _run_loop
        from ibvs_sim.utils.progress import ProgressBar
        from ibvs_sim.video.writer import VideoComposer

        mp4 = tmp / "episode.mp4"
        with (
            ServoLoop(sc, case["controller"], **kw) as loop,
            VideoComposer(mp4, [loop.controller_name], fps=25.0) as composer,
        ):
            tr = _run_loop(loop, dur, ProgressBar("", enabled=False), None, composer)
        frames = np.ascontiguousarray(iio.imread(mp4))
        digest = hashlib.sha256(frames.tobytes()).digest()
        extra["video.frames_sha256"] = np.frombuffer(digest, dtype=np.uint8)
        extra["video.shape"] = np.asarray(frames.shape)
    else:
        raise SystemExit(f"unknown path {path!r}")
    arrays = {name: np.asarray(getattr(tr, name)) for name in _fields(tr)}
    np.savez(out, **arrays, **extra)
    return {"steps": len(tr.t), "wall_time_s": float(tr.meta.get("wall_time_s", np.nan))}


def _fields(tr: Any) -> list[str]:
    from dataclasses import fields

    return [f.name for f in fields(tr) if f.name != "meta"]


def worker(spec_path: Path) -> None:
    """Run the cases listed in ``spec_path`` ({"cases": [...], "out": [...]}), one line each."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    spec = json.loads(spec_path.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        for case, out in zip(spec["cases"], spec["out"], strict=True):
            try:
                info = _run_case(case, Path(out), Path(tmp))
                print(json.dumps({"out": out, **info}), flush=True)
            except Exception as exc:  # reported per case; the others still run
                print(json.dumps({"out": out, "error": f"{type(exc).__name__}: {exc}"}), flush=True)


# ----------------------------------------------------------------------------- driver


def _python(checkout: Path) -> str:
    py = checkout / ".venv/bin/python"
    if not py.exists():
        raise SystemExit(f"{checkout}: no .venv/bin/python (create a venv, pip install -e .)")
    return str(py)


def _commit(checkout: Path) -> str:
    return subprocess.run(
        ["git", "-C", str(checkout), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()


def _key(case: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(case, sort_keys=True).encode()).hexdigest()[:16]


def run_checkout(checkout: Path, cases: list[dict[str, Any]], outdir: Path) -> dict[str, dict]:
    """Run ``cases`` in ``checkout`` (skipping those already in ``outdir``); infos by key."""
    outdir.mkdir(parents=True, exist_ok=True)
    todo = [c for c in cases if not (outdir / f"{_key(c)}.npz").exists()]
    infos: dict[str, dict] = {}
    if todo:
        spec = outdir / "spec.json"
        outs = [str(outdir / f"{_key(c)}.npz") for c in todo]
        spec.write_text(json.dumps({"cases": todo, "out": outs}))
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        env.pop("PYTHONPATH", None)
        proc = subprocess.Popen(
            [_python(checkout), str(Path(__file__).resolve()), "--worker", str(spec)],
            cwd=str(checkout),
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout is not None
        for i, line in enumerate(proc.stdout, 1):
            info = json.loads(line)
            key = Path(info["out"]).stem
            infos[key] = info
            status = info.get("error", f"{info.get('steps')} steps")
            print(f"  [{checkout.name} {i}/{len(todo)}] {key}: {status}", file=sys.stderr)
        proc.wait()
    return infos


def first_difference(a: Path, b: Path) -> str | None:
    """None when every array of the two files is equal (NaNs equal), else the first one that
    differs: its name, the first index and both values."""
    with np.load(a) as x, np.load(b) as y:
        names = sorted(set(x.files) | set(y.files))
        for name in names:
            if name.split(".")[-1] in SKIP:
                continue
            if name.split(".")[-1] in ADDED and (name not in x.files) != (name not in y.files):
                continue
            if name not in x.files or name not in y.files:
                return f"{name}: only in {'reference' if name in x.files else 'this checkout'}"
            u, v = x[name], y[name]
            if u.shape != v.shape or u.dtype.kind != v.dtype.kind:
                return f"{name}: shape/dtype {u.shape} {u.dtype} vs {v.shape} {v.dtype}"
            nan = u.dtype.kind in "fc"
            if not np.array_equal(u, v, equal_nan=nan):
                neq = ~((u == v) | (np.isnan(u) & np.isnan(v))) if nan else u != v
                idx = tuple(int(i[0]) for i in np.nonzero(neq))
                return f"{name}{list(idx)}: {u[idx]!r} vs {v[idx]!r}"
    return None


def compare(ref: Path, new: Path, cases: list[dict[str, Any]], cache: Path | None) -> dict:
    ref_dir = (cache or Path(tempfile.mkdtemp())) / _commit(ref)[:12]
    with tempfile.TemporaryDirectory() as tmp:
        print(f"reference {ref} ({_commit(ref)[:7]}): {len(cases)} cases", file=sys.stderr)
        ref_info = run_checkout(ref, cases, ref_dir)
        print(f"this checkout {new}: {len(cases)} cases", file=sys.stderr)
        new_info = run_checkout(new, cases, Path(tmp))
        rows = []
        for c in cases:
            k = _key(c)
            err = ref_info.get(k, {}).get("error") or new_info.get(k, {}).get("error")
            a, b = ref_dir / f"{k}.npz", Path(tmp) / f"{k}.npz"
            if err or not a.exists() or not b.exists():
                diff = f"error: {err}"
            else:
                diff = first_difference(a, b)
            rows.append({"case": c, "key": k, "difference": diff})
    return {
        "reference": str(ref),
        "reference_commit": _commit(ref),
        "checkout": str(new),
        "checkout_commit": _commit(new),
        "cases": len(rows),
        "equal": sum(r["difference"] is None for r in rows),
        "rows": rows,
    }


def timing(ref: Path, new: Path, repeat: int) -> dict[str, Any]:
    """Per-step loop cost (ms) of ``ibvs-sim run test1 --json``, oracle and rendered."""
    best: dict[str, dict[str, float]] = {}
    for _ in range(repeat):
        for source in ("oracle", "rendered"):
            for name, checkout in (("reference", ref), ("this", new)):
                cmd = [str(checkout / ".venv/bin/ibvs-sim"), "run", "test1", "--json"]
                if source == "oracle":
                    cmd.append("--oracle")
                else:
                    cmd += ["--duration", "4"]
                out = subprocess.run(cmd, capture_output=True, text=True, cwd=str(checkout))
                d = json.loads(out.stdout[out.stdout.index("{") :])
                ms = 1e3 * d["wall_time_s"] / round(d["sim_time_s"] / 0.04)
                slot = best.setdefault(source, {})
                slot[name] = min(slot.get(name, np.inf), ms)
    return {"ms_per_step_best_of": repeat, **best}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ref", type=Path, help="reference checkout (with its .venv)")
    p.add_argument("--new", type=Path, default=ROOT, help="checkout to test (default: this one)")
    p.add_argument("--cases", default="all", help="all, quick, paths or a JSON file of cases")
    p.add_argument("--cache", type=Path, help="keep the reference's trajectories here")
    p.add_argument("--json", type=Path, help="write the full report here")
    p.add_argument("--timing", action="store_true", help="measure the per-step cost instead")
    p.add_argument("--ref-only", action="store_true", help="only fill the --cache")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.worker:
        worker(a.worker)
        return 0
    if a.ref is None:
        p.error("--ref is required")
    if a.timing:
        print(json.dumps(timing(a.ref, a.new, a.repeat), indent=1))
        return 0
    named = {"all": cases_all, "quick": cases_quick, "paths": lambda root: cases_paths()}
    cases = named[a.cases](a.ref) if a.cases in named else json.loads(Path(a.cases).read_text())
    if a.ref_only:
        if a.cache is None:
            p.error("--ref-only needs --cache")
        run_checkout(a.ref, cases, a.cache / _commit(a.ref)[:12])
        return 0
    report = compare(a.ref, a.new, cases, a.cache)
    if a.json:
        a.json.write_text(json.dumps(report, indent=1))
    for r in report["rows"]:
        if r["difference"] is not None:
            print(f"DIFFERENT {json.dumps(r['case'])}: {r['difference']}")
    print(f"{report['equal']} of {report['cases']} cases bit-identical")
    return 0 if report["equal"] == report["cases"] else 1


if __name__ == "__main__":
    sys.exit(main())

"""Make the README's and the docs' pictures: one frame of a run's video and the comparison figures.

Runs ``ibvs-sim run test1 --video`` (FAMPC, rendered features) and keeps the frame at
``--at`` seconds as ``docs/img/video_frame.png`` (downscaled to ``--width`` px); runs
``ibvs-sim compare test1 --plots`` and copies ``compare_errors.png`` and
``compare_indices.png`` into ``docs/img/``.

Usage:
    python tools/readme_figures.py [--out docs/img] [--at 1.0] [--width 960]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import imageio.v3 as iio


def _ibvs_sim(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "ibvs_sim.cli", *args], check=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/img", help="folder of the pictures (default: docs/img)")
    p.add_argument("--at", type=float, default=1.0, help="time of the video frame, s")
    p.add_argument("--width", type=int, default=960, help="width of the saved frame, px")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "test1_fampc.mp4"
        _ibvs_sim("run", "test1", "--duration", str(args.at + 0.5), "--video", str(video))
        frames = iio.imread(video, index=None)
        frame = frames[min(round(args.at / 0.04), len(frames) - 1)]
        h = round(frame.shape[0] * args.width / frame.shape[1])
        small = cv2.resize(frame, (args.width, h), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(out / "video_frame.png"), small[..., ::-1])
        plots = Path(tmp) / "plots"
        _ibvs_sim("compare", "test1", "--plots", str(plots))
        for name in ("compare_errors.png", "compare_indices.png"):
            shutil.copy(plots / name, out / name)
    print(f"wrote {out}/video_frame.png, compare_errors.png, compare_indices.png")


if __name__ == "__main__":
    main()

"""The CLI with a broken GL backend: one actionable line, exit status 2, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.parametrize("backend", ["osmesa", "no-such-backend"])
@pytest.mark.parametrize("argv", [[], ["run", "--oracle", "--duration", "0.1"], ["scenarios"]])
def test_broken_backend_is_one_line_naming_egl(
    backend: str, argv: list[str], tmp_path: Path
) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = backend
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *argv],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    if backend == "osmesa" and r.returncode == 0:
        pytest.fail("osmesa unexpectedly works here; the test needs a broken backend")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "MUJOCO_GL=egl" in lines[0] and "libegl1" in lines[0]
    assert "Traceback" not in r.stderr

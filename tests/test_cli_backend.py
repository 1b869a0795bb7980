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


def test_pyopengl_version_is_named(record_property: pytest.RecordProperty) -> None:
    """Names the PyOpenGL that this run resolved (a change of versions shows in the log)."""
    import OpenGL

    major = int(OpenGL.__version__.split(".")[0])
    record_property("pyopengl", OpenGL.__version__)
    sys.stderr.write(f"PyOpenGL {OpenGL.__version__}\n")
    assert major in (3, 4), (
        f"PyOpenGL {OpenGL.__version__}: the GL guard was checked on 3.1 and 4.0"
    )


def test_failed_renderer_leaves_nothing_for_the_finalizer(tmp_path: Path) -> None:
    """A renderer on a broken backend raises one error; nothing is printed at exit."""
    code = (
        "from ibvs_sim.core.errors import RenderBackendError\n"
        "try:\n"
        "    from ibvs_sim.sim.render import RgbdRenderer\n"
        "    import mujoco\n"
        "    m = mujoco.MjModel.from_xml_string(\"<mujoco><worldbody><camera name='c' "
        "resolution='8 8' sensorsize='1 1' focalpixel='8 8'/></worldbody></mujoco>\")\n"
        "    r = RgbdRenderer(m, 'c')\n"
        "    r.render(mujoco.MjData(m))  # the context is made at the first frame\n"
        "except RenderBackendError as e:\n"
        "    print('refused:', 'MUJOCO_GL=egl' in str(e))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = "osmesa"
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    # PyOpenGL 3.1 refuses at import (the import guard), 4.0 at the context: either way
    # it is one RenderBackendError and no finalizer output follows.
    assert r.stdout.strip() == "refused: True"
    assert "Exception ignored" not in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_half_made_context_is_quiet(monkeypatch: pytest.MonkeyPatch) -> None:
    """A context class whose constructor fails before setting its handle stays quiet."""
    from mujoco import gl_context

    from ibvs_sim.core.errors import RenderBackendError
    from ibvs_sim.sim import backend

    freed: list[object] = []

    class Broken:
        def __init__(self, w: int, h: int) -> None:
            raise OSError("no such library")

        def free(self) -> None:
            freed.append(self._context)  # raises AttributeError unless preset

        def __del__(self) -> None:
            self.free()

    monkeypatch.setattr(gl_context, "GLContext", Broken, raising=False)
    unraisable: list[object] = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    with pytest.raises(RenderBackendError, match="no such library"):
        backend.create_gl_context(4, 4)
    import gc

    gc.collect()
    assert freed and all(f is None for f in freed)
    assert unraisable == []

"""The package installs from a wheel into a fresh environment and runs from anywhere."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_data_folders_found_from_checkout_install() -> None:
    from ibvs_sim.utils.resources import asset_path, assets_dir, scenarios_dir

    assert asset_path("tag36h11_id0.png").is_file()
    assert assets_dir().name == "assets"
    assert scenarios_dir().is_dir()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(REPO)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (whl,) = out.glob("ibvs_sim-*.whl")
    return whl


def test_wheel_ships_assets_and_scenarios(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    assert "ibvs_sim/assets/tag36h11_id0.png" in names
    assert any(n.startswith("ibvs_sim/assets/") and n.endswith(".xml") for n in names)
    assert any(n.startswith("ibvs_sim/scenarios/") and n.endswith(".toml") for n in names)
    suite = [n for n in names if n.startswith("ibvs_sim/scenarios/suite/") and n.endswith(".toml")]
    assert len(suite) == len(list((REPO / "scenarios" / "suite").glob("*.toml"))) >= 19
    assert not any(n.startswith(("tests/", "tools/")) for n in names)


def _is_own_entry(name: str) -> bool:
    """Whether a site-packages entry belongs to this project's own installation.

    Plain install: the ``ibvs_sim`` package and its dist-info; editable install: the
    dist-info, the ``__editable__`` path file and its finder module.
    """
    key = name.lower().replace("-", "_")
    return key == "ibvs_sim" or key.startswith(("ibvs_sim_", "ibvs_sim.", "__editable__"))


def third_party_view(dest: Path) -> Path:
    """A folder of links to this environment's installed packages, except ibvs_sim itself.

    Whether the test environment installed the project plainly or editable, a fresh venv
    that reads this folder (through a path file) finds every dependency and no ibvs_sim.
    """
    dest.mkdir()
    folders = dict.fromkeys(Path(sysconfig.get_paths()[k]) for k in ("purelib", "platlib"))
    for folder in folders:
        for entry in folder.iterdir():
            link = dest / entry.name
            if _is_own_entry(entry.name) or entry.suffix == ".pth" or link.exists():
                continue
            link.symlink_to(entry)
    return dest


def test_third_party_view_hides_both_kinds_of_install(tmp_path: Path) -> None:
    own = [
        "ibvs_sim",
        "ibvs_sim-0.1.0.dist-info",
        "__editable__.ibvs_sim-0.1.0.pth",
        "__editable___ibvs_sim_0_1_0_finder.py",
    ]
    assert all(_is_own_entry(n) for n in own)
    assert not any(_is_own_entry(n) for n in ("ibvs", "numpy", "mujoco-4.0.1.dist-info"))
    view = third_party_view(tmp_path / "view")
    names = {p.name for p in view.iterdir()}
    assert "numpy" in names and "mujoco" in names
    assert not any(_is_own_entry(n) for n in names)


@pytest.mark.slow
def test_wheel_in_fresh_venv_runs_from_elsewhere(wheel: Path, tmp_path: Path) -> None:
    """Install the wheel into a new venv and run the CLI from an unrelated folder.

    The venv reuses this environment's third-party packages through a path file (so the
    test needs no network), while ``ibvs_sim`` itself comes only from the wheel; this holds
    for a plain and for an editable install of the test environment.
    """
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # Third-party packages of the test environment, without its own ibvs_sim: pip must
    # not find it already installed, and the import must find the wheel's copy.
    deps = third_party_view(tmp_path / "deps")
    Path(site, "deps.pth").write_text(f"{deps}\n")
    subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--quiet", str(wheel)],
        check=True,
        timeout=300,
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run(
        [str(py), "-c", "import ibvs_sim; print(ibvs_sim.__file__)"],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert where.startswith(str(venv)), where
    installed = subprocess.run(
        [
            str(py),
            "-c",
            "import importlib.metadata as m; print(m.distribution('ibvs_sim').locate_file(''))",
        ],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert installed.startswith(site), installed  # the wheel's metadata, not the test env's
    cli = venv / "bin" / "ibvs-sim"
    helped = subprocess.run([str(cli), "--help"], cwd=work, env=env, capture_output=True, text=True)
    assert helped.returncode == 0, helped.stderr
    assert "usage" in helped.stdout.lower()
    job = subprocess.run([str(cli)], cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert job.returncode == 0, job.stderr[-2000:]
    check = subprocess.run([str(py), "-m", "pip", "check"], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout

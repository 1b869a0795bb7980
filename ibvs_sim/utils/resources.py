"""Locate the shipped assets and scenarios, from a wheel or from a source checkout.

Installed (wheel or editable), the top-level ``assets/`` and ``scenarios/`` folders are the
packages ``ibvs_sim.assets`` and ``ibvs_sim.scenarios``. When the package is imported
straight from a checkout without being installed, they are found beside it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ibvs_sim.core.errors import ConfigError


def _data_dir(name: str) -> Path:
    try:
        path = Path(str(resources.files(f"ibvs_sim.{name}")))
    except ModuleNotFoundError:
        path = Path(__file__).resolve().parents[2] / name
    if not path.is_dir():
        raise ConfigError(f"ibvs_sim data folder {name!r} not found (looked in {path})")
    return path


def assets_dir() -> Path:
    """Folder holding the MJCF models and textures."""
    return _data_dir("assets")


def scenarios_dir() -> Path:
    """Folder holding the built-in scenario TOML files."""
    return _data_dir("scenarios")


def asset_path(name: str) -> Path:
    """Path of one shipped asset file (e.g. an arm's MJCF)."""
    return assets_dir() / name

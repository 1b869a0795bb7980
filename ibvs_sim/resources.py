"""Locate the shipped assets and scenarios, from a wheel or from a source checkout."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _package_dir(name: str) -> Path:
    return Path(str(resources.files(f"ibvs_sim.{name}")))


def assets_dir() -> Path:
    """Folder holding the MJCF models and textures."""
    return _package_dir("assets")


def scenarios_dir() -> Path:
    """Folder holding the built-in scenario TOML files."""
    return _package_dir("scenarios")


def asset_path(name: str) -> Path:
    """Path of one shipped asset file (e.g. ``"ur3.xml"``)."""
    return assets_dir() / name

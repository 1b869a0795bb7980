"""Finding and reading the project's TOML files (scenarios, sweep specs) with clear errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from ibvs_sim.core.errors import ConfigError


def builtin_tomls(folder: Path) -> dict[str, Path]:
    """Names (file stems) and paths of the ``*.toml`` files directly in ``folder``."""
    return {p.stem: p for p in sorted(folder.glob("*.toml"))} if folder.is_dir() else {}


def resolve_toml(
    name_or_path: str | Path, builtin: dict[str, Path], what: str, error: type[ConfigError]
) -> Path:
    """Path of a file given by built-in name or by path.

    Args:
        name_or_path: A key of ``builtin``, or a path (anything ending in ``.toml``,
            containing a ``/`` or naming an existing file).
        builtin: Built-in names and their paths.
        what: What the file is, for messages ("scenario", "sweep spec").
        error: Exception class to raise.
    """
    s = str(name_or_path)
    if s in builtin:
        return builtin[s]
    p = Path(s)
    if p.suffix == ".toml" or "/" in s or p.exists():
        if p.is_dir():
            raise error(f"{p}: is a folder, not a {what} file")
        if not p.is_file():
            raise error(f"{p}: {what} file not found")
        return p
    raise error(
        f"unknown {what} {s!r}; built-in: {', '.join(builtin) or 'none'} (or give a .toml path)"
    )


def read_text(path: Path, what: str, error: type[ConfigError]) -> str:
    """The file's UTF-8 text; unreadable or undecodable files raise ``error``."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {what} file ({exc})") from exc


def parse_toml(text: str, where: str, error: type[ConfigError]) -> dict[str, Any]:
    """Parsed TOML; a syntax error raises ``error`` naming ``where``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: invalid TOML ({exc})") from exc

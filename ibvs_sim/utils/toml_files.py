"""Finding and reading the project's TOML files (scenarios, sweep specs) with clear errors."""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ibvs_sim.core.errors import ConfigError

#: Built-in names an "unknown name" message lists before it cuts the list short.
MAX_LISTED = 8


def builtin_tomls(folder: Path) -> dict[str, Path]:
    """Names (file stems) and paths of the ``*.toml`` files directly in ``folder``."""
    return {p.stem: p for p in sorted(folder.glob("*.toml"))} if folder.is_dir() else {}


def resolve_toml(
    name_or_path: str | Path,
    builtin: dict[str, Path],
    what: str,
    error: type[ConfigError],
    list_hint: str = "",
    shown: Sequence[str] | None = None,
) -> Path:
    """Path of a file given by built-in name or by path.

    Args:
        name_or_path: A key of ``builtin``, or a path (anything ending in ``.toml``,
            containing a ``/`` or naming an existing file).
        builtin: Built-in names and their paths.
        what: What the file is, for messages ("scenario", "sweep spec").
        error: Exception class to raise.
        list_hint: Where the full list is, said when the message lists only the first
            :data:`MAX_LISTED` names (e.g. "; 'ibvs-sim scenarios' lists them").
        shown: The names an "unknown name" message lists (default: every key of
            ``builtin``; e.g. without aliases).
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
    names = list(builtin) if shown is None else list(shown)
    close = difflib.get_close_matches(s, names, n=3, cutoff=0.7)
    hint = f" (did you mean {' or '.join(close)}?)" if close else ""
    listed = ", ".join(names) or "none"
    if len(names) > MAX_LISTED:
        listed = f"{', '.join(names[:MAX_LISTED])}, ... ({len(names)} in all{list_hint})"
    raise error(f"unknown {what} {s!r}{hint}; built-in: {listed} (or give a .toml path)")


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


def name_and_description(
    raw: dict[str, Any], default_name: str, fail: Callable[[str, Any, str], Exception]
) -> tuple[str, str]:
    """A file's ``name`` (non-empty; ``default_name`` when absent) and ``description``.

    Args:
        raw: The file's top-level table.
        default_name: The name when the key is absent (the file's stem).
        fail: Makes the error for ``(key, value, what is allowed)``.

    Raises:
        Exception: What ``fail`` makes, for a name that is not a non-empty string or a
            description that is not a string.
    """
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise fail("name", name, "expected a non-empty string")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise fail("description", desc, "expected a string")
    return name, desc

"""Optional dependencies: which extra of ``ibvs_sim`` brings a package, and one error line
when it is missing.

The core install runs ``ibvs-sim run`` with the rendered camera. Everything else is an
extra (``pip install 'ibvs_sim[EXTRA]'``; ``all`` is every one of them):

========= ============================== =====================================
extra     packages                       what needs them
========= ============================== =====================================
nmpc      casadi                         the ``nmpc`` controller
record    rerun-sdk                      ``--record FILE.rrd``, ``ibvs-sim replay``
video     imageio, imageio-ffmpeg        ``--video FILE.mp4``
sweep     dask[distributed], pyarrow     ``ibvs-sim sweep``
gym       gymnasium                      the gymnasium environment
apriltag  pupil-apriltags                ``sensor.detector = "apriltag3"``
========= ============================== =====================================

Import an optional package with :func:`require_extra` (raises at once) or
:func:`optional_module` (raises at the first use, for a module that core code imports).
Either way a missing package is a :class:`~ibvs_sim.core.errors.ConfigError` naming the
feature and the install command, which the command line prints as one line (exit 2).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

from ibvs_sim.core.errors import ConfigError

#: The extra of ``ibvs_sim`` that installs each optional top-level module, with the
#: distribution's name on PyPI and the feature that needs it.
EXTRAS: dict[str, tuple[str, str, str]] = {
    "casadi": ("nmpc", "casadi", "the nmpc controller"),
    "rerun": ("record", "rerun-sdk", "a recording (--record, ibvs-sim replay)"),
    "imageio": ("video", "imageio", "a video (--video)"),
    "imageio_ffmpeg": ("video", "imageio-ffmpeg", "a video (--video)"),
    "dask": ("sweep", "dask[distributed]", "a sweep (ibvs-sim sweep)"),
    "distributed": ("sweep", "dask[distributed]", "a sweep (ibvs-sim sweep)"),
    "pyarrow": ("sweep", "pyarrow", "a sweep (ibvs-sim sweep)"),
    "gymnasium": ("gym", "gymnasium", "the gymnasium environment"),
    "pupil_apriltags": ("apriltag", "pupil-apriltags", "the apriltag3 detector"),
}


def missing_extra_error(
    module: str, extra: str | None = None, feature: str | None = None
) -> ConfigError:
    """The error for an optional module that cannot be imported.

    Args:
        module: Dotted module name (its top-level package is looked up in :data:`EXTRAS`).
        extra: The extra that installs it (default: from :data:`EXTRAS`).
        feature: What needs it, for the message (default: from :data:`EXTRAS`).
    """
    top = module.split(".")[0]
    known_extra, dist, known_feature = EXTRAS.get(top, (extra or "all", top, f"'{top}'"))
    extra = extra or known_extra
    feature = feature or known_feature
    return ConfigError(
        f"{feature} needs {dist}, an optional package that is not installed: "
        f"pip install 'ibvs_sim[{extra}]'"
    )


def require_extra(module: str, extra: str | None = None, feature: str | None = None) -> ModuleType:
    """Import an optional module, or say in one line which extra installs it.

    Args:
        module: Dotted module name, e.g. ``"casadi"`` or ``"rerun.blueprint"``.
        extra: The ``ibvs_sim`` extra that installs it (default: from :data:`EXTRAS`).
        feature: What needs it, for the message (default: from :data:`EXTRAS`).

    Returns:
        The module.

    Raises:
        ConfigError: The module (or a package it needs) is not installed.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise missing_extra_error(module, extra, feature) from exc


class MissingModule:
    """Stands in for an optional module that is not installed: any attribute raises.

    Args:
        error: What to raise (from :func:`missing_extra_error`).
    """

    def __init__(self, error: ConfigError) -> None:
        self._error = error

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        raise self._error

    def __bool__(self) -> bool:
        return False


def optional_module(module: str, extra: str | None = None, feature: str | None = None) -> Any:
    """An optional module, or a :class:`MissingModule` that raises at the first use.

    For modules that core code imports (``ibvs_sim.control`` imports the NMPC), so that the
    import succeeds without the package and only using the feature fails, in one line.
    Arguments as :func:`require_extra`.
    """
    try:
        return require_extra(module, extra, feature)
    except ConfigError as exc:
        return MissingModule(exc)


__all__ = ["EXTRAS", "MissingModule", "missing_extra_error", "optional_module", "require_extra"]

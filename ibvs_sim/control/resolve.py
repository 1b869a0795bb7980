"""Controller specs: a built-in name, ``package.module:ClassName`` or an entry point.

A *spec* is a string, so it travels to sweep workers and subprocesses as it is:

* a built-in name (:data:`BUILTIN_NAMES`, case-insensitive): ``fampc``, ``mpc-l``, ...;
* ``package.module:ClassName`` (``ClassName`` may be dotted, ``Outer.Inner``): the module
  is imported (it must be importable where the controller runs: installed, on
  ``PYTHONPATH``, or in the current folder) and the attribute is the controller class or
  factory;
* a name registered by an installed package in the entry-point group
  :data:`ENTRY_POINT_GROUP` (``ibvs_sim.controllers``), whose object is the class or
  factory. A built-in name wins over an entry point of the same name.

The class or factory is called as ``factory(config, intrinsics)`` with the scenario's
:class:`~ibvs_sim.control.config.ControllerConfig` and
:class:`~ibvs_sim.core.camera.Intrinsics`, and must return an object of the controller
protocol (:mod:`ibvs_sim.control.protocol`). Every problem raises
:class:`~ibvs_sim.core.errors.ConfigError` with one line saying what is wrong.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.guard import TRACEBACK_HINT, exception_text
from ibvs_sim.control.protocol import ServoController, display_name, is_controller
from ibvs_sim.control.registry import BUILTIN_CONTROLLERS, builtin_factory
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError, ControllerError

#: Entry-point group in which installed packages register controller names.
ENTRY_POINT_GROUP = "ibvs_sim.controllers"
#: The package's own controllers (:data:`ibvs_sim.control.registry.BUILTIN_CONTROLLERS`).
BUILTIN_NAMES = tuple(BUILTIN_CONTROLLERS)

Factory = Callable[[ControllerConfig, Intrinsics], Any]
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_NAME = re.compile(r"[A-Za-z0-9_+-][A-Za-z0-9_.+-]{0,39}\Z")


def _builtin(name: str) -> Factory:
    return builtin_factory(name)


@dataclass(frozen=True)
class ControllerFactory:
    """A resolved spec.

    Attributes:
        spec: The spec in canonical form (built-in names in lower case).
        name: Display name: the built-in or entry-point name, else the class's ``name``
            (or its class name).
        factory: ``factory(config, intrinsics)`` builds one controller.
        builtin: Whether it is one of the package's controllers.
    """

    spec: str
    name: str
    factory: Factory
    builtin: bool = False

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ConfigError(
                f"controller {self.spec!r}: its name {self.name!r} is not usable (it names "
                "folders and files: letters, digits, '_', '.', '+', '-', at most 40)"
            )

    def build(self, config: ControllerConfig, intrinsics: Intrinsics) -> ServoController:
        """One controller for this config and camera.

        Raises:
            ConfigError: The factory raised, or its result is not a controller.
        """
        if self.builtin:
            return self.factory(config, intrinsics)
        try:
            ctrl = self.factory(config, intrinsics)
        except Exception as exc:  # a user's constructor: any failure is one line
            raise ControllerError(
                f"controller {self.spec!r}: its constructor failed: {exception_text(exc)} "
                f"({TRACEBACK_HINT})"
            ) from exc
        if not is_controller(ctrl):
            raise ConfigError(
                f"controller {self.spec!r}: built a {type(ctrl).__name__}, which is not a "
                "controller (it needs callable reset() and step(features, depths, desired))"
            )
        return ctrl


def entry_point_names() -> list[str]:
    """Names registered in :data:`ENTRY_POINT_GROUP`, sorted."""
    return sorted({ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)})


def canonical_spec(spec: str) -> str:
    """The spec stripped, a built-in name in lower case (no import)."""
    s = str(spec).strip()
    return s.lower() if s.lower() in BUILTIN_NAMES else s


def _valid_names() -> str:
    eps = entry_point_names()
    extra = f"; entry points: {', '.join(eps)}" if eps else ""
    return f"built-in: {', '.join(BUILTIN_NAMES)}{extra}; or package.module:ClassName"


def _checked(spec: str, obj: Any, what: str) -> Factory:
    """``obj`` if it can make a controller (a class of the protocol, or another callable)."""
    if isinstance(obj, type):
        if not is_controller(obj):
            raise ConfigError(
                f"controller {spec!r}: {what} is not a controller (it needs callable "
                "reset() and step(features, depths, desired))"
            )
        return obj
    if callable(obj) and not is_controller(obj):
        return obj  # a factory function: its result is checked when built
    raise ConfigError(
        f"controller {spec!r}: {what} is a {type(obj).__name__}, not a controller class or factory"
    )


def _import_here_too(mod_name: str) -> Any:
    """Import ``mod_name``; when its top-level package is nowhere on ``sys.path``, look in
    the current folder too (as ``python -m`` would; the folder goes last, so it shadows
    nothing installed)."""
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        here = os.getcwd()
        top = mod_name.split(".")[0]
        if exc.name != top or here in sys.path or "" in sys.path:
            raise
        sys.path.append(here)
        try:
            return importlib.import_module(mod_name)
        except ModuleNotFoundError:
            sys.path.remove(here)
            raise


def _from_module(spec: str) -> ControllerFactory:
    parts = spec.split(":")
    mod_name, attr = [*parts, ""][:2]
    ok = (
        len(parts) == 2
        and all(_IDENT.match(p) for p in mod_name.split("."))
        and all(_IDENT.match(p) for p in attr.split("."))
    )
    if not ok:
        raise ConfigError(
            f"controller {spec!r}: bad spec; expected package.module:ClassName "
            "(Python identifiers, one colon) or a name"
        )
    try:
        module = _import_here_too(mod_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(
            f"controller {spec!r}: no module {exc.name or mod_name!r} (is it installed, on "
            "PYTHONPATH or in the current folder?)"
        ) from exc
    except Exception as exc:
        raise ControllerError(
            f"controller {spec!r}: importing {mod_name!r} failed: {exception_text(exc)} "
            f"({TRACEBACK_HINT})"
        ) from exc
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"controller {spec!r}: module {mod_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    factory = _checked(spec, obj, f"{mod_name}:{attr}")
    name = display_name(obj) if isinstance(obj, type) else getattr(obj, "__name__", attr)
    return ControllerFactory(spec=spec, name=str(name), factory=factory)


def _from_entry_point(spec: str, ep: metadata.EntryPoint) -> ControllerFactory:
    try:
        obj = ep.load()
    except Exception as exc:
        raise ConfigError(
            f"controller {spec!r}: entry point {ep.value!r} of group {ENTRY_POINT_GROUP} "
            f"failed to load: {type(exc).__name__}: {exc}"
        ) from exc
    factory = _checked(spec, obj, f"entry point {ep.value!r}")
    return ControllerFactory(spec=spec, name=ep.name, factory=factory)


def resolve_controller(spec: str) -> ControllerFactory:
    """Resolve a spec (see the module docstring) without building a controller.

    Raises:
        ConfigError: Bad syntax, no such module or attribute, an object that is not a
            controller class or factory, an entry point that fails to load, or an
            unknown name (the message lists the valid ones).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"controller {spec!r}: expected a non-empty name or module:Class")
    s = canonical_spec(spec)
    if s in BUILTIN_NAMES:
        return ControllerFactory(spec=s, name=s, factory=_builtin(s), builtin=True)
    if ":" in s:
        return _from_module(s)
    eps = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == s]
    targets = sorted({ep.value for ep in eps})
    if len(targets) > 1:  # two installed packages claim the name: no silent pick
        raise ConfigError(
            f"controller {spec!r}: the entry point name is registered more than once "
            f"({', '.join(targets)}); name one of them as package.module:ClassName"
        )
    if eps:
        return _from_entry_point(s, eps[0])
    raise ConfigError(f"unknown controller {spec!r}; valid: {_valid_names()}")


def has_alpha_surface(spec: str) -> bool:
    """Whether the spec's controller schedules its input weight over the (S, M) surface
    of :class:`~ibvs_sim.control.fuzzy.FuzzyAlphaTable` (its class says so with
    ``has_alpha_surface = True``); False for a spec that does not resolve here."""
    try:
        factory = resolve_controller(spec).factory
    except ConfigError:
        return False
    return bool(getattr(factory, "has_alpha_surface", False))


def build_controller(
    controller: str | ServoController, config: ControllerConfig, intrinsics: Intrinsics
) -> tuple[ServoController, str]:
    """A controller and its display name, from a spec or an instance (used as it is).

    Raises:
        ConfigError: See :func:`resolve_controller` and :meth:`ControllerFactory.build`;
            an instance that is not a controller.
    """
    if isinstance(controller, str):
        f = resolve_controller(controller)
        return f.build(config, intrinsics), f.name
    if isinstance(controller, type) or not is_controller(controller):
        raise ConfigError(
            f"controller {controller!r} is not a controller instance or spec (an instance "
            "needs callable reset() and step(features, depths, desired))"
        )
    return controller, display_name(controller)


def check_controllers(
    specs: Iterable[str], setups: Iterable[tuple[ControllerConfig, Intrinsics]]
) -> list[ControllerFactory]:
    """Resolve several specs and build each outside controller once per distinct set-up.

    Called before any work starts, so that a bad spec, a failing constructor or two
    controllers under one display name fail at once.

    Args:
        specs: Controller specs, in order.
        setups: The ``(config, intrinsics)`` pairs the controllers will be built with.

    Returns:
        The resolved specs, in order.

    Raises:
        ConfigError: See :func:`resolve_controller` and :meth:`ControllerFactory.build`;
            two specs with the same display name.
    """
    factories = [resolve_controller(s) for s in specs]
    seen: dict[str, str] = {}
    for f in factories:
        if f.name in seen:
            same = seen[f.name] == f.spec
            raise ConfigError(
                f"controller {f.spec!r} is listed twice"
                if same
                else f"controllers {seen[f.name]!r} and {f.spec!r} have the same name {f.name!r}; "
                "every controller of a run needs its own name"
            )
        seen[f.name] = f.spec
    outside = [f for f in factories if not f.builtin]
    if outside:
        distinct = {repr(pair): pair for pair in setups}
        for f in outside:
            for config, intrinsics in distinct.values():
                f.build(config, intrinsics)
    return factories


__all__ = [
    "BUILTIN_NAMES",
    "ENTRY_POINT_GROUP",
    "ControllerFactory",
    "build_controller",
    "canonical_spec",
    "check_controllers",
    "entry_point_names",
    "has_alpha_surface",
    "resolve_controller",
]

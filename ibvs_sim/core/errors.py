"""Exceptions raised by ibvs_sim for problems a user can cause or fix."""

from __future__ import annotations


class IbvsSimError(Exception):
    """Base class of every error ibvs_sim raises on purpose."""


class ConfigError(IbvsSimError, ValueError):
    """A configuration value is invalid; the message names the value and what is allowed."""


class ScenarioError(ConfigError):
    """A scenario file is missing, unreadable or invalid."""


class ControllerError(ConfigError):
    """A controller from outside the package failed: its constructor, ``reset`` or
    ``step`` raised, or ``step`` returned something that is not a usable command. The
    message names the controller; the original exception is the ``__cause__``."""


class RenderBackendError(IbvsSimError, RuntimeError):
    """No usable OpenGL backend for offscreen rendering."""


class OutOfReachError(ScenarioError):
    """A task the arm cannot do: its camera path leaves the arm's joint ranges or runs the
    arm into the table (:mod:`ibvs_sim.experiment.reachability`). The message is one line
    naming the arm and the reason."""

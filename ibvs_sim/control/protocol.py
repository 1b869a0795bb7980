"""The controller protocol: what the closed loop, the benchmarks and the sweeps call.

A controller is any object with

* ``reset()``: forget every memory (previous command, warm starts) before an episode;
* ``step(features, depths, desired) -> ControlOutput``: the camera twist for one control
  period, from the measured features (4, 2) px in the order p1..p4, their depths (4,) m
  and the desired features (4, 2) px (NaN features or depths: the measurement was lost;
  the controller should decelerate), in the OpenCV camera frame (m/s, rad/s);

built from ``(ControllerConfig, Intrinsics)`` (``cls(config, intrinsics)``). Optional
members, read with defaults when absent:

* ``wants_arm`` (bool, default False): True makes the loop call
  ``step(features, depths, desired, arm=ArmState)`` with the arm's Jacobian, joint
  velocities and limits (:class:`~ibvs_sim.control.arm.ArmState`); without it ``step``
  gets three arguments;
* ``name`` (str): the display name in tables, JSON, recordings and file names (default:
  the class name);
* ``set_applied(twist)``: told the twist (6,) the arm realized when the IK had to scale
  the last command down (the next step's previous command); ``ibvs-sim bench`` also
  uses it to give every controller the same previous command;
* ``solves_online`` and ``set_solver_fault(hook)``: for the ``qp_failure`` fault.
* ``uses_feedforward = True`` with ``enable_feedforward(latency_steps)`` and
  ``disable_feedforward()``: the loop switches the feed-forward of a moving target's
  image motion on (``controller.feedforward``; it passes the sensor latency in periods)
  or off; a :class:`~ibvs_sim.control.base.Controller` subclass has both methods and
  calls ``_feedforward_step`` in its ``step``. A controller without the flag runs
  without feed-forward.
* ``compensates_latency = True`` with ``set_latency(latency_steps)``: the loop tells the
  controller the sensor's latency in periods before an episode, so that it can carry the
  late features forward to the current step (delay compensation; the built-in MPCs and
  the NMPC do, through ``_feedforward_step``).
* ``set_frame_ages(latency_steps, max_age_s)`` and ``set_frame_age(age_s)``: with a
  camera that has its own frame rate the frames vary in age; the loop calls the first
  before an episode (in place of ``set_latency``) and the second before every ``step``
  with the age (s) of the frame it gets. Without them the controller gets the frames as
  they are.

Subclassing :class:`~ibvs_sim.control.base.Controller` provides ``set_applied``, the
speed and velocity-change bounds and the safe fallback.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from numpy.typing import ArrayLike

from ibvs_sim.control.output import ControlOutput


@runtime_checkable
class ServoController(Protocol):
    """Structural type of a controller (see the module docstring)."""

    def reset(self) -> None:
        """Forget every memory before an episode."""

    def step(self, features: ArrayLike, depths: ArrayLike, desired: ArrayLike) -> ControlOutput:
        """The camera twist for one control period."""


def is_controller(obj: Any) -> bool:
    """Whether ``obj`` (a class or an instance) has callable ``reset`` and ``step``."""
    return callable(getattr(obj, "reset", None)) and callable(getattr(obj, "step", None))


def compensates_latency(controller: Any) -> bool:
    """Whether the loop tells the controller the sensor latency (``compensates_latency``)."""
    return bool(getattr(controller, "compensates_latency", False)) and callable(
        getattr(controller, "set_latency", None)
    )


def tracks_frame_age(controller: Any) -> bool:
    """Whether the loop tells the controller each frame's age (``set_frame_ages`` and
    ``set_frame_age``)."""
    return callable(getattr(controller, "set_frame_ages", None)) and callable(
        getattr(controller, "set_frame_age", None)
    )


def wants_arm(controller: Any) -> bool:
    """Whether the loop passes the arm state to ``controller.step`` (its ``wants_arm``)."""
    return bool(getattr(controller, "wants_arm", False))


def uses_feedforward(controller: Any) -> bool:
    """Whether the loop may switch on the controller's feed-forward (``uses_feedforward``)."""
    return bool(getattr(controller, "uses_feedforward", False)) and callable(
        getattr(controller, "enable_feedforward", None)
    )


def display_name(controller: Any) -> str:
    """The controller's ``name`` if it is a non-empty string, else its class name."""
    name = getattr(controller, "name", None)
    if isinstance(name, str) and name.strip() and name != "controller":
        return name.strip()
    cls = controller if isinstance(controller, type) else type(controller)
    return cls.__name__


__all__ = [
    "ServoController",
    "compensates_latency",
    "display_name",
    "is_controller",
    "tracks_frame_age",
    "uses_feedforward",
    "wants_arm",
]

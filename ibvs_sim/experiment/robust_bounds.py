"""Speed and acceleration bounds that hold on the true camera when its mount is uncertain.

The controller bounds each component of the camera twist it plans in the frame it believes
(``|v_i| <= v_max``, ``|w_i| <= w_max``, and the changes per period by ``a Ts``). When the
believed mount is off by a rotation ``R`` (angle at most ``theta``) and a shift ``t``
(``||t|| <= d``), the true camera moves by the adjoint of that error::

    w_true = R w,        v_true = R v + t x (R w)

so a box in the believed frame is a turned box in the true one: a component of ``R w`` is
at most ``g(theta)`` times the box's half-width, with the upper bound (any axis ``n``)::

    sum_j |R_ij| <= cos(theta) + sqrt(2) sin(theta) + sqrt(3) (1 - cos(theta)) = g(theta)

(``R = cos I + sin [n]x + (1 - cos) n n^T``; a row of ``[n]x`` has two entries of norm at
most ``sqrt(2)``, a row of ``n n^T`` sums to at most ``sqrt(3)``), and ``|(t x R w)_i| <=
d sqrt(3) w_max'``. :func:`robust_controller_config` plans within ``w_max' = w_max / g`` and
``v_max' = (v_max - d sqrt(3) w_max') / g`` (the accelerations alike), so the true camera
keeps the scenario's bounds for every error within the declared uncertainty
(``[calibration] mount_uncertainty_deg``, ``mount_uncertainty_m``). The metrics and the
suite's checks keep the scenario's bounds.
"""

from __future__ import annotations

import dataclasses
import math

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sensor.camera_config import CalibrationConfig


def rotation_gain(theta_rad: float) -> float:
    """``g(theta)``: the largest factor a rotation by at most ``theta`` (rad) can scale a
    component of a vector in a box by (an upper bound, the module docstring)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return c + math.sqrt(2.0) * s + math.sqrt(3.0) * (1.0 - c)


def robust_controller_config(c: ControllerConfig, cal: CalibrationConfig) -> ControllerConfig:
    """``c`` with its speed and acceleration bounds shrunk for ``cal``'s mount uncertainty
    (``c`` itself when none is declared).

    Raises:
        ConfigError: The uncertainty leaves no linear speed or acceleration.
    """
    theta, d = math.radians(cal.mount_uncertainty_deg), cal.mount_uncertainty_m
    if theta == 0.0 and d == 0.0:
        return c
    g = rotation_gain(theta)
    w_max, a_ang = c.w_max / g, c.a_ang_max / g
    v_max = (c.v_max - d * math.sqrt(3.0) * w_max) / g
    a_lin = (c.a_lin_max - d * math.sqrt(3.0) * a_ang) / g
    if v_max <= 0.0 or a_lin <= 0.0:
        raise ConfigError(
            f"calibration.mount_uncertainty_m = {d!r} is invalid: with the angular bounds it "
            "leaves the camera no linear speed or acceleration"
        )
    return dataclasses.replace(c, v_max=v_max, w_max=w_max, a_lin_max=a_lin, a_ang_max=a_ang)


__all__ = ["robust_controller_config", "rotation_gain"]

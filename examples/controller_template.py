"""A controller template: proportional IBVS, ``v = -gain L^+ (s - s*)``. Copy and edit.

PYTHONPATH=examples ibvs-sim run test1 --controller controller_template:Template
"""

import numpy as np

from ibvs_sim.control import ControlOutput
from ibvs_sim.control.limits import limit_twist
from ibvs_sim.core.model import interaction_matrix


class Template:
    name = "template"  # the name in tables, JSON and file names

    def __init__(self, config, intrinsics):  # ControllerConfig, Intrinsics
        self.config, self.intrinsics = config, intrinsics
        self.reset()

    def reset(self):  # before every episode
        self.u_prev = np.zeros(6)  # the last command

    def set_applied(self, twist):  # optional: what the arm did when it could not follow
        self.u_prev = np.asarray(twist, dtype=float)

    def step(self, features, depths, desired):  # (4, 2) px, (4,) m, (4, 2) px
        wanted = np.zeros(6)  # NaN features or depths: the tag is lost, so slow down
        if np.isfinite(features).all() and np.isfinite(depths).all():
            L = interaction_matrix(features, depths, self.intrinsics)  # (8, 6)
            error = (np.asarray(features) - desired).reshape(-1)  # (8,) px
            wanted = -self.config.ibvs_gain * np.linalg.pinv(L) @ error
        self.u_prev = limit_twist(wanted, self.u_prev, self.config)  # speed, accel bounds
        return ControlOutput(twist=self.u_prev)  # camera twist, m/s and rad/s

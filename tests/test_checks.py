"""The shared field checks: each rule's boundaries, and a non-number is refused in one line."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from ibvs_sim.core.checks import RULES, check_fields
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.stall import StallConfig
from ibvs_sim.sim.ik import IkConfig


@dataclass
class _Box:
    v: object


# (rule, values it accepts, values it refuses): the boundaries of each interval.
CASES = [
    (">= 0", [0, 0.0, 1e300, np.float32(2)], [-1e-12, math.inf, math.nan]),
    ("> 0", [1e-300, 3, np.int64(1)], [0, -1, math.inf]),
    ("[0, 1)", [0, 0.999999], [1, -1e-9, math.nan]),
    ("[0, 1]", [0, 1], [1.000001, -0.1]),
    ("(0, 1]", [1e-9, 1], [0, 1.5]),
    ("int >= 1", [1, 7, 3.0], [0, 2.5, -3]),
]


@pytest.mark.parametrize(("rule", "good", "bad"), CASES)
def test_each_rule_accepts_inside_and_refuses_outside(rule, good, bad):
    for v in good:
        check_fields("box", _Box(v), ("v",), rule)
    for v in bad:
        with pytest.raises(ConfigError, match=r"^box\.v=.* must be " + re.escape(RULES[rule][1])):
            check_fields("box", _Box(v), ("v",), rule)


@pytest.mark.parametrize("rule", list(RULES))
@pytest.mark.parametrize("value", ["0.5", None, True, [1.0]])
def test_a_value_that_is_not_a_number_is_a_config_error(rule, value):
    with pytest.raises(ConfigError):
        check_fields("box", _Box(value), ("v",), rule)


def test_the_settings_records_name_their_table_and_field():
    with pytest.raises(ConfigError, match=r"^stall\.window_s='1' must be a positive number$"):
        StallConfig(window_s="1")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^ik\.nullspace_speed_fraction=1\.5 must be in"):
        IkConfig(nullspace_speed_fraction=1.5)

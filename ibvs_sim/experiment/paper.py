"""Reference values reported in the paper, for side-by-side comparison (Table 5, Sec. 4.4)."""

from __future__ import annotations

#: Table 5 on the real UR3: RT (s), ITAE, MSE per test and controller.
TABLE5: dict[str, dict[str, dict[str, float]]] = {
    "test1": {
        "mpc-l": {"rt_s": 3.519, "itae": 1014.523, "mse": 6.336},
        "mpc-h": {"rt_s": 7.711, "itae": 1651.133, "mse": 45.040},
        "fampc": {"rt_s": 3.564, "itae": 983.760, "mse": 4.803},
    },
    "test2": {
        "mpc-l": {"rt_s": 2.201, "itae": 352.029, "mse": 8.674},
        "mpc-h": {"rt_s": 2.338, "itae": 344.336, "mse": 5.616},
        "fampc": {"rt_s": 2.230, "itae": 337.199, "mse": 5.825},
    },
}

#: Section 4.4: ms per solve over 5000 solves (i7-10750H, ACADO).
SOLVE_TIME_MS = {
    "fampc": {"mean_ms": 17.32, "max_ms": 40.0},
    "nmpc": {"mean_ms": 48.84, "max_ms": 120.0},
}

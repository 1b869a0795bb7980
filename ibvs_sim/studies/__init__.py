"""Studies built from episodes: one run or a comparison with its outputs, the generality
suite and moving-target tracking."""

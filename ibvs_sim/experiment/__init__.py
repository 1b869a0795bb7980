"""Orchestration: scenarios, the set-up, the multi-rate servo loop and what it measures.

The loop (:mod:`~ibvs_sim.experiment.runner`) joins the simulator, the feature sources, the
controllers and the IK; scenarios, random starts, target motion, faults, stall detection,
trajectories and metrics live beside it, with the free-flying camera (the kinematic plant) and
the paper's reported results."""

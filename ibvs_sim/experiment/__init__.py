"""Orchestration: scenarios, the set-up, the multi-rate servo loop and what it measures.

The loop (:mod:`~ibvs_sim.experiment.runner`) sequences a plant (:mod:`ibvs_sim.plant`),
a sensor pipeline (:mod:`ibvs_sim.sensor`) and a controller (:mod:`ibvs_sim.control`);
hooks (:mod:`~ibvs_sim.experiment.loop_hooks`) let recordings and videos follow it.
Scenarios, random starts, target motion, faults, stall detection, trajectories,
metrics and the joints' measured motion live beside it, with the free-flying camera (the
kinematic plant) and the paper's reported results."""

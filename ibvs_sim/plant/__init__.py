"""Plants: what the servo loop drives, a camera on something that moves it.

:class:`~ibvs_sim.plant.plant.Plant` is the interface (``camera_pose``, ``arm_state``,
``act``); :class:`~ibvs_sim.plant.arm_plant.ArmPlant` is an arm in its MuJoCo scene (the
robot spec, the scene, the velocity servo and the IK), and the free-flying camera of
:mod:`ibvs_sim.experiment.freeflyer` is a second one.
:class:`~ibvs_sim.plant.state_history.StateHistory` keeps the arm's past states, so a camera
frame can be formed at a time between two control steps.
"""

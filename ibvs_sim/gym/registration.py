"""Registration of the gymnasium environments, without importing MuJoCo.

``register_envs()`` registers ``ibvs_sim/ArmServo-v0`` and, under the name it first had
(the scenarios' default robot is a UR3), ``ibvs_sim/UR3Servo-v0``: the same environment
(entry point ``ibvs_sim.gym.env:ArmServoEnv``, imported only when an environment is made),
with ``max_episode_steps=MAX_EPISODE_STEPS``, so ``gym.make`` wraps it in ``TimeLimit`` and
spec-reading tools (``TimeAwareObservation``, ...) know the episode length. It is
idempotent and does nothing when gymnasium is not installed.

Nothing registers at ``import ibvs_sim``: the package declares ``register_envs`` in the
``gymnasium.envs`` entry-point group (for gymnasium versions that load it), and importing
:mod:`ibvs_sim.gym` registers; ``gym.make("ibvs_sim.gym:ibvs_sim/ArmServo-v0")`` does both.
"""

from __future__ import annotations

#: Id of the visual-servoing environment (see :mod:`ibvs_sim.gym.env`).
ARM_ENV_ID = "ibvs_sim/ArmServo-v0"
#: Its first id, kept beside it.
ENV_ID = "ibvs_sim/UR3Servo-v0"
#: Every id :func:`register_envs` registers.
ENV_IDS = (ARM_ENV_ID, ENV_ID)
#: Entry point of the environment.
ENTRY_POINT = "ibvs_sim.gym.env:ArmServoEnv"
#: Episode length of the environment in control steps: 12 s at Ts = 0.04 s, the duration
#: of the default scenario ``test1``. The only place this number is written; change it per
#: environment with ``gym.make(ENV_ID, max_episode_steps=N)``.
MAX_EPISODE_STEPS = 300


def register_envs() -> None:
    """Register the package's environments with gymnasium (once)."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is optional for everything but the environment
        return
    for env_id in ENV_IDS:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS
            )


__all__ = [
    "ARM_ENV_ID",
    "ENTRY_POINT",
    "ENV_ID",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "register_envs",
]

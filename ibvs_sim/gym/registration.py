"""Registration of the gymnasium environments, without importing MuJoCo.

``register_envs()`` registers ``ibvs_sim/UR3Servo-v0`` (entry point
``ibvs_sim.gym.env:UR3ServoEnv``, imported only when an environment is made) with
``max_episode_steps=MAX_EPISODE_STEPS``, so ``gym.make`` wraps it in ``TimeLimit`` and
spec-reading tools (``TimeAwareObservation``, ...) know the episode length. It is idempotent
and does nothing when gymnasium is not installed.
"""

from __future__ import annotations

#: Id of the visual-servoing environment (see :mod:`ibvs_sim.gym.env`).
ENV_ID = "ibvs_sim/UR3Servo-v0"
#: Entry point of :data:`ENV_ID`.
ENTRY_POINT = "ibvs_sim.gym.env:UR3ServoEnv"
#: Episode length of :data:`ENV_ID` in control steps: 12 s at Ts = 0.04 s, the duration of
#: the default scenario ``test1``. The only place this number is written; change it per
#: environment with ``gym.make(ENV_ID, max_episode_steps=N)``.
MAX_EPISODE_STEPS = 300


def register_envs() -> None:
    """Register the package's environments with gymnasium (once)."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is optional for everything but the environment
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS)


__all__ = ["ENTRY_POINT", "ENV_ID", "MAX_EPISODE_STEPS", "register_envs"]

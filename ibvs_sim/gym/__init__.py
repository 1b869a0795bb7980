"""The gymnasium environment and its registration (registration imports no MuJoCo).

Importing this package registers the environments
(:func:`~ibvs_sim.gym.registration.register_envs`).
"""

from ibvs_sim.gym.registration import register_envs

register_envs()

__all__ = ["register_envs"]

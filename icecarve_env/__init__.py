"""IceCarve-v1: a Gymnasium environment for carving a symbol into ice with heat emitters (over ``sim``).

``import icecarve_env; gym.make("IceCarve-v1")``, or ``gym.make("icecarve_env:IceCarve-v1")`` without the import.

Versions (Gymnasium's rule: a change to what an env returns for the same actions gets a new version):
v1 takes the jet's heat from impinging-jet correlations (sim/jet.py) instead of a fixed coefficient, speeds up
the ice's storage alone (``thermal_factor``; the air keeps its heat capacity) and is re-tuned to that heat;
v0 is gone (``gym.make("IceCarve-v0")`` raises Gymnasium's DeprecatedEnv naming v1).
"""

from gymnasium.envs.registration import register

from .config import EnvConfig, RewardWeights

#: Default episode length (env steps) at registration; override with gym.make(..., max_episode_steps=N).
DEFAULT_MAX_EPISODE_STEPS = 400

# gym.make_vec("IceCarve-v1", num_envs=N) builds the batched IceCarveVectorEnv (one simulation of N worlds).
register(id="IceCarve-v1", entry_point="icecarve_env.env:IceCarveEnv",
         vector_entry_point="icecarve_env.vector:IceCarveVectorEnv", max_episode_steps=DEFAULT_MAX_EPISODE_STEPS)

__all__ = ["DEFAULT_MAX_EPISODE_STEPS", "EnvConfig", "RewardWeights"]

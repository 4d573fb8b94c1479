"""IceCarve-v0: a Gymnasium environment for carving a symbol into ice with heat emitters (over ``sim``).

``import icecarve_env; gym.make("IceCarve-v0")``, or ``gym.make("icecarve_env:IceCarve-v0")`` without the import.
"""

from gymnasium.envs.registration import register

from .config import EnvConfig, RewardWeights

#: Default episode length (env steps) at registration; override with gym.make(..., max_episode_steps=N).
DEFAULT_MAX_EPISODE_STEPS = 400

# gym.make_vec("IceCarve-v0", num_envs=N) builds the batched IceCarveVectorEnv (one simulation of N worlds).
register(id="IceCarve-v0", entry_point="icecarve_env.env:IceCarveEnv",
         vector_entry_point="icecarve_env.vector:IceCarveVectorEnv", max_episode_steps=DEFAULT_MAX_EPISODE_STEPS)

__all__ = ["DEFAULT_MAX_EPISODE_STEPS", "EnvConfig", "RewardWeights"]

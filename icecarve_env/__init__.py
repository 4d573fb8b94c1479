"""IceCarve-v2: a Gymnasium environment for carving a symbol into ice with heat emitters (over ``sim``).

``import icecarve_env; gym.make("IceCarve-v2")``, or ``gym.make("icecarve_env:IceCarve-v2")`` without the import.

Versions (Gymnasium's rule: a change to what an env returns for the same actions gets a new version):
v2 rewards progress as the change of the unclipped match score (no dead zone, off-target melt counted once) and
adds the ``deficit`` and ``emitter_maps`` observations; v1 took the jet's heat from impinging-jet
correlations (sim/jet.py) and sped up the ice's storage alone; v0 was the first release. ``gym.make`` of v0 or v1
raises Gymnasium's DeprecatedEnv naming v2.
"""

from gymnasium.envs.registration import register

from .config import EnvConfig, RewardWeights

#: Default episode length (env steps) at registration; override with gym.make(..., max_episode_steps=N).
DEFAULT_MAX_EPISODE_STEPS = 400

# gym.make_vec("IceCarve-v2", num_envs=N) builds the batched IceCarveVectorEnv (one simulation of N worlds).
register(id="IceCarve-v2", entry_point="icecarve_env.env:IceCarveEnv",
         vector_entry_point="icecarve_env.vector:IceCarveVectorEnv", max_episode_steps=DEFAULT_MAX_EPISODE_STEPS)

__all__ = ["DEFAULT_MAX_EPISODE_STEPS", "EnvConfig", "RewardWeights"]

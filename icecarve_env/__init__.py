"""IceCarve-v2: a Gymnasium environment for carving a symbol into ice with heat emitters (over ``sim``).

``import icecarve_env; gym.make("IceCarve-v2")``, or ``gym.make("icecarve_env:IceCarve-v2")`` without the import.

Versions (Gymnasium's rule: a change to what an env returns for the same actions gets a new version):
v2 rewards progress as the change of the unclipped match score (no dead zone, off-target melt counted once) and
adds the ``deficit``, ``emitter_maps`` and ``time_left`` observations, a ``goto`` action mode and an episode
``horizon`` the env counts itself (no registered ``TimeLimit``: pass ``horizon=N``, or ``"auto"``); v1 took the
jet's heat from impinging-jet correlations (sim/jet.py) and sped up the ice's storage alone; v0 was the first
release. ``gym.make`` of v0 or v1 raises Gymnasium's DeprecatedEnv naming v2.
"""

from gymnasium.envs.registration import register

from .config import EnvConfig, RewardWeights

#: Default episode length (env steps, ``EnvConfig.horizon``); override with gym.make(..., horizon=N).
DEFAULT_HORIZON = EnvConfig.horizon

# gym.make_vec("IceCarve-v2", num_envs=N) builds the batched IceCarveVectorEnv (one simulation of N worlds).
register(id="IceCarve-v2", entry_point="icecarve_env.env:IceCarveEnv",
         vector_entry_point="icecarve_env.vector:IceCarveVectorEnv")

__all__ = ["DEFAULT_HORIZON", "EnvConfig", "RewardWeights"]

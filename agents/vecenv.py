"""Stable-Baselines3 ``VecEnv`` over a Gymnasium ``VectorEnv`` that autoresets in the same step.

SB3 expects what a ``SAME_STEP`` vector env does: a finished env is reset inside ``step`` and its last
observation travels in ``info["terminal_observation"]``. This adapter only reshapes the data: batched info
dicts become SB3's list of per-env dicts, ``final_obs`` becomes ``terminal_observation`` and a truncation
that is not a termination sets ``TimeLimit.truncated`` (so SB3 bootstraps the value there).

    from agents.vecenv import SB3VecEnv
    venv = VecMonitor(SB3VecEnv(gym.make_vec("IceCarve-v2", num_envs=64, device="cuda:0")))
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

#: batched info keys that are bookkeeping rather than per-env values
_SKIP = {"final_obs", "final_info"}


class SB3VecEnv(VecEnv):
    """Wrap a ``gymnasium.vector.VectorEnv`` with ``AutoresetMode.SAME_STEP`` as an SB3 ``VecEnv``."""

    def __init__(self, venv: VectorEnv):
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with autoreset_mode SAME_STEP (SB3's convention), "
                             f"got {mode!r}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    # SB3 API -------------------------------------------------------------------------------------------------
    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else [s for s in self._seeds]
        obs, infos = self.venv.reset(seed=seeds)
        self.reset_infos = self._split(infos)
        self._seeds = [None] * self.num_envs  # seeds apply to the next reset only (SB3's convention)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, term, trunc, infos = self.venv.step(self._actions)
        dones = np.logical_or(term, trunc)
        per_env = self._split(infos.get("final_info", infos) if dones.any() else infos)
        if dones.any():
            now = self._split(infos)  # the new episodes' first infos for the envs that did not finish
            per_env = [per_env[i] if dones[i] else now[i] for i in range(self.num_envs)]
        for i in np.nonzero(dones)[0]:
            per_env[i]["terminal_observation"] = infos["final_obs"][i]
            per_env[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, rew.astype(np.float32), dones, per_env

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list:
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    # Helpers -------------------------------------------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)

    def _split(self, infos: dict) -> list[dict]:
        """Gymnasium's batched info (arrays + ``_key`` masks, nested dicts) -> one dict per env."""
        out: list[dict] = [{} for _ in range(self.num_envs)]
        for k, v in infos.items():
            if k.startswith("_") or k in _SKIP:
                continue
            mask = infos.get("_" + k, np.ones(self.num_envs, dtype=bool))
            if isinstance(v, dict):
                sub = self._split(v)
                for i in range(self.num_envs):
                    if mask[i]:
                        out[i][k] = sub[i]
                continue
            for i in range(self.num_envs):
                if mask[i]:
                    x = v[i]
                    out[i][k] = x.item() if isinstance(x, np.generic) else x
        return out

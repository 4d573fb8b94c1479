"""agents.extractors.CarveCNN: builds on IceCarve's dict observation at every map size, trains in SB3."""

import gymnasium as gym
import numpy as np
import pytest

import icecarve_env  # noqa: F401

pytest.importorskip("stable_baselines3")


@pytest.mark.parametrize("map_resolution", [8, 32])
def test_carve_cnn_extracts_features_from_the_observation_at_any_map_size(device, map_resolution):
    """The output size does not depend on the map size; every input changes it (maps and vectors reach it)."""
    import torch

    from agents.extractors import CarveCNN

    env = gym.make("IceCarve-v2", preset="column", device=device, map_resolution=map_resolution)
    ex = CarveCNN(env.observation_space)
    obs, _ = env.reset(seed=0)
    batch = {k: torch.as_tensor(v[None]) for k, v in obs.items()}
    out = ex(batch)
    assert out.shape == (1, ex.features_dim) == (1, 192)
    for k in obs:
        moved = {**batch, k: batch[k] + 0.5}
        assert not torch.allclose(ex(moved), out), k


def test_carve_cnn_trains_in_ppo_and_is_named_in_yaml_by_its_import_path(device, tmp_path):
    """PPO with CarveCNN runs a rollout and an update on the batched column env; agents.train's yaml reader turns
    ``features_extractor_class: agents.extractors.CarveCNN`` into the class; a wrong path is refused naming it."""
    import argparse

    from stable_baselines3 import PPO

    from agents.extractors import CarveCNN
    from agents.train import load_hyperparams
    from agents.vecenv import SB3VecEnv
    from icecarve_env.vector import IceCarveVectorEnv

    venv = SB3VecEnv(IceCarveVectorEnv(2, preset="column", device=device, target="square", horizon=16))
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(features_extractor_class=CarveCNN))
    before = [p.detach().clone() for p in model.policy.features_extractor.parameters()]
    model.learn(total_timesteps=32)
    after = list(model.policy.features_extractor.parameters())
    assert any(not np.allclose(a.detach().numpy(), b.numpy()) for a, b in zip(after, before, strict=True))

    for path, ok in (("agents.extractors.CarveCNN", True), ("agents.extractors.NoSuch", False)):
        yml = tmp_path / "h.yml"
        yml.write_text("IceCarve-v2:\n  n_envs: 1\n  n_timesteps: 100\n  policy: MultiInputPolicy\n"
                       f"  policy_kwargs:\n    features_extractor_class: {path}\n")
        args = argparse.Namespace(hyperparams=str(yml), algo="ppo", params=[], preset=None, targets=None,
                                  horizon=None, obs_mode=None, timesteps=None, n_envs=None)
        if ok:
            _, algo = load_hyperparams(args)
            assert algo["policy_kwargs"]["features_extractor_class"] is CarveCNN
        else:
            with pytest.raises(SystemExit, match="NoSuch"):
                load_hyperparams(args)

"""A features extractor for IceCarve's dict observation: a small CNN over the maps, an MLP over the vectors.

Stable-Baselines3's ``CombinedExtractor`` runs its NatureCNN only on images of at least 36 x 36 pixels and
flattens smaller ones, so on IceCarve's 8-32 cell maps the default policy is an MLP on every pixel. ``CarveCNN``
stacks every (1, H, W) map of the observation (depth, target and whatever maps a version adds) as channels of
one convolutional trunk -- three 3 x 3 convolutions, the last two with stride 2, then adaptive average pooling to
4 x 4, so any map size from 4 x 4 works and the output size does not depend on it -- and concatenates its
features with an MLP's over the vector entries (the emitters' positions and powers).

    from agents.extractors import CarveCNN
    PPO("MultiInputPolicy", env, policy_kwargs=dict(features_extractor_class=CarveCNN))

In a zoo-format hyperparameter file (agents/hyperparams/*.yml, read by ``python -m agents.train``) name it by its
import path, ``policy_kwargs: {features_extractor_class: agents.extractors.CarveCNN}``; rl-zoo3 evaluates
``policy_kwargs`` as a Python expression, so there it is
``policy_kwargs: "dict(features_extractor_class=__import__('agents.extractors', fromlist=['x']).CarveCNN)"``.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class CarveCNN(BaseFeaturesExtractor):
    """CNN over the observation's (1, H, W) maps stacked as channels, MLP over its 1-D entries, concatenated.

    Args:
        observation_space: a ``gymnasium.spaces.Dict`` of Boxes: maps of shape (1, H, W) (all the same H, W) and
            vectors of shape (n,).
        channels: the convolutions' widths.
        map_features: size of the maps' feature vector.
        vector_features: size of the vectors' feature vector.
    """

    def __init__(self, observation_space: gym.spaces.Dict, channels: tuple[int, int, int] = (32, 64, 64),
                 map_features: int = 128, vector_features: int = 64):
        if not isinstance(observation_space, gym.spaces.Dict):
            raise ValueError(f"CarveCNN needs a Dict observation space (obs_mode='dict'), got {observation_space}")
        maps = [k for k, s in observation_space.spaces.items() if len(s.shape) == 3]
        vectors = [k for k, s in observation_space.spaces.items() if len(s.shape) == 1]
        other = set(observation_space.spaces) - set(maps) - set(vectors)
        if not maps or other:
            raise ValueError(f"CarveCNN needs (1, H, W) maps and 1-D vectors, got {observation_space}")
        sizes = {observation_space.spaces[k].shape[1:] for k in maps}
        if len(sizes) != 1 or min(next(iter(sizes))) < 4:
            raise ValueError(f"CarveCNN's maps must share one size of at least 4 x 4, got {sorted(sizes)}")
        n_vec = sum(int(observation_space.spaces[k].shape[0]) for k in vectors)
        super().__init__(observation_space, features_dim=map_features + (vector_features if n_vec else 0))
        self.maps, self.vectors = maps, vectors
        in_ch = sum(int(observation_space.spaces[k].shape[0]) for k in maps)
        c1, c2, c3 = channels
        self.cnn = nn.Sequential(
            nn.Conv2d(in_ch, c1, 3, padding=1), nn.ReLU(),
            nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten(),
            nn.Linear(c3 * 16, map_features), nn.ReLU(),
        )
        self.mlp = nn.Sequential(nn.Linear(n_vec, vector_features), nn.ReLU()) if n_vec else None

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        x = torch.cat([observations[k].float() for k in self.maps], dim=1)
        out = [self.cnn(x)]
        if self.mlp is not None:
            out.append(self.mlp(torch.cat([observations[k].float() for k in self.vectors], dim=1)))
        return torch.cat(out, dim=1)

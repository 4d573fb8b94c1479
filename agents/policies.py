"""A goal-map policy for IceCarve's ``action_mode="goto"``: a fully convolutional net that scores every map cell as
the place to heat next, in Stable-Baselines3's ActorCriticPolicy so that PPO trains, saves and loads it.

Why this shape: the decision "where next" is local and the same everywhere on the block (carry on along the
stroke, dwell until the cell is deep enough, hop to the nearest unfinished stroke), so a translation-equivariant
net that outputs a map of scores, read out at its peak, generalises to targets it has never seen far better than
a CNN whose flattened features must encode two coordinates. The trunk sees the observation's maps, each emitter's
distance map (from the ``emitters`` vector), ``time_left`` as a plane and two coordinate planes (CoordConv: the
block's edges matter), through 3 x 3 convolutions dilated 1, 2, 4, 8, 1 (receptive field 33 cells, the whole
default map) at full resolution. Per emitter it outputs

* a goal logit map on the half-cell lattice (cell centres, edges and corners: where the tracer's stops lie; the
  heads' 4 sub-positions per cell are pixel-shuffled): the action's goal is its peak refined by the
  softmax-weighted mean over the 3 x 3 lattice points around it (a plain soft-argmax would average two equally
  good goals into a bad one between them; a sharp map gives the lattice point itself, so a dwelling emitter
  stays exactly where it is);
* a power logit map, read out at the goal: the action's power is tanh of it.

These are the Gaussian's means of SB3's DiagGaussian (``predict(deterministic=True)`` returns them), so PPO can
fine-tune what imitation taught; the value comes from pooled trunk features. :func:`imitation_loss` is the
behaviour-cloning loss (cross-entropy of the goal map against the teacher's goal on the lattice, binary
cross-entropy of the power), used by ``agents/imitate.py``.

    from agents.policies import CarvePolicy
    PPO(CarvePolicy, env)   # env with obs_mode="dict", action_mode="goto"
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["CarvePolicy", "GoalMapNet", "imitation_loss"]

MAP_KEYS = ("depth", "target", "deficit", "emitter_maps")
DILATIONS = (1, 2, 4, 8, 1)
#: weight of a teacher step that moves on, relative to one that dwells (see imitation_loss); 1: agents/imitate.py
#: keeps only a third of the dwelling steps instead, which weighs the same for less cloning time
MOVE_WEIGHT = 1.0


class GoalMapNet(BaseFeaturesExtractor):
    """The trunk and heads (see the module docstring); ``forward`` returns [action means (3 ne), value features].

    Args:
        observation_space: IceCarve-v2's Dict observation space.
        channels: width of the trunk's convolutions.
        value_features: size of the pooled features the value head gets.
    """

    def __init__(self, observation_space: gym.spaces.Dict, channels: int = 16, value_features: int = 32):
        if not isinstance(observation_space, gym.spaces.Dict) or not set(MAP_KEYS + ("emitters", "time_left")) \
                <= set(observation_space.spaces):
            raise ValueError(f"GoalMapNet needs IceCarve-v2's dict observation (obs_mode='dict'), got "
                             f"{observation_space}")
        ne = observation_space["emitters"].shape[0] // 3
        ny, nx = observation_space["depth"].shape[1:]
        super().__init__(observation_space, features_dim=3 * ne + value_features)
        self.ne, self.nx, self.ny = ne, nx, ny
        in_ch = sum(observation_space[k].shape[0] for k in MAP_KEYS) + ne + 3
        layers: list[nn.Module] = []
        c = in_ch
        for d in DILATIONS:
            layers += [nn.Conv2d(c, channels, 3, padding=d, dilation=d), nn.ReLU()]
            c = channels
        # channels-last convolutions: 1.6 x faster forward and backward on a 2-core CPU (oneDNN's layout)
        self.trunk = nn.Sequential(*layers).to(memory_format=torch.channels_last)
        # goal and power logits per emitter on the half-cell lattice (4 sub-positions per cell, pixel-shuffled)
        self.heads = nn.Conv2d(channels + in_ch, 8 * ne, 1)
        self.value = nn.Sequential(nn.Linear(2 * channels + 1, value_features), nn.ReLU())
        # cell centres, and the half-cell lattice, in the action's scale ([-1, 1] over the work area)
        self.register_buffer("gx", (2.0 * (torch.arange(nx) + 0.5) / nx - 1.0).float(), persistent=False)
        self.register_buffer("gy", (2.0 * (torch.arange(ny) + 0.5) / ny - 1.0).float(), persistent=False)
        self.register_buffer("fx", lattice(nx), persistent=False)
        self.register_buffer("fy", lattice(ny), persistent=False)

    def _planes(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        B = obs["depth"].shape[0]
        e = obs["emitters"].float().reshape(B, self.ne, 3)
        dx = self.gx.view(1, 1, 1, -1) - e[:, :, 0, None, None]
        dy = self.gy.view(1, 1, -1, 1) - e[:, :, 1, None, None]
        dist = torch.sqrt(dx * dx + dy * dy + 1e-12) / 2.0  # (B, ne, ny, nx), 1 = the work area's width
        left = obs["time_left"].float().view(B, 1, 1, 1).expand(B, 1, self.ny, self.nx)
        cx = self.gx.view(1, 1, 1, -1).expand(B, 1, self.ny, self.nx)
        cy = self.gy.view(1, 1, -1, 1).expand(B, 1, self.ny, self.nx)
        planes = torch.cat([obs[k].float() for k in MAP_KEYS] + [dist, left, cx, cy], dim=1)
        return planes.contiguous(memory_format=torch.channels_last)

    def logits(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(goal logits (B, ne, 2 ny, 2 nx) and power logits (B, ne, 2 ny, 2 nx) on the half-cell lattice, trunk
        features (B, C, ny, nx))."""
        x = self._planes(obs)
        h = self.trunk(x)
        out = F.pixel_shuffle(self.heads(torch.cat([h, x], dim=1)), 2)
        return out[:, : self.ne], out[:, self.ne:], h

    def readout(self, goal_logits: torch.Tensor, power_logits: torch.Tensor) -> torch.Tensor:
        """Action means (B, 3 ne): goal (x, y) refined around the goal map's peak, tanh(power logit) there."""
        B, ne, ny, nx = goal_logits.shape
        flat = goal_logits.reshape(B, ne, -1)
        peak = flat.argmax(dim=-1)
        iy, ix = peak // nx, peak % nx
        # the 3 x 3 lattice points around the peak (clamped at the map's edge), softmax-weighted
        off = torch.tensor([-1, 0, 1], device=goal_logits.device)
        wy = (iy[..., None] + off).clamp(0, ny - 1)  # (B, ne, 3)
        wx = (ix[..., None] + off).clamp(0, nx - 1)
        idx = (wy[..., :, None] * nx + wx[..., None, :]).reshape(B, ne, 9)
        w = torch.softmax(torch.gather(flat, -1, idx), dim=-1)
        x = (w * self.fx[wx[..., None, :].expand(B, ne, 3, 3).reshape(B, ne, 9)]).sum(-1)
        y = (w * self.fy[wy[..., :, None].expand(B, ne, 3, 3).reshape(B, ne, 9)]).sum(-1)
        p = torch.tanh((w * torch.gather(power_logits.reshape(B, ne, -1), -1, idx)).sum(-1))
        return torch.stack([x, y, p], dim=-1).reshape(B, 3 * ne)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        g, p, h = self.logits(obs)
        pooled = torch.cat([h.mean(dim=(2, 3)), h.amax(dim=(2, 3)), obs["time_left"].float().reshape(-1, 1)], dim=1)
        return torch.cat([self.readout(g, p), self.value(pooled)], dim=1)


class _ActionMeans(nn.Module):
    """The action net: the first ``n`` features are already the action means."""

    def __init__(self, n: int):
        super().__init__()
        self.n = n

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return latent[:, : self.n]


class CarvePolicy(ActorCriticPolicy):
    """SB3 actor-critic over :class:`GoalMapNet` (see the module docstring): the extractor gives the action means
    directly (no policy MLP); the value MLP reads the pooled features. Defaults: ``log_std_init=-2`` (PPO
    explores around what imitation taught, not over the whole block), no orthogonal re-initialisation."""

    def __init__(self, observation_space: gym.spaces.Space, action_space: gym.spaces.Box, lr_schedule, **kwargs: Any):
        kwargs.setdefault("features_extractor_class", GoalMapNet)
        kwargs.setdefault("net_arch", dict(pi=[], vf=[64]))
        kwargs.setdefault("log_std_init", -2.0)
        kwargs.setdefault("ortho_init", False)
        kwargs.setdefault("share_features_extractor", True)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = _ActionMeans(int(self.action_space.shape[0]))
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


def lattice(n: int) -> torch.Tensor:
    """The half-cell lattice of a map side of ``n`` cells in the action's scale: points k / 2 cells from the first
    cell's centre, k = 0 .. 2 n - 1 (cell centres, edges and corners: where the tracer's stops lie)."""
    return ((torch.arange(2 * n) + 1.0) / n - 1.0).float()


def goal_targets(goal: torch.Tensor, nx: int, ny: int) -> torch.Tensor:
    """The teacher's goals (B, ne, 2) in the action's scale as bilinear weights on the half-cell lattice of
    (nx, ny) points, (B, ne, ny, nx) (one-hot for a goal on the lattice)."""
    B, ne, _ = goal.shape
    fx = ((goal[..., 0] + 1.0) * nx / 2.0 - 1.0).clamp(0, nx - 1)
    fy = ((goal[..., 1] + 1.0) * ny / 2.0 - 1.0).clamp(0, ny - 1)
    x0, y0 = fx.floor().long().clamp(max=nx - 2), fy.floor().long().clamp(max=ny - 2)
    ax, ay = fx - x0, fy - y0
    t = torch.zeros(B, ne, ny * nx, device=goal.device)
    for dy, wy in ((0, 1 - ay), (1, ay)):
        for dx, wx in ((0, 1 - ax), (1, ax)):
            t.scatter_add_(-1, ((y0 + dy) * nx + (x0 + dx))[..., None], (wy * wx)[..., None])
    return t.reshape(B, ne, ny, nx)


def imitation_loss(net: GoalMapNet, obs: dict[str, torch.Tensor], action: torch.Tensor,
                   move_weight: float = MOVE_WEIGHT) -> tuple[torch.Tensor, dict]:
    """Behaviour-cloning loss of ``net`` against teacher goto ``action`` (B, 3 ne): cross-entropy of the goal map
    against the teacher's goal (on the half-cell lattice) + binary cross-entropy of the power read out at the
    teacher's goal. Steps where the teacher moves on weigh ``move_weight`` times a dwelling step's (they are a
    fifth of the tracer's steps and every one of them decides where the next few steps' heat goes). Returns (loss,
    {"goal": ..., "power": ...} as floats)."""
    g, p, _ = net.logits(obs)
    B, ne, ny, nx = g.shape
    a = action.reshape(B, ne, 3)
    t = goal_targets(a[..., :2], nx, ny)
    e = obs["emitters"].reshape(B, ne, 3)
    w = 1.0 + (move_weight - 1.0) * ((a[..., :2] - e[..., :2]).abs().amax(-1) > 1e-3).float()  # (B, ne)
    w = w / w.mean()
    logp = F.log_softmax(g.reshape(B, ne, -1), dim=-1).reshape(B, ne, ny, nx)
    goal = -(w * (t * logp).sum(dim=(2, 3))).mean()
    power_logit = (t * p).sum(dim=(2, 3))
    on = (a[..., 2] > 0).float()
    # the action's power is tanh(z) = 2 sigmoid(2 z) - 1: a Bernoulli of "on" with logit 2 z
    power = (w * F.binary_cross_entropy_with_logits(2.0 * power_logit, on, reduction="none")).mean()
    return goal + power, {"goal": float(goal.detach()), "power": float(power.detach())}

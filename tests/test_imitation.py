"""The goal-map policy (agents/policies.py) and DAgger (agents/imitate.py): shapes, the cloning loss, a short run."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import icecarve_env  # noqa: F401  (registers IceCarve-v2)
from agents.imitate import dagger, held_out_score
from agents.policies import CarvePolicy, goal_targets, imitation_loss, lattice

SMALL = dict(preset="column", action_mode="goto", horizon=24, block_size=(0.04, 0.04, 0.01),
             target_min_stroke=0.008)


def _model(env):
    from stable_baselines3 import PPO

    return PPO(CarvePolicy, env, n_steps=16, batch_size=16, n_epochs=1, device="cpu", seed=0)


def test_goal_targets_put_the_goal_at_their_mean():
    """The teacher's goal on the half-cell lattice of an 8 x 8 map: one-hot for a cell corner or centre, bilinear
    off the lattice; the weights sum to 1 and their mean is the goal."""
    goal = torch.tensor([[[0.0, 0.0]], [[-0.8125, 0.3]], [[0.875, -0.875]]])  # corner, anywhere, a cell centre
    t = goal_targets(goal, 16, 16)
    assert torch.allclose(t.sum(dim=(2, 3)), torch.ones(3, 1))
    assert t[0].max() == 1.0 and t[2].max() == 1.0 and t[1].max() < 1.0
    gx = lattice(8)
    mx = (t.sum(dim=2) * gx).sum(-1)
    my = (t.sum(dim=3) * gx).sum(-1)
    assert torch.allclose(torch.stack([mx, my], -1), goal, atol=1e-6)


def test_carve_policy_acts_in_the_space_saves_loads_and_trains_in_ppo(device, tmp_path):
    """The policy's mean action is in the action space, survives save/load unchanged, and PPO updates it."""
    from stable_baselines3 import PPO

    env = gym.make("IceCarve-v2", device=device, target="L", **SMALL)
    model = _model(env)
    obs, _ = env.reset(seed=0)
    a = model.predict(obs, deterministic=True)[0]
    assert env.action_space.contains(a)
    model.save(tmp_path / "m")
    again = PPO.load(tmp_path / "m", device="cpu")
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], a)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(32)
    assert any(not torch.equal(p, q) for p, q in zip(model.policy.parameters(), before, strict=True))


def test_cloning_fits_a_teacher_goal(device):
    """A few Adam steps of the cloning loss on one observation bring the policy's goal onto the teacher's (a
    cell corner, within 0.2 cells) and its power to the teacher's."""
    env = gym.make("IceCarve-v2", device=device, target="L", **SMALL)
    model = _model(env)
    obs, _ = env.reset(seed=0)
    ob = {k: torch.as_tensor(v[None]) for k, v in obs.items()}
    teacher = torch.tensor([[0.25, -0.5, 1.0]])  # 8 x 8 map: a cell corner
    net = model.policy.features_extractor
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        loss, _ = imitation_loss(net, ob, teacher)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    a = model.predict(obs, deterministic=True)[0]
    assert float(loss.detach()) < 0.5 * first
    np.testing.assert_allclose(a[:2], teacher[0, :2].numpy(), atol=0.2 * 2 / 8)
    assert a[2] > 0.5


def test_dagger_runs_and_logs_its_learning_curve(device, tmp_path):
    """Two DAgger iterations over two batched worlds: the data grows, beta halves, the held-out score is logged."""
    env = gym.make("IceCarve-v2", device=device, target="L", **SMALL)
    model = _model(env)
    rows = dagger(model, SMALL, ["letter:L", "shape:plus"], device, n_envs=2, iterations=2, episodes=2, epochs=1,
                  log_dir=tmp_path, progress=False)
    assert [r["beta"] for r in rows] == [1.0, 0.5]
    assert rows[1]["samples"] > rows[0]["samples"] > 0 and rows[1]["env_steps"] >= rows[1]["samples"]
    assert all(0.0 <= r["held_out_score"] <= 1.0 for r in rows)
    assert (tmp_path / "imitation.csv").read_text().count("\n") == 3
    with pytest.raises(ValueError, match="goto"):
        dagger(model, dict(SMALL, action_mode="velocity"), ["L"], device, 2, 1, 1, 1, progress=False)


def test_held_out_score_of_the_tracer_is_high(device):
    """The scorer itself: trace (goto) on the held-out masks at the column level scores well, idle scores 0."""
    from agents.baselines import make_policy

    kw = dict(preset="column", action_mode="goto", horizon="auto")
    env = gym.make("IceCarve-v2", device=device, **kw)
    trace = make_policy("trace", env)
    score, iou = held_out_score(trace, kw, device)
    idle = make_policy("idle", env)
    assert score > 0.8 and iou > 0.95
    assert held_out_score(idle, kw, device)[0] == 0.0

"""The gradient planner (agents/planner.py) on a small block at the column level: it improves on its initial path,
its actions lie in the action space and the env executes them to the score it planned."""

from __future__ import annotations

import numpy as np
import pytest

from agents.planner import execute, initial_actions, plan, resequence, squash, unsquash


def _env(device, preset="column", **kw):
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    # The block of tests/test_column.py's rollout test: the tape's kernel variants are shared.
    task = dict(target="square", block_size=(0.025, 0.025, 0.01), target_min_stroke=0.006, horizon=16,
                score_threshold=1.0)
    return gym.make("IceCarve-v2", preset=preset, device=device, **{**task, **kw}).unwrapped


def test_squash_is_c1_inside_the_bounds_and_inverts():
    x = np.linspace(-6.0, 6.0, 2001)
    y, dy = squash(x)
    assert np.abs(y).max() <= 1.0 and np.abs(y[np.abs(x) < 2.0]).max() < 1.0
    assert (np.diff(y[np.abs(x) < 2.0]) > 0).all()
    np.testing.assert_allclose(np.gradient(y, x), dy, atol=2e-3)
    inner = np.abs(x) <= 0.9
    np.testing.assert_array_equal(y[inner], x[inner])
    np.testing.assert_allclose(unsquash(y[np.abs(x) < 2.0]), x[np.abs(x) < 2.0], atol=1e-6)


def _walk(start, actions, reach, lo, hi):
    """Executed positions and powers of velocity actions (S, 3) of one emitter."""
    p, out = np.asarray(start, dtype=np.float64), []
    for a in actions:
        p = np.clip(p + a[:2] * reach, lo, hi)
        out.append((p.copy(), (a[2] + 1.0) / 2.0))
    return out


def test_resequencing_visits_the_demanding_steps_nearest_first_and_gives_them_the_spare_time():
    """Steps with no demand are dropped, the rest visited nearest first (here not in the path's order), reached at
    full speed unpowered where the jump is long, and the spare steps go to the demanding ones as slower crossings;
    every action lies in [-1, 1]."""
    r, lo, hi = 0.01, np.zeros(2), np.ones(2)
    xs = np.array([0, 8, 1, 9, 5, 6, 7, 10, 2, 3, 4, 11], dtype=np.float64) * r
    pos = np.stack([xs, np.full(12, 0.5)], axis=1)[:, None]  # (S, 1, 2)
    demand = np.full((12, 1), -0.5)
    demand[:4, 0] = [1.0, 1.0, 1.0, 3.0]  # at x = 0, 8, 1, 9 (in reaches)
    start = np.array([[0.0, 0.5]])
    a = resequence(start, pos, np.full((12, 1), 0.5), demand, r, lo, hi)
    assert a.shape == (12, 3) and np.abs(a).max() <= 1.0
    walk = _walk(start[0], a, r, lo, hi)
    powered = [round(float(p[0]) / r, 6) for p, pw in walk if pw > 0.0]
    travel = [round(float(p[0]) / r, 6) for p, pw in walk if pw == 0.0]
    assert travel == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]  # from x = 1 to 8 at full speed, unpowered
    # nearest first (0, 1, 8, 9, not the path's 0, 8, 1, 9); the two spare steps: one to the most demanding
    # step (x = 9, the last: in place), one by the largest remainder (x = 0: a slower crossing toward x = 1)
    assert powered == [0.0, 0.5, 1.0, 8.0, 9.0, 9.0]


@pytest.mark.parametrize("init", ["trace", "raster"])
def test_a_short_plan_improves_on_its_initial_path_within_the_action_space(device, init):
    """Eight iterations on a 16-step episode raise the score over the initial path's within the tracer's heat,
    in seconds; the plan's actions lie in the action space, and the env executes them to the planned score."""
    env = _env(device)
    env.reset(seed=0)
    p = plan(env, init=init, iterations=8, progress=False)
    print(f"\n{init}: score {p.init_score:.4f} -> {p.score:.4f}, heat {p.init_heat:.3f} -> {p.heat:.3f} J "
          f"(budget {p.heat_budget:.3f}), {p.wall_s:.1f} s")
    assert p.score > p.init_score + 0.01
    assert p.heat <= p.heat_budget
    assert p.wall_s < 60.0
    assert p.actions.shape == (16, 3) and p.actions.dtype == np.float32
    assert all(env.action_space.contains(a) for a in p.actions)
    info = execute(env, p.actions)
    assert info["steps"] == 16
    assert info["score"] == pytest.approx(p.score, abs=1e-5)
    assert info["heat_injected"] == pytest.approx(p.heat, rel=1e-4)


def test_initial_paths_and_bad_input(device):
    env = _env(device)
    env.reset(seed=0)
    raster = initial_actions(env, "raster")
    assert raster.shape == (16, 3) and np.abs(raster).max() <= 1.0
    trace = initial_actions(env, "trace", steps=5)
    assert trace.shape == (5, 3)
    assert env.steps_taken == 0  # the tracer ran on a snapshot
    for kw, match in ((dict(init="spiral"), "init"), (dict(iterations=-1), "iterations"),
                      (dict(learning_rate=0.0), "learning_rate"), (dict(heat_budget=-1.0), "heat_budget"),
                      (dict(init=np.full((4, 3), 2.0)), "init actions")):
        with pytest.raises(ValueError, match=match):
            plan(env, progress=False, **kw)
    env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="freshly reset"):
        plan(env, iterations=1, progress=False)


@pytest.mark.parametrize("action_mode", ["velocity", "goto"])
def test_planner_policy_plans_on_a_column_twin_and_plays_the_plan(device, action_mode, play):
    """make_policy("planner", env) on a surface-flux env: at the first step it plans on a column twin reset to the
    observation's target and emitter start, then plays the plan (goto mode: the goals of the same path); every
    action lies in the action space and the episode carves."""
    from agents.baselines import make_policy

    env = _env(device, preset="surface_flux", action_mode=action_mode, horizon=8)
    policy = make_policy("planner", env, iterations=2, progress=False)
    obs, _ = env.reset(seed=3)
    start = env.emitter_positions
    planner = getattr(policy, "velocity_policy", policy)
    info = play(env, policy, obs)
    twin = planner._env
    np.testing.assert_allclose(twin.emitter_positions, start, atol=1e-8)  # the start read back from the observation
    assert twin.cfg.preset == "column" and twin.target_mask.sum() == env.target_mask.sum()
    assert planner.last.actions.shape == (8, 3)
    assert info["score"] > 0.0 and np.isfinite(info["score"])

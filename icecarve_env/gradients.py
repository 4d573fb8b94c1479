"""Gradients of an episode's outcome with respect to its actions, through the ``column`` level (sim.column).

:meth:`IceCarveEnv.differentiable_rollout` runs a short open-loop episode from the env's current state on Warp's
tape (sim.column.ColumnModel.rollout) and returns the carved map, the match score and the jets' heat with the
gradient of ``score - heat_weight * heat / heat_ref`` with respect to every action. The env's own state is left as
it was. Where the executed model has a kink, the gradient is taken through a smooth surrogate:

* the match score's |x| = |carved - target| is x tanh(x / eps) with eps = SCORE_EPS x the target depth (within
  0.25 eps of |x| where |x| < 2 eps, within 1e-3 eps beyond 4 eps; the returned ``score`` is the env's own, the
  smoothed one ``score_smooth``), and the score is not clipped at 0;
* the block edge's position clip is a soft clip, lo + s(x - lo) - s(x - hi) with s the softplus of width
  CLIP_WIDTH (the emitter's path moves by at most CLIP_WIDTH ln 2 from the env's near the edges, nowhere else).

The 0 C front needs none: the column level pins a melting cell at 0 C inside its implicit solve, so its melt
rate is continuous in the heat it gets, and the jet's radial profile is interpolated C1 (sim/column.py).
"""

from __future__ import annotations

import numpy as np

#: Width of the score's smooth |x|, a fraction of the target depth
SCORE_EPS = 0.05
#: Width of the soft position clip at the block's edge [m]
CLIP_WIDTH = 0.0005


def _softplus(x: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """width * log(1 + exp(x / width)) and its derivative (the logistic function), overflow-safe."""
    z = x / width
    return width * np.logaddexp(0.0, z), 0.5 * (1.0 + np.tanh(0.5 * z))


def soft_clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: float = CLIP_WIDTH):
    """(lo + s(x - lo) - s(x - hi), its derivative in x): x inside [lo, hi] away from the edges, lo or hi beyond."""
    a, da = _softplus(x - lo, width)
    b, db = _softplus(x - hi, width)
    return lo + a - b, da - db


def differentiable_rollout(env, actions, heat_weight: float = 0.0) -> dict:
    """See :meth:`icecarve_env.env.IceCarveEnv.differentiable_rollout`."""
    import sim.column as column

    u = env.unwrapped
    if u._target_mask is None:
        raise RuntimeError("call reset() before differentiable_rollout()")
    if not isinstance(u.sim, column.ColumnSimulation):
        raise ValueError(f"differentiable_rollout needs the column level (preset='column'), this env runs "
                         f"preset={u.cfg.preset!r}")
    if u.cfg.action_mode != "velocity":
        raise ValueError(f"differentiable_rollout takes velocity actions (action_mode='velocity'), this env has "
                         f"action_mode={u.cfg.action_mode!r}")
    if not (isinstance(heat_weight, (int, float)) and np.isfinite(heat_weight)):
        raise ValueError(f"heat_weight must be a finite number, got {heat_weight!r}")
    ne = u.cfg.n_emitters
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 * ne or len(a) < 1:
        raise ValueError(f"actions must be (steps >= 1, {3 * ne}) (the action space per step), got {a.shape}")
    if not np.isfinite(a).all() or np.abs(a).max() > 1.0:
        raise ValueError("actions must be finite and within the action space [-1, 1]")
    S = len(a)
    a = a.reshape(S, ne, 3)
    cfg = u.cfg
    reach = cfg.max_emitter_speed * cfg.step_duration
    # Emitter path: p_t = clip(p_{t-1} + a_t reach), softly; powers (a + 1) / 2.
    xy = np.empty((S, ne, 2))
    dclip = np.empty((S, ne, 2))
    p = u._emitter_xy.copy()
    for t in range(S):
        p, dclip[t] = soft_clip(p + a[t, :, :2] * reach, u._lo, u._hi)
        xy[t] = p
    positions = np.concatenate([xy, np.full((S, ne, 1), u._nozzle_z)], axis=-1)
    powers = (a[..., 2] + 1.0) / 2.0
    run = u.sim.rollout(positions.reshape(S, ne, 3), powers.reshape(S, ne), cfg.step_duration)

    # The carved map (ny, nx) of the final heights (nx, ny) [cells]: the highest column of each map cell.
    hc = run.heights[-1, 0].astype(np.float64)
    nx_c, ny_c = hc.shape
    nx, ny = u._nx, u._ny
    blocks = hc.reshape(nx, nx_c // nx, ny, ny_c // ny).transpose(0, 2, 1, 3).reshape(nx, ny, -1)
    pick = blocks.argmax(axis=-1)
    top = np.take_along_axis(blocks, pick[..., None], axis=-1)[..., 0]
    dx, nz = u.sim.config.spacing, u.sim.model.size[2]
    carved = np.maximum(nz - top, 0.0).T * dx  # (ny, nx)
    target = u._maps.depth_map[0]
    norm = float(u._maps.norm[0])
    eps = SCORE_EPS * cfg.target_depth
    x = carved - target
    th = np.tanh(x / eps)
    smooth_abs = x * th
    score_smooth = 1.0 - smooth_abs.sum() / norm
    exact = u._maps.evaluate(carved[None])
    heat = float(run.jet_heat.sum())
    objective = score_smooth - heat_weight * heat / u._heat_ref

    # d objective / d final heights: through the smooth |x| and depth = (nz - top) dx, to each map cell's column.
    d_carved = -(th + (x / eps) * (1.0 - th * th)) / norm  # (ny, nx)
    d_top = -dx * d_carved.T * (nz - top > 0.0)  # (nx, ny)
    d_blocks = np.zeros_like(blocks)
    np.put_along_axis(d_blocks, pick[..., None], d_top[..., None], axis=-1)
    d_hc = d_blocks.reshape(nx, ny, nx_c // nx, ny_c // ny).transpose(0, 2, 1, 3).reshape(nx_c, ny_c)
    d_jet = np.full((S, 1), -heat_weight / u._heat_ref)
    dpos, dpow = run.backward(d_hc[None], d_jet)
    dpos = dpos.reshape(S, ne, 3)[..., :2].astype(np.float64)
    dpow = dpow.reshape(S, ne).astype(np.float64)

    # Back through the path: z_t = p_{t-1} + a_t reach, p_t = clip(z_t).
    d_a = np.zeros((S, ne, 3))
    g = np.zeros((ne, 2))
    for t in range(S - 1, -1, -1):
        g = (g + dpos[t]) * dclip[t]  # d objective / d z_t
        d_a[t, :, :2] = g * reach
    d_a[..., 2] = dpow / 2.0
    return dict(objective=float(objective), score=float(exact["score"][0]), score_smooth=float(score_smooth),
                heat=heat, carved=carved, gradient=d_a.reshape(S, 3 * ne), positions=positions, powers=powers,
                position_gradient=dpos, power_gradient=dpow)

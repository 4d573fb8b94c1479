"""A gradient planner: a whole episode's emitter paths and powers optimised through the differentiable level.

:func:`plan` maximises the final match score minus the energy term of an episode, open loop, by Adam on the
gradients of ``IceCarveEnv.differentiable_rollout`` (the ``column`` level on Warp's tape, icecarve_env/gradients.py),
from an initial path: the ``trace`` policy's episode, or a plain raster over the target's bounding box, which
after a few iterations is re-sequenced by the gradient's demand for heat (:func:`resequence`: the one step that
reorders a path, which Adam's small moves cannot).

Parameterisation. The path is optimised in position space, not as velocities: each step t has a goal q_t [m] per
emitter, and the executed action is a_t = s((q_t - p_{t-1}) / R) with R the step's reach (max_emitter_speed x
step_duration) and s a squash that is the identity on [-S_LINEAR, S_LINEAR] and runs smoothly into (-1, 1)
beyond; p_t = clip(p_{t-1} + R a_t) as the env moves. Every action lies in the action space and the speed limit
holds exactly, and moving one goal moves the path near that step only: optimising velocities instead, Adam's
per-coordinate steps add up along the path (positions are sums of velocities), and one iteration from the tracer's
path drove its score from 0.84 to 0 (measured on "G"). Powers are s(u) per step. The gradient with respect to the
goals comes from the rollout's gradient with respect to each step's emitter position (``position_gradient``),
carried back through the path p_t(p_{t-1}, q_t).

Heat. With ``heat_budget`` (default: the heat the ``trace`` plan uses) the energy weight rises by dual ascent
while the plan uses more than the budget, and the plan returned is the best one within it (by the env's exact
score). The executed episode is the env's own: :func:`execute` replays the actions open loop, at any level.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

__all__ = ["Plan", "PlannerPolicy", "execute", "initial_actions", "plan", "planning_env", "resequence", "squash"]

#: The squash is the identity on [-S_LINEAR, S_LINEAR] (a path's ordinary moves are represented exactly there)
S_LINEAR = 0.9
#: Initial actions are taken at most this close to the bounds (the squash reaches +-1 only at infinity)
EDGE = 1e-3
#: Adam's moments
BETAS = (0.9, 0.999)
#: Dual ascent step of the energy weight per iteration, per relative heat over the budget (at 2 the plans from
#: the raster start overran the budget for tens of iterations; at 10 the heat oscillated about it)
DUAL_STEP = 5.0
#: Iteration at which a raster start is re-sequenced (:func:`resequence`): after a few iterations the powers show
#: where heat pays, and Adam has the rest of the iterations to refine the new path
RESEQUENCE_AT = 5


def squash(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s(x), s'(x)): the identity on [-S_LINEAR, S_LINEAR], beyond it S_LINEAR + (1 - S_LINEAR) tanh((|x| -
    S_LINEAR) / (1 - S_LINEAR)) with x's sign: C1, increasing, inside (-1, 1) (+-1 once tanh rounds to 1)."""
    x = np.asarray(x, dtype=np.float64)
    w = 1.0 - S_LINEAR
    beyond = np.abs(x) > S_LINEAR
    th = np.tanh((np.abs(x) - S_LINEAR) / w)
    y = np.where(beyond, np.sign(x) * (S_LINEAR + w * th), x)
    return y, np.where(beyond, 1.0 - th * th, 1.0)


def unsquash(y: np.ndarray) -> np.ndarray:
    """The inverse of :func:`squash` for y in (-1, 1)."""
    y = np.asarray(y, dtype=np.float64)
    w = 1.0 - S_LINEAR
    beyond = np.abs(y) > S_LINEAR
    inner = np.clip((np.abs(y) - S_LINEAR) / w, 0.0, 1.0 - 1e-12)
    return np.where(beyond, np.sign(y) * (S_LINEAR + w * np.arctanh(inner)), y)


@dataclasses.dataclass
class Plan:
    """A planned episode: ``actions`` (steps, 3 n_emitters) float32 in the action space (velocity mode), its
    ``score`` and jets' ``heat`` [J] on the planning level (the env's episode of those actions there), those of
    the initial path (``init_score``, ``init_heat``), the ``heat_budget`` [J] (None: none), per iteration ``history`` of
    (score, heat), and the planning ``wall_s`` [s]."""

    actions: np.ndarray
    score: float
    heat: float
    init_score: float
    init_heat: float
    heat_budget: float | None
    history: list
    wall_s: float


def planning_env(cfg, device: str | None = "cpu"):
    """A ``column``-level twin of the task ``cfg`` (an EnvConfig) with velocity actions and dict observations: the
    level :func:`plan` differentiates (IceCarve-v2 made with the same task fields)."""
    from icecarve_env.config import EnvConfig
    from icecarve_env.env import IceCarveEnv

    task = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(EnvConfig)
            if f.name not in ("preset", "n_emitters", "action_mode", "obs_mode")}
    return IceCarveEnv(preset="column", n_emitters=cfg.n_emitters, device=device, action_mode="velocity",
                       obs_mode="dict", **task)


def _horizon(u) -> int:
    h = u.episode_horizon
    if h is None:
        raise ValueError("plan needs an episode length: make the env with a horizon (an int or 'auto')")
    return int(h)


def initial_actions(env, init: str = "trace", steps: int | None = None) -> np.ndarray:
    """Velocity actions (steps, 3 n_emitters) of an initial path from the env's current state (left as it is):
    ``"trace"`` the tracer's episode (agents.baselines.TracePolicy, run on a snapshot; shorter if it ends early,
    then padded with still, unpowered steps), ``"raster"`` a boustrophedon over the target's bounding box (rows one
    map cell apart along x, at full speed, every emitter its own share of the rows, power 0.5 throughout: a
    raster gated by the target started from 0.51 on "G" but ended lower, 0.81 against 0.87 after 40 iterations),
    first reaching its corner unpowered, repeated until ``steps`` (default: the env's horizon)."""
    from .baselines import make_policy

    u = env.unwrapped
    ne = u.cfg.n_emitters
    steps = _horizon(u) if steps is None else int(steps)
    if init == "trace":
        snap = u.snapshot()
        policy = make_policy("trace", u)
        obs = u.observe()
        acts = []
        for _ in range(steps):
            a = policy(obs)
            acts.append(a)
            obs, _, term, trunc, _ = u.step(a)
            if term or trunc:
                break
        u.restore(snap)
        out = np.zeros((steps, 3 * ne))
        out[:, 2::3] = -1.0
        out[:len(acts)] = acts
        return out
    if init != "raster":
        raise ValueError(f"init must be 'trace' or 'raster', got {init!r}")
    mask = u.target_mask >= 0.5
    rows, cols = np.nonzero(mask)
    lo, hi = u.work_area
    cell = (hi - lo) / np.array(u.cfg.resolution)
    x0, x1 = lo[0] + (cols.min() + 0.5) * cell[0], lo[0] + (cols.max() + 0.5) * cell[0]
    ys = lo[1] + (np.arange(rows.min(), rows.max() + 1) + 0.5) * cell[1]
    reach = u.cfg.max_emitter_speed * u.cfg.step_duration
    out = np.zeros((steps, ne, 3))
    for e in range(ne):
        mine = ys[e::ne] if len(ys) >= ne else ys
        waypoints = []
        for k, y in enumerate(mine):
            a, b = (x0, x1) if k % 2 == 0 else (x1, x0)
            waypoints += [(a, y), (b, y)]
        p = u.emitter_positions[e]
        powered = False
        t, w = 0, 0
        while t < steps:
            goal = np.array(waypoints[w])
            d = np.clip((goal - p) / reach, -1.0, 1.0)
            out[t, e, :2] = d
            out[t, e, 2] = 0.0 if powered else -1.0  # power 0.5 once on the raster
            p = np.clip(p + d * reach, lo, hi)
            t += 1
            if np.abs(goal - p).max() < 1e-9:
                powered = True
                w = (w + 1) % len(waypoints)
    return out.reshape(steps, 3 * ne)


def _path(start: np.ndarray, q: np.ndarray, reach: float, lo: np.ndarray, hi: np.ndarray):
    """Executed path of goals q (S, ne, 2) [m] from ``start`` (ne, 2): actions a (S, ne, 2), positions p
    (S, ne, 2), and for the backward pass s'(z) and the clip's derivative, both (S, ne, 2)."""
    S = q.shape[0]
    a, p, ds, dc = (np.empty_like(q) for _ in range(4))
    prev = start
    for t in range(S):
        a[t], ds[t] = squash((q[t] - prev) / reach)
        free = prev + reach * a[t]
        p[t] = np.clip(free, lo, hi)
        dc[t] = (free > lo) & (free < hi)
        prev = p[t]
    return a, p, ds, dc


def _goals_of(start: np.ndarray, actions_xy: np.ndarray, reach: float, lo: np.ndarray, hi: np.ndarray):
    """Goals (S, ne, 2) [m] whose executed actions are ``actions_xy`` (S, ne, 2), taken within EDGE of the
    bounds (the squash reaches them only at infinity)."""
    z = unsquash(np.clip(actions_xy, -1.0 + EDGE, 1.0 - EDGE))
    q = np.empty_like(actions_xy)
    prev = start
    for t in range(len(actions_xy)):
        q[t] = prev + reach * z[t]
        prev = np.clip(prev + reach * squash(z[t])[0], lo, hi)
    return q


def _tour(start: np.ndarray, pos: np.ndarray, sel: np.ndarray) -> list[int]:
    """The steps ``sel`` of one emitter's positions ``pos`` (S, 2) [m], nearest first from ``start`` (Chebyshev
    distance, the emitter's speed limit being per axis; ties in the path's order)."""
    left, order, prev = list(sel), [], start
    while left:
        k = int(np.argmin(np.abs(pos[left] - prev).max(axis=1)))
        order.append(left.pop(k))
        prev = pos[order[-1]]
    return order


def _route(start: np.ndarray, pos: np.ndarray, power: np.ndarray, order: list[int], reach: float) -> list:
    """Entries (position, power, step or -1) visiting the steps ``order`` of one emitter from ``start``, each
    reached in a straight line at full speed (``reach`` [m] per step and axis), unpowered while travelling."""
    entries, prev = [], start
    for t in order:
        n = max(1, int(np.ceil(np.abs(pos[t] - prev).max() / reach - 1e-9)))
        entries += [(prev + (pos[t] - prev) * k / n, 0.0, -1) for k in range(1, n)]
        entries.append((pos[t], power[t], t))
        prev = pos[t]
    return entries


def resequence(start: np.ndarray, positions: np.ndarray, powers: np.ndarray, demand: np.ndarray, reach: float,
               lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The non-local step of :func:`plan`: a path's steps re-sequenced by the gradient's demand for heat.

    Adam moves each step's goal and power a little; it cannot reorder a path, nor give the time a raster spends
    crossing cells that need no heat to the cells that do. Per emitter, from ``start`` (ne, 2) and the executed
    ``positions`` (S, ne, 2) [m] with ``powers`` (S, ne) in [0, 1] and ``demand`` (S, ne) = d objective / d power:
    the steps whose demand is positive are visited nearest first (the most demanding ones if they do not all
    fit), each reached from the one before in a straight line at full speed, unpowered where that takes more
    than one step; the steps left over go to the visited ones in proportion to their demand, as a slower
    crossing toward the next visited step (in place before a travel). A raster's rows then become strokes: on
    "K", 0.922 after 60 iterations against 0.895 visiting in the raster's order and 0.824 without the step.
    Returns velocity actions (S, 3 ne) in [-1, 1] (an emitter with no demand keeps its path)."""
    S, ne = powers.shape
    out = np.zeros((S, ne, 3))
    for e in range(ne):
        pos, g = positions[:, e], demand[:, e]
        keep = np.nonzero(g > 0.0)[0]
        if len(keep) == 0:
            path = list(zip(pos, powers[:, e], strict=True))
        else:
            entries = _route(start[e], pos, powers[:, e], _tour(start[e], pos, keep), reach)
            while len(entries) > S:  # drop the least demanding steps until the route fits
                keep = np.sort(keep[np.argsort(g[keep])[max(1, (len(entries) - S) // 2):]])
                entries = _route(start[e], pos, powers[:, e], _tour(start[e], pos, keep), reach)
            free = S - len(entries)
            share = g[keep] / g[keep].sum() * free
            extra = np.floor(share).astype(int)
            extra[np.argsort(extra - share)[:free - extra.sum()]] += 1  # the remainder by largest fraction
            extra = dict(zip(keep.tolist(), extra.tolist(), strict=True))
            path = []
            for k, (p, pw, t) in enumerate(entries):
                n = extra[t] if t >= 0 else 0
                nxt = entries[k + 1][0] if k + 1 < len(entries) and entries[k + 1][2] >= 0 else p
                path += [(p + (nxt - p) * i / (n + 1), pw) for i in range(n + 1)]
        prev = start[e]
        for t, (p, pw) in enumerate(path[:S]):
            out[t, e, :2] = np.clip((p - prev) / reach, -1.0, 1.0)
            out[t, e, 2] = 2.0 * pw - 1.0
            prev = np.clip(prev + out[t, e, :2] * reach, lo, hi)
    return out.reshape(S, 3 * ne)


def plan(env, init: str | np.ndarray = "trace", iterations: int = 30, learning_rate: float = 0.1,
         heat_budget: str | float | None = "trace", heat_weight: float | None = None, progress: bool = True,
         steps: int | None = None, resequence_at: str | tuple[int, ...] = "auto") -> Plan:
    """Optimise an episode from the env's current state (a ``column`` env with velocity actions, e.g.
    :func:`planning_env`, just reset; its state is left as it is).

    Args:
        env: the planning env.
        init: "trace", "raster" (:func:`initial_actions`) or an initial action array (steps, 3 n_emitters).
        iterations: Adam iterations (each one rollout with its gradient).
        learning_rate: Adam's step, in reaches for the goals and in squashed units for the powers.
        heat_budget: most heat [J] the plan may use: "trace" (the tracer's plan's), a number, or None.
        heat_weight: the energy term's weight in the objective (default: the env's reward weight).
        progress: a progress bar (tqdm) over the iterations.
        steps: the episode's length (default: the env's horizon).
        resequence_at: iterations at which the path is re-sequenced (:func:`resequence`) instead of an Adam step;
            "auto": (RESEQUENCE_AT,) from the raster start, none from the others (the tracer's path already
            follows the strokes: re-sequenced at the 5th iteration, its plan on "K" scored 0.851 against 0.909).

    Returns:
        the best :class:`Plan` within the budget (the initial path's if no iterate is better).
    """
    from tqdm.auto import tqdm

    u = env.unwrapped
    if u.steps_taken != 0:
        raise ValueError("plan starts from a freshly reset env (it plans the whole episode)")
    if not (isinstance(iterations, int) and iterations >= 0):
        raise ValueError(f"iterations must be an int >= 0, got {iterations!r}")
    if not (isinstance(learning_rate, (int, float)) and np.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"learning_rate must be a finite number > 0, got {learning_rate!r}")
    if isinstance(resequence_at, str):
        if resequence_at != "auto":
            raise ValueError(f"resequence_at must be 'auto' or a tuple of iterations, got {resequence_at!r}")
        resequence_at = (RESEQUENCE_AT,) if isinstance(init, str) and init == "raster" else ()
    resequence_at = tuple(resequence_at)
    if not all(isinstance(i, int) and 0 <= i for i in resequence_at):
        raise ValueError(f"resequence_at must hold iterations >= 0, got {resequence_at!r}")
    t0 = time.perf_counter()
    ne = u.cfg.n_emitters
    a0 = initial_actions(u, init, steps) if isinstance(init, str) else np.asarray(init, dtype=np.float64)
    S = len(a0)
    if a0.shape != (S, 3 * ne) or S < 1 or not np.isfinite(a0).all() or np.abs(a0).max() > 1.0:
        raise ValueError(f"init actions must be (steps >= 1, {3 * ne}) in [-1, 1], got shape {a0.shape}")
    if heat_budget == "trace":  # the tracer's own episode (the initial path itself when it starts from it)
        trace = a0 if isinstance(init, str) and init == "trace" else initial_actions(u, "trace", S)
        budget = _executed(u, trace.astype(np.float32))[1]
    elif heat_budget is None:
        budget = None
    elif isinstance(heat_budget, (int, float)) and np.isfinite(heat_budget) and heat_budget > 0:
        budget = float(heat_budget)
    else:
        raise ValueError(f"heat_budget must be 'trace', a number of joules > 0 or None, got {heat_budget!r}")
    w0 = float(u.cfg.reward.energy if heat_weight is None else heat_weight)
    reach = u.cfg.max_emitter_speed * u.cfg.step_duration
    lo, hi = u.work_area
    start = u.emitter_positions
    a0 = a0.reshape(S, ne, 3)
    q = _goals_of(start, a0[..., :2], reach, lo, hi) / reach  # goals in reaches
    up = unsquash(np.clip(a0[..., 2], -1.0 + EDGE, 1.0 - EDGE))
    m = [np.zeros_like(q), np.zeros_like(up)]
    v = [np.zeros_like(q), np.zeros_like(up)]
    dual = 0.0
    n_adam = 0
    history = []
    best = None
    init_score = init_heat = None
    bar = tqdm(range(iterations + 1), desc="planning", disable=not progress, leave=False)
    for it in bar:
        a_xy, _, ds, dc = _path(start, q * reach, reach, lo, hi)
        a_p, dsp = squash(up)
        actions = np.concatenate([a_xy, a_p[..., None]], axis=-1).reshape(S, 3 * ne)
        r = u.differentiable_rollout(actions, heat_weight=w0 + dual)
        # The plan is judged by the env's own episode (the rollout's edge clip is a soft one): a forward run,
        # about a tenth of a rollout with its gradient.
        score, heat = _executed(u, actions.astype(np.float32))
        history.append((score, heat))
        if it == 0:
            init_score, init_heat = score, heat
        feasible = budget is None or heat <= budget
        value = score - w0 * heat / u.heat_ref
        if feasible and (best is None or value > best[0]):
            best = (value, actions.copy(), score, heat)
        bar.set_postfix(score=f"{score:.3f}", heat=f"{heat:.1f}")
        if it == iterations:
            break
        if it in resequence_at:  # the non-local step; Adam starts afresh from its path
            _, p_xy, _, _ = _path(start, q * reach, reach, lo, hi)
            a_new = resequence(start, p_xy, (a_p + 1.0) / 2.0, r["power_gradient"], reach, lo, hi).reshape(S, ne, 3)
            q = _goals_of(start, a_new[..., :2], reach, lo, hi) / reach
            up = unsquash(np.clip(a_new[..., 2], -1.0 + EDGE, 1.0 - EDGE))
            m = [np.zeros_like(q), np.zeros_like(up)]
            v = [np.zeros_like(q), np.zeros_like(up)]
            n_adam = 0
            continue
        n_adam += 1
        # Back through the path: L_t = dP_t + L_{t+1} dp_{t+1}/dp_t, dq_t = L_t dp_t/dq_t.
        dpos = r["position_gradient"]
        g_q = np.empty_like(q)
        carry = np.zeros((ne, 2))
        for t in range(S - 1, -1, -1):
            lam = dpos[t] + carry
            g_q[t] = lam * dc[t] * ds[t] * reach  # per reach
            carry = lam * dc[t] * (1.0 - ds[t])
        g_up = r["power_gradient"] * dsp / 2.0
        for k, (x, g) in enumerate(((q, g_q), (up, g_up))):  # Adam, ascending
            m[k] = BETAS[0] * m[k] + (1 - BETAS[0]) * g
            v[k] = BETAS[1] * v[k] + (1 - BETAS[1]) * g * g
            step = learning_rate * (m[k] / (1 - BETAS[0] ** n_adam)) / (np.sqrt(v[k] / (1 - BETAS[1] ** n_adam))
                                                                        + 1e-12)
            x += step
        if budget is not None:
            dual = max(0.0, dual + DUAL_STEP * (heat - budget) / budget)
    bar.close()
    if best is None:  # nothing within the budget: the initial path, as given
        a0f = a0.reshape(S, 3 * ne).astype(np.float32)
        best = (None, a0f, *_executed(u, a0f))
    return Plan(actions=best[1].astype(np.float32), score=best[2], heat=best[3], init_score=init_score,
                init_heat=init_heat, heat_budget=budget, history=history, wall_s=time.perf_counter() - t0)


def _executed(u, actions: np.ndarray) -> tuple[float, float]:
    """(score, heat [J]) of the env's episode of ``actions`` from its current state, which is left as it is."""
    snap = u.snapshot()
    info = execute(u, actions)
    u.restore(snap)
    return float(info["score"]), float(info["heat_injected"])


def execute(env, actions: np.ndarray) -> dict:
    """Replay ``actions`` open loop in ``env`` from its current state (velocity mode); returns the last info with
    ``steps`` (it stops where the episode ends)."""
    info: dict[str, Any] = {}
    n = 0
    for a in np.asarray(actions, dtype=np.float32):
        _, _, term, trunc, info = env.step(a)
        n += 1
        if term or trunc:
            break
    return dict(info, steps=n)


class PlannerPolicy:
    """``policy(obs) -> action`` that plans each episode at its first step on a column twin of the env's task
    (:func:`planning_env`, reset to the observation's target and emitter start) and then plays the plan open
    loop; after the plan, still and unpowered. ``reset()`` at every episode (a new one is also detected from
    ``time_left`` = 1). Options as :func:`plan`."""

    def __init__(self, cfg, device: str | None = "cpu", **plan_options: Any):
        if cfg.horizon is None:
            raise ValueError("the planner needs the env's horizon (horizon=int or 'auto')")
        self.cfg, self.device, self.options = cfg, device, dict(plan_options)
        self._env = None
        self.last: Plan | None = None
        self.reset()

    def reset(self) -> None:
        self._actions = None
        self._t = 0

    def __call__(self, obs) -> np.ndarray:
        from .baselines import TaskGeometry, as_dict_obs

        ne = self.cfg.n_emitters
        geom = TaskGeometry(nx=self.cfg.resolution[0], ny=self.cfg.resolution[1], n_emitters=ne,
                            cells_per_action=0.0, flat=self.cfg.obs_mode == "flat", goto=False)
        d = as_dict_obs(obs, geom)
        if self._actions is None or float(np.asarray(d["time_left"]).reshape(-1)[0]) >= 1.0 and self._t > 0:
            self._start(d)
        a = self._actions[self._t] if self._t < len(self._actions) else \
            np.tile(np.array([0.0, 0.0, -1.0], dtype=np.float32), ne)
        self._t += 1
        return a

    def _start(self, d: dict) -> None:
        if self._env is None:
            self._env = planning_env(self.cfg, self.device)
        env = self._env
        lo, hi = env.work_area
        e = np.asarray(d["emitters"], dtype=np.float64).reshape(-1, 3)
        xy = lo + (e[:, :2] + 1.0) / 2.0 * (hi - lo)
        nx, ny = self.cfg.resolution
        env.reset(options={"target": np.asarray(d["target"], dtype=np.float32).reshape(ny, nx),
                           "emitters": np.clip(xy, lo, hi)})
        self.last = plan(env, **self.options)
        self._actions = self.last.actions
        self._t = 0

"""Scripted heater baselines for IceCarve-v2: plain policies ``policy(obs) -> action`` over the public env.

Every policy here reads only what the environment exposes publicly: the observation (``obs["depth"]``: carved
depth / (2 * target depth), clipped at 1; ``obs["target"]``: the target mask; ``obs["emitters"]``: per emitter
(x, y) in the work area scaled to [-1, 1] and the power in [-1, 1]), the action and observation spaces, and the
task's ``EnvConfig`` (``env.unwrapped.cfg``: map resolution, emitter speed, step duration, block size, number of
emitters) to know how far one action moves an emitter. Nothing reaches into the simulator.

Policies (``make_policy(name, env)``):

- ``"trace"`` (:class:`TracePolicy`): plans a path over the target the way a person with a hair dryer traces a
  letter, then follows it with depth feedback. The target mask is skeletonised (its strokes' centre lines), the
  skeleton is ordered into one stroke-by-stroke path by a nearest-neighbour walk that starts at the stroke end
  nearest the emitter, and the strokes are covered by heating stops placed on the map's cell lattice (the
  emitter's footprint is about 2 cells wide, narrower than every glyph's stroke, so a stroke takes one or two
  lanes of stops). The stops are visited in skeleton order (so the emitter zig-zags along each stroke); at each
  stop the heater dwells, powered, until the observed depth of the cells it is responsible for reaches the goal,
  then moves on. Hops of more than one step are flown with the power off (jumps between strokes). When the path
  is done, the policy re-plans a touch-up pass over the target cells still short of depth.
- ``"greedy"`` (:func:`greedy_policy`): dwells while the cell below lacks depth, else steps to the nearby target
  cell with the largest remaining depth deficit, heating only over the target.
- ``"random"`` (:class:`RandomPolicy`): uniform actions from its own seeded ``np.random.Generator``.
- ``"idle"`` (:func:`idle_policy`): power off, no motion.

Several emitters (``n_emitters > 1``): ``trace`` splits its ordered path into contiguous pieces, one per emitter;
``greedy`` runs its rule per emitter independently; ``random`` and ``idle`` act on all of them.

Stateful policies (``trace``) notice a new episode by themselves (a new target, or an uncarved block after carving)
and also offer ``reset()``; calling it at every ``env.reset`` is cheap and always safe.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "PLANNER_NAMES", "POLICY_NAMES", "RandomPolicy", "StopsPolicy", "TaskGeometry", "TracePolicy", "as_dict_obs",
    "emitter_cells",
    "greedy_policy", "idle_policy", "make_policy", "plan_stops",
]

#: The scripted policies' names (:func:`make_policy`; agents.evaluate runs these by default).
POLICY_NAMES: tuple[str, ...] = ("trace", "stops", "greedy", "random", "idle")
#: Policies that plan each episode before acting (:func:`make_policy` too; minutes per episode on a CPU, so
#: agents.evaluate runs them only when named): the gradient planner of agents/planner.py.
PLANNER_NAMES: tuple[str, ...] = ("planner",)

Policy = Callable[[Any], np.ndarray]


# Public task geometry --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TaskGeometry:
    """What a scripted policy needs to know about the task, from the env's public ``cfg``.

    Attributes:
        nx: map cells along x (columns of ``obs["depth"]``).
        ny: map cells along y (rows; row 0 is the block's low-y edge).
        n_emitters: number of emitters (the action has 3 values per emitter).
        cells_per_action: map cells an emitter moves in one step at action 1
            (``max_emitter_speed * step_duration / cell size``).
        flat: whether observations are one flat vector (``obs_mode="flat"``) rather than a dict.
        goto: whether actions name goal positions (``action_mode="goto"``) rather than velocities.
    """

    nx: int
    ny: int
    n_emitters: int
    cells_per_action: float
    flat: bool = False
    goto: bool = False

    @classmethod
    def from_env(cls, env: Any) -> TaskGeometry:
        """Reads the geometry from ``env.unwrapped.cfg`` (an ``icecarve_env.EnvConfig``).

        Args:
            env: an IceCarve-v2 environment, wrapped or not.

        Returns:
            The task geometry.
        """
        cfg = env.unwrapped.cfg
        nx, ny = cfg.resolution
        cell = cfg.block_size[0] / nx
        return cls(nx=int(nx), ny=int(ny), n_emitters=int(cfg.n_emitters),
                   cells_per_action=float(cfg.max_emitter_speed * cfg.step_duration / cell),
                   flat=cfg.obs_mode == "flat", goto=getattr(cfg, "action_mode", "velocity") == "goto")


def as_dict_obs(obs: Any, geom: TaskGeometry) -> dict[str, np.ndarray]:
    """Returns the observation as the dict layout whatever the env's ``obs_mode``.

    Args:
        obs: a dict observation, or the flat vector (depth, target, deficit and the two emitter maps row-major,
            then the emitters vector and time_left).
        geom: the task geometry.

    Returns:
        ``{"depth": (1, ny, nx), "target": (1, ny, nx), "emitters": (3 * n_emitters,)}``.
    """
    if isinstance(obs, dict):
        return obs
    v = np.asarray(obs, dtype=np.float32).reshape(-1)
    n = geom.nx * geom.ny
    return {"depth": v[:n].reshape(1, geom.ny, geom.nx), "target": v[n:2 * n].reshape(1, geom.ny, geom.nx),
            "emitters": v[5 * n: 5 * n + 3 * geom.n_emitters]}


def emitter_cells(obs: dict[str, np.ndarray], nx: int, ny: int) -> np.ndarray:
    """Emitter positions in map-cell coordinates, where cell (ix, iy) has its centre at (ix, iy).

    Args:
        obs: a dict observation.
        nx: map cells along x.
        ny: map cells along y.

    Returns:
        ``(n_emitters, 2)`` array of (x, y) positions; the block spans [-0.5, nx - 0.5] x [-0.5, ny - 0.5].
    """
    e = np.asarray(obs["emitters"], dtype=np.float64).reshape(-1, 3)
    return np.stack([(e[:, 0] + 1) / 2 * nx - 0.5, (e[:, 1] + 1) / 2 * ny - 0.5], axis=1)


def _read_obs(obs: Any, geom: TaskGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observed depth (ny, nx) float64, boolean target (ny, nx), emitter positions (n, 2) [cells]) of ``obs``."""
    o = as_dict_obs(obs, geom)
    depth = np.asarray(o["depth"][0], dtype=np.float64)
    return depth, np.asarray(o["target"][0]) >= 0.5, emitter_cells(o, geom.nx, geom.ny)


def _move_towards(pos: np.ndarray, goal: np.ndarray, cells_per_action: float) -> tuple[np.ndarray, bool]:
    """The (dx, dy) action that moves from ``pos`` towards ``goal`` [cells], and whether it arrives this step."""
    step = (goal - pos) / cells_per_action
    big = float(np.abs(step).max())
    if big <= 1.0:
        return step, True
    return step / big, False


# Greedy ---------------------------------------------------------------------------------------------------------
def greedy_policy(obs: dict, cells_per_action: float, n_emitters: int = 1, reach_cells: float = 3.0) -> np.ndarray:
    """Per emitter: dwell and heat while the cell below still lacks depth; else move to the nearby target cell
    with the largest remaining deficit (heating only while over the target).

    Args:
        obs: a dict observation.
        cells_per_action: map cells an emitter moves in one step at action 1 (max speed * step time / cell size).
        n_emitters: number of emitters.
        reach_cells: length scale [cells] of the preference for nearby cells.

    Returns:
        The action, ``(3 * n_emitters,)`` float32 in [-1, 1].
    """
    target = obs["target"][0]
    deficit = np.clip(target * 0.5 - obs["depth"][0], 0.0, None)  # depth 0.5 == the target depth
    ny, nx = deficit.shape
    yy, xx = np.mgrid[0:ny, 0:nx]
    action = np.zeros((n_emitters, 3), dtype=np.float32)
    for k in range(n_emitters):
        ex, ey, _ = obs["emitters"][3 * k: 3 * k + 3]
        cx, cy = (ex + 1) / 2 * nx - 0.5, (ey + 1) / 2 * ny - 0.5  # emitter position in cells
        ix0, iy0 = int(np.clip(round(cx), 0, nx - 1)), int(np.clip(round(cy), 0, ny - 1))
        on_target = target[iy0, ix0] > 0.5
        if deficit[iy0, ix0] > 0.2:  # still more than 40% of the target depth to go: stay and heat
            action[k] = (0.0, 0.0, 1.0)
            continue
        dist = np.hypot(xx - cx, yy - cy)
        value = deficit * np.exp(-dist / reach_cells)
        value[dist < 0.75] = 0.0
        iy, ix = np.unravel_index(np.argmax(value), value.shape)
        step = np.array([ix - cx, iy - cy]) / cells_per_action
        action[k, :2] = step / max(np.abs(step).max(), 1.0)
        action[k, 2] = 1.0 if on_target else -1.0
    return action.reshape(-1)


# Idle and random ------------------------------------------------------------------------------------------------
def idle_policy(obs: Any, n_emitters: int = 1) -> np.ndarray:
    """Power off, no motion.

    Args:
        obs: any observation (unused).
        n_emitters: number of emitters.

    Returns:
        ``(0, 0, -1)`` per emitter, float32.
    """
    return np.tile(np.array([0.0, 0.0, -1.0], dtype=np.float32), n_emitters)


class RandomPolicy:
    """Uniform random actions in [-1, 1] from a seeded ``np.random.Generator`` (never the global RNG).

    Args:
        n_emitters: number of emitters.
        seed: seed of the generator; ``reset(seed)`` reseeds it.
    """

    def __init__(self, n_emitters: int = 1, seed: int | None = 0):
        self.n_emitters = n_emitters
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Reseeds the generator when a seed is given; otherwise keeps the stream going."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Any) -> np.ndarray:
        """Returns a uniform random action."""
        return self.rng.uniform(-1.0, 1.0, 3 * self.n_emitters).astype(np.float32)


# Trace: path planning over the target ---------------------------------------------------------------------------
#: Heating stops on the cell lattice: name -> (offset of the stop from the cell (ix, iy) [cells], core cells as
#: (dx, dy) offsets). A stop on a cell corner heats its 4 cells about equally, one on an edge its 2 cells, one on
#: a cell centre mostly that cell; all of them spill a little onto the next ring of cells.
_STOP_KINDS: dict[str, tuple[tuple[float, float], tuple[tuple[int, int], ...]]] = {
    "corner": ((0.5, 0.5), ((0, 0), (1, 0), (0, 1), (1, 1))),
    "edge_x": ((0.5, 0.0), ((0, 0), (1, 0))),
    "edge_y": ((0.0, 0.5), ((0, 0), (0, 1))),
    "centre": ((0.0, 0.0), ((0, 0),)),
}


@dataclass
class Stop:
    """One heating stop of a planned path.

    Attributes:
        xy: position [cells] (cell (ix, iy) is centred at (ix, iy)).
        cells: (rows, cols) index arrays of the target cells this stop is responsible for.
    """

    xy: np.ndarray
    cells: tuple[np.ndarray, np.ndarray]


def _core_sum(a: np.ndarray, core: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Sum of ``a`` over a stop's core cells for every stop of one kind: array indexed [iy, ix] of the stop."""
    ny, nx = a.shape
    mx = max(dx for dx, _ in core)
    my = max(dy for _, dy in core)
    out = np.zeros((ny - my, nx - mx))
    for dx, dy in core:
        out += a[dy: dy + ny - my, dx: dx + nx - mx]
    return out


def plan_stops(todo: np.ndarray, target: np.ndarray, off_weight: float = 1.0, redo_weight: float = 0.5) -> list[Stop]:
    """Covers the cells to carve with heating stops on the cell lattice (greedy set cover, unordered).

    Each pick maximises (new cells to carve) - ``off_weight`` * (off-target cells under the stop) -
    ``redo_weight`` * (target cells under it that are already done), preferring bigger footprints on ties.

    Args:
        todo: boolean (ny, nx) map of the target cells still to carve.
        target: boolean (ny, nx) target mask.
        off_weight: cost of heating an off-target cell, relative to the gain of carving a target cell.
        redo_weight: cost of heating a target cell again that is already carved.

    Returns:
        The stops; every ``todo`` cell is the responsibility of exactly one of them.
    """
    left = todo.astype(np.float64).copy()
    off = (~target).astype(np.float64)
    done = (target & ~todo).astype(np.float64)
    kinds = list(_STOP_KINDS.values())
    offs = [_core_sum(off, core) for _, core in kinds]
    stops: list[Stop] = []
    while left.any():
        best = None
        for (shift, core), off_sum in zip(kinds, offs, strict=True):
            new = _core_sum(left, core)
            redo = _core_sum(done, core)
            gain = new - off_weight * off_sum - redo_weight * redo + 0.01 * len(core)
            gain[new <= 0] = -np.inf
            iy, ix = np.unravel_index(int(np.argmax(gain)), gain.shape)
            if best is None or gain[iy, ix] > best[0]:
                best = (gain[iy, ix], ix, iy, shift, core)
        _, ix, iy, shift, core = best
        rows = np.array([iy + dy for dx, dy in core if left[iy + dy, ix + dx] > 0], dtype=int)
        cols = np.array([ix + dx for dx, dy in core if left[iy + dy, ix + dx] > 0], dtype=int)
        left[rows, cols] = 0.0
        done[rows, cols] = 1.0
        stops.append(Stop(np.array([ix + shift[0], iy + shift[1]], dtype=np.float64), (rows, cols)))
    return stops


def _skeleton_path(mask: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The target's skeleton cells ordered stroke by stroke: (n, 2) array of (x, y) [cells].

    A nearest-neighbour walk over the skeleton from the stroke end (skeleton cell with one neighbour) nearest
    ``start``; at a junction it follows one branch to its end, then jumps to the nearest cell not yet visited.
    """
    from skimage.morphology import skeletonize

    skel = skeletonize(mask)
    if not skel.any():
        skel = mask
    iy, ix = np.nonzero(skel)
    pts = np.stack([ix, iy], axis=1).astype(np.float64)
    padded = np.pad(skel, 1).astype(int)
    neighbours = sum(padded[1 + dy: 1 + dy + skel.shape[0], 1 + dx: 1 + dx + skel.shape[1]]
                     for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy)[iy, ix]
    ends = np.nonzero(neighbours == 1)[0]
    pool = ends if len(ends) else np.arange(len(pts))
    cur = int(pool[np.argmin(np.hypot(*(pts[pool] - start).T))])
    order = [cur]
    free = np.ones(len(pts), dtype=bool)
    free[cur] = False
    heading = np.zeros(2)
    while free.any():
        cand = np.nonzero(free)[0]
        d = pts[cand] - pts[cur]
        dist = np.hypot(*d.T)
        # Nearest first; among equally near cells keep the current heading (no doubling back along a stroke).
        cost = dist - 0.1 * (d @ heading) / np.maximum(dist, 1e-9)
        nxt = int(cand[np.argmin(cost)])
        heading = (pts[nxt] - pts[cur]) / max(float(np.hypot(*(pts[nxt] - pts[cur]))), 1e-9)
        order.append(nxt)
        free[nxt] = False
        cur = nxt
    return pts[order]


def order_stops(stops: list[Stop], mask: np.ndarray, start: np.ndarray) -> list[Stop]:
    """Orders stops along the target's skeleton path (see :func:`_skeleton_path`), nearest-first within a stretch.

    Args:
        stops: the stops to visit.
        mask: boolean target mask (the skeleton's source).
        start: where the emitter is now [cells].

    Returns:
        The stops in visiting order.
    """
    if not stops:
        return []
    path = _skeleton_path(mask, start)
    xy = np.stack([s.xy for s in stops])
    key = np.argmin(np.hypot(xy[:, None, 0] - path[None, :, 0], xy[:, None, 1] - path[None, :, 1]), axis=1)
    order: list[int] = []
    pos = start
    for k in np.unique(key):  # ascending position along the path
        group = list(np.nonzero(key == k)[0])
        while group:
            j = min(group, key=lambda i: float(np.hypot(*(xy[i] - pos))))
            order.append(int(j))
            group.remove(j)
            pos = xy[j]
    return [stops[i] for i in order]


@dataclass
class _Lane:
    """One emitter's share of the planned path."""

    stops: list[Stop] = field(default_factory=list)
    i: int = 0
    dwell: int = 0


class TracePolicy:
    """Path-tracing heater: plan stops over the target's strokes in skeleton order, dwell at each until deep enough.

    Args:
        geom: task geometry (:meth:`TaskGeometry.from_env`).
        depth_goal: advance once every cell a stop is responsible for shows at least this observed depth
            (observation units: 0.5 is the target depth). Well below 0.5 (0.34 is about 2 mm of the 3 mm
            default), since a cell keeps deepening after the heater leaves: the next stops spill heat onto it
            and the ice it warmed goes on melting. Tuned on letters at the default task: 0.30 under-carves,
            0.42 over-carves (final in-target depth ~3.5 mm); both lower the score, not the IoU.
        max_dwell: at most this many steps at one stop.
        max_passes: plan at most this many passes (the first plus touch-ups over cells still short of
            ``depth_goal``).
        off_weight: planning cost of heating an off-target cell (see :func:`plan_stops`).
        redo_weight: planning cost of heating a target cell already carved.
    """

    def __init__(self, geom: TaskGeometry, depth_goal: float = 0.34, max_dwell: int = 10, max_passes: int = 3,
                 off_weight: float = 1.0, redo_weight: float = 0.5):
        self.geom = geom
        self.depth_goal = depth_goal
        self.max_dwell = max_dwell
        self.max_passes = max_passes
        self.off_weight = off_weight
        self.redo_weight = redo_weight
        self.reset()

    def reset(self) -> None:
        """Forgets the plan (call at every ``env.reset``; a new episode is also detected on its own)."""
        self._target: np.ndarray | None = None
        self._last_depth_sum = -1.0
        self._lanes: list[_Lane] = []
        self._passes = 0

    @property
    def planned_stops(self) -> list[list[np.ndarray]]:
        """The stop positions [cells] of the current pass, per emitter, in visiting order."""
        return [[s.xy.copy() for s in lane.stops] for lane in self._lanes]

    def _plan(self, target: np.ndarray, depth: np.ndarray, pos: np.ndarray) -> None:
        todo = target & (depth < self.depth_goal)
        stops = plan_stops(todo, target, self.off_weight, self.redo_weight)
        stops = order_stops(stops, target, pos[0])
        n = self.geom.n_emitters
        bounds = np.linspace(0, len(stops), n + 1).round().astype(int)
        self._lanes = [_Lane(stops[bounds[k]: bounds[k + 1]]) for k in range(n)]
        self._passes += 1

    def _finished(self, stop: Stop, depth: np.ndarray) -> bool:
        return bool(depth[stop.cells].min() >= self.depth_goal)

    def __call__(self, obs: Any) -> np.ndarray:
        """Returns the action for this observation (dict or flat)."""
        g = self.geom
        depth, target, pos = _read_obs(obs, g)
        depth_sum = float(depth.sum())
        fresh_ice = depth_sum <= 1e-9 < self._last_depth_sum  # every episode starts with nothing carved
        if self._target is None or not np.array_equal(target, self._target) or fresh_ice:
            self.reset()
            self._target = target
            self._plan(target, depth, pos)
        self._last_depth_sum = depth_sum

        # Skip finished stops; once every lane is through, plan a touch-up pass over what is still short.
        for lane in self._lanes:
            while lane.i < len(lane.stops) and (lane.dwell >= self.max_dwell
                                                or self._finished(lane.stops[lane.i], depth)):
                lane.i += 1
                lane.dwell = 0
        if all(lane.i >= len(lane.stops) for lane in self._lanes) and self._passes < self.max_passes:
            self._plan(target, depth, pos)
            for lane in self._lanes:
                while lane.i < len(lane.stops) and self._finished(lane.stops[lane.i], depth):
                    lane.i += 1

        action = np.zeros((g.n_emitters, 3), dtype=np.float32)
        action[:, 2] = -1.0
        self.goals = pos.copy()  # where each emitter is headed [cells]: its stop, or where it is when done
        for k, lane in enumerate(self._lanes):
            if lane.i >= len(lane.stops):
                continue  # this emitter's share is done: idle, power off
            self.goals[k] = lane.stops[lane.i].xy
            move, arrives = _move_towards(pos[k], lane.stops[lane.i].xy, g.cells_per_action)
            action[k, :2] = move
            if arrives:  # the heat of a step lands where the emitter ends it: heat on arrival and while dwelling
                action[k, 2] = 1.0
                lane.dwell += 1
        return np.clip(action, -1.0, 1.0).reshape(-1)


class StopsPolicy:
    """The tracer's stops without its memory: the action is a function of the observation alone.

    The stops are :func:`plan_stops`' cover of the whole target (what :class:`TracePolicy` plans on fresh ice, a
    function of the target map, cached per target). Each step, every emitter in turn takes the nearest stop not
    yet finished (a stop is finished once each cell it is responsible for shows ``depth_goal``) and not taken by
    an earlier emitter: an emitter sitting on an unfinished stop dwells there and heats; one that is not flies
    there, power off, and heats from the step it arrives. Once every stop is finished the emitters idle.

    Why it exists: it is the teacher that DAgger (``agents/imitate.py``) can ask about any state a student
    reaches. :class:`TracePolicy`'s next stop depends on where it started and how far along its skeleton-ordered
    plan it is, state that no observation shows, so after a student's detour it labels "go back to stop k",
    which no policy of the observation can learn; here the label is "the nearest unfinished stop", which a
    convolutional net reads off the maps and the emitter's distance plane. It scores within about 0.01 of
    ``trace`` (docs/agents.md).

    Args:
        geom: task geometry (:meth:`TaskGeometry.from_env`).
        depth_goal: a stop is finished once its cells show this observed depth (0.5 is the target depth; as
            :class:`TracePolicy`'s).
        off_weight: planning cost of heating an off-target cell (see :func:`plan_stops`).
    """

    def __init__(self, geom: TaskGeometry, depth_goal: float = 0.34, off_weight: float = 1.0):
        self.geom = geom
        self.depth_goal = depth_goal
        self.off_weight = off_weight
        self._stops: dict[bytes, list[Stop]] = {}

    def stops(self, target: np.ndarray) -> list[Stop]:
        """The stops covering boolean ``target`` (cached)."""
        key = target.tobytes() + str(target.shape).encode()
        if key not in self._stops:
            if len(self._stops) > 256:  # a target per episode: keep the cache bounded
                self._stops.clear()
            self._stops[key] = plan_stops(target, target, self.off_weight)
        return self._stops[key]

    def __call__(self, obs: Any) -> np.ndarray:
        """Returns the action for this observation (dict or flat)."""
        g = self.geom
        depth, target, pos = _read_obs(obs, g)
        open_ = [s.xy for s in self.stops(target) if depth[s.cells].min() < self.depth_goal]
        action = np.zeros((g.n_emitters, 3), dtype=np.float32)
        action[:, 2] = -1.0
        self.goals = pos.copy()  # where each emitter is headed [cells] (used by the goto wrapper)
        for k in range(g.n_emitters):
            if not open_:
                break  # nothing left for this emitter: idle, power off
            j = int(np.argmin([float(np.hypot(*(xy - pos[k]))) for xy in open_]))
            goal = open_.pop(j)
            self.goals[k] = goal
            move, arrives = _move_towards(pos[k], goal, g.cells_per_action)
            action[k, :2] = move
            if arrives:
                action[k, 2] = 1.0
        return np.clip(action, -1.0, 1.0).reshape(-1)


def velocity_to_goto(action: np.ndarray, obs: dict[str, np.ndarray], geom: TaskGeometry) -> np.ndarray:
    """The ``action_mode="goto"`` action that moves the emitters exactly as the velocity ``action`` does: per
    emitter the goal = where the velocity step ends (in the work area scaled to [-1, 1]), the power unchanged.

    Args:
        action: a velocity action, ``(3 * n_emitters,)`` in [-1, 1].
        obs: the dict observation it answers (for the emitters' positions).
        geom: the task geometry.

    Returns:
        The goto action, float32.
    """
    a = np.asarray(action, dtype=np.float64).reshape(-1, 3).copy()
    goal = emitter_cells(obs, geom.nx, geom.ny) + a[:, :2] * geom.cells_per_action
    a[:, 0] = 2.0 * (goal[:, 0] + 0.5) / geom.nx - 1.0
    a[:, 1] = 2.0 * (goal[:, 1] + 0.5) / geom.ny - 1.0
    return np.clip(a, -1.0, 1.0).astype(np.float32).reshape(-1)


def _in_goto(policy: Policy, geom: TaskGeometry) -> Policy:
    """Wraps a velocity policy for ``action_mode="goto"`` (the same paths; ``reset`` passed through). A policy
    that says where it is headed (``goals`` [cells], as :class:`TracePolicy`) gets that as its goal: the env flies
    there along the same line at the same speed, so the path is the same and the goal is the waypoint itself."""

    def goto(obs: Any) -> np.ndarray:
        a = velocity_to_goto(policy(obs), as_dict_obs(obs, geom), geom).reshape(-1, 3)
        goals = getattr(policy, "goals", None)
        if goals is not None:
            a[:, 0] = 2.0 * (goals[:, 0] + 0.5) / geom.nx - 1.0
            a[:, 1] = 2.0 * (goals[:, 1] + 0.5) / geom.ny - 1.0
        return np.clip(a, -1.0, 1.0).astype(np.float32).reshape(-1)

    if hasattr(policy, "reset"):
        goto.reset = policy.reset
    goto.velocity_policy = policy
    return goto


# Factory --------------------------------------------------------------------------------------------------------
def make_policy(name: str, env: Any, seed: int | None = 0, **kwargs: Any) -> Policy:
    """Builds a scripted policy for ``env`` from public information only.

    Args:
        name: one of :data:`POLICY_NAMES` or :data:`PLANNER_NAMES`.
        env: an IceCarve-v2 environment (wrapped or not); only its ``unwrapped.cfg`` (the public
            ``EnvConfig``) is read, to size the policy.
        seed: seed of the random policy's generator.
        **kwargs: options of the policy (``TracePolicy``'s arguments for "trace", ``reach_cells`` for "greedy").

    Returns:
        A callable ``policy(obs) -> action`` (float32 array in the action space; with ``action_mode="goto"`` the
        scripted ones give the goals their velocity paths reach, so they move the same). Stateful ones have
        ``reset()``.

    Raises:
        ValueError: on an unknown name.
    """
    geom = TaskGeometry.from_env(env)
    if name == "planner":  # plans on a column twin of the task, then plays the plan (velocity actions)
        from .planner import PlannerPolicy

        policy = PlannerPolicy(env.unwrapped.cfg, **kwargs)
        return _in_goto(policy, geom) if geom.goto else policy
    if name == "random":  # uniform over the action space, whatever the action mode
        return RandomPolicy(geom.n_emitters, seed=seed)
    policy = _velocity_policy(name, geom, **kwargs)
    return _in_goto(policy, geom) if geom.goto else policy


def _velocity_policy(name: str, geom: TaskGeometry, **kwargs: Any) -> Policy:
    if name == "trace":
        return TracePolicy(geom, **kwargs)
    if name == "stops":
        return StopsPolicy(geom, **kwargs)
    if name == "greedy":
        reach = float(kwargs.pop("reach_cells", 3.0))
        if kwargs:
            raise ValueError(f"unknown greedy option(s) {sorted(kwargs)}")

        def greedy(obs: Any) -> np.ndarray:
            return greedy_policy(as_dict_obs(obs, geom), geom.cells_per_action, geom.n_emitters, reach)

        return greedy
    if name == "idle":
        return lambda obs: idle_policy(obs, geom.n_emitters)
    raise ValueError(f"unknown policy {name!r}; valid: {list(POLICY_NAMES + PLANNER_NAMES)}")

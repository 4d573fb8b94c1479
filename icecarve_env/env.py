"""IceCarve-v2: move and power heat emitters over a block of ice to melt a target symbol into its top face.

The paper's Fig. 12 task, over the ``sim`` simulator. See ``IceCarveEnv`` for the spaces and the reward.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import sim

from .config import EnvConfig
from .observations import Observer, clip, observation_space
from .rewards import TargetMaps, reward_terms
from .targets import make_target

#: Horizontal margin of air around the block in SPH-air presets [m] (room for the jet to leave).
AIR_MARGIN = 0.02
#: Headroom above the nozzles [m].
HEADROOM = 0.01


def build_scene(cfg: EnvConfig, device: str | None, n_worlds: int = 1) -> tuple[sim.Simulation, dict]:
    """The task's scene (block, air for SPH presets, emitters) in ``n_worlds`` copies, and its geometry:
    ``_block_lo``, ``_block_hi`` [m], ``_nozzle_z`` [m], ``_ice_mass`` [kg], ``_heat_per_volume`` [J/m^3]."""
    scfg = cfg.sim_config()
    lx, ly, lz = cfg.block_size
    margin = AIR_MARGIN if scfg.air_model == "sph" else 0.0
    dx = scfg.spacing
    # Snap the tank to the lattice so the block starts exactly at its margin.
    margin = round(margin / dx) * dx
    block_lo = (margin, margin, 0.0)
    block_hi = (margin + lx, margin + ly, lz)
    nozzle_z = lz + cfg.emitter_height
    tank_hi = (lx + 2 * margin, ly + 2 * margin, nozzle_z + HEADROOM)
    b = sim.SceneBuilder(scfg, tank=((0.0, 0.0, 0.0), tank_hi))
    b.add_box("ice", block_lo, block_hi, temperature=cfg.ice_temperature, depth_map=cfg.resolution,
              anchored=not cfg.free_ice)
    if scfg.air_model == "sph":
        b.add_air()
    centre = (margin + lx / 2, margin + ly / 2, nozzle_z)
    for _ in range(cfg.n_emitters):
        b.add_emitter(centre, direction=(0.0, 0.0, -1.0), power=0.0)
    s = b.build(device, n_worlds=n_worlds)
    ice = sim.DEFAULT_MATERIALS[sim.Material.ICE]
    geom = dict(_block_lo=block_lo, _block_hi=block_hi, _nozzle_z=nozzle_z,
                _ice_mass=float(ice.rest_density * np.prod([round(v / dx) for v in cfg.block_size]) * dx**3),
                _heat_per_volume=ice.rest_density * (ice.latent_heat - ice.heat_capacity * cfg.ice_temperature))
    return s, geom


def check_action(action, shape: tuple) -> np.ndarray:
    """The action as float64 of ``shape``; ValueError for non-numeric, misshapen, non-finite or out-of-space ones."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be a numeric array of shape {shape}") from exc
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape} (3 values per emitter: x, y, power), "
                         f"got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a}")
    if (np.abs(a) > 1.0 + 1e-6).any():
        raise ValueError(f"action values must lie in [-1, 1] (the action space), got {a}")
    return clip(a, -1.0, 1.0)


def move_emitters(cfg: EnvConfig, xy: np.ndarray, a_xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Emitter positions [m] after one step from ``xy`` (..., 2) under the actions' (x, y) parts ``a_xy`` (..., 2).

    ``velocity``: xy + a reach, with reach = max_emitter_speed * step_duration; ``goto``: towards the goal
    lo + (a + 1) / 2 (hi - lo), the displacement scaled down so that no component exceeds reach (the same box
    speed limit as ``velocity``, so every velocity path is also a goto path). Either way clipped to the work area.
    """
    reach = cfg.max_emitter_speed * cfg.step_duration
    if cfg.action_mode == "velocity":
        return clip(xy + a_xy * reach, lo, hi)
    d = lo + (a_xy + 1.0) / 2.0 * (hi - lo) - xy
    scale = np.maximum(np.abs(d).max(axis=-1, keepdims=True) / reach, 1.0)
    return clip(xy + d / scale, lo, hi)


def snapshot_env(env, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The env's simulation :meth:`sim.Simulation.snapshot` ("sim." keys) and its episode bookkeeping ``fields``
    ("env." keys), as host arrays (``np.savez`` stores them). Shared by the single and the batched env."""
    if getattr(env, "_last_obs", None) is None:
        raise RuntimeError("call reset() before snapshot()")
    out = {f"sim.{k}": v for k, v in env.sim.snapshot().items()}
    out.update({f"env.{k}": np.array(getattr(env, k)) for k in fields})
    return out


def restore_env(env, snap, fields: tuple[str, ...]) -> None:
    """Load a :func:`snapshot_env` into an env made with the same arguments and reset with the same seed. The
    episode fields are checked (present, shape, finite) and then the simulation's snapshot (Simulation.restore
    checks all of it before it writes), so that on a ValueError the env is as it was."""
    if getattr(env, "_last_obs", None) is None:
        raise RuntimeError("call reset() before restore()")
    if not hasattr(snap, "keys"):
        raise ValueError(f"snapshot must be a dict of arrays (snapshot()) or its np.load, got {type(snap).__name__}")
    values = {}
    for k in fields:
        if f"env.{k}" not in snap:
            raise ValueError(f"snapshot has no episode field {k!r}")
        v, cur = np.asarray(snap[f"env.{k}"]), np.asarray(getattr(env, k))
        if v.shape != cur.shape:
            raise ValueError(f"snapshot field {k} has shape {v.shape}, this env {cur.shape}")
        if v.dtype.kind not in "fiub" or not np.isfinite(v.astype(np.float64)).all():
            raise ValueError(f"snapshot field {k} must be finite numbers")
        values[k] = v.astype(cur.dtype) if cur.ndim else v.astype(cur.dtype).item()
    env.sim.restore({k[4:]: snap[k] for k in snap.keys() if k.startswith("sim.")})
    for k, v in values.items():
        setattr(env, k, v)
    env._last_obs = env._observation()


def make_spaces(cfg: EnvConfig) -> tuple[spaces.Box, spaces.Space]:
    """(action space, observation space) of one IceCarve-v2 env (see :class:`IceCarveEnv`)."""
    action = spaces.Box(-1.0, 1.0, (3 * cfg.n_emitters,), dtype=np.float32)
    return action, observation_space(cfg)


#: Styles of render(): "top" (the top face from above, target and emitters drawn) or "raytrace"
RENDER_STYLES = ("top", "raytrace")


class IceCarveEnv(gym.Env):
    """Carve a target symbol into the top of a block of ice (anchored; free with ``free_ice=True``) with
    hair-dryer-like heat emitters.

    ## Description
    A block of ice sits in a cold workshop. Above it, ``n_emitters`` nozzles blow hot air straight down
    (Sec 7 of Domaradzki & Martyn). Each step the agent moves every emitter in the horizontal plane and sets
    its power; the simulator then advances ``step_duration`` seconds of heat transfer and melting. The goal
    is to carve the target (a letter, digit, shape or user mask) ``target_depth`` deep and nothing else.

    ## Action Space
    ``Box(-1, 1, (3 * n_emitters,), float32)``: per emitter (dx, dy, power) with ``action_mode="velocity"``
    (default): dx, dy scale to ``max_emitter_speed`` [m/s]; with ``action_mode="goto"`` (x, y, power): the goal in
    the work area (scaled as the observation's ``emitters``), flown towards at up to ``max_emitter_speed`` per
    axis. The emitters cannot leave the block's footprint (the work area). power in [-1, 1] maps to [0, 1]:
    outlet temperature = ambient + power * max_temperature_rise. Values outside the space, NaNs and wrong shapes
    raise ``ValueError``.

    ## Observation Space
    ``obs_mode="dict"`` (default; ``agents.extractors.CarveCNN`` or SB3's ``MultiInputPolicy`` take it as is), all
    float32, maps (c, ny, nx) with row 0 the block's low-y edge (icecarve_env/observations.py):
    ``depth`` (1: carved depth / twice the target depth, clipped), ``target`` (1: the mask), ``deficit`` (1: what
    is left to carve / target depth), ``emitter_maps`` (2: each emitter's footprint, and times its power),
    ``emitters`` (3 n_emitters: x, y in the work area and power, scaled to [-1, 1]) and ``time_left`` (1: the
    fraction of the horizon still to go). ``obs_mode="flat"``: the same, concatenated in that order into one
    ``Box(-1, 1, float32)`` vector.

    ## Rewards
    The sum of named terms (``EnvConfig.reward``), each logged in ``info["reward_terms"]``: ``score_progress``
    = w (gamma phi' - phi), phi the match score before its clip at 0, ``1 - sum|carved - target| / sum target``
    (melting off target lowers it; no separate off-target term), so that an episode's discounted return of it is
    w gamma^T phi_T, the final score's, and every step that carves or melts feels it; ``energy`` = -w heat /
    heat_ref (the emitter heat spent, relative to the heat that melts the whole target). ``info["score"]`` is
    phi clipped to [0, 1].

    ## Starting State
    The block at ``ice_temperature``, nothing carved, emitters at power 0 at uniformly random positions in
    the work area (``self.np_random``). ``reset(options={"target": spec})`` sets the target (see
    ``icecarve_env.targets.make_target``); random targets are drawn from ``self.np_random``.
    ``options={"emitters": xy}`` starts the emitters at ``xy`` ((n_emitters, 2) [m], in the work area: the block's
    footprint) instead of the random draw.

    ## Episode End
    ``terminated`` when the score reaches ``score_threshold`` or the ice is gone; ``truncated`` after ``horizon``
    steps (400 by default; "auto" sizes it to the target; the env counts them itself, so that ``time_left`` can,
    and registration adds no ``TimeLimit``). If the simulation becomes unstable the
    episode ends with ``truncated=True``, the last finite observation and ``info["unstable"] = True``.

    ## Version History
    * v2: the progress reward is the change of the unclipped score (no dead zone once off-target melt outweighs
      progress, off-target melt counted once); the observation adds ``deficit``, ``emitter_maps`` and
      ``time_left``; the env owns its ``horizon`` (in place of the registered ``TimeLimit``); ``action_mode="goto"``.
    * v1: the jet's heat from impinging-jet correlations; the ice's storage alone sped up.
    * v0: the first release.

    ## Info
    ``score``, ``iou`` (cells carved >= iou_depth_fraction * target_depth vs target cells), ``depth_error``
    (mean |carved - target| [m]), ``melted_mass`` [kg], ``heat_injected`` [J, the emitters' heat so far, physical
    joules: only the ice's storage is sped up], ``sim_time`` [s], ``reward_terms``, ``unstable``, ``target``. After
    an unstable step they hold the values of the last finite step.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, preset: str = "surface_flux", target: Any = "random_letter", n_emitters: int = 1,
                 render_mode: str | None = None, device: str | None = None, viewer: str = "auto",
                 render_style: str = "top", **task: Any):
        from .viewer import VIEWERS

        valid = {f.name for f in dataclasses.fields(EnvConfig)} - {"preset", "n_emitters"}
        bad = set(task) - valid
        if bad:
            named = {"preset", "target", "n_emitters", "render_mode", "device", "viewer", "render_style"}
            raise ValueError(f"unknown IceCarve-v2 keyword(s) {sorted(bad)}; valid: {sorted(valid | named)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if viewer not in VIEWERS:
            raise ValueError(f"viewer must be one of {list(VIEWERS)} (render_mode='human'), got {viewer!r}")
        if render_style not in RENDER_STYLES:
            raise ValueError(f"render_style must be one of {list(RENDER_STYLES)}, got {render_style!r}")
        self.render_style = render_style
        self.cfg = EnvConfig(preset=preset, n_emitters=n_emitters, **task)
        self.render_mode = render_mode
        self._viewer_kind = viewer
        #: the live viewer of render_mode "human" (icecarve_env.viewer), opened at the first frame
        self.viewer = None
        self._target_spec = target
        self._nx, self._ny = self.cfg.resolution
        self._cell = (self.cfg.block_size[0] / self._nx, self.cfg.block_size[1] / self._ny)
        # Validate the target now so that a bad spec fails at make(), not at the first reset.
        make_target(target, (self._nx, self._ny), np.random.default_rng(0), min_stroke=self._min_stroke_cells)

        self.sim = self._build_scene(device)
        self._maps = TargetMaps(1, (self._ny, self._nx), self.cfg.target_depth,
                                self.cfg.iou_depth_fraction * self.cfg.target_depth)
        self._lo, self._hi = np.array(self._block_lo[:2]), np.array(self._block_hi[:2])
        self.action_space, self.observation_space = make_spaces(self.cfg)
        self._observer = Observer(self.cfg, self._lo, self._hi)
        self._renderer = None
        self._target_mask = None
        self._last_obs = None

    # Scene -----------------------------------------------------------------------------------------
    @property
    def _min_stroke_cells(self) -> float:
        return self.cfg.target_min_stroke / min(self._cell)

    def _build_scene(self, device: str | None) -> sim.Simulation:
        s, geom = build_scene(self.cfg, device)
        self.__dict__.update(geom)
        return s

    # Gymnasium API -----------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict (e.g. {{'target': 'A'}}) or None, got {options!r}")
        options = dict(options or {})
        spec = options.pop("target", self._target_spec)
        start = options.pop("emitters", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; valid: ['emitters', 'target']")
        if start is not None:
            start = self._check_start(start)
        super().reset(seed=seed)  # after the options' checks: a refused reset changes nothing
        mask, name = make_target(spec, (self._nx, self._ny), self.np_random, min_stroke=self._min_stroke_cells)
        self._maps.set([0], mask[None])
        self._target_mask = self._maps.mask[0]
        self._target_name = name
        self._target_sum = float(self._maps.norm[0])
        cell_area = self._cell[0] * self._cell[1]
        # The heat that melts the target's volume of the sped-up ice (its storage / G).
        self._heat_ref = self._heat_per_volume * self._target_sum * cell_area / self.cfg.thermal_factor
        self._horizon = self.cfg.episode_horizon(float(self._target_mask.sum()))

        self.sim.reset()
        self._emitter_xy = self.np_random.uniform(self._lo, self._hi, size=(self.cfg.n_emitters, 2))
        if start is not None:  # drawn all the same: the generator's stream does not depend on the option
            self._emitter_xy = start
        self._power = np.zeros(self.cfg.n_emitters)
        for k in range(self.cfg.n_emitters):
            self.sim.set_emitter(k, position=(*self._emitter_xy[k], self._nozzle_z), power=0.0)
        self._carved = np.zeros((self._ny, self._nx))
        self._measure()
        self._heat = 0.0
        self._melted = 0.0
        self._steps = 0
        obs = self._observation()
        self._last_obs = obs
        if self.render_mode == "human":
            self.render()
        return self._copy_obs(obs), self._info(reward_terms={}, unstable=False)

    def step(self, action):
        if self._target_mask is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_action(action)
        ne = self.cfg.n_emitters
        a = a.reshape(ne, 3)
        # The work area is the block's footprint: emitters stop at its edge.
        self._emitter_xy = move_emitters(self.cfg, self._emitter_xy, a[:, :2], self._lo, self._hi)
        self._power = (a[:, 2] + 1.0) / 2.0
        for k in range(ne):
            self.sim.set_emitter(k, position=(*self._emitter_xy[k], self._nozzle_z), power=float(self._power[k]))
        try:
            self.sim.step(self.cfg.step_duration)
            carved = self.sim.depth_map()
            ledger = self.sim.energy_ledger()
            if not (np.isfinite(carved).all() and math.isfinite(sum(ledger.values()))):  # a sum is NaN/inf if any is
                raise sim.UnstableSimulationError("non-finite carved depth or ledger")
        except sim.UnstableSimulationError:
            info = self._info(reward_terms={k: 0.0 for k in ("score_progress", "energy")}, unstable=True)
            return self._copy_obs(self._last_obs), 0.0, False, True, info
        self._steps += 1
        self._carved = carved
        prev_potential = self._potential
        score, potential = self._measure()
        heat = ledger["heat_emitter"] - self._heat  # the ledger is cumulative: no extra read before the step
        self._heat = ledger["heat_emitter"]
        self._melted = ledger["melted_mass"]
        terms = reward_terms(self.cfg.reward, potential, prev_potential, heat, self._heat_ref)
        reward = float(sum(terms.values()))
        # Drained mass also counts the last unmelted slivers that break off with the melt water.
        ice_gone = max(ledger["melted_mass"], ledger["drained_mass"]) >= 0.999 * self._ice_mass
        terminated = bool(score >= self.cfg.score_threshold or ice_gone)
        truncated = self._horizon is not None and self._steps >= self._horizon  # as TimeLimit: with terminated too
        obs = self._observation()
        self._last_obs = obs
        if self.render_mode == "human":
            self.render()
        return self._copy_obs(obs), reward, terminated, truncated, self._info(reward_terms=terms, unstable=False)

    #: the episode bookkeeping a snapshot carries besides the simulation
    _SNAPSHOT_FIELDS = ("_emitter_xy", "_power", "_carved", "_score", "_potential", "_heat", "_melted", "_steps")

    def snapshot(self) -> dict[str, np.ndarray]:
        """The episode's state: :meth:`sim.Simulation.snapshot` plus the emitters' poses and powers, the carved
        map, score and step count (so the horizon's countdown too; host arrays, ``np.savez`` stores them). The target
        and the random generator are not in it: :meth:`restore` after ``reset`` with the same seed."""
        return snapshot_env(self, self._SNAPSHOT_FIELDS)

    def restore(self, snap) -> None:
        """Continue from a :meth:`snapshot` of an env made with the same arguments and reset with the same seed."""
        restore_env(self, snap, self._SNAPSHOT_FIELDS)
        self._measure()  # IoU and depth error of the restored map (its score is the snapshotted one)

    def differentiable_rollout(self, actions, heat_weight: float = 0.0) -> dict:
        """An open-loop episode of ``actions`` (steps, 3 n_emitters) from the current state at the ``column``
        level, differentiated: the env's state is left as it was (icecarve_env/gradients.py).

        Returns a dict: ``objective`` = score_smooth - heat_weight * heat / heat_ref (heat_ref as the reward's
        energy term), ``gradient`` (steps, 3 n_emitters) its derivative with respect to each action, the final
        ``carved`` map [m] and ``score`` (the env's), ``score_smooth`` (the smooth surrogate that is
        differentiated), the jets' ``heat`` [J], the emitter ``positions`` [m] and ``powers`` of the path, and the
        objective's derivatives with respect to them as inputs of the column level, each step's own:
        ``position_gradient`` (steps, n_emitters, 2) [1/m] and ``power_gradient`` (steps, n_emitters) (for
        planners that parameterise the path by positions, agents/planner.py). Needs ``preset="column"``."""
        from .gradients import differentiable_rollout

        return differentiable_rollout(self, actions, heat_weight)

    def render(self):
        """``rgb_array``: the frame, (384, 384, 3) uint8: the carved top face seen from above with the target
        outline and the emitters (``render_style="top"``, icecarve_env/render.py), or the block's ice and water
        surfaces ray-traced from an oblique camera (``"raytrace"``, icecarve_viz/raytrace.py, a few tenths of a
        second a frame on a CPU). ``human``: the frame shown in the
        viewer (a pygame window where there is a display, else a local web page whose address is printed once;
        icecarve_env/viewer.py), paced to ``metadata["render_fps"]``, and None; reset and step call it."""
        if self.render_mode is None:
            return None
        if self._target_mask is None:
            raise RuntimeError("call reset() before render()")
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        if self.viewer is None:
            from .viewer import make_viewer

            self.viewer = make_viewer(self._viewer_kind, title="IceCarve", fps=self.metadata["render_fps"])
        self.viewer.show(frame)
        return None

    def close(self):
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
        super().close()

    def _frame(self) -> np.ndarray:
        if self.render_style == "raytrace":
            from icecarve_viz.raytrace import Camera, raytrace, surface_meshes

            meshes = surface_meshes(self.sim)
            if meshes:
                return raytrace(meshes, (384, 384), camera=Camera(elevation=50.0), samples=1,
                                ground_z=float(self._block_lo[2]), light=(-0.75, -0.3, 0.5), device=self.sim.device,
                                progress=False)
            return np.zeros((384, 384, 3), dtype=np.uint8)
        if self._renderer is None:
            from .render import SurfaceRenderer

            self._renderer = SurfaceRenderer(self._block_lo, self._block_hi, self.sim.config.spacing)
        s = self.sim
        text = f"{self._target_name}  score {self._score:.2f}  t {s.time:.1f} s"
        return self._renderer.render(s.positions(), s.media(), s.active(), s.liquid_fraction(), self._target_mask,
                                     self._emitter_xy.copy(), self._power.copy(), self.cfg.target_depth, text=text)

    # Episode state, read-only (for planners and tools: what the observation shows, in physical units) ----------
    def observe(self):
        """The observation of the current state, as ``reset`` and ``step`` return it (a fresh copy)."""
        if self._target_mask is None:
            raise RuntimeError("call reset() before observe()")
        return self._copy_obs(self._observation())

    @property
    def work_area(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the corners of the emitters' work area, the block's footprint (x, y) [m]."""
        return self._lo.copy(), self._hi.copy()

    @property
    def emitter_positions(self) -> np.ndarray:
        """The emitters' (x, y) [m], (n_emitters, 2), a copy."""
        return self._emitter_xy.copy()

    @property
    def target_mask(self) -> np.ndarray:
        """The episode's target mask (ny, nx) in [0, 1], row 0 at the low-y edge, a copy (None before reset)."""
        return None if self._target_mask is None else self._target_mask.copy()

    @property
    def episode_horizon(self) -> int | None:
        """The episode's length in steps (EnvConfig.horizon resolved for this target; None: none)."""
        return self._horizon

    @property
    def steps_taken(self) -> int:
        """Steps of the episode so far."""
        return self._steps

    @property
    def heat_ref(self) -> float:
        """The heat that melts the target's volume [J]: the unit of the energy term (``RewardWeights.energy``)."""
        return float(self._heat_ref)

    # Helpers -------------------------------------------------------------------------------------------
    def _check_start(self, start) -> np.ndarray:
        """The ``emitters`` reset option as (n_emitters, 2) float64 [m]; ValueError unless finite and in the work
        area."""
        ne = self.cfg.n_emitters
        try:
            xy = np.array(start, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reset option 'emitters' must be ({ne}, 2) numbers (x, y [m] per emitter)") from exc
        if xy.shape != (ne, 2) or not np.isfinite(xy).all():
            raise ValueError(f"reset option 'emitters' must be ({ne}, 2) finite x, y [m] per emitter, got shape "
                             f"{xy.shape}")
        if (xy < self._lo - 1e-9).any() or (xy > self._hi + 1e-9).any():
            raise ValueError(f"reset option 'emitters' must lie in the work area x in [{self._lo[0]:g}, "
                             f"{self._hi[0]:g}], y in [{self._lo[1]:g}, {self._hi[1]:g}] m, got {xy.tolist()}")
        return np.clip(xy, self._lo, self._hi)

    def _check_action(self, action) -> np.ndarray:
        return check_action(action, self.action_space.shape)

    def _measure(self) -> tuple[float, float]:
        """Score, its potential (before the clip), IoU and depth error of the carved map into the env's state;
        returns (score, potential)."""
        m = self._maps.evaluate(self._carved[None])
        self._score, self._iou, self._depth_error = float(m["score"][0]), float(m["iou"][0]), float(m["depth_error"][0])
        self._potential = float(m["potential"][0])
        return self._score, self._potential

    def _observation(self):
        left = np.ones(1) if self._horizon is None else np.array([1.0 - self._steps / self._horizon])
        obs = self._observer.observe(self._carved[None], self._maps, self._emitter_xy[None], self._power[None], left)
        return obs[0] if isinstance(obs, np.ndarray) else {k: v[0] for k, v in obs.items()}

    @staticmethod
    def _copy_obs(obs):
        if isinstance(obs, dict):
            return {k: v.copy() for k, v in obs.items()}
        return obs.copy()

    def _info(self, reward_terms: dict, unstable: bool) -> dict:
        return {  # the map measures are those of the last step or reset (_measure)
            "score": float(self._score),
            "iou": self._iou,
            "depth_error": self._depth_error,
            "melted_mass": float(self._melted),
            "heat_injected": float(self._heat),
            "sim_time": float(self.sim.time),
            "reward_terms": dict(reward_terms),
            "unstable": bool(unstable),
            "target": self._target_name,
        }

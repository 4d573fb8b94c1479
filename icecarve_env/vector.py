"""IceCarve-v2 batched: N carving tasks simulated as N worlds of one :class:`sim.Simulation`.

Every Warp launch of a step covers all N scenes at once (the worlds share the arrays; the neighbour search
never pairs particles of different worlds), and one packed buffer comes back to the host per step. The
task bookkeeping (targets, scores, rewards) is vectorised over the world axis. World ``i`` behaves exactly
like a single ``IceCarve-v2`` env reset with seed ``seed + i`` and given the same actions (tested).

    envs = gym.make_vec("IceCarve-v2", num_envs=64, vectorization_mode="vector_entry_point", device="cuda:0")
    envs = IceCarveVectorEnv(64, preset="surface_flux", device="cuda:0")  # the same

Autoreset: ``AutoresetMode.SAME_STEP``. When world i terminates or truncates, it is reset within the same
``step`` call: the returned observation is the new episode's first, and ``infos["final_obs"][i]`` /
``infos["final_info"]`` (masks ``_final_obs`` / ``_final_info``) hold the last observation and info of the
episode that ended. An unstable world is truncated (``info["unstable"]``) and reset alone; the others go on.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import sim

from .config import EnvConfig
from .env import build_scene, check_action, make_spaces, move_emitters, restore_env, snapshot_env
from .observations import Observer
from .rewards import TargetMaps, reward_terms_batch
from .targets import make_target

_INFO_KEYS = ("score", "iou", "depth_error", "melted_mass", "heat_injected", "sim_time", "unstable", "target")
_TERMS = ("score_progress", "energy")


class IceCarveVectorEnv(VectorEnv):
    """``num_envs`` IceCarve-v2 tasks in one batched simulation (see the module docstring).

    Spaces: ``single_action_space`` / ``single_observation_space`` are those of one ``IceCarve-v2`` env;
    ``action_space`` / ``observation_space`` batch them over a leading axis of length ``num_envs``. Arguments
    are those of ``IceCarveEnv`` plus ``num_envs`` (each world truncates at its episode's ``horizon``, as the single
    env does). ``target`` may also be a list of specs: each episode then draws one of them.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, num_envs: int = 1, preset: str = "surface_flux", target: Any = "random_letter",
                 n_emitters: int = 1, device: str | None = None, render_mode: str | None = None,
                 viewer: str = "auto", render_worlds: int = 16, **task: Any):
        from .viewer import VIEWERS

        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if viewer not in VIEWERS:
            raise ValueError(f"viewer must be one of {list(VIEWERS)} (render_mode='human'), got {viewer!r}")
        if isinstance(render_worlds, bool) or not isinstance(render_worlds, (int, np.integer)) or render_worlds < 1:
            raise ValueError(f"render_worlds must be a positive integer (worlds in the rendered grid), got "
                             f"{render_worlds!r}")
        valid = {f.name for f in dataclasses.fields(EnvConfig)} - {"preset", "n_emitters"}
        bad = set(task) - valid
        if bad:
            named = {"preset", "target", "n_emitters", "device", "num_envs", "render_mode", "viewer", "render_worlds"}
            raise ValueError(f"unknown IceCarve-v2 keyword(s) {sorted(bad)}; valid: {sorted(valid | named)}")
        self.cfg = EnvConfig(preset=preset, n_emitters=n_emitters, **task)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self._viewer_kind = viewer
        self._render_worlds = min(int(render_worlds), self.num_envs)
        self._renderer = None
        #: the live viewer of render_mode "human" (icecarve_env.viewer), opened at the first frame
        self.viewer = None
        self._target_spec = target
        self._nx, self._ny = self.cfg.resolution
        self._cell = (self.cfg.block_size[0] / self._nx, self.cfg.block_size[1] / self._ny)
        self._min_stroke_cells = self.cfg.target_min_stroke / min(self._cell)
        for spec in self._target_list(target):
            make_target(spec, (self._nx, self._ny), np.random.default_rng(0), min_stroke=self._min_stroke_cells)

        self.sim, geom = build_scene(self.cfg, device, n_worlds=self.num_envs)
        self._block_lo, self._block_hi = geom["_block_lo"], geom["_block_hi"]
        self._nozzle_z, self._ice_mass = geom["_nozzle_z"], geom["_ice_mass"]
        self._heat_per_volume = geom["_heat_per_volume"]
        self.single_action_space, self.single_observation_space = make_spaces(self.cfg)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        W, ne = self.num_envs, self.cfg.n_emitters
        self._rngs: list[np.random.Generator] | None = None
        self._targets: list[Any] = [target] * W
        self._maps = TargetMaps(W, (self._ny, self._nx), self.cfg.target_depth,
                                self.cfg.iou_depth_fraction * self.cfg.target_depth)
        self._heat_ref = np.zeros(W)
        self._lo, self._hi = np.array(self._block_lo[:2]), np.array(self._block_hi[:2])
        self._observer = Observer(self.cfg, self._lo, self._hi)
        self._target_name = np.empty(W, dtype=object)
        self._emitter_xy = np.zeros((W, ne, 2))
        self._power = np.zeros((W, ne))
        self._carved = np.zeros((W, self._ny, self._nx))
        self._score, self._potential, self._heat, self._melted = (np.zeros(W) for _ in range(4))
        self._iou, self._depth_error = np.zeros(W), np.zeros(W)
        self._elapsed = np.zeros(W, dtype=np.int64)
        self._horizon = np.zeros(W, dtype=np.int64)  # steps of each world's episode; 0: no limit
        self._last_obs = None
        self._ready = False

    # Gymnasium VectorEnv API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every world. ``seed``: an int (world i gets seed + i), a list of per-world seeds, or None."""
        W = self.num_envs
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict (e.g. {{'target': 'A'}}) or None, got {options!r}")
        options = dict(options or {})
        spec = options.pop("target", self._target_spec)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; valid: ['target']")
        if isinstance(seed, (list, tuple)):
            if len(seed) != W:
                raise ValueError(f"seed list must have num_envs={W} entries, got {len(seed)}")
            seeds = list(seed)
        elif seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(W)]
        else:
            raise ValueError(f"seed must be None, an int or a list of {W} ints, got {seed!r}")
        if self._rngs is None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        else:
            self._rngs = [seeding.np_random(s)[0] if s is not None else r for s, r in zip(seeds, self._rngs,
                                                                                          strict=True)]
        self._targets = [spec] * W
        self._reset_worlds(np.arange(W))
        self._ready = True
        obs = self._observation()
        self._last_obs = obs
        infos = self._infos(np.zeros(W, dtype=bool), {})
        if self.render_mode == "human":
            self.render()
        return self._copy(obs), infos

    def step(self, actions):
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        W, ne = self.num_envs, self.cfg.n_emitters
        a = self._check_actions(actions).reshape(W, ne, 3)
        self._emitter_xy = move_emitters(self.cfg, self._emitter_xy, a[..., :2], self._lo, self._hi)
        self._power = (a[..., 2] + 1.0) / 2.0
        self.sim.set_emitters(position=self._positions(), power=self._power)
        unstable = np.zeros(W, dtype=bool)
        try:
            self.sim.step(self.cfg.step_duration)
        except sim.UnstableSimulationError as exc:
            unstable[exc.worlds] = True
        carved = self.sim.depth_maps()
        led = self.sim.ledger_arrays()
        finite = np.isfinite(carved).all(axis=(1, 2))
        for k in ("heat_emitter", "melted_mass", "drained_mass"):
            finite &= np.isfinite(led[k])
        unstable |= ~finite
        ok = ~unstable
        self._elapsed += 1

        if unstable.any():  # an unstable world keeps its last finite map, so its measures stay those of that map
            carved = np.where(ok[:, None, None], carved, self._carved)
        m = self._maps.evaluate(carved)
        score, potential = np.where(ok, m["score"], self._score), np.where(ok, m["potential"], self._potential)
        self._iou, self._depth_error = m["iou"], m["depth_error"]
        heat_now = np.where(ok, led["heat_emitter"], self._heat)
        terms = reward_terms_batch(self.cfg.reward, potential, self._potential, heat_now - self._heat,
                                   self._heat_ref)
        terms = {k: np.where(ok, v, 0.0) for k, v in terms.items()}
        reward = sum(terms.values())
        self._carved, self._score, self._potential, self._heat = carved, score, potential, heat_now
        self._melted = np.where(ok, led["melted_mass"], self._melted)
        ice_gone = np.maximum(self._melted, np.where(ok, led["drained_mass"], 0.0)) >= 0.999 * self._ice_mass
        terminated = ok & ((score >= self.cfg.score_threshold) | ice_gone)
        truncated = unstable.copy()
        # as gymnasium's TimeLimit: may be set together with terminated
        truncated |= (self._horizon > 0) & (self._elapsed >= self._horizon)
        obs = self._observation()
        if unstable.any():  # the last finite observation, as the single env returns
            obs = self._where(unstable, self._last_obs, obs)
        infos = self._infos(unstable, terms)
        done = terminated | truncated
        if done.any():
            idx = np.nonzero(done)[0]
            final_obs = np.empty(W, dtype=object)
            for i in idx:
                final_obs[i] = self._index(obs, i)
            final_info = infos
            self._reset_worlds(idx)
            obs = self._where(done, self._observation(), obs)
            # the finished worlds now report their new episode's reset info (no reward terms), as SyncVectorEnv does
            infos = self._infos(unstable & ~done, terms, terms_mask=~done)
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
        self._last_obs = obs
        if self.render_mode == "human":
            self.render()
        return self._copy(obs), reward.astype(np.float64), terminated, truncated, infos

    #: the per-world episode bookkeeping a snapshot carries besides the simulation
    _SNAPSHOT_FIELDS = ("_emitter_xy", "_power", "_carved", "_score", "_potential", "_heat", "_melted",
                        "_elapsed")

    def snapshot(self) -> dict[str, np.ndarray]:
        """Everything that evolves during the episodes: the simulation's :meth:`sim.Simulation.snapshot` and each
        world's emitter pose, power, carved map, score and step count, as host arrays (``np.savez`` stores them).
        Targets and random generators are not in it: :meth:`restore` after ``reset`` with the same seed."""
        return snapshot_env(self, self._SNAPSHOT_FIELDS)

    def restore(self, snap: dict) -> None:
        """Continue from a :meth:`snapshot` of an env made with the same arguments and reset with the same seed."""
        restore_env(self, snap, self._SNAPSHOT_FIELDS)
        m = self._maps.evaluate(self._carved)
        self._iou, self._depth_error = m["iou"], m["depth_error"]

    #: side of one world's tile in the rendered grid [px]
    TILE = 192

    def render(self):
        """A grid of the first ``render_worlds`` worlds' frames (as IceCarve-v2 renders one, each TILE px square,
        ceil(sqrt(n)) per row), (h, w, 3) uint8 for ``rgb_array``; for ``human`` shown in the viewer (paced to
        ``metadata["render_fps"]``) and None; step and reset call it."""
        if self.render_mode is None:
            return None
        if not self._ready:
            raise RuntimeError("call reset() before render()")
        frame = self._grid()
        if self.render_mode == "rgb_array":
            return frame
        if self.viewer is None:
            from .viewer import make_viewer

            self.viewer = make_viewer(self._viewer_kind, title=f"IceCarve x {self.num_envs}",
                                      fps=self.metadata["render_fps"])
        self.viewer.show(frame)
        return None

    def _grid(self) -> np.ndarray:
        if self._renderer is None:
            from .render import SurfaceRenderer

            self._renderer = SurfaceRenderer(self._block_lo, self._block_hi, self.sim.config.spacing,
                                             image_size=(self.TILE, self.TILE), show_legend=False)
        s, n = self.sim, self._render_worlds
        pos, media, active, liquid = s.positions(), s.media(), s.active(), s.liquid_fraction()
        per = s.particles_per_world  # both levels keep their worlds' particles (cells) world-major
        cols = int(np.ceil(np.sqrt(n)))
        rows = -(-n // cols)
        out = np.zeros((rows * self.TILE, cols * self.TILE, 3), dtype=np.uint8)
        for w in range(n):
            part = slice(w * per, (w + 1) * per)
            tile = self._renderer.render(pos[part], media[part], active[part], liquid[part], self._maps.mask[w],
                                         self._emitter_xy[w].copy(), self._power[w].copy(), self.cfg.target_depth,
                                         text=f"{w}: {self._target_name[w]} {self._score[w]:.2f}")
            r, c = divmod(w, cols)
            out[r * self.TILE:(r + 1) * self.TILE, c * self.TILE:(c + 1) * self.TILE] = tile[:self.TILE, :self.TILE]
        return out

    def close(self, **kwargs) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
        self.sim = None

    # Internals ----------------------------------------------------------------------------------------------
    def _reset_worlds(self, idx: np.ndarray) -> None:
        """New episode in worlds ``idx``: target and emitter start from each world's own generator."""
        cfg = self.cfg
        cell_area = self._cell[0] * self._cell[1]
        masks = np.empty((len(idx), self._ny, self._nx), dtype=np.float32)
        for k, i in enumerate(idx):
            specs = self._target_list(self._targets[i])
            spec = specs[0] if len(specs) == 1 else specs[int(self._rngs[i].integers(len(specs)))]
            mask, name = make_target(spec, (self._nx, self._ny), self._rngs[i], min_stroke=self._min_stroke_cells)
            masks[k] = mask
            self._target_name[i] = name
            self._emitter_xy[i] = self._rngs[i].uniform(self._lo, self._hi, size=(cfg.n_emitters, 2))
        self._maps.set(idx, masks)
        self._heat_ref[idx] = self._heat_per_volume * self._maps.norm[idx] * cell_area / cfg.thermal_factor
        self._horizon[idx] = [cfg.episode_horizon(float(self._maps.mask[i].sum())) or 0 for i in idx]
        self.sim.reset(worlds=idx)
        self._power[idx] = 0.0
        self.sim.set_emitters(position=self._positions(), power=self._power)
        self._carved[idx] = 0.0
        m = self._maps.evaluate(self._carved[idx], idx)
        self._score[idx], self._iou[idx], self._depth_error[idx] = m["score"], m["iou"], m["depth_error"]
        self._potential[idx] = m["potential"]
        self._heat[idx] = self._melted[idx] = 0.0
        self._elapsed[idx] = 0

    @staticmethod
    def _target_list(target) -> list:
        """A list or tuple of target specs means: each episode draws one of them (with the world's generator)."""
        if isinstance(target, (list, tuple)):
            if not target:
                raise ValueError("target list must not be empty")
            return list(target)
        return [target]

    def _positions(self) -> np.ndarray:
        z = np.full(self._emitter_xy.shape[:2] + (1,), self._nozzle_z)
        return np.concatenate([self._emitter_xy, z], axis=-1)

    def _check_actions(self, actions) -> np.ndarray:
        return check_action(actions, self.action_space.shape)

    def _observation(self):
        left = np.where(self._horizon > 0, 1.0 - self._elapsed / np.maximum(self._horizon, 1), 1.0)
        return self._observer.observe(self._carved, self._maps, self._emitter_xy, self._power, left)

    def _infos(self, unstable: np.ndarray, terms: dict, terms_mask: np.ndarray | None = None) -> dict:
        W = self.num_envs
        info = {  # the map measures are those of the last step or reset (TargetMaps.evaluate)
            "score": self._score.copy(),
            "iou": self._iou.copy(),
            "depth_error": self._depth_error.copy(),
            "melted_mass": self._melted.copy(),
            "heat_injected": self._heat.copy(),
            "sim_time": self.sim.world_time.copy(),
            "unstable": unstable.copy(),
            "target": self._target_name.copy(),
        }
        out = {}
        for k in _INFO_KEYS:
            out[k], out["_" + k] = info[k], np.ones(W, dtype=bool)
        if terms:
            mask = np.ones(W, dtype=bool) if terms_mask is None else terms_mask.copy()
            out["reward_terms"] = {k: terms[k].copy() for k in _TERMS}
            for k in _TERMS:
                out["reward_terms"]["_" + k] = mask.copy()
            out["_reward_terms"] = mask
        return out

    @staticmethod
    def _copy(obs):
        return {k: v.copy() for k, v in obs.items()} if isinstance(obs, dict) else obs.copy()

    @staticmethod
    def _index(obs, i: int):
        return {k: v[i].copy() for k, v in obs.items()} if isinstance(obs, dict) else obs[i].copy()

    @staticmethod
    def _where(sel: np.ndarray, a, b):
        """a where sel (per world) else b, for dict or flat observations."""
        if isinstance(a, dict):
            return {k: np.where(sel.reshape((-1,) + (1,) * (b[k].ndim - 1)), a[k], b[k]) for k in b}
        return np.where(sel[:, None], a, b)

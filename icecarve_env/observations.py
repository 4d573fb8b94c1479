"""The observation of IceCarve-v2, for every world of a batch at once (both envs build theirs here).

Maps, all (ny, nx) float32 in [0, 1], row 0 the block's low-y edge, one cell per map cell:

* ``depth``: carved depth / (2 target_depth), clipped;
* ``target``: the target mask;
* ``deficit``: what is left to carve, (target depth map - carved) / target_depth, clipped at 0;
* ``emitter_maps`` (2 channels): each emitter as a Gaussian footprint in the maps' frame (width FOOTPRINT_SIGMA:
  max(one map cell, the nozzle's diameter)), channel 0 its position (height 1 at the emitter), channel 1 the
  same times its power; overlapping emitters take the maximum.

Vectors: ``emitters`` (per emitter x, y in the work area and the power, each scaled to [-1, 1]) and ``time_left``
(1: the fraction of the episode's horizon still to go, 1 at reset, 0 at the last step; 1 throughout without a
horizon).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

MAP_KEYS = ("depth", "target", "deficit", "emitter_maps")


def clip(x, lo, hi):
    """np.clip's values (NaN kept) at a third of its call overhead, which counts at one env's per-step sizes."""
    return np.minimum(np.maximum(x, lo), hi)


def footprint_sigma(cfg) -> float:
    """Width [m] of an emitter's footprint in the maps: max(one map cell, the nozzle's diameter)."""
    nx, ny = cfg.resolution
    cell = min(cfg.block_size[0] / nx, cfg.block_size[1] / ny)
    return max(cell, 2.0 * cfg.nozzle_radius)


def observation_space(cfg) -> spaces.Space:
    """The observation space of one env (``cfg.obs_mode`` "dict" or "flat")."""
    nx, ny = cfg.resolution
    ne = cfg.n_emitters
    one = spaces.Box(0.0, 1.0, (1, ny, nx), dtype=np.float32)
    d = {"depth": one, "target": one, "deficit": one,
         "emitter_maps": spaces.Box(0.0, 1.0, (2, ny, nx), dtype=np.float32),
         "emitters": spaces.Box(-1.0, 1.0, (3 * ne,), dtype=np.float32),
         "time_left": spaces.Box(0.0, 1.0, (1,), dtype=np.float32)}
    if cfg.obs_mode == "dict":
        return spaces.Dict(d)
    return spaces.Box(-1.0, 1.0, (5 * nx * ny + 3 * ne + 1,), dtype=np.float32)


class Observer:
    """Builds the observations of ``n_worlds`` worlds of one task configuration (see the module docstring)."""

    def __init__(self, cfg, lo: np.ndarray, hi: np.ndarray):
        self.cfg, self.lo, self.hi = cfg, np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        nx, ny = cfg.resolution
        sigma = footprint_sigma(cfg)
        # cell centres [m] along x and y, and the footprint's 1 / (2 sigma^2)
        self.cx = self.lo[0] + (np.arange(nx) + 0.5) * (self.hi[0] - self.lo[0]) / nx
        self.cy = self.lo[1] + (np.arange(ny) + 0.5) * (self.hi[1] - self.lo[1]) / ny
        self.k = 1.0 / (2.0 * sigma * sigma)

    def emitter_maps(self, xy: np.ndarray, power: np.ndarray) -> np.ndarray:
        """(W, 2, ny, nx) float32: footprints (position, times power) of emitters at ``xy`` (W, ne, 2) [m] with
        powers (W, ne) in [0, 1]; the Gaussian is separable, so it costs ne (nx + ny) exponentials per world."""
        gx = np.exp(-self.k * (xy[..., 0:1] - self.cx) ** 2)  # (W, ne, nx)
        gy = np.exp(-self.k * (xy[..., 1:2] - self.cy) ** 2)  # (W, ne, ny)
        out = np.empty((xy.shape[0], 2, gy.shape[-1], gx.shape[-1]), dtype=np.float32)
        if xy.shape[1] == 1:  # one emitter: its footprint, no maximum to take
            foot = gy[:, 0, :, None] * gx[:, 0, None, :]
            out[:, 0] = foot
            np.multiply(foot, power[:, 0, None, None], out=out[:, 1])
            return out
        foot = gy[..., :, None] * gx[..., None, :]  # (W, ne, ny, nx)
        out[:, 0] = foot.max(axis=1)
        out[:, 1] = (foot * power[..., None, None]).max(axis=1)
        return out

    def emitter_vector(self, xy: np.ndarray, power: np.ndarray) -> np.ndarray:
        """(W, 3 ne) float32: per emitter x, y scaled from the work area and power from [0, 1] to [-1, 1]."""
        s = 2.0 * (xy - self.lo) / (self.hi - self.lo) - 1.0
        v = np.concatenate([s, 2.0 * power[..., None] - 1.0], axis=-1)
        return clip(v.reshape(xy.shape[0], -1), -1.0, 1.0).astype(np.float32)

    def observe(self, carved: np.ndarray, maps, xy: np.ndarray, power: np.ndarray, time_left: np.ndarray):
        """Observations of every world: ``carved`` (W, ny, nx) [m], ``maps`` the worlds' TargetMaps, emitters at
        ``xy`` (W, ne, 2) with ``power`` (W, ne), ``time_left`` (W,) in [0, 1]. A dict of (W, ...) arrays, or (W, n)
        for obs_mode "flat"."""
        td = self.cfg.target_depth
        depth = clip(carved / (2.0 * td), 0.0, 1.0).astype(np.float32)
        deficit = clip((maps.depth_map - carved) / td, 0.0, 1.0).astype(np.float32)
        em = self.emitter_maps(xy, power)
        emit = self.emitter_vector(xy, power)
        target = maps.mask_obs
        left = clip(np.asarray(time_left, dtype=np.float32).reshape(-1, 1), np.float32(0.0), np.float32(1.0))
        if self.cfg.obs_mode == "flat":
            W = carved.shape[0]
            return np.concatenate([depth.reshape(W, -1), target.reshape(W, -1), deficit.reshape(W, -1),
                                   em.reshape(W, -1), emit, left], axis=1).astype(np.float32)
        # the target image is the maps' own array: both envs hand out copies of every observation
        return {"depth": depth[:, None], "target": target[:, None], "deficit": deficit[:, None],
                "emitter_maps": em, "emitters": emit, "time_left": left}

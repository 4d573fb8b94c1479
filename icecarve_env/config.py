"""Frozen configuration of the IceCarve task: block, emitters, timing, reward weights.

Units are SI (m, s, J) and degrees Celsius. Derived values (work area, tank, map size) are computed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

import sim
from sim.config import check_range

OBS_MODES = ("dict", "flat")
ACTION_MODES = ("velocity", "goto")
#: ``horizon="auto"``: env steps per target cell, and a fixed allowance. On the training targets at the default task
#: the ``trace`` policy finishes (its last powered step) within 1.61 steps per target cell (circle: 597 steps for
#: 456 cells, letter A: 300 for 213); the horizon gives that and 20 steps more.
AUTO_STEPS_PER_CELL = 1.6
AUTO_EXTRA_STEPS = 20


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (reward = sum of the terms, every term logged in info).

    Attributes:
        score_progress: weight of the progress term ``gamma * phi' - phi``, phi the match score *before* its clip
            at 0 (1 - sum|carved - target| / sum target): it has no dead zone and counts melt off the target once
            (through the score). With gamma = 1 an episode's return of it telescopes to ``phi_T - phi_0``
            (phi_0 = 0: nothing carved), the final score's.
        energy: weight of the emitter heat spent this step, in units of the heat that would melt the whole
            target volume (so spending that much once costs ``energy``).
        gamma: the potential's discount. 1 (default) keeps the return aligned with the final score. A learner's
            gamma < 1 here makes its *discounted* return telescope to ``gamma^T phi_T`` instead, which values
            every path alike once a truncated episode's value is bootstrapped: use it only where episodes end by
            termination.
    """

    score_progress: float = 10.0
    energy: float = 0.05
    gamma: float = 1.0

    def __post_init__(self) -> None:
        for name in ("score_progress", "energy"):
            check_range(name, getattr(self, name), 0.0, 1e6)
        check_range("gamma", self.gamma, 0.0, 1.0)


@dataclass(frozen=True)
class EnvConfig:
    """The carving task.

    Attributes:
        preset: simulator preset (``sim.PRESETS``): the speed/accuracy level.
        spacing: particle (or cell) spacing [m] in place of the preset's; None keeps the preset's. Finer costs
            more and resolves narrow grooves better (docs/performance.md "Speed versus accuracy").
        block_size: (x, y, z) size of the ice block [m]; the top (x, y) face is carved.
        map_resolution: cells per side of the carved-depth and target maps; default one cell per particle column.
        n_emitters: number of heat emitters, each moved and powered by the agent.
        emitter_height: height of the nozzles above the block's top face [m].
        max_emitter_speed: emitter speed at action +-1 [m/s].
        step_duration: simulated time per env step [s]; the same for every preset so presets are comparable.
        thermal_factor: the ice's speed-up G (sim.SimConfig.ice_thermal_factor): its latent heat and heat capacity
            are divided by G, so it melts G times faster for the heat it receives; the air, the melt water and the
            emitters' jets keep their physical heat capacities and flows (docs/physics.md, "Time scale").
        ambient_temperature: room temperature [C]; the default cold workshop leaves melting to the emitters.
        ice_temperature: initial temperature of the block [C].
        max_temperature_rise: emitter outlet temperature at full power above ambient [K].
        nozzle_radius: emitter nozzle radius [m].
        cone_angle: half-angle of the emitter cone [deg].
        target_depth: carve depth wanted inside the target [m].
        iou_depth_fraction: a cell counts as carved for IoU when its depth >= this fraction of target_depth.
        score_threshold: the episode terminates once the match score reaches this value.
        target_min_stroke: minimum stroke width of drawn glyphs [m] (wider than the emitter's footprint).
        obs_mode: "dict" (images + emitter vector, for MultiInputPolicy) or "flat" (one float vector, for MLPs).
        action_mode: "velocity" (default: per emitter dx, dy scaled to max_emitter_speed, and power) or "goto" (per
            emitter the goal x, y in the work area and power: the emitter flies towards the goal at up to
            max_emitter_speed and stops there; the same speed limit, fewer and larger decisions).
        horizon: episode length in env steps, after which the env truncates itself (the observation's
            ``time_left`` counts it down); "auto" sizes it to the target: ceil(AUTO_STEPS_PER_CELL * target cells)
            + AUTO_EXTRA_STEPS (enough for the trace policy on every training target at the default task); None: no
            limit (``time_left`` stays 1).
        reward: weights of the reward terms (a RewardWeights, or a dict of its fields).
        jet_heat_scale: surface-flux level only: factor on the jet's heat-transfer coefficient, which comes from the
            impinging-jet correlations for this nozzle, speed and emitter height (sim/jet.py); None keeps 1.
        free_ice: the block is a free rigid body resting on the tank floor (Sec 5.3: it can slide, tip, and split
            where it is melted through) instead of anchored; presets with fluid dynamics only (not surface_flux).
    """

    preset: str = "surface_flux"
    spacing: float | None = None
    block_size: tuple[float, float, float] = (0.16, 0.16, 0.02)
    map_resolution: int | None = None
    n_emitters: int = 1
    emitter_height: float = 0.012
    max_emitter_speed: float = 0.04
    step_duration: float = 0.25
    thermal_factor: float = 50.0
    ambient_temperature: float = -2.0
    ice_temperature: float = -2.0
    max_temperature_rise: float = 300.0
    nozzle_radius: float = 0.0015
    cone_angle: float = 10.0
    target_depth: float = 0.003
    iou_depth_fraction: float = 0.5
    score_threshold: float = 0.9
    target_min_stroke: float = 0.018
    obs_mode: str = "dict"
    action_mode: str = "velocity"
    horizon: int | str | None = 400
    reward: RewardWeights = dataclasses.field(default_factory=RewardWeights)
    jet_heat_scale: float | None = None
    free_ice: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.reward, dict):  # gym.make(..., reward={"energy": 0.1}) and yaml env_kwargs give dicts
            valid = [f.name for f in dataclasses.fields(RewardWeights)]
            bad = sorted(set(self.reward) - set(valid))
            if bad:
                raise ValueError(f"unknown reward weight(s) {bad}; valid: {valid}")
            object.__setattr__(self, "reward", RewardWeights(**self.reward))
        if not isinstance(self.reward, RewardWeights):
            raise ValueError(f"reward must be a RewardWeights or a dict of its fields, got {self.reward!r}")
        if self.preset not in sim.PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; valid: {sorted(sim.PRESETS)}")
        if len(self.block_size) != 3 or not all(_finite(v) and v > 0 for v in self.block_size):
            raise ValueError(f"block_size must be 3 positive lengths [m], got {self.block_size!r}")
        if self.spacing is not None:
            from sim.config import SPACING_RANGE

            if not _finite(self.spacing):
                raise ValueError(f"spacing must be a number of metres or None, got {self.spacing!r}")
            check_range("spacing", self.spacing, *SPACING_RANGE)
        # the task's own values first, so that a bad one is named as the env's (not as the SimConfig field it sets)
        if isinstance(self.n_emitters, bool) or not isinstance(self.n_emitters, int) \
                or not (1 <= self.n_emitters <= 8):
            raise ValueError(f"n_emitters must be an int in [1, 8], got {self.n_emitters!r}")
        check_range("emitter_height", self.emitter_height, 0.002, 0.2)
        check_range("max_emitter_speed", self.max_emitter_speed, 1e-4, 1.0)
        check_range("step_duration", self.step_duration, 1e-3, 10.0)
        check_range("thermal_factor", self.thermal_factor, 1.0, 1e4)
        check_range("ambient_temperature", self.ambient_temperature, -50.0, 50.0)
        check_range("ice_temperature", self.ice_temperature, -50.0, 0.0)
        check_range("max_temperature_rise", self.max_temperature_rise, 1.0, 400.0)
        check_range("target_depth", self.target_depth, 1e-4, self.block_size[2])
        check_range("iou_depth_fraction", self.iou_depth_fraction, 0.01, 1.0)
        check_range("score_threshold", self.score_threshold, 0.0, 1.0)
        check_range("target_min_stroke", self.target_min_stroke, 0.0, min(self.block_size[:2]) / 2)
        spacing = self.sim_config().spacing
        if min(self.block_size[:2]) < 4 * spacing or self.block_size[2] < 2 * spacing:
            raise ValueError(f"block_size {self.block_size} is too small for the preset's spacing {spacing} m "
                             f"(need >= 4 spacings across and >= 2 deep)")
        cols = self.columns
        if self.map_resolution is not None:
            if not isinstance(self.map_resolution, int) or not (4 <= self.map_resolution <= min(cols)):
                raise ValueError(f"map_resolution must be an int in [4, {min(cols)}] (at most one cell per particle "
                                 f"column at this preset), got {self.map_resolution!r}")
        if self.jet_heat_scale is not None:
            check_range("jet_heat_scale", self.jet_heat_scale, 0.0, 100.0)
            if self.preset != "surface_flux":
                raise ValueError(f"jet_heat_scale applies to the surface_flux preset only (preset={self.preset!r} "
                                 f"models the air with particles)")
        if not isinstance(self.free_ice, bool):
            raise ValueError(f"free_ice must be True or False, got {self.free_ice!r}")
        if self.free_ice and not sim.SimConfig.preset(self.preset).fluid_dynamics:
            raise ValueError(f"free_ice needs a preset with fluid dynamics (sph_air, sph_air_convection, paper, "
                             f"reference); preset={self.preset!r} moves nothing")
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {list(OBS_MODES)}, got {self.obs_mode!r}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {self.action_mode!r}")
        h = self.horizon
        if not (h is None or h == "auto" or (isinstance(h, (int, np.integer)) and not isinstance(h, bool) and h >= 1)):
            raise ValueError(f"horizon must be a positive number of env steps, 'auto' or None, got {h!r}")

    def episode_horizon(self, target_cells: float) -> int | None:
        """Env steps of an episode whose target covers ``target_cells`` map cells (see ``horizon``)."""
        if self.horizon == "auto":
            return int(math.ceil(AUTO_STEPS_PER_CELL * target_cells)) + AUTO_EXTRA_STEPS
        return None if self.horizon is None else int(self.horizon)

    @property
    def columns(self) -> tuple[int, int]:
        """Particle columns of the block along x and y."""
        dx = self.sim_config().spacing
        return (max(1, round(self.block_size[0] / dx)), max(1, round(self.block_size[1] / dx)))

    @property
    def resolution(self) -> tuple[int, int]:
        """(nx, ny) cells of the observation maps."""
        if self.map_resolution is None:
            return self.columns
        return (self.map_resolution, self.map_resolution)

    def sim_config(self) -> sim.SimConfig:
        """The simulator configuration of this task."""
        emitter = sim.EmitterConfig(max_temperature_rise=self.max_temperature_rise, nozzle_radius=self.nozzle_radius,
                                    cone_angle=self.cone_angle, standoff=self.emitter_height)
        # The speed-up is the ice's alone: air, water and solids keep their heat capacities (F = 1).
        overrides = dict(thermal_factor=1.0, ice_thermal_factor=self.thermal_factor,
                         ambient_temperature=self.ambient_temperature, emitter=emitter)
        if self.spacing is not None:
            overrides["spacing"] = float(self.spacing)
        if self.jet_heat_scale is not None:
            overrides["jet_heat_scale"] = self.jet_heat_scale
        t_peak = self.ambient_temperature + self.max_temperature_rise
        base = sim.SimConfig.preset(self.preset)
        if base.convection and t_peak >= base.buoyancy_t_max - 1.0:
            overrides["buoyancy_t_max"] = t_peak + 30.0  # Eq 8 needs T_max above every temperature in the scene
        return sim.SimConfig.preset(self.preset, **overrides)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

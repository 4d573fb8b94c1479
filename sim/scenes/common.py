"""What the scene families share: sizes, the ice speed-up, the scene decorator and the helpers of the builders.

See the package docstring (:mod:`sim.scenes`) for the time scale (``ice_speedup`` G) and the randomness (``seed``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import DEFAULT_MATERIALS, Material, SimConfig

if TYPE_CHECKING:
    from sim import Simulation

SIZES = ("small", "full")
#: particle spacing [m] of each size
SPACING = {"small": 0.005, "full": 0.0025}
#: G: the ice's latent heat and heat capacity are divided by this (package docstring, "Time scale")
ICE_SPEEDUP = 300.0

AIR, WATER, ICE, SOLID = (int(m) for m in (Material.AIR, Material.WATER, Material.ICE, Material.SOLID))


@dataclass(frozen=True)
class SceneSpec:
    """A named scene: how to build it, how long to run it, and how to measure the paper's claim.

    Attributes:
        name: registry key and file stem of its outputs.
        figure: the paper's figure(s) it reproduces, e.g. "Fig. 11".
        summary: one line for ``--list`` and the README.
        build: ``build(size, seed, device, **overrides) -> (Simulation, meta)``.
        seconds: default simulated time [s] per size.
        measure: ``measure(sim, meta) -> dict`` of the numbers the mechanism is judged by.
        drive: optional ``drive(sim, meta, t)`` called before every control interval (moving emitters).
    """

    name: str
    figure: str
    summary: str
    build: Callable
    seconds: dict
    measure: Callable
    drive: Callable | None = None


def scene(name: str, figure: str, summary: str, *, seconds: dict, measure: Callable, drive: Callable | None = None):
    """Decorator of a scene's build function: stamps ``name`` and ``figure`` into the meta it returns and attaches
    its :class:`SceneSpec` as ``.spec`` (the package's registry lists the decorated functions)."""
    def deco(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def build(size: str = "small", seed: int = 0, device: str | None = None, **overrides):
            sim, meta = fn(size=size, seed=seed, device=device, **overrides)
            meta.update(name=name, figure=figure)
            return sim, meta

        build.spec = SceneSpec(name, figure, summary, build, dict(seconds), measure, drive)
        return build
    return deco


def check_size(size: str) -> float:
    """The particle spacing [m] of a size; raises for an unknown size."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    return SPACING[size]


def split_overrides(overrides: dict, scene_keys: dict) -> tuple[dict, dict]:
    """Split ``overrides`` into scene parameters (defaults ``scene_keys``) and SimConfig fields (checked there)."""
    params = dict(scene_keys)
    cfg = {}
    for k, v in overrides.items():
        if k in params:
            params[k] = v
        else:
            cfg[k] = v
    return params, cfg


def scene_config(preset: str, spacing: float, cfg_overrides: dict, **defaults) -> SimConfig:
    """A preset at the scene's spacing, F = 1 and the paper's emitters (their heat reaches the ice through the SPH
    air alone: SimConfig.jet_wall_heat = "sph") unless overridden; unknown keys raise (listing valid ones)."""
    base = dict(spacing=spacing, thermal_factor=1.0, jet_wall_heat="sph")
    base.update(defaults)
    base.update(cfg_overrides)
    try:
        return SimConfig.preset(preset, **base)
    except ValueError as exc:
        raise ValueError(f"{exc} (or a scene parameter; see the scene's docstring)") from None


def ice_materials(ice_speedup: float, air_viscosity_factor: float = 1.0) -> dict:
    """Materials override: the ice's latent heat and heat capacity / G; the air's viscosity x a factor."""
    if not (1.0 <= float(ice_speedup) <= 1.0e4):
        raise ValueError(f"ice_speedup must be in [1, 1e4], got {ice_speedup!r}")
    ice = DEFAULT_MATERIALS[Material.ICE]
    mats = {"ice": {"latent_heat": ice.latent_heat / ice_speedup, "heat_capacity": ice.heat_capacity / ice_speedup}}
    if air_viscosity_factor != 1.0:
        if not (0.0 < float(air_viscosity_factor) <= 100.0):
            raise ValueError(f"air_viscosity_factor must be in (0, 100], got {air_viscosity_factor!r}")
        mats["air"] = {"viscosity": DEFAULT_MATERIALS[Material.AIR].viscosity * air_viscosity_factor}
    return mats


def snap_up(length: float, dx: float) -> float:
    """``length`` rounded up to a whole number of spacings [m]."""
    return math.ceil(length / dx - 1e-9) * dx


def melted_fraction(sim: Simulation, index: np.ndarray) -> float:
    """Melted share [0, 1] of the ice that the particles ``index`` held at build (drained ones count 1)."""
    index = np.asarray(index)
    if index.size == 0:
        return float("nan")
    f = np.where(sim.active()[index], sim.liquid_fraction()[index], 1.0)
    return float(f.mean())


def scene_meta(size: str, seed: int, sim: Simulation, tank, **extra) -> dict:
    """The meta dict every scene returns (the :func:`scene` decorator adds ``name`` and ``figure``).

    ``x0`` / ``media0``: positions and media at build; ``groups``: named particle index sets the measure uses;
    ``views``, ``slice_y``, ``slice_z``, ``outline``, ``t_range``: what the frame renderer (``icecarve_viz``)
    draws; ``control_interval``: the longest step between two calls of the scene's ``drive`` [s].
    """
    meta = dict(size=size, seed=int(seed),
                tank=(tuple(map(float, tank[0])), tuple(map(float, tank[1]))), spacing=sim.config.spacing,
                ambient=sim.config.ambient_temperature, x0=sim.positions(), media0=sim.media(), groups={},
                views=("side",), slice_y=0.5 * (tank[0][1] + tank[1][1]), slice_z=None, outline=(),
                t_range=(0.0, max(30.0, sim.config.ambient_temperature)), control_interval=None)
    meta.update(extra)
    return meta

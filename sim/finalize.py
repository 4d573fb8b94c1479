"""Finalising a scene: a :class:`~sim.builder.SceneBuilder` becomes the device Model, State and Control.

Everything that is computed once per scene lives here: per-particle masses, heat capacities and enthalpies
(with the thermal factor F), the stability limits that set the substep, the tiling of the scene into
``n_worlds`` worlds, the emitters' control buffer, the neighbour grid and its first list, the Akinci boundary
volumes and the free rigid bodies. The solver (``sim/solver.py``) and the runtime (``sim/simulation.py``) only
read what this returns; nothing here imports either of them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from . import fluid
from .control import EmitterControl
from .materials import Material
from .neighbors import NeighborGrid
from .rigid import RigidBodies
from .stability import MAX_MACH, StepLimits, step_limits
from .types import FLAG_NEIGHBOR_OVERFLOW, N_FLAGS, N_LEDGER, TANK_WALL_BODY, Model, State

if TYPE_CHECKING:
    from .builder import SceneBuilder


@dataclass
class Finalized:
    """What :func:`finalize` puts on the device for one scene (all worlds)."""

    model: Model
    state: State
    #: the emitters' host buffer, validation and the device Control it uploads to
    control: EmitterControl
    #: neighbour grid and list, built on the initial positions
    grid: NeighborGrid
    #: free ice bodies (Sec 5.3), or None when every ice body is anchored (no rigid arrays or launches)
    rigid: RigidBodies | None
    #: stability limits; ``limits.dt`` is the largest stable substep [s]
    limits: StepLimits
    #: the neighbour skin in use, a fraction of h (SimConfig.neighbor_skin resolved for this device)
    neighbor_skin: float
    #: threads per particle of the fluid passes (SimConfig.neighbor_lanes resolved for this device and size)
    neighbor_lanes: int


def check_n_worlds(n_worlds) -> int:
    """``n_worlds`` as an int, or ValueError naming the valid range."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or not 1 <= n_worlds <= 65536:
        raise ValueError(f"n_worlds must be an integer in [1, 65536], got {n_worlds!r}")
    return int(n_worlds)


def effective_materials(cfg, mats: dict) -> dict:
    """The media as the solver sees them: the ice's heat capacity and latent heat divided by
    ``cfg.ice_thermal_factor`` G (its storage sped up; air, water and solids unchanged), the same table otherwise.

    Everything that depends on heat capacities (per-particle constants, the diffusion and surface-flux step limits)
    reads this table, so a scene built with G is the scene built with ice of capacity c_i / G and latent heat L / G
    (which is what sim.scenes' ``ice_speedup`` override does by hand)."""
    G = cfg.ice_thermal_factor
    if G == 1.0:
        return mats
    ice = mats[Material.ICE]
    out = dict(mats)
    out[Material.ICE] = dataclasses.replace(ice, heat_capacity=ice.heat_capacity / G, latent_heat=ice.latent_heat / G)
    return out


def thermal_constants(cfg, mats, medium: np.ndarray, temp: np.ndarray):
    """Per-particle mass [kg], heat capacities below / above the melting band [J/K], latent heat [J] (all / F)
    and initial enthalpy [J] (0 = ice at 0 C, fully solid; water at 0 C holds its latent heat).

    Air's mass follows its rest density at its temperature when convection is on (Eq 7); ice and water are one
    substance, ice below the band and water above, the latent heat in between (Sec 5).
    """
    n = len(medium)
    vol0, F = cfg.spacing**3, cfg.thermal_factor
    mass = np.empty(n)
    c_lo, c_hi, lat = np.empty(n), np.empty(n), np.zeros(n)
    ice, water = mats[Material.ICE], mats[Material.WATER]
    for m in Material:
        sel = medium == m
        if not sel.any():
            continue
        p = mats[m]
        if m == Material.AIR and cfg.convection:
            mass[sel] = p.rest_density / (1.0 + temp[sel] * cfg.convection_theta) * vol0  # at rest (Eq 7)
        else:
            mass[sel] = p.rest_density * vol0
        if m in (Material.ICE, Material.WATER):
            c_lo[sel] = mass[sel] * ice.heat_capacity / F
            c_hi[sel] = mass[sel] * water.heat_capacity / F
            lat[sel] = mass[sel] * ice.latent_heat / F
        else:
            c_lo[sel] = c_hi[sel] = p.thermal_density * vol0 * p.heat_capacity / F
    liquid0 = (medium == Material.WATER).astype(np.int32)
    enth = np.where(temp < 0, temp * c_lo, np.where(temp > 0, lat + temp * c_hi, lat * liquid0))
    return mass, c_lo, c_hi, lat, enth


def max_temperature(builder: SceneBuilder, temp: np.ndarray) -> float:
    """Highest temperature the scene can reach [C]: its initial maximum or the emitters' full-power outlet."""
    t = float(temp.max(initial=builder.config.ambient_temperature))
    if builder.emitters:
        t = max(t, builder.config.ambient_temperature + builder.config.emitter.max_temperature_rise)
    return t


def validate_temperatures(builder: SceneBuilder, temp, present) -> None:
    """Refuse temperatures that reach Eq 8's T_max (its denominator), naming the parameter to change."""
    cfg = builder.config
    if not (cfg.convection and cfg.fluid_dynamics and Material.AIR in present):
        return
    t_max = cfg.buoyancy_t_max
    if temp.max() >= t_max - 1.0:
        raise ValueError(f"an initial temperature ({temp.max():.4g} C) reaches buoyancy_t_max={t_max} C of Eq 8; "
                         f"raise buoyancy_t_max or lower the temperature")
    if builder.emitters and cfg.ambient_temperature + cfg.emitter.max_temperature_rise >= t_max - 1.0:
        raise ValueError(
            f"emitter.max_temperature_rise={cfg.emitter.max_temperature_rise} K puts the outlet at "
            f"{cfg.ambient_temperature + cfg.emitter.max_temperature_rise} C, reaching buoyancy_t_max={t_max} C "
            f"of Eq 8; lower it or raise buoyancy_t_max")


def scene_limits(builder: SceneBuilder, host: dict, medium, temp, present, free_body) -> StepLimits:
    """The stability limits of a scene (sim/stability.py) from bounds on its speeds and accelerations.

    Flow speeds are bounded by free fall over the tank height (water, free ice) and the emitters' outlet (SPH
    air); a bound above MAX_MACH x a medium's speed of sound is refused, naming the stiffness that would do."""
    cfg = builder.config
    mats = effective_materials(cfg, builder.materials)
    has_free_ice = bool((free_body >= 0).any())
    moving = [m for m in present if m in (Material.WATER, Material.AIR)] if cfg.fluid_dynamics else []
    if has_free_ice:
        moving.append(Material.ICE)  # free ice moves like water: its speed of sound bounds the step
    g = float(np.linalg.norm(cfg.gravity))
    height = builder.tank_hi[2] - builder.tank_lo[2]
    speed = {Material.WATER: math.sqrt(2 * g * height), Material.AIR: 0.5, Material.ICE: math.sqrt(2 * g * height)}
    if builder.emitters and cfg.air_model == "sph":
        speed[Material.AIR] = max(speed[Material.AIR], cfg.emitter.outlet_speed)
    movers = np.isin(medium, [1, 0]) | (free_body >= 0)
    init_speed = float(np.linalg.norm(host["velocity"][movers], axis=1).max(initial=0.0))
    for m in moving:
        c = math.sqrt(mats[m].stiffness)
        if max(speed[m], init_speed) > MAX_MACH * c:
            what = "emitter.outlet_speed" if m == Material.AIR and builder.emitters else "the tank height"
            raise ValueError(
                f"flow speed bound {max(speed[m], init_speed):.3g} m/s of {m.name} (from {what}) exceeds "
                f"{MAX_MACH} x its speed of sound {c:.3g} m/s: raise materials[{m.name}].stiffness to at "
                f"least {(max(speed[m], init_speed) / MAX_MACH) ** 2:.3g} m^2/s^2")
    speed_bound = max([speed[m] for m in moving] + [init_speed], default=0.0)
    accel_bound = g
    if cfg.convection and Material.AIR in moving:
        t_hi = max_temperature(builder, temp)
        accel_bound += cfg.buoyancy_sigma * abs(1.0 / (cfg.buoyancy_t_max - t_hi)
                                                - 1.0 / (cfg.buoyancy_t_max - cfg.ambient_temperature))
    # Water can freeze into ice (and ice melt into water), so both bound the diffusion step if either exists.
    thermal_media = sorted(set(present) | ({Material.ICE, Material.WATER}
                                           if {Material.ICE, Material.WATER} & set(present) else set()))
    # Held particles have their temperature imposed and tank walls take no part in heat: neither integrates its
    # temperature, so neither bounds the diffusion step (sim/stability.py thermal_diffusivity_bound).
    integrating = (host["fixed"] == 0) & (host["body"] != TANK_WALL_BODY)
    conducting = [m for m in thermal_media
                  if m in (Material.ICE, Material.WATER) or (integrating & (medium == m)).any()]
    h = cfg.support_radius
    faces = sum(0 if cfg.periodic[k] else (2 if builder.tank_hi[k] - builder.tank_lo[k] < 2 * h else 1)
                for k in range(3))
    return step_limits(cfg, mats, thermal_media, moving, speed_bound, accel_bound, faces, conducting)


def neighbor_grid(builder: SceneBuilder, n_particles: int, n_worlds: int, radius: float, skin: float,
                  device: str) -> NeighborGrid:
    """The uniform grid over the tank plus its walls (Sec 4): cells at least one list radius ``radius`` [m] wide,
    periodic axes split into whole cells."""
    cfg = builder.config
    origin, cell, dims, length = [], [], [], []
    for k in range(3):
        lo, hi = builder.tank_lo[k], builder.tank_hi[k]
        span = hi - lo
        length.append(span)
        if cfg.periodic[k]:
            nc = int(math.floor(span / radius + 1e-9))
            if nc < 3:
                raise ValueError(f"periodic axis {'xyz'[k]} must span at least 3 support radii ({3 * radius} m)")
            origin.append(lo)
            cell.append(span / nc)
            dims.append(nc)
        else:
            pad = 3.0 * cfg.spacing
            # floor: cells at least one list radius wide, or the 27-cell search would miss pairs
            nc = max(1, int(math.floor((span + 2 * pad) / radius + 1e-9)))
            origin.append(lo - pad)
            cell.append((span + 2 * pad) / nc)
            dims.append(nc)
    return NeighborGrid(n_particles, n_worlds, origin, cell, dims, length, cfg.periodic, radius, cfg.max_neighbors,
                        device, skin=skin)


def finalize(builder: SceneBuilder, device: str, n_worlds: int = 1) -> Finalized:
    """Put a scene on ``device``, tiled ``n_worlds`` times (world-major), and build its first neighbour list.

    Raises:
        ValueError: if the configuration cannot be stable or the scene is invalid (names the parameter).
    """
    W = check_n_worlds(n_worlds)
    cfg = builder.config
    mats = effective_materials(cfg, builder.materials)
    host = builder.particles()
    n = len(host["x"])  # per world until the arrays are tiled below
    medium = host["medium"].astype(np.int32)
    temp = host["temperature"].astype(np.float64)
    dx = cfg.spacing
    present = sorted({Material(m) for m in np.unique(medium)} | (
        {Material.WATER} if cfg.melt_water == "particles" and (medium == Material.ICE).any() else set()))
    validate_temperatures(builder, temp, present)
    mass, c_lo, c_hi, lat, enth = thermal_constants(cfg, mats, medium, temp)

    # Free ice (Sec 5.3): index of each particle's free rigid body, -1 for everything else.
    free_boxes = [b for b in builder.boxes if b.medium == Material.ICE and not b.anchored]
    free_body = np.full(n, -1, dtype=np.int64)
    for k, box in enumerate(free_boxes):
        free_body[(host["body"] == box.body) & (medium == Material.ICE)] = k
    if free_boxes and (free_body < 0).all():
        raise ValueError("the free ice bodies hold no particles (other bodies took their lattice sites)")
    limits = scene_limits(builder, host, medium, temp, present, free_body)

    # Device arrays: the scene tiled W times, world-major.
    dev = device
    tile = lambda a: np.tile(np.asarray(a), (W,) + (1,) * (np.asarray(a).ndim - 1))  # noqa: E731
    f32 = lambda a: wp.array(np.asarray(tile(a), dtype=np.float32), dtype=wp.float32, device=dev)  # noqa: E731
    i32 = lambda a: wp.array(np.asarray(tile(a), dtype=np.int32), dtype=wp.int32, device=dev)  # noqa: E731
    v3 = lambda a: wp.array(np.asarray(tile(a), dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev)  # noqa: E731
    tab = lambda attr: wp.array(np.array([getattr(mats[m], attr) for m in Material], dtype=np.float32),  # noqa: E731
                                dtype=wp.float32, device=dev)
    model = Model(config=cfg, materials=mats, device=dev, n_particles=n * W, n_worlds=W)
    model.particle_mass = f32(mass)
    model.particle_heat_capacity_lo = f32(c_lo)
    model.particle_heat_capacity_hi = f32(c_hi)
    model.particle_latent = f32(lat)
    model.particle_fixed = i32(host["fixed"])
    model.particle_fixed_enthalpy = f32(enth)
    is_solid = medium == Material.SOLID
    model.particle_wall_velocity = v3(np.where(is_solid[:, None], host["velocity"], 0.0))
    model.particle_body = i32(host["body"])
    model.particle_world = wp.array(np.repeat(np.arange(W, dtype=np.int32), n), dtype=wp.int32, device=dev)
    model.mat_rest_density = tab("rest_density")
    model.mat_viscosity = tab("viscosity")
    model.mat_stiffness = tab("stiffness")
    model.mat_conductivity = tab("conductivity")
    model.tank_lo, model.tank_hi = builder.tank_lo, builder.tank_hi
    model.has_air = Material.AIR in present
    model.has_water = Material.WATER in present
    model.has_ice = Material.ICE in present
    model.has_solid = Material.SOLID in present
    model.n_emitters = len(builder.emitters)

    state = State()
    state.particle_x = v3(host["x"])
    state.particle_v = v3(np.where(is_solid[:, None], 0.0, host["velocity"]))
    state.particle_enthalpy = f32(enth)
    state.particle_temperature = f32(temp)
    state.particle_liquid_fraction = f32(np.zeros(n))
    state.particle_medium = i32(medium)
    state.particle_active = i32(np.ones(n))
    state.particle_ice_fraction = f32(np.ones(n))
    state.particle_drained_enthalpy = f32(np.zeros(n))
    # Dynamics arrays exist only for scenes that move fluid (heat-only levels allocate none of them).
    nd = n if cfg.fluid_dynamics else 0
    state.particle_density = f32(np.array([mats[Material(m)].rest_density for m in medium])[:nd])
    state.particle_pressure = f32(np.zeros(nd))
    state.particle_volume = f32(np.full(n, dx**3))
    state.particle_interface = i32(np.zeros(nd))
    state.error_flags = wp.zeros((W, N_FLAGS), dtype=wp.int32, device=dev)
    state.ledger = wp.zeros((W, N_LEDGER), dtype=wp.float64, device=dev)
    state.particle_heat_log = wp.zeros((N_LEDGER, n * W), dtype=wp.float64, device=dev)

    control = EmitterControl(builder.emitters, W, model.tank_lo, model.tank_hi, dev)

    # Neighbour grid over the tank plus its walls. Lists hold pairs within h (1 + skin); only scenes that move use
    # a skin (static lists never go stale).
    skin = cfg.skin_for(dev)
    lanes = cfg.lanes_for(dev, n * W)
    if lanes > 1 and not str(dev).startswith("cuda") and not wp.config.enable_cpu_blocks:
        raise ValueError(f"neighbor_lanes={lanes} needs thread blocks of that size: on the CPU set "
                         "warp.config.enable_cpu_blocks = True first, or use neighbor_lanes=1")
    skin_m = skin * cfg.support_radius
    grid = neighbor_grid(builder, n * W, W, cfg.support_radius + skin_m, skin_m, dev)
    model.grid_origin, model.grid_cell = tuple(map(float, grid.origin)), tuple(map(float, grid.cell))
    model.grid_dims = tuple(map(int, grid.dims))
    grid.build(model.particle_world, state.particle_x, state.particle_active, state.error_flags,
               FLAG_NEIGHBOR_OVERFLOW)

    # Akinci boundary volumes of the static solids, for the fluid kernels only: heat uses the lattice volume.
    model.particle_boundary_volume = wp.zeros(nd * W, dtype=wp.float32, device=dev)
    if model.has_solid and cfg.fluid_dynamics:
        wp.launch(fluid.compute_boundary_volume, n * W,
                  inputs=[grid.count, grid.index, grid.length, grid.periodic,
                          cfg.support_radius, dx**3, state.particle_x, state.particle_medium],
                  outputs=[model.particle_boundary_volume], device=dev)

    rigid = None
    if free_boxes:
        spins = np.array([b.angular_velocity for b in free_boxes], dtype=np.float64).reshape(-1, 3)
        rigid = RigidBodies(n_per_world=n, n_worlds=W, free_body=free_body, x=host["x"], mass=mass,
                            velocity=host["velocity"], lattice=host["lattice"], dx=dx, dt_max=limits.dt, device=dev,
                            angular_velocity=spins)
        # the particles start with the rigid motion's velocities (v = V + omega x r)
        free = np.tile(free_body, W)[:, None] >= 0
        state.particle_v.assign(np.where(free, rigid.initial_particle_velocity(),
                                         state.particle_v.numpy()).astype(np.float32))
    return Finalized(model=model, state=state, control=control, grid=grid, rigid=rigid, limits=limits,
                     neighbor_skin=skin, neighbor_lanes=lanes)

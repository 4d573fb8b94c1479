"""Time step from the stability limits (docs/design.md, Numerical stability), and up-front refusals.

dt = cfl * min(dt_cfl, dt_visc, dt_diff, dt_force) with
    dt_cfl   = h / (c_max + v_max)                     sound + flow (Courant, Monaghan 1992)
    dt_visc  = 0.125 h^2 / nu_max                      explicit viscosity (Eq 4-5)
    dt_diff  = 0.125 h_H^2 / alpha_max                 explicit heat diffusion (Eq 1), alpha with F, over the
                                                       particles that integrate their temperature (not held)
    dt_force = sqrt(h / a_max)                         external accelerations (gravity, Eq 8)
    dt_wall  = 2 h rho_c_min / (n_faces U F)           explicit Newton cooling at the tank walls (Sec 7)
    dt_surf  = 2 dx rho_c_ice / (6 (h_0 + h_amb) F)    explicit surface-flux heating (surface_flux model)
Each limit is divided by the same factor ``cfl`` in (0, CFL_MAX]; 0.5 is the largest value that the
test suite shows stable for every limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .config import SimConfig
from .jet import surface_jet_constants
from .materials import Material, MaterialProps

#: The weakly compressible model needs the flow well below the numerical speed of sound.
MAX_MACH = 0.3


class UnstableSimulationError(RuntimeError):
    """Raised when a step produced non-finite values or runaway velocities, or the neighbour list overflowed."""


@dataclass(frozen=True)
class StepLimits:
    """The individual limits [s] and the chosen substep dt [s]."""

    cfl: float
    viscous: float
    diffusion: float
    force: float
    wall: float  #: Newton cooling at the tank walls (see :func:`wall_cooling_rate`)
    surface: float  #: jet and ambient transfer of the surface-flux model (see :func:`surface_flux_rate`)
    dt: float
    max_speed: float  #: runaway threshold [m/s]: beyond the speed of sound the model is invalid


def thermal_diffusivity_bound(present: list[Material], materials: dict[Material, MaterialProps], F: float,
                              extra: tuple[tuple[float, float], ...] = ()) -> float:
    """Largest effective diffusivity [m^2/s] over pairs of present media (either form of Eq 1), times F.

    A pair (a, b) exchanges heat with conductivity K_ab/2 = 2 k_a k_b / (k_a + k_b) (gradient form) into
    the smaller of the two heat capacities; the Laplacian form uses each particle's own k. ``extra`` adds phases
    that are no medium of their own, as (k [W/(m K)], rho c [J/(m^3 K)]): static melt water in lattice coordinates
    (:func:`lattice_phases`). Only particles that integrate their temperature belong here: a pair with a held
    particle conducts with the free side's k (sim/heat.py pair_conductivity), which that medium's own term
    bounds. Its mirror factor 2 raises the largest decay rate of a lattice column next to a held solid by 14 % at
    h_H = 2 dx (23 % at 2.5 dx, 28 % at 3 dx); explicit Euler then stays stable up to dt = 0.30 dx^2 / alpha at
    h_H = 2 dx, above the 0.25 dx^2 / alpha that cfl = 0.5 allows (0.61 against 0.56 at 3 dx).
    """
    phases = [(materials[m].conductivity, materials[m].volumetric_heat_capacity) for m in present] + list(extra)
    best = 0.0
    for ka, ca in phases:
        best = max(best, ka / ca)
        for kb, cb in phases:
            if ka + kb > 0.0:
                best = max(best, 2.0 * ka * kb / (ka + kb) / min(ca, cb))
    return best * F


def lattice_phases(materials: dict[Material, MaterialProps]) -> tuple[tuple[float, float], ...]:
    """(k, rho c) of ice and water that changed phase in place (heat-only scenes), per lattice volume.

    Melt water of an ice cell holds rho_i c_w per cell and conducts as k_w rho_w / rho_i between lattice sites (a
    layer (rho_i / rho_w) dx thick, sim/heat.py lattice_conductivity); ice frozen from a water cell holds rho_w c_i
    and conducts as k_i rho_i / rho_w. With the default media melt water's diffusivity is (rho_w / rho_i)^2 = 1.19
    times water's, still below ice's.
    """
    ice, water = materials[Material.ICE], materials[Material.WATER]
    ratio = water.rest_density / ice.rest_density
    return ((water.conductivity * ratio, ice.rest_density * water.heat_capacity),
            (ice.conductivity / ratio, water.rest_density * ice.heat_capacity))


def wall_cooling_rate(cfg: SimConfig, materials: dict[Material, MaterialProps], present: list[Material],
                      faces: int) -> float:
    """Largest relaxation rate [1/s] of a particle's temperature under the wall cooling of sim/heat.py.

    A non-solid particle within h of ``faces`` tank faces loses U (V / h) (T - T_amb) through each (Sec 7,
    Fig 6), so its temperature relaxes toward ambient at faces U F / (h rho c); explicit Euler overshoots once
    dt times that rate passes 1 and diverges past 2, so the limit is 2 / rate (times cfl <= 0.5: no overshoot;
    like the other limits, a stability bound divided by cfl). Without it a 5 cm SPH-air scene at F = 1e3 and
    cfl 0.5 reached 1e26 K within 100 substeps, finite and unflagged (tests/test_stability.py runs it).
    """
    if cfg.wall_heat_transfer <= 0.0 or faces <= 0:
        return 0.0
    rho_c = min((materials[m].volumetric_heat_capacity for m in present if m != Material.SOLID), default=math.inf)
    return faces * cfg.wall_heat_transfer * cfg.thermal_factor / (cfg.support_radius * rho_c)


def surface_flux_rate(cfg: SimConfig, materials: dict[Material, MaterialProps], present: list[Material]) -> float:
    """Largest relaxation rate [1/s] of an exposed particle's temperature under the surface-flux model (Sec 7).

    An ice or water particle takes (h + h_amb) A (T_target - T) through its exposed area A, at most the six
    faces of its cell, A / V <= 6 / dx, into rho c V / F, with the jet's h at most its axis value h_0
    (sim/jet.py; the profile falls off the axis): rate <= 6 (h_0 + h_amb) F / (dx rho c). Like the
    wall cooling it is explicit; without a limit an ice block at h_amb = 1e5, F = 1e4 and 5 cm spacing in a
    -20 C room took up 1.4 MJ from the room and melted, the relaxation overshooting every substep.
    """
    split = cfg.correlated_jet_wall_heat  # the SPH air takes the room's part
    if cfg.air_model != "surface_flux" and not split:
        return 0.0
    jet_consts = surface_jet_constants(cfg.emitter, cfg.ambient_temperature, cfg.jet_heat_scale)
    coeff = (0.0 if jet_consts is None else jet_consts.h0) + (0.0 if split else cfg.ambient_heat_transfer)
    rho_c = min((materials[m].volumetric_heat_capacity for m in present if m in (Material.ICE, Material.WATER)),
                default=math.inf)
    return 6.0 * coeff * cfg.thermal_factor / (cfg.spacing * rho_c)


def step_limits(cfg: SimConfig, materials: dict[Material, MaterialProps], present: list[Material],
                moving: list[Material], speed_bound: float, accel_bound: float, wall_faces: int = 3,
                conducting: list[Material] | None = None) -> StepLimits:
    """Compute the substep and refuse configurations that cannot be stable.

    Args:
        present: media with particles in the scene.
        conducting: media with particles that integrate their temperature (not held, no tank wall), which bound
            the diffusion step; ``present`` if None. In heat-only scenes with ice or water the phases that change
            in place (:func:`lattice_phases`) bound it too.
        moving: media that move (fluids when fluid dynamics is on).
        speed_bound: a priori bound on flow speed [m/s] (emitter outlet speed, free fall over the tank).
        accel_bound: bound on external acceleration [m/s^2].
        wall_faces: most tank faces a particle can be within h of (one per non-periodic axis, two where the
            tank is narrower than 2 h).

    Raises:
        ValueError: naming the parameter that makes the configuration unstable.
    """
    h = cfg.support_radius
    inf = math.inf
    dt_cfl = dt_visc = dt_force = inf
    max_speed = inf
    if moving:
        c_max = max(math.sqrt(materials[m].stiffness) for m in moving)
        c_min = min(math.sqrt(materials[m].stiffness) for m in moving)
        for m in moving:
            if materials[m].stiffness <= 0.0:
                raise ValueError(f"materials[{m.name}].stiffness must be > 0 when fluid_dynamics is on")
        if speed_bound > MAX_MACH * c_min:
            slow = min(moving, key=lambda m: materials[m].stiffness)
            raise ValueError(
                f"flow speed bound {speed_bound:.3g} m/s exceeds {MAX_MACH} x the speed of sound of "
                f"{slow.name} ({c_min:.3g} m/s): raise materials[{slow.name}].stiffness to at least "
                f"{(speed_bound / MAX_MACH) ** 2:.3g} m^2/s^2 or lower emitter.outlet_speed"
            )
        dt_cfl = h / (c_max + speed_bound)
        nu_max = max(materials[m].viscosity / materials[m].rest_density for m in moving)
        # Artificial viscosity acts like nu = alpha c h / 10 (3D), and must obey the same limit.
        nu_max = max(nu_max, cfg.artificial_viscosity * c_max * h / 10.0)
        dt_visc = 0.125 * h * h / nu_max if nu_max > 0 else inf
        dt_force = math.sqrt(h / accel_bound) if accel_bound > 0 else inf
        max_speed = c_max
    conducting = present if conducting is None else conducting
    in_place = () if cfg.fluid_dynamics or not {Material.ICE, Material.WATER} & set(conducting) \
        else lattice_phases(materials)
    alpha = thermal_diffusivity_bound(conducting, materials, cfg.thermal_factor, in_place)
    dt_diff = 0.125 * cfg.heat_support_radius**2 / alpha if alpha > 0 else inf
    rate = wall_cooling_rate(cfg, materials, present, wall_faces)
    dt_wall = 2.0 / rate if rate > 0 else inf
    rate = surface_flux_rate(cfg, materials, present)
    dt_surf = 2.0 / rate if rate > 0 else inf
    dt = cfg.cfl * min(dt_cfl, dt_visc, dt_diff, dt_force, dt_wall, dt_surf)
    if not math.isfinite(dt):
        dt = cfg.cfl * 1.0
    return StepLimits(dt_cfl, dt_visc, dt_diff, dt_force, dt_wall, dt_surf, dt, max_speed)

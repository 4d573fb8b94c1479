"""Frozen configuration: what a scene simulates and how finely. Presets are named entries.

Every field has SI units in its docstring. Derived values (support radii, time step, substeps)
are computed from the fields, never stored as defaults. Unknown override keys raise.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

AIR_MODELS = ("sph", "surface_flux")
MELT_WATER_MODES = ("particles", "drained")
HEAT_FORMS = ("gradient", "laplacian")
JET_WALL_HEAT = ("sph", "correlation")
SOLVERS = ("particles", "column")

#: Largest CFL factor accepted; above it the explicit scheme is not stable (checked in tests).
CFL_MAX = 0.5
#: Accepted particle spacing range [m].
SPACING_RANGE = (5.0e-4, 0.05)


#: SimConfig.neighbor_skin when left None on a CUDA device (benchmarks/results/gpu_throughput.md)
DEFAULT_CUDA_SKIN = 0.1
#: Accepted SimConfig.neighbor_lanes (threads per particle in the fluid passes: one block per particle)
NEIGHBOR_LANES = (1, 2, 4, 8, 16, 32, 64, 128)
#: SimConfig.neighbor_lanes when left None on a CUDA device: LANES_CUDA for scenes of at most LANES_CUDA_MAX
#: particles (all worlds), 1 above: on an H100 32 lanes beat 8 and 16 at every size measured, and beat 1 lane up to
#: a break-even near this size (benchmarks/results/gpu_throughput.md, the icecarve_lanesL rows).
LANES_CUDA = 32
LANES_CUDA_MAX = 61440

@dataclass(frozen=True)
class EmitterConfig:
    """Fixed properties of one hair-dryer-like heat emitter (Sec 7). Pose and power are Control.

    Attributes:
        cone_angle: half-angle of the cone the emitter acts in [deg].
        reach: length of the cone along its axis [m].
        outlet_speed: air speed the emitter relaxes air toward, along its axis [m/s]; with the nozzle radius and the
            outlet's temperature it sets the nozzle's mass flow, which sets how fast the cone's SPH air is relaxed
            (sim/emitters.py) and the surface-flux jet's heat transfer (sim/jet.py).
        max_temperature_rise: outlet temperature at full power minus ambient [K]; T_out = T_amb + power * this.
        relaxation_time: time constant of the relaxation of the SPH air's velocity in the cone toward the outlet's
            [s] (its temperature relaxes at the rate the nozzle's mass flow renews the cone's air; sim/emitters.py).
        nozzle_radius: radius of the cone's apex disc [m]; the cone starts as a disc, not a point.
        standoff: nozzle-to-surface distance H [m] at which the surface-flux model evaluates the jet's heat
            transfer (sim/jet.py: Martin's H/D dependence and the effectiveness of the jet's core); the
            distance of the emitter above the surface it heats, e.g. the env's emitter height.
    """

    cone_angle: float = 15.0
    reach: float = 0.03
    outlet_speed: float = 1.5
    max_temperature_rise: float = 80.0
    relaxation_time: float = 0.005
    nozzle_radius: float = 0.006
    standoff: float = 0.012

    def __post_init__(self) -> None:
        check_range("EmitterConfig.cone_angle", self.cone_angle, 0.5, 60.0)
        check_range("EmitterConfig.reach", self.reach, 1.0e-3, 1.0)
        check_range("EmitterConfig.outlet_speed", self.outlet_speed, 0.0, 50.0)
        check_range("EmitterConfig.max_temperature_rise", self.max_temperature_rise, 0.0, 500.0)
        check_range("EmitterConfig.relaxation_time", self.relaxation_time, 1.0e-5, 10.0)
        check_range("EmitterConfig.nozzle_radius", self.nozzle_radius, 0.0, 0.5)
        check_range("EmitterConfig.standoff", self.standoff, 1.0e-4, 1.0)


@dataclass(frozen=True)
class SimConfig:
    """Simulation switches and numerical parameters.

    Attributes:
        spacing: initial particle spacing dx [m].
        support_factor: SPH support radius of the fluid kernels, h_F / dx (Eq 2-5).
        heat_support_factor: support radius of the heat kernel, h_H / dx (Eq 1); at most support_factor.
        cfl: safety factor applied to every stability limit (CFL, viscous, diffusion, force); (0, CFL_MAX].
        thermal_factor: F >= 1 divides every medium's heat capacity and latent heat: all thermal processes run
            F times faster (heat-only studies of one time scale).
        ice_thermal_factor: G >= 1 divides the ice's latent heat and heat capacity alone (its storage: what
            warming and melting it costs), on top of F: the ice melts G times faster for the heat it receives
            while air, water and solids keep their heat capacities, so an emitter's air still carries its
            physical heat (the env's speed-up; docs/physics.md, "Time scale").
        gravity: gravitational acceleration [m/s^2], +z up.
        ambient_temperature: temperature of the surroundings [C] (walls, Eq 8 reference, emitter base).
        fluid_dynamics: move water and air by SPH (Eq 2-8); False = heat transfer only, nothing moves.
        convection: natural convection of SPH air: Eq 7 rest density and Eq 8 buoyancy.
        air_model: "sph" (air particles, Sec 6) or "surface_flux" (no air particles; heat flux on exposed ice).
        melt_water: "particles" (melted ice becomes SPH water) or "drained" (it leaves, mass and heat counted).
        heat_form: Eq 1 as "laplacian" (the paper) or "gradient" [Cleary & Monaghan 1999] (default).
        interface_pressure: Eq 6, non-negative pressure for particles at an interface between media.
        convection_theta: theta of Eq 7 [1/K].
        buoyancy_sigma: sigma of Eq 8 [m K / s^2] (the force per unit mass is sigma/(T_max - T)).
        buoyancy_t_max: T_max of Eq 8 [C]; no temperature in the scene may reach it.
        wall_heat_transfer: Newton cooling coefficient toward ambient at the tank walls [W/(m^2 K)]; 0 makes the
            walls adiabatic (tank-wall particles never exchange heat by Eq 1, so nothing crosses them).
        artificial_viscosity: Monaghan alpha between fluid particles (stabilises weakly compressible SPH).
        surface_tension: cohesion coefficient gamma between water particles [m^4/(kg s^2)] [Akinci 2013].
        jet_heat_scale: surface-flux model: factor on the jet's heat-transfer coefficient h(r), which comes from
            the impinging-jet correlations of sim/jet.py for the emitter's speed, nozzle and standoff (1 = the
            correlations; the enthalpy cap still holds at any factor).
        ambient_heat_transfer: surface-flux model: coefficient toward ambient on exposed ice [W/(m^2 K)].
        solver: "particles" (SPH particles, every scene) or "column" (the column level: one anchored ice block as a
            lattice of cells with implicit conduction and the surface-flux heat model, one update per step;
            sim/column.py; SceneBuilder.build refuses other scenes).
        jet_wall_heat: SPH air: how an emitter's jet heats the ice it reaches. "sph": through the air alone (the
            paper, and its scenes); "correlation" (the ladder's SPH presets): exposed ice and water take the jet's
            wall heat flux from the impinging-jet correlations, as at the surface-flux level but with the room left
            to the SPH air, out of the nozzle's enthalpy flux, and the cone's air takes the rest (sim/emitters.py).
            At the env's spacings SPH air cannot carry the jet's heat to the ice itself: the 3 mm nozzle is
            narrower than a spacing and the thermal boundary layer (k / h ~ 0.4 mm) far thinner, so it gives the
            ice 0.17 (5 mm) to 0.51 (2.5 mm) of the correlations' heat (docs/validation.md, "The jet's heat").
        periodic: tank axes (x, y, z) that wrap around instead of having walls.
        max_neighbors: capacity of the per-particle neighbour list; overflow stops the step with an error.
        neighbor_skin: Verlet skin of the neighbour list as a fraction of h (0 = rebuild every substep). The
            list then holds pairs within h (1 + skin) and is rebuilt only once some particle has moved more
            than skin h / 2 since the last build (checked on the device every substep), which is exact: no
            pair within h is ever missing. Scenes that do not move never rebuild either way. None (default)
            = 0.1 on CUDA devices, 0 on the CPU (benchmarks/results/gpu_throughput.md): on a GPU the skin saves
            more search than it adds to the passes, on one CPU core it is slower (the passes loop over more
            list entries and the search is a smaller share there).
        neighbor_lanes: threads that share one particle's neighbour loop in the fluid passes (density, pressure
            and heat; forces), each summing every lanes-th neighbour, added up across the block at the end. Small
            scenes on a GPU are latency-bound (a few thousand particles cannot fill the card, and each thread
            walks its list alone), so splitting the loop gives them more threads; large scenes want 1. Same
            physics at any value (sums in another order: float rounding only). None (default) = LANES_CUDA on
            CUDA devices for scenes of at most LANES_CUDA_MAX particles, else 1; the CPU runs 1 unless
            warp.config.enable_cpu_blocks is set (tests use it to check the split sums).
        ice_friction: Coulomb friction coefficient of free ice (Sec 5.3) on the tank, solids, anchored ice and
            other bodies (wet ice is slippery: 0.02-0.1 measured; sim/rigid.py).
        ice_contact_damping: damping ratio zeta of the spring-dashpot between a free ice particle and what it
            touches (Sec 5.3's damping force; sim/rigid.py). A body resting on N_c contacts with mass M = k N_c m
            sees about zeta / sqrt(k) of it, so how much a dropped block bounces depends on its shape: a 4-layer
            cube dropped flat on the floor at 0.5 m/s rebounds with 0.99 / 0.69 / 0.27 / 0.03 of its impact speed
            at zeta = 0 / 0.25 / 1 / 4 (tests/test_rigid.py). [0, 10]; 0 = elastic contacts.
    """

    spacing: float = 0.005
    support_factor: float = 2.0
    heat_support_factor: float = 2.0
    cfl: float = 0.4
    thermal_factor: float = 1.0
    ice_thermal_factor: float = 1.0
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    ambient_temperature: float = 20.0
    fluid_dynamics: bool = True
    convection: bool = True
    air_model: str = "sph"
    melt_water: str = "particles"
    heat_form: str = "gradient"
    interface_pressure: bool = True
    convection_theta: float = 0.005
    buoyancy_sigma: float = 200.0
    buoyancy_t_max: float = 150.0
    wall_heat_transfer: float = 25.0
    artificial_viscosity: float = 0.05
    surface_tension: float = 0.05  # sigma = 4 rho0^2 gamma h^2 J ~ 0.015 N/m at spacing 0.005 (sim/fluid.py)
    jet_heat_scale: float = 1.0
    ambient_heat_transfer: float = 10.0
    jet_wall_heat: str = "sph"
    solver: str = "particles"
    periodic: tuple[bool, bool, bool] = (False, False, False)
    max_neighbors: int = 96
    neighbor_skin: float | None = None
    neighbor_lanes: int | None = None
    ice_friction: float = 0.1
    ice_contact_damping: float = 1.0
    emitter: EmitterConfig = field(default_factory=EmitterConfig)

    def __post_init__(self) -> None:
        check_range("spacing", self.spacing, *SPACING_RANGE)
        check_range("support_factor", self.support_factor, 1.5, 3.0)
        check_range("heat_support_factor", self.heat_support_factor, 1.2, self.support_factor)
        if not (0.0 < self.cfl <= CFL_MAX):
            raise ValueError(f"cfl must be in (0, {CFL_MAX}] for a stable explicit step, got {self.cfl!r}")
        check_range("thermal_factor", self.thermal_factor, 1.0, 1.0e4)
        check_range("ice_thermal_factor", self.ice_thermal_factor, 1.0, 1.0e4)
        if len(self.gravity) != 3 or not all(math.isfinite(g) for g in self.gravity):
            raise ValueError(f"gravity must be 3 finite numbers [m/s^2], got {self.gravity!r}")
        check_range("ambient_temperature", self.ambient_temperature, -100.0, self.buoyancy_t_max - 1.0)
        _check_choice("air_model", self.air_model, AIR_MODELS)
        _check_choice("melt_water", self.melt_water, MELT_WATER_MODES)
        _check_choice("heat_form", self.heat_form, HEAT_FORMS)
        _check_choice("jet_wall_heat", self.jet_wall_heat, JET_WALL_HEAT)
        _check_choice("solver", self.solver, SOLVERS)
        if self.solver == "column" and (self.fluid_dynamics or self.air_model != "surface_flux"
                                        or self.melt_water != "drained"):
            raise ValueError("solver='column' models heat only with the surface-flux model and drained melt water: "
                             "it needs fluid_dynamics=False, air_model='surface_flux', melt_water='drained'")
        check_range("convection_theta", self.convection_theta, 0.0, 0.1)
        check_range("buoyancy_sigma", self.buoyancy_sigma, 0.0, 1.0e5)
        check_range("wall_heat_transfer", self.wall_heat_transfer, 0.0, 1.0e5)
        check_range("artificial_viscosity", self.artificial_viscosity, 0.0, 1.0)
        check_range("surface_tension", self.surface_tension, 0.0, 100.0)
        check_range("jet_heat_scale", self.jet_heat_scale, 0.0, 100.0)
        check_range("ambient_heat_transfer", self.ambient_heat_transfer, 0.0, 1.0e5)
        if len(self.periodic) != 3:
            raise ValueError(f"periodic must be 3 booleans (x, y, z), got {self.periodic!r}")
        if not (8 <= int(self.max_neighbors) <= 512):
            raise ValueError(f"max_neighbors must be in [8, 512], got {self.max_neighbors!r}")
        check_range("ice_friction", self.ice_friction, 0.0, 2.0)
        check_range("ice_contact_damping", self.ice_contact_damping, 0.0, 10.0)
        if self.neighbor_skin is not None:
            check_range("neighbor_skin", self.neighbor_skin, 0.0, 0.5)
        if self.neighbor_lanes is not None and (type(self.neighbor_lanes) is not int
                                                or self.neighbor_lanes not in NEIGHBOR_LANES):
            raise ValueError(f"neighbor_lanes must be None (automatic) or one of {NEIGHBOR_LANES}, "
                             f"got {self.neighbor_lanes!r}")
        if not isinstance(self.emitter, EmitterConfig):
            raise ValueError("emitter must be an EmitterConfig")

    # Derived values ------------------------------------------------------------------------
    def skin_for(self, device: str) -> float:
        """The neighbour skin (fraction of h) a simulation on ``device`` uses (see ``neighbor_skin``)."""
        if not self.fluid_dynamics:
            return 0.0
        if self.neighbor_skin is None:
            return DEFAULT_CUDA_SKIN if str(device).startswith("cuda") else 0.0
        return float(self.neighbor_skin)

    def lanes_for(self, device: str, n_particles: int) -> int:
        """Threads per particle of the fluid passes of a scene of ``n_particles`` on ``device`` (see
        ``neighbor_lanes``)."""
        if self.neighbor_lanes is not None:
            return int(self.neighbor_lanes)
        if str(device).startswith("cuda") and n_particles <= LANES_CUDA_MAX:
            return LANES_CUDA
        return 1

    @property
    def support_radius(self) -> float:
        """h_F [m]: support of the fluid kernels (Eq 2-6) and of the neighbour search."""
        return self.support_factor * self.spacing

    @property
    def heat_support_radius(self) -> float:
        """h_H [m]: support of the heat kernel (Eq 1)."""
        return self.heat_support_factor * self.spacing

    # Presets -------------------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str, **overrides) -> SimConfig:
        """A named preset with explicit overrides.

        Raises:
            ValueError: on an unknown preset name or override key (both list the valid ones).
        """
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; valid: {sorted(PRESETS)}")
        base = dict(PRESETS[name])
        valid = {f.name for f in dataclasses.fields(cls)}
        bad = set(overrides) - valid
        if bad:
            raise ValueError(f"unknown SimConfig field(s) {sorted(bad)}; valid: {sorted(valid)}")
        base.update(overrides)
        return cls(**base)

    @property
    def correlated_jet_wall_heat(self) -> bool:
        """SPH air whose jets heat the ice through the correlations (``jet_wall_heat="correlation"``): the surface
        flux runs before the emitters and their air takes the rest of the nozzle's heat."""
        return self.air_model == "sph" and self.jet_wall_heat == "correlation"

    def replace(self, **changes) -> SimConfig:
        """A copy with fields changed (validated again)."""
        valid = {f.name for f in dataclasses.fields(self)}
        bad = set(changes) - valid
        if bad:
            raise ValueError(f"unknown SimConfig field(s) {sorted(bad)}; valid: {sorted(valid)}")
        return dataclasses.replace(self, **changes)


#: The speed/accuracy ladder, cheapest first. Each level models only what it needs.
PRESETS: dict[str, dict] = {
    # The block as a lattice of cells, implicit conduction, one update per env step (sim/column.py): the carving
    # task at a fraction of surface_flux's cost.
    "column": dict(fluid_dynamics=False, convection=False, air_model="surface_flux", melt_water="drained",
                   spacing=0.005, thermal_factor=20.0, solver="column"),
    # Heat only: no air or water particles; emitters heat exposed ice through a surface flux.
    "surface_flux": dict(fluid_dynamics=False, convection=False, air_model="surface_flux", melt_water="drained",
                         spacing=0.005, thermal_factor=20.0),
    # SPH air moved by the emitters, no natural convection; melt water drained. At every SPH level the jet's heat
    # reaches the ice through the correlations (jet_wall_heat), the rest of its heat through the air.
    "sph_air": dict(fluid_dynamics=True, convection=False, air_model="sph", melt_water="drained",
                    spacing=0.005, thermal_factor=20.0, jet_wall_heat="correlation"),
    # SPH air with natural convection (Eq 7-8); melt water drained.
    "sph_air_convection": dict(fluid_dynamics=True, convection=True, air_model="sph", melt_water="drained",
                               spacing=0.005, thermal_factor=20.0, jet_wall_heat="correlation"),
    # The paper's full model: SPH air + SPH melt water + convection (the jet's wall heat from the correlations).
    "paper": dict(fluid_dynamics=True, convection=True, air_model="sph", melt_water="particles",
                  spacing=0.005, thermal_factor=20.0, jet_wall_heat="correlation"),
    # The paper's model at half the spacing: the accuracy reference.
    "reference": dict(fluid_dynamics=True, convection=True, air_model="sph", melt_water="particles",
                      spacing=0.0025, thermal_factor=20.0, jet_wall_heat="correlation"),
}


def check_range(name: str, value, lo: float, hi: float) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is a finite number in [lo, hi]."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number in [{lo}, {hi}], got {value!r}")
    if not (lo <= value <= hi):
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")


def _check_choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")

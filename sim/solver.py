"""The substep of the paper's flowchart (Fig. 1) and its passes.

One substep: neighbour search (Sec 4) -> density and pressure (Eq 3, 6, 7) -> heat transfer (Eq 1, walls,
held solids) -> emitters (Sec 7: into SPH air, or a surface flux on exposed ice) -> phase change (Sec 5) ->
forces and leap-frog motion (Eq 2, 5, 8) -> free ice as rigid bodies (Sec 5.3). Each stage is a thin launcher,
skipped when the scene does not need it; none reads anything back to the host, so a run of substeps can be
captured as one CUDA graph. The State is updated in place (see :class:`~sim.types.State` for why no double
buffer is needed). Finalising a scene is ``sim/finalize.py``; stepping, graphs, reordering, snapshots and
read-backs are ``sim/simulation.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import warp as wp

from . import emitters as em
from . import fluid, heat, integrate, phase
from . import rigid as rigid_mod
from .neighbors import NeighborGrid
from .rigid import RigidBodies
from .stability import StepLimits
from .types import FLAG_NEIGHBOR_OVERFLOW, FLAG_NONFINITE, Control, Model, State


class Solver:
    """The ordered substep of one finalised scene, with the scratch arrays its passes share (allocated once)."""

    def __init__(self, model: Model, state: State, grid: NeighborGrid, rigid: RigidBodies | None,
                 limits: StepLimits, neighbor_lanes: int):
        cfg, dev, n = model.config, model.device, model.n_particles
        self.model, self.grid, self.rigid, self.limits = model, grid, rigid, limits
        self.config, self.device = cfg, dev
        #: threads per particle of the fluid passes
        self.lanes = neighbor_lanes
        self.tank_lo, self.tank_hi = wp.vec3(*model.tank_lo), wp.vec3(*model.tank_hi)
        self.gravity = wp.vec3(*cfg.gravity)
        nd = n if cfg.fluid_dynamics else 0
        #: accelerations of the forces pass [m/s^2] (fluid scenes only)
        self.accel = wp.zeros(nd, dtype=wp.vec3, device=dev)
        # Packed views of each particle as a neighbour, rewritten before each pass that reads them: the density
        # and heat pass's (fluid.pack_density_view: view_x, view_u) and the forces pass's
        # (fluid.pack_neighbor_view: view_x, view_u, view_m); phase change in between moves media.
        self.view_x = wp.zeros(nd, dtype=wp.vec4, device=dev)
        self.view_u = wp.zeros(nd, dtype=wp.vec4, device=dev)
        self.view_m = wp.zeros(nd, dtype=wp.vec4, device=dev)
        #: Eq 1's form as the kernels take it (sim.heat.HEAT_FORM_GRADIENT or HEAT_FORM_LAPLACIAN)
        self.heat_form = heat.HEAT_FORM_GRADIENT if cfg.heat_form == "gradient" else heat.HEAT_FORM_LAPLACIAN
        #: cell masses and density ratio of static melt water's conduction, and whether melt water stays
        #: (sim.heat.thermal_phase_constants; all 0 in fluid scenes)
        self.phase_constants = wp.vec4(*heat.thermal_phase_constants(cfg, model.materials))
        #: SPH air whose jets heat the ice through the correlations (SimConfig.jet_wall_heat): the surface-flux
        #: pass runs before the emitters' and their air takes the rest of the nozzle's heat
        self.split_jet = cfg.correlated_jet_wall_heat
        correlated = cfg.air_model == "surface_flux" or self.split_jet
        #: surface-flux calibration of the exposed area (sim.emitters.surface_area_calibration)
        self.kappa = em.surface_area_calibration(cfg.spacing, cfg.support_radius) if correlated else 1.0
        #: heat-only surface-flux scenes run heat and surface flux in one kernel (emitters.surface_flux_heat)
        self.fused_surface_flux = cfg.air_model == "surface_flux" and not cfg.fluid_dynamics
        #: the jet's constants (jet_a, jet_b, jet_c, depletion table) of emitters.jet_heat_flux (surface flux only)
        self.jet = em.jet_kernel_constants(cfg, dev) if correlated else None
        #: SPH air: each emitter's air heat capacity in its cone this substep [J/K], and the nozzle's m_dot c_p [W/K]
        self.cone_capacity = wp.zeros(max(1, model.n_emitters * model.n_worlds), dtype=float, device=dev)
        self.nozzle_flow = em.nozzle_flow(cfg)
        #: each emitter's jet heat into the ice this substep [W] (split_jet only)
        self.wall_heat = wp.zeros(max(1, model.n_emitters * model.n_worlds), dtype=float, device=dev)
        # Nothing in a heat-only scene moves and its list is never rebuilt, so the geometry of each listed pair
        # (Eq 1's factors, the kernel gradient of the colour field) is computed once here and read by every
        # substep's pass: the same values from the same functions, so results are bit for bit those computed per
        # substep, in about half the pass time on a CPU (benchmarks/results/static_geometry.md). Costs 20 bytes
        # per listed pair (columns: the longest list).
        self.static_geometry = self.fused_surface_flux and n > 0
        cols = max(1, int(grid.count.numpy().max())) if self.static_geometry else 1
        rows = n if self.static_geometry else 1
        self.pair_heat = wp.zeros((cols, rows), dtype=wp.vec2, device=dev)
        self.pair_grad = wp.zeros((cols, rows), dtype=wp.vec3, device=dev)
        if self.static_geometry:
            wp.launch(em.pair_geometry, n,
                      inputs=[self.heat_form, cfg.heat_support_radius, cfg.support_radius, grid.length,
                              grid.periodic, grid.count, grid.index, state.particle_x],
                      outputs=[self.pair_heat, self.pair_grad], device=dev)
        #: the stages the last substep launched (a scene launches only what it needs; tests check it)
        self.last_stages: tuple[str, ...] = ()

    def step(self, state: State, control: Control, dt: float, reorder: Callable[[], None] | None = None) -> None:
        """One substep of ``dt`` seconds, in place. ``reorder``, if given, permutes every per-particle array into
        (world, cell) order after the neighbour sort and before the list is built (fluid scenes)."""
        cfg, m = self.config, self.model
        stages = []
        # 1. Neighbour search (Sec 4). Heat-only scenes do not move: the list built with the scene stays valid,
        # and the gather kernels skip neighbours that have drained since.
        if cfg.fluid_dynamics:
            stages.append("neighbors")
            if reorder is not None:
                stages.append("sort_by_cell")
                self.grid.sort(m.particle_world, state.particle_x, state.particle_active)
                reorder()
            self.grid.update(m.particle_world, state.particle_x, state.particle_active, state.error_flags,
                             FLAG_NEIGHBOR_OVERFLOW)
        # 2-3. Density and pressure (Eq 3, 6, 7), only when something moves, and heat transfer between all media
        # (Eq 1), tank walls, held solids. Fluid scenes run both in one neighbour pass (they read the same inputs
        # and neither reads what the other writes: exact); heat-only scenes run the heat pass alone.
        if cfg.fluid_dynamics:
            stages += ["density_pressure", "conduct_heat"]
            self.density_heat_pass(state, dt, self.lanes)
        elif self.fused_surface_flux:  # heat and the surface flux in one neighbour loop (exact, see the kernel)
            stages += ["conduct_heat", "surface_flux_heat"]
            self.surface_flux_pass(state, control, dt, conduct=True)
        else:
            stages.append("conduct_heat")
            self.conduct_heat(state, dt)
        # 4. Emitters (Sec 7): into SPH air, or as a surface flux on exposed ice.
        if cfg.air_model == "sph" and m.n_emitters and m.has_air:
            if self.split_jet:  # the jet's wall heat first: the air takes the rest
                stages.append("surface_flux_heat")
                self.wall_heat.zero_()
                self.surface_flux_pass(state, control, dt, conduct=False)
            stages.append("emit_into_air")
            self.emit_into_air(state, control, dt)
        elif cfg.air_model == "surface_flux" and not self.fused_surface_flux:
            stages.append("surface_flux_heat")
            self.surface_flux_pass(state, control, dt, conduct=False)
        # 5. Phase change (Sec 5): temperature and liquid fraction from enthalpy, melting, draining.
        stages.append("update_phase")
        self.update_phase(state)
        # 6. Forces and leap-frog motion of water and air (Eq 2, 5, 8).
        if cfg.fluid_dynamics and (m.has_air or m.has_water):
            stages += ["accelerations", "integrate"]
            self.forces_pass(state, self.lanes)
            self.integrate(state, dt)
        # 7. Free ice as rigid bodies (Sec 5.3): forces on its particles, summed per body, rigid motion.
        if self.rigid is not None:
            stages.append("rigid_bodies")
            self.rigid_substep(state, dt)
        self.last_stages = tuple(stages)

    # Passes ------------------------------------------------------------------------------------------
    def conduct_heat(self, state: State, dt: float) -> None:
        """Eq 1 between all media, tank-wall cooling and held solids (sim/heat.py), heat-only scenes."""
        cfg, m, s, g = self.config, self.model, state, self.grid
        wp.launch(heat.conduct_heat, m.n_particles,
                  inputs=[m.particle_mass, self.phase_constants, m.mat_conductivity, m.particle_body, m.particle_world,
                          m.particle_fixed, m.particle_fixed_enthalpy, self.heat_form, cfg.heat_support_radius,
                          cfg.support_radius, cfg.wall_heat_transfer, cfg.ambient_temperature, self.tank_lo,
                          self.tank_hi, g.length, g.periodic, dt, g.count, g.index, s.particle_x,
                          s.particle_temperature, s.particle_volume, s.particle_medium, s.particle_active],
                  outputs=[s.particle_enthalpy, s.particle_heat_log, s.error_flags], device=self.device)

    def emit_into_air(self, state: State, control: Control, dt: float) -> None:
        """Sec 7: relax the air inside each emitter's cone toward the outlet's velocity and temperature, at the rate
        at which the nozzle's mass flow renews the cone's air (sim/emitters.py)."""
        cfg, m, s, e = self.config, self.model, state, self.config.emitter
        cone = [m.n_emitters, e.reach, e.nozzle_radius, math.tan(math.radians(e.cone_angle)), cfg.spacing]
        self.cone_capacity.zero_()
        wp.launch(em.emitter_cone_capacity, m.n_particles,
                  inputs=[*cone, m.particle_world, m.particle_heat_capacity_lo, control.emitter_position,
                          control.emitter_direction, s.particle_x, s.particle_medium, s.particle_active],
                  outputs=[self.cone_capacity], device=self.device)
        wp.launch(em.emit_into_air, m.n_particles,
                  inputs=[*cone, e.outlet_speed, e.max_temperature_rise, cfg.ambient_temperature, self.nozzle_flow,
                          dt, 1.0 - math.exp(-dt / e.relaxation_time), self.cone_capacity, self.wall_heat,
                          int(self.split_jet), m.particle_world,
                          m.particle_heat_capacity_lo, m.particle_heat_capacity_hi, m.particle_latent,
                          control.emitter_position, control.emitter_direction, control.emitter_power, s.particle_x,
                          s.particle_medium, s.particle_active],
                  outputs=[s.particle_enthalpy, s.particle_v, s.particle_heat_log], device=self.device)

    def surface_flux_pass(self, state: State, control: Control, dt: float, conduct: bool) -> None:
        """The surface-flux model (sim/emitters.py surface_flux_heat), with the heat pass in the same neighbour
        loop when ``conduct`` (heat-only scenes)."""
        cfg, m, s, g, e = self.config, self.model, state, self.grid, self.config.emitter
        wp.launch(em.surface_flux_heat, m.n_particles,
                  inputs=[m.particle_mass, self.phase_constants, m.mat_conductivity, m.particle_body, m.particle_world,
                          m.particle_fixed, m.particle_fixed_enthalpy, int(conduct), self.heat_form,
                          cfg.heat_support_radius, cfg.support_radius, cfg.wall_heat_transfer, self.tank_lo,
                          self.tank_hi, m.n_emitters, e.reach, *self.jet, e.max_temperature_rise,
                          cfg.ambient_temperature, 0.0 if self.split_jet else cfg.ambient_heat_transfer, self.kappa,
                          cfg.support_radius, dt, g.length, g.periodic, g.count, g.index, int(self.static_geometry),
                          self.pair_heat, self.pair_grad, int(self.split_jet), control.emitter_position,
                          control.emitter_direction, control.emitter_power, s.particle_x, s.particle_temperature,
                          s.particle_medium, s.particle_active, s.particle_volume, s.particle_ice_fraction],
                  outputs=[s.particle_enthalpy, s.particle_heat_log, s.error_flags, self.wall_heat],
                  device=self.device)

    def density_heat_pass(self, state: State, dt: float, lanes: int) -> None:
        """Density, pressure and heat transfer of a fluid scene in one neighbour pass (sim/fluid.py), after packing
        what it reads of neighbours (pack_density_view), with ``lanes`` threads per particle (one block per particle
        when the loop is split: its sums are block reductions)."""
        cfg, m, s, g = self.config, self.model, state, self.grid
        n, h = m.n_particles, cfg.support_radius
        block = lanes if lanes > 1 else 256
        wp.launch(fluid.pack_density_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_body, m.mat_conductivity,
                          s.particle_x, s.particle_temperature, s.particle_volume, s.particle_medium,
                          s.particle_active],
                  outputs=[self.view_x, self.view_u], device=self.device)
        wp.launch(fluid.density_pressure_heat, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_stiffness, m.mat_conductivity,
                          m.particle_body, m.particle_world, m.particle_fixed, m.particle_fixed_enthalpy,
                          m.particle_boundary_volume, int(cfg.convection), cfg.convection_theta,
                          int(cfg.interface_pressure), h, self.heat_form, cfg.heat_support_radius,
                          cfg.wall_heat_transfer, cfg.ambient_temperature, self.tank_lo, self.tank_hi,
                          g.length, g.periodic, dt, g.count, g.index, lanes, s.particle_x,
                          s.particle_temperature, s.particle_volume, s.particle_medium, s.particle_active,
                          self.view_x, self.view_u],
                  outputs=[s.particle_density, s.particle_pressure, s.particle_interface, s.particle_enthalpy,
                           s.particle_heat_log, s.error_flags], device=self.device)

    def update_phase(self, state: State) -> None:
        """Sec 5: temperature and liquid fraction from enthalpy; melting (and draining) ice (sim/phase.py)."""
        m, s = self.model, state
        wp.launch(phase.update_phase, m.n_particles,
                  inputs=[m.particle_heat_capacity_lo, m.particle_heat_capacity_hi, m.particle_latent,
                          m.particle_mass, m.mat_rest_density, int(self.config.melt_water == "drained"),
                          int(self.config.fluid_dynamics),
                          s.particle_enthalpy, s.particle_ice_fraction, s.particle_drained_enthalpy],
                  outputs=[s.particle_medium, s.particle_active, s.particle_volume, s.particle_temperature,
                           s.particle_liquid_fraction], device=self.device)

    def forces_pass(self, state: State, lanes: int) -> None:
        """Accelerations of water and air (sim/fluid.py compute_accelerations) into ``accel``, ``lanes`` threads
        per particle like :meth:`density_heat_pass`, after packing what it reads of neighbours (pack_neighbor_view)."""
        cfg, m, s, g = self.config, self.model, state, self.grid
        n, h = m.n_particles, cfg.support_radius
        block = lanes if lanes > 1 else 256
        wp.launch(fluid.pack_neighbor_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_wall_velocity, m.mat_viscosity,
                          m.mat_stiffness, s.particle_x, s.particle_v, s.particle_medium, s.particle_active,
                          s.particle_density, s.particle_pressure],
                  outputs=[self.view_x, self.view_u, self.view_m], device=self.device)
        wp.launch(fluid.compute_accelerations, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                          self.gravity, int(cfg.convection), cfg.convection_theta,
                          cfg.buoyancy_sigma, cfg.buoyancy_t_max, cfg.ambient_temperature,
                          cfg.artificial_viscosity, cfg.surface_tension, h, g.length, g.periodic,
                          g.count, g.index, s.particle_x, s.particle_v, s.particle_temperature,
                          s.particle_medium, s.particle_active, s.particle_density, s.particle_pressure,
                          self.view_x, self.view_u, self.view_m, lanes],
                  outputs=[self.accel], device=self.device)

    def integrate(self, state: State, dt: float) -> None:
        """Leap-frog motion of water and air with the tank's walls and the runaway-speed flag (sim/integrate.py)."""
        cfg, m, s = self.config, self.model, state
        wp.launch(integrate.integrate_leapfrog, m.n_particles,
                  inputs=[self.tank_lo, self.tank_hi, self.grid.periodic, 0.25 * cfg.spacing,
                          self.limits.max_speed, dt, m.particle_world, self.accel, s.particle_medium,
                          s.particle_active],
                  outputs=[s.particle_x, s.particle_v, s.error_flags], device=self.device)

    def rigid_substep(self, state: State, dt: float) -> None:
        """Sec 5.3: forces on free ice particles, summed per body, rigid motion, particles placed (sim/rigid.py)."""
        cfg, m, s, g, rb, dev = self.config, self.model, state, self.grid, self.rigid, self.device
        n = m.n_particles
        wp.launch(rigid_mod.rigid_particle_forces, n,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                          m.particle_wall_velocity, self.gravity, cfg.artificial_viscosity, cfg.surface_tension,
                          cfg.support_radius, cfg.spacing, rb.omega,
                          cfg.ice_contact_damping, cfg.ice_friction, g.length, g.periodic,
                          self.tank_lo, self.tank_hi, g.count, g.index, rb.rigid, m.particle_body, s.particle_x,
                          s.particle_v, s.particle_medium, s.particle_active, s.particle_density,
                          s.particle_pressure],
                  outputs=[self.accel], device=dev)
        wp.launch(rigid_mod.accumulate_bodies, n,
                  inputs=[m.particle_mass, rb.rigid, rb.r_body, rb.body_p, s.particle_x, s.particle_medium,
                          s.particle_active, self.accel],
                  outputs=[rb.body_count, rb.body_mass, rb.body_m1, rb.body_m2, rb.body_force, rb.body_torque],
                  device=dev)
        wp.launch(rigid_mod.integrate_bodies, rb.n_worlds * rb.capacity,
                  inputs=[dt, cfg.spacing**2 / 6.0],
                  outputs=[rb.body_count, rb.body_mass, rb.body_m1, rb.body_m2, rb.body_force, rb.body_torque,
                           rb.body_p, rb.body_q, rb.body_v, rb.body_l, rb.body_w, rb.body_c, rb.body_count_prev,
                           rb.body_alive], device=dev)
        wp.launch(rigid_mod.place_rigid_particles, n,
                  inputs=[m.particle_world, rb.r_body, rb.body_p, rb.body_q, rb.body_v, rb.body_w, rb.body_c,
                          s.particle_medium, s.particle_active, FLAG_NONFINITE],
                  outputs=[rb.rigid, s.particle_x, s.particle_v, s.error_flags, rb.n_left], device=dev)

"""The ordered substep (Fig 1) and the user-facing :class:`Simulation`.

One substep, as in the paper's flowchart: neighbour search -> density and pressure -> heat transfer
(Eq 1, walls, emitters or surface flux) -> phase change -> forces and leap-frog motion. Each stage is
a thin launcher that is skipped when the scene does not need it. The loop over substeps makes no
host round trip; error flags set on the device are read once per :meth:`Simulation.step`.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import emitters as em
from . import fluid, heat, integrate, metrics, phase
from .builder import SceneBuilder
from .materials import Material
from .metrics import DepthBlock
from .neighbors import NeighborGrid
from .stability import MAX_MACH, UnstableSimulationError, step_limits
from .types import FLAG_NEIGHBOR_OVERFLOW, FLAG_NONFINITE, FLAG_RUNAWAY, N_FLAGS, N_LEDGER, Control, Model, State


class Simulation:
    """A built scene on one Warp device. Create it with :meth:`SceneBuilder.build`."""

    def __init__(self, builder: SceneBuilder, device: str | None = None):
        wp.init()
        cfg = builder.config
        self.config = cfg
        self.device = str(wp.get_device(device))
        mats = builder.materials
        host = builder.particles()
        n = len(host["x"])
        medium = host["medium"].astype(np.int32)
        temp = host["temperature"].astype(np.float64)
        dx, F = cfg.spacing, cfg.thermal_factor
        present = sorted({Material(m) for m in np.unique(medium)} | (
            {Material.WATER} if cfg.melt_water == "particles" and (medium == Material.ICE).any() else set()))
        self._validate_temperatures(builder, temp, medium, present)

        # Per-particle constants -------------------------------------------------------------
        vol0 = dx**3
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
                # One substance: ice below the band, water above, latent heat in between.
                c_lo[sel] = mass[sel] * ice.heat_capacity / F
                c_hi[sel] = mass[sel] * water.heat_capacity / F
                lat[sel] = mass[sel] * ice.latent_heat / F
            else:
                c_lo[sel] = c_hi[sel] = p.thermal_density * vol0 * p.heat_capacity / F
        liquid0 = (medium == Material.WATER).astype(np.int32)
        enth = np.where(temp < 0, temp * c_lo, np.where(temp > 0, lat + temp * c_hi, lat * liquid0))
        fixed = host["fixed"].astype(np.int32)
        volume = np.full(n, vol0)

        # Stability ----------------------------------------------------------------------------
        moving = [m for m in present if m in (Material.WATER, Material.AIR)] if cfg.fluid_dynamics else []
        g = float(np.linalg.norm(cfg.gravity))
        height = builder.tank_hi[2] - builder.tank_lo[2]
        speed = {Material.WATER: math.sqrt(2 * g * height), Material.AIR: 0.5}
        if builder.emitters and cfg.air_model == "sph":
            speed[Material.AIR] = max(speed[Material.AIR], cfg.emitter.outlet_speed)
        init_speed = float(np.linalg.norm(host["velocity"][np.isin(medium, [1, 0])], axis=1).max(initial=0.0))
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
            t_hi = self._max_temperature(builder, temp)
            accel_bound += cfg.buoyancy_sigma * abs(1.0 / (cfg.buoyancy_t_max - t_hi)
                                                    - 1.0 / (cfg.buoyancy_t_max - cfg.ambient_temperature))
        # Water can freeze into ice (and ice melt into water), so both bound the diffusion step if either exists.
        thermal_media = sorted(set(present) | ({Material.ICE, Material.WATER}
                                               if {Material.ICE, Material.WATER} & set(present) else set()))
        self.limits = step_limits(cfg, mats, thermal_media, moving, speed_bound, accel_bound)

        # Device arrays ------------------------------------------------------------------------
        dev = self.device
        f32 = lambda a: wp.array(np.asarray(a, dtype=np.float32), dtype=wp.float32, device=dev)  # noqa: E731
        i32 = lambda a: wp.array(np.asarray(a, dtype=np.int32), dtype=wp.int32, device=dev)  # noqa: E731
        v3 = lambda a: wp.array(np.asarray(a, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev)  # noqa: E731
        tab = lambda attr: f32([getattr(mats[m], attr) for m in Material])  # noqa: E731
        model = Model(config=cfg, materials=mats, device=dev, n_particles=n, n_worlds=1)
        model.particle_mass = f32(mass)
        model.particle_heat_capacity_lo = f32(c_lo)
        model.particle_heat_capacity_hi = f32(c_hi)
        model.particle_latent = f32(lat)
        model.particle_fixed = i32(fixed)
        model.particle_fixed_enthalpy = f32(enth)
        is_solid = medium == Material.SOLID
        model.particle_wall_velocity = v3(np.where(is_solid[:, None], host["velocity"], 0.0))
        model.particle_body = i32(host["body"])
        model.particle_world = i32(np.zeros(n))
        model.mat_rest_density = tab("rest_density")
        model.mat_viscosity = tab("viscosity")
        model.mat_stiffness = tab("stiffness")
        model.mat_conductivity = tab("conductivity")
        model.tank_lo, model.tank_hi = builder.tank_lo, builder.tank_hi
        model.has_air = Material.AIR in present
        model.has_water = Material.WATER in present
        model.has_ice = Material.ICE in present
        model.has_solid = Material.SOLID in present
        self.model = model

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
        state.particle_volume = f32(volume)
        state.particle_interface = i32(np.zeros(nd))
        state.error_flags = wp.zeros(N_FLAGS, dtype=wp.int32, device=dev)
        state.ledger = wp.zeros((1, N_LEDGER), dtype=wp.float64, device=dev)
        self.state = state
        self._accel = wp.zeros(nd, dtype=wp.vec3, device=dev)

        # Emitters (Control) ---------------------------------------------------------------------
        ne = len(builder.emitters)
        model.n_emitters = ne
        self._emit_pos = np.array([e.position for e in builder.emitters], dtype=np.float32).reshape(-1, 3)
        self._emit_dir = np.array([e.direction for e in builder.emitters], dtype=np.float32).reshape(-1, 3)
        self._emit_pow = np.array([e.power for e in builder.emitters], dtype=np.float32)
        for i in range(ne):
            self._check_emitter_position(i, self._emit_pos[i])
        model.emitter_world = i32(np.zeros(max(ne, 1)))
        self.control = Control(emitter_position=wp.zeros(max(ne, 1), dtype=wp.vec3, device=dev),
                               emitter_direction=wp.zeros(max(ne, 1), dtype=wp.vec3, device=dev),
                               emitter_power=wp.zeros(max(ne, 1), dtype=wp.float32, device=dev))
        self._control_dirty = True

        # Neighbour grid over the tank plus its walls ---------------------------------------------
        h = cfg.support_radius
        origin, cell, dims, length = [], [], [], []
        for k in range(3):
            lo, hi = builder.tank_lo[k], builder.tank_hi[k]
            span = hi - lo
            length.append(span)
            if cfg.periodic[k]:
                nc = int(math.floor(span / h + 1e-9))
                if nc < 3:
                    raise ValueError(f"periodic axis {'xyz'[k]} must span at least 3 support radii ({3 * h} m)")
                origin.append(lo)
                cell.append(span / nc)
                dims.append(nc)
            else:
                pad = 3.0 * dx
                nc = max(1, int(math.ceil((span + 2 * pad) / h)))
                origin.append(lo - pad)
                cell.append((span + 2 * pad) / nc)
                dims.append(nc)
        model.grid_origin, model.grid_cell, model.grid_dims = tuple(origin), tuple(cell), tuple(dims)
        self._length = wp.vec3(*length)
        self._periodic = wp.vec3(*[1.0 if p else 0.0 for p in cfg.periodic])
        self.grid = NeighborGrid(n, 1, origin, cell, dims, length, cfg.periodic, h, cfg.max_neighbors, dev)
        self._tank_lo, self._tank_hi = wp.vec3(*builder.tank_lo), wp.vec3(*builder.tank_hi)
        self._gravity = wp.vec3(*cfg.gravity)

        self.grid.build(model.particle_world, state.particle_x, state.particle_active, state.error_flags,
                        FLAG_NEIGHBOR_OVERFLOW)
        # Akinci boundary volumes of the static solids, for the fluid kernels only: heat uses the lattice volume.
        model.particle_boundary_volume = f32(np.zeros(nd))
        if model.has_solid and cfg.fluid_dynamics:
            wp.launch(fluid.compute_boundary_volume, n,
                      inputs=[self.grid.count, self.grid.index, self._length, self._periodic, h, dx**3,
                              state.particle_x, state.particle_medium],
                      outputs=[model.particle_boundary_volume], device=dev)
        self._update_phase()
        self._kappa = em.surface_area_calibration(dx, h) if cfg.air_model == "surface_flux" else 1.0

        # Carved-depth maps -----------------------------------------------------------------------
        self.depth_blocks: list[DepthBlock] = []
        for box in builder.boxes:
            if box.medium != Material.ICE:
                continue
            res = box.depth_map or (max(1, round((box.hi[0] - box.lo[0]) / dx)),
                                    max(1, round((box.hi[1] - box.lo[1]) / dx)))
            blk = DepthBlock(body=box.body, world=0, lo=box.lo[:2], hi=box.hi[:2], z_bottom=box.lo[2], resolution=res)
            blk.top = wp.zeros((res[1], res[0]), dtype=wp.float32, device=dev)
            blk.initial_top = self._measure_top(blk)
            self.depth_blocks.append(blk)

        self._initial_sums = self._ledger_sums()
        # Host copies of the initial state, so that reset() restores it without rebuilding the solver.
        self._initial_state = {name: getattr(state, name).numpy().copy() for name in (
            "particle_x", "particle_v", "particle_enthalpy", "particle_temperature", "particle_liquid_fraction",
            "particle_medium", "particle_active", "particle_volume", "particle_ice_fraction",
            "particle_drained_enthalpy")}
        self._initial_control = (self._emit_pos.copy(), self._emit_dir.copy(), self._emit_pow.copy())
        self.time = 0.0
        self.n_substeps = 0
        self._last_emitter_heat = 0.0
        self.emitter_power_w = 0.0
        self._check_flags()

    def reset(self) -> None:
        """Restore the state and emitters as built (no reallocation, no recompilation)."""
        for name, arr in self._initial_state.items():
            getattr(self.state, name).assign(arr)
        self.state.error_flags.zero_()
        self.state.ledger.zero_()
        self._emit_pos[:], self._emit_dir[:], self._emit_pow[:] = (a.copy() for a in self._initial_control)
        self._control_dirty = True
        if self.config.fluid_dynamics:
            self.grid.build(self.model.particle_world, self.state.particle_x, self.state.particle_active,
                            self.state.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        self.time = 0.0
        self.n_substeps = 0
        self._last_emitter_heat = 0.0
        self.emitter_power_w = 0.0

    # Validation helpers -------------------------------------------------------------------------
    def _max_temperature(self, builder: SceneBuilder, temp: np.ndarray) -> float:
        t = float(temp.max(initial=builder.config.ambient_temperature))
        if builder.emitters:
            t = max(t, builder.config.ambient_temperature + builder.config.emitter.max_temperature_rise)
        return t

    def _validate_temperatures(self, builder: SceneBuilder, temp, medium, present) -> None:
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

    def _check_emitter_position(self, i: int, p) -> None:
        lo, hi = self.model.tank_lo, self.model.tank_hi
        if not all(math.isfinite(float(c)) for c in p) or any(not (lo[k] <= p[k] <= hi[k]) for k in range(3)):
            raise ValueError(f"emitter {i} position {tuple(float(c) for c in p)} must be finite and inside the tank "
                             f"{lo}..{hi}")

    # Control ----------------------------------------------------------------------------------------
    @property
    def n_emitters(self) -> int:
        return self.model.n_emitters

    def set_emitter(self, index: int, position=None, direction=None, power: float | None = None) -> None:
        """Change an emitter's pose or power between steps (uploaded once at the next step)."""
        if not (0 <= index < self.n_emitters):
            raise ValueError(f"emitter index must be in [0, {self.n_emitters}), got {index!r}")
        if position is not None:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            self._check_emitter_position(index, p)
            self._emit_pos[index] = p
        if direction is not None:
            d = np.asarray(direction, dtype=np.float64).reshape(3)
            nd = float(np.linalg.norm(d))
            if not math.isfinite(nd) or nd < 1e-9:
                raise ValueError(f"emitter direction must be a finite non-zero vector, got {direction!r}")
            self._emit_dir[index] = d / nd
        if power is not None:
            if not (isinstance(power, (int, float, np.floating)) and 0.0 <= float(power) <= 1.0):
                raise ValueError(f"emitter power must be in [0, 1], got {power!r}")
            self._emit_pow[index] = float(power)
        self._control_dirty = True

    def emitter_state(self) -> dict[str, np.ndarray]:
        """Host copies of emitter positions [m], directions and power levels."""
        return dict(position=self._emit_pos.copy(), direction=self._emit_dir.copy(), power=self._emit_pow.copy())

    # Stepping ---------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Largest stable substep [s] (from the stability limits times cfl)."""
        return self.limits.dt

    def step(self, duration: float) -> int:
        """Advance by ``duration`` seconds in equal substeps no longer than :attr:`dt`. Returns the substep count.

        Raises:
            UnstableSimulationError: if non-finite values or runaway speeds appeared, or neighbours overflowed.
        """
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        n_sub = max(1, int(math.ceil(duration / self.limits.dt - 1e-9)))
        dt = duration / n_sub
        if self._control_dirty and self.n_emitters:
            self.control.emitter_position.assign(self._emit_pos)
            self.control.emitter_direction.assign(self._emit_dir)
            self.control.emitter_power.assign(self._emit_pow)
            self._control_dirty = False
        for _ in range(n_sub):
            self._substep(dt)
        wp.launch(integrate.check_finite, self.model.n_particles,
                  inputs=[self.state.particle_x, self.state.particle_v, self.state.particle_enthalpy],
                  outputs=[self.state.error_flags], device=self.device)
        self.time += duration
        self.n_substeps += n_sub
        self._check_flags()
        heat_now = float(self.state.ledger.numpy()[0, 0])
        self.emitter_power_w = (heat_now - self._last_emitter_heat) / duration
        self._last_emitter_heat = heat_now
        return n_sub

    def _check_flags(self) -> None:
        flags = self.state.error_flags.numpy()
        if flags.any():
            what = []
            if flags[FLAG_NONFINITE]:
                what.append("non-finite position, velocity or enthalpy")
            if flags[FLAG_RUNAWAY]:
                what.append(f"a particle faster than the speed of sound ({self.limits.max_speed:.3g} m/s)")
            if flags[FLAG_NEIGHBOR_OVERFLOW]:
                what.append(f"more than max_neighbors={self.config.max_neighbors} neighbours")
            raise UnstableSimulationError(f"simulation became unstable by t={self.time:.4g} s: " + "; ".join(what))

    def _substep(self, dt: float) -> None:
        cfg, m, s, g, dev = self.config, self.model, self.state, self.grid, self.device
        n = m.n_particles
        h = cfg.support_radius
        stages = []
        # 1. Neighbour search (Sec 4). Heat-only scenes do not move: the list built with the scene stays valid,
        # and the gather kernels skip neighbours that have drained since.
        if cfg.fluid_dynamics:
            stages.append("neighbors")
            g.build(m.particle_world, s.particle_x, s.particle_active, s.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        # 2. Density and pressure (Eq 3, 6, 7): only when something moves.
        if cfg.fluid_dynamics:
            stages.append("density_pressure")
            wp.launch(fluid.compute_density_pressure, n,
                      inputs=[m.particle_mass, m.mat_rest_density, m.mat_stiffness, int(cfg.convection),
                              cfg.convection_theta, int(cfg.interface_pressure), h, self._length, self._periodic,
                              g.count, g.index, s.particle_x, s.particle_temperature, s.particle_medium,
                              s.particle_active, m.particle_boundary_volume],
                      outputs=[s.particle_density, s.particle_pressure, s.particle_interface], device=dev)
        # 3. Heat transfer between all media (Eq 1), tank walls, held solids.
        stages.append("conduct_heat")
        wp.launch(heat.conduct_heat, n,
                  inputs=[m.mat_conductivity, m.particle_body, m.particle_world, m.particle_fixed,
                          m.particle_fixed_enthalpy, 0 if cfg.heat_form == "gradient" else 1,
                          cfg.heat_support_radius, h, cfg.wall_heat_transfer, cfg.ambient_temperature,
                          self._tank_lo, self._tank_hi, self._length, self._periodic, dt, g.count, g.index,
                          s.particle_x, s.particle_temperature, s.particle_volume, s.particle_medium,
                          s.particle_active],
                  outputs=[s.particle_enthalpy, s.ledger, s.error_flags], device=dev)
        # 4. Emitters (Sec 7): into SPH air, or as a surface flux on exposed ice.
        e = cfg.emitter
        tan_a = math.tan(math.radians(e.cone_angle))
        if cfg.air_model == "sph" and m.n_emitters and m.has_air:
            stages.append("emit_into_air")
            wp.launch(em.emit_into_air, n,
                      inputs=[m.emitter_world, m.n_emitters, e.reach, e.nozzle_radius, tan_a, e.outlet_speed,
                              e.max_temperature_rise, cfg.ambient_temperature, 1.0 - math.exp(-dt / e.relaxation_time),
                              m.particle_world, m.particle_heat_capacity_lo, m.particle_heat_capacity_hi,
                              m.particle_latent, self.control.emitter_position, self.control.emitter_direction,
                              self.control.emitter_power, s.particle_x, s.particle_medium, s.particle_active],
                      outputs=[s.particle_enthalpy, s.particle_v, s.ledger], device=dev)
        elif cfg.air_model == "surface_flux":
            stages.append("surface_flux_heat")
            wp.launch(em.surface_flux_heat, n,
                      inputs=[m.emitter_world, m.n_emitters, e.reach, e.nozzle_radius, tan_a, e.max_temperature_rise,
                              cfg.ambient_temperature, cfg.jet_heat_transfer, cfg.ambient_heat_transfer, self._kappa,
                              h, dt, m.particle_world, self._length, self._periodic, g.count, g.index,
                              self.control.emitter_position, self.control.emitter_direction,
                              self.control.emitter_power, s.particle_x, s.particle_temperature, s.particle_medium,
                              s.particle_active, s.particle_volume, s.particle_ice_fraction],
                      outputs=[s.particle_enthalpy, s.ledger], device=dev)
        # 5. Phase change (Sec 5): temperature and liquid fraction from enthalpy, melting, draining.
        self._update_phase()
        stages.append("update_phase")
        # 6. Forces and leap-frog motion of water and air (Eq 2, 5, 8).
        if cfg.fluid_dynamics and (m.has_air or m.has_water):
            stages += ["accelerations", "integrate"]
            wp.launch(fluid.compute_accelerations, n,
                      inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                              m.particle_wall_velocity, self._gravity, int(cfg.convection), cfg.convection_theta,
                              cfg.buoyancy_sigma, cfg.buoyancy_t_max, cfg.ambient_temperature,
                              cfg.artificial_viscosity, cfg.surface_tension, h, self._length, self._periodic,
                              g.count, g.index, s.particle_x, s.particle_v, s.particle_temperature,
                              s.particle_medium, s.particle_active, s.particle_density, s.particle_pressure,
                              m.particle_boundary_volume],
                      outputs=[self._accel], device=dev)
            wp.launch(integrate.integrate_leapfrog, n,
                      inputs=[self._tank_lo, self._tank_hi, self._periodic, 0.25 * cfg.spacing,
                              self.limits.max_speed, dt, self._accel, s.particle_medium, s.particle_active],
                      outputs=[s.particle_x, s.particle_v, s.error_flags], device=dev)
        #: the stages the last substep launched (a scene launches only what it needs; tests check it)
        self.last_stages = tuple(stages)

    def _update_phase(self) -> None:
        m, s = self.model, self.state
        wp.launch(phase.update_phase, m.n_particles,
                  inputs=[m.particle_heat_capacity_lo, m.particle_heat_capacity_hi, m.particle_latent,
                          m.particle_mass, m.mat_rest_density, int(self.config.melt_water == "drained"),
                          int(self.config.fluid_dynamics),
                          s.particle_enthalpy, s.particle_ice_fraction, s.particle_drained_enthalpy],
                  outputs=[s.particle_medium, s.particle_active, s.particle_volume, s.particle_temperature,
                           s.particle_liquid_fraction], device=self.device)

    # Read-back --------------------------------------------------------------------------------------
    def _ledger_sums(self) -> np.ndarray:
        m, s = self.model, self.state
        sums = wp.zeros((1, metrics.N_SUMS), dtype=wp.float64, device=self.device)
        wp.launch(metrics.ledger_sums, m.n_particles,
                  inputs=[m.particle_mass, m.particle_latent, m.particle_body, m.particle_world,
                          s.particle_enthalpy, s.particle_drained_enthalpy, s.particle_ice_fraction,
                          s.particle_liquid_fraction, s.particle_active],
                  outputs=[sums], device=self.device)
        return sums.numpy()

    def _measure_top(self, blk: DepthBlock) -> np.ndarray:
        s = self.state
        return metrics.measure_top(blk, self.config.spacing, self.model.particle_body, s.particle_x,
                                   s.particle_medium, s.particle_active, s.particle_liquid_fraction, self.device)

    def energy_ledger(self) -> dict[str, float]:
        """Energy and mass balance of world 0 since build.

        Energies are as simulated, with heat capacities divided by the thermal factor F (multiply by F
        for physical joules). ``balance_error`` = enthalpy change - sum of the heat sources, ~0.

        Returns:
            dict with total_enthalpy, initial_enthalpy, heat_emitter, heat_wall, heat_ambient, heat_fixed,
            balance_error [J]; melted_mass, drained_mass [kg]; emitter_power_w [W] over the last step.
        """
        sums = self._ledger_sums()[0]
        led = self.state.ledger.numpy()[0]
        src = float(led.sum())
        out = dict(total_enthalpy=float(sums[0]), initial_enthalpy=float(self._initial_sums[0, 0]),
                   heat_emitter=float(led[0]), heat_wall=float(led[1]), heat_ambient=float(led[2]),
                   heat_fixed=float(led[3]), melted_mass=float(sums[2] - self._initial_sums[0, 2]),
                   drained_mass=float(sums[3]), emitter_power_w=self.emitter_power_w)
        out["balance_error"] = out["total_enthalpy"] - out["initial_enthalpy"] - src
        return out

    def depth_map(self, block: int = 0) -> np.ndarray:
        """Carved depth [m] of an ice block's top face, shape (ny, nx): initial minus current column top."""
        if not (0 <= block < len(self.depth_blocks)):
            raise ValueError(f"block must be in [0, {len(self.depth_blocks)}), got {block!r}")
        blk = self.depth_blocks[block]
        return np.maximum(blk.initial_top - self._measure_top(blk), 0.0)

    @property
    def n_particles(self) -> int:
        return self.model.n_particles

    def positions(self) -> np.ndarray:
        """Particle positions [m], (n, 3)."""
        return self.state.particle_x.numpy().copy()

    def velocities(self) -> np.ndarray:
        """Particle velocities [m/s], (n, 3)."""
        return self.state.particle_v.numpy().copy()

    def temperatures(self) -> np.ndarray:
        """Particle temperatures [C], (n,)."""
        return self.state.particle_temperature.numpy().copy()

    def liquid_fraction(self) -> np.ndarray:
        """Liquid fraction 0..1 of ice/water particles, (n,)."""
        return self.state.particle_liquid_fraction.numpy().copy()

    def media(self) -> np.ndarray:
        """Material of each particle (int values of :class:`Material`), (n,)."""
        return self.state.particle_medium.numpy().copy()

    def active(self) -> np.ndarray:
        """True for simulated particles, False for drained ones, (n,)."""
        return self.state.particle_active.numpy().astype(bool)

    def densities(self) -> np.ndarray:
        """SPH densities [kg/m^3], (n,); empty for heat-only scenes (fluid_dynamics off), which compute none."""
        return self.state.particle_density.numpy().copy()

    def bodies(self) -> np.ndarray:
        """Body id (box index; -1 for tank walls), (n,)."""
        return self.model.particle_body.numpy().copy()

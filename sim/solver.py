"""The ordered substep (Fig 1) and the user-facing :class:`Simulation`.

One substep, as in the paper's flowchart: neighbour search -> density and pressure -> heat transfer
(Eq 1, walls, emitters or surface flux) -> phase change -> forces and leap-frog motion. Each stage is
a thin launcher that is skipped when the scene does not need it. The loop over substeps makes no
host round trip; error flags set on the device are read once per :meth:`Simulation.step`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from . import emitters as em
from . import fluid, heat, integrate, metrics, phase
from . import rigid as rigid_mod
from . import worlds as worlds_mod
from .builder import SceneBuilder
from .materials import Material
from .metrics import DepthBlock
from .neighbors import NeighborGrid
from .rigid import RigidBodies
from .stability import MAX_MACH, UnstableSimulationError, step_limits
from .types import FLAG_NEIGHBOR_OVERFLOW, FLAG_NONFINITE, FLAG_RUNAWAY, N_FLAGS, N_LEDGER, Control, Model, State

#: Default Simulation.sort_interval on CUDA for scenes whose worlds each hold more than SORT_CUDA_MIN_PARTICLES
#: particles. Measured on an H100, graph-replayed paper-preset substep of one world, reordering every 64 substeps
#: against never (2026-12-13; benchmarks/results/reorder_h100.md): 1.6 % slower at 259,700 particles, 7 % faster
#: at 518,848, 13 % at 1.03M and 19 % at 4.17M; every 16 substeps gained less at 1M (11 %). Batches of small
#: worlds measured slower with it (paper-preset envs of 23k particles per world: 8.6 against 10.4 env-steps/s at
#: N = 16, 9.8 against 13.1 at N = 64, H100, separate calls), so the size that counts is that of one world.
SORT_CUDA_INTERVAL = 64
SORT_CUDA_MIN_PARTICLES = 262144


def default_sort_interval(device: str, fluid_dynamics: bool, particles_per_world: int) -> int:
    """Simulation.sort_interval of a new scene: SORT_CUDA_INTERVAL for CUDA scenes that move fluid and whose
    worlds have more than SORT_CUDA_MIN_PARTICLES particles each, else 0 (never reorder)."""
    big = str(device).startswith("cuda") and fluid_dynamics and particles_per_world > SORT_CUDA_MIN_PARTICLES
    return SORT_CUDA_INTERVAL if big else 0


class Simulation:
    """A built scene on one Warp device. Create it with :meth:`SceneBuilder.build`."""

    def __init__(self, builder: SceneBuilder, device: str | None = None, n_worlds: int = 1,
                 use_graph: bool | None = None):
        wp.init()
        if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or not 1 <= n_worlds <= 65536:
            raise ValueError(f"n_worlds must be an integer in [1, 65536], got {n_worlds!r}")
        n_worlds = int(n_worlds)
        cfg = builder.config
        self.config = cfg
        self.device = str(wp.get_device(device))
        if use_graph not in (None, True, False):
            raise ValueError(f"use_graph must be None (CUDA graphs on CUDA devices), True or False, got {use_graph!r}")
        if use_graph and not self.device.startswith("cuda"):  # checked before anything is compiled
            raise ValueError(f"use_graph=True needs a CUDA device, got {self.device!r}")
        mats = builder.materials
        host = builder.particles()
        n = len(host["x"])  # per world until the arrays are tiled below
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
        # Free ice (Sec 5.3): index of each particle's free rigid body, -1 for everything else.
        free_boxes = [b.body for b in builder.boxes if b.medium == Material.ICE and not b.anchored]
        free_body = np.full(n, -1, dtype=np.int64)
        for k, bid in enumerate(free_boxes):
            free_body[(host["body"] == bid) & (medium == Material.ICE)] = k
        if free_boxes and (free_body < 0).all():
            raise ValueError("the free ice bodies hold no particles (other bodies took their lattice sites)")
        has_free_ice = bool(free_boxes)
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
            t_hi = self._max_temperature(builder, temp)
            accel_bound += cfg.buoyancy_sigma * abs(1.0 / (cfg.buoyancy_t_max - t_hi)
                                                    - 1.0 / (cfg.buoyancy_t_max - cfg.ambient_temperature))
        # Water can freeze into ice (and ice melt into water), so both bound the diffusion step if either exists.
        thermal_media = sorted(set(present) | ({Material.ICE, Material.WATER}
                                               if {Material.ICE, Material.WATER} & set(present) else set()))
        h = cfg.support_radius
        faces = sum(0 if cfg.periodic[k] else (2 if builder.tank_hi[k] - builder.tank_lo[k] < 2 * h else 1)
                    for k in range(3))
        self.limits = step_limits(cfg, mats, thermal_media, moving, speed_bound, accel_bound, faces)

        # Device arrays: the scene tiled n_worlds times, world-major ---------------------------------------
        W = n_worlds
        self.n_worlds = W
        self.particles_per_world = n
        dev = self.device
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
        model.particle_fixed = i32(fixed)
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
        state.error_flags = wp.zeros((W, N_FLAGS), dtype=wp.int32, device=dev)
        state.ledger = wp.zeros((W, N_LEDGER), dtype=wp.float64, device=dev)
        state.particle_heat_log = wp.zeros((N_LEDGER, n * W), dtype=wp.float64, device=dev)
        self.state = state
        self._accel = wp.zeros(nd * W, dtype=wp.vec3, device=dev)
        # Packed views of each particle as a neighbour, rewritten before each pass that reads them: the density
        # and heat pass's (fluid.pack_density_view: _view_x, _view_u) and the forces pass's
        # (fluid.pack_neighbor_view: _view_x, _view_u, _view_m); phase change in between moves media
        self._view_x = wp.zeros(nd * W, dtype=wp.vec4, device=dev)
        self._view_u = wp.zeros(nd * W, dtype=wp.vec4, device=dev)
        self._view_m = wp.zeros(nd * W, dtype=wp.vec4, device=dev)

        # Emitters (Control), world-major: world w owns emitters [w ne, (w + 1) ne) -------------------------
        ne = len(builder.emitters)
        model.n_emitters = ne
        one = lambda attr: np.array([getattr(e, attr) for e in builder.emitters], dtype=np.float32)  # noqa: E731
        # The control lives in one float32 buffer, [positions | directions | powers], on the host and on the device,
        # so that a step uploads it in one copy, not three (each a small pageable copy on CUDA). The host arrays
        # below are views of the host buffer and are only ever written in place; Control's arrays are views of the
        # device buffer (Control.packed, which keeps their memory alive; graphs capture their fixed addresses).
        k = max(W * ne, 1)
        self._control_host = np.zeros(7 * k, dtype=np.float32)
        self._emit_pos = self._control_host[:3 * W * ne].reshape(W, ne, 3)
        self._emit_dir = self._control_host[3 * k:3 * k + 3 * W * ne].reshape(W, ne, 3)
        self._emit_pow = self._control_host[6 * k:6 * k + W * ne].reshape(W, ne)
        self._emit_pos[:] = one("position").reshape(1, -1, 3)
        self._emit_dir[:] = one("direction").reshape(1, -1, 3)
        self._emit_pow[:] = one("power").reshape(1, -1)
        for i in range(ne):
            self._check_emitter_position(i, self._emit_pos[0, i])
        packed = wp.zeros(7 * k, dtype=wp.float32, device=dev)
        ptr = packed.ptr
        self.control = Control(emitter_position=wp.array(ptr=ptr, dtype=wp.vec3, shape=(k,), device=dev),
                               emitter_direction=wp.array(ptr=ptr + 12 * k, dtype=wp.vec3, shape=(k,), device=dev),
                               emitter_power=wp.array(ptr=ptr + 24 * k, dtype=wp.float32, shape=(k,), device=dev),
                               packed=packed)
        self._control_dirty = True

        # Neighbour grid over the tank plus its walls ---------------------------------------------
        # Lists hold pairs within h (1 + skin); only scenes that move use a skin (static lists never go stale).
        #: the neighbour skin in use, a fraction of h (SimConfig.neighbor_skin resolved for this device)
        self.neighbor_skin = cfg.skin_for(self.device)
        #: threads per particle of the fluid passes (SimConfig.neighbor_lanes resolved for this device and size)
        self.neighbor_lanes = cfg.lanes_for(self.device, self.n_particles)
        if self.neighbor_lanes > 1 and not str(self.device).startswith("cuda") and not wp.config.enable_cpu_blocks:
            raise ValueError(f"neighbor_lanes={self.neighbor_lanes} needs thread blocks of that size: on the CPU set "
                             "warp.config.enable_cpu_blocks = True first, or use neighbor_lanes=1")
        skin = self.neighbor_skin * cfg.support_radius
        h = cfg.support_radius + skin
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
                # floor: cells at least one list radius wide, or the 27-cell search would miss pairs
                nc = max(1, int(math.floor((span + 2 * pad) / h + 1e-9)))
                origin.append(lo - pad)
                cell.append((span + 2 * pad) / nc)
                dims.append(nc)
        model.grid_origin, model.grid_cell, model.grid_dims = tuple(origin), tuple(cell), tuple(dims)
        self._length = wp.vec3(*length)
        self._periodic = wp.vec3(*[1.0 if p else 0.0 for p in cfg.periodic])
        self.grid = NeighborGrid(n * W, W, origin, cell, dims, length, cfg.periodic, h, cfg.max_neighbors, dev,
                                 skin=skin)
        h = cfg.support_radius
        self._tank_lo, self._tank_hi = wp.vec3(*builder.tank_lo), wp.vec3(*builder.tank_hi)
        self._gravity = wp.vec3(*cfg.gravity)

        self.grid.build(model.particle_world, state.particle_x, state.particle_active, state.error_flags,
                        FLAG_NEIGHBOR_OVERFLOW)
        # Akinci boundary volumes of the static solids, for the fluid kernels only: heat uses the lattice volume.
        model.particle_boundary_volume = wp.zeros(nd * W, dtype=wp.float32, device=dev)
        if model.has_solid and cfg.fluid_dynamics:
            wp.launch(fluid.compute_boundary_volume, n * W,
                      inputs=[self.grid.count, self.grid.index, self._length, self._periodic, h, dx**3,
                              state.particle_x, state.particle_medium],
                      outputs=[model.particle_boundary_volume], device=dev)
        #: free ice bodies (Sec 5.3), or None when every ice body is anchored (no rigid arrays or launches)
        self.rigid: RigidBodies | None = None
        if has_free_ice:
            spins = np.array([b.angular_velocity for b in builder.boxes if b.medium == Material.ICE and not b.anchored],
                             dtype=np.float64).reshape(-1, 3)
            self.rigid = RigidBodies(n_per_world=n, n_worlds=W, free_body=free_body, x=host["x"], mass=mass,
                                     velocity=host["velocity"], lattice=host["lattice"], dx=dx,
                                     dt_max=self.limits.dt, device=dev, angular_velocity=spins)
            # the particles start with the rigid motion's velocities (v = V + omega x r)
            free = np.tile(free_body, W)[:, None] >= 0
            state.particle_v.assign(np.where(free, self.rigid.initial_particle_velocity(),
                                             state.particle_v.numpy()).astype(np.float32))
        self._update_phase()
        self._kappa = em.surface_area_calibration(dx, h) if cfg.air_model == "surface_flux" else 1.0
        #: heat-only surface-flux scenes run heat and surface flux in one kernel (emitters.surface_flux_heat)
        self._fused_surface_flux = cfg.air_model == "surface_flux" and not cfg.fluid_dynamics
        # Nothing in a heat-only scene moves and its list is never rebuilt, so the geometry of each listed pair (Eq 1's
        # factors, the kernel gradient of the colour field) is computed once here and read by every substep's pass:
        # the same values from the same functions, so results are bit for bit those computed per substep, and the
        # pass took about half the time on a 2-core CPU (benchmarks/results/static_geometry.md). Costs 20 bytes per
        # listed pair (columns: the longest list).
        #: Eq 1's form as the kernels take it (sim.heat.HEAT_FORM_GRADIENT or HEAT_FORM_LAPLACIAN)
        self._heat_form = heat.HEAT_FORM_GRADIENT if cfg.heat_form == "gradient" else heat.HEAT_FORM_LAPLACIAN
        self._static_geometry = self._fused_surface_flux and n * W > 0
        cols = max(1, int(self.grid.count.numpy().max())) if self._static_geometry else 1
        rows = n * W if self._static_geometry else 1
        self._pair_heat = wp.zeros((cols, rows), dtype=wp.vec2, device=dev)
        self._pair_grad = wp.zeros((cols, rows), dtype=wp.vec3, device=dev)
        if self._static_geometry:
            wp.launch(em.pair_geometry, n * W,
                      inputs=[self._heat_form, cfg.heat_support_radius, h, self._length,
                              self._periodic, self.grid.count, self.grid.index, state.particle_x],
                      outputs=[self._pair_heat, self._pair_grad], device=dev)

        # Packed per-step read-out: flags, ledger, ledger sums, then every depth map, one row per world ----
        self._col_ledger = N_FLAGS
        self._col_sums = N_FLAGS + N_LEDGER
        col = N_FLAGS + N_LEDGER + metrics.N_SUMS
        self.depth_blocks: list[DepthBlock] = []
        for box in builder.boxes:
            if box.medium != Material.ICE:
                continue
            res = box.depth_map or (max(1, round((box.hi[0] - box.lo[0]) / dx)),
                                    max(1, round((box.hi[1] - box.lo[1]) / dx)))
            blk = DepthBlock(body=box.body, lo=box.lo[:2], hi=box.hi[:2], z_bottom=box.lo[2], resolution=res,
                             col0=col)
            blk.top = wp.zeros((W, res[1], res[0]), dtype=wp.float32, device=dev)
            col += res[0] * res[1]
            self.depth_blocks.append(blk)
        self._sums = wp.zeros((W, metrics.N_SUMS), dtype=wp.float64, device=dev)
        self._readout = wp.zeros((W, col), dtype=wp.float64, device=dev)
        self._mask = wp.zeros(W, dtype=wp.int32, device=dev)
        self._finish_step()
        out = self._read()
        for blk in self.depth_blocks:
            blk.initial_top = self._map_from(out, blk)
        self._initial_sums = out[:, self._col_sums:self._col_sums + metrics.N_SUMS].copy()

        # Device copies of the build state, so that reset() restores it without rebuilding or a host upload.
        self._initial_state = {name: wp.clone(getattr(state, name)) for name in (
            "particle_x", "particle_v", "particle_enthalpy", "particle_temperature", "particle_liquid_fraction",
            "particle_medium", "particle_active", "particle_volume", "particle_ice_fraction",
            "particle_drained_enthalpy")}
        self._initial_control = (self._emit_pos.copy(), self._emit_dir.copy(), self._emit_pow.copy())
        self.time = 0.0
        self.world_time = np.zeros(W)
        self.n_substeps = 0
        self._last_emitter_heat = np.zeros(W)
        self._emitter_power = np.zeros(W)
        # CUDA graphs of the substep loop (per substep length): captured on the second step of a given dt,
        # after the first has loaded every module, then replayed with no Python launches and no host sync.
        self.use_graph = bool(self.device.startswith("cuda") if use_graph is None else use_graph)
        self._sort_interval = 0
        self._perm: wp.array | None = None  # slot -> particle id as built, once reordered
        self._since_sort = 0
        self._graphs: dict[tuple, wp.Graph] = {}
        self._graph_seen: set[float] = set()
        self.graph_error: str | None = None
        every = default_sort_interval(self.device, cfg.fluid_dynamics, self.particles_per_world)
        if every:  # large GPU worlds
            self.sort_interval = every
        self._check_flags(out)

    # Worlds -------------------------------------------------------------------------------------------
    def _world_mask(self, worlds) -> np.ndarray:
        sel = np.zeros(self.n_worlds, dtype=bool)
        idx = np.asarray(worlds)
        if idx.dtype == bool:
            if idx.shape != (self.n_worlds,):
                raise ValueError(f"a boolean worlds mask must have shape ({self.n_worlds},), got {idx.shape}")
            return idx.copy()
        idx = idx.reshape(-1)
        if idx.size and (not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= self.n_worlds):
            raise ValueError(f"worlds must be indices in [0, {self.n_worlds}), got {worlds!r}")
        sel[idx] = True
        return sel

    def reset(self, worlds=None) -> None:
        """Restore the state and emitters as built (no reallocation, no recompilation).

        Args:
            worlds: None for all worlds, else world indices or a boolean mask of shape (n_worlds,): only those
                worlds are restored (the others continue undisturbed).
        """
        self._flush_heat_log()  # then the reset worlds' rows are cleared with the rest of their ledger
        if worlds is None:
            for name, arr in self._initial_state.items():
                wp.copy(getattr(self.state, name), arr)
            self.state.error_flags.zero_()
            self.state.ledger.zero_()
            sel = np.ones(self.n_worlds, dtype=bool)
            self.time = 0.0
            self.n_substeps = 0
        else:
            sel = self._world_mask(worlds)
            if not sel.any():
                return
            self._mask.assign(sel.astype(np.int32))
            s, i0 = self.state, self._initial_state
            names = ("particle_x", "particle_v", "particle_enthalpy", "particle_temperature",
                     "particle_liquid_fraction", "particle_medium", "particle_active", "particle_volume",
                     "particle_ice_fraction", "particle_drained_enthalpy")
            wp.launch(worlds_mod.restore_worlds, self.n_particles,
                      inputs=[self._mask, self.model.particle_world] + [i0[k] for k in names],
                      outputs=[getattr(s, k) for k in names], device=self.device)
            wp.launch(worlds_mod.clear_world_rows, self.n_worlds, inputs=[self._mask],
                      outputs=[s.error_flags, s.ledger], device=self.device)
        for cur, init in zip((self._emit_pos, self._emit_dir, self._emit_pow), self._initial_control, strict=True):
            cur[sel] = init[sel]
        if self.rigid is not None:
            if worlds is None:
                self._mask.fill_(1)
            self.rigid.reset(self._mask, self.model.particle_world, self._perm, sel)
        self._control_dirty = True
        if self.config.fluid_dynamics:
            self.grid.build(self.model.particle_world, self.state.particle_x, self.state.particle_active,
                            self.state.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        self.world_time[sel] = 0.0
        self._last_emitter_heat[sel] = 0.0
        self._emitter_power[sel] = 0.0
        self._last_out = None

    # Snapshots --------------------------------------------------------------------------------------
    #: model arrays that sort_interval permutes with the state (_reorder); snapshots save them once reordered
    _PERMUTED_MODEL = ("particle_mass", "particle_heat_capacity_lo", "particle_heat_capacity_hi", "particle_latent",
                       "particle_fixed", "particle_fixed_enthalpy", "particle_wall_velocity", "particle_body",
                       "particle_world", "particle_boundary_volume")

    def snapshot(self) -> dict[str, np.ndarray]:
        """The whole simulation state as host arrays: every State array (positions, velocities, enthalpies,
        ledger, error flags, ...), the clocks and the emitters' poses and powers. :meth:`restore` puts it back
        into this simulation or another built from the same scene and config; ``np.savez`` stores it, so a long
        run can stop and go on later (benchmarks/extremes.py does this across device calls). Free rigid ice bodies
        (poses, momenta, which particle belongs to which body after splits) are included.
        """
        self._flush_heat_log()
        out = {f"state.{f.name}": getattr(self.state, f.name).numpy().copy() for f in dataclasses.fields(self.state)
               if isinstance(getattr(self.state, f.name), wp.array)}
        if self._perm is not None:  # particles were reordered by cell: the model's per-particle arrays moved too
            out.update({f"model.{k}": getattr(self.model, k).numpy().copy() for k in self._PERMUTED_MODEL})
            out["perm"] = self._perm.numpy().copy()
        out.update(time=np.float64(self.time), world_time=self.world_time.copy(),
                   n_substeps=np.int64(self.n_substeps), last_emitter_heat=self._last_emitter_heat.copy(),
                   emitter_power=self._emitter_power.copy(), emit_pos=self._emit_pos.copy(),
                   emit_dir=self._emit_dir.copy(), emit_pow=self._emit_pow.copy(),
                   n_particles=np.int64(self.n_particles), n_worlds=np.int64(self.n_worlds))
        if self.rigid is not None:
            out.update({f"rigid.{k}": v for k, v in self.rigid.snapshot().items()})
        return out

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot` (a dict, or the ``np.load`` of its ``np.savez`` file) into this simulation.

        Raises ValueError if it was taken from a scene of another size or is missing arrays."""
        n, w = int(snap.get("n_particles", -1)), int(snap.get("n_worlds", -1))
        if (n, w) != (self.n_particles, self.n_worlds):
            raise ValueError(f"snapshot of {n} particles in {w} worlds does not fit this simulation "
                             f"({self.n_particles} particles in {self.n_worlds} worlds)")
        if "perm" in snap and self._perm is None:
            raise ValueError("snapshot of a reordered scene: set sort_interval on this simulation first")
        if (self.rigid is not None) != ("rigid.rigid" in snap):
            raise ValueError("snapshot and simulation differ in having free rigid ice")
        for f in dataclasses.fields(self.state):
            arr = getattr(self.state, f.name)
            if isinstance(arr, wp.array):
                if f"state.{f.name}" not in snap:
                    raise ValueError(f"snapshot has no array {f.name!r}")
                arr.assign(np.asarray(snap[f"state.{f.name}"]))
        if "perm" in snap:
            for k in self._PERMUTED_MODEL:
                getattr(self.model, k).assign(np.asarray(snap[f"model.{k}"]))
            self._perm.assign(np.asarray(snap["perm"]))
        self.time = float(snap["time"])
        self.world_time[:] = snap["world_time"]
        self.n_substeps = int(snap["n_substeps"])
        self._last_emitter_heat[:] = snap["last_emitter_heat"]
        self._emitter_power[:] = snap["emitter_power"]
        self._emit_pos[:], self._emit_dir[:], self._emit_pow[:] = snap["emit_pos"], snap["emit_dir"], snap["emit_pow"]
        if self.rigid is not None:
            self.rigid.restore({k[6:]: snap[k] for k in snap if k.startswith("rigid.")})
        self._control_dirty = True
        if self.config.fluid_dynamics:  # the list (and its skin reference positions) of the restored positions
            self.grid.build(self.model.particle_world, self.state.particle_x, self.state.particle_active,
                            self.state.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        self._last_out = None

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
        """Emitters per world."""
        return self.model.n_emitters

    def _check_world(self, world) -> int:
        if isinstance(world, bool) or not isinstance(world, (int, np.integer)) or not 0 <= world < self.n_worlds:
            raise ValueError(f"world must be an integer in [0, {self.n_worlds}), got {world!r}")
        return int(world)

    def set_emitter(self, index: int, position=None, direction=None, power: float | None = None,
                    world: int = 0) -> None:
        """Change an emitter's pose or power between steps (uploaded once at the next step)."""
        if not (0 <= index < self.n_emitters):
            raise ValueError(f"emitter index must be in [0, {self.n_emitters}), got {index!r}")
        w = self._check_world(world)
        if position is not None:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            self._check_emitter_position(index, p)
            self._emit_pos[w, index] = p
        if direction is not None:
            d = np.asarray(direction, dtype=np.float64).reshape(3)
            nd = float(np.linalg.norm(d))
            if not math.isfinite(nd) or nd < 1e-9:
                raise ValueError(f"emitter direction must be a finite non-zero vector, got {direction!r}")
            self._emit_dir[w, index] = d / nd
        if power is not None:
            if not (isinstance(power, (int, float, np.floating)) and 0.0 <= float(power) <= 1.0):
                raise ValueError(f"emitter power must be in [0, 1], got {power!r}")
            self._emit_pow[w, index] = float(power)
        self._control_dirty = True

    def set_emitters(self, position=None, direction=None, power=None) -> None:
        """Set every world's emitters at once: position (n_worlds, n_emitters, 3) [m], direction (same shape,
        normalised here), power (n_worlds, n_emitters) in [0, 1]. Checked like :meth:`set_emitter`."""
        shape = (self.n_worlds, self.n_emitters)
        if position is not None:
            p = np.asarray(position, dtype=np.float64)
            if p.shape != shape + (3,):
                raise ValueError(f"position must have shape {shape + (3,)}, got {p.shape}")
            lo, hi = np.array(self.model.tank_lo), np.array(self.model.tank_hi)
            bad = ~(np.isfinite(p).all(-1) & (p >= lo).all(-1) & (p <= hi).all(-1))
            if bad.any():
                w, e = map(int, np.argwhere(bad)[0])
                raise ValueError(f"emitter {e} of world {w} position {tuple(p[w, e])} must be finite and inside "
                                 f"the tank {self.model.tank_lo}..{self.model.tank_hi}")
            self._emit_pos[:] = p
        if direction is not None:
            d = np.asarray(direction, dtype=np.float64)
            if d.shape != shape + (3,):
                raise ValueError(f"direction must have shape {shape + (3,)}, got {d.shape}")
            nd = np.linalg.norm(d, axis=-1)
            if not (np.isfinite(nd) & (nd >= 1e-9)).all():
                raise ValueError("emitter directions must be finite non-zero vectors")
            self._emit_dir[:] = d / nd[..., None]
        if power is not None:
            q = np.asarray(power, dtype=np.float64)
            if q.shape != shape:
                raise ValueError(f"power must have shape {shape}, got {q.shape}")
            if not (np.isfinite(q) & (q >= 0.0) & (q <= 1.0)).all():
                raise ValueError("emitter power must be in [0, 1]")
            self._emit_pow[:] = q
        self._control_dirty = True

    def emitter_state(self, world: int = 0) -> dict[str, np.ndarray]:
        """Host copies of one world's emitter positions [m], directions and power levels."""
        w = self._check_world(world)
        return dict(position=self._emit_pos[w].copy(), direction=self._emit_dir[w].copy(),
                    power=self._emit_pow[w].copy())

    # Stepping ---------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Largest stable substep [s] (from the stability limits times cfl)."""
        return self.limits.dt

    #: substeps per captured block graph (a step of n substeps replays it n // GRAPH_BLOCK times, then one graph of
    #: the remaining n % GRAPH_BLOCK substeps)
    GRAPH_BLOCK = 64

    def step(self, duration: float) -> int:
        """Advance every world by ``duration`` seconds in equal substeps no longer than :attr:`dt`.

        The substeps make no host round trip; at the end one packed buffer (error flags, ledger, ledger sums
        and every depth map, per world) is copied to the host. On CUDA devices the substeps replay captured
        graphs from the second step of a given substep length on: n // GRAPH_BLOCK launches of the block graph,
        one of a graph of the other n % GRAPH_BLOCK substeps, one of the end of step. Returns the substep count.

        Raises:
            UnstableSimulationError: if non-finite values or runaway speeds appeared, or neighbours overflowed,
                in any world; its ``worlds`` attribute lists them. The other worlds' steps are complete and valid.
        """
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        n_sub = max(1, int(math.ceil(duration / self.limits.dt - 1e-9)))
        dt = duration / n_sub
        if self._control_dirty and self.n_emitters:
            self.control.packed.assign(self._control_host)
            self._control_dirty = False
        q, r = divmod(n_sub, self.GRAPH_BLOCK)
        graphs = self._graphs_for(dt, q > 0, r) if self.use_graph else None
        if graphs is None:
            for _ in range(n_sub):
                self._substep(dt, reorder=self._wants_sort())
            self._finish_step()
        else:
            block, rest, finish = graphs
            for _ in range(q):
                wp.capture_launch(block)
            if rest is not None:
                wp.capture_launch(rest)
            wp.capture_launch(finish)
        out = self._read()
        self.time += duration
        self.world_time += duration
        self.n_substeps += n_sub
        heat_now = out[:, self._col_ledger]
        self._emitter_power = (heat_now - self._last_emitter_heat) / duration
        self._last_emitter_heat = heat_now.copy()
        self._check_flags(out)
        if self.rigid is not None:
            self._split_bodies()
        return n_sub

    def _graphs_for(self, dt: float, block: bool, rest: int):
        """The (GRAPH_BLOCK substeps if ``block``, ``rest`` substeps if rest > 0, end of step) graphs for substeps
        of ``dt``, captured when first needed (None for those not asked for); None while dt has not been stepped.

        The block reorders every sort_interval substeps; the rest graph (fewer than GRAPH_BLOCK substeps) does not,
        so a step of n substeps reorders (n // GRAPH_BLOCK) * (GRAPH_BLOCK // sort_interval) times."""
        if dt not in self._graph_seen:  # first step of this length runs eagerly: it loads every module
            self._graph_seen.add(dt)
            return None
        every = self.sort_interval if self.config.fluid_dynamics else 0
        try:
            b = self._graph(("block", dt), lambda: [self._substep(dt, reorder=bool(every) and (k + 1) % every == 0)
                                                    for k in range(self.GRAPH_BLOCK)]) if block else None
            r = self._graph(("rest", dt, rest), lambda: [self._substep(dt) for _ in range(rest)]) if rest else None
            f = self._graph(("finish",), self._finish_step)
        except Exception as exc:  # e.g. a driver without graph support: run eagerly, and say why
            self.graph_error = f"{type(exc).__name__}: {exc}"
            self.use_graph = False
            return None
        return b, r, f

    def _graph(self, key: tuple, record):
        """The CUDA graph stored under ``key``, captured from what ``record()`` launches if there is none yet."""
        g = self._graphs.get(key)
        if g is None:
            with wp.ScopedCapture(device=self.device) as c:
                record()
            self._graphs[key] = g = c.graph
        return g

    def _finish_step(self) -> None:
        """End of a step on the device: finiteness check, ledger sums, depth maps, all packed into the read-out."""
        m, s, dev = self.model, self.state, self.device
        self._flush_heat_log()
        wp.launch(integrate.check_finite, m.n_particles,
                  inputs=[m.particle_world, s.particle_x, s.particle_v, s.particle_enthalpy],
                  outputs=[s.error_flags], device=dev)
        self._sums.zero_()
        wp.launch(metrics.ledger_sums, m.n_particles,
                  inputs=[m.particle_mass, m.particle_latent, m.particle_body, m.particle_world,
                          s.particle_enthalpy, s.particle_drained_enthalpy, s.particle_ice_fraction,
                          s.particle_liquid_fraction, s.particle_active],
                  outputs=[self._sums], device=dev)
        wp.launch(worlds_mod.pack_flags_ledger, self.n_worlds, inputs=[s.error_flags, s.ledger],
                  outputs=[self._readout], device=dev)
        wp.launch(worlds_mod.pack_sums, self.n_worlds, inputs=[self._sums, self._col_sums],
                  outputs=[self._readout], device=dev)
        for blk in self.depth_blocks:
            metrics.launch_top(blk, self.config.spacing, m.particle_body, m.particle_world, s.particle_x,
                               s.particle_medium, s.particle_active, s.particle_liquid_fraction, dev)
            wp.launch(worlds_mod.pack_map, blk.top.shape, inputs=[blk.top, blk.col0], outputs=[self._readout],
                      device=dev)

    def _flush_heat_log(self) -> None:
        """Move the per-particle heat logs of the substeps into the per-world ledger (device side)."""
        wp.launch(metrics.flush_heat_log, self.model.n_particles, inputs=[self.model.particle_world],
                  outputs=[self.state.particle_heat_log, self.state.ledger], device=self.device)

    def _read(self) -> np.ndarray:
        """The one device->host copy of a step: the packed read-out (n_worlds, columns), float64."""
        # .copy(): on the CPU device numpy() is a view of the live buffer, which the next step overwrites
        self._last_out = self._readout.numpy().copy()
        return self._last_out

    def _current(self) -> np.ndarray:
        """The read-out of the current state (re-measured after a reset, else the last step's)."""
        if self._last_out is None:
            self._finish_step()
            self._read()
        return self._last_out

    def _map_from(self, out: np.ndarray, blk: DepthBlock) -> np.ndarray:
        nx, ny = blk.resolution
        return out[:, blk.col0:blk.col0 + nx * ny].reshape(self.n_worlds, ny, nx)

    def _check_flags(self, out: np.ndarray) -> None:
        flags = out[:, :N_FLAGS] != 0
        bad = np.nonzero(flags.any(axis=1))[0]
        if bad.size:
            f = flags[bad].any(axis=0)
            what = []
            if f[FLAG_NONFINITE]:
                what.append("non-finite position, velocity or enthalpy")
            if f[FLAG_RUNAWAY]:
                what.append(f"a particle faster than the speed of sound ({self.limits.max_speed:.3g} m/s)")
            if f[FLAG_NEIGHBOR_OVERFLOW]:
                what.append(f"more than max_neighbors={self.config.max_neighbors} neighbours")
            where = f" in world(s) {bad.tolist()}" if self.n_worlds > 1 else ""
            err = UnstableSimulationError(f"simulation became unstable by t={self.time:.4g} s{where}: "
                                          + "; ".join(what))
            err.worlds = bad.tolist()
            raise err

    @property
    def sort_interval(self) -> int:
        """Reorder particles by (world, cell) every this many substeps (0: never).

        The gather kernels then read neighbours that lie close in memory; read-backs stay in build order. Only
        scenes that move fluid reorder. Default: SORT_CUDA_INTERVAL on CUDA for scenes whose worlds have more than
        SORT_CUDA_MIN_PARTICLES particles each, else 0. Accepted: 0 or a divisor of GRAPH_BLOCK, because a
        CUDA graph replays blocks of GRAPH_BLOCK substeps with the reorders captured inside (a step's remaining
        n mod GRAPH_BLOCK substeps replay a graph of that many, which does not reorder); eager steps count
        substeps across steps. Setting it drops captured CUDA graphs (they are recaptured)."""
        return self._sort_interval

    @sort_interval.setter
    def sort_interval(self, value: int) -> None:
        ok = [0] + [k for k in range(1, self.GRAPH_BLOCK + 1) if self.GRAPH_BLOCK % k == 0]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) not in ok:
            raise ValueError(f"sort_interval must be 0 (never) or a divisor of the {self.GRAPH_BLOCK}-substep graph "
                             f"block, one of {ok[1:]} (substeps), got {value!r}")
        self._sort_interval = int(value)
        self._since_sort = 0
        self._graphs.clear()
        self._graph_seen.clear()
        if value and self._perm is None:  # allocated here, never inside a graph capture
            n, dev = self.n_particles, self.device
            self._perm = wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32, device=dev)
            self._scratch = {wp.float32: wp.zeros(n, dtype=wp.float32, device=dev),
                             wp.int32: wp.zeros(n, dtype=wp.int32, device=dev),
                             wp.vec3: wp.zeros(n, dtype=wp.vec3, device=dev)}

    def _wants_sort(self) -> bool:
        """Counts substeps toward the next reorder (eager steps)."""
        if not (self.sort_interval and self.config.fluid_dynamics):
            return False
        self._since_sort += 1
        if self._since_sort >= self.sort_interval:
            self._since_sort = 0
            return True
        return False

    def _reorder(self) -> None:
        """Permute every per-particle array into the order the neighbour sort just produced (world, cell)."""
        n, dev = self.n_particles, self.device
        self._flush_heat_log()  # the logs are not permuted: they are empty after this
        order = self.grid.values  # sorted particle indices (the first n entries)
        kern = {wp.float32: worlds_mod.gather_float, wp.int32: worlds_mod.gather_int, wp.vec3: worlds_mod.gather_vec3}
        m, st = self.model, self.state
        arrays = [getattr(m, k) for k in self._PERMUTED_MODEL]
        arrays += [getattr(st, k) for k in (
            "particle_x", "particle_v", "particle_enthalpy", "particle_temperature", "particle_liquid_fraction",
            "particle_medium", "particle_active", "particle_ice_fraction", "particle_drained_enthalpy",
            "particle_density", "particle_pressure", "particle_volume", "particle_interface")]
        arrays += list(self._initial_state.values()) + [self._perm]
        if self.rigid is not None:
            arrays += [self.rigid.rigid, self.rigid.r_body]
        for a in arrays:
            if a.shape[0] != n:
                continue
            tmp = self._scratch[a.dtype]
            wp.launch(kern[a.dtype], n, inputs=[a, order], outputs=[tmp], device=dev)
            wp.copy(a, tmp)

    def _substep(self, dt: float, reorder: bool = False) -> None:
        cfg, m, s, g, dev = self.config, self.model, self.state, self.grid, self.device
        n = m.n_particles
        h = cfg.support_radius
        stages = []
        # 1. Neighbour search (Sec 4). Heat-only scenes do not move: the list built with the scene stays valid,
        # and the gather kernels skip neighbours that have drained since.
        if cfg.fluid_dynamics:
            stages.append("neighbors")
            if reorder:  # sort, permute every array into that order, then build the list on the new order
                stages.append("sort_by_cell")
                g.sort(m.particle_world, s.particle_x, s.particle_active)
                self._reorder()
            g.update(m.particle_world, s.particle_x, s.particle_active, s.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        # 2-3. Density and pressure (Eq 3, 6, 7), only when something moves, and heat transfer between all media
        # (Eq 1), tank walls, held solids. Fluid scenes run both in one neighbour pass (they read the same inputs
        # and neither reads what the other writes: exact); heat-only scenes run the heat pass alone.
        if cfg.fluid_dynamics:
            stages += ["density_pressure", "conduct_heat"]
            self._density_heat_pass(dt, self.neighbor_lanes)
        elif self._fused_surface_flux:
            # Heat-only surface-flux scenes: heat and the surface flux in one neighbour loop (exact, see the kernel)
            stages += ["conduct_heat", "surface_flux_heat"]
            self._surface_flux_pass(dt, conduct=True)
        else:
            stages.append("conduct_heat")
            wp.launch(heat.conduct_heat, n,
                      inputs=[m.mat_conductivity, m.particle_body, m.particle_world, m.particle_fixed,
                              m.particle_fixed_enthalpy, self._heat_form, cfg.heat_support_radius, h,
                              cfg.wall_heat_transfer, cfg.ambient_temperature, self._tank_lo, self._tank_hi,
                              self._length, self._periodic, dt, g.count, g.index, s.particle_x,
                              s.particle_temperature, s.particle_volume, s.particle_medium, s.particle_active],
                      outputs=[s.particle_enthalpy, s.particle_heat_log, s.error_flags], device=dev)
        # 4. Emitters (Sec 7): into SPH air, or as a surface flux on exposed ice.
        e = cfg.emitter
        tan_a = math.tan(math.radians(e.cone_angle))
        if cfg.air_model == "sph" and m.n_emitters and m.has_air:
            stages.append("emit_into_air")
            wp.launch(em.emit_into_air, n,
                      inputs=[m.n_emitters, e.reach, e.nozzle_radius, tan_a, e.outlet_speed,
                              e.max_temperature_rise, cfg.ambient_temperature, 1.0 - math.exp(-dt / e.relaxation_time),
                              m.particle_world, m.particle_heat_capacity_lo, m.particle_heat_capacity_hi,
                              m.particle_latent, self.control.emitter_position, self.control.emitter_direction,
                              self.control.emitter_power, s.particle_x, s.particle_medium, s.particle_active],
                      outputs=[s.particle_enthalpy, s.particle_v, s.particle_heat_log], device=dev)
        elif cfg.air_model == "surface_flux" and not self._fused_surface_flux:
            stages.append("surface_flux_heat")
            self._surface_flux_pass(dt, conduct=False)
        # 5. Phase change (Sec 5): temperature and liquid fraction from enthalpy, melting, draining.
        self._update_phase()
        stages.append("update_phase")
        # 6. Forces and leap-frog motion of water and air (Eq 2, 5, 8).
        if cfg.fluid_dynamics and (m.has_air or m.has_water):
            stages += ["accelerations", "integrate"]
            self._forces_pass(self.neighbor_lanes)
            wp.launch(integrate.integrate_leapfrog, n,
                      inputs=[self._tank_lo, self._tank_hi, self._periodic, 0.25 * cfg.spacing,
                              self.limits.max_speed, dt, m.particle_world, self._accel, s.particle_medium,
                              s.particle_active],
                      outputs=[s.particle_x, s.particle_v, s.error_flags], device=dev)
        # 7. Free ice as rigid bodies (Sec 5.3): forces on its particles, summed per body, rigid motion.
        if self.rigid is not None:
            stages.append("rigid_bodies")
            self._rigid_substep(dt)
        #: the stages the last substep launched (a scene launches only what it needs; tests check it)
        self.last_stages = tuple(stages)

    def _surface_flux_pass(self, dt: float, conduct: bool) -> None:
        """The surface-flux model (sim/emitters.py surface_flux_heat), with the heat pass in the same neighbour
        loop when ``conduct`` (heat-only scenes)."""
        cfg, m, s, g, dev, e = self.config, self.model, self.state, self.grid, self.device, self.config.emitter
        wp.launch(em.surface_flux_heat, m.n_particles,
                  inputs=[m.mat_conductivity, m.particle_body, m.particle_world, m.particle_fixed,
                          m.particle_fixed_enthalpy, int(conduct), self._heat_form, cfg.heat_support_radius,
                          cfg.support_radius, cfg.wall_heat_transfer, self._tank_lo, self._tank_hi, m.n_emitters,
                          e.reach, e.nozzle_radius, math.tan(math.radians(e.cone_angle)), e.max_temperature_rise,
                          cfg.ambient_temperature, cfg.jet_heat_transfer, cfg.ambient_heat_transfer, self._kappa,
                          cfg.support_radius, dt, self._length, self._periodic, g.count, g.index,
                          int(self._static_geometry), self._pair_heat, self._pair_grad,
                          self.control.emitter_position, self.control.emitter_direction, self.control.emitter_power,
                          s.particle_x, s.particle_temperature, s.particle_medium, s.particle_active,
                          s.particle_volume, s.particle_ice_fraction],
                  outputs=[s.particle_enthalpy, s.particle_heat_log, s.error_flags], device=dev)

    def _density_heat_pass(self, dt: float, lanes: int) -> None:
        """Density, pressure and heat transfer of a fluid scene in one neighbour pass (sim/fluid.py), after packing
        what it reads of neighbours (pack_density_view), with ``lanes`` threads per particle (one block per particle
        when the loop is split: its sums are block reductions)."""
        cfg, m, s, g, dev = self.config, self.model, self.state, self.grid, self.device
        n, h = m.n_particles, cfg.support_radius
        block = lanes if lanes > 1 else 256
        wp.launch(fluid.pack_density_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_body, m.mat_conductivity,
                          s.particle_x, s.particle_temperature, s.particle_volume, s.particle_medium,
                          s.particle_active],
                  outputs=[self._view_x, self._view_u], device=dev)
        wp.launch(fluid.density_pressure_heat, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_stiffness, m.mat_conductivity,
                          m.particle_body, m.particle_world, m.particle_fixed, m.particle_fixed_enthalpy,
                          m.particle_boundary_volume, int(cfg.convection), cfg.convection_theta,
                          int(cfg.interface_pressure), h, self._heat_form, cfg.heat_support_radius,
                          cfg.wall_heat_transfer, cfg.ambient_temperature, self._tank_lo, self._tank_hi,
                          self._length, self._periodic, dt, g.count, g.index, lanes, s.particle_x,
                          s.particle_temperature, s.particle_volume, s.particle_medium, s.particle_active,
                          self._view_x, self._view_u],
                  outputs=[s.particle_density, s.particle_pressure, s.particle_interface, s.particle_enthalpy,
                           s.particle_heat_log, s.error_flags], device=dev)

    def _forces_pass(self, lanes: int) -> None:
        """Accelerations of water and air (sim/fluid.py compute_accelerations) into ``_accel``, ``lanes`` threads
        per particle like :meth:`_density_heat_pass`, after packing what it reads of neighbours (pack_neighbor_view)."""
        cfg, m, s, g, dev = self.config, self.model, self.state, self.grid, self.device
        n, h = m.n_particles, cfg.support_radius
        block = lanes if lanes > 1 else 256
        wp.launch(fluid.pack_neighbor_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_wall_velocity, m.mat_viscosity,
                          m.mat_stiffness, s.particle_x, s.particle_v, s.particle_medium, s.particle_active,
                          s.particle_density, s.particle_pressure],
                  outputs=[self._view_x, self._view_u, self._view_m], device=dev)
        wp.launch(fluid.compute_accelerations, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                          self._gravity, int(cfg.convection), cfg.convection_theta,
                          cfg.buoyancy_sigma, cfg.buoyancy_t_max, cfg.ambient_temperature,
                          cfg.artificial_viscosity, cfg.surface_tension, h, self._length, self._periodic,
                          g.count, g.index, s.particle_x, s.particle_v, s.particle_temperature,
                          s.particle_medium, s.particle_active, s.particle_density, s.particle_pressure,
                          self._view_x, self._view_u, self._view_m, lanes],
                  outputs=[self._accel], device=dev)

    def _rigid_substep(self, dt: float) -> None:
        cfg, m, s, g, rb, dev = self.config, self.model, self.state, self.grid, self.rigid, self.device
        n = m.n_particles
        wp.launch(rigid_mod.rigid_particle_forces, n,
                  inputs=[m.particle_mass, m.mat_viscosity, m.mat_stiffness, m.particle_wall_velocity, self._gravity,
                          cfg.artificial_viscosity, cfg.support_radius, cfg.spacing, rb.omega,
                          cfg.ice_contact_damping, cfg.ice_friction, self._length, self._periodic,
                          self._tank_lo, self._tank_hi, g.count, g.index, rb.rigid, m.particle_body, s.particle_x,
                          s.particle_v, s.particle_medium, s.particle_active, s.particle_density,
                          s.particle_pressure],
                  outputs=[self._accel], device=dev)
        wp.launch(rigid_mod.accumulate_bodies, n,
                  inputs=[m.particle_mass, rb.rigid, rb.r_body, rb.body_p, s.particle_x, s.particle_medium,
                          s.particle_active, self._accel],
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

    def _split_bodies(self) -> None:
        """After a step: pieces that melting cut off a free body become bodies of their own (host side). Skipped,
        after one counter read, unless some particle left a body during the step (the common case; it saves reading
        every world's body slots and media back after each step)."""
        if not self.rigid.left_since_last_check():
            return
        perm = None if self._perm is None else self._perm.numpy()
        self.rigid.split(lambda: self._as_built(self.state.particle_x).astype(np.float64),
                         self._as_built(self.state.particle_medium), perm)

    def rigid_bodies_of_particles(self) -> np.ndarray:
        """Per particle (build order, all worlds): the slot of the free ice body it belongs to within its world
        (the ``slot`` of :meth:`rigid_body_states`), -1 for every other particle (anchored ice, fluids, walls,
        ice that melted off)."""
        if self.rigid is None:
            return np.full(self.n_particles, -1, dtype=np.int64)
        rig = self._as_built(self.rigid.rigid).astype(np.int64)
        ice = self._as_built(self.state.particle_medium) == int(Material.ICE)
        out = np.where((rig >= 0) & ice, rig % self.rigid.capacity, -1)
        return out

    def rigid_body_states(self, world: int = 0) -> dict[str, np.ndarray]:
        """The free ice bodies of one world that still hold ice (Sec 5.3), one row each.

        Returns:
            dict with ``slot`` (body index), ``n_particles``, ``mass`` [kg], ``com`` [m], ``velocity`` [m/s] of the
            centre of mass, ``angular_velocity`` [rad/s], ``orientation`` (quaternion x, y, z, w), all (k, ...);
            empty arrays when the scene has no free ice.
        """
        w = self._check_world(world)
        if self.rigid is None:
            z = np.zeros((0, 3))
            return dict(slot=np.zeros(0, int), n_particles=np.zeros(0, int), mass=np.zeros(0), com=z, velocity=z,
                        angular_velocity=z, orientation=np.zeros((0, 4)))
        rb = self.rigid
        rig = rb.rigid.numpy()
        ice = (self.state.particle_medium.numpy() == int(Material.ICE)) & (rig >= 0)
        mass = self.model.particle_mass.numpy()
        x = self.state.particle_x.numpy().astype(np.float64)
        lo, hi = w * rb.capacity, (w + 1) * rb.capacity
        alive = np.nonzero(rb.body_alive.numpy()[lo:hi])[0] + lo
        rows = dict(slot=[], n_particles=[], mass=[], com=[])
        for b in alive:
            sel = ice & (rig == b)
            if not sel.any():
                continue
            mb = mass[sel].astype(np.float64)
            rows["slot"].append(b - lo)
            rows["n_particles"].append(int(sel.sum()))
            rows["mass"].append(mb.sum())
            rows["com"].append((x[sel] * mb[:, None]).sum(0) / mb.sum())
        slots = np.array(rows["slot"], dtype=int) + lo
        out = {k: np.array(v) for k, v in rows.items()}
        out["com"] = out["com"].reshape(-1, 3)
        out["velocity"] = rb.body_v.numpy()[slots].astype(np.float64).reshape(-1, 3)
        out["angular_velocity"] = rb.body_w.numpy()[slots].astype(np.float64).reshape(-1, 3)
        out["orientation"] = rb.body_q.numpy()[slots].astype(np.float64).reshape(-1, 4)
        return out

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
    @property
    def emitter_power_w(self) -> float:
        """Emitter heat rate [W] (simulated, / F) of world 0 over the last step."""
        return float(self._emitter_power[0])

    @property
    def emitter_powers_w(self) -> np.ndarray:
        """Emitter heat rate [W] (simulated, / F) of every world over the last step, (n_worlds,)."""
        return self._emitter_power.copy()

    def ledger_arrays(self) -> dict[str, np.ndarray]:
        """Per-world ledger of the current state, each (n_worlds,): the quantities of :meth:`energy_ledger`."""
        out = self._current()
        led = out[:, self._col_ledger:self._col_ledger + N_LEDGER]
        sums = out[:, self._col_sums:self._col_sums + metrics.N_SUMS]
        d = dict(total_enthalpy=sums[:, 0].copy(), initial_enthalpy=self._initial_sums[:, 0].copy(),
                 heat_emitter=led[:, 0].copy(), heat_wall=led[:, 1].copy(), heat_ambient=led[:, 2].copy(),
                 heat_fixed=led[:, 3].copy(), melted_mass=sums[:, 2] - self._initial_sums[:, 2],
                 drained_mass=sums[:, 3].copy(), emitter_power_w=self._emitter_power.copy())
        d["balance_error"] = d["total_enthalpy"] - d["initial_enthalpy"] - led.sum(axis=1)
        return d

    def energy_ledger(self, world: int = 0) -> dict[str, float]:
        """Energy and mass balance of one world since build (or its last reset).

        Energies are as simulated, with heat capacities divided by the thermal factor F (multiply by F
        for physical joules). ``balance_error`` = enthalpy change - sum of the heat sources, ~0.

        Returns:
            dict with total_enthalpy, initial_enthalpy, heat_emitter, heat_wall, heat_ambient, heat_fixed,
            balance_error [J]; melted_mass, drained_mass [kg]; emitter_power_w [W] over the last step.
        """
        w = self._check_world(world)
        return {k: float(v[w]) for k, v in self.ledger_arrays().items()}

    def depth_maps(self, block: int = 0) -> np.ndarray:
        """Carved depth [m] of an ice block's top face in every world, (n_worlds, ny, nx)."""
        if not (0 <= block < len(self.depth_blocks)):
            raise ValueError(f"block must be in [0, {len(self.depth_blocks)}), got {block!r}")
        blk = self.depth_blocks[block]
        d = np.subtract(blk.initial_top, self._map_from(self._current(), blk))
        return np.maximum(d, 0.0, out=d)  # in place: the env calls this every step, on maps of every world

    def depth_map(self, block: int = 0, world: int = 0) -> np.ndarray:
        """Carved depth [m] of an ice block's top face, shape (ny, nx): initial minus current column top."""
        w = self._check_world(world)
        return self.depth_maps(block)[w]

    @property
    def n_particles(self) -> int:
        """Particles in all worlds (n_worlds x particles_per_world)."""
        return self.model.n_particles

    def _as_built(self, arr: wp.array) -> np.ndarray:
        """Host copy of a per-particle array in build order (undoing any reordering by cell)."""
        a = arr.numpy().copy()
        if self._perm is None or a.shape[0] != self.n_particles:
            return a
        out = np.empty_like(a)
        out[self._perm.numpy()] = a
        return out

    def positions(self) -> np.ndarray:
        """Particle positions [m], (n, 3)."""
        return self._as_built(self.state.particle_x)

    def velocities(self) -> np.ndarray:
        """Particle velocities [m/s], (n, 3)."""
        return self._as_built(self.state.particle_v)

    def temperatures(self) -> np.ndarray:
        """Particle temperatures [C], (n,)."""
        return self._as_built(self.state.particle_temperature)

    def liquid_fraction(self) -> np.ndarray:
        """Liquid fraction 0..1 of ice/water particles, (n,)."""
        return self._as_built(self.state.particle_liquid_fraction)

    def media(self) -> np.ndarray:
        """Material of each particle (int values of :class:`Material`), (n,)."""
        return self._as_built(self.state.particle_medium)

    def active(self) -> np.ndarray:
        """True for simulated particles, False for drained ones, (n,)."""
        return self._as_built(self.state.particle_active).astype(bool)

    def densities(self) -> np.ndarray:
        """SPH densities [kg/m^3], (n,); empty for heat-only scenes (fluid_dynamics off), which compute none."""
        return self._as_built(self.state.particle_density)

    def bodies(self) -> np.ndarray:
        """Body id (box index; -1 for tank walls), (n,)."""
        return self._as_built(self.model.particle_body)

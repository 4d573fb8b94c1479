"""The runtime of a built scene: :class:`Simulation` steps it, replays CUDA graphs, reorders particles, takes and
restores snapshots, sets the emitters and reads results back.

A step runs its substeps (sim/solver.py) with no host round trip and ends with one packed device->host copy
(error flags, ledger, ledger sums, every depth map); error flags set on the device are read once per
:meth:`Simulation.step`. Finalising the scene onto the device is sim/finalize.py.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import threading
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from . import fluid as fluid_mod
from . import integrate, metrics
from . import worlds as worlds_mod
from .control import EmitterAccess
from .finalize import finalize
from .materials import Material
from .metrics import DepthBlock
from .snapshots import SIGNATURE_KEY, check_snapshot, scene_signature
from .solver import Solver
from .stability import UnstableSimulationError
from .types import (
    FLAG_NEIGHBOR_OVERFLOW,
    FLAG_NONFINITE,
    FLAG_RUNAWAY,
    N_FLAGS,
    N_LEDGER,
    PARTICLE_MODEL_FIELDS,
    PARTICLE_STATE_FIELDS,
    RESTORED_FIELDS,
)

if TYPE_CHECKING:
    from .builder import SceneBuilder

#: Default Simulation.sort_interval on CUDA for scenes whose worlds each hold more than SORT_CUDA_MIN_PARTICLES
#: particles: reordering every 64 substeps paid off on an H100 from about half a million particles per world on
#: and cost a little below (benchmarks/results/reorder_h100.md); batches of small worlds ran slower with it, so the
#: size that counts is that of one world.
SORT_CUDA_INTERVAL = 64
SORT_CUDA_MIN_PARTICLES = 262144


def default_sort_interval(device: str, fluid_dynamics: bool, particles_per_world: int) -> int:
    """Simulation.sort_interval of a new scene: SORT_CUDA_INTERVAL for CUDA scenes that move fluid and whose
    worlds have more than SORT_CUDA_MIN_PARTICLES particles each, else 0 (never reorder)."""
    big = str(device).startswith("cuda") and fluid_dynamics and particles_per_world > SORT_CUDA_MIN_PARTICLES
    return SORT_CUDA_INTERVAL if big else 0


@contextlib.contextmanager
def _deferred_interrupt():
    """Within it SIGINT (Ctrl-C) only sets a flag, which the yielded function reports; the previous handler is
    back on exit. Outside the main thread (where handlers cannot be set) it reports nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    hit = []
    previous = signal.signal(signal.SIGINT, lambda *_: hit.append(True))
    try:
        yield lambda: bool(hit)
    finally:
        signal.signal(signal.SIGINT, previous)


class Simulation(EmitterAccess):
    """A built scene on one Warp device. Create it with :meth:`SceneBuilder.build`."""

    def __init__(self, builder: SceneBuilder, device: str | None = None, n_worlds: int = 1,
                 use_graph: bool | None = None):
        wp.init()
        self.config = cfg = builder.config
        self.device = str(wp.get_device(device))
        if use_graph not in (None, True, False):
            raise ValueError(f"use_graph must be None (CUDA graphs on CUDA devices), True or False, got {use_graph!r}")
        if use_graph and not self.device.startswith("cuda"):  # checked before anything is compiled
            raise ValueError(f"use_graph=True needs a CUDA device, got {self.device!r}")
        built = finalize(builder, self.device, n_worlds)
        self.model, self.state, self.grid, self.rigid = built.model, built.state, built.grid, built.rigid
        #: what a snapshot must have been taken from to restore here: the config, media table, world count and
        #: the particles as built (their per-particle model arrays and positions, before any reordering)
        self.scene_signature = scene_signature(cfg, builder.materials, self.model.n_worlds,
                                               *(getattr(self.model, k).numpy() for k in PARTICLE_MODEL_FIELDS),
                                               *(getattr(self.state, k).numpy() for k in RESTORED_FIELDS))
        #: stability limits of the scene; ``limits.dt`` is the largest stable substep [s]
        self.limits = built.limits
        #: the emitters' host buffer and checks; :attr:`control` is the device Control it uploads
        self.emitters = built.control
        self.control = built.control.device
        #: the neighbour skin in use, a fraction of h (SimConfig.neighbor_skin resolved for this device)
        self.neighbor_skin = built.neighbor_skin
        #: threads per particle of the fluid passes (SimConfig.neighbor_lanes resolved for this device and size)
        self.neighbor_lanes = built.neighbor_lanes
        self.n_worlds = W = self.model.n_worlds
        self.particles_per_world = self.model.n_particles // W
        self.solver = Solver(self.model, self.state, self.grid, self.rigid, self.limits, self.neighbor_lanes)
        self.solver.update_phase(self.state)

        # Packed per-step read-out: flags, ledger, ledger sums, then every depth map, one row per world.
        dev = self.device
        self._col_ledger = N_FLAGS
        self._col_sums = N_FLAGS + N_LEDGER
        self.depth_blocks: list[DepthBlock]
        self.depth_blocks, col = metrics.make_depth_blocks(builder.boxes, cfg.spacing, W,
                                                           N_FLAGS + N_LEDGER + metrics.N_SUMS, dev)
        self._sums = wp.zeros((W, metrics.N_SUMS), dtype=wp.float64, device=dev)
        self._readout = wp.zeros((W, col), dtype=wp.float64, device=dev)
        self._mask = wp.zeros(W, dtype=wp.int32, device=dev)
        self._finish_step()
        out = self._read()
        for blk in self.depth_blocks:
            blk.initial_top = self._map_from(out, blk)
        self._initial_sums = out[:, self._col_sums:self._col_sums + metrics.N_SUMS].copy()

        # Device copies of the build state, so that reset() restores it without rebuilding or a host upload.
        self._initial_state = {name: wp.clone(getattr(self.state, name)) for name in RESTORED_FIELDS}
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

    @property
    def last_stages(self) -> tuple[str, ...]:
        """The stages the last substep launched (a scene launches only what it needs)."""
        return self.solver.last_stages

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
            wp.launch(worlds_mod.restore_worlds, self.n_particles,
                      inputs=[self._mask, self.model.particle_world] + [i0[k] for k in RESTORED_FIELDS],
                      outputs=[getattr(s, k) for k in RESTORED_FIELDS], device=self.device)
            wp.launch(worlds_mod.clear_world_rows, self.n_worlds, inputs=[self._mask],
                      outputs=[s.error_flags, s.ledger], device=self.device)
        self.emitters.reset(sel)
        if self.rigid is not None:
            if worlds is None:
                self._mask.fill_(1)
            self.rigid.reset(self._mask, self.model.particle_world, self._perm, sel)
        if self.config.fluid_dynamics:
            self.grid.build(self.model.particle_world, self.state.particle_x, self.state.particle_active,
                            self.state.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        self.world_time[sel] = 0.0
        self._last_emitter_heat[sel] = 0.0
        self._emitter_power[sel] = 0.0
        self._last_out = None

    # Snapshots --------------------------------------------------------------------------------------
    def snapshot(self) -> dict[str, np.ndarray]:
        """The whole simulation state as host arrays: every State array (positions, velocities, enthalpies,
        ledger, error flags, ...), the clocks and the emitters' poses and powers. :meth:`restore` puts it back
        into this simulation or another built from the same scene and config; ``np.savez`` stores it, so a long
        run can stop and go on later (``python -m benchmarks.extremes`` does this across device calls). Free rigid
        ice bodies (poses, momenta, which particle belongs to which body after splits) are included.
        """
        self._flush_heat_log()
        out = {f"state.{f.name}": getattr(self.state, f.name).numpy().copy() for f in dataclasses.fields(self.state)
               if isinstance(getattr(self.state, f.name), wp.array)}
        if self._perm is not None:  # particles were reordered by cell: the model's per-particle arrays moved too
            out.update({f"model.{k}": getattr(self.model, k).numpy().copy() for k in PARTICLE_MODEL_FIELDS})
            out["perm"] = self._perm.numpy().copy()
        out.update(time=np.float64(self.time), world_time=self.world_time.copy(),
                   n_substeps=np.int64(self.n_substeps), last_emitter_heat=self._last_emitter_heat.copy(),
                   emitter_power=self._emitter_power.copy(), **self.emitters.snapshot(),
                   n_particles=np.int64(self.n_particles), n_worlds=np.int64(self.n_worlds))
        if self.rigid is not None:
            out.update({f"rigid.{k}": v for k, v in self.rigid.snapshot().items()})
        out[SIGNATURE_KEY] = np.array(self.scene_signature)
        return out

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot` (a dict, or the ``np.load`` of its ``np.savez`` file) into this simulation.

        Everything is checked before anything is written (sim/snapshots.py): the scene signature (a snapshot of
        another scene, config or world count is refused), every array's shape and kind, finite floats, powers in
        [0, 1]. Raises ValueError naming what is wrong, and the simulation is then as it was."""
        if not hasattr(snap, "get"):
            raise ValueError(f"snapshot must be a dict of arrays (Simulation.snapshot) or its np.load, got "
                             f"{type(snap).__name__}")
        n, w = int(snap.get("n_particles", -1)), int(snap.get("n_worlds", -1))
        if (n, w) != (self.n_particles, self.n_worlds):
            raise ValueError(f"snapshot of {n} particles in {w} worlds does not fit this simulation "
                             f"({self.n_particles} particles in {self.n_worlds} worlds)")
        if "perm" in snap and self._perm is None:
            raise ValueError("snapshot of a reordered scene: set sort_interval on this simulation first")
        if (self.rigid is not None) != ("rigid.rigid" in snap):
            raise ValueError("snapshot and simulation differ in having free rigid ice")
        if ("perm" in snap) != (self._perm is not None):
            raise ValueError("snapshot and simulation differ in having reordered particles")
        a = check_snapshot(snap, self.snapshot(), self.scene_signature)
        if not (a["time"] >= 0.0 and (a["world_time"] >= 0.0).all() and a["n_substeps"] >= 0):
            raise ValueError("snapshot clocks must be >= 0 (time, world_time, n_substeps)")
        if not ((a["emit_pow"] >= 0.0) & (a["emit_pow"] <= 1.0)).all():
            raise ValueError("snapshot emitter powers (emit_pow) must lie in [0, 1]")
        # Checked: from here on nothing raises on the snapshot's account.
        for f in dataclasses.fields(self.state):
            arr = getattr(self.state, f.name)
            if isinstance(arr, wp.array):
                arr.assign(a[f"state.{f.name}"])
        if "perm" in snap:
            for k in PARTICLE_MODEL_FIELDS:
                getattr(self.model, k).assign(a[f"model.{k}"])
            self._perm.assign(a["perm"])
        self.time = float(a["time"])
        self.world_time[:] = a["world_time"]
        self.n_substeps = int(a["n_substeps"])
        self._last_emitter_heat[:] = a["last_emitter_heat"]
        self._emitter_power[:] = a["emitter_power"]
        self.emitters.restore(a)
        if self.rigid is not None:
            self.rigid.restore({k[6:]: a[k] for k in a if k.startswith("rigid.")})
        if self.config.fluid_dynamics:  # the list (and its skin reference positions) of the restored positions
            self.grid.build(self.model.particle_world, self.state.particle_x, self.state.particle_active,
                            self.state.error_flags, FLAG_NEIGHBOR_OVERFLOW)
        self._last_out = None

    # Control: n_emitters, set_emitter(s), emitter_state, _check_world come from sim.control.EmitterAccess

    # Stepping ---------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Largest stable substep [s] (from the stability limits times cfl)."""
        return self.limits.dt

    #: substeps per captured block graph (a step of n substeps replays it n // GRAPH_BLOCK times, then one graph of
    #: the remaining n % GRAPH_BLOCK substeps)
    GRAPH_BLOCK = 64
    #: Most substeps one step may take (a duration beyond it is refused: a typo such as 1e9 s would run for days)
    MAX_SUBSTEPS = 1_000_000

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
        if n_sub > self.MAX_SUBSTEPS:
            raise ValueError(f"duration {duration!r} s needs {n_sub:.3g} substeps of at most {self.limits.dt:.3g} s; "
                             f"one step takes at most {self.MAX_SUBSTEPS:,} (Simulation.MAX_SUBSTEPS): step in pieces")
        dt = duration / n_sub
        self.emitters.upload()
        q, r = divmod(n_sub, self.GRAPH_BLOCK)
        graphs = self._graphs_for(dt, q > 0, r) if self.use_graph else None
        done = 0
        with _deferred_interrupt() as interrupted:  # Ctrl-C takes effect between substeps, not inside one
            if graphs is None:
                for _ in range(n_sub):
                    self._substep(dt, reorder=self._wants_sort())
                    done += 1
                    if interrupted():
                        break
                self._finish_step()
            else:
                block, rest, finish = graphs
                for _ in range(q):
                    wp.capture_launch(block)
                    done += self.GRAPH_BLOCK
                    if interrupted():
                        break
                else:
                    if rest is not None:
                        wp.capture_launch(rest)
                        done += r
                if done == n_sub:
                    wp.capture_launch(finish)
                else:
                    self._finish_step()
            if done < n_sub:  # interrupted: book the substeps that ran, so that clocks and ledger match the state
                self._book(self._read(), done * dt, done)
                raise KeyboardInterrupt
        out = self._read()
        self._book(out, duration, n_sub)
        self._check_flags(out)
        if self.rigid is not None:
            self._split_bodies()
        return n_sub

    def _book(self, out: np.ndarray, duration: float, n_sub: int) -> None:
        """Clocks and emitter power after ``n_sub`` substeps covering ``duration`` [s] (read-back ``out``)."""
        self.time += duration
        self.world_time += duration
        self.n_substeps += n_sub
        heat_now = out[:, self._col_ledger]
        self._emitter_power = (heat_now - self._last_emitter_heat) / duration
        self._last_emitter_heat = heat_now.copy()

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
        arrays = [getattr(m, k) for k in PARTICLE_MODEL_FIELDS]
        arrays += [getattr(st, k) for k in PARTICLE_STATE_FIELDS]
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
        """One substep of the solver; ``reorder`` sorts the particles by cell first (sort_interval)."""
        self.solver.step(self.state, self.control, dt, self._reorder if reorder else None)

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

    def pressures(self, mechanical: bool = False) -> np.ndarray:
        """SPH pressures [Pa], (n,) in build order; empty for heat-only scenes.

        By default the equation-of-state pressure the solver uses (Eq 3, Eq 6 at interfaces). With
        ``mechanical=True`` water and ice add the virial of their cohesion pairs (sim/fluid.py
        ``mechanical_pressure``): cohesion holds the water in tension, which the equation-of-state pressure balances
        by reading higher under a free surface; the sum is the pressure a gauge reads, the one that is hydrostatic in
        still water (tests/test_fluid.py). The two agree where ``surface_tension`` is 0 and for air."""
        if not isinstance(mechanical, (bool, np.bool_)):
            raise TypeError(f"mechanical must be a bool, got {type(mechanical).__name__}")
        if not mechanical or self.state.particle_pressure.shape[0] == 0:
            return self._as_built(self.state.particle_pressure)
        cfg, m, s, g = self.config, self.model, self.state, self.solver.grid
        out = wp.empty_like(s.particle_pressure)
        wp.launch(fluid_mod.mechanical_pressure, m.n_particles,
                  inputs=[m.particle_mass, m.mat_rest_density, cfg.support_radius, cfg.surface_tension, g.length,
                          g.periodic, g.count, g.index, s.particle_x, s.particle_medium, s.particle_active,
                          s.particle_density, s.particle_pressure],
                  outputs=[out], device=self.device)
        return self._as_built(out)

    def bodies(self) -> np.ndarray:
        """Body id (box index; -1 for tank walls), (n,)."""
        return self._as_built(self.model.particle_body)

"""GPU throughput: particle-steps/s of the full multiphase substep against Warp's own SPH example.

For each particle count N (default 64k, 262k, 1M, 4M) this measures, on one device in one run:

* ``icecarve``: the full multiphase substep of the "paper" preset (neighbour search, density and pressure,
  heat transfer, emitters, phase change, forces, integration) on a scene of all media: a square tank whose
  lower part is water, an ice block standing in it, air filling the rest, two full-power emitters blowing
  at the ice, plus the two layers of tank-wall particles the builder adds. The spacing is chosen so the
  total particle count (walls included) is close to N. Timed through the public ``Simulation.step()``.
* ``warp_example``: the kernels of ``warp/examples/core/example_sph.py``, unmodified, with the constants
  its ``Example.__init__`` computes, one substep = hash-grid build + density + acceleration + bounds +
  kick + drift (``Example.step``), on a cube of N particles at spacing = half the smoothing length
  (about 30 neighbours). Timed with plain launches (row ``warp_example_nograph``) and, on CUDA, with one
  substep captured in a CUDA graph; the faster of the two is the ``warp_example`` row. Two choices the
  example does not make for us: its hash grid gets (cube side / h) + 1 cells of width h per axis (its own
  rule, block width / h, applied to this cube: no aliased cells), and by default its kernels get dt = 0
  (``--example-dt frozen``): at spacing h/2 the example's constants, tuned for spacing h, blow the lattice
  apart within ~10 substeps and the neighbour count collapses; with dt = 0 every kernel does the same
  work on a lattice that keeps its ~30 neighbours. ``--example-dt native`` keeps the example's 0.01 h.

Units: ``ms_per_substep`` is wall milliseconds per substep (device synchronised before and after the
timed loop); ``particle_steps_per_s`` = particles x substeps / wall seconds; ``mean_neighbors`` is the mean
number of other particles within the support radius (icecarve: its neighbour list over active particles,
walls included; example: counted with ``wp.hash_grid_query`` within the smoothing length). Per-pass times
(ms per substep) come from Warp's activity timing (``wp.timing_begin``) over a shorter window on CUDA;
CUB's radix sort is not seen by that API, so the wall time not covered by timed activities is reported
as its own pass. On CPU only the example's passes are timed (wall clock per stage: CPU launches are
synchronous).

Results (merged with earlier rows by implementation, particles and machine), written after every size so
a run cut off by a timeout keeps what it measured:

* benchmarks/results/gpu_throughput.csv: implementation, particles, mean_neighbors, machine,
  ms_per_substep, particle_steps_per_s, date
* benchmarks/results/gpu_throughput_passes.csv: implementation, particles, pass, ms_per_substep, machine, date
* benchmarks/results/gpu_throughput.md: table and the two targets (icecarve >= 2x the example's
  throughput at 1M particles; the ~260k-particle all-media scene at >= 1,000 substeps/s)

On a GPU machine, from the repository root (most of the time goes to kernel compilation and to building the 4M
scene on the host):

    timeout 900 python -m benchmarks.gpu_throughput --device cuda:0 --machine "$ICECARVE_MACHINE"

CPU smoke test (tiny, writes elsewhere):

    python -m benchmarks.gpu_throughput --device cpu --particles 4096 --substeps 5 --out /tmp/gt_smoke
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import gc
import importlib
import math
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import warp as wp

from agents.files import replacing, write_text
from benchmarks.common import build_icecarve, default_machine, kernel_key

RESULTS = Path(__file__).resolve().parent / "results"
wp.set_module_options({"enable_backward": False})  # nothing here is differentiated: no adjoint kernels
FIELDS = ["implementation", "particles", "mean_neighbors", "machine", "ms_per_substep", "particle_steps_per_s",
          "date"]
PASS_FIELDS = ["implementation", "particles", "pass", "ms_per_substep", "machine", "date"]
DEFAULT_SIZES = [65536, 262144, 1048576, 4194304]
#: The targets of the issue: throughput ratio at this size, substep rate of the paper-scale scene.
RATIO_SIZE, RATIO_TARGET = 1048576, 2.0
PAPER_SIZE, PAPER_TARGET = 262144, 1000.0
#: icecarve kernel -> pass of the substep (names the issue uses); unknown kernels keep their own name.
ICE_PASSES = {
    "compute_cell_keys": "neighbors", "find_cell_ranges": "neighbors", "build_neighbor_list": "neighbors",
    "gather_sorted_positions": "neighbors", "clear_cells": "neighbors", "count_build": "neighbors",
    "flag_displacement": "neighbors", "flush_heat_log": "ledger_sums",
    "compute_density_pressure": "density_pressure", "conduct_heat": "heat",
    "density_pressure_heat": "density_pressure+heat (fused)", "emit_into_air": "emitters",
    "surface_flux_heat": "emitters", "update_phase": "phase_change", "compute_accelerations": "forces",
    "pack_neighbor_view": "forces", "pack_density_view": "density_pressure+heat (fused)",
    "integrate_leapfrog": "integrate", "check_finite": "step_checks (once per step call)",
}
UNTIMED = "untimed (CUB radix sort, launch gaps, profiling overhead)"


# Helpers ---------------------------------------------------------------------------------------------
def _pass_name(result, mapping: dict[str, str], builtin: str) -> str:
    if result.filter == wp.TIMING_KERNEL:
        key = kernel_key(result.name)
        return mapping.get(key, key)
    if result.filter == wp.TIMING_KERNEL_BUILTIN:
        return builtin
    if result.filter == wp.TIMING_MEMSET:
        return "memset"
    if result.filter == wp.TIMING_MEMCPY:
        return "memcpy"
    if result.filter == wp.TIMING_GRAPH:
        return "cuda_graph (all passes)"
    return result.name


def profile_cuda(run, device, mapping: dict[str, str], builtin: str) -> dict[str, float]:
    """ms per substep of each pass of ``run()`` (which returns its substep count), by Warp's activity timing.

    Timing records events around every launch, which costs a little; that is why it runs in its own,
    shorter window and never in the throughput loop.
    """
    wp.synchronize_device(device)
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    t0 = time.perf_counter()
    try:
        k = run()
        wp.synchronize_device(device)
    finally:
        wall_ms = (time.perf_counter() - t0) * 1e3
        results = wp.timing_end()
    agg: dict[str, float] = defaultdict(float)
    for r in results:
        agg[_pass_name(r, mapping, builtin)] += r.elapsed
    timed = sum(agg.values())
    out = {p: v / k for p, v in sorted(agg.items(), key=lambda kv: -kv[1])}
    out[UNTIMED] = max(wall_ms - timed, 0.0) / k
    out["wall (profiled window)"] = wall_ms / k
    return out


def _free(device) -> None:
    gc.collect()
    try:
        wp.synchronize_device(device)
    except Exception:  # noqa: BLE001 - cleanup only; the failure itself is reported by the caller
        pass


def _is_oom(exc: BaseException) -> bool:
    msg = str(exc).lower()
    return isinstance(exc, MemoryError) or "alloc" in msg or "out of memory" in msg


# icecarve side ---------------------------------------------------------------------------------------
# The all-media scene is benchmarks.common.build_icecarve (the investigation tools in tools/ use it too).


def icecarve_neighbors(s) -> float:
    grid = getattr(s, "grid", None)
    active = s.active()
    if grid is not None and hasattr(grid, "count"):
        return float(grid.count.numpy()[active].mean())
    # No neighbour list exposed: count on the host for a subsample (same strict radius as the search).
    from scipy.spatial import cKDTree

    x = s.positions()[active]
    pick = np.random.default_rng(0).choice(len(x), min(len(x), 20000), replace=False)
    r = s.config.support_radius * (1.0 - 1e-6)
    return float(np.mean([len(c) - 1 for c in cKDTree(x).query_ball_point(x[pick], r)]))


def measure_icecarve(target: int, args, cuda: bool) -> tuple[dict, dict, list[str]]:
    """Returns (row values, passes, notes)."""
    t0 = time.perf_counter()
    s, desc = build_icecarve(target, args.device, args.preset, args.skin, args.lanes)
    if args.sort_interval:
        s.sort_interval = args.sort_interval  # reorder the arrays by cell every N substeps
    build_s = time.perf_counter() - t0
    notes = [desc, f"build {build_s:.1f} s"]
    chunk = min(args.chunk, args.substeps)
    # Every step() call has the same length: step() keeps its CUDA graphs per substep length, running the
    # first call of a length eagerly (loading the modules) and capturing on the second. Two untimed calls
    # therefore leave the timed calls pure replays. Its one read-out per call (flags, ledger, depth maps)
    # is part of the public API's cost, amortised over `chunk` substeps.
    t0 = time.perf_counter()
    for _ in range(2):
        s.step(chunk * s.dt)
    wp.synchronize_device(args.device)
    graph = getattr(s, "use_graph", None)
    notes.append(f"warm-up {time.perf_counter() - t0:.1f} s; stages {', '.join(getattr(s, 'last_stages', ()))}; "
                 f"use_graph {graph}" + (f" (graph_error: {s.graph_error})" if getattr(s, "graph_error", None)
                                         else ""))
    nb0 = icecarve_neighbors(s)
    n_calls = max(1, math.ceil(args.substeps / chunk))
    wp.synchronize_device(args.device)
    builds0 = int(s.grid.n_builds.numpy()[0])
    t0 = time.perf_counter()
    done = 0
    for _ in range(n_calls):
        done += s.step(chunk * s.dt)
    wp.synchronize_device(args.device)
    wall = time.perf_counter() - t0
    builds = int(s.grid.n_builds.numpy()[0]) - builds0
    nb1 = icecarve_neighbors(s)
    notes.append(f"{done} substeps in {n_calls} step() calls of {chunk}; list entries per particle {nb0:.1f} "
                 f"before, {nb1:.1f} after (neighbour skin {s.neighbor_skin:g} h); lists rebuilt in {builds} of {done} "
                 f"substeps; emitter heat so far {s.energy_ledger()['heat_emitter']:.3g} J")
    passes = {}
    if cuda and args.pass_substeps > 0:
        calls = max(1, math.ceil(args.pass_substeps / chunk))

        def run():
            return sum(s.step(chunk * s.dt) for _ in range(calls))

        try:
            passes = profile_cuda(run, args.device, ICE_PASSES, "neighbors (builtin kernels)")
            if graph and "cuda_graph (all passes)" in passes:
                # Inside a graph replay the timing API sees only the graph, not its kernels: the breakdown
                # comes from the same calls run eagerly (the public use_graph switch), the graph total stays.
                graph_total = {"cuda_graph replay (all passes)": passes["cuda_graph (all passes)"],
                               "wall (graph replay window)": passes["wall (profiled window)"]}
                s.use_graph = False
                try:
                    passes = {**profile_cuda(run, args.device, ICE_PASSES, "neighbors (builtin kernels)"),
                              **graph_total}
                finally:
                    s.use_graph = True
                notes.append("per-pass times from eager step() calls (use_graph off); the graph replay total "
                             "is its own line")
        except Exception as exc:  # noqa: BLE001 - the breakdown is optional; keep the throughput row
            notes.append(f"per-pass timing failed: {exc!r}")
    return dict(particles=s.n_particles, mean_neighbors=nb0, wall=wall, substeps=done), passes, notes


# Warp example side -----------------------------------------------------------------------------------
@wp.kernel
def count_neighbors(grid: wp.uint64, x: wp.array[wp.vec3], radius: float, out: wp.array[wp.int32]):
    """Other particles strictly within ``radius`` (the example's smoothing length)."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    xi = x[i]
    c = int(0)
    for j in wp.hash_grid_query(grid, xi, radius):
        if j != i:
            d = xi - x[j]
            if wp.dot(d, d) < radius * radius:
                c += 1
    out[i] = c


class ExampleSPH:
    """Warp's example_sph substep on a cube lattice at spacing h/2; kernels and constants from the example."""

    def __init__(self, target: int, device: str, dt_mode: str):
        import warp.examples.core.example_sph as ex

        self.ex = ex
        self.device = device
        # The constants exactly as the example's __init__ computes them (no stage: no renderer is made).
        with wp.ScopedDevice(device):
            ref = ex.Example(stage_path=None)
        self.h = float(ref.smoothing_length)
        self.isotropic_exp, self.base_density = float(ref.isotropic_exp), float(ref.base_density)
        self.gravity, self.damping = float(ref.gravity), float(ref.damping_coef)
        self.dn = float(ref.density_normalization)
        self.pn, self.vn = float(ref.pressure_normalization), float(ref.viscous_normalization)
        # dt: the example's 0.01 h is tuned for its spacing = h. At h/2 its pressure (far below base
        # density everywhere) blows the lattice apart within ~10 substeps and the neighbour count collapses,
        # which would time a different workload. "frozen" passes dt = 0: every kernel does the same work,
        # positions stay on the lattice. "native" keeps the example's dt (reports the neighbour drift).
        self.dt = float(ref.dt) if dt_mode == "native" else 0.0
        width, height, length = float(ref.width), float(ref.height), float(ref.length)
        del ref
        spacing = 0.5 * self.h
        m = max(2, round(target ** (1 / 3)))
        nz = max(1, round(target / (m * m)))
        side = max(m, nz) * spacing
        scale = max(1.0, 1.25 * side / min(width, height, length))  # the cube must fit the example's box
        self.width, self.height, self.length = width * scale, height * scale, length * scale
        idx = np.stack(np.meshgrid(np.arange(m), np.arange(m), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
        # Same tiny jitter as the example's initialize_particles (0.001 of the spacing).
        rng = np.random.default_rng(123)
        self.x0 = ((idx + 0.5) * spacing + 0.001 * spacing * rng.standard_normal(idx.shape)).astype(np.float32)
        self.n = n = len(self.x0)
        self.x = wp.array(self.x0, dtype=wp.vec3, device=device)
        self.v = wp.zeros(n, dtype=wp.vec3, device=device)
        self.rho = wp.zeros(n, dtype=float, device=device)
        self.a = wp.zeros(n, dtype=wp.vec3, device=device)
        self.count = wp.zeros(n, dtype=wp.int32, device=device)
        # The example sizes its grid as (particle block width) / h cells of width h (int(height / (4 h)) for
        # its 20-wide block); for this cube that is int(side / h) + 1 per axis, so no cells alias.
        self.grid_dims = [int(e * spacing / self.h) + 1 for e in (m, m, nz)]
        self.grid = wp.HashGrid(*self.grid_dims, device=device)
        self.stages = [("grid_build", self._grid), ("density", self._density), ("acceleration", self._accel),
                       ("bounds", self._bounds), ("kick", self._kick), ("drift", self._drift)]

    # The sequence of Example.step, one substep.
    def _grid(self):
        self.grid.build(self.x, self.h)

    def _density(self):
        wp.launch(self.ex.compute_density, dim=self.n, inputs=[self.grid.id, self.x, self.rho, self.dn, self.h],
                  device=self.device)

    def _accel(self):
        wp.launch(self.ex.get_acceleration, dim=self.n,
                  inputs=[self.grid.id, self.x, self.v, self.rho, self.a, self.isotropic_exp, self.base_density,
                          self.gravity, self.pn, self.vn, self.h], device=self.device)

    def _bounds(self):
        wp.launch(self.ex.apply_bounds, dim=self.n,
                  inputs=[self.x, self.v, self.damping, self.width, self.height, self.length], device=self.device)

    def _kick(self):
        wp.launch(self.ex.kick, dim=self.n, inputs=[self.v, self.a, self.dt], device=self.device)

    def _drift(self):
        wp.launch(self.ex.drift, dim=self.n, inputs=[self.x, self.v, self.dt], device=self.device)

    def substep(self):
        for _, f in self.stages:
            f()

    def reset(self):
        self.x.assign(self.x0)
        self.v.zero_()

    def mean_neighbors(self) -> float:
        self.grid.build(self.x, self.h)
        wp.launch(count_neighbors, dim=self.n, inputs=[self.grid.id, self.x, self.h, self.count], device=self.device)
        return float(self.count.numpy().mean())

    def finite(self) -> bool:
        return bool(np.isfinite(self.x.numpy()).all())


def measure_example(target: int, args, cuda: bool) -> tuple[dict, dict | None, dict, list[str]]:
    """Returns (plain row, graph row or None, passes, notes)."""
    e = ExampleSPH(target, args.device, args.example_dt)
    for _ in range(max(1, args.warmup)):
        e.substep()  # compiles the module and allocates the hash grid
    e.reset()
    wp.synchronize_device(args.device)
    nb0 = e.mean_neighbors()
    notes = [f"{e.n} particles, h {e.h}, spacing h/2, dt {e.dt:g} ({args.example_dt}), "
             f"hash grid {' x '.join(map(str, e.grid_dims))} cells of width h"]

    def timed(launch) -> float:
        e.reset()  # both variants start from the same lattice
        wp.synchronize_device(args.device)
        t0 = time.perf_counter()
        for _ in range(args.substeps):
            launch()
        wp.synchronize_device(args.device)
        return time.perf_counter() - t0

    wall_plain = timed(e.substep)
    nb_plain = e.mean_neighbors()
    plain = dict(particles=e.n, mean_neighbors=nb0, wall=wall_plain, substeps=args.substeps)
    graph = None
    nb_graph = float("nan")
    if cuda:
        try:
            with wp.ScopedCapture(device=args.device) as cap:
                e.substep()
            wp.capture_launch(cap.graph)  # first launch instantiates the graph
            wall_graph = timed(lambda: wp.capture_launch(cap.graph))
            nb_graph = e.mean_neighbors()
            graph = dict(particles=e.n, mean_neighbors=nb0, wall=wall_graph, substeps=args.substeps)
        except Exception as exc:  # noqa: BLE001 - report and keep the plain measurement
            notes.append(f"graph capture failed: {exc!r}")
    notes.append(f"neighbours {nb0:.1f} at start, {nb_plain:.1f} after the plain window"
                 + (f", {nb_graph:.1f} after the graph window" if graph else "")
                 + ("" if e.finite() else "; NON-FINITE positions at the end"))
    passes = {}
    if args.pass_substeps > 0:
        e.reset()
        if cuda:
            def run():
                for _ in range(args.pass_substeps):
                    e.substep()
                return args.pass_substeps

            mapping = {"compute_density": "density", "get_acceleration": "acceleration", "apply_bounds": "bounds",
                       "kick": "kick", "drift": "drift"}
            try:
                passes = profile_cuda(run, args.device, mapping, "grid_build (builtin kernels)")
            except Exception as exc:  # noqa: BLE001 - the breakdown is optional; keep the throughput rows
                notes.append(f"per-pass timing failed: {exc!r}")
            if graph:
                passes["cuda_graph (whole substep, timed loop)"] = 1e3 * graph["wall"] / graph["substeps"]
        else:
            # CPU launches are synchronous: wall time around each stage is that stage's time.
            acc = defaultdict(float)
            for _ in range(args.pass_substeps):
                for name, f in e.stages:
                    t0 = time.perf_counter()
                    f()
                    acc[name] += (time.perf_counter() - t0) * 1e3
            passes = {k: v / args.pass_substeps for k, v in acc.items()}
    return plain, graph, passes, notes


# Output ----------------------------------------------------------------------------------------------
def _merge(path: Path, fields: list[str], new: list[dict]) -> list[dict]:
    """Rows of ``path`` whose (implementation, particles, machine) are not in ``new``, then ``new``, sorted by
    machine, implementation and size (a stable sort: pass rows keep their slowest-first order)."""
    key = lambda r: (r["implementation"], str(r["particles"]), r["machine"])  # noqa: E731
    keys = {key(r) for r in new}
    old = []
    if path.exists():
        with path.open() as f:
            old = [r for r in csv.DictReader(f) if key(r) not in keys]
    rows = sorted(old + new, key=lambda r: (r["machine"], r["implementation"], int(r["particles"])))
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return rows


def _nearest(rows: list[dict], impl: str, machine: str, target: int) -> dict | None:
    """The row of an implementation closest to a target count (actual counts differ by a few %)."""
    sel = [r for r in rows if r["implementation"] == impl and r["machine"] == machine
           and abs(int(r["particles"]) - target) <= 0.15 * target]
    return min(sel, key=lambda r: abs(int(r["particles"]) - target), default=None)


#: the simulator's modules that hold kernels (each sets sim.kernels.MODULE_OPTIONS on itself)
SIM_KERNEL_MODULES = ("sim.emitters", "sim.fluid", "sim.heat", "sim.integrate", "sim.metrics", "sim.neighbors",
                      "sim.phase", "sim.rigid", "sim.shapes", "sim.surface", "sim.worlds")


def icecarve_label(args) -> str:
    """'icecarve' for the defaults, else e.g. 'icecarve_skin0.2_sort16' or 'icecarve_lanes32' (the variant's own
    rows)."""
    return ("icecarve" + (f"_skin{args.skin:g}" if args.skin is not None else "")
            + (f"_sort{args.sort_interval}" if args.sort_interval else "")
            + (f"_lanes{args.lanes}" if args.lanes is not None else "")
            + ("_gridstride" if args.grid_stride else ""))


def write_markdown(path: Path, rows: list[dict], pass_rows: list[dict], machine: str, notes: list[str],
                   args) -> None:
    md = ["# GPU throughput: icecarve multiphase substep vs Warp's example_sph", "",
          "Written by `python -m benchmarks.gpu_throughput` (method in its docstring). particle-steps/s = particles x "
          "substeps / wall s; ms per substep is wall time with the device synchronised around the timed loop.",
          "",
          "| implementation | particles | mean neighbours | machine | ms / substep | substeps / s | "
          "particle-steps / s | date |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ms = float(r["ms_per_substep"])
        md.append(f"| {r['implementation']} | {r['particles']} | {r['mean_neighbors']} | {r['machine']} | "
                  f"{r['ms_per_substep']} | {1e3 / ms:.1f} | {float(r['particle_steps_per_s']):.4g} | {r['date']} |")
    md += ["", "## Targets", "", "Per icecarve variant ('icecarve' = the defaults of the commit that wrote the row; "
           "'_skinS' = SimConfig.neighbor_skin S, '_sortN' = Simulation.sort_interval N, "
           "'_lanesL' = SimConfig.neighbor_lanes L, '_gridstride' = the simulator's kernels compiled with Warp's "
           "grid-stride loop, as before sim.kernels.MODULE_OPTIONS).", ""]
    for m, impl in sorted({(r["machine"], r["implementation"]) for r in rows
                           if r["implementation"].startswith("icecarve")}):
        ice, ex_ = _nearest(rows, impl, m, RATIO_SIZE), _nearest(rows, "warp_example", m, RATIO_SIZE)
        if ice and ex_:
            ratio = float(ice["particle_steps_per_s"]) / float(ex_["particle_steps_per_s"])
            verdict = "PASS" if ratio >= RATIO_TARGET else "FAIL"
            md.append(f"- {m}, {impl}: throughput / warp_example at ~1M particles ({ice['particles']} vs "
                      f"{ex_['particles']}) = **{ratio:.2f}x** (target >= {RATIO_TARGET:g}x): **{verdict}**")
        else:
            md.append(f"- {m}, {impl}: throughput ratio at ~1M particles: not measured (needs both rows near "
                      f"{RATIO_SIZE})")
        paper = _nearest(rows, impl, m, PAPER_SIZE)
        if paper:
            rate = 1e3 / float(paper["ms_per_substep"])
            verdict = "PASS" if rate >= PAPER_TARGET else "FAIL"
            md.append(f"- {m}, {impl}: paper-scale all-media scene ({paper['particles']} particles) at **{rate:.0f} "
                      f"substeps/s** (target >= {PAPER_TARGET:g}): **{verdict}**")
        else:
            md.append(f"- {m}, {impl}: paper-scale scene (~{PAPER_SIZE} particles): not measured")
        for target in sorted({int(r["particles"]) for r in rows if r["machine"] == m
                              and r["implementation"] == impl}):
            a, b = _nearest(rows, impl, m, target), _nearest(rows, "warp_example", m, target)
            if a and b:
                md.append(f"  - ratio at {a['particles']} / {b['particles']} particles: "
                          f"{float(a['particle_steps_per_s']) / float(b['particle_steps_per_s']):.2f}x")
    for m in sorted({r["machine"] for r in pass_rows}, key=lambda m: (m != machine, m)):
        sel = [r for r in pass_rows if r["machine"] == m]
        md += ["", f"## Per-pass times on {m} (ms per substep)", "",
               "Warp activity timing on CUDA (events around each launch, own window); CPU: wall time per "
               "example stage. The 'untimed' line is the window's wall time not covered by timed activities "
               "(CUB radix sort, launch gaps).", "",
               "| implementation | particles | pass | ms / substep | date |", "|---|---|---|---|---|"]
        md += [f"| {r['implementation']} | {r['particles']} | {r['pass']} | {r['ms_per_substep']} | {r['date']} |"
               for r in sel]
    if args is not None:
        md += ["", f"## Notes of the last run ({machine}, device {args.device}, {args.substeps} timed substeps per "
               f"size, example dt mode '{args.example_dt}')", ""]
        md += [f"- {n}" for n in notes]
    else:  # imported runs: their own notes sections, as written on the device
        md += notes
    write_text(path, "\n".join(md) + "\n")


def import_results(folders: list[str], out: Path) -> None:
    """Merge the CSVs that runs on another machine wrote into ``folders`` into ``out`` and rewrite the Markdown
    (per-pass tables of every machine; the imported runs' notes sections kept as they were written)."""
    rows, pass_rows, notes, machine = [], [], [], None
    for folder in map(Path, folders):
        with (folder / "gpu_throughput.csv").open() as f:
            new = list(csv.DictReader(f))
        rows += new
        machine = machine or new[-1]["machine"]
        if (folder / "gpu_throughput_passes.csv").exists():
            with (folder / "gpu_throughput_passes.csv").open() as f:
                pass_rows += list(csv.DictReader(f))
        text = (folder / "gpu_throughput.md").read_text() if (folder / "gpu_throughput.md").exists() else ""
        if "## Notes of the last run" in text:
            notes += ["", "## Notes of the last run" + text.split("## Notes of the last run", 1)[1].rstrip()]
    all_rows = _merge(out / "gpu_throughput.csv", FIELDS, rows)
    all_pass = _merge(out / "gpu_throughput_passes.csv", PASS_FIELDS, pass_rows)
    write_markdown(out / "gpu_throughput.md", all_rows, all_pass, machine, notes, None)
    print(f"merged {len(rows)} rows and {len(pass_rows)} pass rows from {', '.join(folders)} into {out}")


def main() -> None:
    wp.init()
    cuda_default = "cuda:0" if wp.is_cuda_available() else "cpu"
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gpu_throughput", description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=cuda_default, help=f"Warp device (default {cuda_default})")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE"),
                    help="machine label (default: $ICECARVE_MACHINE or the device name)")
    ap.add_argument("--particles", type=int, nargs="+", default=DEFAULT_SIZES, help="target particle counts")
    ap.add_argument("--substeps", type=int, default=None, help="timed substeps per size (default 256 GPU, 10 CPU)")
    ap.add_argument("--chunk", type=int, default=64,
                    help="icecarve substeps per step() call (default 64 = the solver's graph block)")
    ap.add_argument("--warmup", type=int, default=3,
                    help="untimed example substeps before timing (icecarve: two untimed step() calls)")
    ap.add_argument("--pass-substeps", type=int, default=None,
                    help="substeps of the per-pass profiling window (default 64 GPU, 3 CPU; 0 = none)")
    ap.add_argument("--preset", default="paper", help="icecarve preset (default: the full model, 'paper')")
    ap.add_argument("--example-dt", choices=["frozen", "native"], default="frozen",
                    help="example dt: 0 to keep its lattice and ~30 neighbours (default) or its own 0.01 h")
    ap.add_argument("--out", default=str(RESULTS), help="output folder")
    ap.add_argument("--skip-example", action="store_true", help="do not run Warp's example")
    ap.add_argument("--sort-interval", type=int, default=0,
                    help="icecarve: reorder particles by cell every N substeps (Simulation.sort_interval; 0 = off)")
    ap.add_argument("--skin", type=float, default=None,
                    help="icecarve: Verlet skin of the neighbour list, fraction of h (SimConfig.neighbor_skin; "
                         "default: the config's, 0.1 on CUDA)")
    ap.add_argument("--lanes", type=int, default=None,
                    help="icecarve: threads per particle of the fluid passes (SimConfig.neighbor_lanes; default: the "
                         "config's, by scene size on CUDA)")
    ap.add_argument("--grid-stride", action="store_true",
                    help="icecarve: compile the simulator's kernels with Warp's grid-stride loop (its default, which "
                         "sim.kernels.MODULE_OPTIONS turns off), to compare the launches in one run")
    ap.add_argument("--skip-icecarve", action="store_true", help="do not run the icecarve substep")
    ap.add_argument("--import-results", nargs="+", metavar="DIR", default=None,
                    help="measure nothing: merge the CSVs a run elsewhere wrote into DIR(s) into --out, rewrite the md")
    args = ap.parse_args()
    if args.import_results:
        import_results(args.import_results, Path(args.out))
        return
    if args.grid_stride:
        for name in SIM_KERNEL_MODULES:
            wp.set_module_options({"default_grid_stride": True}, importlib.import_module(name))
    device = wp.get_device(args.device)
    args.device = str(device)
    cuda = device.is_cuda
    args.substeps = args.substeps or (256 if cuda else 10)
    args.pass_substeps = (64 if cuda else 3) if args.pass_substeps is None else args.pass_substeps
    machine = args.machine or default_machine(args.device)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    today = dt.date.today().isoformat()
    print(f"gpu_throughput on {args.device} ({device.name}), machine {machine}, {args.substeps} substeps per size",
          flush=True)

    rows, pass_rows, notes = [], [], []

    def record(impl: str, r: dict, passes: dict | None) -> None:
        ms = 1e3 * r["wall"] / r["substeps"]
        rows.append(dict(implementation=impl, particles=r["particles"], mean_neighbors=f"{r['mean_neighbors']:.2f}",
                         machine=machine, ms_per_substep=f"{ms:.4f}",
                         particle_steps_per_s=f"{r['particles'] * r['substeps'] / r['wall']:.4g}", date=today))
        for p, v in (passes or {}).items():
            pass_rows.append(dict(implementation=impl, particles=r["particles"], machine=machine, date=today,
                                  ms_per_substep=f"{v:.4f}", **{"pass": p}))
        print(f"  {impl:22s} {r['particles']:9d} particles  {r['mean_neighbors']:5.1f} neighbours  "
              f"{ms:9.3f} ms/substep  {r['particles'] * r['substeps'] / r['wall']:.3e} particle-steps/s", flush=True)

    def flush() -> None:
        all_rows = _merge(out / "gpu_throughput.csv", FIELDS, rows)
        all_pass = _merge(out / "gpu_throughput_passes.csv", PASS_FIELDS, pass_rows)
        write_markdown(out / "gpu_throughput.md", all_rows, all_pass, machine, notes, args)

    for target in args.particles:
        print(f"[{target} particles]", flush=True)
        jobs = ([] if args.skip_icecarve else ["icecarve"]) + ([] if args.skip_example else ["warp_example"])
        for job in jobs:
            t0 = time.perf_counter()
            try:
                if job == "icecarve":
                    r, passes, n = measure_icecarve(target, args, cuda)
                    record(icecarve_label(args), r, passes)
                else:
                    plain, graph, passes, n = measure_example(target, args, cuda)
                    best = graph if graph and graph["wall"] < plain["wall"] else plain
                    n.append(f"warp_example row = {'graph-captured' if best is graph else 'plain launches'}")
                    if graph:
                        record("warp_example_nograph", plain, None)
                    record("warp_example", best, passes)
                notes.extend(f"{job} @ {target}: {x}" for x in n)
            except Exception as exc:  # noqa: BLE001 - e.g. out of memory at 4M: report it, go on
                what = "out of memory" if _is_oom(exc) else "failed"
                msg = f"{job} @ {target}: {what}: {type(exc).__name__}: {(str(exc).splitlines() or [''])[0][:300]}"
                print(f"  {msg}", flush=True)
                notes.append(msg)
            _free(args.device)
            print(f"  ({job} took {time.perf_counter() - t0:.1f} s)", flush=True)
            flush()  # after every measurement, so a run cut off by a timeout keeps what it measured
    flush()
    print(f"wrote {out / 'gpu_throughput.csv'}, {out / 'gpu_throughput_passes.csv'}, {out / 'gpu_throughput.md'}",
          flush=True)


if __name__ == "__main__":
    main()

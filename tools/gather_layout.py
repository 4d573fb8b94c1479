"""Does packing what the neighbour passes read of each neighbour pay, and how should they be compiled? (an experiment)

The forces pass (``sim/fluid.py`` ``compute_accelerations``; its share of the substep is in
benchmarks/results/gpu_throughput_passes.csv) used to read, for every neighbour j, seven per-particle arrays: x,
active and medium, then mass, density, pressure and v (fluids) or boundary volume and wall velocity (walls); on a GPU
each is a separate cache sector per neighbour. It now reads three arrays that ``pack_neighbor_view`` writes once per
substep in one streaming pass:

    view_x[j] = (x_j, medium_j + 4 active_j)      (the code is exact in float32)
    view_u[j] = (v_j, p_j)                        walls: (wall velocity, boundary volume)
    view_m[j] = (m_j, rho_j, mu_j, sqrt(k_j))      j's medium's viscosity and stiffness: no table look-ups

The density and heat pass reads a packed view too (two arrays instead of eight). On an NVIDIA H200 at 1M particles
the packed passes took 0.623 and 0.533 ms (+0.030 and 0.024 ms packing) against 0.826 and 0.941 ms for the
seven- and eight-array passes they replaced (benchmarks/results/gather_layout.csv); those copies, kept here as
baselines until a GPU had timed them, are deleted (git history has them). This script times the packed passes and
the packing kernels (Warp activity timing on CUDA, wall time on the CPU); on a GPU machine ``python -m
benchmarks.gpu_verify`` runs it (stage ``passes``).

It also times the packed passes compiled other ways from the same source (``launch_variants``): with Warp's
grid-stride loop, as they were before ``sim.kernels.MODULE_OPTIONS`` made the launches lean, lean without the
64-register cap that both carry (``benchmarks/results/kernel_resources.md`` says what the cap does to their registers
and spills), and lean with at most R registers per thread (``--max-registers``); each must give the simulator's
results bit for bit.

    python -m tools.gather_layout --device cuda:0 --particles 262144 1048576 --out benchmarks/results

Writes gather_layout.csv under --out: particles, variant, ms_per_pass, machine, date, and a row per bit-for-bit check
(1.0 = identical).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
from pathlib import Path

import numpy as np
import warp as wp

from benchmarks.common import build_icecarve, default_machine, kernel_times
from sim.fluid import (
    compute_accelerations,
    density_pressure_heat,
    pack_density_view,
    pack_neighbor_view,
)

wp.set_module_options({"enable_backward": False})  # nothing here is differentiated: no adjoint kernels
FIELDS = ["particles", "variant", "ms_per_pass", "machine", "date"]


def launch_variants(kernel, max_registers: list[int]) -> list[tuple[str, wp.Kernel]]:
    """The simulator's ``kernel`` compiled other ways (same source, same arguments): with Warp's grid-stride loop
    (the launch before sim.kernels.MODULE_OPTIONS made it lean), lean with no register cap, and lean with at most R
    registers per thread for each R of ``max_registers`` (CUDA's __maxnreg__; what does not fit spills to local
    memory). The simulator's own kernel may carry a cap already (density_pressure_heat: 64)."""
    out = [("grid-stride launch (Warp's default)", wp.kernel(kernel.func, module="unique", enable_backward=False,
                                                             grid_stride=True)),
           ("no register cap", wp.kernel(kernel.func, module="unique", enable_backward=False, grid_stride=False))]
    for r in max_registers:
        out.append((f"at most {r} registers", wp.kernel(kernel.func, module="unique", enable_backward=False,
                                                        grid_stride=False, cuda_max_registers=r)))
    return out


def measure(target: int, args, cuda: bool, machine: str) -> list[dict]:
    """Rows of gather_layout.csv for the all-media scene of about ``target`` particles."""
    rows = []
    s, desc = build_icecarve(target, args.device, "paper", lanes=args.lanes)
    s.step(args.warm_substeps * s.dt)
    print(f"{target}: {desc}", flush=True)
    cfg, m, st, g, sv, dev = s.config, s.model, s.state, s.grid, s.solver, args.device
    n, lanes = m.n_particles, s.neighbor_lanes
    block = lanes if lanes > 1 else 256
    common = [cfg.artificial_viscosity, cfg.surface_tension, cfg.support_radius, g.length, g.periodic,
              g.count, g.index]
    phys = [sv.gravity, int(cfg.convection), cfg.convection_theta, cfg.buoyancy_sigma, cfg.buoyancy_t_max,
            cfg.ambient_temperature]
    new = wp.zeros(n, dtype=wp.vec3, device=dev)

    def pack():  # the simulator's own arrays and launches (Solver.forces_pass)
        wp.launch(pack_neighbor_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_wall_velocity, m.mat_viscosity,
                          m.mat_stiffness, st.particle_x, st.particle_v, st.particle_medium, st.particle_active,
                          st.particle_density, st.particle_pressure], outputs=[sv.view_x, sv.view_u, sv.view_m],
                  device=dev)

    def packed():
        wp.launch(compute_accelerations, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness, *phys,
                          *common, st.particle_x, st.particle_v, st.particle_temperature, st.particle_medium,
                          st.particle_active, st.particle_density, st.particle_pressure, sv.view_x, sv.view_u,
                          sv.view_m, lanes],
                  outputs=[new], device=dev)

    res = {"forces: pack kernel": kernel_times(pack, args.reps, cuda),
           "forces: packed pass (sim.fluid.compute_accelerations)": kernel_times(packed, args.reps, cuda)}
    a_new = new.numpy()
    same = {}
    alt = wp.zeros(n, dtype=wp.vec3, device=dev)
    for label, kern in launch_variants(compute_accelerations, args.max_registers):
        def forces_variant(kern=kern):
            wp.launch(kern, (n, lanes), block_dim=block,
                      inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness, *phys,
                              *common, st.particle_x, st.particle_v, st.particle_temperature, st.particle_medium,
                              st.particle_active, st.particle_density, st.particle_pressure, sv.view_x, sv.view_u,
                              sv.view_m, lanes],
                      outputs=[alt], device=dev)
        res[f"forces: packed pass, {label}"] = kernel_times(forces_variant, args.reps, cuda)
        same[f"forces, {label}"] = np.array_equal(alt.numpy(), a_new)

    # The density, pressure and heat pass: outputs to scratch copies (the pass updates enthalpy in place, so each
    # variant starts from the same enthalpy; the heat log gets the same additions in both).
    heat_form = sv.heat_form  # the code the Solver computed from cfg.heat_form (sim.heat.HEAT_FORM_*)
    head = [m.particle_mass, m.mat_rest_density, m.mat_stiffness, m.mat_conductivity, m.particle_body,
            m.particle_world, m.particle_fixed, m.particle_fixed_enthalpy, m.particle_boundary_volume,
            int(cfg.convection), cfg.convection_theta, int(cfg.interface_pressure), cfg.support_radius, heat_form,
            cfg.heat_support_radius, cfg.wall_heat_transfer, cfg.ambient_temperature, sv.tank_lo, sv.tank_hi,
            g.length, g.periodic, s.dt, g.count, g.index, lanes, st.particle_x, st.particle_temperature,
            st.particle_volume, st.particle_medium, st.particle_active]
    h0 = wp.clone(st.particle_enthalpy)
    outs = {k: [wp.zeros_like(st.particle_density), wp.zeros_like(st.particle_pressure),
                wp.zeros_like(st.particle_interface), wp.clone(h0), wp.zeros_like(st.particle_heat_log),
                wp.zeros_like(st.error_flags)] for k in ("new",)}

    def pack_density():
        wp.launch(pack_density_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_body, m.mat_conductivity,
                          st.particle_x, st.particle_temperature, st.particle_volume, st.particle_medium,
                          st.particle_active], outputs=[sv.view_x, sv.view_u], device=dev)

    def density_packed():
        wp.launch(density_pressure_heat, (n, lanes), block_dim=block, inputs=head + [sv.view_x, sv.view_u],
                  outputs=outs["new"], device=dev)

    res["density+heat: pack kernel"] = kernel_times(pack_density, args.reps, cuda)
    res["density+heat: packed pass (sim.fluid.density_pressure_heat)"] = kernel_times(density_packed, args.reps, cuda)
    variants = launch_variants(density_pressure_heat, args.max_registers)
    for label, kern in variants:
        outs[label] = [wp.zeros_like(a) for a in outs["new"]]

        def density_variant(kern=kern, label=label):
            wp.launch(kern, (n, lanes), block_dim=block, inputs=head + [sv.view_x, sv.view_u], outputs=outs[label],
                      device=dev)
        res[f"density+heat: packed pass, {label}"] = kernel_times(density_variant, args.reps, cuda)
    for k in outs:  # one more pass each from the same enthalpy, to compare
        outs[k][3].assign(h0)
        outs[k][4].zero_()
    pack_density()
    density_packed()
    for label, kern in variants:
        wp.launch(kern, (n, lanes), block_dim=block, inputs=head + [sv.view_x, sv.view_u], outputs=outs[label],
                  device=dev)
        same[f"density+heat, {label}"] = all(np.array_equal(a.numpy(), b.numpy())
                                             for a, b in zip(outs[label], outs["new"], strict=True))
    date = dt.date.today().isoformat()
    for variant, t in res.items():
        ms = sum(v for k, v in t.items() if not k.startswith("wall")) if cuda else t["wall"]
        print(f"  {variant:62s} {ms:8.4f} ms", flush=True)
        rows.append(dict(particles=n, variant=variant, ms_per_pass=f"{ms:.4f}", machine=machine, date=date))
    for k, v in same.items():
        what = f"{k} == the simulator's pass (bit for bit)"
        rows.append(dict(particles=n, variant=what, ms_per_pass=float(v), machine=machine, date=date))
        if not v:
            print(f"  {k}: DIFFER", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m tools.gather_layout", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--particles", type=int, nargs="+", default=[262144, 1048576])
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--warm-substeps", type=int, default=20,
                    help="substeps run first, so that densities, pressures and velocities are not the lattice's")
    ap.add_argument("--lanes", type=int, default=None, help="SimConfig.neighbor_lanes (default: the device's)")
    ap.add_argument("--max-registers", type=int, nargs="*", default=[],
                    help="also time the packed passes compiled with at most this many registers per thread (their "
                         "own cap is 64; they are always timed without one too)")
    ap.add_argument("--machine", default=None)
    ap.add_argument("--out", default=None, help="folder for gather_layout.csv (default: print only)")
    args = ap.parse_args()
    if args.lanes and args.lanes > 1:
        wp.config.enable_cpu_blocks = True  # split loops on the CPU run as Warp's cooperative CPU blocks
    wp.init()
    cuda = wp.get_device(args.device).is_cuda
    machine = args.machine or default_machine(args.device)
    rows = [r for target in args.particles for r in measure(target, args, cuda, machine)]
    if args.out:
        path = Path(args.out) / "gather_layout.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        old = []
        if path.exists():
            with path.open() as f:
                keys = {(str(r["particles"]), r["variant"], r["machine"]) for r in rows}
                old = [r for r in csv.DictReader(f) if (r["particles"], r["variant"], r["machine"]) not in keys]
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(old + rows)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

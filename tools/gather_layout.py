"""Does packing what the neighbour passes read of each neighbour pay, and how should they be compiled? (an experiment)

The forces pass (``sim/fluid.py`` ``compute_accelerations``; its share of the substep is in
benchmarks/results/gpu_throughput_passes.csv) used to read, for every neighbour j, seven per-particle arrays: x,
active and medium, then mass, density, pressure and v (fluids) or boundary volume and wall velocity (walls); on a GPU
each is a separate cache sector per neighbour. It now reads three arrays that ``pack_neighbor_view`` writes once per
substep in one streaming pass:

    view_x[j] = (x_j, medium_j + 4 active_j)      (the code is exact in float32)
    view_u[j] = (v_j, p_j)                        walls: (wall velocity, boundary volume)
    view_m[j] = (m_j, rho_j, mu_j, sqrt(k_j))      j's medium's viscosity and stiffness: no table look-ups

This script runs the simulator's packed pass and, for comparison, the seven-array pass it replaced (kept here
line for line), checks that both give the same accelerations (bit for bit: the same arithmetic in the same
order) and times both and the packing kernel (Warp activity timing on CUDA, wall time on the CPU); on a GPU
machine ``bash benchmarks/gpu_run.sh`` runs it in several modes (``tests-views-env`` at 262k and 1M particles). The
density and heat pass reads a packed view too (two arrays instead of eight), compared the same way.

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
from sim.air import buoyancy_acceleration
from sim.fluid import (
    AIR,
    SOLID,
    WATER,
    artificial_viscosity_term,
    compute_accelerations,
    density_pressure_heat,
    eos_pressure,
    interface_pressure,
    lane_sum,
    lane_sum_vec3,
    pack_density_view,
    pack_neighbor_view,
    pair_density_weight,
    pair_pressure_acceleration,
    rest_density,
    viscous_acceleration,
)
from sim.heat import WALL_BODY, finish_heat, pair_heat_flow
from sim.kernels import cohesion_c, cubic_grad, cubic_w
from sim.neighbors import min_image

wp.set_module_options({"enable_backward": False})  # nothing here is differentiated: no adjoint kernels
FIELDS = ["particles", "variant", "ms_per_pass", "machine", "date"]


@wp.kernel
def accelerations_seven_arrays(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    mat_viscosity: wp.array[float],
    mat_stiffness: wp.array[float],
    wall_velocity: wp.array[wp.vec3],
    gravity: wp.vec3,
    convection: int,
    theta: float,
    sigma: float,
    t_max: float,
    t_amb: float,
    art_visc: float,
    gamma: float,
    h: float,
    length: wp.vec3,
    periodic: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    # State in:
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    temperature: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    density: wp.array[float],
    pressure: wp.array[float],
    volume: wp.array[float],
    lanes: int,
    # Out:
    accel: wp.array[wp.vec3],
):
    """``sim.fluid.compute_accelerations`` as it was before the packed view: neighbour j read from seven arrays."""
    i, lane = wp.tid()
    mi = medium[i]
    if active[i] == 0 or (mi != WATER and mi != AIR):
        if lane == 0:
            accel[i] = wp.vec3(0.0)
        return
    xi = x[i]
    vi = v[i]
    rho_i = density[i]
    p_i = pressure[i]
    m_i = mass[i]
    mu_i = mat_viscosity[mi]
    rho0_i = rest_density(mi, temperature[i], mat_rest_density, convection, theta)
    c_i = wp.sqrt(mat_stiffness[mi])
    a = wp.vec3(0.0)
    if lane == 0:
        a = gravity
    for n in range(lane, nbr_count[i], lanes):
        j = nbr_index[n, i]
        d = min_image(xi - x[j], length, periodic)
        r = wp.length(d)
        if r >= h or active[j] == 0:  # lists with a Verlet skin hold pairs up to h (1 + skin)
            continue
        mj = medium[j]
        if mj == SOLID:
            vb = volume[j]
            # Akinci 2012: -(p_i / rho_i^2) Psi_b grad W, the derivative of i's own energy (the boundary has
            # none), so it matches the pair force above; push only (no suction from walls). The fluid layer
            # on a wall therefore rests at up to ~2x the local hydrostatic pressure (0.03 % denser). A mirrored
            # pair, 2 p_i / rho_i^2, is no energy gradient and kept a still column at 3x the rms speed.
            a += cubic_grad(d, h) * (-wp.max(p_i, 0.0) * rho0_i * vb / (rho_i * rho_i))
            # Mirror image of i across the solid surface: velocity 2 U_w - v_i (no-slip on the surface).
            u_ji = 2.0 * (wall_velocity[j] - vi)
            a += viscous_acceleration(r, rho_i, mu_i, mu_i, u_ji, rho0_i * vb / rho_i, h)
            m_j = rho0_i * vb
            rho_j = rho_i
            c_j = c_i
        else:
            vj = mass[j] / density[j]
            a += pair_pressure_acceleration(d, h, mi, mj, m_i, mass[j], rho_i, density[j], p_i, pressure[j],
                                            mat_rest_density)
            u_ji = v[j] - vi
            a += viscous_acceleration(r, rho_i, mu_i, mat_viscosity[mj], u_ji, vj, h)
            m_j = mass[j]
            rho_j = density[j]
            c_j = wp.sqrt(mat_stiffness[mj])
            if gamma > 0.0 and mi == WATER and mj == WATER and r > 0.0:
                kij = 2.0 * rho0_i / (rho_i + rho_j)
                a -= d * (gamma * kij * m_j * cohesion_c(r, h) / r)
        if art_visc > 0.0:
            a -= artificial_viscosity_term(d, r, u_ji, art_visc, h, c_i, c_j, rho_i, rho_j, m_j)
    if lanes > 1:
        a = lane_sum_vec3(a)
        if lane != 0:
            return
    if mi == AIR and convection != 0:
        a += wp.vec3(0.0, 0.0, buoyancy_acceleration(temperature[i], t_amb, t_max, sigma))
    accel[i] = a


@wp.kernel
def density_heat_eight_arrays(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    mat_stiffness: wp.array[float],
    mat_conductivity: wp.array[float],
    body: wp.array[wp.int32],
    world: wp.array[wp.int32],
    fixed: wp.array[wp.int32],
    fixed_enthalpy: wp.array[float],
    boundary_volume: wp.array[float],
    convection: int,
    theta: float,
    eq6: int,
    h: float,
    heat_form: int,
    h_heat: float,
    wall_coeff: float,
    t_amb: float,
    tank_lo: wp.vec3,
    tank_hi: wp.vec3,
    length: wp.vec3,
    periodic: wp.vec3,
    dt: float,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    lanes: int,
    # State in:
    x: wp.array[wp.vec3],
    temperature: wp.array[float],
    volume: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    # State out (own slot):
    density: wp.array[float],
    pressure: wp.array[float],
    interface: wp.array[wp.int32],
    enthalpy: wp.array[float],
    heat_log: wp.array2d[wp.float64],
    error_flags: wp.array2d[wp.int32],
):
    """``sim.fluid.density_pressure_heat`` as it was before its packed view: neighbour j read from eight arrays."""
    i, lane = wp.tid()
    mi = medium[i]
    if active[i] == 0:
        return
    do_rho = mi != SOLID
    do_heat = body[i] != WALL_BODY
    if not do_rho and not do_heat:
        return
    xi = x[i]
    ti = temperature[i]
    vi = volume[i]
    ki = mat_conductivity[mi]
    rho0 = rest_density(mi, ti, mat_rest_density, convection, theta)
    rho = float(0.0)
    if lane == 0:  # the self term, carried by lane 0 (the plain loop's order of additions, bit for bit)
        rho = mass[i] * cubic_w(0.0, h)
    on_interface = int(0)
    q = float(0.0)
    for n in range(lane, nbr_count[i], lanes):
        j = nbr_index[n, i]
        if active[j] == 0:
            continue
        d = min_image(xi - x[j], length, periodic)
        r = wp.length(d)
        mj = medium[j]
        if do_heat and body[j] != WALL_BODY:
            q += pair_heat_flow(d, r, heat_form, h_heat, vi, volume[j], ki, mat_conductivity[mj], ti,
                                temperature[j])
        if do_rho:
            if r >= h:  # lists with a Verlet skin hold pairs up to h (1 + skin)
                continue
            if mj == SOLID:
                rho += rho0 * boundary_volume[j] * cubic_w(r, h)
            else:
                # Air sums a number density (sim/air.py): heavy neighbours do not inflate it.
                rho += pair_density_weight(mi, mj, mass[i], mass[j], rho0, mat_rest_density) * cubic_w(r, h)
                if mj != mi:
                    on_interface = 1
    if lanes > 1:
        rho = lane_sum(rho)
        q = lane_sum(q)
        on_interface = wp.tile_max(wp.tile(on_interface))[0]
        if lane != 0:
            return
    if do_rho:
        density[i] = rho
        interface[i] = on_interface
        k = mat_stiffness[mi]
        if (on_interface != 0 and eq6 != 0) or mi == WATER:
            pressure[i] = interface_pressure(rho, rho0, k)
        else:
            pressure[i] = eos_pressure(rho, rho0, k)
    if do_heat:
        finish_heat(i, q, xi, vi, ti, mi, world[i], dt, h, wall_coeff, t_amb, tank_lo, tank_hi, periodic, fixed,
                    fixed_enthalpy, enthalpy, heat_log, error_flags)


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
    old = wp.zeros(n, dtype=wp.vec3, device=dev)
    new = wp.zeros(n, dtype=wp.vec3, device=dev)

    def seven_arrays():
        wp.launch(accelerations_seven_arrays, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                          m.particle_wall_velocity, *phys, *common, st.particle_x, st.particle_v,
                          st.particle_temperature, st.particle_medium, st.particle_active, st.particle_density,
                          st.particle_pressure, m.particle_boundary_volume, lanes],
                  outputs=[old], device=dev)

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

    res = {"forces: seven-array pass (before)": kernel_times(seven_arrays, args.reps, cuda),
           "forces: pack kernel": kernel_times(pack, args.reps, cuda),
           "forces: packed pass (sim.fluid.compute_accelerations)": kernel_times(packed, args.reps, cuda)}
    a_old, a_new = old.numpy(), new.numpy()
    same = {"forces": np.array_equal(a_old, a_new)}
    print(f"  accelerations {'identical' if same['forces'] else 'DIFFER'} (max |diff| "
          f"{np.abs(a_old - a_new).max():.3g}, max |a| {np.abs(a_old).max():.3g} m/s^2, {lanes} lane(s))", flush=True)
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
                wp.zeros_like(st.error_flags)] for k in ("old", "new")}

    def density_eight_arrays():
        wp.launch(density_heat_eight_arrays, (n, lanes), block_dim=block, inputs=head, outputs=outs["old"],
                  device=dev)

    def pack_density():
        wp.launch(pack_density_view, n,
                  inputs=[m.particle_mass, m.particle_boundary_volume, m.particle_body, m.mat_conductivity,
                          st.particle_x, st.particle_temperature, st.particle_volume, st.particle_medium,
                          st.particle_active], outputs=[sv.view_x, sv.view_u], device=dev)

    def density_packed():
        wp.launch(density_pressure_heat, (n, lanes), block_dim=block, inputs=head + [sv.view_x, sv.view_u],
                  outputs=outs["new"], device=dev)

    res["density+heat: eight-array pass (before)"] = kernel_times(density_eight_arrays, args.reps, cuda)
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
    density_eight_arrays()
    pack_density()
    density_packed()
    for label, kern in variants:
        wp.launch(kern, (n, lanes), block_dim=block, inputs=head + [sv.view_x, sv.view_u], outputs=outs[label],
                  device=dev)
        same[f"density+heat, {label}"] = all(np.array_equal(a.numpy(), b.numpy())
                                             for a, b in zip(outs[label], outs["new"], strict=True))
    same["density+heat"] = all(np.array_equal(a.numpy(), b.numpy()) for a, b in zip(outs["old"], outs["new"],
                                                                                       strict=True))
    rho = outs["old"][0].numpy()
    print(f"  density, pressure, enthalpy, heat log {'identical' if same['density+heat'] else 'DIFFER'} "
          f"(density {rho.min():.4g}..{rho.max():.4g} kg/m^3)", flush=True)
    date = dt.date.today().isoformat()
    for variant, t in res.items():
        ms = sum(v for k, v in t.items() if not k.startswith("wall")) if cuda else t["wall"]
        print(f"  {variant:62s} {ms:8.4f} ms", flush=True)
        rows.append(dict(particles=n, variant=variant, ms_per_pass=f"{ms:.4f}", machine=machine, date=date))
    for k, v in same.items():
        what = f"{k}: packed == before (bit for bit)" if ", " not in k else f"{k} == the simulator's pass (bit for bit)"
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

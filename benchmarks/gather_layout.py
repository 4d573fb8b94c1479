"""Would packing what the forces pass reads of each neighbour into three arrays pay? (an experiment, not a test)

The forces pass (``sim/fluid.py`` ``compute_accelerations``, 1.01 ms of the 2.42 ms substep at 1M particles on an
H100) reads, for every neighbour j, seven per-particle arrays: x, active and medium, then mass, density, pressure
and v (fluids) or boundary volume and wall velocity (walls). On a GPU each is a separate cache sector per
neighbour. This script runs the real pass of an all-media scene, then a copy of it that reads j's data from three
arrays written once per substep by one streaming kernel:

    a[j] = (x_j, medium_j + 4 active_j)      (the code is exact in float32)
    b[j] = (v_j, p_j)                        walls: (wall velocity, boundary volume)
    c[j] = (m_j, rho_j)

It checks that both give the same accelerations (bit for bit: the same arithmetic in the same order) and times
the real pass, the packed pass and the packing kernel (Warp activity timing on CUDA, wall time on the CPU). The
packed pass pays if its time plus the packing kernel's is clearly below the real pass's; the density and heat
pass (0.93 ms at 1M) would then be the next to try.

    python benchmarks/gather_layout.py --device cuda:0 --particles 262144 1048576 --out benchmarks/results
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gpu_throughput import build_icecarve, default_machine  # noqa: E402
from neighbor_build import timed  # noqa: E402

from sim.air import buoyancy_acceleration  # noqa: E402
from sim.fluid import (  # noqa: E402
    AIR,
    SOLID,
    WATER,
    artificial_viscosity_term,
    compute_accelerations,
    lane_sum_vec3,
    pair_pressure_acceleration,
    rest_density,
    viscous_acceleration,
)
from sim.kernels import cohesion_c, cubic_grad  # noqa: E402
from sim.neighbors import min_image  # noqa: E402

FIELDS = ["particles", "variant", "ms_per_pass", "machine", "date"]


@wp.kernel
def pack_neighbor_view(
    x: wp.array[wp.vec3], v: wp.array[wp.vec3], medium: wp.array[wp.int32], active: wp.array[wp.int32],
    mass: wp.array[float], density: wp.array[float], pressure: wp.array[float], volume: wp.array[float],
    wall_velocity: wp.array[wp.vec3],
    a: wp.array[wp.vec4], b: wp.array[wp.vec4], c: wp.array[wp.vec2],
):
    """Writes a, b, c of the module docstring (one streaming pass, coalesced)."""
    j = wp.tid()
    xj = x[j]
    mj = medium[j]
    a[j] = wp.vec4(xj[0], xj[1], xj[2], float(mj + 4 * active[j]))
    if mj == SOLID:
        u = wall_velocity[j]
        b[j] = wp.vec4(u[0], u[1], u[2], volume[j])
    else:
        u = v[j]
        b[j] = wp.vec4(u[0], u[1], u[2], pressure[j])
    c[j] = wp.vec2(mass[j], density[j])


@wp.kernel
def accelerations_packed(
    mass: wp.array[float], mat_rest_density: wp.array[float], mat_viscosity: wp.array[float],
    mat_stiffness: wp.array[float], gravity: wp.vec3, convection: int, theta: float, sigma: float, t_max: float,
    t_amb: float, art_visc: float, gamma: float, h: float, length: wp.vec3, periodic: wp.vec3,
    nbr_count: wp.array[wp.int32], nbr_index: wp.array2d[wp.int32],
    x: wp.array[wp.vec3], v: wp.array[wp.vec3], temperature: wp.array[float], medium: wp.array[wp.int32],
    active: wp.array[wp.int32], density: wp.array[float], pressure: wp.array[float],
    pa: wp.array[wp.vec4], pb: wp.array[wp.vec4], pc: wp.array[wp.vec2], lanes: int,
    accel: wp.array[wp.vec3],
):
    """``compute_accelerations`` line for line, with neighbour j's data read from the packed view."""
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
        qa = pa[j]
        code = int(qa[3])
        d = min_image(xi - wp.vec3(qa[0], qa[1], qa[2]), length, periodic)
        r = wp.length(d)
        if r >= h or code < 4:
            continue
        mj = code - 4
        qb = pb[j]
        if mj == SOLID:
            vb = qb[3]
            a += cubic_grad(d, h) * (-wp.max(p_i, 0.0) * rho0_i * vb / (rho_i * rho_i))
            u_ji = 2.0 * (wp.vec3(qb[0], qb[1], qb[2]) - vi)
            a += viscous_acceleration(r, rho_i, mu_i, mu_i, u_ji, rho0_i * vb / rho_i, h)
            m_j = rho0_i * vb
            rho_j = rho_i
            c_j = c_i
        else:
            qc = pc[j]
            vj = qc[0] / qc[1]
            a += pair_pressure_acceleration(d, h, mi, mj, m_i, qc[0], rho_i, qc[1], p_i, qb[3])
            u_ji = wp.vec3(qb[0], qb[1], qb[2]) - vi
            a += viscous_acceleration(r, rho_i, mu_i, mat_viscosity[mj], u_ji, vj, h)
            m_j = qc[0]
            rho_j = qc[1]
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


def measure(target: int, args, cuda: bool, machine: str) -> list[dict]:
    """Rows of gather_layout.csv for the all-media scene of about ``target`` particles."""
    rows = []
    s, desc = build_icecarve(target, args.device, "paper", lanes=args.lanes)
    s.step(args.warm_substeps * s.dt)
    print(f"{target}: {desc}", flush=True)
    cfg, m, st, g, dev = s.config, s.model, s.state, s.grid, args.device
    n, lanes = m.n_particles, s.neighbor_lanes
    block = lanes if lanes > 1 else 256
    common = [cfg.artificial_viscosity, cfg.surface_tension, cfg.support_radius, s._length, s._periodic,
              g.count, g.index]
    phys = [s._gravity, int(cfg.convection), cfg.convection_theta, cfg.buoyancy_sigma, cfg.buoyancy_t_max,
            cfg.ambient_temperature]
    ref = wp.zeros(n, dtype=wp.vec3, device=dev)
    out = wp.zeros(n, dtype=wp.vec3, device=dev)
    pa = wp.zeros(n, dtype=wp.vec4, device=dev)
    pb = wp.zeros(n, dtype=wp.vec4, device=dev)
    pc = wp.zeros(n, dtype=wp.vec2, device=dev)

    def real():
        wp.launch(compute_accelerations, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness,
                          m.particle_wall_velocity, *phys, *common, st.particle_x, st.particle_v,
                          st.particle_temperature, st.particle_medium, st.particle_active, st.particle_density,
                          st.particle_pressure, m.particle_boundary_volume, lanes],
                  outputs=[ref], device=dev)

    def pack():
        wp.launch(pack_neighbor_view, n,
                  inputs=[st.particle_x, st.particle_v, st.particle_medium, st.particle_active, m.particle_mass,
                          st.particle_density, st.particle_pressure, m.particle_boundary_volume,
                          m.particle_wall_velocity], outputs=[pa, pb, pc], device=dev)

    def packed():
        wp.launch(accelerations_packed, (n, lanes), block_dim=block,
                  inputs=[m.particle_mass, m.mat_rest_density, m.mat_viscosity, m.mat_stiffness, *phys,
                          *common, st.particle_x, st.particle_v, st.particle_temperature, st.particle_medium,
                          st.particle_active, st.particle_density, st.particle_pressure, pa, pb, pc, lanes],
                  outputs=[out], device=dev)

    res = {"real pass (7 arrays per neighbour)": timed(real, args.reps, cuda),
           "pack kernel": timed(pack, args.reps, cuda),
           "packed pass (3 arrays per neighbour)": timed(packed, args.reps, cuda)}
    a_ref, a_out = ref.numpy(), out.numpy()
    same = np.array_equal(a_ref, a_out)
    print(f"  accelerations {'identical' if same else 'DIFFER'} (max |diff| {np.abs(a_ref - a_out).max():.3g}, "
          f"max |a| {np.abs(a_ref).max():.3g} m/s^2, {lanes} lane(s))", flush=True)
    date = dt.date.today().isoformat()
    for variant, t in res.items():
        ms = sum(v for k, v in t.items() if not k.startswith("wall")) if cuda else t["wall"]
        print(f"  {variant:40s} {ms:8.4f} ms", flush=True)
        rows.append(dict(particles=n, variant=variant, ms_per_pass=f"{ms:.4f}", machine=machine, date=date))
    rows.append(dict(particles=n, variant="packed == real (bit for bit)", ms_per_pass=float(same),
                     machine=machine, date=date))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--particles", type=int, nargs="+", default=[262144, 1048576])
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--warm-substeps", type=int, default=20,
                    help="substeps run first, so that densities, pressures and velocities are not the lattice's")
    ap.add_argument("--lanes", type=int, default=None, help="SimConfig.neighbor_lanes (default: the device's)")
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

"""Weakly compressible multiphase SPH (Sec 5.2, 6.1): density, pressure (Eq 3, 6), forces (Eq 2, 5).

Fluids are WATER and AIR; anchored ICE takes part in density and pressure like water (Sec 5.3: "we
treat an ice particle as if it were a water particle") but does not move here. SOLID particles are
static boundary particles [Akinci et al. 2012]: they add rho0_i V_b W to a fluid's density, mirror
its pressure, and are left out of the density-ratio question.
"""

from __future__ import annotations

import warp as wp

from .air import air_rest_density, buoyancy_acceleration
from .kernels import cohesion_c, cubic_grad, cubic_w, viscosity_laplacian
from .materials import Material
from .neighbors import min_image

AIR = wp.constant(int(Material.AIR))
WATER = wp.constant(int(Material.WATER))
ICE = wp.constant(int(Material.ICE))
SOLID = wp.constant(int(Material.SOLID))


@wp.func
def eos_pressure(rho: float, rho0: float, k: float):
    """Eq 3: p = k (rho - rho0) [Pa]."""
    return k * (rho - rho0)


@wp.func
def interface_pressure(rho: float, rho0: float, k: float):
    """Eq 6: p = max(k (rho - rho0), 0) [Pa] for particles on an interface between media."""
    return wp.max(k * (rho - rho0), 0.0)


@wp.func
def pressure_acceleration(d: wp.vec3, rho_i: float, pi: float, pj: float, vj: float, h: float):
    """Eq 2 divided by rho_i: -(1/rho_i) (p_i + p_j)/2 V_j grad W [m/s^2], V_j = m_j / rho_j."""
    return cubic_grad(d, h) * (-(pi + pj) * 0.5 * vj / rho_i)


@wp.func
def viscous_acceleration(r: float, rho_i: float, mu_i: float, mu_j: float, u_ji: wp.vec3, vj: float, h: float):
    """Eq 5 divided by rho_i: (1/rho_i) (mu_i + mu_j)/2 u_ji V_j lap W [m/s^2] (Eq 4 when mu_i = mu_j)."""
    return u_ji * ((mu_i + mu_j) * 0.5 * vj * viscosity_laplacian(r, h) / rho_i)


@wp.func
def rest_density(medium: int, t: float, mat_rest_density: wp.array[float], convection: int, theta: float):
    """Rest density of a particle: Eq 7 for air with convection on, the medium's rho0 otherwise."""
    rho0 = mat_rest_density[medium]
    if medium == AIR and convection != 0:
        return air_rest_density(rho0, t, theta)
    return rho0


@wp.kernel
def compute_boundary_volume(
    # Model:
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    length: wp.vec3,
    periodic: wp.vec3,
    h: float,
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    # Out:
    volume: wp.array[float],
):
    """Akinci 2012 boundary volume V_b = 1 / sum_{b'} W(x_b - x_b', h) over boundary neighbours (build time)."""
    i = wp.tid()
    if medium[i] != SOLID:
        return
    s = cubic_w(0.0, h)
    for n in range(nbr_count[i]):
        j = nbr_index[i, n]
        if medium[j] == SOLID:
            s += cubic_w(wp.length(min_image(x[i] - x[j], length, periodic)), h)
    volume[i] = 1.0 / s


@wp.kernel
def compute_density_pressure(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    mat_stiffness: wp.array[float],
    convection: int,
    theta: float,
    eq6: int,
    h: float,
    length: wp.vec3,
    periodic: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    # State in:
    x: wp.array[wp.vec3],
    temperature: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    volume: wp.array[float],
    # State out:
    density: wp.array[float],
    pressure: wp.array[float],
    interface: wp.array[wp.int32],
):
    """Summation density over all neighbours, interface flag, and pressure (Eq 3, or Eq 6 at interfaces)."""
    i = wp.tid()
    mi = medium[i]
    if active[i] == 0 or mi == SOLID:
        return
    xi = x[i]
    rho0 = rest_density(mi, temperature[i], mat_rest_density, convection, theta)
    rho = mass[i] * cubic_w(0.0, h)
    on_interface = int(0)
    for n in range(nbr_count[i]):
        j = nbr_index[i, n]
        r = wp.length(min_image(xi - x[j], length, periodic))
        mj = medium[j]
        if mj == SOLID:
            rho += rho0 * volume[j] * cubic_w(r, h)
        else:
            rho += mass[j] * cubic_w(r, h)
            if mj != mi:
                on_interface = 1
    density[i] = rho
    interface[i] = on_interface
    k = mat_stiffness[mi]
    if on_interface != 0 and eq6 != 0:
        pressure[i] = interface_pressure(rho, rho0, k)
    else:
        pressure[i] = eos_pressure(rho, rho0, k)


@wp.kernel
def compute_accelerations(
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
    # Out:
    accel: wp.array[wp.vec3],
):
    """Acceleration of fluid particles: pressure (Eq 2), viscosity (Eq 5), artificial viscosity
    [Monaghan 1992], cohesion between water particles [Akinci 2013], gravity, buoyancy (Eq 8)."""
    i = wp.tid()
    mi = medium[i]
    accel[i] = wp.vec3(0.0)
    if active[i] == 0 or (mi != WATER and mi != AIR):
        return
    xi = x[i]
    vi = v[i]
    rho_i = density[i]
    p_i = pressure[i]
    mu_i = mat_viscosity[mi]
    rho0_i = rest_density(mi, temperature[i], mat_rest_density, convection, theta)
    c_i = wp.sqrt(mat_stiffness[mi])
    a = gravity
    for n in range(nbr_count[i]):
        j = nbr_index[i, n]
        d = min_image(xi - x[j], length, periodic)
        r = wp.length(d)
        mj = medium[j]
        if mj == SOLID:
            vb = volume[j]
            # Akinci 2012: boundary mirrors the fluid's pressure; push only (no suction from walls).
            a += cubic_grad(d, h) * (-wp.max(p_i, 0.0) * rho0_i * vb / (rho_i * rho_i))
            u_ji = wall_velocity[j] - vi
            a += viscous_acceleration(r, rho_i, mu_i, mu_i, u_ji, rho0_i * vb / rho_i, h)
            m_j = rho0_i * vb
            rho_j = rho_i
            c_j = c_i
        else:
            vj = mass[j] / density[j]
            a += pressure_acceleration(d, rho_i, p_i, pressure[j], vj, h)
            u_ji = v[j] - vi
            a += viscous_acceleration(r, rho_i, mu_i, mat_viscosity[mj], u_ji, vj, h)
            m_j = mass[j]
            rho_j = density[j]
            c_j = wp.sqrt(mat_stiffness[mj])
            if gamma > 0.0 and mi == WATER and mj == WATER and r > 0.0:
                kij = 2.0 * rho0_i / (rho_i + rho_j)
                a -= d * (gamma * kij * m_j * cohesion_c(r, h) / r)
        if art_visc > 0.0:
            vx = wp.dot(-u_ji, d)
            if vx < 0.0:
                hs = 0.5 * h
                nu = art_visc * hs * 0.5 * (c_i + c_j) * 2.0 / (rho_i + rho_j)
                pi_ij = -nu * vx / (r * r + 0.01 * hs * hs)
                a -= cubic_grad(d, h) * (m_j * pi_ij)
    if mi == AIR and convection != 0:
        a += wp.vec3(0.0, 0.0, buoyancy_acceleration(temperature[i], t_amb, t_max, sigma))
    accel[i] = a

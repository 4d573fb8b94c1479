"""Weakly compressible multiphase SPH (Sec 5.2, 6.1): density, pressure (Eq 3, 6), forces (Eq 2, 5).

Fluids are WATER and AIR; ICE takes part in density, pressure and cohesion like water (Sec 5.3: "we
treat an ice particle as if it were a water particle") but does not move here (free ice moves as rigid
bodies, sim/rigid.py, with the same pair terms). SOLID particles are static boundary particles [Akinci et
al. 2012]: they add rho0_i V_b W to a fluid's density, push it back with its own pressure, and are left out
of the density-ratio question.

Five choices here go beyond the paper's equations; each removes an artefact that kept still water
from coming to rest, put a wall in the wrong place or floated ice at the wrong depth (tests/test_fluid.py
and tests/test_floating.py measure them):

* Water and ice count each other by rest volume (:func:`pair_density_weight`): i counts j as
  rho0_i m_j / rho0_j, the number density of Solenthaler & Pajarola 2008 for particles of equal volume,
  with the volume generalised as in Akinci et al. 2012's rho0_i Psi_b. "As if it were a water particle"
  read with the plain m_j instead makes an ice particle at lattice contact with water read 929 kg/m^3
  against its rest density 917 (a 12 kPa kick that holds water ~0.03 spacings off its faces), while the water
  beside it reads ~4 % under rest density and, having no tension, pushes with no pressure of its own, so
  the ice carried the whole interface pressure. The pair pressure force is the matching energy-conserving
  form (:func:`pair_pressure_acceleration`).

* Pressure force. Eq 2 is used in its variational form m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W (see
  :func:`pressure_acceleration`): as printed, Eq 2 recovers half of grad p and is not the gradient of
  an energy, and it pumped energy into a still column.
* Boundary volume. Akinci's V_b = 1 / sum_b' W counts only boundary neighbours, so a particle on the
  surface of a solid that samples the fluid's own lattice gets V_b ~ 1.18 dx^3 (the fluid half of its
  neighbourhood is missing); the first fluid layer then starts 2.6 % over-dense (4-5 % in edges and
  corners), a 26 kPa kick that also held water off the walls of the shear-flow tests (Couette profile
  8 % of U off, Poiseuille 33 %). V_b is capped at the lattice cell volume dx^3.
* Free surface. Summation density is ~15 % low in the top layer of a free surface, so Eq 3 gives it
  about -150 kPa, 250x the hydrostatic pressure of a 6 cm column: a strong spurious tension (it pulls
  a cube of water round in ~6 ms without any cohesion, and with Eq 2 as printed it threw the column's
  surface about at > 1.5 m/s). Water therefore carries no tension,
  p = max(k (rho - rho0), 0): the paper's Eq 6 (which already applies wherever water meets air)
  extended to a free surface, i.e. an interface with empty space [cf. Becker & Teschner 2007].
  Surface tension comes only from the explicit cohesion term. Air keeps Eq 3: it fills the tank.
* No-slip walls. A solid neighbour j is treated as the mirror image of fluid particle i across the
  solid surface, carrying the velocity 2 U_w - v_i [Morris et al. 1997 with equal wall distances;
  Adami et al. 2012]. This puts the no-slip plane on the solid surface, midway between the last
  solid and the first fluid lattice layer; with the raw wall velocity U_w it sits on the first
  boundary layer, half a spacing inside the solid on either wall.

Surface tension is the cohesion force of Akinci et al. 2013 between water particles, a_i = -gamma K_ij
m_j C(r) r_hat, and between water and ice, which water wets (:func:`cohesion_acceleration`). Integrated over
two half-spaces it gives sigma = 4 rho0^2 gamma h^2 J with J = int_0^1 q^4 c(q) dq = 7.457e-4 (c the
dimensionless cohesion spline); sigma scales with h^2 at fixed gamma. The default gamma = 0.05 gives
sigma ~ 0.015 N/m at the default spacing 0.005 m (h = 0.01 m), a fifth of water's 0.072 N/m (gamma = 0.24):
at that resolution the capillary length of water (2.7 mm) is below one spacing, so surface tension matters
only for droplets and for the meniscus on floating ice. Every pair attracts, so the water under a free
surface is held in tension by it, which the equation-of-state pressure balances by reading higher (the
"intrinsic pressure"; a lattice sum across one layer gives 0.056 gamma rho0^2 dx = 14 Pa at the defaults, the
same share of rho0 g H at every spacing for a column of given layer count): after settling, still water's EOS
pressure reads +0.4..+3.1 % of rho0 g H above hydrostatic in a 6 cm column at the defaults, +6..+9 % in a 3 cm
one and +11..+12 % in 6 cm at gamma = 0.24. The mechanical pressure, EOS pressure plus the virial of the
cohesion pairs (:func:`mechanical_pressure`, ``Simulation.pressures(mechanical=True)``), is hydrostatic in all
three within 4 % (tests/test_fluid.py). Ice takes the water's cohesion
like water, so the stress is balanced on its faces too: without that, it and a non-wetting meniscus floated
a 4-layer block 3 % high and tilted it (tests/test_floating.py). A cube of water still rounds off on the
capillary time of its sigma (tests/test_fluid.py). There is no adhesion to walls: cohesion pulls water off
a wall that nothing presses it against.
"""

from __future__ import annotations

import warp as wp

from .air import air_pair_pressure_acceleration, air_rest_density, buoyancy_acceleration, density_weight
from .heat import finish_heat, pair_conductivity, pair_heat_flow
from .kernels import MODULE_OPTIONS, cohesion_c, cubic_grad, cubic_w, viscosity_laplacian
from .neighbors import min_image
from .types import AIR, ICE, SOLID, WALL_BODY, WATER

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)



@wp.func
def eos_pressure(rho: float, rho0: float, k: float):
    """Eq 3: p = k (rho - rho0) [Pa]."""
    return k * (rho - rho0)


@wp.func
def interface_pressure(rho: float, rho0: float, k: float):
    """Eq 6: p = max(k (rho - rho0), 0) [Pa] for particles on an interface between media."""
    return wp.max(k * (rho - rho0), 0.0)


@wp.func
def pressure_acceleration(d: wp.vec3, m_j: float, rho_i: float, rho_j: float, pi: float, pj: float, h: float):
    """Pressure acceleration of i from j, -m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W [m/s^2] [Monaghan 1992].

    Eq 2 in its variational form. For equal densities it is Eq 2 with (p_i + p_j) in place of (p_i + p_j)/2:
    since sum_j V_j grad W = 0, Eq 2 as printed recovers only half of grad p (it acts with stiffness k/2).
    This form is the exact gradient -(1/m_i) dE/dx_i of the SPH internal energy E = sum_k m_k e(rho_k),
    de/drho = p / rho^2, the same energy the Akinci boundary force derives from, so fluid and walls act with
    one stiffness and pressure forces cannot pump energy into still water. Eq 2 as printed is not such a
    gradient: with it the hydrostatic column's corner and surface particles gained speed without bound
    when unviscous (4 m/s after 0.2 s) and kept bursting to ~0.2 m/s with the default artificial viscosity.
    """
    return cubic_grad(d, h) * (-m_j * (pi / (rho_i * rho_i) + pj / (rho_j * rho_j)))


@wp.func
def viscous_acceleration(r: float, rho_i: float, mu_i: float, mu_j: float, u_ji: wp.vec3, vj: float, h: float):
    """Eq 5 divided by rho_i: (1/rho_i) (mu_i + mu_j)/2 u_ji V_j lap W [m/s^2] (Eq 4 when mu_i = mu_j)."""
    return u_ji * ((mu_i + mu_j) * 0.5 * vj * viscosity_laplacian(r, h) / rho_i)


@wp.func
def ice_water_pair(mi: int, mj: int):
    """Whether i and j are water and ice, in either order: the pairs that count each other by rest volume."""
    return (mi == WATER and mj == ICE) or (mi == ICE and mj == WATER)


@wp.func
def pair_density_weight(mi: int, mj: int, m_i: float, m_j: float, rho0_i: float, mat_rest_density: wp.array[float]):
    """Mass [kg] that particle i counts for a fluid or ice neighbour j in its summation density.

    Between water and ice, j's rest volume at i's rest density, rho0_i m_j / rho0_j: an ice particle is counted
    "as if it were a water particle" (Sec 5.3) of its own volume, and water by ice the same way, so both sides of
    the interface read their rest density where the particles sit at the spacing of the bulk (Solenthaler &
    Pajarola 2008's number density for particles of equal volume, with the volume generalised as in Akinci et al.
    2012's rho0_i Psi_b). With the plain m_j an ice particle counts water 9 % heavier than ice and the water
    beside it reads ~4 % under rest density (module docstring). Air counts its own mass (sim/air.py); every other
    pair counts m_j, as in the paper."""
    if ice_water_pair(mi, mj):
        return rho0_i * (m_j / mat_rest_density[mj])
    return density_weight(mi, m_i, m_j)


@wp.func
def pair_pressure_acceleration(d: wp.vec3, h: float, mi: int, mj: int, m_i: float, m_j: float, rho_i: float,
                               rho_j: float, p_i: float, p_j: float, mat_rest_density: wp.array[float]):
    """Pressure acceleration of i from a fluid or ice neighbour j [m/s^2]: the energy-conserving air pair force
    (sim/air.py) when either is air, its twin for the rest-volume weights of a water-ice pair
    (:func:`pair_density_weight`), Eq 2 in its variational form otherwise. Shared by the fluid kernel and the
    free-ice kernel (sim/rigid.py), so both sides of a pair use one formula.

    For a pair whose density sums weigh each other with w_ij and w_ji, a_i = -[w_ij p_i / rho_i^2 + (m_j / m_i)
    w_ji p_j / rho_j^2] grad W is -(1/m_i) d/dx_i of the pressure energy sum_k m_k e(rho_k), and m_i a_i = -m_j
    a_j: energy and momentum are conserved across the interface (the derivation in sim/air.py)."""
    if mi == AIR or mj == AIR:
        return air_pair_pressure_acceleration(d, h, mi, mj, m_i, m_j, rho_i, rho_j, p_i, p_j)
    if ice_water_pair(mi, mj):
        r0i = mat_rest_density[mi]
        r0j = mat_rest_density[mj]
        s = r0i * (m_j / r0j) * p_i / (rho_i * rho_i) + (m_j / m_i) * r0j * (m_i / r0i) * p_j / (rho_j * rho_j)
        return cubic_grad(d, h) * (-s)
    return pressure_acceleration(d, m_j, rho_i, rho_j, p_i, p_j, h)


@wp.func
def cohesion_acceleration(d: wp.vec3, r: float, h: float, gamma: float, mi: int, mj: int, m_j: float, rho_i: float,
                          rho_j: float, mat_rest_density: wp.array[float]):
    """Cohesion of i from j [m/s^2] [Akinci et al. 2013]: -gamma K_ij m_j C(r) r_hat between water particles, with
    K_ij = 2 rho0 / (rho_i + rho_j); zero unless both are water or one is water and the other ice.

    Ice takes part "as if it were a water particle" (Sec 5.3) of its own volume, mass rho0_w m_j / rho0_ice, with
    K_ij = 2 / (rho_i / rho0_i + rho_j / rho0_j): water wets ice (contact angle ~0). The water-ice force is equal
    and opposite (m_i a_i = -m_j a_j), so free ice (sim/rigid.py) takes the reaction. Without it the bulk's cohesive
    intrinsic pressure (module docstring) pushed on submerged ice faces that nothing pulled on: a 4-layer block
    floated ~0.1 spacings high and tilted."""
    if r <= 0.0 or gamma <= 0.0:
        return wp.vec3(0.0)
    if mi == WATER and mj == WATER:
        kij = 2.0 * mat_rest_density[WATER] / (rho_i + rho_j)
        return d * (-(gamma * kij * m_j * cohesion_c(r, h) / r))
    if ice_water_pair(mi, mj):
        r0w = mat_rest_density[WATER]
        r0i = mat_rest_density[ICE]
        kij = 2.0 / (rho_i / mat_rest_density[mi] + rho_j / mat_rest_density[mj])
        return d * (-(gamma * kij * m_j * (r0w / r0i) * cohesion_c(r, h) / r))
    return wp.vec3(0.0)


@wp.func
def artificial_viscosity_term(d: wp.vec3, r: float, u_ji: wp.vec3, alpha: float, h: float, c_i: float, c_j: float,
                              rho_i: float, rho_j: float, m_j: float):
    """Monaghan's artificial viscosity of i from j, to be subtracted from i's acceleration [m/s^2]: m_j Pi_ij grad W
    for approaching pairs (zero otherwise), with h/2 as the smoothing length and the mean speed of sound."""
    vx = wp.dot(-u_ji, d)
    if alpha <= 0.0 or vx >= 0.0:
        return wp.vec3(0.0)
    hs = 0.5 * h
    nu = alpha * hs * 0.5 * (c_i + c_j) * 2.0 / (rho_i + rho_j)
    pi_ij = -nu * vx / (r * r + 0.01 * hs * hs)
    return cubic_grad(d, h) * (m_j * pi_ij)


@wp.func
def rest_density(medium: int, t: float, mat_rest_density: wp.array[float], convection: int, theta: float):
    """Rest density of a particle: Eq 7 for air with convection on, the medium's rho0 otherwise."""
    rho0 = mat_rest_density[medium]
    if medium == AIR and convection != 0:
        return air_rest_density(rho0, t, theta)
    return rho0


@wp.func
def lane_sum(x: float):
    """Sum of ``x`` over the threads of a block: the lanes that shared one particle's neighbour loop."""
    return wp.tile_sum(wp.tile(x))[0]


@wp.func
def lane_sum_vec3(x: wp.vec3):
    """:func:`lane_sum` of a vector."""
    return wp.tile_sum(wp.tile(x, preserve_type=True))[0]


@wp.kernel
def compute_boundary_volume(
    # Model:
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    length: wp.vec3,
    periodic: wp.vec3,
    h: float,
    cell_volume: float,
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    # Out:
    volume: wp.array[float],
):
    """Boundary volume V_b = min(1 / sum_{b'} W(x_b - x_b', h), dx^3) over boundary neighbours (build time).

    The first term is Akinci et al. 2012; it is right for a boundary sampled more densely than the fluid,
    but on the surface of a solid sampled on the fluid's lattice it over-estimates the volume (the fluid
    side of the neighbourhood is empty: 1.18 dx^3 on a flat wall, a 2.6 % density kick to the first fluid
    layer), so it is capped at the lattice cell volume dx^3 (all boxes and walls share one lattice).
    """
    i = wp.tid()
    if medium[i] != SOLID:
        return
    s = cubic_w(0.0, h)
    for n in range(nbr_count[i]):
        j = nbr_index[n, i]
        if medium[j] == SOLID:
            s += cubic_w(wp.length(min_image(x[i] - x[j], length, periodic)), h)
    volume[i] = wp.min(1.0 / s, cell_volume)


@wp.kernel
def pack_density_view(
    # Model:
    mass: wp.array[float],
    boundary_volume: wp.array[float],
    body: wp.array[wp.int32],
    mat_conductivity: wp.array[float],
    # State in:
    x: wp.array[wp.vec3],
    temperature: wp.array[float],
    volume: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    # Out:
    view_x: wp.array[wp.vec4],
    view_p: wp.array[wp.vec4],
):
    """What :func:`density_pressure_heat` reads of a neighbour j, packed into two arrays once per substep (like
    :func:`pack_neighbor_view` for the forces pass): view_x = (x_j [m], medium_j + 4 active_j + 8 [j is a tank
    wall]) (exact in float32), view_p = (V_j [m^3], T_j [C], s_j, k_j [W/(m K)]) with s_j j's boundary volume
    [m^3] if j is SOLID, else its mass [kg] (the density sum takes one or the other, by j's medium) and k_j its
    medium's conductivity. Two loads per neighbour instead of eight arrays' and a material table's worth, bit for
    bit the same."""
    j = wp.tid()
    xj = x[j]
    wall = int(0)
    if body[j] == WALL_BODY:
        wall = 1
    mj = medium[j]
    view_x[j] = wp.vec4(xj[0], xj[1], xj[2], float(mj + 4 * active[j] + 8 * wall))
    s = mass[j]
    if mj == SOLID:
        s = boundary_volume[j]
    view_p[j] = wp.vec4(volume[j], temperature[j], s, mat_conductivity[mj])


# At most 64 registers per thread on CUDA (ignored on the CPU): compiled for sm_90 (Warp 1.20.1) the pass needs 65,
# one over the line at which 4 rather than 3 resident 256-thread blocks fit a multiprocessor; capped it spills
# nothing and has the same number of instructions (benchmarks/results/kernel_resources.md). More warps to hide its
# neighbour loads with; it stays if a GPU shows it faster (tools/gather_layout.py times it against the uncapped one).
@wp.kernel(cuda_max_registers=64)
def density_pressure_heat(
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
    view_x: wp.array[wp.vec4],
    view_p: wp.array[wp.vec4],
    # State out (own slot):
    density: wp.array[float],
    pressure: wp.array[float],
    interface: wp.array[wp.int32],
    enthalpy: wp.array[float],
    heat_log: wp.array2d[wp.float64],
    error_flags: wp.array2d[wp.int32],
):
    """One neighbour pass for two things that read the same inputs: summation density, interface flag and
    pressure (Eq 3; Eq 6 at interfaces and for all water, which has no tension at a free surface: see the
    module docstring), and heat transfer between all media (Eq 1, :func:`sim.heat.pair_heat_flow`) with wall
    cooling and held particles (:func:`sim.heat.finish_heat`).

    Neither half reads what the other writes (density reads positions, temperatures and boundary volumes;
    heat reads temperatures and particle volumes), so fusing them is exact: each result is what the two
    separate passes gave. It halves the reads of the neighbour list and of x_j, the cost of both passes.
    Particle i's own values come from the state arrays, its neighbours' from the view that
    :func:`pack_density_view` wrote this substep. Writes only i's own slots (no atomics; the heat log is flushed
    once per step).

    Launched over (particle, lane): ``lanes`` threads share one particle's neighbour loop (see
    :func:`lane_sum`); with ``lanes`` = 1 it is the plain one-thread-per-particle loop.
    """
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
    # Particles that move change volume with phase (sim/phase.py), not conductivity, and their melt water flows off a
    # held face: no phase constants (sim/heat.py thermal_phase_constants).
    no_lattice = wp.vec4(0.0)
    rho0 = rest_density(mi, ti, mat_rest_density, convection, theta)
    rho = float(0.0)
    if lane == 0:  # the self term, carried by lane 0 (the plain loop's order of additions, bit for bit)
        rho = mass[i] * cubic_w(0.0, h)
    on_interface = int(0)
    q = float(0.0)
    for n in range(lane, nbr_count[i], lanes):
        j = nbr_index[n, i]
        qx = view_x[j]
        code = int(qx[3])
        if (code & 4) == 0:  # inactive
            continue
        d = min_image(xi - wp.vec3(qx[0], qx[1], qx[2]), length, periodic)
        r = wp.length(d)
        mj = code & 3
        qp = view_p[j]
        if do_heat and code < 8:  # j is no tank wall
            kp = pair_conductivity(i, j, mi, mj, ki, qp[3], ti, qp[1], fixed, mass, mat_conductivity, no_lattice)
            q += pair_heat_flow(d, r, heat_form, h_heat, vi, qp[0], kp[0], kp[1], ti, qp[1]) * kp[2]
        if do_rho:
            if r >= h:  # lists with a Verlet skin hold pairs up to h (1 + skin)
                continue
            if mj == SOLID:
                rho += rho0 * qp[2] * cubic_w(r, h)
            else:
                # Air sums a number density (sim/air.py): heavy neighbours do not inflate it; water and ice count
                # each other by rest volume.
                rho += pair_density_weight(mi, mj, mass[i], qp[2], rho0, mat_rest_density) * cubic_w(r, h)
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


@wp.kernel
def pack_neighbor_view(
    # Model:
    mass: wp.array[float],
    boundary_volume: wp.array[float],
    wall_velocity: wp.array[wp.vec3],
    mat_viscosity: wp.array[float],
    mat_stiffness: wp.array[float],
    # State in:
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    density: wp.array[float],
    pressure: wp.array[float],
    # Out:
    view_x: wp.array[wp.vec4],
    view_u: wp.array[wp.vec4],
    view_m: wp.array[wp.vec4],
):
    """What :func:`compute_accelerations` reads of a neighbour j, packed into three arrays once per substep:
    view_x = (x_j [m], medium_j + 4 active_j) (the code is exact in float32), view_u = (v_j [m/s], p_j [Pa]) or, for
    walls, (wall velocity [m/s], boundary volume [m^3]), view_m = (m_j [kg], rho_j [kg/m^3], mu_j [Pa s], c_j =
    sqrt(k_j) [sqrt(Pa)]) with j's medium's viscosity and stiffness. The pass then loads three values per neighbour
    instead of seven arrays' and two material tables' worth, and takes no square root per neighbour
    (on an H200 at 1M particles the pass took 0.62 ms against 0.83 ms reading the seven arrays, docs/performance.md;
    on the CPU the same results bit for bit, on a GPU to rounding). Written after the phase change, which the
    density and heat pass's view (:func:`pack_density_view`) precedes."""
    j = wp.tid()
    xj = x[j]
    mj = medium[j]
    view_x[j] = wp.vec4(xj[0], xj[1], xj[2], float(mj + 4 * active[j]))
    if mj == SOLID:
        u = wall_velocity[j]
        view_u[j] = wp.vec4(u[0], u[1], u[2], boundary_volume[j])
    else:
        u = v[j]
        view_u[j] = wp.vec4(u[0], u[1], u[2], pressure[j])
    view_m[j] = wp.vec4(mass[j], density[j], mat_viscosity[mj], wp.sqrt(mat_stiffness[mj]))


# At most 64 registers per thread on CUDA (ignored on the CPU), like density_pressure_heat: compiled for sm_90
# (Warp 1.20.1) the pass asks for 74 (3 resident 256-thread blocks per multiprocessor); capped, 4 fit, and what it
# spills (16 bytes) is stored before the neighbour loop and read after it, never inside
# (benchmarks/results/kernel_resources.md). The artificial viscosity sits in each branch so that the branch's values
# need not live past it (80 -> 74 registers). It stays if a GPU shows it faster, like the density pass's cap.
@wp.kernel(cuda_max_registers=64)
def compute_accelerations(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    mat_viscosity: wp.array[float],
    mat_stiffness: wp.array[float],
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
    view_x: wp.array[wp.vec4],
    view_u: wp.array[wp.vec4],
    view_m: wp.array[wp.vec4],
    lanes: int,
    # Out:
    accel: wp.array[wp.vec3],
):
    """Acceleration of fluid particles: pressure (Eq 2), viscosity (Eq 5), artificial viscosity
    [Monaghan 1992], cohesion between water particles [Akinci 2013], gravity, buoyancy (Eq 8).

    Particle i's own values come from the state arrays, its neighbours' from the view that
    :func:`pack_neighbor_view` wrote this substep. Launched over (particle, lane) like :func:`density_pressure_heat`."""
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
        qx = view_x[j]
        code = int(qx[3])
        d = min_image(xi - wp.vec3(qx[0], qx[1], qx[2]), length, periodic)
        r = wp.length(d)
        if r >= h or code < 4:  # lists with a Verlet skin hold pairs up to h (1 + skin); code < 4: inactive
            continue
        mj = code - 4
        qu = view_u[j]
        if mj == SOLID:
            vb = qu[3]
            # Akinci 2012: -(p_i / rho_i^2) Psi_b grad W, the derivative of i's own energy (the boundary has
            # none), so it matches the pair force above; push only (no suction from walls). The fluid layer
            # on a wall therefore rests at up to ~2x the local hydrostatic pressure (0.03 % denser). A mirrored
            # pair, 2 p_i / rho_i^2, is no energy gradient and kept a still column at 3x the rms speed.
            a += cubic_grad(d, h) * (-wp.max(p_i, 0.0) * rho0_i * vb / (rho_i * rho_i))
            # Mirror image of i across the solid surface: velocity 2 U_w - v_i (no-slip on the surface).
            u_ji = 2.0 * (wp.vec3(qu[0], qu[1], qu[2]) - vi)
            a += viscous_acceleration(r, rho_i, mu_i, mu_i, u_ji, rho0_i * vb / rho_i, h)
            if art_visc > 0.0:  # with the wall's mirror values: m_j = rho0_i V_b, rho_j = rho_i, c_j = c_i
                a -= artificial_viscosity_term(d, r, u_ji, art_visc, h, c_i, c_i, rho_i, rho_i, rho0_i * vb)
        else:
            qm = view_m[j]
            m_j = qm[0]
            rho_j = qm[1]
            vj = m_j / rho_j
            a += pair_pressure_acceleration(d, h, mi, mj, m_i, m_j, rho_i, rho_j, p_i, qu[3], mat_rest_density)
            u_ji = wp.vec3(qu[0], qu[1], qu[2]) - vi
            a += viscous_acceleration(r, rho_i, mu_i, qm[2], u_ji, vj, h)
            if gamma > 0.0 and mi == WATER:
                a += cohesion_acceleration(d, r, h, gamma, mi, mj, m_j, rho_i, rho_j, mat_rest_density)
            if art_visc > 0.0:
                a -= artificial_viscosity_term(d, r, u_ji, art_visc, h, c_i, qm[3], rho_i, rho_j, m_j)
    if lanes > 1:
        a = lane_sum_vec3(a)
        if lane != 0:
            return
    if mi == AIR and convection != 0:
        a += wp.vec3(0.0, 0.0, buoyancy_acceleration(temperature[i], t_amb, t_max, sigma))
    accel[i] = a


@wp.func
def cohesive_virial_pressure(rho_i: float, virial: float):
    """Cohesion's share of particle i's mechanical pressure [Pa]: rho_i / (3 m_i) * (1/2) sum_j r_ij . F_ij, the
    virial of its pair forces (half of each pair to either side) per particle volume m_i / rho_i, with ``virial``
    = sum_j r_ij . a_ij [m^2/s^2] of the cohesion accelerations a_ij = F_ij / m_i. Negative: cohesion pulls."""
    return rho_i * virial / 6.0


@wp.kernel
def mechanical_pressure(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    h: float,
    gamma: float,
    length: wp.vec3,
    periodic: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    # State in:
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    density: wp.array[float],
    pressure: wp.array[float],
    # Out:
    p_mech: wp.array[float],
):
    """Mechanical pressure [Pa] of each particle: its equation-of-state pressure (Eq 3) plus the virial of the
    cohesion pairs it takes part in (:func:`cohesive_virial_pressure`), the isotropic stress a gauge in the fluid
    would read. The pairwise attraction holds the bulk in tension, which the equation-of-state pressure balances
    by reading higher (the module docstring's intrinsic pressure); their sum is what obeys hydrostatics and what
    the fluid exerts on a wall. Reads the current positions and the neighbour lists of the last substep (their
    Verlet skin covers the motion since)."""
    i = wp.tid()
    mi = medium[i]
    p_mech[i] = pressure[i]
    if gamma <= 0.0 or active[i] == 0 or (mi != WATER and mi != ICE):
        return
    xi = x[i]
    rho_i = density[i]
    virial = float(0.0)
    for n in range(nbr_count[i]):
        j = nbr_index[n, i]
        if active[j] == 0:
            continue
        d = min_image(xi - x[j], length, periodic)
        r = wp.length(d)
        if r >= h:
            continue
        virial += wp.dot(d, cohesion_acceleration(d, r, h, gamma, mi, medium[j], mass[j], rho_i, density[j],
                                                  mat_rest_density))
    p_mech[i] = pressure[i] + cohesive_virial_pressure(rho_i, virial)

"""Hair-dryer-like heat emitters (Sec 7) and the surface-flux model that stands in for SPH air.

An emitter is a cone: apex disc of radius r_n at the nozzle position p, unit axis d, half-angle
theta, length ``reach``. Its outlet temperature is T_out = T_amb + power * max_temperature_rise.

* SPH air: air particles inside the cone relax their enthalpy toward that of air at T_out and their
  velocity toward outlet_speed * d, with weight 1 - exp(-dt / tau) per substep (unconditionally
  stable). The enthalpy change is the heat the emitter injects; it is added to the ledger. tau is the time the
  nozzle's physical mass flow takes to renew the cone's air, tau = C_cone / (m_dot c_p) with C_cone the heat
  capacity of the air in the cone this substep (:func:`emitter_cone_capacity`) and m_dot c_p from the nozzle
  (sim/jet.py enthalpy_rate), and air below the outlet's temperature takes at least its share of the nozzle's
  enthalpy flux m_dot c_p (T_out - T_amb): the cone takes up what the nozzle puts into room air whatever its
  particle count, until its air reaches T_out. The cone is at least one spacing wide, so a nozzle narrower than
  the spacing still meets air particles: under-resolved, its heat is spread over a wider jet but kept.
* Surface flux (ours, not the paper's; docs/design.md): no air particles. An exposed ice particle with
  outward normal n and surface area A receives
      Q = A h_amb (T_amb - T) + A max(0, -n . d) q_jet(rho)                        [W]
      q_jet(rho) = h(rho) [T_amb - T + eta(rho) D(rho) (T_out - T_amb)]             [W/m^2]
  from every emitter of axis d whose nozzle it lies in front of (0 < s <= reach along the axis) at distance
  rho <= r_max from the axis: the impinging round jet of sim/jet.py (Sibulkin's stagnation point, Martin's
  1977 profile, the jet's effectiveness eta and its depletion D as the wall jet gives up its heat), with the
  emitter's outlet speed, nozzle radius and standoff. The correlations give the flux per area of a plate
  normal to the jet; max(0, -n . d) A is the element's area projected on that plate, so a carved surface gets
  the jet's heat where its flow arrives (a groove's floor, not its vertical walls), and the heat over any
  surface below the nozzle is the plate's. A and n come from the colour-field gradient g = sum_j V_j grad W
  over condensed neighbours: n = -g/|g| and A = V |g| / kappa, kappa calibrated on a flat lattice so that areas
  sum to the face area.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import jet as jet_mod
from .heat import finish_heat, lattice_conductivity, pair_conductivity, pair_heat_flow_from, pair_heat_geometry
from .kernels import MODULE_OPTIONS, cubic_grad
from .neighbors import min_image
from .phase import temperature_to_enthalpy
from .types import AIR, ICE, L_AMB, L_EMIT, WALL_BODY, WATER

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)



@wp.func
def cone_coordinates(x: wp.vec3, p: wp.vec3, d: wp.vec3):
    """(s, rho): distance of x along the emitter axis from the nozzle, and from the axis [m]."""
    rel = x - p
    s = wp.dot(rel, d)
    rho = wp.length(rel - d * s)
    return wp.vec2(s, rho)


@wp.func
def jet_heat_transfer_coefficient(r: float, jet_a: wp.vec4, jet_b: wp.vec4):
    """h(r) [W/(m^2 K)] of an impinging round jet at distance r [m] from its axis (sim/jet.py JetConstants):
    jet_a = (D, r_match, h0, h_match), jet_b = (p, C, b, r_max).

        h = h_match + (h0 - h_match) (1 - (r/r_match)^2)^p               r < r_match (Sibulkin's axis to Martin)
          = C x (1 + 2 b x - 1.1 b x^2) / (2 (1 + b x)^2),  x = D / r    r >= r_match (Martin 1977, local)
    """
    r_match = jet_a[1]
    if r < r_match:
        xi = r / r_match
        return jet_a[3] + (jet_a[2] - jet_a[3]) * wp.pow(wp.max(1.0 - xi * xi, 0.0), jet_b[0])
    x = jet_a[0] / r
    b = jet_b[2]
    return jet_b[1] * x * (1.0 + 2.0 * b * x - 1.1 * b * x * x) / (2.0 * (1.0 + b * x) * (1.0 + b * x))


@wp.func
def jet_effectiveness(r: float, jet_c: wp.vec3):
    """eta(r) = eta0 (1 + (r / r_e)^4)^(-n/4) [-] (sim/jet.py effectiveness): jet_c = (eta0, r_e, n)."""
    q = r / jet_c[1]
    return jet_c[0] * wp.pow(1.0 + q * q * q * q, -0.25 * jet_c[2])


@wp.func
def jet_depletion(r: float, r_max: float, table: wp.array[float]):
    """D(r) [-] (sim/jet.py JetConstants.depletion), linear in the table of D at n equal steps over [0, r_max]."""
    n = table.shape[0]
    u = wp.clamp(r / r_max, 0.0, 1.0) * float(n - 1)
    k = wp.min(int(u), n - 2)
    f = u - float(k)
    return table[k] * (1.0 - f) + table[k + 1] * f


@wp.func
def jet_heat_flux(r: float, t: float, t_out: float, t_amb: float, jet_a: wp.vec4, jet_b: wp.vec4, jet_c: wp.vec3,
                  table: wp.array[float]):
    """q(r) = h(r) [T_amb - T + eta(r) D(r) (T_out - T_amb)] [W/m^2] into a plate normal to the jet at temperature
    t [C], 0 beyond r_max (sim/jet.py reference_heat_flux, which tests/test_jet.py compares)."""
    r_max = jet_b[3]
    if r > r_max:
        return 0.0
    h = jet_heat_transfer_coefficient(r, jet_a, jet_b)
    return h * (t_amb - t + jet_effectiveness(r, jet_c) * jet_depletion(r, r_max, table) * (t_out - t_amb))


def nozzle_flow(cfg) -> float:
    """m_dot c_p [W/K] of ``cfg.emitter``'s nozzle (sim/jet.py enthalpy_rate at the full-power outlet), 0 when it
    blows nothing: the rate at which its flow renews the SPH air of its cone."""
    e = cfg.emitter
    if e.outlet_speed <= 0.0 or e.nozzle_radius <= 0.0:
        return 0.0
    return jet_mod.enthalpy_rate(e.outlet_speed, e.nozzle_radius, cfg.ambient_temperature + e.max_temperature_rise,
                                 cfg.ambient_temperature)


def jet_kernel_constants(cfg, device) -> tuple[wp.vec4, wp.vec4, wp.vec3, wp.array]:
    """(jet_a, jet_b, jet_c, depletion table) of :func:`jet_heat_flux` for ``cfg.emitter`` (sim/jet.py
    surface_jet_constants, with ``cfg.jet_heat_scale``); an emitter that blows nothing gets h = 0."""
    c = jet_mod.surface_jet_constants(cfg.emitter, cfg.ambient_temperature, cfg.jet_heat_scale)
    if c is None:
        return wp.vec4(1.0, 1.0, 0.0, 0.0), wp.vec4(1.0, 0.0, 0.0, 0.0), wp.vec3(0.0, 1.0, 1.0), \
            wp.array(np.ones(2, dtype=np.float32), dtype=wp.float32, device=device)
    return (wp.vec4(c.diameter, c.r_match, c.h0, c.h_match), wp.vec4(c.blend_exponent, c.martin_coefficient,
            c.martin_b, c.r_max), wp.vec3(c.eta0, c.eta_radius, c.eta_exponent),
            wp.array(c.depletion_table(), dtype=wp.float32, device=device))


@wp.func
def in_emitter_cone(sc: wp.vec2, reach: float, nozzle_radius: float, tan_angle: float, min_radius: float):
    """Whether cone coordinates (s, rho) lie in an emitter's cone: 0 <= s <= reach, rho <= max(r_n + s tan(theta),
    min_radius) [the cone at least min_radius wide]."""
    return sc[0] >= 0.0 and sc[0] <= reach and sc[1] <= wp.max(nozzle_radius + sc[0] * tan_angle, min_radius)


@wp.kernel
def emitter_cone_capacity(
    # Model:
    n_emitters: int,
    reach: float,
    nozzle_radius: float,
    tan_angle: float,
    min_radius: float,
    world: wp.array[wp.int32],
    c_lo: wp.array[float],
    # Control:
    emitter_position: wp.array[wp.vec3],
    emitter_direction: wp.array[wp.vec3],
    # State in:
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    # Out (zeroed before the launch):
    capacity: wp.array[float],
):
    """C_cone [J/K] of every emitter (world-major): the summed heat capacity of the air particles in its cone."""
    i = wp.tid()
    if active[i] == 0 or medium[i] != AIR:
        return
    w = world[i]
    for k in range(n_emitters):
        e = w * n_emitters + k
        if in_emitter_cone(cone_coordinates(x[i], emitter_position[e], emitter_direction[e]), reach, nozzle_radius,
                           tan_angle, min_radius):
            wp.atomic_add(capacity, e, c_lo[i])


@wp.kernel
def emit_into_air(
    # Model:
    n_emitters: int,
    reach: float,
    nozzle_radius: float,
    tan_angle: float,
    min_radius: float,
    outlet_speed: float,
    dt_max: float,
    t_amb: float,
    flow: float,
    dt: float,
    relax_v: float,
    capacity: wp.array[float],
    wall_heat: wp.array[float],
    split: int,
    world: wp.array[wp.int32],
    c_lo: wp.array[float],
    c_hi: wp.array[float],
    latent: wp.array[float],
    # Control:
    emitter_position: wp.array[wp.vec3],
    emitter_direction: wp.array[wp.vec3],
    emitter_power: wp.array[float],
    # State in:
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    # State in/out (own slot):
    enthalpy: wp.array[float],
    v: wp.array[wp.vec3],
    heat_log: wp.array2d[wp.float64],
):
    """Sec 7: relax temperature and velocity of air inside each emitter's cone toward the outlet values, with
    weight 1 - exp(-dt m_dot c_p / C_cone) (``flow`` = m_dot c_p [W/K], ``capacity`` = C_cone [J/K] from
    :func:`emitter_cone_capacity` this substep), the renewal of the cone's air by the nozzle's flow; its velocity
    with weight ``relax_v`` = 1 - exp(-dt / relaxation_time). Air below the
    outlet's temperature takes at least its share c_i / C_cone of the nozzle's enthalpy flux m_dot c_p (T_out -
    T_amb) (the nozzle heats room air to T_out whatever the SPH jet carries off), capped at T_out.

    With ``split`` = 1 (SimConfig.jet_wall_heat = "correlation") the ice already took ``wall_heat`` [W] of emitter
    e's jet this substep (:func:`surface_flux_heat`, launched before this): air below the outlet's temperature then
    takes exactly its share c_i / C_cone of the rest, m_dot c_p (T_out - T_amb) - wall_heat (at least 0), never past
    T_out, so the emitter's heat is at most the nozzle's enthalpy flux, shared between the ice and the air."""
    i = wp.tid()
    if active[i] == 0 or medium[i] != AIR:
        return
    w = world[i]
    for k in range(n_emitters):  # emitters are stored world-major: world w owns [w n_emitters, (w+1) n_emitters)
        e = w * n_emitters + k
        d = emitter_direction[e]
        sc = cone_coordinates(x[i], emitter_position[e], d)
        if not in_emitter_cone(sc, reach, nozzle_radius, tan_angle, min_radius):
            continue
        cap = wp.max(capacity[e], 1.0e-30)
        relax = 1.0 - wp.exp(-dt * flow / cap)
        t_out = t_amb + emitter_power[e] * dt_max
        e_target = temperature_to_enthalpy(t_out, c_lo[i], c_hi[i], latent[i], 1)
        gap = e_target - enthalpy[i]
        de = relax * gap
        if gap > 0.0:  # the nozzle's enthalpy flux, shared by heat capacity, never past the outlet's temperature
            de = wp.max(de, wp.min(dt * flow * (t_out - t_amb) * c_lo[i] / cap, gap))
        if split != 0 and gap > 0.0:  # the ice took wall_heat of the jet's heat; the air shares what is left
            rest = wp.max(flow * (t_out - t_amb) - wall_heat[e], 0.0)
            de = wp.min(dt * rest * c_lo[i] / cap, gap)
        enthalpy[i] = enthalpy[i] + de
        heat_log[L_EMIT, i] = heat_log[L_EMIT, i] + wp.float64(de)
        v[i] = v[i] + (d * outlet_speed - v[i]) * relax_v


@wp.kernel
def pair_geometry(
    heat_form: int,
    h_heat: float,
    h: float,
    length: wp.vec3,
    periodic: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    x: wp.array[wp.vec3],
    # Out:
    pair_heat: wp.array2d[wp.vec2],
    pair_grad: wp.array2d[wp.vec3],
):
    """Once per scene that never moves (heat-only): for each listed pair (k, i), Eq 1's geometry (w, den)
    (sim/heat.py pair_heat_geometry) and grad_i W(x_i - x_j, h) [1/m^4], which :func:`surface_flux_heat` then reads
    instead of computing them every substep."""
    i = wp.tid()
    xi = x[i]
    for n in range(nbr_count[i]):
        d = min_image(xi - x[nbr_index[n, i]], length, periodic)
        pair_heat[n, i] = pair_heat_geometry(d, wp.length(d), heat_form, h_heat)
        pair_grad[n, i] = cubic_grad(d, h)


@wp.kernel
def surface_flux_heat(
    # Model:
    mass: wp.array[float],
    phase_constants: wp.vec4,
    mat_conductivity: wp.array[float],
    body: wp.array[wp.int32],
    world: wp.array[wp.int32],
    fixed: wp.array[wp.int32],
    fixed_enthalpy: wp.array[float],
    conduct: int,
    heat_form: int,
    h_heat: float,
    h_wall: float,
    wall_coeff: float,
    tank_lo: wp.vec3,
    tank_hi: wp.vec3,
    n_emitters: int,
    reach: float,
    jet_a: wp.vec4,
    jet_b: wp.vec4,
    jet_c: wp.vec3,
    jet_table: wp.array[float],
    dt_max: float,
    t_amb: float,
    h_amb: float,
    kappa: float,
    h: float,
    dt: float,
    length: wp.vec3,
    periodic: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    static_geometry: int,
    pair_heat: wp.array2d[wp.vec2],
    pair_grad: wp.array2d[wp.vec3],
    split: int,
    # Control:
    emitter_position: wp.array[wp.vec3],
    emitter_direction: wp.array[wp.vec3],
    emitter_power: wp.array[float],
    # State in:
    x: wp.array[wp.vec3],
    temperature: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    volume: wp.array[float],
    ice_fraction: wp.array[float],
    # State out (own slot):
    enthalpy: wp.array[float],
    heat_log: wp.array2d[wp.float64],
    error_flags: wp.array2d[wp.int32],
    # Out (atomic, zeroed before the launch; split = 1 only):
    wall_heat: wp.array[float],
):
    """Surface-flux model: jet and ambient heat flux into exposed ice (and resting water) particles, with area
    A = V_i |g| / kappa from the colour gradient g = sum_j V_j grad W_ij over non-air neighbours.

    With ``conduct`` = 1 (heat-only scenes) the same neighbour loop also runs the heat pass of
    sim/heat.py conduct_heat (Eq 1 with its lattice conductivity of static melt water, held pairs and melting
    front, wall cooling, held particles): both read the same neighbours' positions, volumes, media and activity,
    neither reads what the other writes, and i's enthalpy takes the heat first,
    then the surface flux, the order of the two separate kernels, so the result is bit for bit theirs. Fluid
    scenes conduct heat in their density pass and launch this with ``conduct`` = 0.

    With ``static_geometry`` = 1 (scenes that never move) each pair's geometry comes from ``pair_heat`` and
    ``pair_grad``, which :func:`pair_geometry` wrote once from the same functions: the same values, so the same
    results bit for bit, without the positions, square roots and kernel gradients of every pair every substep.
    With 0 (the arrays are then unused) it is computed here.

    A draining particle (ice fraction r < 1) keeps the exposed area of its full cell: its surface recedes inside
    the cell rather than shrinking, so the last of it melts in finite time. For the same reason it weights its
    neighbours' colour gradients with its full cell, V_j / r_j: what lies behind it stays covered until it has
    drained, so the exposed area under a jet stays the face's while the ice melts (weighted by the shrinking
    volume, the layer below took a growing share of the flux on top of the draining particle's full share: the
    block of benchmarks/jet_heat.py took 1.18 / 1.32 of the correlations' heat at 2.5 / 1.25 mm).

    With ``split`` = 1 the scene has SPH air (SimConfig.jet_wall_heat = "correlation"): each emitter's jet heat is
    also summed into ``wall_heat`` [W] (atomically, per emitter), which :func:`emit_into_air` then leaves out of the
    cone's air; the caller passes h_amb = 0, the room being the SPH air's.
    """
    i = wp.tid()
    mi = medium[i]
    if active[i] == 0:
        return
    do_heat = conduct != 0 and body[i] != WALL_BODY
    do_flux = mi == ICE or mi == WATER
    if not do_heat and not do_flux:
        return
    xi = x[i]
    ti = temperature[i]
    vi = volume[i]
    ki = lattice_conductivity(mat_conductivity[mi], mi, mass[i], phase_constants)
    q = float(0.0)
    g = wp.vec3(0.0)
    for n in range(nbr_count[i]):
        j = nbr_index[n, i]
        if active[j] == 0:  # lists of static scenes may still hold drained particles
            continue
        d = wp.vec3(0.0)
        if static_geometry == 0:
            d = min_image(xi - x[j], length, periodic)
        mj = medium[j]
        if do_heat and body[j] != WALL_BODY:
            geometry = wp.vec2(0.0)
            if static_geometry != 0:
                geometry = pair_heat[n, i]
            else:
                geometry = pair_heat_geometry(d, wp.length(d), heat_form, h_heat)
            tj = temperature[j]
            kj = lattice_conductivity(mat_conductivity[mj], mj, mass[j], phase_constants)
            kp = pair_conductivity(i, j, mi, mj, ki, kj, ti, tj, fixed, mass, mat_conductivity, phase_constants)
            q += pair_heat_flow_from(geometry, heat_form, vi, volume[j], kp[0], kp[1], ti, tj) * kp[2]
        if do_flux and mj != AIR:
            grad = wp.vec3(0.0)
            if static_geometry != 0:
                grad = pair_grad[n, i]
            else:
                grad = cubic_grad(d, h)
            # a draining neighbour counts as its full cell: its surface recedes inside that cell, which still
            # covers what lies behind it (else both would take the face's flux while it drains)
            g += grad * (volume[j] / wp.max(ice_fraction[j], 0.05))
    if do_heat:
        finish_heat(i, q, xi, vi, ti, mi, world[i], dt, h_wall, wall_coeff, t_amb, tank_lo, tank_hi, periodic,
                    fixed, fixed_enthalpy, enthalpy, heat_log, error_flags)
    if not do_flux:
        return
    gl = wp.length(g)
    area = vi / wp.max(ice_fraction[i], 0.05) * gl / kappa
    if area <= 1.0e-6 * vi / h:
        return
    normal = -g / gl
    q_amb = h_amb * area * (t_amb - ti)
    q_jet = float(0.0)
    w = world[i]
    for k in range(n_emitters):
        e = w * n_emitters + k
        p = emitter_position[e]
        d = emitter_direction[e]
        sc = cone_coordinates(xi, p, d)
        if sc[0] <= 0.0 or sc[0] > reach:
            continue
        facing = wp.max(-wp.dot(normal, d), 0.0)  # projected on the plate the correlations hold for
        if facing <= 0.0:
            continue
        t_out = t_amb + emitter_power[e] * dt_max
        q_e = area * facing * jet_heat_flux(sc[1], ti, t_out, t_amb, jet_a, jet_b, jet_c, jet_table)
        q_jet += q_e
        if split != 0:
            wp.atomic_add(wall_heat, e, q_e)
    enthalpy[i] = enthalpy[i] + (q_amb + q_jet) * dt
    heat_log[L_AMB, i] = heat_log[L_AMB, i] + wp.float64(q_amb * dt)
    heat_log[L_EMIT, i] = heat_log[L_EMIT, i] + wp.float64(q_jet * dt)


def surface_area_calibration(spacing: float, h: float) -> float:
    """kappa [1/m^2 * m] of the surface-area estimate A = V |g| / kappa, from a flat simple-cubic slab.

    Sums |g| over the layers of one column below a flat free face and returns dx * sum |g|, so that
    the areas of a flat face's particles add up to its true area.
    """
    n = int(math.ceil(h / spacing)) + 1
    rng = np.arange(-n, n + 1)
    gx, gy, gz = np.meshgrid(rng, rng, np.arange(-2 * n - 2, 1), indexing="ij")
    lattice = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], 1) * spacing  # slab with its top face at z = 0
    vol = spacing**3
    total = 0.0
    for layer in range(0, n + 2):
        xi = np.array([0.0, 0.0, -layer * spacing])
        d = xi - lattice
        r = np.linalg.norm(d, axis=1)
        q = r / h
        k = 8.0 / (math.pi * h**3)
        dw = np.where(q <= 0.5, k * (18 * q**2 - 12 * q) / h, np.where(q <= 1.0, -6 * k * (1 - q) ** 2 / h, 0.0))
        ok = r > 1e-12
        g = (d[ok] * (dw[ok] / r[ok])[:, None]).sum(0) * vol
        total += np.linalg.norm(g)
    return spacing * total

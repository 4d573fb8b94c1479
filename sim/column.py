"""The ``column`` level's heat model: an ice block as a lattice of cells with implicit conduction (no particles).

Carving a block's top face needs the ice's storage (sensible and latent heat), conduction inside it and the heat
that reaches its exposed faces; drained melt water leaves as it forms. The particle levels carry all of it on an SPH
lattice under an explicit, stability-limited step; here the same lattice (cells of side dx at the particles'
sites) is a finite-volume grid, and one update covers a whole env step:

* Cell (i, j, k) of world w holds ice of fraction f in (0, 1] of its cell (drained melt shrinks it; the ice sits at
  the bottom of the cell, so the cell's top is at z_bottom + f dx, the particle levels' map convention
  ``z + dx (1/2 - f)`` of sim/metrics.py), and a temperature T <= 0 C. Its heat capacity is f dx^3 rho c / G and its
  latent heat f dx^3 rho L / G (G the ice's speed-up, SimConfig.ice_thermal_factor).
* Conduction between face neighbours through their common face, conductance k_i A / dx with A = dx^2 min(f_a, f_b)
  across vertical faces (the ice both cells hold side by side) and dx^2 across horizontal ones.
* Exposed faces take a Robin flux h A (T_ref - T): the top face of each column the surface-flux model's jet
  (sim/jet.py through sim/emitters.py jet_heat_flux: h(r) [T_amb - T + eta D (T_out - T_amb)], axial and facing
  as there, a horizontal face facing the jet fully) plus the room's h_amb; the side faces of grooves and the
  block's outer faces the room's h_amb; faces on the tank (the block's bottom and outer sides, which the particle
  levels' Newton cooling reaches, sim/heat.py wall_cooling) the wall coefficient U toward T_amb.

Numerics. Backward Euler, split into implicit line solves along z, then x, then y (Lie splitting of the three
one-dimensional operators, each solved exactly by the Thomas algorithm; every one is an M-matrix, so each solve
is unconditionally stable and keeps T within the range of its old values and reference temperatures). An env
step at the default G = 50 moves heat sqrt(alpha G dt) ~ 4 mm, about a spacing, where an explicit step would need
four substeps, and at F = 200 or G = 1e4 a few hundred: the implicit split takes any dt in one update. The Robin
faces are implicit too, so no jet coefficient limits the step either. The splitting error is first order in dt,
like backward Euler itself; the exposed faces' flux is taken at the cell's temperature, as the particle levels take
it at the particle's, which is first order in dx (tests/test_column.py measures both against the exact solution of
a semi-infinite solid with a convective face).

Melting is inside each line solve: a cell that the solve puts above 0 C is pinned at 0 C and the line solved
again, and the pinned cell's energy balance is latent heat (:func:`line_solve`); after the three solves it melts
the cell's fraction (:func:`melt_cells`). Splitting the phase change from the solve instead let a jet-heated top
cell reach tens of kelvin above 0 C within an env step (at G = 50 the latent heat per cell is small: Stefan number
~10) and conduct most of the jet's heat into the block. A cell whose ice is gone hands what is left to the drained
water (the ledger books it), as the particle levels' drained particles do.

Every world's every cell is one thread per pass, every line one thread per solve: all worlds of a batched env in
one set of launches. Nothing here reads back to the host.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .control import EmitterAccess, EmitterControl
from .emitters import cone_coordinates, jet_heat_flux
from .kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

#: Most cells along one line
MAX_LINE = 256
#: Most solves of one line per update: the first as ice alone, then with the cells at the melting point pinned,
#: releasing those whose balance is not latent heat (two or three suffice in practice)
MAX_PASSES = 4

#: Heat-log slots of the column model (per world, float64, cumulative [J])
C_JET = wp.constant(0)  #: the jets' heat through exposed top faces
C_AMB = wp.constant(1)  #: the room's heat through exposed faces
C_WALL = wp.constant(2)  #: the tank's heat through the faces on it
C_DRAINED = wp.constant(3)  #: heat carried off by melt water beyond the cell's ice (excess of an emptied cell)
N_LOG = 4


@wp.func
def column_top(frac: wp.array4d[float], w: int, i: int, j: int, nz: int):
    """Index of the highest cell of column (i, j) that holds ice, -1 if none."""
    for kk in range(nz):
        k = nz - 1 - kk
        if frac[w, i, j, k] > 0.0:
            return k
    return -1


@wp.kernel
def top_face_coefficients(
    nx: int,
    ny: int,
    nz: int,
    dx: float,
    origin: wp.vec3,
    n_emitters: int,
    reach: float,
    jet_a: wp.vec4,
    jet_b: wp.vec4,
    jet_c: wp.vec3,
    jet_table: wp.array[float],
    dt_max: float,
    t_amb: float,
    h_amb: float,
    emitter_position: wp.array[wp.vec3],
    emitter_direction: wp.array[wp.vec3],
    emitter_power: wp.array[float],
    frac: wp.array4d[float],
    # Out:
    h_top: wp.array3d[float],
    t_top: wp.array3d[float],
    h_jet: wp.array3d[float],
    t_jet: wp.array3d[float],
):
    """Per column: the Robin coefficient h [W/(m^2 K)] and reference temperature T_ref [C] of its top face, the
    jets' part (h_jet, t_jet: q_jet = h_jet (t_jet - T)) and the room's h_amb toward T_amb together.

    The jet's flux is linear in the face's temperature T, q = h (T_amb - T + eta D (T_out - T_amb)) =
    h (T_aw - T) with T_aw = T_amb + eta D (T_out - T_amb) (sim/emitters.py jet_heat_flux at T = T_amb gives
    h eta D (T_out - T_amb), at T = T_amb + 1 that minus h: both read off exactly). Several emitters add their h
    and their h T_aw."""
    w, i, j = wp.tid()
    k = column_top(frac, w, i, j, nz)
    if k < 0:
        h_top[w, i, j] = 0.0
        t_top[w, i, j] = t_amb
        h_jet[w, i, j] = 0.0
        t_jet[w, i, j] = t_amb
        return
    x = origin + wp.vec3((float(i) + 0.5) * dx, (float(j) + 0.5) * dx, float(k) * dx + frac[w, i, j, k] * dx)
    hs = float(0.0)
    hts = float(0.0)
    for e in range(n_emitters):
        ee = w * n_emitters + e
        d = emitter_direction[ee]
        sc = cone_coordinates(x, emitter_position[ee], d)
        if sc[0] <= 0.0 or sc[0] > reach:
            continue
        facing = wp.max(-d[2], 0.0)  # the top face's normal is +z
        if facing <= 0.0:
            continue
        t_out = t_amb + emitter_power[ee] * dt_max
        q0 = jet_heat_flux(sc[1], t_amb, t_out, t_amb, jet_a, jet_b, jet_c, jet_table)
        q1 = jet_heat_flux(sc[1], t_amb + 1.0, t_out, t_amb, jet_a, jet_b, jet_c, jet_table)
        h = (q0 - q1) * facing
        if h > 0.0:
            hs += h
            hts += h * t_amb + q0 * facing
    t_j = t_amb
    if hs > 0.0:
        t_j = hts / hs
    h_jet[w, i, j] = hs
    t_jet[w, i, j] = t_j
    h_top[w, i, j] = hs + h_amb
    if hs + h_amb > 0.0:
        t_top[w, i, j] = (hts + h_amb * t_amb) / (hs + h_amb)
    else:
        t_top[w, i, j] = t_amb


@wp.func
def line_cell(axis: int, line: int, p: int, nx: int, ny: int, nz: int):
    """(w, i, j, k) of position p along line ``line`` of ``axis`` (0: x, 1: y, 2: z); lines are numbered world-major,
    then over the other two axes in (x, y, z) order."""
    if axis == 2:
        w = line // (nx * ny)
        r = line - w * nx * ny
        return wp.vec4i(w, r // ny, r - (r // ny) * ny, p)
    if axis == 0:
        w = line // (ny * nz)
        r = line - w * ny * nz
        return wp.vec4i(w, p, r // nz, r - (r // nz) * nz)
    w = line // (nx * nz)
    r = line - w * nx * nz
    return wp.vec4i(w, r // nz, p, r - (r // nz) * nz)


@wp.func
def cell_frac(frac: wp.array4d[float], c: wp.vec4i, nx: int, ny: int, nz: int):
    """Ice fraction of cell c, 0 outside the block."""
    if c[1] < 0 or c[1] >= nx or c[2] < 0 or c[2] >= ny or c[3] < 0 or c[3] >= nz:
        return 0.0
    return frac[c[0], c[1], c[2], c[3]]


@wp.func
def face_terms(axis: int, c: wp.vec4i, side: int, f: float, nx: int, ny: int, nz: int, dx: float, k_ice: float,
               h_amb: float, u_wall: float, t_amb: float, frac: wp.array4d[float], h_top: wp.array3d[float],
               t_top: wp.array3d[float]):
    """What cell c (ice fraction f > 0) exchanges through its face on ``side`` (-1 or +1) of ``axis``:
    (G, R, T_R) with G [W/K] the conductance to the neighbour along the line (0 if the neighbour holds no ice) and
    R [W/K] a Robin conductance toward T_R [C] on the part of the face that is exposed or on the tank."""
    n = c
    if axis == 0:
        n = wp.vec4i(c[0], c[1] + side, c[2], c[3])
    elif axis == 1:
        n = wp.vec4i(c[0], c[1], c[2] + side, c[3])
    else:
        n = wp.vec4i(c[0], c[1], c[2], c[3] + side)
    fn = cell_frac(frac, n, nx, ny, nz)
    if axis == 2:
        if side < 0:
            if c[3] == 0:  # the block's bottom rests on the tank floor
                return wp.vec3(0.0, u_wall * dx * dx, t_amb)
            if fn > 0.0:
                return wp.vec3(k_ice * dx, 0.0, t_amb)
            return wp.vec3(0.0, h_amb * dx * dx, t_amb)  # an overhang's underside (not made by carving from above)
        if fn > 0.0:
            return wp.vec3(k_ice * dx, 0.0, t_amb)
        if c[3] == column_top(frac, c[0], c[1], c[2], nz):
            return wp.vec3(0.0, h_top[c[0], c[1], c[2]] * dx * dx, t_top[c[0], c[1], c[2]])
        return wp.vec3(0.0, h_amb * dx * dx, t_amb)
    outer = (axis == 0 and (n[1] < 0 or n[1] >= nx)) or (axis == 1 and (n[2] < 0 or n[2] >= ny))
    if outer:  # the block's outer side: on the tank wall (the particle levels' tank fits the block) and exposed
        return wp.vec3(0.0, (u_wall + h_amb) * dx * dx * f, t_amb)
    shared = wp.min(f, fn)
    return wp.vec3(k_ice * dx * shared, h_amb * dx * dx * wp.max(f - fn, 0.0), t_amb)


@wp.func
def face_slot(c: wp.vec4i, axis: int, side: int, nx: int, ny: int, nz: int):
    """Index into the per-face table of :func:`face_coefficients`: six faces per cell, (axis, side) = 2 axis + 0/1."""
    slot = 2 * axis
    if side > 0:
        slot += 1
    return (((c[0] * nx + c[1]) * ny + c[2]) * nz + c[3]) * 6 + slot


@wp.kernel
def face_coefficients(
    nx: int,
    ny: int,
    nz: int,
    dx: float,
    k_ice: float,
    h_amb: float,
    u_wall: float,
    t_amb: float,
    frac: wp.array4d[float],
    h_top: wp.array3d[float],
    t_top: wp.array3d[float],
    # Out:
    faces: wp.array[wp.vec3],
):
    """(G, R, T_R) of :func:`face_terms` for the six faces of every cell of ice, once per update (the fractions and
    top-face coefficients do not change during the line solves, which read them several times per cell)."""
    w, i, j, k = wp.tid()
    c = wp.vec4i(w, i, j, k)
    f = frac[w, i, j, k]
    for axis in range(3):
        for side in range(2):
            sgn = 2 * side - 1
            v = wp.vec3(0.0)
            if f > 0.0:
                v = face_terms(axis, c, sgn, f, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, frac, h_top, t_top)
            faces[face_slot(c, axis, sgn, nx, ny, nz)] = v


@wp.func
def row_coefficients(axis: int, c: wp.vec4i, p: int, n_line: int, pinned: int, nx: int, ny: int, nz: int, dx: float,
                     k_ice: float, cap: float, h_amb: float, u_wall: float, t_amb: float, dt: float,
                     frac: wp.array4d[float], faces: wp.array[wp.vec3], t_old: wp.array4d[float]):
    """(a, b, c, d) of cell c's row along the line: (C / dt + sum G + sum R) T'_c - sum G T'_n = C T_c / dt +
    sum R T_R for a cell of ice; T'_c = 0 for a cell pinned at the melting point; T'_c = T_c for one without ice."""
    f = frac[c[0], c[1], c[2], c[3]]
    if f <= 0.0:
        return wp.vec4(0.0, 1.0, 0.0, t_old[c[0], c[1], c[2], c[3]])
    if pinned != 0:
        return wp.vec4(0.0, 1.0, 0.0, 0.0)
    lo = faces[face_slot(c, axis, -1, nx, ny, nz)]
    hi = faces[face_slot(c, axis, 1, nx, ny, nz)]
    cdt = f * cap / dt
    a = float(0.0)
    cc = float(0.0)
    if p > 0:
        a = -lo[0]
    if p < n_line - 1:
        cc = -hi[0]
    return wp.vec4(a, cdt + lo[0] + hi[0] + lo[1] + hi[1], cc, cdt * t_old[c[0], c[1], c[2], c[3]] + lo[1] * lo[2]
                   + hi[1] * hi[2])


@wp.func
def cell_face_heat(axis: int, line: int, p: int, c: wp.vec4i, nx: int, ny: int, nz: int, dx: float, k_ice: float,
                   h_amb: float, u_wall: float, t_amb: float, dt: float, frac: wp.array4d[float],
                   faces: wp.array[wp.vec3], h_jet: wp.array3d[float], t_jet: wp.array3d[float],
                   t_new: wp.array4d[float]):
    """Heat [J] into cell c (holding ice) over the step through its two faces along ``axis`` at the solved
    temperatures: (total, the jets' part, the room's, the tank's), the faces' (G, R, T_R) from ``faces``."""
    xc = t_new[c[0], c[1], c[2], c[3]]
    total = float(0.0)
    q_jet = float(0.0)
    q_amb = float(0.0)
    q_wall = float(0.0)
    for side in range(2):
        sgn = 2 * side - 1
        ft = faces[face_slot(c, axis, sgn, nx, ny, nz)]
        if ft[0] > 0.0:
            cn = line_cell(axis, line, p + sgn, nx, ny, nz)
            total += dt * ft[0] * (t_new[cn[0], cn[1], cn[2], cn[3]] - xc)
        if ft[1] > 0.0:
            q = dt * ft[1] * (ft[2] - xc)
            total += q
            is_top = axis == 2 and sgn > 0 and c[3] == column_top(frac, c[0], c[1], c[2], nz)
            on_tank = axis == 2 and sgn < 0 and c[3] == 0
            outer = (axis == 0 and (c[1] + sgn < 0 or c[1] + sgn >= nx)) or (
                axis == 1 and (c[2] + sgn < 0 or c[2] + sgn >= ny))
            if is_top:
                qj = dt * h_jet[c[0], c[1], c[2]] * dx * dx * (t_jet[c[0], c[1], c[2]] - xc)
                q_jet += qj
                q_amb += q - qj
            elif on_tank:
                q_wall += q
            elif outer:  # the block's outer side: the tank's U and the room's h_amb share it
                q_wall += q * u_wall / (u_wall + h_amb)
                q_amb += q * h_amb / (u_wall + h_amb)
            else:
                q_amb += q
    return wp.vec4(total, q_jet, q_amb, q_wall)


@wp.kernel
def line_solve(
    axis: int,
    n_line: int,
    nx: int,
    ny: int,
    nz: int,
    dx: float,
    k_ice: float,
    cap: float,
    h_amb: float,
    u_wall: float,
    t_amb: float,
    dt: float,
    frac: wp.array4d[float],
    faces: wp.array[wp.vec3],
    h_jet: wp.array3d[float],
    t_jet: wp.array3d[float],
    t_old: wp.array4d[float],
    # Scratch:
    cp: wp.array4d[float],
    dp: wp.array4d[float],
    pin: wp.array4d[wp.int32],
    # Out:
    t_new: wp.array4d[float],
    melt_energy: wp.array4d[float],
    heat_log: wp.array2d[wp.float64],
):
    """One implicit (backward Euler) step of conduction along every line of ``axis``, with the phase change inside
    it: exposed and tank faces are implicit Robin terms, and a cell that reaches the melting point is pinned there.

    Pass 1 solves the line as ice alone; every cell that it puts above 0 C is pinned at 0 C (a Dirichlet row) and
    the line is solved again, releasing pinned cells whose balance is not latent heat, until none is released
    (at most MAX_PASSES solves). A pinned cell's energy balance over the step -- the heat its faces along this
    axis bring at T = 0, less the sensible heat that took it from T_c to 0 -- is latent heat, added to
    ``melt_energy`` [J] for :func:`melt_cells`. So the heat that melts a cell never warms it above 0 C and never
    conducts on from there (splitting the phase change from the solve instead let a jet-heated top cell reach tens
    of kelvin above 0 within an env step at G = 50, Stefan number ~10, and pass most of its heat into the block:
    replaying the tracer's actions of the surface-flux level, the letters came out 0.27 of the target depth off
    on average, against 0.012 with the pinning). Each line is a
    diagonally dominant M-matrix (Thomas algorithm). Then the Robin heats dt R (T_R - T') are booked per world:
    on the top faces split into the jets' and the room's share, elsewhere the room's or the tank's."""
    line = wp.tid()
    any_pin = int(0)
    for it in range(MAX_PASSES):
        if it > 0 and any_pin == 0:  # nothing on this line reached the melting point: pass 1 is the solution
            break
        prev_c = float(0.0)
        prev_d = float(0.0)
        for p in range(n_line):
            c = line_cell(axis, line, p, nx, ny, nz)
            pinned = int(0)
            if it > 0:
                pinned = pin[c[0], c[1], c[2], c[3]]
            r = row_coefficients(axis, c, p, n_line, pinned, nx, ny, nz, dx, k_ice, cap, h_amb, u_wall, t_amb, dt,
                                 frac, faces, t_old)
            m = r[1] - r[0] * prev_c
            prev_c = r[2] / m
            prev_d = (r[3] - r[0] * prev_d) / m
            cp[c[0], c[1], c[2], c[3]] = prev_c
            dp[c[0], c[1], c[2], c[3]] = prev_d
        x = float(0.0)
        for pp in range(n_line):
            p = n_line - 1 - pp
            c = line_cell(axis, line, p, nx, ny, nz)
            if p == n_line - 1:
                x = dp[c[0], c[1], c[2], c[3]]
            else:
                x = dp[c[0], c[1], c[2], c[3]] - cp[c[0], c[1], c[2], c[3]] * x
            t_new[c[0], c[1], c[2], c[3]] = x
            if it == 0:
                melting = wp.where(x > 0.0 and frac[c[0], c[1], c[2], c[3]] > 0.0, 1, 0)
                pin[c[0], c[1], c[2], c[3]] = melting
                any_pin = wp.max(any_pin, melting)
        if it > 0:
            # Pass 1 overestimates which cells melt (an unpinned melting cell is hotter than 0 C and heats its
            # neighbours more): release every pinned cell whose balance is not latent heat, and solve again.
            released = int(0)
            for p in range(n_line):
                c = line_cell(axis, line, p, nx, ny, nz)
                if pin[c[0], c[1], c[2], c[3]] != 0:
                    q = cell_face_heat(axis, line, p, c, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, dt, frac,
                                       faces, h_jet, t_jet, t_new)
                    if q[0] + frac[c[0], c[1], c[2], c[3]] * cap * t_old[c[0], c[1], c[2], c[3]] < 0.0:
                        pin[c[0], c[1], c[2], c[3]] = 0
                        released = 1
            if released == 0:
                break
    q_jet = float(0.0)
    q_amb = float(0.0)
    q_wall = float(0.0)
    w = int(0)
    for p in range(n_line):
        c = line_cell(axis, line, p, nx, ny, nz)
        w = c[0]
        f = frac[c[0], c[1], c[2], c[3]]
        if f <= 0.0:
            continue
        q = cell_face_heat(axis, line, p, c, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, dt, frac, faces, h_jet,
                           t_jet, t_new)
        q_jet += q[1]
        q_amb += q[2]
        q_wall += q[3]
        if pin[c[0], c[1], c[2], c[3]] != 0:
            latent_in = q[0] + f * cap * t_old[c[0], c[1], c[2], c[3]]
            if latent_in >= 0.0:  # what the faces brought less the sensible heat from T_c to 0
                melt_energy[c[0], c[1], c[2], c[3]] = melt_energy[c[0], c[1], c[2], c[3]] + latent_in
            else:  # still short after MAX_PASSES: keep the heat as sensible heat (energy conserved)
                t_new[c[0], c[1], c[2], c[3]] = t_old[c[0], c[1], c[2], c[3]] + q[0] / (f * cap)
    wp.atomic_add(heat_log, w, C_JET, wp.float64(q_jet))
    wp.atomic_add(heat_log, w, C_AMB, wp.float64(q_amb))
    wp.atomic_add(heat_log, w, C_WALL, wp.float64(q_wall))


@wp.kernel
def melt_cells(
    cap: float,
    latent: float,
    melt_energy: wp.array4d[float],
    frac: wp.array4d[float],
    temp: wp.array4d[float],
    heat_log: wp.array2d[wp.float64],
):
    """The latent heat a cell took this update (``melt_energy`` [J], from :func:`line_solve`, plus any sensible
    heat above 0 C: a neighbour of a pinned cell can end a solve slightly above it) melts f by E / latent (latent =
    the cell's latent heat at f = 1 [J]); an emptied cell's leftover leaves with the melt water (booked as drained
    heat: the ice's enthalpy changes by the jets', room's and tank's heat less it)."""
    w, i, j, k = wp.tid()
    e = melt_energy[w, i, j, k]
    f = frac[w, i, j, k]
    if f <= 0.0:
        return
    t = temp[w, i, j, k]
    if e <= 0.0 and t <= 0.0:
        return
    # a cell that melted in one line solve may have lost sensible heat in a later one: it pays that first
    e += f * cap * t
    if e <= 0.0:
        temp[w, i, j, k] = e / (f * cap)
        return
    temp[w, i, j, k] = 0.0
    melt = e / latent
    if melt >= f:
        wp.atomic_add(heat_log, w, C_DRAINED, wp.float64(e - f * latent))
        frac[w, i, j, k] = 0.0
    else:
        frac[w, i, j, k] = f - melt


class ColumnModel:
    """The column level's state and update for ``n_worlds`` copies of one block (host side).

    Args:
        cfg: the SimConfig (spacing, ice_thermal_factor G, ambient temperature, wall and room coefficients, the
            emitter's jet constants through sim/emitters.py jet_kernel_constants).
        size: the block's cells (nx, ny, nz) at ``cfg.spacing``.
        origin: the block's lower corner [m] (emitter positions are in the same frame).
        temperature: the ice's initial temperature [C] (<= 0).
        materials: the media table (sim.DEFAULT_MATERIALS or a scene's), ice's entry used.
        n_emitters, n_worlds: emitters per world and worlds.
    """

    def __init__(self, cfg, size: tuple[int, int, int], origin, temperature: float, materials, n_emitters: int,
                 n_worlds: int = 1, device=None):
        from .emitters import jet_kernel_constants
        from .materials import Material

        nx, ny, nz = (int(v) for v in size)
        if min(nx, ny, nz) < 1 or max(nx, ny, nz) > MAX_LINE:
            raise ValueError(f"size must be 3 cell counts in [1, {MAX_LINE}], got {size!r}")
        if not temperature <= 0.0:
            raise ValueError(f"temperature must be <= 0 C (ice), got {temperature!r}")
        self.cfg, self.device = cfg, device
        self.size, self.n_worlds, self.n_emitters = (nx, ny, nz), int(n_worlds), int(n_emitters)
        self.origin = wp.vec3(*origin)
        dx = cfg.spacing
        ice = materials[Material.ICE]
        G = cfg.ice_thermal_factor * cfg.thermal_factor
        #: a full cell's heat capacity [J/K] and latent heat [J], the ice's conductivity [W/(m K)]
        self.cap = ice.thermal_density * ice.heat_capacity * dx**3 / G
        self.latent = ice.thermal_density * ice.latent_heat * dx**3 / G
        self.k_ice = ice.conductivity
        shape = (self.n_worlds, nx, ny, nz)
        self.frac = wp.full(shape, 1.0, dtype=float, device=device)
        self.temp = wp.full(shape, float(temperature), dtype=float, device=device)
        self._t1 = wp.zeros(shape, dtype=float, device=device)
        self._cp = wp.zeros(shape, dtype=float, device=device)
        self._dp = wp.zeros(shape, dtype=float, device=device)
        self._pin = wp.zeros(shape, dtype=wp.int32, device=device)
        self._melt = wp.zeros(shape, dtype=float, device=device)
        #: (G, R, T_R) of every cell's six faces this update (face_coefficients)
        self._faces = wp.zeros(6 * self.n_worlds * nx * ny * nz, dtype=wp.vec3, device=device)
        cols = (self.n_worlds, nx, ny)
        self._h_top, self._t_top = wp.zeros(cols, dtype=float, device=device), wp.zeros(cols, dtype=float,
                                                                                          device=device)
        self._h_jet, self._t_jet = wp.zeros(cols, dtype=float, device=device), wp.zeros(cols, dtype=float,
                                                                                          device=device)
        self.heat_log = wp.zeros((self.n_worlds, N_LOG), dtype=wp.float64, device=device)
        self.jet = jet_kernel_constants(cfg, device)
        ne = max(1, self.n_emitters * self.n_worlds)
        self.emitter_position = wp.zeros(ne, dtype=wp.vec3, device=device)
        self.emitter_direction = wp.array(np.tile([0.0, 0.0, -1.0], (ne, 1)), dtype=wp.vec3, device=device)
        self.emitter_power = wp.zeros(ne, dtype=float, device=device)
        self.time = 0.0

    def step(self, dt: float) -> None:
        """Advance every world by ``dt`` [s] in one implicit update (top-face coefficients, the z, x and y line
        solves, melting)."""
        if not (dt > 0.0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        cfg, (nx, ny, nz), nw, dev = self.cfg, self.size, self.n_worlds, self.device
        e = cfg.emitter
        wp.launch(top_face_coefficients, (nw, nx, ny),
                  inputs=[nx, ny, nz, cfg.spacing, self.origin, self.n_emitters, e.reach, *self.jet,
                          e.max_temperature_rise, cfg.ambient_temperature, cfg.ambient_heat_transfer,
                          self.emitter_position, self.emitter_direction, self.emitter_power, self.frac],
                  outputs=[self._h_top, self._t_top, self._h_jet, self._t_jet], device=dev)
        wp.launch(face_coefficients, (nw, nx, ny, nz),
                  inputs=[nx, ny, nz, cfg.spacing, self.k_ice, cfg.ambient_heat_transfer, cfg.wall_heat_transfer,
                          cfg.ambient_temperature, self.frac, self._h_top, self._t_top],
                  outputs=[self._faces], device=dev)
        src, dst = self.temp, self._t1
        self._melt.zero_()
        for axis, n_line, lines in ((2, nz, nw * nx * ny), (0, nx, nw * ny * nz), (1, ny, nw * nx * nz)):
            wp.launch(line_solve, lines,
                      inputs=[axis, n_line, nx, ny, nz, cfg.spacing, self.k_ice, self.cap, cfg.ambient_heat_transfer,
                              cfg.wall_heat_transfer, cfg.ambient_temperature, dt, self.frac, self._faces,
                              self._h_jet, self._t_jet, src, self._cp, self._dp, self._pin],
                      outputs=[dst, self._melt, self.heat_log], device=dev)
            src, dst = dst, src
        self.temp, self._t1 = src, dst  # the last solve's output is the state (no copy back)
        wp.launch(melt_cells, (nw, nx, ny, nz), inputs=[self.cap, self.latent, self._melt],
                  outputs=[self.frac, self.temp, self.heat_log], device=dev)
        self.time += dt

    def enthalpy(self):
        """Enthalpy of each world's ice [J] relative to ice at 0 C (sensible heat of what is left, latent heat of
        what melted: f cap T + (1 - f) latent per cell), (n_worlds,) float64."""
        f = self.frac.numpy().astype(np.float64)
        t = self.temp.numpy().astype(np.float64)
        return (f * self.cap * t + (1.0 - f) * self.latent).sum(axis=(1, 2, 3))

    def top_heights(self):
        """Top of each column's ice above the block's bottom [m], (n_worlds, ny, nx) like sim depth maps."""
        f = self.frac.numpy()
        dx = self.cfg.spacing
        present = f > 0.0
        nz = f.shape[3]
        k = np.where(present.any(axis=3), nz - 1 - np.argmax(present[..., ::-1], axis=3), -1)
        ftop = np.take_along_axis(f, np.maximum(k, 0)[..., None], axis=3)[..., 0]
        top = np.where(k >= 0, (k + ftop) * dx, 0.0)
        return np.transpose(top, (0, 2, 1))


class ColumnSimulation(EmitterAccess):
    """The ``column`` level behind the :class:`sim.Simulation` interface the env uses: one anchored ice block under
    emitters, in ``n_worlds`` copies, on :class:`ColumnModel`. ``SceneBuilder.build`` returns it for a config whose
    ``solver`` is "column"; any other scene is refused there.

    One :meth:`step` is one implicit update, whatever its duration. The read-backs mirror the particle levels':
    depth maps of the block's top face, the per-world ledger (heat_emitter = the jets' heat, heat_ambient the
    room's, heat_wall the tank's; total_enthalpy includes what drained), and for rendering the cells as pseudo
    particles (``positions``: cell centres, ``media``: ice, ``active``: cells that hold ice, ``liquid_fraction``:
    1 - f). ``layers``: the box's lattice layers along x, y, z (sim.builder.box_layers)."""

    def __init__(self, builder, layers: tuple[int, int, int], device=None, n_worlds: int = 1):
        from .materials import Material

        cfg = builder.config
        boxes = builder.boxes
        if len(boxes) != 1 or boxes[0].medium != Material.ICE or boxes[0].indices is not None \
                or not boxes[0].anchored or boxes[0].fixed_temperature or builder._air_fill is not None:
            what = ", ".join(f"{b.medium.name.lower()} {'mesh' if b.indices is not None else 'box'}"
                             for b in boxes) or "nothing"
            raise ValueError(f"the column level (solver='column') models one anchored ice box under emitters; this "
                             f"scene has {what}{' and air' if builder._air_fill is not None else ''}: use another "
                             f"preset (surface_flux for heat only)")
        box = boxes[0]
        dx = cfg.spacing
        size = tuple(int(n) for n in layers)
        centre = [0.5 * (box.lo[k] + box.hi[k]) for k in range(3)]
        origin = tuple(centre[k] - 0.5 * size[k] * dx for k in range(2)) + (box.lo[2],)
        if box.temperature > 0.0:
            raise ValueError(f"the column level's ice starts at or below 0 C, got temperature={box.temperature}")
        self.config, self.n_worlds = cfg, int(n_worlds)
        self.device = wp.get_device(device).alias if device is not None else wp.get_device().alias
        self.materials = builder.materials
        self.emitters = EmitterControl(builder.emitters, self.n_worlds, builder.tank_lo, builder.tank_hi, self.device)
        self.model = ColumnModel(cfg, size, origin, box.temperature, builder.materials, len(builder.emitters),
                                 self.n_worlds, self.device)
        c = self.emitters.device
        self.model.emitter_position = c.emitter_position
        self.model.emitter_direction = c.emitter_direction
        self.model.emitter_power = c.emitter_power
        self.resolution = tuple(box.depth_map) if box.depth_map is not None else size[:2]
        if size[0] % self.resolution[0] or size[1] % self.resolution[1]:
            raise ValueError(f"depth_map {self.resolution} must divide the block's {size[:2]} columns at the column "
                             f"level")
        self._ice = builder.materials[Material.ICE]
        self._origin, self._size = np.array(origin), size
        self._initial = (self.model.frac.numpy().copy(), self.model.temp.numpy().copy())
        self._e0 = self.model.enthalpy()
        self.time = 0.0
        self.world_time = np.zeros(self.n_worlds)
        self._last_jet = np.zeros(self.n_worlds)
        self._power_w = np.zeros(self.n_worlds)

    # Control: n_emitters, set_emitter(s), emitter_state, _check_world come from sim.control.EmitterAccess
    @property
    def n_particles(self) -> int:
        """Cells in all worlds (the level has no particles; cells are its unit of work)."""
        return int(np.prod(self._size)) * self.n_worlds

    # Stepping ----------------------------------------------------------------------------------------
    def step(self, duration: float) -> int:
        """Advance every world by ``duration`` seconds in one implicit update; returns 1 (the update count).

        Raises:
            UnstableSimulationError: if a temperature became non-finite (with ``worlds`` listing them).
        """
        import math

        from .stability import UnstableSimulationError

        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.emitters.upload()
        self.model.step(float(duration))
        self.time += duration
        self.world_time += duration
        jet = self.model.heat_log.numpy()[:, C_JET]
        self._power_w = (jet - self._last_jet) / duration
        self._last_jet = jet.copy()
        t = self.model.temp.numpy()
        bad = ~np.isfinite(t).all(axis=(1, 2, 3))
        if bad.any():
            err = UnstableSimulationError(f"non-finite temperatures in worlds {np.nonzero(bad)[0].tolist()}")
            err.worlds = np.nonzero(bad)[0]
            raise err
        return 1

    def reset(self, worlds=None) -> None:
        """Restore the block and emitters as built, in every world or in ``worlds`` (indices or a boolean mask)."""
        sel = np.ones(self.n_worlds, dtype=bool)
        if worlds is not None:
            sel = np.zeros(self.n_worlds, dtype=bool)
            sel[np.asarray(worlds)] = True
        f, t = self.model.frac.numpy(), self.model.temp.numpy()
        f[sel], t[sel] = self._initial[0][sel], self._initial[1][sel]
        self.model.frac.assign(f)
        self.model.temp.assign(t)
        log = self.model.heat_log.numpy()
        log[sel] = 0.0
        self.model.heat_log.assign(log)
        self.emitters.reset(sel)
        if worlds is None:
            self.time = 0.0
        self.world_time[sel] = 0.0
        self._last_jet[sel] = 0.0
        self._power_w[sel] = 0.0

    # Read-backs --------------------------------------------------------------------------------------
    def depth_maps(self, block: int = 0) -> np.ndarray:
        """Carved depth [m] of the block's top face in every world, (n_worlds, ny, nx): the block's height minus
        the highest ice of each map cell."""
        if block != 0:
            raise ValueError(f"block must be in [0, 1), got {block!r}")
        top = self.model.top_heights()  # (W, ny_c, nx_c)
        nx, ny = self.resolution
        W, ny_c, nx_c = top.shape
        top = top.reshape(W, ny, ny_c // ny, nx, nx_c // nx).max(axis=(2, 4))
        return np.maximum(self._size[2] * self.config.spacing - top, 0.0)

    def depth_map(self, block: int = 0, world: int = 0) -> np.ndarray:
        return self.depth_maps(block)[self._check_world(world)]

    def ledger_arrays(self) -> dict:
        log = self.model.heat_log.numpy()
        f = self.model.frac.numpy().astype(np.float64)
        melted = (1.0 - f).sum(axis=(1, 2, 3)) * self._ice.rest_density * self.config.spacing**3
        total = self.model.enthalpy() + log[:, C_DRAINED]
        d = dict(total_enthalpy=total, initial_enthalpy=self._e0.copy(), heat_emitter=log[:, C_JET].copy(),
                 heat_wall=log[:, C_WALL].copy(), heat_ambient=log[:, C_AMB].copy(),
                 heat_fixed=np.zeros(self.n_worlds), melted_mass=melted, drained_mass=melted.copy(),
                 emitter_power_w=self._power_w.copy())
        d["balance_error"] = total - self._e0 - log[:, :3].sum(axis=1)
        return d

    def energy_ledger(self, world: int = 0) -> dict:
        w = self._check_world(world)
        return {k: float(v[w]) for k, v in self.ledger_arrays().items()}

    def _cells(self) -> np.ndarray:
        nx, ny, nz = self._size
        dx = self.config.spacing
        i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
        c = self._origin + (np.stack([i, j, k], axis=-1).reshape(-1, 3) + 0.5) * dx
        return np.tile(c, (self.n_worlds, 1))

    def positions(self) -> np.ndarray:
        """Cell centres [m], (cells, 3), world-major (the renderer's pseudo particles)."""
        return self._cells()

    def media(self) -> np.ndarray:
        from .materials import Material

        return np.full(self.n_particles, int(Material.ICE), dtype=np.int32)

    def active(self) -> np.ndarray:
        return (self.model.frac.numpy().reshape(-1) > 0.0).astype(np.int32)

    def liquid_fraction(self) -> np.ndarray:
        return 1.0 - self.model.frac.numpy().reshape(-1)

    def temperatures(self) -> np.ndarray:
        return self.model.temp.numpy().reshape(-1).copy()

    # Snapshots ---------------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The whole state as host arrays (cells, ledger, clocks, emitters); :meth:`restore` puts it back."""
        return dict(frac=self.model.frac.numpy().copy(), temp=self.model.temp.numpy().copy(),
                    heat_log=self.model.heat_log.numpy().copy(), time=np.float64(self.time),
                    world_time=self.world_time.copy(), last_jet=self._last_jet.copy(), power_w=self._power_w.copy(),
                    n_worlds=np.int64(self.n_worlds), size=np.array(self._size), **self.emitters.snapshot())

    def restore(self, snap: dict) -> None:
        if int(snap.get("n_worlds", -1)) != self.n_worlds or tuple(np.asarray(snap.get("size", ()))) != self._size:
            raise ValueError("snapshot of another block or world count does not fit this column simulation")
        self.model.frac.assign(np.asarray(snap["frac"]))
        self.model.temp.assign(np.asarray(snap["temp"]))
        self.model.heat_log.assign(np.asarray(snap["heat_log"]))
        self.time = float(snap["time"])
        self.world_time[:] = snap["world_time"]
        self._last_jet[:] = snap["last_jet"]
        self._power_w[:] = snap["power_w"]
        self.emitters.restore(snap)

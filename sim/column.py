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

Melting. After the three solves a cell above 0 C melts with its excess: f C T of sensible heat turns into latent
heat, f drops by that over the cell's latent heat per fraction, T returns to 0. The phase change is split from the
conduction: within one update a melting cell conducts as ice at T > 0 C before its excess melts it, which
overestimates what it passes to the cell below by the sensible heat of that excess (small when the Stefan number
c dT / L is: 0.006 per kelvin). A cell whose ice is gone hands what is left of its excess to the drained water (the
ledger books it), as the particle levels' drained particles do.

Every world's every cell is one thread per pass, every line one thread per solve: all worlds of a batched env in
one set of launches. Nothing here reads back to the host.
"""

from __future__ import annotations

import warp as wp

from .emitters import cone_coordinates, jet_heat_flux
from .kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

#: Most cells along one line (the Thomas algorithm's scratch lives in registers-sized local arrays)
MAX_LINE = 256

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


@wp.func
def vertical_area(fa: float, fb: float, dx: float):
    """Area [m^2] of the vertical face between two side-by-side cells of ice fractions fa, fb: the ice of both
    reaches up to min(fa, fb) dx from the common bottom."""
    return dx * dx * wp.min(fa, fb)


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
    h_top: wp.array3d[float],
    t_top: wp.array3d[float],
    h_jet: wp.array3d[float],
    t_jet: wp.array3d[float],
    t_old: wp.array4d[float],
    # Scratch (each element written once per launch):
    cp: wp.array4d[float],
    dp: wp.array4d[float],
    # Out:
    t_new: wp.array4d[float],
    heat_log: wp.array2d[wp.float64],
):
    """One implicit (backward Euler) step of conduction along every line of ``axis``, exposed and tank faces as
    implicit Robin terms: for each cell of ice, (C / dt + sum G + sum R) T'_c - sum G T'_n = C T_c / dt + sum R T_R,
    C = f cap [J/K]; cells without ice keep their value. Solved by the Thomas algorithm per line (a diagonally
    dominant M-matrix), then the Robin heats dt R (T_R - T') booked per world: on the top faces split into the
    jets' and the room's share, elsewhere the room's or the tank's."""
    line = wp.tid()
    prev_c = float(0.0)
    prev_d = float(0.0)
    for p in range(n_line):
        c = line_cell(axis, line, p, nx, ny, nz)
        f = frac[c[0], c[1], c[2], c[3]]
        t0 = t_old[c[0], c[1], c[2], c[3]]
        a = float(0.0)
        b = float(1.0)
        cc = float(0.0)
        d = t0
        if f > 0.0:
            lo = face_terms(axis, c, -1, f, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, frac, h_top, t_top)
            hi = face_terms(axis, c, 1, f, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, frac, h_top, t_top)
            cdt = f * cap / dt
            b = cdt + lo[0] + hi[0] + lo[1] + hi[1]
            d = cdt * t0 + lo[1] * lo[2] + hi[1] * hi[2]
            if p > 0:
                a = -lo[0]
            if p < n_line - 1:
                cc = -hi[0]
        m = b - a * prev_c
        prev_c = cc / m
        prev_d = (d - a * prev_d) / m
        cp[c[0], c[1], c[2], c[3]] = prev_c
        dp[c[0], c[1], c[2], c[3]] = prev_d
    x = float(0.0)
    q_jet = float(0.0)
    q_amb = float(0.0)
    q_wall = float(0.0)
    w = int(0)
    for pp in range(n_line):
        p = n_line - 1 - pp
        c = line_cell(axis, line, p, nx, ny, nz)
        w = c[0]
        if p == n_line - 1:
            x = dp[c[0], c[1], c[2], c[3]]
        else:
            x = dp[c[0], c[1], c[2], c[3]] - cp[c[0], c[1], c[2], c[3]] * x
        t_new[c[0], c[1], c[2], c[3]] = x
        f = frac[c[0], c[1], c[2], c[3]]
        if f > 0.0:
            for side in range(2):
                sgn = 2 * side - 1
                ft = face_terms(axis, c, sgn, f, nx, ny, nz, dx, k_ice, h_amb, u_wall, t_amb, frac, h_top, t_top)
                if ft[1] > 0.0:
                    q = dt * ft[1] * (ft[2] - x)
                    is_top = axis == 2 and sgn > 0 and c[3] == column_top(frac, c[0], c[1], c[2], nz)
                    on_tank = (axis == 2 and sgn < 0 and c[3] == 0)
                    if is_top:
                        qj = dt * h_jet[c[0], c[1], c[2]] * dx * dx * (t_jet[c[0], c[1], c[2]] - x)
                        q_jet += qj
                        q_amb += q - qj
                    elif on_tank:
                        q_wall += q
                    elif axis != 2 and ((axis == 0 and (c[1] + sgn < 0 or c[1] + sgn >= nx))
                                        or (axis == 1 and (c[2] + sgn < 0 or c[2] + sgn >= ny))):
                        # outer side: the tank's U and the room's h_amb share it
                        q_wall += q * u_wall / (u_wall + h_amb)
                        q_amb += q * h_amb / (u_wall + h_amb)
                    else:
                        q_amb += q
    wp.atomic_add(heat_log, w, C_JET, wp.float64(q_jet))
    wp.atomic_add(heat_log, w, C_AMB, wp.float64(q_amb))
    wp.atomic_add(heat_log, w, C_WALL, wp.float64(q_wall))


@wp.kernel
def melt_cells(
    cap: float,
    latent: float,
    frac: wp.array4d[float],
    temp: wp.array4d[float],
    heat_log: wp.array2d[wp.float64],
):
    """A cell above 0 C melts with its excess f cap T: its fraction drops by f cap T / latent (latent = the cell's
    latent heat at f = 1 [J]) and T returns to 0; an emptied cell's leftover excess leaves with the melt water."""
    w, i, j, k = wp.tid()
    f = frac[w, i, j, k]
    t = temp[w, i, j, k]
    if f <= 0.0 or t <= 0.0:
        return
    excess = f * cap * t
    melt = excess / latent
    if melt >= f:
        wp.atomic_add(heat_log, w, C_DRAINED, wp.float64(excess - f * latent))
        frac[w, i, j, k] = 0.0
    else:
        frac[w, i, j, k] = f - melt
    temp[w, i, j, k] = 0.0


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
        import numpy as np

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
        src, dst = self.temp, self._t1
        for axis, n_line, lines in ((2, nz, nw * nx * ny), (0, nx, nw * ny * nz), (1, ny, nw * nx * nz)):
            wp.launch(line_solve, lines,
                      inputs=[axis, n_line, nx, ny, nz, cfg.spacing, self.k_ice, self.cap, cfg.ambient_heat_transfer,
                              cfg.wall_heat_transfer, cfg.ambient_temperature, dt, self.frac, self._h_top,
                              self._t_top, self._h_jet, self._t_jet, src, self._cp, self._dp],
                      outputs=[dst, self.heat_log], device=dev)
            src, dst = dst, src
        if src is not self.temp:
            wp.copy(self.temp, src)
        wp.launch(melt_cells, (nw, nx, ny, nz), inputs=[self.cap, self.latent],
                  outputs=[self.frac, self.temp, self.heat_log], device=dev)
        self.time += dt

    def enthalpy(self):
        """Enthalpy of each world's ice [J] relative to ice at 0 C (sensible heat of what is left, latent heat of
        what melted: f cap T - (1 - f) latent per cell), (n_worlds,) float64."""
        import numpy as np

        f = self.frac.numpy().astype(np.float64)
        t = self.temp.numpy().astype(np.float64)
        return (f * self.cap * t + (1.0 - f) * self.latent).sum(axis=(1, 2, 3))

    def top_heights(self):
        """Top of each column's ice above the block's bottom [m], (n_worlds, ny, nx) like sim depth maps."""
        import numpy as np

        f = self.frac.numpy()
        dx = self.cfg.spacing
        present = f > 0.0
        nz = f.shape[3]
        k = np.where(present.any(axis=3), nz - 1 - np.argmax(present[..., ::-1], axis=3), -1)
        ftop = np.take_along_axis(f, np.maximum(k, 0)[..., None], axis=3)[..., 0]
        top = np.where(k >= 0, (k + ftop) * dx, 0.0)
        return np.transpose(top, (0, 2, 1))

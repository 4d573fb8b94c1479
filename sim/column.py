"""The ``column`` level's heat model: an ice block as a grid of columns of cells, implicit conduction (no particles).

Carving a block's top face needs the ice's storage (sensible and latent heat), conduction inside it and the heat
that reaches its exposed faces; drained melt water leaves as it forms. The particle levels carry all of it on an
SPH lattice under an explicit, stability-limited step; here the lattice's columns (side dx, at the particles'
sites) are a finite-volume grid and one update covers a whole env step:

* Column (i, j) of world w holds ice up to a height of ``hc`` cells above the block's bottom (drained melt lowers
  it; the particle levels' map convention ``z + dx (1/2 - f)`` of sim/metrics.py is the same top), in layers of
  dx, the top one filled to f = hc - k_top, each at a temperature T <= 0 C. A layer's heat capacity is
  f dx^3 rho c / G and its latent heat f dx^3 rho L / G (G the ice's speed-up, SimConfig.ice_thermal_factor).
* Conduction between the layers of a column (conductance k dx^2 / dx) and between neighbouring columns' layers
  through the face their ice shares (k dx^2 min(f_a, f_b) / dx). Exposed faces take a Robin flux
  h A (T_ref - T): the top face the surface-flux model's jet (sim/jet.py through sim/emitters.py: h(r) and the
  adiabatic wall temperature T_aw = T_amb + eta D (T_out - T_amb), facing as there, tabulated in r) plus the
  room's h_amb; the side faces of grooves (where a neighbour column is lower) and the block's outer sides the
  room's h_amb; faces on the tank (the bottom and outer sides, which the particle levels' Newton cooling reaches,
  sim/heat.py wall_cooling) the wall coefficient U toward T_amb.

Numerics. Backward Euler, split (Lie) into a vertical stage per column with every Robin face and the phase change
(:func:`_make_vertical`), then lateral stages along x and along y (:func:`_make_lateral`), each one-dimensional
and solved exactly by the Thomas algorithm: diagonally dominant M-matrices, so every stage is unconditionally
stable and keeps T within the range of its old values and reference temperatures. An env step at the default
G = 50 moves heat sqrt(alpha G dt) ~ 4 mm, about a cell, where an explicit step would need four substeps, and at
F = 200 or G = 1e4 a few hundred: each stage takes any dt. The error is first order in dt, like backward Euler
itself, and the faces' flux is taken at the cell's temperature, as the particle levels take it at the particle's,
first order in dx (tests/test_column.py measures both against the exact solution of a semi-infinite solid with a
convective face).

Multirate. The lateral stages run every LATERAL_EVERY-th update over the time since their last run, and a column
that no jet reaches is updated with them over its lag; a column under a jet is updated every update. What the
jets heat is therefore always current; the slow processes (the room's and the tank's heat, conduction inside the
block) take steps of LATERAL_EVERY updates, which implicit stages allow. A column's lag is kept as a mark (its
world's clock, the time since the last lateral stage, when the column was last updated), so a waiting column is
not written at all: between lateral stages the vertical and melting stages visit only the rows and columns the
jets can reach (:func:`jet_windows`), with results bit for bit those of visiting every column. Replaying the
tracer's actions of the surface-flux level (docs/simulator.md "The column level"), the melted mass is -0.7 / +0.2 /
+1.4 % off the reference with lateral stages every 2 / 4 / 8 updates (and a seeded random episode's +4.6 / +6.6 %
at 4 / 8, beyond the level's 5 % bound at 8).

Melting is inside the vertical solve. The top layer (the one the jets heat) takes the latent heat that holds it at
0 C, L0 = dt x_top / z_top from the solve as ice (x) and the response to a sink in the top layer (z: the last
pivot of the same forward sweep), as a softplus of width SMOOTH_K times its heat capacity so that the melt rate
is smooth in the jet's heat; a layer below it that the solve puts above 0 C (a warm room or tank) is pinned there
and the column solved again. Splitting the phase change from the solve instead let a jet-heated top cell reach
tens of kelvin above 0 C within an env step at G = 50 (Stefan number ~10) and conduct most of the jet's heat into
the block. A melting layer pays what the lateral stages take from it out of its latent heat; the latent heat then
melts the column from its top down (:func:`_make_melt`): a column whose top layer empties passes what is left to
the layer below it, and only what is left once the whole column is gone leaves with the drained water (the
ledger books it).

Every world's columns (lines) in one launch per stage, the launches recorded once and replayed, one read-back per
update (heights and per-world sums); on the CPU, ranges of worlds in parallel threads, and one thread per row of
columns. The stages' loops are unrolled over a column's layers, a world's emitters and a line's cells, and every
local is written once (no value overwritten after it was read), so that Warp's tape differentiates them:
:meth:`ColumnModel.rollout` gives an episode's heights and jet heats with their gradients with respect to every
update's emitter positions and powers (the adjoint kernels are built only for it).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from .control import EmitterAccess, EmitterControl
from .emitters import jet_depletion, jet_effectiveness, jet_heat_transfer_coefficient
from .kernels import MODULE_OPTIONS, cpu_threads

wp.set_module_options(MODULE_OPTIONS)

#: Most layers of a column (block height / spacing); the update's loops are unrolled over the block's layers
MAX_NZ = 24
#: Most columns along x or y; the lateral stage's loops are unrolled over a line
MAX_LINE = 128
#: Longest loop the CPU's forward variants unroll (:func:`_options`)
CPU_UNROLL = 1
#: Layers per thread of the lateral stage: their solves interleave (2 x faster than one layer per thread on the
#: CPU), and a block of more layers takes more threads, not a bigger kernel
LAYER_CHUNK = 4
#: Updates per lateral stage (conduction between columns, over the time since the last one)
LATERAL_EVERY = 4
#: Most emitters per world (the env's n_emitters limit); the jet loop is unrolled over the world's emitters
MAX_EMITTERS = 8
#: Radius [m] added in quadrature to the distance from a jet's axis: its gradient stays finite on the axis
RHO_EPS = 1.0e-6
#: Nodes of the jet's radial profile table over [0, r_max] (Catmull-Rom interpolation)
N_PROFILE = 512
#: Width [K] of the top layer's smooth onset of melting (its latent heat a softplus of the heat that would hold
#: it at 0 C, over SMOOTH_K times its heat capacity): the melt rate is smooth in the jet's heat (for gradients)
SMOOTH_K = 0.1
#: A layer below the top is pinned at the melting point when the solve puts it above this [C]: layers left at 0 C
#: under a melted top come out of the solve a rounding error above it
WARM_K = 1.0e-5
#: A column with no jet on it whose layers are all within this of the room's temperature [K] is left as it is,
#: and so is a line whose cells are all within this of each other (their update would change nothing above it);
#: the tape's rollout skips none
QUIET_K = 1.0e-4


#: Per-world sums at the end of each world's read-back row (float32): the update's heat [J] through the top faces
#: from the jets, from the room (all exposed faces), from the tank, what drained beyond an emptied column, and the
#: ice's enthalpy after the update [J] (relative to ice at 0 C: sensible heat of its layers, latent heat of what
#: melted). The row's first nx * ny entries are the columns' ice heights [cells].
S_JET, S_AMB, S_WALL, S_DRAINED, S_ENTHALPY = range(5)
N_SUM = 5

#: Columns of ColumnModel.heat_log (per world, float64, cumulative [J])
C_JET, C_AMB, C_WALL, C_DRAINED = range(4)


@wp.kernel
def jet_profile_table(r_max: float, jet_a: wp.vec4, jet_b: wp.vec4, jet_c: wp.vec3, depletion: wp.array[float],
                      # Out:
                      table: wp.array[wp.vec2]):
    """(h, h eta D) of the surface-flux model's jet at N_PROFILE radii over [0, r_max] (sim/emitters.py: h(r) of
    jet_heat_transfer_coefficient, eta of jet_effectiveness, D of jet_depletion): the column update interpolates
    them instead of evaluating two powers per column and emitter."""
    n = wp.tid()
    r = r_max * float(n) / float(table.shape[0] - 1)
    h = jet_heat_transfer_coefficient(r, jet_a, jet_b)
    table[n] = wp.vec2(h, h * jet_effectiveness(r, jet_c) * jet_depletion(r, r_max, depletion))


@wp.func
def jet_on_top(x: wp.vec3, p: wp.vec3, d: wp.vec3, power: float, reach: float, r_max: float,
               profile: wp.array[wp.vec2], dt_max: float, t_amb: float):
    """(h, h T_aw) of one emitter's jet on a horizontal face at x [W/(m^2 K)], [W/m^2]: the surface-flux model's
    q = h(r) [T_amb - T + eta D (T_out - T_amb)] (sim/emitters.py jet_heat_flux) written as h (T_aw - T),
    T_aw = T_amb + eta D power dt_max, times the face's facing max(-d_z, 0); zero beyond the cone's reach or r_max."""
    rel = x - p
    s = wp.dot(rel, d)
    perp = rel - d * s
    rho = wp.sqrt(wp.dot(perp, perp) + RHO_EPS * RHO_EPS)
    facing = wp.max(-d[2], 0.0)
    if s <= 0.0 or s > reach or rho >= r_max or facing <= 0.0:
        return wp.vec2(0.0, 0.0)
    n = profile.shape[0]
    u = rho / r_max * float(n - 1)
    k = wp.min(int(u), n - 2)
    f = u - float(k)
    # Catmull-Rom through the nodes k-1..k+2 (ends repeated): C1 in r, so the gradient along a path is continuous
    p0 = profile[wp.max(k - 1, 0)]
    p1 = profile[k]
    p2 = profile[k + 1]
    p3 = profile[wp.min(k + 2, n - 1)]
    f2 = f * f
    f3 = f2 * f
    v = 0.5 * (2.0 * p1 + (p2 - p0) * f + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * f2
               + (3.0 * p1 - p0 - 3.0 * p2 + p3) * f3)
    return wp.vec2(v[0], v[0] * t_amb + v[1] * power * dt_max) * facing


@wp.func
def exposed_side(k: int, top: float, h_neighbour: float):
    """Height [cells] of layer k's side face (from k to ``top``) above a neighbour column of height ``h_neighbour``
    [cells]: the part that faces the room."""
    return wp.max(0.0, top - wp.max(float(k), h_neighbour))


def _typed(fn, **types):
    """``fn`` with its string annotations named in ``types`` resolved to those (this module's annotations are
    strings, and a variant's vector types are its own)."""
    fn.__annotations__ = {k: types.get(v, v) if isinstance(v, str) else v for k, v in fn.__annotations__.items()}
    return fn


_KERNELS: dict = {}


def _cached(key, make):
    if key not in _KERNELS:
        _KERNELS[key] = make()
    return _KERNELS[key]


def _options(backward: bool, cpu: bool = False) -> dict:
    """Module options of a variant: the tape's (``backward``) and CUDA's loops unrolled (Warp's adjoint needs
    each local written once; on the GPU unrolled vectors stay in registers), the CPU's forward loops left as
    loops (fully unrolled, a lateral line's code outgrew the instruction cache: 2.5 x slower, same results)."""
    unroll = CPU_UNROLL if cpu and not backward else MAX_LINE
    return {**MODULE_OPTIONS, "enable_backward": bool(backward), "max_unroll": unroll}


def vertical_kernels(nz: int, n_emitters: int, backward: bool = False):
    """(per column, per row) kernels of the update's first stage for blocks of ``nz`` layers and worlds of
    ``n_emitters`` emitters: each column's jet, exposed faces and vertical conduction with the phase change inside
    (loops unrolled over both counts, each variant in its own Warp module so that adding one recompiles nothing
    else); ``backward`` builds the adjoint for Warp's tape (:meth:`ColumnModel.rollout`)."""
    return _cached(("vertical", int(nz), int(n_emitters), bool(backward)),
                   lambda: _make_vertical(int(nz), int(n_emitters), bool(backward)))


def _make_vertical(NZ: int, NE: int, backward: bool):
    vz = wp.types.vector(length=NZ, dtype=float)  # a column's layers
    tag = f"nz{NZ}_ne{NE}{'_grad' if backward else ''}"

    def sweep(diag: vz, rhs: vz, pin: vz, g: float, ktop: int):
        """Forward elimination of the Thomas algorithm for the column's tridiagonal system (diag_k, couplings -g to
        the layers above and below, layers 0..ktop; an M-matrix, no pivoting) with pinned layers (pin_k = 1) held
        at 0 C. Returns (cp, dp, 1 / the top row's pivot): the top is the last row, so dp_top is its solution and
        the pivot's inverse its response to a unit source."""
        cp = vz()
        dp = vz()
        pc = float(0.0)
        pd = float(0.0)
        inv_top = float(1.0)
        for k in range(NZ):
            if k <= ktop:
                a = float(0.0)
                c = float(0.0)
                if k > 0:
                    a = -g
                if k < ktop:
                    c = -g
                b = diag[k]
                r = rhs[k]
                if pin[k] > 0.5:
                    a = 0.0
                    b = 1.0
                    c = 0.0
                    r = 0.0
                inv = 1.0 / (b - a * pc)
                pc = c * inv
                pd = (r - a * pd) * inv
                cp[k] = pc
                dp[k] = pd
                if k == ktop:
                    inv_top = inv
        return cp, dp, inv_top

    def back(cp: vz, dp: vz, x_top: float, ktop: int):
        """Back substitution from the top row's value ``x_top``: x_k = dp_k - cp_k x_(k+1)."""
        x = vz()
        xx = float(0.0)
        for kk in range(NZ):
            k = NZ - 1 - kk
            if k <= ktop:
                if k == ktop:
                    xx = x_top
                else:
                    xx = dp[k] - cp[k] * xx
                x[k] = xx
        return x

    sweep_w = wp.func(_typed(sweep, vz=vz), name=f"column_sweep_{tag}", module="unique")
    back_w = wp.func(_typed(back, vz=vz), name=f"column_back_{tag}", module="unique")

    def thomas(diag: vz, rhs: vz, pin: vz, g: float, ktop: int):
        """Solve the column's tridiagonal system with pinned layers held at 0 C (:func:`sweep`, :func:`back`)."""
        cp, dp, inv_top = sweep_w(diag, rhs, pin, g, ktop)
        pd = float(0.0)
        for k in range(NZ):
            if k == ktop:
                pd = dp[k]
        return back_w(cp, dp, pd, ktop)

    def layer_heat(x: vz, k: int, ktop: int, g: float, rob: vz, robt: vz, dt: float):
        """Heat [J] into layer k over the update at the solved temperatures x: conduction from the layers beside
        it and its Robin faces (sum R = rob_k [W/K], sum R T_R = robt_k [W])."""
        q = robt[k] - rob[k] * x[k]
        if k > 0:
            q += g * (x[k - 1] - x[k])
        if k < ktop:
            q += g * (x[k + 1] - x[k])
        return q * dt

    thomas_w = wp.func(_typed(thomas, vz=vz), name=f"column_thomas_{tag}", module="unique")
    layer_heat_w = wp.func(_typed(layer_heat, vz=vz), name=f"column_layer_heat_{tag}", module="unique")

    def solve_pinning(diag: vz, rhs: vz, rob: vz, robt: vz, cap_f: vz, t_old: vz, g: float, ktop: int, dt: float):
        """Layers below the top that the solve puts above 0 C (a room or tank above it): pinned at 0 C and the
        column solved again, releasing pinned layers whose latent balance (the heat their faces bring at 0 C less
        the sensible heat from T_old to 0, ``layer_heat + C T_old``) is negative, and solved a third time.
        Returns (temperatures, each pinned layer's latent heat [J], 0 elsewhere); a pinned layer still short after
        the third solve keeps its balance as sensible heat (energy conserved)."""
        pin = vz()
        x = thomas_w(diag, rhs, pin, g, ktop)
        n_pin = int(0)
        for k in range(NZ):
            if k <= ktop:
                if x[k] > 0.0:
                    pin[k] = 1.0
                    n_pin += 1
        latent = vz()
        if n_pin > 0:
            x = thomas_w(diag, rhs, pin, g, ktop)
            released = int(0)
            for k in range(NZ):
                if k <= ktop:
                    if pin[k] > 0.5:
                        if layer_heat_w(x, k, ktop, g, rob, robt, dt) + cap_f[k] * t_old[k] < 0.0:
                            pin[k] = 0.0
                            released += 1
            if released > 0:
                x = thomas_w(diag, rhs, pin, g, ktop)
            y = vz()
            lat2 = vz()
            for k in range(NZ):
                v = x[k]
                lk = float(0.0)
                if k <= ktop:
                    if pin[k] > 0.5:
                        e = layer_heat_w(x, k, ktop, g, rob, robt, dt) + cap_f[k] * t_old[k]
                        if e >= 0.0:
                            lk = e
                        else:
                            v = e / cap_f[k]
                y[k] = v
                lat2[k] = lk
            x = y
            latent = lat2
        return x, latent

    pinning_w = wp.func(_typed(solve_pinning, vz=vz), name=f"column_pinning_{tag}", module="unique")

    def solve_with_melting(diag: vz, rhs: vz, rob: vz, robt: vz, cap_f: vz, t_old: vz, g: float, ktop: int,
                           dt: float, smooth: float):
        """Backward Euler with the phase change inside it. The top layer (the one the jet heats): the column solved
        as ice (x) and its response to a unit heat sink in the top layer (z, per W) give the latent heat that holds
        the top at exactly 0 C, L0 = dt x_top / z_top; and the top takes L = max(L0, 0) -- with ``smooth`` > 0 [J] the
        softplus smooth * log(1 + exp(L0 / smooth)), which differs from it only within a few ``smooth`` of the
        melting point -- leaving x - (L / dt) z (energy conserved: L leaves the top layer's balance as latent
        heat). Then, if a layer below it is above 0 C, :func:`solve_pinning` for those. Returns (temperatures,
        each layer's latent heat [J])."""
        # One forward sweep serves both: the top is the last row, so x_top = dp_top and z_top = 1 / (its pivot);
        # the sink only changes the top's value, and the back substitution gives x - (L/dt) z.
        cp, dp, inv_top = sweep_w(diag, rhs, vz(), g, ktop)
        pd = float(0.0)
        for k in range(NZ):
            if k == ktop:
                pd = dp[k]
        l0 = dt * pd / inv_top
        top = wp.max(l0, 0.0)
        if smooth > 0.0:
            u = l0 / smooth
            if u > -30.0 and u < 30.0:  # beyond, the softplus is max(L0, 0) to 1e-13
                top = smooth * (wp.max(u, 0.0) + wp.log(1.0 + wp.exp(-wp.abs(u))))
        y = back_w(cp, dp, pd - top / dt * inv_top, ktop)
        warm = int(0)
        for k in range(NZ):
            if k < ktop and y[k] > WARM_K:
                warm = 1
        out = vz()
        for k in range(NZ):
            if k == ktop:
                out[k] = top
        if warm != 0:  # a layer below the top above 0 C (a room or tank above it): pin it too
            rhs2 = vz()
            robt2 = vz()
            for k in range(NZ):
                sink = float(0.0)
                if k == ktop:
                    sink = top / dt
                rhs2[k] = rhs[k] - sink
                robt2[k] = robt[k] - sink
            y2, latent = pinning_w(diag, rhs2, rob, robt2, cap_f, t_old, g, ktop, dt)
            out2 = vz()
            for k in range(NZ):
                out2[k] = out[k] + latent[k]
            return y2, out2
        return y, out

    solve_w = wp.func(_typed(solve_with_melting, vz=vz), name=f"column_solve_{tag}", module="unique")

    def solve_column(w: int, i: int, j: int, nx: int, ny: int, dx: float, t_amb: float, h_amb: float,
                     u_wall: float, k_ice: float, cap: float, dt: float, hc: float, t_old: vz, hs: float, hts: float,
                     height: wp.array3d[float]):
        """Backward Euler over ``dt`` [s] for column (i, j) of world w of height hc [cells] > 0 from t_old, its top
        face under the jets' (hs, hts) = (sum h, sum h T_aw) [W/(m^2 K)], [W/m^2] and the room, its exposed sides
        (neighbours' heights from ``height``), bottom and outer sides on the tank. Returns (temperatures, latent
        heat per layer [J], (jets', room's, tank's heat [J]))."""
        q_jet = float(0.0)
        q_amb = float(0.0)
        q_wall = float(0.0)
        ktop = wp.min(int(wp.ceil(hc)) - 1, NZ - 1)
        f_top = hc - float(ktop)
        # Neighbour heights [cells] (-1: outside the block, the tank's wall).
        hn0 = float(-1.0)
        hn1 = float(-1.0)
        hn2 = float(-1.0)
        hn3 = float(-1.0)
        if i > 0:
            hn0 = height[w, i - 1, j]
        if i < nx - 1:
            hn1 = height[w, i + 1, j]
        if j > 0:
            hn2 = height[w, i, j - 1]
        if j < ny - 1:
            hn3 = height[w, i, j + 1]
        # Sides to look at: none when every neighbour is inside the block and at least as high (a flat top).
        sides = wp.min(wp.min(hn0, hn1), wp.min(hn2, hn3)) < hc
        area = dx * dx
        g = k_ice * dx
        inv_dt = 1.0 / dt
        diag = vz()
        rhs = vz()
        rob = vz()
        robt = vz()
        cap_f = vz()
        r_amb = vz()  # the room's share of each layer's Robin conductance [W/K]
        for k in range(NZ):
            if k <= ktop:
                f = float(1.0)
                top = float(k + 1)
                if k == ktop:
                    f = f_top
                    top = hc
                ra = float(0.0)  # toward T_amb from the room
                rw = float(0.0)  # toward T_amb from the tank
                if k == 0:
                    rw += u_wall * area
                if sides:
                    for side in range(4):
                        hv = hn0
                        if side == 1:
                            hv = hn1
                        elif side == 2:
                            hv = hn2
                        elif side == 3:
                            hv = hn3
                        if hv < 0.0:  # the block's outer side: on the tank wall and exposed
                            ra += h_amb * area * f
                            rw += u_wall * area * f
                        else:
                            ra += h_amb * area * exposed_side(k, top, hv)
                rt = float(0.0)
                rtt = float(0.0)
                if k == ktop:
                    ra += h_amb * area
                    rt = hs * area
                    rtt = hts * area
                rob[k] = ra + rw + rt
                robt[k] = (ra + rw) * t_amb + rtt
                r_amb[k] = ra
                c = cap * f
                cap_f[k] = c
                c_dt = c * inv_dt
                nb = float(0.0)
                if k > 0:
                    nb += g
                if k < ktop:
                    nb += g
                diag[k] = c_dt + nb + rob[k]
                rhs[k] = c_dt * t_old[k] + robt[k]
        x, lat = solve_w(diag, rhs, rob, robt, cap_f, t_old, g, ktop, dt, SMOOTH_K * cap * f_top)
        # The heat booked per face kind, at the solved temperatures.
        for k in range(NZ):
            if k <= ktop:
                q_face = dt * (robt[k] - rob[k] * x[k])
                q_room = dt * r_amb[k] * (t_amb - x[k])
                qj = float(0.0)
                if k == ktop:
                    qj = dt * area * (hts - hs * x[k])
                q_jet += qj
                q_amb += q_room
                q_wall += q_face - q_room - qj
        return x, lat, wp.vec3(q_jet, q_amb, q_wall)

    solve_column_w = wp.func(_typed(solve_column, vz=vz), name=f"column_solve_column_{tag}", module="unique")

    def vertical_column(
        w: int,
        i: int,
        j: int,
        # Model:
        nx: int,
        ny: int,
        dx: float,
        origin: wp.vec3,
        reach: float,
        r_max: float,
        profile: wp.array[wp.vec2],
        dt_max: float,
        t_amb: float,
        h_amb: float,
        u_wall: float,
        k_ice: float,
        cap: float,
        dt: float,
        quiet_k: float,
        lateral_dt: wp.array[float],
        clock: wp.array2d[float],
        # Control:
        emitter_position: wp.array[wp.vec3],
        emitter_direction: wp.array[wp.vec3],
        emitter_power: wp.array[float],
        # State in:
        height: wp.array3d[float],
        temp_in: wp.array4d[float],
        mark_in: wp.array3d[float],
        # Out:
        temp_out: wp.array4d[float],
        mark_out: wp.array3d[float],
        latent: wp.array4d[float],
    ):
        """Column (i, j) of world w through its faces and along its height (reads height, temp_in, mark_in,
        the world's clock and the emitters; writes temp_out and mark_out (which may be their inputs: no other
        column reads them in this stage) and each layer's latent heat [J]); returns its heats [J] (jets, room,
        tank) over the update.

        A column that no jet reaches is updated in the updates that run the lateral stage (its world's
        lateral_dt > 0), over the time since its last update (its lag [s]); one that a jet reaches, every update,
        first over its lag without the jet if it has one. Its own slow processes (the room, the tank, conduction
        in the column) are then as multirate as the lateral stage; what the jets heat is always current. The lag
        is the world's clock (the time since its last lateral stage, before this update: clock[w, 0]) less the
        column's mark (that clock when it was last updated): a column left waiting needs no write at all, so
        the update can leave out every column outside the jets' window (:func:`jet_windows`). An updated column's
        mark becomes the clock after the update, clock[w, 1] (0 after a lateral stage)."""
        hc = height[w, i, j]
        lag = clock[w, 0] - mark_in[w, i, j]
        t_old = vz()
        quiet = int(1)
        for k in range(NZ):
            t_old[k] = temp_in[w, i, j, k]
            if wp.abs(t_old[k] - t_amb) > quiet_k:
                quiet = 0
        q = wp.vec3()
        x = t_old
        lat = vz()
        # The top face: the jets (several emitters add their h and h T_aw) and the room.
        pos = origin + wp.vec3((float(i) + 0.5) * dx, (float(j) + 0.5) * dx, hc * dx)
        hs = float(0.0)
        hts = float(0.0)
        for e in range(NE):
            ee = w * NE + e
            hh = jet_on_top(pos, emitter_position[ee], emitter_direction[ee], emitter_power[ee], reach, r_max,
                            profile, dt_max, t_amb)
            hs += hh[0]
            hts += hh[1]
        if hs > 0.0:
            quiet = 0
        new_mark = clock[w, 1]
        if hc > 0.0 and quiet == 0:
            if hs > 0.0 or lateral_dt[w] > 0.0:
                duration = dt + lag
                if hs > 0.0 and lag > 0.0:  # catch up without the jet, then the update with it
                    x0, lat0, q0 = solve_column_w(w, i, j, nx, ny, dx, t_amb, h_amb, u_wall, k_ice, cap, lag, hc,
                                                  t_old, 0.0, 0.0, height)
                    x1, lat1, q1 = solve_column_w(w, i, j, nx, ny, dx, t_amb, h_amb, u_wall, k_ice, cap, dt, hc, x0,
                                                  hs, hts, height)
                    x = x1
                    lat = lat0 + lat1
                    q = q0 + q1
                else:
                    x, lat, q = solve_column_w(w, i, j, nx, ny, dx, t_amb, h_amb, u_wall, k_ice, cap, duration, hc,
                                               t_old, hs, hts, height)
            else:
                new_mark = mark_in[w, i, j]
        for k in range(NZ):
            temp_out[w, i, j, k] = x[k]
            latent[w, i, j, k] = lat[k]
        mark_out[w, i, j] = new_mark
        return q

    column_w = wp.func(_typed(vertical_column), name=f"column_vertical_{tag}", module="unique")

    def per_column(nx: int, ny: int, dx: float, origin: wp.vec3, reach: float, r_max: float,
                   profile: wp.array[wp.vec2], dt_max: float, t_amb: float, h_amb: float, u_wall: float,
                   k_ice: float, cap: float, dt: float, quiet_k: float, lateral_dt: wp.array[float],
                   clock: wp.array2d[float], window: wp.array2d[int], emitter_position: wp.array[wp.vec3],
                   emitter_direction: wp.array[wp.vec3], emitter_power: wp.array[float], height: wp.array3d[float],
                   temp_in: wp.array4d[float], mark_in: wp.array3d[float], temp_out: wp.array4d[float],
                   mark_out: wp.array3d[float], latent: wp.array4d[float], heat: wp.array3d[float]):
        """One thread per column (CUDA; the tape): :func:`vertical_column` for the columns of the world's window
        (rows window[w, 0]..window[w, 1] - 1, columns window[w, 2]..window[w, 3] - 1), its heats into
        heat[w, i ny + j]; a column outside it gets no heat and, in the window's rows, no latent heat (the melting
        stage runs on those rows)."""
        w, i, j = wp.tid()
        q = wp.vec3()
        if i >= window[w, 0] and i < window[w, 1] and j >= window[w, 2] and j < window[w, 3]:
            q = column_w(w, i, j, nx, ny, dx, origin, reach, r_max, profile, dt_max, t_amb, h_amb, u_wall, k_ice,
                         cap, dt, quiet_k, lateral_dt, clock, emitter_position, emitter_direction, emitter_power,
                         height, temp_in, mark_in, temp_out, mark_out, latent)
        else:
            for k in range(NZ):
                latent[w, i, j, k] = 0.0
        for s in range(3):
            heat[w, i * ny + j, s] = q[s]

    def per_row(nx: int, ny: int, dx: float, origin: wp.vec3, reach: float, r_max: float,
                profile: wp.array[wp.vec2], dt_max: float, t_amb: float, h_amb: float, u_wall: float, k_ice: float,
                cap: float, dt: float, quiet_k: float, lateral_dt: wp.array[float], clock: wp.array2d[float],
                window: wp.array2d[int], emitter_position: wp.array[wp.vec3], emitter_direction: wp.array[wp.vec3],
                emitter_power: wp.array[float], height: wp.array3d[float], temp_in: wp.array4d[float],
                mark_in: wp.array3d[float], temp_out: wp.array4d[float], mark_out: wp.array3d[float],
                latent: wp.array4d[float], heat: wp.array3d[float]):
        """One thread per row of columns (CPU, where a thread's own cost is that of a few columns' arithmetic):
        :func:`vertical_column` along the row's part in the world's window (as ``per_column``), the row's heats
        into heat[w, i]."""
        w, i = wp.tid()
        acc = wp.vec3()
        if i >= window[w, 0] and i < window[w, 1]:
            for j in range(ny):
                if j >= window[w, 2] and j < window[w, 3]:
                    acc += column_w(w, i, j, nx, ny, dx, origin, reach, r_max, profile, dt_max, t_amb, h_amb, u_wall,
                                    k_ice, cap, dt, quiet_k, lateral_dt, clock, emitter_position, emitter_direction,
                                    emitter_power, height, temp_in, mark_in, temp_out, mark_out, latent)
                else:
                    for k in range(NZ):
                        latent[w, i, j, k] = 0.0
        for s in range(3):
            heat[w, i, s] = acc[s]

    return (wp.kernel(per_column, name=f"column_vertical_cells_{tag}", module="unique",
                      module_options=_options(backward)),
            wp.kernel(per_row, name=f"column_vertical_rows_{tag}", module="unique",
                      module_options=_options(backward, cpu=True)))


def lateral_kernel(n_line: int, nz: int, backward: bool = False, cpu: bool = False):
    """The update's lateral stage along lines of ``n_line`` columns, LAYER_CHUNK (or ``nz``, if fewer) layers per
    thread (each variant its own module; ``cpu``: the CPU's forward variant, :func:`_options`)."""
    ch = min(int(nz), LAYER_CHUNK)
    cpu = bool(cpu) and not backward
    return _cached(("lateral", int(n_line), ch, bool(backward), cpu),
                   lambda: _make_lateral(int(n_line), ch, bool(backward), cpu))


def _make_lateral(NL: int, NZ: int, backward: bool, cpu: bool):
    ml = wp.types.matrix(shape=(NL, NZ), dtype=float)  # a line's cells in a chunk of NZ layers
    tag = f"n{NL}_ch{NZ}{'_grad' if backward else ''}{'_cpu' if cpu else ''}"

    def lateral_line(
        axis: int,
        inplace: int,
        nz: int,
        quiet_k: float,
        dx: float,
        k_ice: float,
        cap: float,
        lateral_dt: wp.array[float],
        height: wp.array3d[float],
        temp_in: wp.array4d[float],
        # Out:
        temp_out: wp.array4d[float],
    ):
        """Conduction between the columns along one line (along x for axis 0, y for axis 1), in each layer of a
        chunk of NZ layers (layers from NZ * chunk, those >= nz left out):
        backward Euler, (C/dt + sum g) T'_c - sum g T'_n = C T_c / dt with C = cap f and g = k dx^2 min(f_c, f_n)
        / dx through the face the two cells' ice shares, solved exactly by the Thomas algorithm (an M-matrix:
        stable at any dt, T' within the range of T), over the world's lateral_dt[w] [s] (nothing when 0). The
        layers' solves are independent and interleaved (the CPU overlaps their dependency chains). A cell without
        ice keeps its T; the exposed faces are the vertical stage's. Conservative: no heat crosses the block's
        boundary here (reads height, temp_in; writes temp_out, which is temp_in when ``inplace``: a line reads
        only its own cells). A line whose cells all lie within ``quiet_k`` of each other is left as it is."""
        w, line, chunk = wp.tid()
        dt = lateral_dt[w]
        if dt <= 0.0 and inplace != 0:
            return
        k0 = chunk * NZ
        f = ml()
        t = ml()
        lo = float(1.0e30)
        hi = float(-1.0e30)
        for p in range(NL):
            i = p
            j = line
            if axis == 1:
                i = line
                j = p
            hc = height[w, i, j]
            for k in range(NZ):
                if k0 + k < nz:
                    f[p, k] = wp.clamp(hc - float(k0 + k), 0.0, 1.0)
                    t[p, k] = temp_in[w, i, j, k0 + k]
                if f[p, k] > 0.0:
                    lo = wp.min(lo, t[p, k])
                    hi = wp.max(hi, t[p, k])
        # Every local is written once per element (no value overwritten after it was read): Warp's adjoint of an
        # in-place update would be wrong.
        if hi - lo > quiet_k and dt > 0.0:  # else nothing flows along this line
            g = k_ice * dx
            inv_dt = 1.0 / dt
            cp = ml()
            dp = ml()
            for p in range(NL):
                for k in range(NZ):
                    g_lo = float(0.0)
                    g_hi = float(0.0)
                    pc = float(0.0)
                    pd = float(0.0)
                    if p > 0:
                        g_lo = g * wp.min(f[p - 1, k], f[p, k])
                        pc = cp[p - 1, k]
                        pd = dp[p - 1, k]
                    if p < NL - 1:
                        g_hi = g * wp.min(f[p, k], f[p + 1, k])
                    c_dt = cap * f[p, k] * inv_dt
                    b = c_dt + g_lo + g_hi
                    r = c_dt * t[p, k]
                    if f[p, k] <= 0.0:
                        b = 1.0
                        r = t[p, k]
                    inv = 1.0 / (b + g_lo * pc)
                    cp[p, k] = -g_hi * inv
                    dp[p, k] = (r + g_lo * pd) * inv
            x = ml()
            for pp in range(NL):
                p = NL - 1 - pp
                for k in range(NZ):
                    if p == NL - 1:
                        x[p, k] = dp[p, k]
                    else:
                        x[p, k] = dp[p, k] - cp[p, k] * x[p + 1, k]
            for p in range(NL):
                i = p
                j = line
                if axis == 1:
                    i = line
                    j = p
                for k in range(NZ):
                    if k0 + k < nz:
                        temp_out[w, i, j, k0 + k] = x[p, k]
        elif inplace == 0:
            for p in range(NL):
                i = p
                j = line
                if axis == 1:
                    i = line
                    j = p
                for k in range(NZ):
                    if k0 + k < nz:
                        temp_out[w, i, j, k0 + k] = t[p, k]

    return wp.kernel(_typed(lateral_line), name=f"column_lateral_{tag}", module="unique",
                     module_options=_options(backward, cpu))


def melt_kernels(nz: int, backward: bool = False):
    """(per column, per row) kernels of the update's last stage for blocks of ``nz`` layers."""
    return _cached(("melt", int(nz), bool(backward)), lambda: _make_melt(int(nz), bool(backward)))


def _make_melt(NZ: int, backward: bool):
    vz = wp.types.vector(length=NZ, dtype=float)
    tag = f"nz{NZ}{'_grad' if backward else ''}"

    def melt_column(w: int, i: int, j: int, ny: int, cap: float, latent_cell: float, height_in: wp.array3d[float],
                    temp_in: wp.array4d[float], latent: wp.array4d[float], height_out: wp.array3d[float],
                    temp_out: wp.array4d[float], readout: wp.array2d[float]):
        """Column (i, j) of world w after the lateral stage: a layer that melted in the vertical stage pays what
        it lost sideways since (sensible heat below 0 C) out of its latent heat, one that ends above 0 C turns
        the excess into latent heat; then the latent heat melts the column from its top down: the top layer's ice
        first, then the layer below it (warmed to 0 C first), and so on; what is left once the column is gone
        drains. Writes height_out, temp_out (either may be its input) and the height into the world's read-back
        row; returns (drained heat [J], the column's enthalpy after the update [J]: sensible heat of what is
        left, latent heat of what melted)."""
        # Each local vector element is written once (a phase each: x0 in, x1 paid, x2 out): Warp's adjoint of an
        # in-place update of a value already read would be wrong.
        hc = height_in[w, i, j]
        x0 = vz()
        x2 = vz()
        budget = float(0.0)
        drained = float(0.0)
        for k in range(NZ):
            x0[k] = temp_in[w, i, j, k]
        if hc > 0.0:
            ktop = wp.min(int(wp.ceil(hc)) - 1, NZ - 1)
            f_top = hc - float(ktop)
            x1 = vz()
            lat = vz()
            for k in range(NZ):
                v = x0[k]
                lk = float(0.0)
                if k <= ktop:
                    f = float(1.0)
                    if k == ktop:
                        f = f_top
                    e = latent[w, i, j, k]
                    if e > 0.0 or v > 0.0:
                        e2 = e + cap * f * v
                        if e2 >= 0.0:
                            lk = e2
                            v = 0.0
                        else:
                            v = e2 / (cap * f)
                    budget += lk
                x1[k] = v
                lat[k] = lk
            new_h = hc
            for kk in range(NZ):
                k = NZ - 1 - kk
                v = x1[k]
                if k <= ktop and budget > 0.0:
                    f = float(1.0)
                    if k == ktop:
                        f = f_top
                    if lat[k] <= 0.0:  # a layer below 0 C under the melted one: sensible heat up to 0 C first
                        sens = wp.min(budget, -cap * f * v)
                        v = v + sens / (cap * f)
                        budget -= sens
                    take = wp.min(budget, latent_cell * f)
                    budget -= take
                    new_h -= take / latent_cell
                    if take > 0.0:
                        v = 0.0
                x2[k] = v
            drained = budget
            hc = wp.max(new_h, 0.0)
        else:
            for k in range(NZ):
                x2[k] = x0[k]
        ent = (float(NZ) - hc) * latent_cell
        for k in range(NZ):
            temp_out[w, i, j, k] = x2[k]
            ent += wp.clamp(hc - float(k), 0.0, 1.0) * cap * x2[k]
        height_out[w, i, j] = hc
        readout[w, i * ny + j] = hc
        return wp.vec2(drained, ent)

    melt_w = wp.func(_typed(melt_column), name=f"column_melt_{tag}", module="unique")

    def per_column(ny: int, cap: float, latent_cell: float, window: wp.array2d[int], height_in: wp.array3d[float],
                   temp_in: wp.array4d[float], latent: wp.array4d[float], height_out: wp.array3d[float],
                   temp_out: wp.array4d[float], readout: wp.array2d[float], heat: wp.array3d[float]):
        """One thread per column: :func:`melt_column` in the rows of the world's window (the vertical stage's),
        its heats into heat[w, i ny + j]; outside them nothing changed since the column's last update: no drained
        heat, and its enthalpy as then."""
        w, i, j = wp.tid()
        if i < window[w, 0] or i >= window[w, 1]:
            heat[w, i * ny + j, S_DRAINED] = 0.0
            return
        q = melt_w(w, i, j, ny, cap, latent_cell, height_in, temp_in, latent, height_out, temp_out, readout)
        heat[w, i * ny + j, S_DRAINED] = q[0]
        heat[w, i * ny + j, S_ENTHALPY] = q[1]

    def per_row(ny: int, cap: float, latent_cell: float, window: wp.array2d[int], height_in: wp.array3d[float],
                temp_in: wp.array4d[float], latent: wp.array4d[float], height_out: wp.array3d[float],
                temp_out: wp.array4d[float], readout: wp.array2d[float], heat: wp.array3d[float]):
        """One thread per row of columns: :func:`melt_column` along it if it is a row of the world's window (as
        ``per_column``), the row's heats into heat[w, i]."""
        w, i = wp.tid()
        if i < window[w, 0] or i >= window[w, 1]:
            heat[w, i, S_DRAINED] = 0.0
            return
        acc = wp.vec2()
        for j in range(ny):
            acc += melt_w(w, i, j, ny, cap, latent_cell, height_in, temp_in, latent, height_out, temp_out, readout)
        heat[w, i, S_DRAINED] = acc[0]
        heat[w, i, S_ENTHALPY] = acc[1]

    return (wp.kernel(per_column, name=f"column_melt_cells_{tag}", module="unique",
                      module_options=_options(backward)),
            wp.kernel(per_row, name=f"column_melt_rows_{tag}", module="unique",
                      module_options=_options(backward, cpu=True)))


@wp.kernel
def world_sums(n_cols: int, heat: wp.array3d[float],
               # Out:
               readout: wp.array2d[float]):
    """Each world's S_JET..S_ENTHALPY summed over its columns or rows (in order, so the ledger is the same every
    run) into the end of its read-back row."""
    w = wp.tid()
    for s in range(N_SUM):
        acc = wp.float64(0.0)
        for m in range(heat.shape[1]):
            acc += wp.float64(heat[w, m, s])
        readout[w, n_cols + s] = float(acc)


def jet_windows(position: np.ndarray, direction: np.ndarray, origin, dx: float, cols: tuple[int, int],
                r_max: float, reach: float) -> np.ndarray:
    """Each world's window [i0, i1, j0, j1) of the block's rows (along x) and columns (along y) that its jets can
    reach, (n_worlds, 4) int32, from emitter positions and directions (n_worlds, n_emitters, 3) [m]: the bounding
    box of the discs of radius R about each emitter, R = r_max for a jet pointing straight down (its radial
    distance on any horizontal face is the horizontal distance from its axis) and sqrt(reach^2 + r_max^2)
    otherwise (jet_on_top: a face it heats is within reach along the axis and r_max across it), one column
    wider on each side against rounding. Outside it every column's jet heat is exactly 0, so the vertical stage
    can leave those columns waiting. Worlds without emitters get an empty window."""
    position = np.asarray(position, dtype=np.float64)
    W, ne = position.shape[:2]
    if ne == 0:
        return np.zeros((W, 4), dtype=np.int32)
    if W * ne == 1:  # one env: the same arithmetic on floats, without numpy's per-call cost
        px, py = float(position[0, 0, 0]) - float(origin[0]), float(position[0, 0, 1]) - float(origin[1])
        r = (r_max if float(np.asarray(direction)[0, 0, 2]) <= -1.0 + 1e-6 else math.hypot(reach, r_max)) / dx
        ux, uy = px / dx - 0.5, py / dx - 0.5
        n0, n1 = int(cols[0]), int(cols[1])
        return np.array([[min(max(math.floor(ux - r) - 1, 0), n0), min(max(math.ceil(ux + r) + 2, 0), n0),
                          min(max(math.floor(uy - r) - 1, 0), n1), min(max(math.ceil(uy + r) + 2, 0), n1)]],
                        dtype=np.int32)
    down = np.asarray(direction)[..., 2] <= -1.0 + 1e-6
    radius = r_max / dx if down.all() else (np.where(down, r_max, np.hypot(reach, r_max)) / dx)[..., None]
    u = (position[..., :2] - np.asarray(origin, dtype=np.float64)[:2]) / dx - 0.5  # cell centres: (i + 1/2) dx
    lo, hi = (u[:, 0] - radius, u[:, 0] + radius) if ne == 1 and np.isscalar(radius) else \
        ((u - radius).min(axis=1), (u + radius).max(axis=1))
    n = np.array(cols)
    out = np.empty((W, 4), dtype=np.int32)
    out[:, 0::2] = np.minimum(np.maximum(np.floor(lo) - 1, 0), n)
    out[:, 1::2] = np.minimum(np.maximum(np.ceil(hi) + 2, 0), n)
    return out


def lateral_schedule(updates: np.ndarray, since: np.ndarray, dt: float, every: int):
    """(each world's lateral stage duration in the next update [s], its updates and time since its last lateral
    stage after it): every ``every``-th update of a world since its reset, over the time since its last one (0 in
    the others)."""
    updates, since = updates + 1, since + dt
    due = updates % every == 0
    return np.where(due, since, 0.0), updates, np.where(due, 0.0, since)


class ColumnModel:
    """The column level's state and update for ``n_worlds`` copies of one block (host side).

    State: ``height`` (n_worlds, nx, ny) [cells of dx above the block's bottom] and ``temp`` (n_worlds, nx, ny, nz)
    [C], on the device; ``heat_log`` (n_worlds, 4) float64 on the host, the cumulative heat [J] through the top
    faces from the jets, from the room, from the tank, and what drained (columns C_JET, C_AMB, C_WALL, C_DRAINED).

    Args:
        cfg: the SimConfig (spacing, ice_thermal_factor G, ambient temperature, wall and room coefficients, the
            emitter's jet constants through sim/emitters.py jet_kernel_constants).
        size: the block's cells (nx, ny, nz) at ``cfg.spacing``; nx, ny at most :data:`MAX_LINE`, nz at most
            :data:`MAX_NZ`.
        origin: the block's lower corner [m] (emitter positions are in the same frame).
        temperature: the ice's initial temperature [C] (<= 0).
        materials: the media table (sim.DEFAULT_MATERIALS or a scene's), ice's entry used.
        n_emitters, n_worlds: emitters per world (at most :data:`MAX_EMITTERS`) and worlds.
        threads: CPU threads that update ranges of worlds in parallel (None: one per core the process may use).
        per_row: the kernels' layout, one thread per row of columns (True) or per column (False); None: rows on the
            CPU, columns elsewhere (tests run CUDA's layout on the CPU with False).
    """

    def __init__(self, cfg, size: tuple[int, int, int], origin, temperature: float, materials, n_emitters: int,
                 n_worlds: int = 1, device=None, threads: int | None = None, per_row: bool | None = None):
        from .emitters import jet_kernel_constants
        from .materials import Material

        nx, ny, nz = (int(v) for v in size)
        if min(nx, ny, nz) < 1:
            raise ValueError(f"size must be 3 positive cell counts, got {size!r}")
        if max(nx, ny) > MAX_LINE:
            raise ValueError(f"the column level holds at most {MAX_LINE} columns along x and y (block size / "
                             f"spacing), got size {size!r}: use a smaller block or a coarser spacing")
        if nz > MAX_NZ:
            raise ValueError(f"the column level holds at most {MAX_NZ} layers of ice (block height / spacing), got "
                             f"size nz={nz}: use a shallower block or a coarser spacing")
        if not temperature <= 0.0:
            raise ValueError(f"temperature must be <= 0 C (ice), got {temperature!r}")
        if not 0 <= int(n_emitters) <= MAX_EMITTERS:
            raise ValueError(f"n_emitters must be in [0, {MAX_EMITTERS}] at the column level, got {n_emitters!r}")
        self.cfg, self.size, self.device = cfg, (nx, ny, nz), device
        self.n_worlds, self.n_emitters = int(n_worlds), int(n_emitters)
        self.origin = wp.vec3(*origin)
        dx = cfg.spacing
        ice = materials[Material.ICE]
        G = cfg.ice_thermal_factor * cfg.thermal_factor
        #: a full layer's heat capacity [J/K] and latent heat [J], the ice's conductivity [W/(m K)]
        self.cap = ice.thermal_density * ice.heat_capacity * dx**3 / G
        self.latent = ice.thermal_density * ice.latent_heat * dx**3 / G
        self.k_ice = ice.conductivity
        self.temperature0 = float(temperature)
        cols = (self.n_worlds, nx, ny)
        self.height = wp.full(cols, float(nz), dtype=float, device=device)
        self.temp = wp.full(cols + (nz,), float(temperature), dtype=float, device=device)
        #: each column's mark [s]: its world's clock (the time since the world's last lateral stage) when the
        #: column was last updated in the vertical stage; its lag is the clock less its mark (columns no jet
        #: reaches wait for the lateral stage)
        self.mark = wp.zeros(cols, dtype=float, device=device)
        #: one row per world: the columns' heights [cells], then the update's sums (S_JET..S_ENTHALPY)
        self.readout = wp.zeros((self.n_worlds, nx * ny + N_SUM), dtype=float, device=device)
        #: the columns' (CUDA) or rows' (CPU) heats of the last update, summed per world by world_sums
        self._per_row = wp.get_device(device).is_cpu if per_row is None else bool(per_row)
        self._heat = wp.zeros((self.n_worlds, nx if self._per_row else nx * ny, N_SUM), dtype=float, device=device)
        #: each layer's latent heat [J] from the vertical stage, paid out by the melting stage
        self._latent = wp.zeros_like(self.temp)
        self.heat_log = np.zeros((self.n_worlds, 4))
        #: the last update's sums (n_worlds, N_SUM) as a host copy; None before the first
        self.last = None
        jet_a, jet_b, jet_c, depletion = jet_kernel_constants(cfg, device)
        self.r_max = float(jet_b[3])
        self.profile = wp.zeros(N_PROFILE, dtype=wp.vec2, device=device)
        wp.launch(jet_profile_table, N_PROFILE, inputs=[self.r_max, jet_a, jet_b, jet_c, depletion],
                  outputs=[self.profile], device=device)
        pick = 1 if self._per_row else 0
        self._vertical = vertical_kernels(nz, self.n_emitters)[pick]
        self._lateral = (lateral_kernel(nx, nz, cpu=self._per_row), lateral_kernel(ny, nz, cpu=self._per_row))
        self._melt = melt_kernels(nz)[pick]
        ne = max(1, self.n_emitters * self.n_worlds)
        self.emitter_position = wp.zeros(ne, dtype=wp.vec3, device=device)
        self.emitter_direction = wp.array(np.tile([0.0, 0.0, -1.0], (ne, 1)), dtype=wp.vec3, device=device)
        self.emitter_power = wp.zeros(ne, dtype=float, device=device)
        self.time = 0.0
        #: updates between lateral stages (LATERAL_EVERY), updates so far, time since the last lateral stage [s]
        self.lateral_every = LATERAL_EVERY
        self._updates = np.zeros(self.n_worlds, dtype=np.int64)
        self._since_lateral = np.zeros(self.n_worlds)
        # Per world and update, written on the host (on the CPU the device arrays are the host arrays): the
        # lateral stage's duration [s], the clock before and after the update [s] (vertical_column), the window
        # of rows and columns the jets can reach [i0, i1, j0, j1) (jet_windows; the whole block when the lateral
        # stage runs, and after a reset or restore, whose columns the readout's sums do not yet hold)
        self._lateral_host = np.zeros(self.n_worlds, dtype=np.float32)
        self._clock_host = np.zeros((self.n_worlds, 2), dtype=np.float32)
        self._window_host = np.tile(np.array([0, nx, 0, ny], dtype=np.int32), (self.n_worlds, 1))
        self._per_update = [(h, wp.array(h, dtype=float if h.dtype == np.float32 else int, device="cpu", copy=False))
                            for h in (self._lateral_host, self._clock_host, self._window_host)]
        if wp.get_device(device).is_cpu:
            self._lateral_dt, self._clock, self._window = (view for _, view in self._per_update)
        else:
            self._lateral_dt, self._clock, self._window = (wp.empty_like(view, device=device)
                                                           for _, view in self._per_update)
        self._full = np.ones(self.n_worlds, dtype=bool)  # worlds whose next update covers the whole block
        #: host views of the emitters' positions and directions (n_worlds, n_emitters, 3) [m] from which each
        #: update's windows are taken (ColumnSimulation sets them); None: every update covers the whole block
        self.emitter_host = None
        # On the CPU, worlds are split into contiguous ranges updated in parallel threads (one per core the
        # process may use, at most one per world): Warp's CPU backend runs each launch on one thread.
        n_threads = 1
        if self._per_row:
            n_threads = min(self.n_worlds, cpu_threads()) if threads is None else int(threads)
        if n_threads < 1:
            raise ValueError(f"threads must be >= 1 or None (every core), got {threads!r}")
        bounds = np.linspace(0, self.n_worlds, min(n_threads, self.n_worlds) + 1).round().astype(int)
        self._ranges = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
        self._pool = ThreadPoolExecutor(len(self._ranges) - 1) if len(self._ranges) > 1 else None
        self._recorded = None  # per range, its recorded launches (made at the first update)

    def _inputs(self, dt: float, quiet_k: float = QUIET_K) -> list:
        cfg, (nx, ny, _) = self.cfg, self.size
        return [nx, ny, cfg.spacing, self.origin, cfg.emitter.reach, self.r_max, self.profile,
                cfg.emitter.max_temperature_rise, cfg.ambient_temperature, cfg.ambient_heat_transfer,
                cfg.wall_heat_transfer, self.k_ice, self.cap, float(dt), float(quiet_k)]

    def _stage_launches(self, kernels, dim, dt: float, quiet_k: float, inplace: int, lateral_dt, clock, window,
                        position, direction, power, h_in, t_in, mark_in, t_v, mark_out, latent, heat, t_x, t_y,
                        h_out, t_out, readout, record: bool) -> list:
        """The update's stages (vertical and melting in each world's ``window``, lateral along x and along y over
        each world's ``lateral_dt`` [s]; ``clock`` the worlds' clocks before and after; device arrays) for the
        worlds of the arrays given, from (h_in, t_in, mark_in) to (h_out, t_out, mark_out) through the
        temperatures t_v, t_x, t_y: launched, or recorded when ``record``. The forward passes the state's arrays
        for all of them (in place, :meth:`_record_range`); the tape one array each."""
        vertical, lat_x, lat_y, melt = kernels
        (nx, ny, nz), W, dev = self.size, h_in.shape[0], self.device
        chunks = -(-nz // min(nz, LAYER_CHUNK))
        lat = [inplace, nz, quiet_k, self.cfg.spacing, self.k_ice, self.cap, lateral_dt, h_in]
        return [
            wp.launch(vertical, dim, inputs=[*self._inputs(dt, quiet_k), lateral_dt, clock, window, position,
                                             direction, power, h_in, t_in, mark_in],
                      outputs=[t_v, mark_out, latent, heat], device=dev, record_cmd=record),
            wp.launch(lat_x, (W, ny, chunks), inputs=[0, *lat, t_v], outputs=[t_x], device=dev, record_cmd=record),
            wp.launch(lat_y, (W, nx, chunks), inputs=[1, *lat, t_x], outputs=[t_y], device=dev, record_cmd=record),
            wp.launch(melt, dim, inputs=[ny, self.cap, self.latent, window, h_in, t_y, latent],
                      outputs=[h_out, t_out, readout, heat], device=dev, record_cmd=record),
        ]

    def _tape_update(self, dt: float, lateral_dt, clock, window, position, power, h_in, t_in, mark_in, t_v, t_x, t_y,
                     mark_out, latent, h_out, t_out, readout, heat, kernels) -> None:
        """One update on the tape, every stage's output its own array; the tape's stages cover the whole block
        and skip no quiet column or line (the skip's threshold would be a step in the gradient); ``window`` is
        the whole block's."""
        nx, ny, _ = self.size
        W, ne = h_in.shape[0], self.n_emitters
        direction = self.emitter_direction[:W * ne] if ne else self.emitter_direction
        self._stage_launches(kernels, (W, nx, ny), dt, -1.0, 0, lateral_dt, clock, window, position, direction,
                             power, h_in, t_in, mark_in, t_v, mark_out, latent, heat, t_x, t_y, h_out, t_out,
                             readout, record=False)

    def _record_range(self, a: int, b: int) -> list:
        """The in-place update of worlds a..b-1 (views of the state), their sums included, as recorded launches
        (wp.Launch: replayed without packing their arguments again; only the durations change between updates)."""
        (nx, ny, _), ne, dev = self.size, self.n_emitters, self.device
        pos = self.emitter_position[a * ne:b * ne] if ne else self.emitter_position
        power = self.emitter_power[a * ne:b * ne] if ne else self.emitter_power
        direction = self.emitter_direction[a * ne:b * ne] if ne else self.emitter_direction
        h, t, mark, out, heat = self.height[a:b], self.temp[a:b], self.mark[a:b], self.readout[a:b], self._heat[a:b]
        W = b - a
        dim = (W, nx) if self._per_row else (W, nx, ny)
        kernels = (self._vertical, *self._lateral, self._melt)
        launches = self._stage_launches(kernels, dim, 1.0, QUIET_K, 1, self._lateral_dt[a:b], self._clock[a:b],
                                        self._window[a:b], pos, direction, power, h, t, mark, t, mark,
                                        self._latent[a:b], heat, t, t, h, t, out, record=True)
        return launches + [wp.launch(world_sums, W, inputs=[nx * ny, heat], outputs=[out], device=dev,
                                     record_cmd=True)]

    #: where the vertical stage's dt sits in its recorded launch's parameters (last of _inputs)
    _DT_INDEX = 13

    def _replay(self, launches: list, dt: float, lateral: bool) -> None:
        vertical, lat_x, lat_y, melt, sums = launches
        vertical.set_param_at_index(self._DT_INDEX, float(dt))
        vertical.launch()
        if lateral:  # some world of the range is due
            lat_x.launch()
            lat_y.launch()
        melt.launch()
        sums.launch()

    def step(self, dt: float) -> np.ndarray:
        """Advance every world by ``dt`` [s] in one implicit update (five launches, one read-back); returns the
        read-back (n_worlds, nx * ny + N_SUM): heights [cells], then the sums, which it adds to ``heat_log``."""
        if not (dt > 0.0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        nx, ny, _ = self.size
        # Every stage reads and writes only its own column's or line's cells, and heights change only in the
        # last stage (in place: a column's melting reads its own height alone): the state is updated in place.
        self._clock_host[:, 0] = self._since_lateral
        lateral_dt = self._lateral_schedule(dt)
        self._lateral_host[:] = lateral_dt
        self._clock_host[:, 1] = self._since_lateral
        full = self._full | (lateral_dt > 0.0)
        if self.emitter_host is None:
            full[:] = True
        else:
            self._window_host[:] = jet_windows(*self.emitter_host, self.origin, self.cfg.spacing, self.size[:2],
                                               self.r_max, self.cfg.emitter.reach)
        self._window_host[full] = (0, nx, 0, ny)
        self._full[:] = False
        if not wp.get_device(self.device).is_cpu:
            for dev_array, (_, view) in zip((self._lateral_dt, self._clock, self._window), self._per_update,
                                            strict=True):
                wp.copy(dev_array, view)
        if self._recorded is None:  # recording loads the kernels' modules, in one thread
            self._recorded = [self._record_range(a, b) for a, b in self._ranges]
        due = [bool((lateral_dt[a:b] > 0.0).any()) for a, b in self._ranges]
        if self._pool is None:
            self._replay(self._recorded[0], dt, due[0])
        else:  # Warp runs a CPU launch on one thread and releases the GIL: one range of worlds per core, the last
            # on this thread (a hand-off to a waiting worker costs as much as a world's update)
            futures = [self._pool.submit(self._replay, rec, dt, d)
                       for rec, d in zip(self._recorded[:-1], due[:-1], strict=True)]
            self._replay(self._recorded[-1], dt, due[-1])
            for f in futures:
                f.result()
        out = self.readout.numpy()
        sums = out[:, nx * ny:].astype(np.float64)
        self.heat_log += sums[:, S_JET:S_ENTHALPY]
        self.last = sums
        self.time += dt
        return out

    def _lateral_schedule(self, dt: float) -> np.ndarray:
        """Each world's lateral stage duration in this update [s] (:func:`lateral_schedule`), advancing it."""
        out, self._updates, self._since_lateral = lateral_schedule(self._updates, self._since_lateral, dt,
                                                                   self.lateral_every)
        return out

    def enthalpy(self) -> np.ndarray:
        """Enthalpy of each world's ice [J] relative to ice at 0 C (sensible heat of what is left, latent heat of
        what melted), (n_worlds,) float64."""
        hc = self.height.numpy().astype(np.float64)
        t = self.temp.numpy().astype(np.float64)
        nz = self.size[2]
        f = np.clip(hc[..., None] - np.arange(nz), 0.0, 1.0)
        return (f * self.cap * t).sum(axis=(1, 2, 3)) + ((nz - hc) * self.latent).sum(axis=(1, 2))

    def top_heights(self) -> np.ndarray:
        """Top of each column's ice above the block's bottom [m], (n_worlds, ny, nx) like sim depth maps."""
        return np.transpose(self.height.numpy(), (0, 2, 1)) * self.cfg.spacing

    def reset(self, sel: np.ndarray) -> None:
        """The block as built in the worlds where ``sel`` (boolean, (n_worlds,)) is set."""
        h, t, mark = self.height.numpy(), self.temp.numpy(), self.mark.numpy()
        h[sel], t[sel], mark[sel] = float(self.size[2]), self.temperature0, 0.0
        self.height.assign(h)
        self.temp.assign(t)
        self.mark.assign(mark)
        self.heat_log[sel] = 0.0
        self._updates[sel] = 0
        self._since_lateral[sel] = 0.0
        self._full[sel] = True
        self.last = None

    # Gradients ---------------------------------------------------------------------------------------
    def rollout(self, positions: np.ndarray, powers: np.ndarray, dt: float) -> ColumnRollout:
        """An open-loop episode from the current state, on Warp's tape, leaving the model's state as it is.

        Args:
            positions: (S, n_worlds * n_emitters, 3) emitter positions [m] of each of S updates (world-major).
            powers: (S, n_worlds * n_emitters) powers in [0, 1].
            dt: each update's duration [s].

        Returns:
            a :class:`ColumnRollout`: heights after every update, jet heat per update and world, and ``backward``
            for the gradients."""
        pos = np.asarray(positions, dtype=np.float32)
        pw = np.asarray(powers, dtype=np.float32)
        ne = self.n_worlds * self.n_emitters
        if pos.ndim != 3 or pos.shape[1:] != (ne, 3) or pw.shape != pos.shape[:2]:
            raise ValueError(f"positions must be (steps, {ne}, 3) and powers (steps, {ne}), got {pos.shape} and "
                             f"{pw.shape}")
        if not (np.isfinite(pos).all() and np.isfinite(pw).all()):
            raise ValueError("positions and powers must be finite")
        return ColumnRollout(self, pos, pw, float(dt))


class ColumnRollout:
    """An open-loop episode of :class:`ColumnModel` recorded on a Warp tape (made by :meth:`ColumnModel.rollout`).

    ``heights`` (S + 1, n_worlds, nx, ny) [cells] before and after every update, ``jet_heat`` (S, n_worlds) [J]:
    the jets' heat per update. :meth:`backward` gives the gradient of any function of the final heights and the
    jet heats with respect to every update's emitter positions and powers."""

    def __init__(self, model: ColumnModel, positions: np.ndarray, powers: np.ndarray, dt: float):
        dev, (nx, ny, _) = model.device, model.size
        self.model = model
        self.positions = [wp.array(p, dtype=wp.vec3, device=dev, requires_grad=True) for p in positions]
        self.powers = [wp.array(p, dtype=float, device=dev, requires_grad=True) for p in powers]
        self._h = [wp.clone(model.height, requires_grad=True)]
        self._t = [wp.clone(model.temp, requires_grad=True)]
        mark = wp.clone(model.mark)
        self._heat = []
        (nx, ny, nz), W = model.size, model.n_worlds
        kernels = (vertical_kernels(nz, model.n_emitters, backward=True)[0], lateral_kernel(nx, nz, backward=True),
                   lateral_kernel(ny, nz, backward=True), melt_kernels(nz, backward=True)[0])
        readout = wp.zeros_like(model.readout)  # heights only: the tape's heats are the columns' own
        # the tape's updates cover the whole block: one window array for all of them
        window = wp.array(np.tile(np.array([0, nx, 0, ny], dtype=np.int32), (W, 1)), dtype=int, device=dev)
        updates, since = model._updates.copy(), model._since_lateral.copy()  # the model's schedule, not advanced
        self.tape = wp.Tape()
        with self.tape:
            for s in range(len(positions)):
                t_v, t_x, t_y, t, latent = (wp.zeros_like(model.temp, requires_grad=True) for _ in range(5))
                h = wp.zeros_like(model.height, requires_grad=True)
                heat = wp.zeros((W, nx * ny, N_SUM), dtype=float, device=dev, requires_grad=True)
                before = since
                due, updates, since = lateral_schedule(updates, since, dt, model.lateral_every)
                lateral_dt = wp.array(due.astype(np.float32), dtype=float, device=dev)
                clock = wp.array(np.stack([before, since], axis=1).astype(np.float32), dtype=float, device=dev)
                mark_out = wp.zeros_like(mark)
                model._tape_update(dt, lateral_dt, clock, window, self.positions[s], self.powers[s], self._h[-1],
                                   self._t[-1], mark, t_v, t_x, t_y, mark_out, latent, h, t, readout, heat,
                                   kernels=kernels)
                mark = mark_out
                self._h.append(h)
                self._t.append(t)
                self._heat.append(heat)
        self.heights = np.stack([h.numpy() for h in self._h])
        self.jet_heat = np.array([c.numpy()[..., S_JET].sum(axis=1, dtype=np.float64) for c in self._heat]
                                 ).reshape(len(self._heat), W)

    def backward(self, d_height: np.ndarray, d_jet: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Gradients (d positions (S, n_worlds * n_emitters, 3), d powers (S, n_worlds * n_emitters)) of a scalar
        L whose derivatives are ``d_height`` = dL / d final heights (n_worlds, nx, ny) [1/cell] and ``d_jet`` =
        dL / d jet heat (S, n_worlds) [1/J] (None: 0)."""
        m = self.model
        self.tape.zero()
        grads = {self._h[-1]: wp.array(np.asarray(d_height, dtype=np.float32), dtype=float, device=m.device)}
        if d_jet is not None:
            for s, heat in enumerate(self._heat):
                seed = np.zeros(heat.shape, dtype=np.float32)
                seed[..., S_JET] = np.asarray(d_jet, dtype=np.float32)[s][:, None]
                grads[heat] = wp.array(seed, dtype=float, device=m.device)
        self.tape.backward(grads=grads)
        dpos = np.stack([p.grad.numpy() for p in self.positions]) if self.positions else np.zeros((0,))
        dpow = np.stack([p.grad.numpy() for p in self.powers]) if self.powers else np.zeros((0,))
        return dpos, dpow


class ColumnSimulation(EmitterAccess):
    """The ``column`` level behind the :class:`sim.Simulation` interface the env uses: one anchored ice block under
    emitters, in ``n_worlds`` copies, on :class:`ColumnModel`. ``SceneBuilder.build`` returns it for a config whose
    ``solver`` is "column"; any other scene is refused there.

    One :meth:`step` is one implicit update, whatever its duration. The read-backs mirror the particle levels':
    depth maps of the block's top face, the per-world ledger (heat_emitter = the jets' heat, heat_ambient the
    room's, heat_wall the tank's; total_enthalpy includes what drained), and for rendering the cells as pseudo
    particles (``positions``: cell centres, ``media``: ice, ``active``: cells that hold ice, ``liquid_fraction``:
    1 - f). Depth maps and the ledger come from each update's one read-back. ``layers``: the box's lattice layers
    along x, y, z (sim.builder.box_layers)."""

    def __init__(self, builder, layers: tuple[int, int, int], device=None, n_worlds: int = 1):
        from .materials import Material

        cfg = builder.config
        boxes = builder.boxes
        if len(boxes) != 1 or boxes[0].medium != Material.ICE or boxes[0].indices is not None \
                or not boxes[0].anchored or boxes[0].fixed_temperature:
            what = ", ".join(f"{b.medium.name.lower()} {'mesh' if b.indices is not None else 'box'}"
                             for b in boxes) or "nothing"
            raise ValueError(f"the column level (solver='column') models one anchored ice box under emitters; this "
                             f"scene has {what}: use another preset (surface_flux for heat only)")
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
        self.model.emitter_host = (self.emitters.position, self.emitters.direction)
        self.resolution = tuple(box.depth_map) if box.depth_map is not None else size[:2]
        if size[0] % self.resolution[0] or size[1] % self.resolution[1]:
            raise ValueError(f"depth_map {self.resolution} must divide the block's {size[:2]} columns at the column "
                             f"level")
        self._ice = builder.materials[Material.ICE]
        self._origin, self._size = np.array(origin), size
        from .snapshots import scene_signature

        #: what a snapshot must have been taken from to restore here (sim/snapshots.py)
        self.scene_signature = scene_signature("column", cfg, builder.materials, size, tuple(origin),
                                               box.temperature, self.n_worlds, len(builder.emitters),
                                               self.resolution)
        self._e0 = self.model.enthalpy()
        self.time = 0.0
        self.world_time = np.zeros(self.n_worlds)
        self._power_w = np.zeros(self.n_worlds)
        self._derive()

    # Control: n_emitters, set_emitter(s), emitter_state, _check_world come from sim.control.EmitterAccess
    @property
    def n_particles(self) -> int:
        """Cells in all worlds (the level has no particles; cells are its unit of work)."""
        return int(np.prod(self._size)) * self.n_worlds

    @property
    def particles_per_world(self) -> int:
        """Cells of one world (the per-cell read-backs are world-major, as the particle levels' are)."""
        return int(np.prod(self._size))

    def _derive(self, out: np.ndarray | None = None) -> None:
        """Depth maps, enthalpy and melted mass of every world from an update's read-back ``out``
        (ColumnModel.step), or from the state on the device when None (after a reset or restore)."""
        m = self.model
        nx_c, ny_c, nz = self._size
        if out is None:
            hc = m.height.numpy()
            ent = m.enthalpy()
        else:
            hc = out[:, :nx_c * ny_c].reshape(-1, nx_c, ny_c)
            ent = out[:, nx_c * ny_c + S_ENTHALPY]
        dx = self.config.spacing
        nx, ny = self.resolution
        W = hc.shape[0]
        top = hc if (nx, ny) == (nx_c, ny_c) else \
            hc.reshape(W, nx, nx_c // nx, ny, ny_c // ny).max(axis=(2, 4))  # highest column of each map cell
        if not hasattr(self, "_depth"):
            self._depth = np.zeros((self.n_worlds, ny, nx))
            self._enthalpy = np.zeros(self.n_worlds)
            self._melted = np.zeros(self.n_worlds)
        depth = self._depth.transpose(0, 2, 1)  # a view: (W, nx, ny) like the columns
        np.subtract(nz, top, out=depth)
        np.maximum(depth, 0.0, out=depth)
        depth *= dx
        self._enthalpy[:] = ent
        self._melted[:] = (nx_c * ny_c * nz - hc.sum(axis=(1, 2), dtype=np.float64)) * self._ice.rest_density * dx**3

    # Stepping ----------------------------------------------------------------------------------------
    def step(self, duration: float) -> int:
        """Advance every world by ``duration`` seconds in one implicit update; returns 1 (the update count).

        Raises:
            UnstableSimulationError: if a height, heat or temperature became non-finite (with ``worlds`` listing
                them).
        """
        import math

        from .stability import UnstableSimulationError

        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.emitters.upload()
        out = self.model.step(float(duration))
        self.time += duration
        self.world_time += duration
        self._power_w = self.model.last[:, S_JET] / duration
        bad = ~np.isfinite(out).all(axis=1)
        self._derive(out)
        if bad.any():
            err = UnstableSimulationError(f"non-finite column state in worlds {np.nonzero(bad)[0].tolist()}")
            err.worlds = np.nonzero(bad)[0]
            raise err
        return 1

    def reset(self, worlds=None) -> None:
        """Restore the block and emitters as built, in every world or in ``worlds`` (indices or a boolean mask)."""
        sel = np.ones(self.n_worlds, dtype=bool)
        if worlds is not None:
            sel = np.zeros(self.n_worlds, dtype=bool)
            sel[np.asarray(worlds)] = True
        self.model.reset(sel)
        self.emitters.reset(sel)
        if worlds is None:
            self.time = 0.0
        self.world_time[sel] = 0.0
        self._power_w[sel] = 0.0
        self._depth[sel] = 0.0
        self._enthalpy[sel] = self._e0[sel]
        self._melted[sel] = 0.0

    # Read-backs (of the last update's one read-back) -------------------------------------------------
    def depth_maps(self, block: int = 0) -> np.ndarray:
        """Carved depth [m] of the block's top face in every world, (n_worlds, ny, nx): the block's height minus
        the highest ice of each map cell."""
        if block != 0:
            raise ValueError(f"block must be in [0, 1), got {block!r}")
        return self._depth.copy()

    def depth_map(self, block: int = 0, world: int = 0) -> np.ndarray:
        return self.depth_maps(block)[self._check_world(world)]

    def ledger_arrays(self) -> dict:
        log = self.model.heat_log
        total = self._enthalpy + log[:, C_DRAINED]
        d = dict(total_enthalpy=total, initial_enthalpy=self._e0.copy(), heat_emitter=log[:, C_JET].copy(),
                 heat_wall=log[:, C_WALL].copy(), heat_ambient=log[:, C_AMB].copy(),
                 heat_fixed=np.zeros(self.n_worlds), melted_mass=self._melted.copy(),
                 drained_mass=self._melted.copy(), emitter_power_w=self._power_w.copy())
        d["balance_error"] = total - self._e0 - log[:, :3].sum(axis=1)
        return d

    def energy_ledger(self, world: int = 0) -> dict:
        w = self._check_world(world)
        return {k: float(v[w]) for k, v in self.ledger_arrays().items()}

    def _cells(self) -> np.ndarray:
        if getattr(self, "_cell_centres", None) is None:  # fixed: made once
            nx, ny, nz = self._size
            dx = self.config.spacing
            i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
            c = self._origin + (np.stack([i, j, k], axis=-1).reshape(-1, 3) + 0.5) * dx
            self._cell_centres = np.tile(c, (self.n_worlds, 1))
        return self._cell_centres.copy()

    def _fill(self) -> np.ndarray:
        """Each cell's ice fraction, (cells,) world-major like :meth:`positions`."""
        hc = self.model.height.numpy()
        return np.clip(hc[..., None] - np.arange(self._size[2]), 0.0, 1.0).reshape(-1)

    def positions(self) -> np.ndarray:
        """Cell centres [m], (cells, 3), world-major (the renderer's pseudo particles)."""
        return self._cells()

    def media(self) -> np.ndarray:
        from .materials import Material

        return np.full(self.n_particles, int(Material.ICE), dtype=np.int32)

    def active(self) -> np.ndarray:
        return (self._fill() > 0.0).astype(np.int32)

    def liquid_fraction(self) -> np.ndarray:
        return 1.0 - self._fill()

    def temperatures(self) -> np.ndarray:
        return self.model.temp.numpy().reshape(-1).copy()

    def rollout(self, positions: np.ndarray, powers: np.ndarray, duration: float) -> ColumnRollout:
        """:meth:`ColumnModel.rollout` from the current state with the emitters' directions as set (an open-loop
        episode on Warp's tape; the simulation's state is left as it is)."""
        self.emitters.upload()
        return self.model.rollout(positions, powers, duration)

    # Snapshots ---------------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The whole state as host arrays (columns, ledger, clocks, emitters); :meth:`restore` puts it back."""
        m = self.model
        return dict(height=m.height.numpy().copy(), temp=m.temp.numpy().copy(), heat_log=m.heat_log.copy(),
                    mark=m.mark.numpy().copy(), updates=m._updates.copy(), since_lateral=m._since_lateral.copy(),
                    time=np.float64(self.time), world_time=self.world_time.copy(), power_w=self._power_w.copy(),
                    n_worlds=np.int64(self.n_worlds), size=np.array(self._size), **self.emitters.snapshot(),
                    scene_signature=np.array(self.scene_signature))

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot`; everything is checked first (sim/snapshots.py: the scene signature, every
        array's shape and kind, finite values, heights within the block, temperatures <= 0 C, powers in [0, 1]),
        so that on a ValueError the simulation is as it was."""
        from .snapshots import check_snapshot

        if not hasattr(snap, "get"):
            raise ValueError(f"snapshot must be a dict of arrays (snapshot()) or its np.load, got "
                             f"{type(snap).__name__}")
        if int(snap.get("n_worlds", -1)) != self.n_worlds or tuple(np.asarray(snap.get("size", ()))) != self._size:
            raise ValueError("snapshot of another block or world count does not fit this column simulation")
        a = check_snapshot(snap, self.snapshot(), self.scene_signature)
        nz = self._size[2]
        if not ((a["height"] >= 0.0) & (a["height"] <= nz)).all():
            raise ValueError(f"snapshot heights must lie in [0, {nz}] cells")
        if not (a["temp"] <= 0.0 + 1e-4).all():
            raise ValueError("snapshot temperatures must be <= 0 C (ice)")
        if not (a["time"] >= 0.0 and (a["world_time"] >= 0.0).all()):
            raise ValueError("snapshot clocks (time, world_time) must be >= 0")
        if not ((a["emit_pow"] >= 0.0) & (a["emit_pow"] <= 1.0)).all():
            raise ValueError("snapshot emitter powers (emit_pow) must lie in [0, 1]")
        m = self.model
        m.height.assign(a["height"])
        m.temp.assign(a["temp"])
        m.mark.assign(a["mark"])
        m.heat_log[:] = a["heat_log"]
        m._updates[:] = a["updates"]
        m._since_lateral[:] = a["since_lateral"]
        self.time = float(a["time"])
        self.world_time[:] = a["world_time"]
        self._power_w[:] = a["power_w"]
        self.emitters.restore(a)
        m._full[:] = True
        self._derive()

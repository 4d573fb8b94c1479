"""Ice as rigid bodies (Sec 5.3): free ice moves under gravity, the forces of water and air on its particles
and collisions, floats, and splits into separate bodies when melting cuts a piece off.

"An ice object is represented by a set of particles, and its movement depends on forces acting on those
particles ... we treat an ice particle as if it were a water particle. The total force acting on the ice object
is the sum of forces coming from all its particles [TSK07]." Per substep, for every free ice particle i:

* fluid forces from water and air neighbours with the very pair terms the fluid kernels apply to the fluid
  side (sim/fluid.py, sim/air.py: pressure with water and ice counting each other by rest volume, viscosity,
  artificial viscosity, and the water's cohesion, which wets ice), so m_i a_i = -m_j a_j pair by pair and the
  fluid-ice exchange conserves momentum;
* collisions with the tank's boundary particles, anchored ice and the particles of other bodies: the
  repulsive, damping and frictional forces the paper lists, as a particle-pair spring-dashpot with Coulomb
  friction [Harada 2007; TSK07] (:func:`contact_acceleration`);
* gravity.

The body sums F = sum m_i a_i and the torque about its centre of mass, and integrates (symplectic Euler,
consistent with the fluids' leap-frog): V += F / M dt, L += tau dt, omega = R I^-1 R^T L, q += dt/2 (omega, 0) q,
then places its particles rigidly, x_i = p + R r_i, v_i = V + omega x (x_i - c). Mass, centre of mass and inertia
are summed from the body's current ice particles every substep, so a particle that melts leaves the body at once
(it becomes water with the velocity it had); the body's V and L are then corrected kinematically (same omega,
velocity of the new centre of mass). Each particle adds the inertia of its own cube, m dx^2 / 6, so a body of one
particle still has a finite inertia.

Splitting: after every step the free ice particles of each body are grouped into connected components of the
lattice (face or edge neighbours, 18-neighbourhood, fixed because bodies are rigid) on the host; each component
but the largest becomes a new body carrying the velocity of the parent at its centre of mass and the parent's
angular velocity (:class:`RigidBodies`).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .fluid import artificial_viscosity_term, cohesion_acceleration, pair_pressure_acceleration, viscous_acceleration
from .kernels import MODULE_OPTIONS
from .materials import Material
from .neighbors import min_image
from .types import ICE, SOLID, WALL_BODY

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)


#: contact spring: omega_c dt_max = this (explicit spring integration is stable for omega dt < 2; a body resting
#: on its bottom layer then sinks (n_layers g / omega_c^2) into it, 0.3 % of a spacing for a 10-layer block)
CONTACT_OMEGA_DT = 0.3
#: per-body sums are spread over this many slots (particle i adds to lane i mod LANES) and added up by the body's
#: own thread: float atomics from every particle of a large body on one address serialise on a GPU (as they did
#: for the heat ledger, benchmarks/results/gpu_throughput.md). No GPU has timed this for the bodies themselves.
LANES = 32
LANES_C = wp.constant(LANES)
#: lattice neighbours that keep ice particles of one body together (face and edge neighbours)
_OFFSETS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if 0 < i * i + j * j + k * k <= 2], dtype=np.int64)


@wp.func
def contact_acceleration(d: wp.vec3, v_rel: wp.vec3, d0: float, omega: float, zeta: float, mu: float):
    """Collision force per unit mass on particle i from particle j [m/s^2] (Sec 5.3: repulsive, damping,
    frictional), for d = x_i - x_j and v_rel = v_i - v_j.

    Normal: a_n = omega^2 (d0 - r) - 2 zeta omega v_n while the particles overlap (r < d0, the lattice spacing)
    and the result pushes (a_n > 0); tangential: Coulomb friction opposing the sliding velocity, capped by a
    viscous limit 2 zeta omega |v_t| so that it never reverses the sliding within a substep. Equal and opposite
    for particles of equal mass.
    """
    r = wp.length(d)
    if r >= d0 or r <= 1.0e-12 * d0:
        return wp.vec3(0.0)
    n = d / r
    vn = wp.dot(v_rel, n)
    an = omega * omega * (d0 - r) - 2.0 * zeta * omega * vn
    if an <= 0.0:
        return wp.vec3(0.0)
    a = n * an
    vt = v_rel - n * vn
    vtl = wp.length(vt)
    if vtl > 1.0e-9:
        a -= vt * (wp.min(mu * an, 2.0 * zeta * omega * vtl) / vtl)
    return a


# Keeps Warp's grid-stride loop: lean, this kernel took 71 registers instead of 62 (sm_90), one resident block less.
@wp.kernel(grid_stride=True)
def rigid_particle_forces(
    # Model:
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    mat_viscosity: wp.array[float],
    mat_stiffness: wp.array[float],
    wall_velocity: wp.array[wp.vec3],
    gravity: wp.vec3,
    art_visc: float,
    gamma: float,
    h: float,
    d0: float,
    omega: float,
    zeta: float,
    mu: float,
    length: wp.vec3,
    periodic: wp.vec3,
    tank_lo: wp.vec3,
    tank_hi: wp.vec3,
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    rigid: wp.array[wp.int32],
    body: wp.array[wp.int32],
    # State in:
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    density: wp.array[float],
    pressure: wp.array[float],
    # Out (own slot of free ice particles):
    accel: wp.array[wp.vec3],
):
    """Acceleration of each free ice particle: fluid pair forces as for water, contacts, gravity (Sec 5.3).

    The tank's faces act as planes half a spacing outside the last lattice layer (where the wall particles would
    touch): contact with the wall *particles* would make the floor an egg-crate whose hollows hold a block (one
    launched at 0.3 m/s along the floor stopped after 14 mm even without friction). Solid boxes inside the tank
    (a ceiling, a stand) keep particle contacts."""
    i = wp.tid()
    b = rigid[i]
    if b < 0 or active[i] == 0 or medium[i] != ICE:
        return
    xi = x[i]
    vi = v[i]
    rho_i = density[i]
    p_i = pressure[i]
    m_i = mass[i]
    mu_i = mat_viscosity[ICE]
    c_i = wp.sqrt(mat_stiffness[ICE])
    a = gravity
    for n in range(nbr_count[i]):
        j = nbr_index[n, i]
        d = min_image(xi - x[j], length, periodic)
        r = wp.length(d)
        if r >= h or active[j] == 0:
            continue
        mj = medium[j]
        if mj == SOLID:
            if body[j] != WALL_BODY:
                a += contact_acceleration(d, vi - wall_velocity[j], d0, omega, zeta, mu)
            continue
        if mj == ICE:
            if rigid[j] != b:  # another body, or anchored ice
                a += contact_acceleration(d, vi - v[j], d0, omega, zeta, mu)
            continue
        # A water or air neighbour: the fluid kernel's pair terms with i as the ice side.
        vj = mass[j] / density[j]
        a += pair_pressure_acceleration(d, h, ICE, mj, m_i, mass[j], rho_i, density[j], p_i, pressure[j],
                                        mat_rest_density)
        u_ji = v[j] - vi
        a += viscous_acceleration(r, rho_i, mu_i, mat_viscosity[mj], u_ji, vj, h)
        if art_visc > 0.0:
            a -= artificial_viscosity_term(d, r, u_ji, art_visc, h, c_i, wp.sqrt(mat_stiffness[mj]), rho_i, density[j],
                                           mass[j])
        if gamma > 0.0:  # water wets ice: the reaction of the water's cohesion to this particle
            a += cohesion_acceleration(d, r, h, gamma, ICE, mj, mass[j], rho_i, density[j], mat_rest_density)
    for k in range(3):  # the tank's faces
        if periodic[k] == 0.0:
            e = wp.vec3(0.0)
            e[k] = 1.0
            depth = tank_lo[k] + 0.5 * d0 - xi[k]
            if depth > 0.0:
                a += contact_acceleration(e * (d0 - wp.min(depth, 0.99 * d0)), vi, d0, omega, zeta, mu)
            depth = xi[k] - (tank_hi[k] - 0.5 * d0)
            if depth > 0.0:
                a += contact_acceleration(e * (-(d0 - wp.min(depth, 0.99 * d0))), vi, d0, omega, zeta, mu)
    accel[i] = a


@wp.kernel
def accumulate_bodies(
    mass: wp.array[float],
    rigid: wp.array[wp.int32],
    r_body: wp.array[wp.vec3],
    body_p: wp.array[wp.vec3],
    x: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    accel: wp.array[wp.vec3],
    # Out (per body, atomics):
    body_count: wp.array[wp.int32],
    body_mass: wp.array[float],
    body_m1: wp.array[wp.vec3],
    body_m2: wp.array[wp.mat33],
    body_force: wp.array[wp.vec3],
    body_torque: wp.array[wp.vec3],
):
    """Per body (in LANES slots each): count, mass, first and second moments of the body-frame offsets, force and
    torque about p."""
    i = wp.tid()
    b = rigid[i]
    if b < 0 or active[i] == 0 or medium[i] != ICE:
        return
    m = mass[i]
    r = r_body[i]
    f = accel[i] * m
    k = b * LANES_C + i % LANES_C
    wp.atomic_add(body_count, k, 1)
    wp.atomic_add(body_mass, k, m)
    wp.atomic_add(body_m1, k, r * m)
    wp.atomic_add(body_m2, k, wp.outer(r, r) * m)
    wp.atomic_add(body_force, k, f)
    wp.atomic_add(body_torque, k, wp.cross(x[i] - body_p[b], f))


@wp.func
def body_inertia(mass: float, m1: wp.vec3, m2: wp.mat33, cube: float):
    """Body-frame inertia tensor about the centre of mass [kg m^2] from the sums of m, m r, m r r^T, plus the
    particles' own cubes (cube = dx^2 / 6)."""
    c = m1 / mass
    eye = wp.identity(n=3, dtype=float)
    tr = m2[0, 0] + m2[1, 1] + m2[2, 2]
    return eye * tr - m2 - (eye * wp.dot(c, c) - wp.outer(c, c)) * mass + eye * (mass * cube)


@wp.kernel
def integrate_bodies(
    dt: float,
    cube: float,
    # In/out per body:
    body_count: wp.array[wp.int32],
    body_mass: wp.array[float],
    body_m1: wp.array[wp.vec3],
    body_m2: wp.array[wp.mat33],
    body_force: wp.array[wp.vec3],
    body_torque: wp.array[wp.vec3],
    body_p: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_v: wp.array[wp.vec3],
    body_l: wp.array[wp.vec3],
    body_w: wp.array[wp.vec3],
    body_c: wp.array[wp.vec3],
    body_count_prev: wp.array[wp.int32],
    body_alive: wp.array[wp.int32],
):
    """Symplectic Euler step of every live body; zeroes its sums for the next substep."""
    b = wp.tid()
    count = int(0)
    m = float(0.0)
    m1 = wp.vec3(0.0)
    m2 = wp.mat33(0.0)
    f = wp.vec3(0.0)
    tq = wp.vec3(0.0)
    for lane in range(LANES_C):  # add up the body's lanes and clear them for the next substep
        k = b * LANES_C + lane
        count += body_count[k]
        m += body_mass[k]
        m1 += body_m1[k]
        m2 += body_m2[k]
        f += body_force[k]
        tq += body_torque[k]
        body_count[k] = 0
        body_mass[k] = 0.0
        body_m1[k] = wp.vec3(0.0)
        body_m2[k] = wp.mat33(0.0)
        body_force[k] = wp.vec3(0.0)
        body_torque[k] = wp.vec3(0.0)
    if body_alive[b] == 0:
        return
    if count == 0:  # every particle melted
        body_alive[b] = 0
        return
    q = body_q[b]
    rot = wp.quat_to_matrix(q)
    c_l = m1 / m
    inertia = body_inertia(m, m1, m2, cube)
    c = body_p[b] + rot * c_l
    w = body_w[b]
    vel = body_v[b]
    lmom = body_l[b]
    if count != body_count_prev[b]:  # particles melted off (or it was split): same omega, new centre of mass
        vel = vel + wp.cross(w, c - body_c[b])
        lmom = rot * inertia * wp.transpose(rot) * w
        body_count_prev[b] = count
    vel = vel + f * (dt / m)
    lmom = lmom + (tq - wp.cross(c - body_p[b], f)) * dt
    w = rot * wp.inverse(inertia) * wp.transpose(rot) * lmom
    q = wp.normalize(q + (wp.quat(w[0], w[1], w[2], 0.0) * q) * (0.5 * dt))
    c = c + vel * dt
    body_p[b] = c - wp.quat_to_matrix(q) * c_l
    body_q[b] = q
    body_v[b] = vel
    body_l[b] = lmom
    body_w[b] = w
    body_c[b] = c


@wp.kernel
def place_rigid_particles(
    world: wp.array[wp.int32],
    r_body: wp.array[wp.vec3],
    body_p: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_v: wp.array[wp.vec3],
    body_w: wp.array[wp.vec3],
    body_c: wp.array[wp.vec3],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    flag_nonfinite: int,
    # In/out (own slot):
    rigid: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    error_flags: wp.array2d[wp.int32],
    # Out (one counter):
    n_left: wp.array[wp.int32],
):
    """x_i = p + R r_i, v_i = V + omega x (x_i - c) for every free ice particle; a particle that melted (or
    drained) leaves its body for good, counted in ``n_left`` (only then can a body have come apart: the host's
    split check runs only when the count changed)."""
    i = wp.tid()
    b = rigid[i]
    if b < 0:
        return
    if medium[i] != ICE or active[i] == 0:
        rigid[i] = -1
        wp.atomic_add(n_left, 0, 1)
        return
    xn = body_p[b] + wp.quat_rotate(body_q[b], r_body[i])
    vn = body_v[b] + wp.cross(body_w[b], xn - body_c[b])
    if not (wp.isfinite(xn) and wp.isfinite(vn)):
        error_flags[world[i], flag_nonfinite] = 1
    x[i] = xn
    v[i] = vn


@wp.kernel
def restore_rigid_slots(mask: wp.array[wp.int32], world: wp.array[wp.int32], perm: wp.array[wp.int32],
                        rigid0: wp.array[wp.int32], rigid: wp.array[wp.int32]):
    """Reset (own slot): each particle of a world with ``mask`` set gets back the body slot it was built with
    (``rigid0`` in build order; ``perm``: storage slot -> build index, the identity unless reordered by cell)."""
    i = wp.tid()
    if mask[world[i]] != 0:
        rigid[i] = rigid0[perm[i]]


@wp.kernel
def restore_bodies(mask: wp.array[wp.int32], capacity: int, p0: wp.array[wp.vec3], q0: wp.array[wp.quat],
                   v0: wp.array[wp.vec3], l0: wp.array[wp.vec3], w0: wp.array[wp.vec3], c0: wp.array[wp.vec3],
                   count0: wp.array[wp.int32], alive0: wp.array[wp.int32],
                   # Out (own slot):
                   body_p: wp.array[wp.vec3], body_q: wp.array[wp.quat], body_v: wp.array[wp.vec3],
                   body_l: wp.array[wp.vec3], body_w: wp.array[wp.vec3], body_c: wp.array[wp.vec3],
                   body_count_prev: wp.array[wp.int32], body_alive: wp.array[wp.int32]):
    """Reset (own slot): every body slot of a world with ``mask`` set back to its build state."""
    b = wp.tid()
    if mask[b // capacity] != 0:
        body_p[b] = p0[b]
        body_q[b] = q0[b]
        body_v[b] = v0[b]
        body_l[b] = l0[b]
        body_w[b] = w0[b]
        body_c[b] = c0[b]
        body_count_prev[b] = count0[b]
        body_alive[b] = alive0[b]


def connected_components(n: int, edges: np.ndarray) -> np.ndarray:
    """Component label (the smallest node index in it) of each of n nodes joined by ``edges`` (E, 2)."""
    lab = np.arange(n)
    if len(edges) == 0:
        return lab
    a, b = edges[:, 0], edges[:, 1]
    while True:
        m = np.minimum(lab[a], lab[b])
        new = lab.copy()
        np.minimum.at(new, a, m)
        np.minimum.at(new, b, m)
        new = new[new]  # pointer jumping: labels converge in O(log diameter) sweeps
        if np.array_equal(new, lab):
            return lab
        lab = new


def lattice_edges(idx: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Pairs (i, j), i < j, of lattice sites ``idx`` (n, 3) that are face or edge neighbours in the same group."""
    if len(idx) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    lo = idx.min(axis=0) - 1
    span = idx.max(axis=0) - lo + 2
    key = lambda c: ((c[:, 2] - lo[2]) * span[1] + (c[:, 1] - lo[1])) * span[0] + (c[:, 0] - lo[0])  # noqa: E731
    k0 = key(idx)
    order = np.argsort(k0)
    ks = k0[order]
    out = []
    for off in _OFFSETS:
        kn = key(idx + off)
        pos = np.clip(np.searchsorted(ks, kn), 0, len(ks) - 1)
        hit = ks[pos] == kn
        i = np.nonzero(hit)[0]
        j = order[pos[hit]]
        keep = (i < j) & (group[i] == group[j])
        out.append(np.stack([i[keep], j[keep]], 1))
    return np.concatenate(out)


class RigidBodies:
    """Device state of the free ice bodies of a Simulation (all worlds) and the host-side splitting.

    Body slots are world-major: world w owns slots [w B, (w + 1) B); B = ``capacity`` per world (the initial
    bodies plus room for pieces). Particle arrays (rigid slot, body-frame offset) are per particle.
    """

    def __init__(self, *, n_per_world: int, n_worlds: int, free_body: np.ndarray, x: np.ndarray,
                 mass: np.ndarray, velocity: np.ndarray, lattice: np.ndarray, dx: float, dt_max: float,
                 device, capacity: int | None = None, angular_velocity: np.ndarray | None = None):
        """free_body: per particle of one world, the index (0..nb-1) of its free ice body or -1;
        angular_velocity: (nb, 3) initial spins [rad/s]."""
        self.device = device
        self.dx = float(dx)
        self.n_worlds = W = int(n_worlds)
        self.n_per_world = n = int(n_per_world)
        nb = int(free_body.max()) + 1
        self.n_initial = nb
        self.capacity = B = int(capacity or max(4 * nb, nb + 8))
        self.omega = CONTACT_OMEGA_DT / dt_max
        self.split_overflow = np.zeros(W, dtype=np.int64)  #: pieces left attached for lack of a free slot
        # Body frames: reference point at the initial centre of mass, identity orientation.
        p = np.zeros((B, 3))
        v0 = np.zeros((B, 3))
        n0 = np.zeros(B, dtype=np.int32)
        for k in range(nb):
            sel = free_body == k
            p[k] = (x[sel] * mass[sel, None]).sum(0) / mass[sel].sum()
            v0[k] = velocity[sel].mean(0)
            n0[k] = sel.sum()
        r_body = np.where(free_body[:, None] >= 0, x - p[np.maximum(free_body, 0)], 0.0)
        spin = np.zeros((B, 3))
        lmom = np.zeros((B, 3))
        if angular_velocity is not None and len(angular_velocity):
            spin[:nb] = angular_velocity
        for k in range(nb):
            sel = free_body == k
            s, m = r_body[sel], mass[sel]
            inertia = (np.eye(3) * ((s * s).sum(1) * m).sum() - np.einsum("n,ni,nj->ij", m, s, s)
                       + np.eye(3) * m.sum() * dx**2 / 6.0)
            lmom[k] = inertia @ spin[k]
        v_part = np.where(free_body[:, None] >= 0, v0[np.maximum(free_body, 0)]
                          + np.cross(spin[np.maximum(free_body, 0)], r_body), 0.0)
        self._v_part = np.tile(v_part, (W, 1))
        rigid = np.tile(free_body, W) + np.where(np.tile(free_body, W) >= 0, np.repeat(np.arange(W) * B, n), 0)
        host0 = dict(
            rigid=rigid.astype(np.int32),
            p=np.tile(p, (W, 1)), q=np.tile([0.0, 0.0, 0.0, 1.0], (W * B, 1)), v=np.tile(v0, (W, 1)),
            c=np.tile(p, (W, 1)), count_prev=np.tile(n0, W), alive=np.tile((np.arange(B) < nb).astype(np.int32), W),
            l=np.tile(lmom, (W, 1)), w=np.tile(spin, (W, 1)))
        f32 = lambda a, t=wp.float32: wp.array(np.asarray(a, dtype=np.float32), dtype=t, device=device)  # noqa: E731
        self.rigid = wp.array(host0["rigid"], dtype=wp.int32, device=device)
        self.r_body = f32(np.tile(r_body, (W, 1)), wp.vec3)
        self.body_p = f32(host0["p"], wp.vec3)
        self.body_q = f32(host0["q"], wp.quat)
        self.body_v = f32(host0["v"], wp.vec3)
        self.body_l = f32(host0["l"], wp.vec3)
        self.body_w = f32(host0["w"], wp.vec3)
        self.body_c = f32(host0["c"], wp.vec3)
        self.body_count_prev = wp.array(host0["count_prev"], dtype=wp.int32, device=device)
        self.body_alive = wp.array(host0["alive"], dtype=wp.int32, device=device)
        #: particles that have left a body since build (place_rigid_particles); split() reads it first
        self.n_left = wp.zeros(1, dtype=wp.int32, device=device)
        self._n_left_seen = 0
        # Device copies of the build state, for reset() without a host round trip.
        self._rigid0 = wp.clone(self.rigid)
        self._identity = wp.array(np.arange(W * n, dtype=np.int32), dtype=wp.int32, device=device)
        self._bodies0 = [wp.clone(a) for a in (self.body_p, self.body_q, self.body_v, self.body_l, self.body_w,
                                               self.body_c, self.body_count_prev, self.body_alive)]
        L = LANES  # per-substep sums, LANES slots per body (accumulate_bodies)
        self.body_count = wp.zeros(W * B * L, dtype=wp.int32, device=device)
        self.body_mass = wp.zeros(W * B * L, dtype=wp.float32, device=device)
        self.body_m1 = wp.zeros(W * B * L, dtype=wp.vec3, device=device)
        self.body_m2 = wp.zeros(W * B * L, dtype=wp.mat33, device=device)
        self.body_force = wp.zeros(W * B * L, dtype=wp.vec3, device=device)
        self.body_torque = wp.zeros(W * B * L, dtype=wp.vec3, device=device)
        # Splitting graph, in build order: lattice neighbours within one initial body, tiled over the worlds.
        free = np.nonzero(free_body >= 0)[0]
        e = lattice_edges(lattice[free], free_body[free])
        e = free[e] if len(e) else np.zeros((0, 2), dtype=np.int64)
        self.edges = np.concatenate([e + w * n for w in range(W)]) if len(e) else e
        self.mass = np.tile(mass, W)

    def reset(self, mask: wp.array, world: wp.array, perm: wp.array | None, sel: np.ndarray) -> None:
        """Restore the build state of the worlds whose ``mask`` entry (device, per world) is set, on the device:
        no host round trip, so an autoreset inside a batched env step does not synchronise. ``world``: each
        storage slot's world; ``perm``: slot -> build index (None: not reordered); ``sel``: the same worlds as a
        host mask (for the host-side split count)."""
        dev = self.device
        wp.launch(restore_rigid_slots, self.rigid.shape[0],
                  inputs=[mask, world, self._identity if perm is None else perm, self._rigid0],
                  outputs=[self.rigid], device=dev)
        wp.launch(restore_bodies, self.body_p.shape[0], inputs=[mask, self.capacity, *self._bodies0],
                  outputs=[self.body_p, self.body_q, self.body_v, self.body_l, self.body_w, self.body_c,
                           self.body_count_prev, self.body_alive], device=dev)
        self.split_overflow[np.asarray(sel, dtype=bool)] = 0

    #: device arrays that evolve (per particle: rigid slot, body-frame offset; per body slot: pose, momenta,
    #: reference point, particle count, alive); the per-substep sums are scratch
    _EVOLVING = ("rigid", "r_body", "body_p", "body_q", "body_v", "body_l", "body_w", "body_c", "body_count_prev",
                 "body_alive")

    def snapshot(self) -> dict[str, np.ndarray]:
        """The evolving state of every body as host arrays (for :meth:`sim.Simulation.snapshot`)."""
        out = {k: getattr(self, k).numpy().copy() for k in self._EVOLVING}
        out["split_overflow"] = self.split_overflow.copy()
        return out

    def restore(self, snap: dict) -> None:
        """Load a :meth:`snapshot` of bodies built from the same scene."""
        for k in self._EVOLVING:
            a, arr = np.asarray(snap[k]), getattr(self, k)
            if a.shape[0] != arr.shape[0]:
                raise ValueError(f"rigid-body snapshot field {k} has {a.shape[0]} entries, these bodies {arr.shape[0]}")
            arr.assign(a)
        self.split_overflow[:] = snap["split_overflow"]
        self._n_left_seen = -1  # check once after a restore

    def initial_particle_velocity(self) -> np.ndarray:
        """(n_worlds n, 3) velocities V + omega x r of the free ice particles as built (0 elsewhere), build order."""
        return self._v_part

    def n_bodies(self) -> np.ndarray:
        """Live free bodies per world, (n_worlds,)."""
        return self.body_alive.numpy().reshape(self.n_worlds, self.capacity).sum(axis=1)

    def left_since_last_check(self) -> bool:
        """Whether some particle has left its body since the last call (one 4-byte device->host read): bodies can
        have come apart only then, so :meth:`split` is needed only then."""
        n_left = int(self.n_left.numpy()[0])
        changed = n_left != self._n_left_seen
        self._n_left_seen = n_left
        return changed

    def split(self, positions, medium_built: np.ndarray, perm: np.ndarray | None) -> int:
        """Give every piece that melting cut off a body its own body (host side, between steps); returns the
        number of new bodies. ``medium_built``: media in build order; ``positions()``: positions in build order,
        called (one more device->host copy) only when some body has fallen apart."""
        rigid_cur = self.rigid.numpy()
        rigid = rigid_cur if perm is None else _unpermute(rigid_cur, perm)
        ice = (medium_built == int(Material.ICE)) & (rigid >= 0)
        e = self.edges
        if len(e):
            e = e[ice[e[:, 0]] & ice[e[:, 1]] & (rigid[e[:, 0]] == rigid[e[:, 1]])]
        lab = connected_components(len(rigid), e)
        members = np.nonzero(ice)[0]
        if len(members) == 0:
            return 0
        # Bodies with more than one component
        pairs = np.unique(np.stack([rigid[members], lab[members]], 1), axis=0)
        bodies, counts = np.unique(pairs[:, 0], return_counts=True)
        split_bodies = bodies[counts > 1]
        if len(split_bodies) == 0:
            return 0
        x_built = positions()
        host = {k: a.numpy() for k, a in (("p", self.body_p), ("q", self.body_q), ("v", self.body_v),
                                           ("l", self.body_l), ("w", self.body_w), ("c", self.body_c),
                                           ("count_prev", self.body_count_prev), ("alive", self.body_alive))}
        B, created = self.capacity, 0

        def com_inertia(part):
            m = self.mass[part]
            xc = (x_built[part] * m[:, None]).sum(0) / m.sum()
            s = x_built[part] - xc
            return xc, (np.eye(3) * ((s * s).sum(1) * m).sum() - np.einsum("n,ni,nj->ij", m, s, s)
                        + np.eye(3) * m.sum() * self.dx**2 / 6.0)

        for b in split_bodies:
            w = b // B
            sel = members[rigid[members] == b]
            comps, inv = np.unique(lab[sel], return_inverse=True)
            order = np.argsort(-np.bincount(inv))
            om, v_b, c_b = host["w"][b].copy(), host["v"][b].copy(), host["c"][b].copy()
            # Each piece, the one that keeps the body included: the parent's omega, and the parent's velocity
            # at the piece's own centre of mass (rigid kinematics at the instant of the split).
            for rank, c_i in enumerate(order):
                part = sel[inv == c_i]
                if rank == 0:
                    k = b  # the largest component keeps the body
                else:
                    free_slots = np.nonzero(host["alive"][w * B:(w + 1) * B] == 0)[0]
                    if len(free_slots) == 0:
                        self.split_overflow[w] += 1
                        continue
                    k = w * B + free_slots[0]
                    host["p"][k], host["q"][k] = host["p"][b], host["q"][b]
                    host["alive"][k] = 1
                    rigid[part] = k
                    created += 1
                xc, inertia = com_inertia(part)
                host["v"][k] = v_b + np.cross(om, xc - c_b)
                host["w"][k] = om
                host["l"][k] = inertia @ om
                host["c"][k] = xc
                host["count_prev"][k] = len(part)
        if created:
            self.rigid.assign((rigid if perm is None else rigid[perm]).astype(np.int32))
            for k, arr in (("p", self.body_p), ("q", self.body_q), ("v", self.body_v), ("l", self.body_l),
                           ("w", self.body_w), ("c", self.body_c), ("count_prev", self.body_count_prev),
                           ("alive", self.body_alive)):
                arr.assign(host[k])
        return created


def _unpermute(a: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Array in current slot order -> build order (perm: slot -> build index)."""
    out = np.empty_like(a)
    out[perm] = a
    return out

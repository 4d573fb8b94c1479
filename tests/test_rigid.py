"""Free ice as rigid bodies (Sec 5.3): free fall, resting contact, floating, collisions, splitting."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim.rigid import connected_components, lattice_edges

DX = 0.004


def _cfg(**kw):
    kw = dict(spacing=DX, air_model="surface_flux", melt_water="particles", wall_heat_transfer=0.0,
              ambient_heat_transfer=0.0) | kw
    return sim.SimConfig(**kw)


def _pair_distances(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x[:, None] - x[None], axis=2)


def test_free_fall_then_rest_on_the_floor_and_reset(device):
    """A free cube falls as z0 - g t^2 / 2, lands, comes to rest on the floor without sinking into it, stays
    rigid throughout; reset() puts it back as built."""
    b = sim.SceneBuilder(_cfg(), ((0, 0, 0), (0.04, 0.04, 0.06)))
    b.add_box("ice", (0.012, 0.012, 0.03), (0.028, 0.028, 0.046), temperature=-5.0, anchored=False)
    s = b.build(device, n_worlds=2)
    ice = s.media() == int(sim.Material.ICE)
    x0 = s.positions()[ice]
    st0 = s.rigid_body_states()
    # 16 mm at 4 mm spacing: 4 layers a side (round(L / dx), also where a face falls on a lattice site)
    assert st0["n_particles"].tolist() == [64] and s.rigid_body_states(1)["n_particles"].tolist() == [64]
    z0 = st0["com"][0, 2]
    for _ in range(6):
        s.step(0.01)
        t = s.time
        z = s.rigid_body_states()["com"][0, 2]
        assert z == pytest.approx(z0 - 0.5 * 9.81 * t * t, abs=1e-4)  # first order in dt: g t dt / 2 ~ 3e-5 m
    s.step(0.5)
    st = s.rigid_body_states()
    x = s.positions()[ice]
    assert np.linalg.norm(st["velocity"][0]) < 0.01
    assert x[:, 2].min() > 0.5 * DX - 0.05 * DX  # the bottom layer sits on its lattice site above the floor
    assert x[:, 2].min() < 0.5 * DX + 0.05 * DX  # ... and landed there
    np.testing.assert_allclose(_pair_distances(x), _pair_distances(x0), atol=1e-5)  # rigid
    np.testing.assert_allclose(s.rigid_body_states(1)["com"], st["com"], atol=1e-6)  # both worlds alike
    s.reset(worlds=[0])
    np.testing.assert_allclose(s.positions()[ice][:64], x0[:64], atol=1e-7)  # world 0 as built
    assert s.positions()[ice][64:, 2].min() < 0.6 * DX  # world 1 still on the floor
    assert s.rigid_body_states()["com"][0, 2] == pytest.approx(z0, abs=1e-6)
    assert np.abs(s.rigid_body_states()["velocity"]).max() == 0.0


def test_reset_of_one_world_with_particles_reordered_by_cell(device):
    """With the arrays reordered by cell (sort_interval), resetting world 0 puts its free block back as built (on
    the device, through the slot -> build-index map) and leaves world 1's falling block where it was."""
    def build():
        b = sim.SceneBuilder(_cfg(), ((0, 0, 0), (0.04, 0.04, 0.06)))
        b.add_box("ice", (0.012, 0.012, 0.03), (0.028, 0.028, 0.046), temperature=-5.0, anchored=False)
        b.add_box("water", (0.0, 0.0, 0.0), (0.04, 0.04, 0.008), temperature=5.0)
        return b.build(device, n_worlds=2)

    s, fresh = build(), build()
    s.sort_interval = 2
    s.step(0.03)
    assert (s._perm.numpy() != np.arange(s.n_particles)).any(), "nothing was reordered"
    falling = s.rigid_body_states(1)
    s.reset(worlds=[0])
    n = s.n_particles // 2
    np.testing.assert_allclose(s.positions()[:n], fresh.positions()[:n], atol=1e-7)
    np.testing.assert_array_equal(s.rigid_bodies_of_particles(), fresh.rigid_bodies_of_particles())
    for k, v in fresh.rigid_body_states(0).items():
        np.testing.assert_allclose(s.rigid_body_states(0)[k], v, atol=1e-7, err_msg=k)
    for k, v in falling.items():
        np.testing.assert_array_equal(s.rigid_body_states(1)[k], v, err_msg=k)
    assert falling["com"][0, 2] < fresh.rigid_body_states(1)["com"][0, 2] - 1e-3  # world 1 had fallen


@pytest.mark.parametrize("friction", [0.0, 0.3])
def test_block_slides_on_the_floor_with_coulomb_friction(device, friction):
    """A block launched along the floor slides v^2 / (2 mu g) before it stops (15.3 mm at 0.3 m/s and mu = 0.3),
    and without friction keeps its speed: the tank's faces are planes, not a bumpy layer of wall particles."""
    b = sim.SceneBuilder(_cfg(ice_friction=friction), ((0, 0, 0), (0.1, 0.03, 0.03)))
    b.add_box("ice", (0.008, 0.008, 0.0), (0.024, 0.024, 0.008), temperature=-5.0, anchored=False,
              velocity=(0.3, 0.0, 0.0))
    s = b.build(device)
    x0 = s.rigid_body_states()["com"][0, 0]
    s.step(0.15)
    st = s.rigid_body_states()
    slid = st["com"][0, 0] - x0
    if friction == 0.0:
        assert st["velocity"][0, 0] == pytest.approx(0.3, abs=1e-3) and slid == pytest.approx(0.045, abs=5e-4)
    else:
        assert abs(st["velocity"][0, 0]) < 1e-3
        assert slid == pytest.approx(0.3**2 / (2 * friction * 9.81), rel=0.03)


def test_contact_damping_sets_how_far_a_dropped_block_bounces(device):
    """A 4-layer cube dropped flat on the floor rebounds like one damped spring: its 16 bottom contacts (damping
    ratio zeta each) carry 4 layers, so the body sees zeta / sqrt(4) and the restitution is
    exp(-pi zeta_b / sqrt(1 - zeta_b^2)) (0.673 at zeta = 0.25; the contacts never pull, which adds a little).
    Without damping the contact gives the speed back; heavy damping leaves it at rest on the floor."""
    rebound = {}
    for zeta in (0.0, 0.25, 4.0):
        b = sim.SceneBuilder(_cfg(ice_contact_damping=zeta), ((0, 0, 0), (0.04, 0.04, 0.04)))
        b.add_box("ice", (0.012, 0.012, 0.008), (0.028, 0.028, 0.024), temperature=-5.0, anchored=False,
                  velocity=(0.0, 0.0, -0.3))
        s = b.build(device)
        vz = []
        for _ in range(40):
            s.step(0.001)
            vz.append(s.rigid_body_states()["velocity"][0, 2])
        vz = np.array(vz)
        assert vz[:5].max() < -0.3 and vz[-1] > vz.min()  # falls, then hits the floor within 40 ms
        rebound[zeta] = vz.max() / -vz.min()
    zeta_b = 0.25 / 2.0
    assert rebound[0.0] > 0.95
    assert rebound[0.25] == pytest.approx(np.exp(-np.pi * zeta_b / np.sqrt(1.0 - zeta_b**2)), rel=0.05)
    assert rebound[4.0] < 0.05


def test_collision_conserves_momentum_and_angular_momentum(device):
    """Two cubes meet off-centre in zero gravity: they do not pass through each other, and their total linear
    and angular momentum (about the origin, orbital plus spin) are those before the collision."""
    b = sim.SceneBuilder(_cfg(gravity=(0.0, 0.0, 0.0)), ((0, 0, 0), (0.08, 0.048, 0.032)))
    b.add_box("ice", (0.008, 0.008, 0.008), (0.024, 0.024, 0.024), temperature=-5.0, anchored=False,
              velocity=(0.3, 0.0, 0.0))
    b.add_box("ice", (0.044, 0.016, 0.008), (0.060, 0.032, 0.024), temperature=-5.0, anchored=False,
              velocity=(-0.3, 0.0, 0.0))
    s = b.build(device)

    def momenta():
        st = s.rigid_body_states()
        p = (st["mass"][:, None] * st["velocity"]).sum(0)
        lin = sum(st["mass"][k] * np.cross(st["com"][k], st["velocity"][k]) for k in range(len(st["mass"])))
        x, v, ice = s.positions(), s.velocities(), s.media() == int(sim.Material.ICE)
        mass = s.model.particle_mass.numpy()[ice]
        ang = (mass[:, None] * np.cross(x[ice], v[ice])).sum(0)  # orbital + spin, from the particles
        return p, ang, lin

    p0, l0, _ = momenta()
    body = s.bodies()
    a, c = body == 0, body == 1
    min_gap = np.inf
    for _ in range(16):
        s.step(0.005)
        x = s.positions()
        min_gap = min(min_gap, _pair_distances(np.concatenate([x[a], x[c]]))[: a.sum(), a.sum():].min())
    p1, l1, _ = momenta()
    st = s.rigid_body_states()
    assert st["velocity"][0, 0] < 0.15 and st["velocity"][1, 0] > -0.15  # they met and pushed each other back
    assert min_gap > 0.6 * DX
    pref = float(st["mass"][0]) * 0.3
    assert np.abs(p1 - p0).max() < 0.01 * pref
    assert np.abs(l1 - l0).max() < 0.03 * pref * 0.016
    assert np.abs(st["angular_velocity"]).max() > 0.1  # the off-centre hit set them spinning


def test_spinning_bar_splits_where_it_melts(device):
    """A spinning bar whose middle melts (and drains) falls apart into two bodies (Sec 5.3), each keeping the
    parent's spin and flying off in a straight line with the parent's velocity at its own centre of mass."""
    cfg = _cfg(gravity=(0.0, 0.0, 0.0), melt_water="drained")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.08, 0.08, 0.024)))
    spin = 2.0  # rad/s about z
    b.add_box("ice", (0.016, 0.036, 0.008), (0.064, 0.044, 0.016), temperature=-5.0, anchored=False,
              angular_velocity=(0.0, 0.0, spin))
    s = b.build(device)
    x = s.positions()
    ice = s.media() == int(sim.Material.ICE)
    cut = ice & (np.abs(x[:, 0] - 0.038) < 1.25 * DX)  # three slices across the bar, off its centre
    assert cut.sum() == 12
    h = s.state.particle_enthalpy.numpy()
    h[cut] = 2.0 * s.model.particle_latent.numpy()[cut]  # melted through
    s.state.particle_enthalpy.assign(h)
    s.step(0.002)
    st = s.rigid_body_states()
    assert len(st["slot"]) == 2 and sorted(st["n_particles"].tolist()) == [16, 20]
    np.testing.assert_allclose(st["angular_velocity"][:, 2], spin, rtol=0.02)
    # each piece moves off with omega x (its centre - the bar's centre): opposite, tangential velocities
    c = st["com"] - np.array([0.04, 0.04, 0.012])
    np.testing.assert_allclose(st["velocity"], np.cross([0.0, 0.0, spin], c), atol=0.05 * spin * 0.01)
    # Free bodies from now on: the centres move in straight lines (were they still one body, they would circle
    # the bar's centre at 14-16 mm; after 0.3 s the lines are 1-2 mm further out).
    c0, v0 = st["com"].copy(), st["velocity"].copy()
    s.step(0.3)
    st = s.rigid_body_states()
    np.testing.assert_allclose(st["com"], c0 + 0.3 * v0, atol=2e-4)
    np.testing.assert_allclose(st["angular_velocity"][:, 2], spin, rtol=0.02)


def test_free_ice_arguments_are_checked():
    b = sim.SceneBuilder(_cfg(), ((0, 0, 0), (0.04, 0.04, 0.04)))
    with pytest.raises(ValueError, match="anchored=False is only valid for ice"):
        b.add_box("water", (0, 0, 0), (0.04, 0.04, 0.01), temperature=1.0, anchored=False)
    with pytest.raises(ValueError, match="angular_velocity is only valid for free ice"):
        b.add_box("ice", (0, 0, 0), (0.04, 0.04, 0.01), temperature=-1.0, angular_velocity=(0, 0, 1))
    with pytest.raises(ValueError, match="ice_friction"):
        sim.SimConfig(ice_friction=-0.1)
    with pytest.raises(ValueError, match="ice_contact_damping"):
        sim.SimConfig(ice_contact_damping=-0.5)
    with pytest.raises(ValueError, match="anchored must be True or False"):
        b.add_box("ice", (0, 0, 0), (0.04, 0.04, 0.01), temperature=-1.0, anchored="no")
    static = sim.SceneBuilder(sim.SimConfig(spacing=DX, fluid_dynamics=False, air_model="surface_flux"),
                              ((0, 0, 0), (0.04, 0.04, 0.04)))
    with pytest.raises(ValueError, match="needs fluid_dynamics=True"):
        static.add_box("ice", (0, 0, 0), (0.04, 0.04, 0.01), temperature=-1.0, anchored=False)


def test_connected_components_and_lattice_edges():
    """Components of a lattice bar cut in the middle; an edge (diagonal) contact keeps two cubes together."""
    bar = np.array([(i, 0, 0) for i in range(7) if i != 3])
    e = lattice_edges(bar, np.zeros(len(bar), int))
    lab = connected_components(len(bar), e)
    assert len(set(lab[:3])) == 1 and len(set(lab[3:])) == 1 and lab[0] != lab[3]
    diag = np.array([(0, 0, 0), (1, 1, 0), (2, 2, 1)])
    lab = connected_components(3, lattice_edges(diag, np.zeros(3, int)))
    assert lab[0] == lab[1] and lab[2] != lab[1]  # face/edge neighbours join, corner neighbours do not
    assert len(lattice_edges(bar, np.arange(len(bar)))) == 0  # never across groups (bodies)

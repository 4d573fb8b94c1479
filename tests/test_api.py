"""The public sim API: building, stepping, read-back, and modelling only what a scene needs."""

import numpy as np
import pytest

import sim
from sim import Material


def _carving_scene(device, preset, **overrides):
    cfg = sim.SimConfig.preset(preset, **overrides)
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.05, 0.05, 0.05)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.04, 0.04, 0.02), temperature=-1.0)
    if cfg.air_model == "sph":
        b.add_air()
    b.add_emitter((0.025, 0.025, 0.035), power=1.0)
    return b.build(device)


def test_readback_shapes_units_and_world_ids(device):
    """Every read-back is a fresh numpy array of the documented shape; all particles carry world 0."""
    s = _carving_scene(device, "surface_flux")
    n = s.n_particles
    assert s.positions().shape == (n, 3) and s.velocities().shape == (n, 3)
    assert s.temperatures().shape == (n,) and s.liquid_fraction().shape == (n,) and s.media().shape == (n,)
    assert (s.model.particle_world.numpy() == 0).all()
    a = s.positions()
    a[:] = 123.0
    assert not np.allclose(s.positions(), 123.0)  # a copy, not a view into the simulator
    d = s.depth_map()
    assert d.shape == (6, 6) and (d == 0).all()  # one cell per particle column, nothing carved yet
    led = s.energy_ledger()
    for key in ("total_enthalpy", "heat_emitter", "heat_wall", "heat_ambient", "melted_mass", "balance_error"):
        assert np.isfinite(led[key])


def test_surface_flux_level_models_only_ice(device):
    """The heat-only surface-flux level has no air or wall particles and launches no fluid kernels."""
    s = _carving_scene(device, "surface_flux")
    assert set(np.unique(s.media())) == {int(Material.ICE)}
    assert (s.bodies() >= 0).all()  # no tank-wall particles
    assert s.densities().size == 0 and s.state.particle_pressure.shape[0] == 0  # no dynamics arrays
    s.step(s.dt)
    assert "accelerations" not in s.last_stages and "density_pressure" not in s.last_stages
    assert "emit_into_air" not in s.last_stages and "surface_flux_heat" in s.last_stages


def _assert_same_run_without(device, heat_form, switch: str):
    """Two melting surface-flux scenes (drained neighbours and wall cooling in them), the second with the
    Solver attribute ``switch`` (a fast path, on in the first) turned off, give bit for bit the same run over
    10 steps. Returns the first scene."""
    kw = dict(heat_form=heat_form, thermal_factor=200.0, wall_heat_transfer=50.0)
    on, off = _carving_scene(device, "surface_flux", **kw), _carving_scene(device, "surface_flux", **kw)
    assert getattr(on.solver, switch)
    setattr(off.solver, switch, False)
    for _ in range(10):
        on.step(0.5)
        off.step(0.5)
    assert (~on.active()).sum() > 0, "nothing drained"
    assert np.array_equal(on.state.particle_enthalpy.numpy(), off.state.particle_enthalpy.numpy())
    if device == "cpu":
        assert on.energy_ledger() == off.energy_ledger()
    else:  # the ledger's sums are atomic adds, whose order (hence last bit) varies on a GPU (H200: 16th digit);
        # balance_error is a difference of totals, so its rounding scales with them
        led = off.energy_ledger()
        scale = abs(led["total_enthalpy"])
        for k, v in on.energy_ledger().items():
            assert v == pytest.approx(led[k], rel=1e-12, abs=1e-12 * scale), k
    assert np.array_equal(on.depth_map(), off.depth_map())
    return on


@pytest.mark.parametrize("heat_form", ["gradient", "laplacian"])
def test_fused_heat_and_surface_flux_equal_the_two_kernels(device, heat_form):
    """Heat-only surface-flux scenes run heat and surface flux as one kernel: bit for bit the two separate kernels
    (the emitter melts particles through, so drained neighbours and wall cooling are in it)."""
    _assert_same_run_without(device, heat_form, "fused_surface_flux")


@pytest.mark.parametrize("heat_form", ["gradient", "laplacian"])
def test_static_pair_geometry_equals_computing_it_every_substep(device, heat_form):
    """Heat-only scenes compute each listed pair's geometry once (sim.emitters.pair_geometry) and read it every
    substep: bit for bit the pass that computes it every substep, in both forms of Eq 1, with particles draining
    (their stale pairs are skipped) and wall cooling on."""
    s = _assert_same_run_without(device, heat_form, "static_geometry")
    assert s.solver.pair_heat.shape[1] == s.n_particles


def test_sph_air_level_has_air_walls_and_fluid_kernels(device):
    """The SPH-air level builds air and wall particles and runs the fluid and emitter stages."""
    s = _carving_scene(device, "sph_air")
    media = set(np.unique(s.media()))
    assert {int(Material.AIR), int(Material.ICE), int(Material.SOLID)} <= media
    s.step(s.dt)
    assert {"density_pressure", "accelerations", "emit_into_air"} <= set(s.last_stages)


def test_emitter_melts_and_drained_mass_and_energy_are_counted(device):
    """A full-power emitter over ice (surface flux, drained) carves the map; drained mass equals melted mass."""
    s = _carving_scene(device, "surface_flux", thermal_factor=200.0)
    for _ in range(10):
        s.step(0.5)
    led = s.energy_ledger()
    assert led["drained_mass"] > 0, "nothing melted"
    assert (~s.active()).sum() > 0
    # Drained melt water carries all the melted mass; on top of it, each vanished particle's last sliver
    # (< 5% of its mass, unmelted) breaks off with it.
    gone = (~s.active()).sum()
    m_particle = 917.0 * s.config.spacing**3
    assert led["melted_mass"] <= led["drained_mass"] + 1e-9
    assert led["drained_mass"] - led["melted_mass"] <= 0.05 * m_particle * gone + 1e-9
    assert abs(led["balance_error"]) < 1e-3 * abs(led["heat_emitter"])
    d = s.depth_map()
    assert d.max() > 0.004 and d[2:4, 2:4].mean() > d[0, 0]  # deepest under the emitter, not at the corner


def test_set_emitter_validates_and_moves(device):
    """set_emitter moves and powers an emitter between steps and refuses bad values naming them."""
    s = _carving_scene(device, "surface_flux")
    s.set_emitter(0, position=(0.01, 0.01, 0.04), power=0.25)
    st = s.emitter_state()
    np.testing.assert_allclose(st["position"][0], (0.01, 0.01, 0.04), atol=1e-7)
    assert st["power"][0] == pytest.approx(0.25)
    with pytest.raises(ValueError, match="power"):
        s.set_emitter(0, power=float("nan"))
    with pytest.raises(ValueError, match="inside the tank"):
        s.set_emitter(0, position=(0.5, 0.0, 0.0))
    with pytest.raises(ValueError, match="index"):
        s.set_emitter(3, power=0.1)
    with pytest.raises(ValueError, match="duration"):
        s.step(-1.0)


def test_material_overrides_apply_and_unknown_fields_raise(device):
    """Per-scene material overrides change the physics inputs; unknown fields are refused."""
    cfg = sim.SimConfig.preset("surface_flux")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)), materials={"ice": {"conductivity": 4.0}})
    assert b.materials[Material.ICE].conductivity == 4.0
    with pytest.raises(ValueError, match="conductivty"):
        sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)), materials={"ice": {"conductivty": 4.0}})
    with pytest.raises(ValueError, match="heat_capacity"):
        sim.MaterialProps(rest_density=1, thermal_density=1, heat_capacity=-1, conductivity=1, viscosity=0,
                          stiffness=1)


def _warm_water_in_a_cold_tank(device, wall_heat_transfer):
    """Water at 40 C in a 0 C tank with wall particles (the surface flux's ambient exchange off), 30 substeps."""
    cfg = sim.SimConfig(spacing=0.004, air_model="surface_flux", melt_water="particles", thermal_factor=100.0,
                        ambient_temperature=0.0, ambient_heat_transfer=0.0, wall_heat_transfer=wall_heat_transfer)
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.024, 0.024, 0.024)))
    b.add_box("water", (0.0, 0.0, 0.0), (0.024, 0.024, 0.012), temperature=40.0)
    s = b.build(device)
    e0 = s.energy_ledger()["total_enthalpy"]
    for _ in range(10):
        s.step(3 * s.dt)
    return s, e0


def test_zero_wall_heat_transfer_makes_the_tank_adiabatic(device):
    """wall_heat_transfer = 0 is the adiabatic-walls switch: water against the wall particles keeps its enthalpy
    (to float32 rounding of the sum) and books no wall heat; at 50 W/(m^2 K) the same water loses heat through them
    to the 0 C ambient (sim.heat.wall_cooling)."""
    s, e0 = _warm_water_in_a_cold_tank(device, 0.0)
    assert (s.bodies() == -1).sum() > 0, "the tank walls must be boundary particles"
    led = s.energy_ledger()
    assert led["heat_wall"] == 0.0
    assert led["total_enthalpy"] == pytest.approx(e0, rel=1e-6)
    assert s.temperatures()[s.media() == Material.WATER].min() == pytest.approx(40.0, abs=1e-3)
    cooled, e0 = _warm_water_in_a_cold_tank(device, 50.0)
    lost = e0 - cooled.energy_ledger()["total_enthalpy"]
    assert cooled.energy_ledger()["heat_wall"] < 0 and lost > 1e-4 * e0  # 100x the adiabatic run's tolerance


def test_fixed_temperature_solid_heats_ice_and_ledger_counts_it(device):
    """A heating plate held at 30 C melts the ice on it; the held-solid heat closes the energy balance."""
    cfg = sim.SimConfig.preset("surface_flux", thermal_factor=500.0, ambient_heat_transfer=0.0,
                               wall_heat_transfer=0.0, melt_water="particles")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)))
    b.add_box("solid", (0, 0, 0), (0.03, 0.03, 0.01), temperature=30.0, fixed_temperature=True)
    b.add_box("ice", (0, 0, 0.01), (0.03, 0.03, 0.03), temperature=-5.0)
    s = b.build(device)
    s.step(5.0)
    led = s.energy_ledger()
    plate = s.bodies() == 0
    assert np.allclose(s.temperatures()[plate], 30.0, atol=1e-3)
    assert led["heat_fixed"] > 0 and led["melted_mass"] > 0
    assert abs(led["balance_error"]) < 1e-3 * led["heat_fixed"]
    z = s.positions()[:, 2]
    lf = s.liquid_fraction()
    ice = s.bodies() == 1
    assert lf[ice & (z < 0.015)].mean() > lf[ice & (z > 0.025)].mean()  # melts from the plate up


def test_reset_restores_the_built_state(device):
    """reset() returns state, ledger and emitters to the build values: a re-run reproduces the first exactly."""
    s = _carving_scene(device, "surface_flux", thermal_factor=200.0)
    x0, t0 = s.positions(), s.temperatures()
    s.step(1.0)
    d1, led1 = s.depth_map(), s.energy_ledger()
    s.set_emitter(0, position=(0.01, 0.01, 0.04), power=0.0)
    s.reset()
    np.testing.assert_array_equal(s.positions(), x0)
    np.testing.assert_array_equal(s.temperatures(), t0)
    assert s.time == 0.0 and s.energy_ledger()["heat_emitter"] == 0.0
    s.step(1.0)
    np.testing.assert_array_equal(s.depth_map(), d1)
    # exact on the CPU; a GPU's atomic sums round in another order (H200: 16th digit)
    assert s.energy_ledger()["heat_emitter"] == pytest.approx(led1["heat_emitter"], rel=0 if device == "cpu" else 1e-12)


def test_snapshot_restore_continues_the_run_exactly(device, tmp_path):
    """A snapshot saved with np.savez and restored into a freshly built simulation of the same scene continues
    the run as if it had never stopped: state, ledger and depth map equal to the uninterrupted run's (SPH air
    and melt water with convection, an emitter moved mid-run). Scenes of another size are refused."""
    s = _carving_scene(device, "paper", thermal_factor=200.0, spacing=0.0025)
    s.step(5 * s.dt)
    s.set_emitter(0, position=(0.02, 0.025, 0.035), power=0.7)
    s.step(3 * s.dt)
    np.savez(tmp_path / "ckpt.npz", **s.snapshot())
    s.step(6 * s.dt)
    s.set_emitter(0, power=1.0)
    s.step(6 * s.dt)
    s2 = _carving_scene(device, "paper", thermal_factor=200.0, spacing=0.0025)
    s2.restore(np.load(tmp_path / "ckpt.npz"))
    assert s2.time == pytest.approx(8 * s.dt) and s2.emitter_state()["power"][0] == pytest.approx(0.7)
    s2.step(6 * s2.dt)
    s2.set_emitter(0, power=1.0)
    s2.step(6 * s2.dt)
    tol = 0 if device == "cpu" else 1e-4  # the GPU's float sums are not ordered: rounding only
    np.testing.assert_allclose(s2.positions(), s.positions(), rtol=0, atol=tol * 0.05)
    np.testing.assert_allclose(s2.temperatures(), s.temperatures(), rtol=tol, atol=tol)
    np.testing.assert_allclose(s2.depth_map(), s.depth_map(), rtol=tol, atol=tol * 1e-3)
    led = s.energy_ledger()
    scale = abs(led["total_enthalpy"])  # balance_error is a difference of such totals: its rounding scales with them
    for k, v in led.items():
        assert s2.energy_ledger()[k] == pytest.approx(v, rel=tol + 1e-12, abs=1e-12 + tol * 1e-5 * scale), k
    small = _carving_scene(device, "paper", thermal_factor=200.0)
    with pytest.raises(ValueError, match="does not fit this simulation"):
        small.restore(s.snapshot())



def test_snapshot_restore_carries_free_rigid_ice(device):
    """With a free ice block falling and spinning through air (Sec 5.3), a restored simulation continues like the
    original: particle positions and each body's pose and velocity. A snapshot without bodies is refused."""

    def build():
        b = sim.SceneBuilder(sim.SimConfig.preset("sph_air"), ((0, 0, 0), (0.04, 0.04, 0.05)))
        b.add_box("ice", (0.01, 0.01, 0.02), (0.03, 0.03, 0.03), temperature=-1.0, anchored=False,
                  angular_velocity=(0.0, 0.0, 3.0))
        b.add_air()
        return b.build(device)

    s = build()
    s.step(40 * s.dt)
    snap = s.snapshot()
    s.step(60 * s.dt)
    s2 = build()
    s2.restore(snap)
    s2.step(60 * s2.dt)
    tol = 0 if device == "cpu" else 1e-4
    np.testing.assert_allclose(s2.positions(), s.positions(), rtol=0, atol=tol * 0.05)
    b1, b2 = s.rigid_body_states(), s2.rigid_body_states()
    assert np.abs(b1["velocity"]).max() > 0.05  # it has been falling
    for k in b1:
        np.testing.assert_allclose(b2[k], b1[k], rtol=tol, atol=tol * 1e-2, err_msg=k)
    with pytest.raises(ValueError, match="free rigid ice"):
        s2.restore({k: v for k, v in snap.items() if not k.startswith("rigid.")})


@pytest.mark.parametrize("offset", [0.0, 0.0015, 0.0007, 0.0029])
@pytest.mark.parametrize("size, layers", [(0.015, 5), (0.016, 5), (0.0165, 6), (0.0135, 5), (0.003, 1)])
def test_a_box_holds_round_size_over_spacing_layers_wherever_it_stands(offset, size, layers):
    """A box of size L holds round(L / dx) layers (half up) on every axis, also when its faces fall on lattice
    sites (a 15 mm box at 3 mm spacing holds 5, not 6), and the sites inside it when it is aligned with cells."""
    b = sim.SceneBuilder(sim.SimConfig.preset("surface_flux", spacing=0.003), ((0, 0, 0), (0.03, 0.03, 0.03)))
    lo = (0.003 + offset, 0.006 + offset, offset)
    b.add_box("ice", lo, tuple(c + size for c in lo), temperature=-1.0)
    x = b.particles()["x"]
    for k in range(3):
        assert len(np.unique(np.round(x[:, k] / 0.003 - 0.5).astype(int))) == layers
        centre = lo[k] + 0.5 * size
        assert abs(x[:, k].mean() - centre) <= 0.0015 + 1e-9  # centred on the box within half a spacing
    aligned = sim.SceneBuilder(sim.SimConfig.preset("surface_flux", spacing=0.003), ((0, 0, 0), (0.03, 0.03, 0.03)))
    aligned.add_box("ice", (0.003, 0.006, 0.0), (0.018, 0.021, 0.015), temperature=-1.0)
    xa = aligned.particles()["x"]
    assert xa.min(0) == pytest.approx((0.0045, 0.0075, 0.0015)) and xa.max(0) == pytest.approx((0.0165, 0.0195, 0.0135))


def test_a_box_thinner_than_half_a_spacing_is_refused():
    """A box that would hold no layer on some axis is refused, naming the axis and the spacing."""
    b = sim.SceneBuilder(sim.SimConfig.preset("surface_flux", spacing=0.003), ((0, 0, 0), (0.03, 0.03, 0.03)))
    with pytest.raises(ValueError, match="thick on axis z, less than half the spacing"):
        b.add_box("solid", (0, 0, 0), (0.03, 0.03, 0.001), temperature=20.0)

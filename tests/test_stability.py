"""Time-step limits, up-front refusals, and the device-side instability guard."""

import dataclasses

import numpy as np
import pytest

import sim
from sim.config import CFL_MAX


def _water_air_scene(device, **cfg_overrides):
    cfg = sim.SimConfig.preset("paper", spacing=0.005, **cfg_overrides)
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.04, 0.04, 0.05)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.015), temperature=-2.0)
    b.add_box("water", (0.0, 0.0, 0.0), (0.04, 0.04, 0.01), temperature=5.0)
    b.add_air()
    b.add_emitter((0.02, 0.02, 0.04), power=1.0)
    return b.build(device)


def test_run_at_the_stability_limit_stays_finite(device):
    """With cfl at its largest accepted value, water + air + ice + a full-power emitter stay finite and in the tank."""
    s = _water_air_scene(device, cfl=CFL_MAX, thermal_factor=50.0)
    s.step(300 * s.dt)
    x, v, t = s.positions(), s.velocities(), s.temperatures()
    assert np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(t).all()
    fluid = np.isin(s.media(), [sim.Material.WATER, sim.Material.AIR])
    assert (x[fluid] >= 0).all() and (x[fluid] <= np.array([0.04, 0.04, 0.05])).all()
    assert abs(s.energy_ledger()["balance_error"]) < 1e-3 * max(1.0, abs(s.energy_ledger()["heat_emitter"]))


def test_heat_only_at_the_limit_stays_bounded(device):
    """Explicit diffusion at cfl = CFL_MAX with a large thermal factor keeps temperatures within their initial range."""
    cfg = sim.SimConfig.preset("surface_flux", cfl=CFL_MAX, thermal_factor=1000.0, ambient_heat_transfer=0.0,
                               wall_heat_transfer=0.0)
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.04, 0.04, 0.04)))
    b.add_box("solid", (0, 0, 0), (0.04, 0.04, 0.02), temperature=-30.0)
    b.add_box("ice", (0, 0, 0.02), (0.04, 0.04, 0.04), temperature=-1.0)
    s = b.build(device)
    s.step(200 * s.dt)
    t = s.temperatures()
    assert t.min() >= -30.0 - 1e-3 and t.max() <= -1.0 + 1e-3  # maximum principle: no over- or undershoot


def test_wall_cooling_bounds_the_step_and_keeps_air_within_its_range(device):
    """Newton cooling at the tank walls is explicit: dt <= cfl * 2 h rho c / (faces U F). At 5 cm spacing and F = 1e3
    the SPH air of a small tank is cooled hardest; without the limit it reached 1e26 K within 100 substeps."""
    cfg = sim.SimConfig.preset("sph_air", spacing=0.05, cfl=CFL_MAX, thermal_factor=1000.0)
    L = 6 * cfg.spacing
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (L, L, L)))
    b.add_box("ice", (2 * cfg.spacing, 2 * cfg.spacing, 0), (4 * cfg.spacing, 4 * cfg.spacing, 2 * cfg.spacing),
              temperature=-5.0)
    b.add_air()
    b.add_emitter((L / 2, L / 2, 3 * cfg.spacing), power=1.0)
    s = b.build(device)
    air = sim.DEFAULT_MATERIALS[sim.Material.AIR]
    rate = 3 * cfg.wall_heat_transfer * cfg.thermal_factor / (cfg.support_radius * air.volumetric_heat_capacity)
    assert s.limits.wall == pytest.approx(2.0 / rate, rel=1e-9)
    assert s.dt <= CFL_MAX * s.limits.wall * (1 + 1e-9)
    s.step(100 * s.dt)
    t = s.temperatures()
    t_out = cfg.ambient_temperature + cfg.emitter.max_temperature_rise
    assert np.isfinite(t).all() and t.min() >= -5.0 - 1e-3 and t.max() <= t_out + 1e-3


def test_wall_cooling_limit_counts_the_faces_a_particle_can_touch(device):
    """One face per walled axis; two where the tank is narrower than 2 h; none along periodic axes."""
    def wall_limit(periodic, side):
        cfg = sim.SimConfig.preset("sph_air", spacing=0.05, thermal_factor=1000.0, periodic=periodic)
        b = sim.SceneBuilder(cfg, ((0, 0, 0), (side, side, 0.3)))
        b.add_air()
        return b.build(device).limits.wall
    closed = wall_limit((False, False, False), 0.3)  # h = 0.1 m: 3 faces
    assert wall_limit((True, True, False), 0.3) == pytest.approx(3 * closed)  # z walls only: 1 face
    assert wall_limit((False, False, False), 0.15) == pytest.approx(3 / 5 * closed)  # x, y under 2 h: 2 + 2 + 1


def test_surface_flux_transfer_bounds_the_step_and_keeps_the_maximum_principle(device):
    """The surface-flux model's ambient transfer is explicit too: dt <= cfl * 2 dx rho c / (6 (h_0 + h_amb) F), h_0 the
    jet's axis value (sim/jet.py).
    Ice at -5 C in a -20 C room at h_amb = 1e5, F = 1e4, 5 cm spacing must cool toward -20 C and no further;
    without the limit the relaxation overshot every substep, took up 1.4 MJ from the cold room and melted."""
    cfg = sim.SimConfig.preset("surface_flux", spacing=0.05, cfl=CFL_MAX, thermal_factor=1.0e4,
                               ambient_heat_transfer=1.0e5, ambient_temperature=-20.0, wall_heat_transfer=0.0)
    dx = cfg.spacing
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (6 * dx, 6 * dx, 6 * dx)))
    b.add_box("ice", (2 * dx, 2 * dx, 0), (4 * dx, 4 * dx, 2 * dx), temperature=-5.0)
    s = b.build(device)
    ice = sim.DEFAULT_MATERIALS[sim.Material.ICE]
    h0 = sim.jet.surface_jet_constants(cfg.emitter, cfg.ambient_temperature).h0
    rate = 6 * (h0 + cfg.ambient_heat_transfer) * cfg.thermal_factor / (
        dx * ice.volumetric_heat_capacity)
    assert s.limits.surface == pytest.approx(2.0 / rate, rel=1e-9)
    s.step(200 * s.dt)
    t = s.temperatures()
    assert t.min() >= -20.0 - 1e-3 and t.max() <= -5.0 + 1e-3
    assert t.min() < -6.0  # it did cool
    assert s.energy_ledger()["heat_ambient"] < 0.0 and s.energy_ledger()["melted_mass"] == 0.0


def test_too_large_dt_is_caught_by_the_guard(device):
    """Forcing a substep 30x past the limit blows up, and the guard raises instead of returning NaN."""
    s = _water_air_scene(device)
    s.limits = dataclasses.replace(s.limits, dt=30 * s.limits.dt)
    with pytest.raises(sim.UnstableSimulationError):
        for _ in range(50):
            s.step(20 * s.limits.dt)


def test_nan_planted_in_state_is_caught_at_next_step(device):
    """A NaN written into one particle's enthalpy raises UnstableSimulationError at the next step call."""
    s = _water_air_scene(device)
    s.step(s.dt)
    e = s.state.particle_enthalpy.numpy()
    e[3] = np.nan
    s.state.particle_enthalpy.assign(e)
    with pytest.raises(sim.UnstableSimulationError, match="non-finite"):
        s.step(s.dt)


def test_nan_in_position_is_caught(device):
    """A NaN position (heat-only scene, nothing moves) is caught too."""
    cfg = sim.SimConfig.preset("surface_flux")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)))
    b.add_box("ice", (0, 0, 0), (0.03, 0.03, 0.02), temperature=-1.0)
    s = b.build(device)
    x = s.positions()
    x[5, 0] = np.nan
    s.state.particle_x.assign(x)
    with pytest.raises(sim.UnstableSimulationError):
        s.step(s.dt)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (dict(cfl=0.9), "cfl"),
        (dict(cfl=0.0), "cfl"),
        (dict(spacing=1e-5), "spacing"),
        (dict(thermal_factor=0.5), "thermal_factor"),
        (dict(heat_support_factor=2.5, support_factor=2.0), "heat_support_factor"),
        (dict(air_model="voxels"), "air_model"),
        (dict(melt_water="evaporate"), "melt_water"),
        (dict(heat_form="spectral"), "heat_form"),
        (dict(gravity=(0.0, float("nan"), -9.8)), "gravity"),
    ],
)
def test_invalid_config_is_refused_with_its_name(overrides, match):
    """Out-of-range or unknown settings raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match=match):
        sim.SimConfig(**overrides)


def test_unknown_preset_and_field_list_valid_ones():
    """Unknown preset names and override keys raise, listing what is valid."""
    with pytest.raises(ValueError, match="surface_flux"):
        sim.SimConfig.preset("fastest")
    with pytest.raises(ValueError, match="spacing"):
        sim.SimConfig.preset("paper", spasing=0.01)


def test_emitter_too_fast_for_air_stiffness_is_refused(device):
    """An outlet speed near air's numerical speed of sound is refused, naming the stiffness to raise."""
    cfg = sim.SimConfig.preset("sph_air", emitter=sim.EmitterConfig(outlet_speed=8.0))
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)))
    b.add_air()
    b.add_emitter((0.015, 0.015, 0.025))
    with pytest.raises(ValueError, match="stiffness"):
        b.build(device)


def test_outlet_reaching_eq8_tmax_is_refused(device):
    """An emitter whose outlet temperature reaches T_max of Eq 8 is refused when built."""
    cfg = sim.SimConfig.preset("sph_air_convection", buoyancy_t_max=90.0,
                               emitter=sim.EmitterConfig(max_temperature_rise=80.0))
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)))
    b.add_air()
    b.add_emitter((0.015, 0.015, 0.025))
    with pytest.raises(ValueError, match="buoyancy_t_max"):
        b.build(device)


def test_bad_scene_inputs_are_refused():
    """Boxes outside the tank, wrong-phase temperatures and air under the surface-flux model raise clearly."""
    cfg = sim.SimConfig.preset("surface_flux")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)))
    with pytest.raises(ValueError, match="leaves the tank"):
        b.add_box("ice", (0, 0, 0), (0.05, 0.03, 0.03), temperature=-1)
    with pytest.raises(ValueError, match="ice temperature"):
        b.add_box("ice", (0, 0, 0), (0.03, 0.03, 0.03), temperature=5)
    with pytest.raises(ValueError, match="air_model"):
        b.add_air()
    with pytest.raises(ValueError, match="unknown medium"):
        b.add_box("lava", (0, 0, 0), (0.03, 0.03, 0.03), temperature=5)
    with pytest.raises(ValueError, match="power"):
        b.add_emitter((0.01, 0.01, 0.02), power=1.5)
    with pytest.raises(ValueError, match="no particles"):
        b.build("cpu")

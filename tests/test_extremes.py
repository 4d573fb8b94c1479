"""Stability at the edges of what configs and actions allow (small CI versions; see issue 5 for the long runs)."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import icecarve_env  # noqa: F401
import sim
from sim.config import CFL_MAX, SPACING_RANGE
from sim.scenes import warm_bath_block


def _assert_sane(env_or_sim):
    s = env_or_sim.unwrapped.sim if hasattr(env_or_sim, "unwrapped") else env_or_sim
    x, t = s.positions(), s.temperatures()
    assert np.isfinite(x).all() and np.isfinite(t).all()
    lo, hi = np.array(s.model.tank_lo), np.array(s.model.tank_hi)
    moving = np.isin(s.media(), [sim.Material.WATER, sim.Material.AIR])
    assert ((x[moving] >= lo) & (x[moving] <= hi)).all()
    led = s.energy_ledger()
    scale = max(abs(led["heat_emitter"]) + abs(led["heat_wall"]) + abs(led["heat_ambient"]), 1e-6)
    # float32 enthalpies: the ledger closes no better than a few ulps of the stored heat (5 cm particles hold
    # ~10 J each, so 50 substeps of rounding leave ~5e-6 J)
    stored = float(np.abs(s.state.particle_enthalpy.numpy().astype(np.float64)).sum())
    assert abs(led["balance_error"]) <= 1e-3 * scale + 1e-6 + 1e-6 * stored


def test_full_power_whole_episode_with_emitters_touching_the_ice(device):
    """Full power on two emitters 2 mm above the ice for a whole 120-step episode stays finite and balanced."""
    env = gym.make("IceCarve-v2", target="O", n_emitters=2, emitter_height=0.002, horizon=120,
                   device=device)
    env.reset(seed=0)
    done, steps = False, 0
    while not done:
        obs, r, term, trunc, info = env.step(np.array([0.3, 0.1, 1.0, -0.2, 0.4, 1.0], dtype=np.float32))
        assert np.isfinite(r) and not info["unstable"]
        assert all(np.isfinite(v).all() for v in obs.values())
        done, steps = term or trunc, steps + 1
    assert steps == 120
    _assert_sane(env)


def test_all_ice_melted_terminates_cleanly(device):
    """A thin block in a warm room under a wide full-power jet melts away: the episode terminates, nothing NaN."""
    env = gym.make("IceCarve-v2", target="square", block_size=(0.03, 0.03, 0.01), thermal_factor=5000.0,
                   emitter_height=0.004, cone_angle=60.0, nozzle_radius=0.03, horizon=400,
                   ambient_temperature=20.0, max_temperature_rise=380.0,
                   target_min_stroke=0.005, device=device)
    env.reset(seed=0)
    for _ in range(400):
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
        assert np.isfinite(r)
        if term or trunc:
            break
    assert term and not info["unstable"], info
    assert info["melted_mass"] > 0.9 * 917.0 * 0.03 * 0.03 * 0.01  # slivers < 5% of a particle break off unmelted
    _assert_sane(env)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(st.lists(st.floats(-1.0, 1.0, allow_nan=False, width=32), min_size=3, max_size=3),
                        min_size=1, max_size=25))
def test_random_actions_never_produce_nan(device, actions):
    """Any sequence of in-space actions (hypothesis) keeps observations, rewards and the ledger finite."""
    env = _ENV.setdefault(device, gym.make("IceCarve-v2", target="A", horizon=1000, device=device))
    env.reset(seed=1)
    for a in actions:
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        assert np.isfinite(r) and all(np.isfinite(v).all() for v in obs.values())
        assert env.observation_space.contains(obs) and 0.0 <= info["score"] <= 1.0
    _assert_sane(env)


_ENV: dict = {}


@pytest.mark.parametrize("spacing", SPACING_RANGE)
@pytest.mark.parametrize("cfl", [1e-3, CFL_MAX])
def test_spacing_and_cfl_extremes_heat_only(device, spacing, cfl):
    """The smallest and largest accepted spacing, at the smallest and largest cfl, stay finite and bounded."""
    cfg = sim.SimConfig.preset("surface_flux", spacing=spacing, cfl=cfl, thermal_factor=1000.0)
    L = 4 * spacing
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (L, L, 3 * spacing)))
    b.add_box("ice", (0, 0, 0), (L, L, 2 * spacing), temperature=-5.0)
    b.add_emitter((L / 2, L / 2, 2.5 * spacing), power=1.0)
    s = b.build(device)
    s.step(min(50, int(1 / cfl)) * s.dt)
    t = s.temperatures()
    assert t.max() <= cfg.ambient_temperature + cfg.emitter.max_temperature_rise + 1e-3 and t.min() >= -5.0 - 1e-3
    _assert_sane(s)


@pytest.mark.parametrize("preset", ["sph_air", "paper"])
@pytest.mark.parametrize("spacing", SPACING_RANGE)
@pytest.mark.parametrize("cfl", [1e-3, CFL_MAX])
def test_spacing_and_cfl_extremes_sph(device, preset, spacing, cfl):
    """The SPH levels (air; air + water + convection) at the smallest and largest accepted spacing and cfl, with a
    full-power emitter, F = 1e3 and warm water around the ice, stay finite, in the tank and within their
    temperature range."""
    cfg = sim.SimConfig.preset(preset, spacing=spacing, cfl=cfl, thermal_factor=1000.0)
    dx, L = spacing, 6 * spacing
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (L, L, L)))
    b.add_box("ice", (2 * dx, 2 * dx, 0), (4 * dx, 4 * dx, 2 * dx), temperature=-5.0)
    if cfg.melt_water == "particles":
        b.add_box("water", (0, 0, 0), (L, L, dx), temperature=30.0)
    b.add_air()
    b.add_emitter((L / 2, L / 2, 4 * dx), power=1.0)
    s = b.build(device)
    s.step(50 * s.dt)
    t = s.temperatures()
    assert t.min() >= -5.0 - 1e-3 and t.max() <= cfg.ambient_temperature + cfg.emitter.max_temperature_rise + 1e-3
    assert np.abs(s.velocities()).max() < s.limits.max_speed
    _assert_sane(s)


@pytest.mark.parametrize("preset", ["sph_air", "sph_air_convection", "paper", "reference"])
def test_all_ice_melted_at_the_sph_levels(device, preset):
    """At every SPH level, ice under hot air (and, where melt water is kept, in a warm water bath) melts away
    completely: no ice is left, the melted (or drained) mass is the block's mass, and the scene stays finite, in
    the tank and balanced."""
    s = warm_bath_block(device, preset=preset)
    drained = s.config.melt_water == "drained"
    mass = s.model.particle_mass.numpy()
    ice = s.media() == int(sim.Material.ICE)
    ice_mass = float(mass[ice].sum())
    liquid_mass0 = float(mass[ice | (s.media() == int(sim.Material.WATER))].sum())

    def ice_left() -> bool:
        return bool(((s.media() == int(sim.Material.ICE)) & s.active()).any())

    for _ in range(30):
        s.step(100 * s.dt)
        if not ice_left():
            break
    assert not ice_left()
    led = s.energy_ledger()
    if drained:
        assert led["drained_mass"] == pytest.approx(ice_mass, rel=1e-5)
    else:
        assert led["melted_mass"] == pytest.approx(ice_mass, rel=1e-5)
        m = s.media()
        assert float(mass[m == int(sim.Material.WATER)].sum()) == pytest.approx(liquid_mass0, rel=1e-6)
    _assert_sane(s)


@pytest.mark.parametrize("preset", ["sph_air", "sph_air_convection", "paper", "reference"])
def test_five_fold_air_viscosity_and_hot_air_near_tmax(device, preset):
    """Air at 5x viscosity (the paper's Fig 9) with an emitter outlet just under Eq 8's T_max stays finite, at every
    SPH level (without convection T_max is not part of the model; the outlet is as hot)."""
    cfg = sim.SimConfig.preset(preset, buoyancy_t_max=110.0,
                               emitter=sim.EmitterConfig(max_temperature_rise=88.0))  # outlet 108 C
    mu = 5 * sim.DEFAULT_MATERIALS[sim.Material.AIR].viscosity
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.03, 0.03, 0.03)), materials={"air": {"viscosity": mu}})
    b.add_box("ice", (0.01, 0.01, 0.0), (0.02, 0.02, 0.01), temperature=-1.0)
    b.add_air()
    b.add_emitter((0.015, 0.015, 0.025), power=1.0)
    s = b.build(device)
    s.step(400 * s.dt)
    assert s.temperatures().max() < 110.0
    _assert_sane(s)


@pytest.mark.parametrize("preset", ["sph_air", "sph_air_convection", "paper", "reference"])
def test_full_power_emitter_touching_the_ice_at_the_sph_levels(device, preset):
    """A full-power emitter 2 mm above the ice (its nozzle inside the first air layer) at every SPH level: the
    jet's hot air hits the ice at once; the scene stays finite, in the tank and balanced over 600 substeps."""
    cfg = sim.SimConfig.preset(preset, thermal_factor=1.0e3)
    dx = cfg.spacing
    L = 6 * dx
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (L, L, 5 * dx)))
    b.add_box("ice", (dx, dx, 0), (L - dx, L - dx, 2 * dx), temperature=-1.0)
    b.add_air()
    b.add_emitter((L / 2, L / 2, 2 * dx + 0.002), power=1.0)
    s = b.build(device)
    s.step(600 * s.dt)
    assert s.energy_ledger()["heat_emitter"] > 0.0
    _assert_sane(s)


_VENV: dict = {}


#: CI-sized batched scenes per SPH level: a 3 cm block and 20 ms steps; the reference (2.5 mm: 34k particles in
#: four worlds) on a 2 cm block with 3 ms steps (~50 substeps, ~2.5 s a step on one CPU core)
_SPH_RANDOM = {
    "sph_air": dict(block_size=(0.03, 0.03, 0.01), step_duration=0.02, target_min_stroke=0.006),
    "sph_air_convection": dict(block_size=(0.03, 0.03, 0.01), step_duration=0.02, target_min_stroke=0.006),
    "paper": dict(block_size=(0.03, 0.03, 0.01), step_duration=0.02, target_min_stroke=0.006),
    "reference": dict(block_size=(0.02, 0.02, 0.005), step_duration=0.003, target_min_stroke=0.004),
}


@pytest.mark.parametrize("preset", list(_SPH_RANDOM))
@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(st.lists(st.lists(st.floats(-1.0, 1.0, allow_nan=False, width=32), min_size=3, max_size=3),
                                 min_size=4, max_size=4), min_size=1, max_size=3))
def test_random_actions_at_the_sph_levels_stay_finite(device, preset, actions):
    """Hypothesis action sequences at every SPH level (up to the full model: SPH air + water + convection), four
    at once as the worlds of one batched env: every world stays finite, inside the tank, balanced."""
    from icecarve_env.vector import IceCarveVectorEnv

    venv = _VENV.get((device, preset))
    if venv is None:
        venv = _VENV[device, preset] = IceCarveVectorEnv(4, preset=preset, target="O", emitter_height=0.004,
                                                         horizon=None, device=device,
                                                         **_SPH_RANDOM[preset])
    _drive_batched(venv, actions, seed=2)


def _drive_batched(venv, actions, seed: int):
    """Step a batched env through hypothesis actions; every world finite, in the tank, ledger closed to 0.1 %."""
    venv.reset(seed=seed)
    for a in actions:
        obs, r, term, trunc, info = venv.step(np.asarray(a, dtype=np.float32))
        assert np.isfinite(r).all() and not info["unstable"].any() and not trunc.any()
        assert all(np.isfinite(v).all() for v in obs.values()) and venv.observation_space.contains(obs)
    s = venv.sim
    x = s.positions()
    assert np.isfinite(x).all() and np.isfinite(s.temperatures()).all() and np.isfinite(s.velocities()).all()
    inside = (x >= np.array(s.model.tank_lo)) & (x <= np.array(s.model.tank_hi))
    assert inside[s.media() != int(sim.Material.SOLID)].all()  # fluids and ice, anchored or free
    led = s.ledger_arrays()
    scale = np.abs(led["heat_emitter"]) + np.abs(led["heat_wall"]) + 1e-6
    assert (np.abs(led["balance_error"]) <= 1e-3 * scale + 1e-6).all(), led["balance_error"]
    return s


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(st.lists(st.lists(st.floats(-1.0, 1.0, allow_nan=False, width=32), min_size=3, max_size=3),
                                 min_size=4, max_size=4), min_size=1, max_size=3))
def test_random_actions_with_free_rigid_ice_stay_finite(device, actions):
    """The same with the block free (Sec 5.3, ``free_ice=True``) at the full model, emitters 4 mm above it: every
    world stays finite, ice and fluids inside the tank, the ledger balanced, the block on (not through) the floor."""
    from icecarve_env.vector import IceCarveVectorEnv

    key = (device, "free")
    venv = _VENV.get(key)
    if venv is None:
        venv = _VENV[key] = IceCarveVectorEnv(4, preset="paper", target="O", block_size=(0.03, 0.03, 0.01),
                                              target_min_stroke=0.006, step_duration=0.02, emitter_height=0.004,
                                              horizon=None, device=device, free_ice=True)
    s = _drive_batched(venv, actions, seed=3)
    for w in range(4):
        st_w = s.rigid_body_states(w)
        assert len(st_w["slot"]) >= 1 and np.abs(st_w["velocity"]).max() < 0.5
    ice = s.positions()[s.media() == int(sim.Material.ICE)]
    assert ice[:, 2].min() > 0.0  # resting on the floor, not through it

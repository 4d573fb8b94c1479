"""The column level's heat model (sim/column.py): implicit conduction against exact solutions, the ledger, melting.

The level itself (preset, env, batching, gradients) is issue 28's; these check the update it is built on.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import erfc

import sim
from sim.column import ColumnModel

ICE = sim.DEFAULT_MATERIALS[sim.Material.ICE]
ALPHA = ICE.conductivity / (ICE.thermal_density * ICE.heat_capacity)


def _model(device, size, t0, dx=0.001, h_amb=200.0, u_wall=0.0, t_amb=-5.0, G=1.0, n_emitters=0, **emitter):
    cfg = sim.SimConfig.preset("surface_flux", spacing=dx, thermal_factor=1.0, ice_thermal_factor=G,
                               ambient_temperature=t_amb, ambient_heat_transfer=h_amb, wall_heat_transfer=u_wall,
                               emitter=sim.EmitterConfig(**emitter))
    return ColumnModel(cfg, size, (0.0, 0.0, 0.0), t0, sim.DEFAULT_MATERIALS, n_emitters=n_emitters, device=device)


def _robin_exact(depth: np.ndarray, t: float, h: float, t_i: float, t_inf: float) -> np.ndarray:
    """Semi-infinite solid at t_i whose face meets a fluid at t_inf with coefficient h [Carslaw & Jaeger 1959,
    2.7 (1)]: theta = erfc(eta) - exp(h x / k + h^2 alpha t / k^2) erfc(eta + h sqrt(alpha t) / k)."""
    k = ICE.conductivity
    eta = depth / (2.0 * math.sqrt(ALPHA * t))
    theta = erfc(eta) - np.exp(h * depth / k + h * h * ALPHA * t / k**2) * erfc(eta + h * math.sqrt(ALPHA * t) / k)
    return t_i + (t_inf - t_i) * theta


@pytest.fixture(scope="module")
def robin_runs(device):
    """Blocks of 2 mm and 1 mm cells (32 x 32 mm, 16 layers: 32 and 16 mm deep, 4.7 and 2.4 diffusion lengths
    2 sqrt(alpha t)) at -20 C under a -5 C room (h = 200 W/(m^2 K)) for 10 s: the centre column against the
    semi-infinite solid, and the ledger, at two time steps for 1 mm."""
    out = {}
    for dx, n, nz, dt in ((0.002, 16, 16, 0.1), (0.001, 32, 16, 0.1), (0.001, 32, 16, 0.5)):
        m = _model(device, (n, n, nz), -20.0, dx=dx)
        e0 = m.enthalpy()[0]
        for _ in range(int(round(10.0 / dt))):
            m.step(dt)
        depth = (nz - 0.5 - np.arange(nz)) * dx
        err = np.abs(m.temp.numpy()[0, n // 2, n // 2, :] - _robin_exact(depth, 10.0, 200.0, -20.0, -5.0)).max()
        out[(dx, dt)] = dict(err=err, de=m.enthalpy()[0] - e0, log=m.heat_log[0].copy())
    return out


def test_implicit_conduction_matches_the_semi_infinite_solid_with_a_convective_face(robin_runs):
    """Centre column against Carslaw & Jaeger's solution (15 K rise at the face): first order in the spacing (the
    face's flux is taken at its cell's temperature, as at the particle levels), at most 0.15 K at 1 mm; and the
    implicit update takes any step: 0.5 s, seven times the explicit 3D limit at 1 mm, is within 0.1 K of 0.1 s.
    Measured 0.218 / 0.124 K at 2 / 1 mm at dt 0.1 s (0.104 K at 0.5 s; 0.071 K at 0.5 mm)."""
    e2, e1, e1_long = (robin_runs[k]["err"] for k in ((0.002, 0.1), (0.001, 0.1), (0.001, 0.5)))
    print(f"\nmax |T - exact| at 10 s: {e2:.4f} K at 2 mm, {e1:.4f} K at 1 mm (dt 0.1 s), {e1_long:.4f} K (dt 0.5 s)")
    assert e1 < 0.15
    assert e2 / e1 > 1.5
    assert abs(e1_long - e1) < 0.1


def test_ledger_books_every_joule_that_crosses_the_faces(robin_runs):
    """The ice's enthalpy change equals the heat booked through its exposed faces within 1e-3 (float32 state)."""
    r = robin_runs[(0.001, 0.1)]
    print(f"\nenthalpy change {r['de']:.4f} J, booked {r['log'].sum():.4f} J ({r['log']})")
    assert r["log"][0] == 0.0  # no emitter
    assert r["log"][3] == 0.0  # nothing melted
    assert r["de"] == pytest.approx(r["log"].sum(), rel=1e-3)


def test_a_still_jet_melts_a_pit_and_the_ledger_closes(device):
    """The env's emitter at full power 12 mm above a 3 x 3 x 1 cm block at 5 mm cells, G = 50, for 4 s in 0.25 s
    updates (one per env step): a pit under the nozzle, deepest at the axis; the jet's heat is what the
    correlations give the face (the surface-flux level's 1.68 W at 5 mm, benchmarks/results/jet_heat.md, within
    10 %); the ice's enthalpy (latent heat of what melted included) changes by what the ledger booked (the faces'
    heat less what drained beyond an emptied cell's ice); no temperature above 0 C. Measured 1.73 W, 6.8 mm deep
    at the axis."""
    cfg_env = __import__("icecarve_env.config", fromlist=["EnvConfig"]).EnvConfig(
        block_size=(0.03, 0.03, 0.01), target_min_stroke=0.006)
    cfg = cfg_env.sim_config()
    m = ColumnModel(cfg, (6, 6, 2), (0.0, 0.0, 0.0), cfg_env.ice_temperature, sim.DEFAULT_MATERIALS, n_emitters=1,
                    device=device)
    m.emitter_position.assign(np.array([[0.015, 0.015, 0.01 + cfg_env.emitter_height]], dtype=np.float32))
    m.emitter_power.fill_(1.0)
    e0 = m.enthalpy()[0]
    for _ in range(16):
        m.step(0.25)
    log = m.heat_log[0]
    depth = 0.01 - m.top_heights()[0]
    jet_w = log[0] / m.time
    print(f"\njet {jet_w:.3f} W; depth map [mm]:\n{np.round(depth * 1e3, 2)}")
    assert depth[2:4, 2:4].min() > 0.0
    assert depth[2:4, 2:4].mean() > depth[0, 0]
    assert jet_w == pytest.approx(1.68, rel=0.1)
    assert m.enthalpy()[0] - e0 == pytest.approx(log[:3].sum() - log[3], rel=1e-3)
    assert m.temp.numpy().max() <= 0.0


def test_bad_input_names_the_parameter(device):
    cfg = sim.SimConfig.preset("surface_flux")
    with pytest.raises(ValueError, match="size"):
        ColumnModel(cfg, (0, 4, 4), (0, 0, 0), -2.0, sim.DEFAULT_MATERIALS, n_emitters=1, device=device)
    with pytest.raises(ValueError, match="temperature"):
        ColumnModel(cfg, (4, 4, 4), (0, 0, 0), 1.0, sim.DEFAULT_MATERIALS, n_emitters=1, device=device)
    with pytest.raises(ValueError, match="nz"):
        ColumnModel(cfg, (4, 4, 40), (0, 0, 0), -2.0, sim.DEFAULT_MATERIALS, n_emitters=1, device=device)
    with pytest.raises(ValueError, match="columns along x and y"):
        ColumnModel(cfg, (200, 4, 4), (0, 0, 0), -2.0, sim.DEFAULT_MATERIALS, n_emitters=1, device=device)
    m = ColumnModel(cfg, (4, 4, 4), (0, 0, 0), -2.0, sim.DEFAULT_MATERIALS, n_emitters=1, device=device)
    with pytest.raises(ValueError, match="dt"):
        m.step(0.0)


REFERENCE = __import__("pathlib").Path(__file__).resolve().parent / "data" / "column_reference.npz"


@pytest.mark.parametrize("letter", ["A", "O", "X"])
def test_replayed_tracer_carves_what_the_surface_flux_level_carved(device, letter):
    """The tracer's 400 steps at the surface-flux level (emitter positions and powers after each step, recorded by
    ``python -m benchmarks.column_reference``), replayed open loop in the column model of the same block: on the
    cells of target and carved, the mean |depth difference| <= 5 % of the target depth and no cell beyond 25 %;
    melted mass and the jet's heat within 5 %. Measured (A / O / X): mean 1.1 / 1.1 / 1.1 %, max 3.8 / 9.7 / 4.1 %,
    melted mass +0.1 %, jet heat -0.1 %."""
    from benchmarks.column_reference import config_hash
    from icecarve_env.config import EnvConfig

    cfg = EnvConfig()  # the default task (the target is the env's, not the config's)
    z = np.load(REFERENCE)
    assert str(z[f"{letter}.config_hash"]) == config_hash(cfg), \
        "the task changed: regenerate with python -m benchmarks.column_reference"
    scfg = cfg.sim_config()
    nx, ny = cfg.resolution
    nz = round(cfg.block_size[2] / scfg.spacing)
    m = ColumnModel(scfg, (nx, ny, nz), (0.0, 0.0, 0.0), cfg.ice_temperature, sim.DEFAULT_MATERIALS, n_emitters=1,
                    device=device)
    for pos, power in zip(z[f"{letter}.position"], z[f"{letter}.power"], strict=True):
        m.emitter_position.assign(pos.astype(np.float32))
        m.emitter_power.assign(power.astype(np.float32))
        m.step(cfg.step_duration)
    ref = z[f"{letter}.depth"]
    got = cfg.block_size[2] - m.top_heights()[0]
    sel = z[f"{letter}.target"] | (ref > 1e-4) | (got > 1e-4)
    diff = np.abs(got - ref)[sel] / cfg.target_depth
    melted = float((nz - m.height.numpy().astype(np.float64)).sum()) * ICE.rest_density * scfg.spacing**3
    jet_heat = float(m.heat_log[0, 0])
    print(f"\n{letter}: mean |dd| {diff.mean():.4f}, max {diff.max():.4f} of the target depth; melted "
          f"{melted / float(z[f'{letter}.melted_mass']) - 1:+.4f}, jet heat "
          f"{jet_heat / float(z[f'{letter}.heat_emitter']) - 1:+.4f}")
    assert diff.mean() <= 0.05
    assert diff.max() <= 0.25
    assert melted == pytest.approx(float(z[f"{letter}.melted_mass"]), rel=0.05)
    assert jet_heat == pytest.approx(float(z[f"{letter}.heat_emitter"]), rel=0.05)


# ------------------------------------------------------------------------------------------------------
# The column level behind the env (sim.column.ColumnSimulation, preset "column")
# ------------------------------------------------------------------------------------------------------


def test_column_preset_refuses_every_scene_but_one_anchored_ice_block():
    """Water, a second block or a held solid are refused when built, naming the level; free ice and air already
    when added (the preset is heat-only with the surface-flux model)."""
    cfg = sim.SimConfig.preset("column")
    tank = ((0.0, 0.0, 0.0), (0.04, 0.04, 0.04))
    for extra in ("water", "two", "held"):
        b = sim.SceneBuilder(cfg, tank)
        b.add_box("ice", (0, 0, 0), (0.02, 0.02, 0.01), temperature=-2.0)
        if extra == "water":
            b.add_box("water", (0.02, 0.02, 0.0), (0.04, 0.04, 0.01), temperature=5.0)
        elif extra == "two":
            b.add_box("ice", (0.02, 0.02, 0.0), (0.04, 0.04, 0.01), temperature=-2.0)
        else:
            b.add_box("solid", (0.0, 0.0, 0.01), (0.04, 0.04, 0.02), temperature=20.0, fixed_temperature=True)
        with pytest.raises(ValueError, match="column level"):
            b.build("cpu")
    b = sim.SceneBuilder(cfg, tank)
    with pytest.raises(ValueError, match="anchored"):
        b.add_box("ice", (0, 0, 0), (0.02, 0.02, 0.01), temperature=-2.0, anchored=False)
    with pytest.raises(ValueError, match="air_model"):
        b.add_air()
    with pytest.raises(ValueError, match="solver='column'"):
        sim.SimConfig.preset("column", fluid_dynamics=True)


def test_env_at_the_column_level_carves_the_letter_the_tracer_carves_at_surface_flux(device):
    """The tracer's default 400-step episode on A at the column level: score 0.871 and IoU 1 measured (0.874 and 1
    at surface_flux, benchmarks/results/baselines.csv); the ledger closed; gymnasium's checker passes; render
    draws the cells."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import icecarve_env  # noqa: F401
    from agents.baselines import make_policy

    env = gym.make("IceCarve-v2", preset="column", device=device, target="A", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    policy = make_policy("trace", env)
    for _ in range(400):
        obs, _, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            break
    led = env.unwrapped.sim.energy_ledger()
    print(f"\ncolumn level, trace A: score {info['score']:.3f}, IoU {info['iou']:.3f}, ledger error "
          f"{led['balance_error']:.2e} J of {led['heat_emitter']:.1f} J")
    assert info["score"] > 0.85 and info["iou"] > 0.95
    assert abs(led["balance_error"]) < 1e-4 * led["heat_emitter"]
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.std() > 0
    env.close()
    check_env(gym.make("IceCarve-v2", preset="column", device=device).unwrapped, skip_render_check=True)


def test_column_snapshot_restores_the_episode_bit_for_bit(device):
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    env = gym.make("IceCarve-v2", preset="column", device=device, target="O").unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (20, 3)).astype(np.float32)
    actions[:, 2] = 1.0
    for a in actions[:10]:
        env.step(a)
    snap = env.snapshot()
    first = [env.step(a)[0]["depth"].copy() for a in actions[10:]]
    env.reset(seed=3)
    env.restore(snap)
    again = [env.step(a)[0]["depth"].copy() for a in actions[10:]]
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_differentiable_rollout_matches_the_env_and_central_differences(device):
    """IceCarveEnv.differentiable_rollout (10 steps on a 25 mm block, square target, heat weight 0.5): its
    forward is the env's own episode (carved map, score and heat as executed, and the env left as it was); its
    gradient is non-zero in positions and powers, and the directional derivative along 6 random unit directions
    agrees with central differences (step 1e-3, float32) within 2e-4 |gradient| (measured <= 4.7e-5) and within
    1e-3 relative where it is not small (measured 0.7 - 3 e-4)."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    env = gym.make("IceCarve-v2", preset="column", device=device, target="square", block_size=(0.025, 0.025, 0.01),
                   target_min_stroke=0.006).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.3, 0.3, (10, 3))
    a[:, 2] = rng.uniform(0.0, 0.6, 10)
    before = env.snapshot()
    r = env.differentiable_rollout(a, heat_weight=0.5)
    np.testing.assert_array_equal(env.sim.model.height.numpy(), np.full((5, 5), 2.0, dtype=np.float32)[None])
    g = r["gradient"]
    assert np.abs(g[:, :2]).max() > 0 and np.abs(g[:, 2]).max() > 0
    for x in a:
        _, _, _, _, info = env.step(x)
    print(f"\nrollout score {r['score']:.4f} heat {r['heat']:.4f} J; executed {info['score']:.4f}, "
          f"{info['heat_injected']:.4f} J")
    assert r["score"] == pytest.approx(info["score"], abs=1e-6)
    assert r["heat"] == pytest.approx(info["heat_injected"], rel=1e-5)
    assert np.abs(r["carved"] - env._carved).max() < 1e-3 * env.cfg.target_depth  # the tape skips no quiet column
    env.restore(before)
    scale = np.linalg.norm(g)
    for _ in range(6):
        d = rng.normal(size=a.shape)
        d /= np.linalg.norm(d)
        an = float((g * d).sum())
        eps = 1e-3
        fd = (env.differentiable_rollout(a + eps * d, 0.5)["objective"]
              - env.differentiable_rollout(a - eps * d, 0.5)["objective"]) / (2 * eps)
        print(f"directional derivative {an:+.6f}, central difference {fd:+.6f}, |diff| / |g| "
              f"{abs(an - fd) / scale:.1e}")
        assert abs(an - fd) <= 2e-4 * scale
        if abs(fd) > 0.1 * scale:
            assert an == pytest.approx(fd, rel=1e-3)


def _column_env(device, target, **kw):
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    return gym.make("IceCarve-v2", preset="column", device=device, target=target, **kw)


def test_a_still_emitter_heats_the_ice_as_at_the_surface_flux_level(device):
    """The emitter held still at full power from the same seeded reset as the surface-flux reference (``python
    -m benchmarks.column_reference``). Until the top cell under the nozzle has melted (6 steps) the jets' heat into
    the ice after every step is within 5 % of the reference's (measured +1.8 .. +3.3 %). The pit then deepens faster
    at the column level, where the surface-flux level's pit is a particle or two wide: the next test compares the
    two where both resolve it."""
    from benchmarks.column_reference import STILL_STEPS, config_hash

    z = np.load(REFERENCE)
    env = _column_env(device, "A")
    assert str(z["still.config_hash"]) == config_hash(dataclasses.replace(env.unwrapped.cfg, preset="surface_flux"))
    env.reset(seed=1)
    heat = []
    for _ in range(STILL_STEPS):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
        heat.append(info["heat_injected"])
    ratio = np.array(heat[:6]) / z["still.heat"][:6]
    print(f"\nheat into the ice / surface_flux's over 6 steps: {ratio.min():.4f} .. {ratio.max():.4f}, after "
          f"{STILL_STEPS}: {heat[-1] / z['still.heat'][-1]:.4f}")
    assert np.abs(ratio - 1.0).max() <= 0.05


def test_a_still_emitter_heats_the_ice_as_the_resolved_surface_flux_level_does(device):
    """The same still emitter where both levels resolve the pit: over a block of half the default width, the
    emitter over its centre, at 1.25 mm (benchmarks/column_reference.py ``still_fine``). The jets' heat into the
    ice after each of the 60 steps is within 5 % of the surface-flux level's (measured +3.8 % at most; at 5 and
    2.5 mm the surface-flux level's pits, a few particles wide, take up to 10 and 5 % less: benchmarks/results/
    column_still.md, where the two levels converge toward each other as the spacing shrinks)."""
    from benchmarks.column_reference import FINE_SPACING, HALF_BLOCK, STILL_STEPS, config_hash, still_episode

    z = np.load(REFERENCE)
    heat, _, cfg = still_episode("column", device, FINE_SPACING, HALF_BLOCK)
    assert str(z["still_fine.config_hash"]) == config_hash(dataclasses.replace(cfg, preset="surface_flux"))
    assert len(heat) == STILL_STEPS and np.isfinite(heat).all()
    ratio = heat / z["still_fine.heat"]
    print(f"\nheat into the ice / surface_flux's at 1.25 mm over {STILL_STEPS} steps: {ratio.min():.4f} .. "
          f"{ratio.max():.4f}")
    assert np.abs(ratio - 1.0).max() <= 0.05


def test_a_random_action_episode_melts_what_the_surface_flux_level_melts(device):
    """The seeded 200-step random-action episode of the surface-flux reference, replayed from the same seeded reset
    at the column level: melted mass within 5 %. Measured: +4.6 % (jet heat +2.9 %; the still-emitter test says
    where the levels part: in pits one or two cells wide)."""
    from benchmarks.column_reference import config_hash

    z = np.load(REFERENCE)
    env = _column_env(device, "O")
    env.reset(seed=2)
    assert str(z["random.config_hash"]) == config_hash(dataclasses.replace(env.unwrapped.cfg, preset="surface_flux"))
    for a in z["random.actions"]:
        _, _, _, _, info = env.step(a)
    print(f"\nmelted {1e3 * info['melted_mass']:.3f} g against {1e3 * float(z['random.melted_mass']):.3f} g "
          f"({info['melted_mass'] / float(z['random.melted_mass']) - 1:+.4f}); jet heat "
          f"{info['heat_injected'] / float(z['random.heat_emitter']) - 1:+.4f}")
    assert info["melted_mass"] == pytest.approx(float(z["random.melted_mass"]), rel=0.05)


@pytest.mark.parametrize("case", ["touching", "melt_all", "F=1e4", "random"])
def test_column_level_at_the_extremes_stays_finite_with_the_ledger_closed(device, case):
    """As tests/test_extremes.py for the particle levels: two full-power emitters 2 mm above the ice for 120 steps;
    a thin block in a 20 C room under a wide full-power jet until it is gone (the episode terminates); F = 1e4
    with random actions; random actions at the task. Observations and rewards finite, never unstable, the ledger
    closed to 1e-4 of the heat that crossed the faces."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    kw = dict(touching=dict(target="O", n_emitters=2, emitter_height=0.002),
              melt_all=dict(target="square", block_size=(0.03, 0.03, 0.01), thermal_factor=5000.0,
                            emitter_height=0.004, cone_angle=60.0, nozzle_radius=0.03, ambient_temperature=20.0,
                            max_temperature_rise=380.0, target_min_stroke=0.005),
              **{"F=1e4": dict(target="A", thermal_factor=1e4)}, random=dict(target="random"))[case]
    env = gym.make("IceCarve-v2", preset="column", device=device, horizon=400 if case == "melt_all" else 120,
                   **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    ne = env.unwrapped.cfg.n_emitters
    term = trunc = False
    steps = 0
    while not (term or trunc):
        a = rng.uniform(-1, 1, 3 * ne).astype(np.float32)
        if case in ("touching", "melt_all"):
            a[2::3] = 1.0
        if case == "melt_all":
            a[:] = [0.0, 0.0, 1.0]
        obs, r, term, trunc, info = env.step(a)
        assert np.isfinite(r) and not info["unstable"]
        assert all(np.isfinite(v).all() for v in obs.values())
        steps += 1
    led = env.unwrapped.sim.energy_ledger()
    moved = abs(led["heat_emitter"]) + abs(led["heat_wall"]) + abs(led["heat_ambient"])
    print(f"\n{case}: {steps} steps, score {info['score']:.3f}, melted {1e3 * info['melted_mass']:.2f} g, ledger "
          f"error {led['balance_error']:.2e} of {moved:.2f} J")
    assert abs(led["balance_error"]) <= 1e-4 * moved + 1e-6
    if case == "melt_all":
        assert term and info["melted_mass"] > 0.99 * 917.0 * 0.03 * 0.03 * 0.01
    else:
        assert steps == 120


def test_two_emitters_get_their_own_gradients(device):
    """A 6-step rollout with two emitters: each emitter's positions and powers get non-zero gradients, and a
    random unit direction's derivative agrees with central differences within 2e-4 |gradient|."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    env = gym.make("IceCarve-v2", preset="column", device=device, target="square", n_emitters=2,
                   block_size=(0.03, 0.03, 0.01), target_min_stroke=0.006).unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    a = rng.uniform(-0.3, 0.3, (6, 6))
    a[:, 2::3] = rng.uniform(0.2, 0.8, (6, 2))
    r = env.differentiable_rollout(a, heat_weight=0.5)
    g = r["gradient"].reshape(6, 2, 3)
    for e in range(2):
        assert np.abs(g[:, e, :2]).max() > 0 and np.abs(g[:, e, 2]).max() > 0
    d = rng.normal(size=a.shape)
    d /= np.linalg.norm(d)
    an = float((r["gradient"] * d).sum())
    fd = (env.differentiable_rollout(a + 1e-3 * d, 0.5)["objective"]
          - env.differentiable_rollout(a - 1e-3 * d, 0.5)["objective"]) / 2e-3
    print(f"\ntwo emitters: directional derivative {an:+.6f}, central difference {fd:+.6f}")
    assert abs(an - fd) <= 2e-4 * np.linalg.norm(r["gradient"])


def test_jet_windows_change_no_result(device):
    """Between lateral stages the vertical and melting stages visit only the columns the jets can reach
    (sim.column.jet_windows): two emitters per world, one of them off the block in one world and (from the
    21st update) one tilted in another, 40 updates with a reset of one world midway, give heights, temperatures
    and the ledger bit for bit those of visiting every column, in the CPU's kernel layout and in CUDA's, while
    world 0's windows leave most columns out between lateral stages."""
    from icecarve_env.config import EnvConfig
    from sim.column import jet_windows

    cfg = EnvConfig(preset="column").sim_config()  # the task's jet (the env's nozzle)
    size, W, ne = (32, 32, 4), 3, 2  # the default block: no kernel variant of its own
    # windowed and whole-block models in the CPU's layout (a thread per row) and CUDA's (a thread per column)
    models = [ColumnModel(cfg, size, (0.0, 0.0, 0.0), -2.0, sim.DEFAULT_MATERIALS, n_emitters=ne, n_worlds=W,
                          device=device, per_row=rows) for rows in (True, True, False, False)]
    rng = np.random.default_rng(4)
    pos = np.zeros((W, ne, 3))
    pos[..., :2] = rng.uniform(0.02, 0.1, (W, ne, 2))
    pos[0, 1, :2] = pos[0, 0, :2] + 0.01  # world 0: two emitters side by side
    pos[..., 2] = 0.025
    direction = np.tile([0.0, 0.0, -1.0], (W, ne, 1))
    models[0].emitter_host = models[2].emitter_host = (pos, direction)  # windows; None: every column, every update
    left_out = []
    for s in range(40):
        pos[..., :2] += rng.uniform(-0.004, 0.004, (W, ne, 2))
        pos[2, 1, :2] = (-0.05, -0.05)  # off the block
        power = rng.uniform(0.0, 1.0, (W * ne,)).astype(np.float32)
        if s == 20:
            direction[1, 0] = [0.6, 0.0, -0.8]  # from here on one jet is tilted
            for m in models:
                m.reset(np.array([False, True, False]))
        for m in models:
            m.emitter_position.assign(pos.reshape(-1, 3).astype(np.float32))
            m.emitter_direction.assign(direction.reshape(-1, 3).astype(np.float32))
            m.emitter_power.assign(power)
            m.step(0.5)
        win = models[0]._window_host
        if (models[0]._lateral_host == 0).all():
            left_out.append(1.0 - (win[0, 1] - win[0, 0]) * (win[0, 3] - win[0, 2]) / (32 * 32))
    for a, b in ((0, 1), (2, 3)):
        for name in ("height", "temp", "mark"):
            np.testing.assert_array_equal(getattr(models[a], name).numpy(), getattr(models[b], name).numpy(), name)
        np.testing.assert_array_equal(models[a].heat_log, models[b].heat_log)
    assert models[0].heat_log[:, 0].min() > 0.0
    assert np.mean(left_out) > 0.5, left_out
    # the tilted jet's window is the conservative one (reach and r_max), the off-block emitter's is empty
    w = jet_windows(pos[:, :1], direction[:, :1], (0.0, 0.0, 0.0), cfg.spacing, size[:2], models[0].r_max,
                    cfg.emitter.reach)
    assert (w[1, 1] - w[1, 0]) > (w[0, 1] - w[0, 0])
    assert (jet_windows(pos[2:, 1:], direction[2:, 1:], (0.0, 0.0, 0.0), cfg.spacing, size[:2], models[0].r_max,
                        cfg.emitter.reach)[0, ::2] == 0).all()

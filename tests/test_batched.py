"""Batched scenes: N worlds in one simulation behave like N separate simulations, world by world.

Covers the simulator's worlds (per-substep states, per-world reset, instability confined to its world), the
batched ``IceCarveVectorEnv`` against N single ``IceCarve-v2`` envs with the same seeds and actions (including
autoreset), and the Stable-Baselines3 adapter.
"""

import gymnasium as gym
import numpy as np
import pytest

import icecarve_env  # noqa: F401
import sim
import sim.config as sim_config
from icecarve_env.rewards import carved_iou
from icecarve_env.vector import IceCarveVectorEnv

N = 3


def _scene(preset, device, n_worlds=1, use_graph=None):
    """Ice in a small tank with one emitter; SPH presets fill the rest with air (water forms as it melts)."""
    cfg = sim.SimConfig.preset(preset)
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.04, 0.04, 0.04)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.015), temperature=-0.5)
    if cfg.air_model == "sph":
        b.add_air()
    b.add_emitter((0.02, 0.02, 0.03), power=1.0)
    return b.build(device, n_worlds=n_worlds, use_graph=use_graph)


def _emitters(w):
    """Different emitter settings per world, so that a mixed-up world index would show."""
    return dict(position=(0.015 + 0.005 * w, 0.02, 0.03 - 0.002 * w), power=1.0 - 0.3 * w)


FIELDS = ("particle_x", "particle_v", "particle_enthalpy", "particle_temperature", "particle_liquid_fraction")


def _fresh_lists(monkeypatch):
    """Neighbour lists rebuilt every substep (no Verlet skin) on every device, for the batched == single tests.

    A batch rebuilds its skin lists when any of its worlds needs it, a scene alone when it does: with a skin (the
    CUDA default) the lists then hold the same pairs in another order, the float32 sums differ in the last bits,
    and SPH flow amplifies that over thousands of substeps (on an H100: 0.4 % of the emitter heat after 0.15 s,
    5 % of a first sph_air reward). Without a skin every world's list is built in the same order in both."""
    monkeypatch.setattr(sim_config, "DEFAULT_CUDA_SKIN", 0.0)
    assert sim.SimConfig.preset("paper").skin_for("cuda:0") == 0.0  # the default is read where it is used


@pytest.mark.parametrize("preset", ["surface_flux", "paper"])
def test_batched_worlds_match_single_simulations_per_substep(device, preset, monkeypatch):
    """Every substep of every world equals the same scene simulated alone (per-substep states, then ledgers)."""
    _fresh_lists(monkeypatch)
    batch = _scene(preset, device, N)
    singles = [_scene(preset, device) for _ in range(N)]
    n1 = batch.particles_per_world
    assert batch.n_particles == N * n1 and batch.n_worlds == N
    for w, s in enumerate(singles):
        batch.set_emitter(0, world=w, **_emitters(w))
        s.set_emitter(0, **_emitters(w))
    dt = batch.dt
    for _ in range(5 if preset == "paper" else 3):
        batch.step(dt)
        for w, s in enumerate(singles):
            s.step(dt)
            for f in FIELDS:
                a = getattr(batch.state, f).numpy()[w * n1:(w + 1) * n1]
                np.testing.assert_allclose(a, getattr(s.state, f).numpy(), rtol=1e-6, atol=1e-9, err_msg=f)
    for s in singles:  # episode-level quantities after a longer run
        for _ in range(3):
            s.step(0.05)
    for _ in range(3):
        batch.step(0.05)
    # Over those 0.15 s the SPH flow of the paper preset amplifies the GPU's unordered float sums (atomic adds)
    # between any two runs, batched or not: on an H200 two runs of the same single scene ended 0.4 % apart in
    # emitter heat, a batch and a single one 0.5 % apart in melted mass and 6 % in a world's 0.014 J of emitter
    # heat, 0.5 um in a 17 um carved depth, after every substep above matched. Exact on the CPU; on CUDA the
    # substeps above are the check.
    rel = 1e-6 if device == "cpu" or preset != "paper" else 0.15
    for w, s in enumerate(singles):
        lb, ls = batch.energy_ledger(world=w), s.energy_ledger()
        for k in ("melted_mass", "heat_emitter", "total_enthalpy"):
            assert lb[k] == pytest.approx(ls[k], rel=rel, abs=1e-12), k
        np.testing.assert_allclose(batch.depth_map(world=w), s.depth_map(), atol=1e-7 if rel < 1e-3 else 2e-6)
    assert batch.depth_maps().shape == (N,) + singles[0].depth_map().shape
    heat = [batch.energy_ledger(world=w)["heat_emitter"] for w in range(N)]
    assert heat[0] > heat[1] > heat[2] > 0  # the worlds really got their own powers


def test_reset_of_one_world_leaves_the_others_running(device):
    batch = _scene("surface_flux", device, N)
    n1 = batch.particles_per_world
    batch.step(0.5)
    before = batch.state.particle_enthalpy.numpy().copy()
    e0 = batch.energy_ledger(world=1)["heat_emitter"]
    batch.reset(worlds=[1])
    after = batch.state.particle_enthalpy.numpy()
    np.testing.assert_array_equal(after[:n1], before[:n1])
    np.testing.assert_array_equal(after[2 * n1:], before[2 * n1:])
    fresh = _scene("surface_flux", device)
    np.testing.assert_array_equal(after[n1:2 * n1], fresh.state.particle_enthalpy.numpy())
    assert e0 > 0 and batch.energy_ledger(world=1)["heat_emitter"] == 0.0
    assert batch.energy_ledger(world=0)["heat_emitter"] == pytest.approx(e0)
    assert (batch.depth_map(world=1) == 0).all() and batch.depth_map(world=0).max() > 0
    with pytest.raises(ValueError, match="worlds"):
        batch.reset(worlds=[N])


def test_instability_stays_in_its_world(device):
    """A NaN planted in world 1 is reported for world 1 only; the others' steps are complete and valid."""
    batch = _scene("paper", device, N)
    ref = _scene("paper", device)
    n1 = batch.particles_per_world
    e = batch.state.particle_enthalpy.numpy().copy()
    e[n1 + 7] = np.nan
    batch.state.particle_enthalpy.assign(e)
    with pytest.raises(sim.UnstableSimulationError, match=r"world\(s\) \[1\]") as err:
        batch.step(batch.dt)
    assert err.value.worlds == [1]
    ref.step(ref.dt)
    for w in (0, 2):
        np.testing.assert_allclose(batch.state.particle_x.numpy()[w * n1:(w + 1) * n1], ref.state.particle_x.numpy(),
                                   rtol=1e-6, atol=1e-9)
    batch.reset(worlds=[1])
    batch.step(batch.dt)  # world 1 restored: no error any more
    assert np.isfinite(batch.state.particle_enthalpy.numpy()).all()


@pytest.mark.parametrize("preset", ["surface_flux", "sph_air"])
def test_cuda_graph_replay_matches_eager_steps(device, preset, monkeypatch):
    """Steps replayed from CUDA graphs (64-substep blocks, one graph of the other substeps, the end of step) give
    what eager launches give, for steps of fewer than 64 substeps and of 64 + 5 (each length: eager, capture,
    replay). A lost or repeated substep would show in every field and in the emitter heat."""
    if not device.startswith("cuda"):
        pytest.skip("CUDA graphs need a CUDA device")
    _fresh_lists(monkeypatch)  # the same pairs in the same order in both (see _fresh_lists)
    graph, eager = (_scene(preset, device, 2, use_graph=g) for g in (True, False))
    position = np.array([[_emitters(w)["position"]] for w in range(2)])  # (world, emitter, 3)
    power = np.array([[_emitters(w)["power"]] for w in range(2)])
    for s in (graph, eager):
        s.set_emitters(position=position, power=power)
    for n_sub in (12, 69):
        for _ in range(3):
            duration = (n_sub - 0.5) * eager.dt
            assert graph.step(duration) == eager.step(duration) == n_sub
        for f in FIELDS:
            g, e = getattr(graph.state, f).numpy(), getattr(eager.state, f).numpy()
            err = float(np.abs(g - e).max()) / max(float(np.abs(e).max()), 1e-12)
            assert err <= 1e-5, f"{n_sub} substeps per step, {f}: max |graph - eager| / max |eager| = {err:.2e}"
        np.testing.assert_allclose(graph.ledger_arrays()["heat_emitter"], eager.ledger_arrays()["heat_emitter"],
                                   rtol=1e-6)
    assert graph.use_graph and graph.graph_error is None
    assert {k[0] for k in graph._graphs} == {"block", "rest", "finish"}


def test_one_upload_sets_every_worlds_emitters(device):
    """The control is uploaded as one packed buffer: after a step, the device's positions, directions and powers
    are what set_emitters / set_emitter set, world-major, for two emitters in each of three worlds; a scene without
    emitters steps too."""
    b = sim.SceneBuilder(sim.SimConfig.preset("surface_flux"), ((0, 0, 0), (0.04, 0.04, 0.04)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.015), temperature=-0.5)
    b.add_emitter((0.02, 0.02, 0.03), power=1.0)
    b.add_emitter((0.01, 0.01, 0.03), power=0.5)
    batch = b.build(device, n_worlds=3)
    rng = np.random.default_rng(0)
    position = rng.uniform(0.005, 0.035, (3, 2, 3))
    direction = rng.normal(size=(3, 2, 3))
    power = rng.uniform(0.0, 1.0, (3, 2))
    batch.set_emitters(position=position, direction=direction, power=power)
    batch.set_emitter(1, power=0.25, world=2)
    power[2, 1] = 0.25
    batch.step(batch.dt)
    c = batch.control
    np.testing.assert_allclose(c.emitter_position.numpy(), position.reshape(-1, 3), rtol=1e-6)
    unit = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    np.testing.assert_allclose(c.emitter_direction.numpy(), unit.reshape(-1, 3), rtol=1e-6)
    np.testing.assert_allclose(c.emitter_power.numpy(), power.reshape(-1), rtol=1e-6)
    b0 = sim.SceneBuilder(sim.SimConfig.preset("surface_flux"), ((0, 0, 0), (0.04, 0.04, 0.04)))
    b0.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.015), temperature=-0.5)
    bare = b0.build(device, n_worlds=2)
    bare.step(bare.dt)
    assert bare.n_emitters == 0 and np.isfinite(bare.state.particle_enthalpy.numpy()).all()


def test_batch_arguments_are_checked(device):
    with pytest.raises(ValueError, match="n_worlds"):
        _scene("surface_flux", device, 0)
    batch = _scene("surface_flux", device, 2)
    with pytest.raises(ValueError, match="world"):
        batch.set_emitter(0, power=0.5, world=2)
    with pytest.raises(ValueError, match=r"position must have shape \(2, 1, 3\)"):
        batch.set_emitters(position=np.zeros((1, 1, 3)))
    with pytest.raises(ValueError, match="inside the tank"):
        batch.set_emitters(position=np.full((2, 1, 3), 5.0))
    with pytest.raises(ValueError, match="power"):
        batch.set_emitters(power=np.full((2, 1), 1.5))
    b = sim.SceneBuilder(sim.SimConfig.preset("surface_flux"), ((0, 0, 0), (0.02, 0.02, 0.02)))
    b.add_box("ice", (0, 0, 0), (0.02, 0.02, 0.01), temperature=-1.0)
    with pytest.raises(ValueError, match="use_graph"):
        b.build("cpu", use_graph=True)


# The batched env ------------------------------------------------------------------------------------------------
TASK = dict(block_size=(0.04, 0.04, 0.01), target="random_letter", target_min_stroke=0.008)


def _compare_obs(a, b, err=""):
    for k in b:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-6, err_msg=f"{err} {k}")


@pytest.mark.parametrize("preset", ["column", "surface_flux", "sph_air"])
def test_vector_env_matches_single_envs_with_the_same_seeds(device, preset, monkeypatch):
    """World i of the batch == a single env reset with seed + i, step by step, through autoreset (the column
    level with goto actions)."""
    _fresh_lists(monkeypatch)
    steps = 2 if preset == "sph_air" else 7
    max_steps = 1 if preset == "sph_air" else 5
    task = dict(TASK, action_mode="goto") if preset == "column" else TASK
    venv = IceCarveVectorEnv(N, preset=preset, device=device, horizon=max_steps, **task)
    singles = [gym.make("IceCarve-v2", preset=preset, device=device, horizon=max_steps, **task)
               for _ in range(N)]
    obs, info = venv.reset(seed=11)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=11 + i)
        _compare_obs({k: v[i] for k, v in obs.items()}, o, "reset")
        assert info["target"][i] == inf["target"]
    rng = np.random.default_rng(3)
    saw_done = False
    for t in range(steps):
        a = rng.uniform(-1, 1, venv.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(a[i])
            assert (te, tr) == (term[i], trunc[i]), (t, i)
            assert rew[i] == pytest.approx(r, rel=1e-6, abs=1e-9), (t, i)
            if te or tr:
                saw_done = True
                _compare_obs(info["final_obs"][i], o, f"final t={t}")
                assert info["final_info"]["score"][i] == pytest.approx(inf["score"], abs=1e-9)
                o, inf = env.reset()
            else:
                assert info["score"][i] == pytest.approx(inf["score"], abs=1e-9)
                # the measures each env keeps from its step are those of its map now (the rewards.py definitions)
                thr = venv.cfg.iou_depth_fraction * venv.cfg.target_depth
                target = obs["target"][i, 0].astype(np.float64)
                for (iou, err), carved in (((info["iou"][i], info["depth_error"][i]), venv.sim.depth_map(world=i)),
                                           ((inf["iou"], inf["depth_error"]), env.unwrapped.sim.depth_map())):
                    assert iou == carved_iou(carved, target, thr), (t, i)
                    assert err == pytest.approx(np.abs(carved - target * venv.cfg.target_depth).mean(), rel=1e-12,
                                                abs=1e-18), (t, i)
                assert info["melted_mass"][i] == pytest.approx(inf["melted_mass"], rel=1e-6, abs=1e-12)
                assert info["reward_terms"]["energy"][i] == pytest.approx(inf["reward_terms"]["energy"], abs=1e-9)
            _compare_obs({k: v[i] for k, v in obs.items()}, o, f"t={t}")
    assert saw_done  # the comparison went through an autoreset
    assert venv.observation_space.contains(obs)


def test_vector_env_truncates_only_the_unstable_world(device):
    venv = IceCarveVectorEnv(N, device=device, horizon=50, **TASK)
    obs, _ = venv.reset(seed=0)
    s = venv.sim
    e = s.state.particle_enthalpy.numpy().copy()
    e[s.particles_per_world + 3] = np.inf
    s.state.particle_enthalpy.assign(e)
    obs, rew, term, trunc, info = venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
    assert trunc.tolist() == [False, True, False] and not term.any()
    assert info["final_info"]["unstable"][1] and not info["unstable"].any()
    assert rew[1] == 0.0 and np.isfinite(rew).all()
    for v in obs.values():
        assert np.isfinite(v).all()
    obs, rew, term, trunc, info = venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
    assert not trunc.any()  # the reset world runs again


def test_make_vec_builds_the_batched_env_and_checks_arguments(device):
    venv = gym.make_vec("IceCarve-v2", num_envs=2, device=device, **TASK)
    assert isinstance(venv, IceCarveVectorEnv) and venv.cfg.horizon == icecarve_env.DEFAULT_HORIZON
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.full((2, 3), np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="num_envs"):
        IceCarveVectorEnv(0, device=device)
    with pytest.raises(ValueError, match="unknown"):
        IceCarveVectorEnv(2, device=device, bogus=1)


def test_sb3_adapter_trains_and_reports_terminal_observations(device):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vecenv import SB3VecEnv

    venv = SB3VecEnv(IceCarveVectorEnv(2, device=device, horizon=3, obs_mode="flat", **TASK))
    venv.seed(5)
    obs = venv.reset()
    assert obs.shape == (2,) + venv.observation_space.shape
    dones_seen = 0
    for _ in range(3):
        venv.step_async(np.zeros((2, 3), dtype=np.float32))
        obs, rew, dones, infos = venv.step_wait()
        assert len(infos) == 2 and rew.shape == (2,)
        for d, inf in zip(dones, infos, strict=True):
            if d:
                dones_seen += 1
                assert inf["terminal_observation"].shape == venv.observation_space.shape
                assert inf["TimeLimit.truncated"] is True
    assert dones_seen == 2
    model = PPO("MlpPolicy", VecMonitor(venv), n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(16)
    assert model.num_timesteps >= 16


def test_sorting_particles_by_cell_changes_storage_not_results(device):
    """sort_interval reorders the arrays by (world, cell); read-backs stay in build order and the physics agrees
    with the unsorted run to rounding (neighbour sums change order)."""
    plain, srt = _scene("paper", device, 2), _scene("paper", device, 2)
    srt.sort_interval = 2
    for s in (plain, srt):
        for w in range(2):
            s.set_emitter(0, world=w, **_emitters(w))
        s.step(6 * s.dt)
    assert srt.last_stages.count("neighbors") == 1
    moved = srt._perm.numpy()
    assert (moved != np.arange(srt.n_particles)).any(), "nothing was reordered"
    np.testing.assert_array_equal(srt.bodies(), plain.bodies())
    np.testing.assert_array_equal(srt.media(), plain.media())
    np.testing.assert_allclose(srt.positions(), plain.positions(), rtol=0, atol=1e-7)
    np.testing.assert_allclose(srt.temperatures(), plain.temperatures(), rtol=1e-4, atol=1e-5)
    p, q = srt.pressures(), plain.pressures()  # the public read-back in build order, not storage order
    assert p.shape == (srt.n_particles,) and np.abs(q).max() > 0
    np.testing.assert_allclose(p, q, rtol=1e-3, atol=1e-3 * np.abs(q).max())
    for w in range(2):
        a, b = srt.energy_ledger(world=w), plain.energy_ledger(world=w)
        assert a["heat_emitter"] == pytest.approx(b["heat_emitter"], rel=1e-4)
        assert abs(a["balance_error"]) < 1e-3 * abs(a["heat_emitter"])
    srt.reset()
    np.testing.assert_array_equal(srt.positions(), _scene("paper", device, 2).positions())
    with pytest.raises(ValueError, match="sort_interval"):
        srt.sort_interval = -1
    with pytest.raises(ValueError, match="divisor of the 64-substep graph block"):
        srt.sort_interval = 100  # a CUDA graph block of 64 substeps would never reorder


def test_default_sort_interval_by_device_and_world_size(device, monkeypatch):
    """Large CUDA worlds reorder every 64 substeps by default (measured faster above 262,144 particles in one
    world); the CPU, smaller worlds (however many are batched) and scenes without fluid dynamics never do."""
    import sim.simulation as simulation
    from sim.simulation import SORT_CUDA_INTERVAL, SORT_CUDA_MIN_PARTICLES, default_sort_interval

    big = SORT_CUDA_MIN_PARTICLES + 1
    assert default_sort_interval("cuda:0", True, big) == SORT_CUDA_INTERVAL == 64
    assert default_sort_interval("cuda:0", True, SORT_CUDA_MIN_PARTICLES) == 0
    assert default_sort_interval("cpu", True, 10 * big) == 0
    assert default_sort_interval("cuda:0", False, 10 * big) == 0
    assert sim.Simulation.GRAPH_BLOCK % SORT_CUDA_INTERVAL == 0
    # A batch asks by the size of one world, not of all of them (batches of small worlds ran slower reordered).
    seen = []
    monkeypatch.setattr(simulation, "default_sort_interval", lambda dev, fluid, n: seen.append(n) or 0)
    batch = _scene("sph_air", device, N)
    assert seen == [batch.particles_per_world] and batch.n_particles == N * seen[0]


def test_vector_env_snapshot_restore_continues_the_episodes(device, tmp_path):
    """An env restored from a snapshot (after reset with the same seed) steps on exactly like the original:
    same observations, rewards and scores (benchmarks/extremes.py resumes long episodes this way)."""
    venv = IceCarveVectorEnv(N, preset="surface_flux", device=device, horizon=None, **TASK)
    venv.reset(seed=5)
    rng = np.random.default_rng(1)
    actions = [rng.uniform(-1, 1, venv.action_space.shape).astype(np.float32) for _ in range(6)]
    for a in actions[:3]:
        venv.step(a)
    np.savez(tmp_path / "env.npz", **venv.snapshot())
    ref = [venv.step(a) for a in actions[3:]]
    other = IceCarveVectorEnv(N, preset="surface_flux", device=device, horizon=None, **TASK)
    with pytest.raises(RuntimeError, match="reset"):
        other.restore(np.load(tmp_path / "env.npz"))
    other.reset(seed=5)
    other.restore(np.load(tmp_path / "env.npz"))
    tol = 0 if device == "cpu" else 1e-5
    for a, (obs, rew, _, _, info) in zip(actions[3:], ref, strict=True):
        o, r, _, _, inf = other.step(a)
        np.testing.assert_allclose(r, rew, rtol=tol, atol=tol * 1e-3)
        np.testing.assert_allclose(inf["score"], info["score"], rtol=tol, atol=tol * 1e-3)
        for k in obs:
            np.testing.assert_allclose(o[k], obs[k], rtol=tol, atol=tol)

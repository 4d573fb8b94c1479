"""IceCarve-v2: the Gymnasium contract, reproducibility, errors, reward terms and the carving mechanics."""

import gymnasium as gym
import numpy as np
import pytest

import icecarve_env  # noqa: F401  (registers IceCarve-v2)
from icecarve_env.env import IceCarveEnv

#: A small task for the SPH presets so that a CPU runs a few steps in seconds (same step for all of them).
SMALL_SPH = dict(block_size=(0.03, 0.03, 0.01), step_duration=0.005, target_min_stroke=0.006)


def _make(device, **kw):
    kw.setdefault("target", "L")
    return gym.make("IceCarve-v2", device=device, **kw)


def test_registered_without_import(device):
    """gym.make("icecarve_env:IceCarve-v2") imports the package itself and builds the env."""
    env = gym.make("icecarve_env:IceCarve-v2", device=device, target="O")
    assert env.spec.max_episode_steps is None and env.unwrapped.cfg.horizon == icecarve_env.DEFAULT_HORIZON
    env.close()


def test_gymnasium_check_env_surface_flux(device):
    """Gymnasium's env checker passes for the CPU-friendly surface-flux preset, dict and flat observations."""
    from gymnasium.utils.env_checker import check_env

    for mode in ("dict", "flat"):
        env = IceCarveEnv(preset="surface_flux", target="random", obs_mode=mode, device=device)
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("preset", ["sph_air", "sph_air_convection", "paper"])
def test_gymnasium_check_env_sph_presets(device, preset):
    """Gymnasium's env checker passes for the SPH presets on a small block (the reference level is GPU-sized)."""
    from gymnasium.utils.env_checker import check_env

    env = IceCarveEnv(preset=preset, target="square", device=device, **SMALL_SPH)
    check_env(env, skip_render_check=True)


def test_sb3_check_env(device):
    """stable-baselines3's env checker accepts the env (dict for MultiInputPolicy, and flat)."""
    from stable_baselines3.common.env_checker import check_env

    for mode in ("dict", "flat"):
        check_env(IceCarveEnv(target="random", obs_mode=mode, device=device), warn=True)


def test_seeded_rollouts_reproduce(device):
    """Same seed + same actions give identical observations, rewards and infos on the CPU."""
    def rollout(seed):
        env = _make(device, target="random")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs["depth"].copy(), obs["emitters"].copy()]
        for _ in range(6):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            out += [obs["depth"].copy(), obs["emitters"].copy(), r, info["score"], info["target"]]
        return out

    a, b, c = rollout(3), rollout(3), rollout(4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_observations_are_fresh_and_in_space(device):
    """Each observation is a new array inside the declared space; mutating it does not touch the env."""
    env = _make(device)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs["depth"][:] = 0.9
    obs2, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert env.observation_space.contains(obs2) and obs2["depth"].max() < 0.9
    assert obs2["target"].max() == pytest.approx(1.0, abs=0.05) and obs2["target"].dtype == np.float32


@pytest.mark.parametrize("action, match", [
    (np.array([0.0, np.nan, 0.0]), "NaN"),
    (np.zeros(4), "shape"),
    (np.array([0.0, 0.0, 1.5]), r"\[-1, 1\]"),
    ("left", "numeric"),
])
def test_bad_actions_raise(device, action, match):
    """NaN, wrongly shaped, out-of-space and non-numeric actions raise ValueError naming the problem."""
    env = _make(device)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_bad_keywords_raise(device):
    """Unknown presets, targets and keywords raise ValueError listing the valid ones."""
    with pytest.raises(ValueError, match="surface_flux"):
        gym.make("IceCarve-v2", preset="ultra", device=device)
    with pytest.raises(ValueError, match="circle"):
        gym.make("IceCarve-v2", target="hexagram", device=device)
    with pytest.raises(ValueError, match="block_size"):
        gym.make("IceCarve-v2", blok_size=(0.1, 0.1, 0.02), device=device)
    with pytest.raises(ValueError, match="map_resolution"):
        gym.make("IceCarve-v2", map_resolution=500, device=device)
    with pytest.raises(ValueError, match="render_mode"):
        IceCarveEnv(render_mode="window", device=device)
    env = _make(device)
    with pytest.raises(ValueError, match="target"):
        env.reset(seed=0, options={"taget": "A"})
    with pytest.raises(ValueError, match="jet_heat_scale applies to the surface_flux preset only"):
        gym.make("IceCarve-v2", preset="sph_air", jet_heat_scale=0.5, device=device)
    with pytest.raises(ValueError, match="jet_heat_scale"):
        gym.make("IceCarve-v2", jet_heat_scale=-1.0, device=device)
    with pytest.raises(ValueError, match="free_ice needs a preset with fluid dynamics"):
        gym.make("IceCarve-v2", free_ice=True, device=device)
    with pytest.raises(ValueError, match="free_ice must be True or False"):
        gym.make("IceCarve-v2", preset="sph_air", free_ice=1, device=device)


def test_jet_heat_scale_scales_the_surface_flux_heat(device):
    """jet_heat_scale reaches the simulator, and the first step's jet heat into the (still flat, melting) block
    scales with it as the depleted correlation's does: m_dot c_p (1 - D(r_max)) for the scaled h."""
    from sim import jet

    heat, expect = {}, {}
    for scale in (None, 0.25):
        env = gym.make("IceCarve-v2", target="square", device=device, jet_heat_scale=scale)
        env.reset(seed=0)
        cfg = env.unwrapped.sim.config
        assert cfg.jet_heat_scale == (1.0 if scale is None else scale)
        heat[scale] = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))[-1]["heat_injected"]
        expect[scale] = jet.jet_excess_heat(jet.surface_jet_constants(cfg.emitter, cfg.ambient_temperature,
                                                                      cfg.jet_heat_scale))
    ratio, model = heat[None] / heat[0.25], expect[None] / expect[0.25]
    assert ratio == pytest.approx(model, rel=0.1), (heat, expect)
    assert model < 4.0  # depletion: a quarter of h gives more than a quarter of the heat


def test_reward_terms_add_up_and_info_keys(device):
    """The reward equals the sum of its named terms; info carries every documented quantity."""
    env = _make(device)
    env.reset(seed=1)
    for k in range(5):
        _, r, _, _, info = env.step(np.array([0.3, -0.2, 1.0 if k % 2 else -1.0], dtype=np.float32))
        assert isinstance(r, float)
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert set(info["reward_terms"]) == {"score_progress", "energy"}
        for key in ("score", "iou", "depth_error", "melted_mass", "heat_injected", "sim_time", "unstable"):
            assert np.isfinite(info[key])
        assert 0.0 <= info["score"] <= 1.0 and 0.0 <= info["iou"] <= 1.0
    assert info["heat_injected"] > 0 and info["sim_time"] == pytest.approx(5 * env.unwrapped.cfg.step_duration)


def _hold(env, xy, steps, power=1.0):
    """Drive emitter 0 to xy (block coordinates in [0, 1]) at power 0, then hold it there at `power`.

    Returns the info of the last held step (None if steps == 0)."""
    u = env.unwrapped
    lo, hi = np.array(u._block_lo[:2]), np.array(u._block_hi[:2])
    goal = lo + np.asarray(xy) * (hi - lo)
    for _ in range(60):
        delta = goal - u._emitter_xy[0]
        if np.linalg.norm(delta) < 1e-4:
            break
        a = np.clip(delta / (u.cfg.max_emitter_speed * u.cfg.step_duration), -1, 1)
        env.step(np.array([a[0], a[1], -1.0], dtype=np.float32))
    info = None
    for _ in range(steps):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 2 * power - 1], dtype=np.float32))
    return info


def test_heater_on_target_raises_score_and_off_target_lowers_it(device):
    """A heater held over the target's stroke raises the score (3 steps: the axis carves ~1 mm a step of the 3 mm
    target depth, so longer holds overshoot there) and is rewarded; one held off the target lowers it and is
    penalised through the same term."""
    from scipy.ndimage import distance_transform_edt

    env = _make(device, target="ring")
    env.reset(seed=0)
    mask = env.unwrapped._target_mask
    iy, ix = np.unravel_index(np.argmax(distance_transform_edt(mask > 0.5)), mask.shape)  # middle of the stroke
    on = ((ix + 0.5) / mask.shape[1], (iy + 0.5) / mask.shape[0])
    _hold(env, on, 0)
    score_before = env.unwrapped._score
    info_on = _hold(env, on, 3)
    assert info_on["score"] > score_before + 0.005, info_on["score"]
    assert info_on["reward_terms"]["score_progress"] > 0
    # Carve on target, then heat the ring's empty centre: the score falls and the progress term turns negative.
    info_off = _hold(env, (0.5, 0.5), 6)
    assert info_off["score"] < info_on["score"] - 0.005, (info_on["score"], info_off["score"])
    assert info_off["reward_terms"]["score_progress"] < 0


def test_unstable_episode_is_truncated_with_last_finite_observation(device):
    """A NaN planted in the simulator ends the episode: truncated, info['unstable'], no NaN in obs or reward."""
    env = _make(device)
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.zeros(3, dtype=np.float32))
    s = env.unwrapped.sim
    e = s.state.particle_enthalpy.numpy()
    e[10] = np.nan
    s.state.particle_enthalpy.assign(e)
    obs2, r, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
    assert trunc and not term and info["unstable"] and r == 0.0
    for k in obs1:
        np.testing.assert_array_equal(obs2[k], obs1[k])
    assert all(np.isfinite(v) for v in (info["score"], info["iou"], info["depth_error"]))


def test_multi_input_policy_trains_on_the_dict_observation(device):
    """SB3's PPO with MultiInputPolicy takes the dict observation as is (a few updates run end to end)."""
    from stable_baselines3 import PPO

    env = _make(device, target="random", horizon=16)
    model = PPO("MultiInputPolicy", env, n_steps=16, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=32)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)


def test_rgb_render_and_record_video(device, tmp_path):
    """render() gives an RGB frame; RecordVideo writes a video file of a short episode."""
    from gymnasium.wrappers import RecordVideo

    env = _make(device, render_mode="rgb_array", horizon=5)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 5
    venv = RecordVideo(env, video_folder=str(tmp_path), episode_trigger=lambda ep: True, disable_logger=True)
    venv.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = venv.step(np.array([0.5, 0.5, 1.0], dtype=np.float32))
        done = term or trunc
    venv.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_reset_option_emitters_sets_the_start(device):
    """reset(options={"emitters": xy}) starts the emitters there (the observation shows it) and draws the rest of
    the episode as without it; a misshapen, non-finite or out-of-area start is refused by name."""
    env = _make(device, n_emitters=2)
    u = env.unwrapped
    obs0, _ = env.reset(seed=5)
    drawn = u._emitter_xy.copy()
    xy = np.array([[u._block_lo[0], u._block_hi[1]], [0.5 * (u._block_lo[0] + u._block_hi[0]), u._block_lo[1]]])
    obs, _ = env.reset(seed=5, options={"emitters": xy})
    np.testing.assert_array_equal(u._emitter_xy, xy)
    np.testing.assert_allclose(obs["emitters"], [-1, 1, -1, 0, -1, -1], atol=1e-6)
    np.testing.assert_array_equal(obs["target"], obs0["target"])
    assert not np.allclose(drawn, xy)
    for bad in (xy[:1], np.full((2, 2), np.nan), xy + 1.0, "corner"):
        with pytest.raises(ValueError, match="emitters"):
            env.reset(seed=5, options={"emitters": bad})


def test_emitters_cannot_leave_the_work_area(device):
    """Full-speed actions toward a corner stop every emitter at the block's edge."""
    env = _make(device, n_emitters=2)
    env.reset(seed=0)
    u = env.unwrapped
    for _ in range(30):
        obs, *_ = env.step(np.array([1, 1, -1, -1, -1, -1], dtype=np.float32))
    np.testing.assert_allclose(u._emitter_xy[0], u._block_hi[:2])
    np.testing.assert_allclose(u._emitter_xy[1], u._block_lo[:2])
    np.testing.assert_allclose(obs["emitters"], [1, 1, -1, -1, -1, -1])


def test_default_footprint_is_narrower_than_the_glyph_strokes(device):
    """The default task's heated footprint (carved width after a dwell) is narrower than every letter's stroke."""
    from icecarve_env.targets import LETTERS, make_target, stroke_width_cells

    env = _make(device, target="O")
    env.reset(seed=0)
    _hold(env, (0.5, 0.5), 0)
    _hold(env, (0.5, 0.5), 8)
    carved = env.unwrapped._carved
    half = carved >= 0.5 * carved.max()
    footprint = 2.0 * np.sqrt(half.sum() / np.pi)  # diameter [cells] of the half-depth area
    u = env.unwrapped
    strokes = [stroke_width_cells(make_target(c, u.cfg.resolution, min_stroke=u._min_stroke_cells)[0])
               for c in LETTERS if c.isupper()]
    assert carved.max() > 0.5 * u.cfg.target_depth
    print(f"\nfootprint {footprint:.2f} cells at half depth after 8 steps, thinnest stroke {min(strokes):.2f} cells")
    assert footprint < min(strokes), (footprint, min(strokes))


def test_snapshot_restore_continues_the_episode(device, tmp_path):
    """IceCarve-v2 restored from a snapshot (into a new env reset with the same seed) steps on exactly like the
    original: observations (time_left too), rewards, score, its step count and the truncation at the horizon."""
    env = _make(device, horizon=8)
    env.reset(seed=2)
    acts = [env.action_space.sample() for _ in range(8)]
    for a in acts[:3]:
        env.step(a)
    np.savez(tmp_path / "s.npz", **env.unwrapped.snapshot())
    ref = [env.step(a) for a in acts[3:]]
    other = _make(device, horizon=8)
    with pytest.raises(RuntimeError, match="reset"):
        other.unwrapped.restore(np.load(tmp_path / "s.npz"))
    other.reset(seed=2)
    other.unwrapped.restore(np.load(tmp_path / "s.npz"))
    assert other.unwrapped._steps == 3
    tol = 0 if device == "cpu" else 1e-5
    assert ref[-1][3] or ref[-1][2]  # the episode ends at the horizon (step 8) or before
    for a, (obs, r, term, trunc, info) in zip(acts[3:], ref, strict=True):
        o, r2, term2, trunc2, info2 = other.step(a)
        assert r2 == pytest.approx(r, rel=tol, abs=tol * 1e-3) and term2 == term and trunc2 == trunc
        assert info2["score"] == pytest.approx(info["score"], rel=tol, abs=tol * 1e-3)
        for k in obs:
            np.testing.assert_allclose(o[k], obs[k], rtol=tol, atol=tol)


def test_the_progress_reward_telescopes_to_the_final_score_and_has_no_dead_zone(device):
    """v2's score_progress is gamma * phi' - phi on the unclipped score phi (gamma = 1 by default): the
    (gamma-discounted) sum of a whole episode's terms equals w gamma^T phi_T (phi_0 = 0) to float rounding; a
    random policy, whose score is clipped to 0 on most steps, still gets a non-zero progress signal on most
    steps. Measured: 73 of 120 steps clipped, a signal on 113."""
    env = gym.make("IceCarve-v2", preset="column", device=device, target="A", horizon=120)
    env.reset(seed=0)
    env.action_space.seed(0)
    w = env.unwrapped.cfg.reward
    ret, clipped, signal, t = 0.0, 0, 0, 0
    done = False
    while not done:
        _, _, term, trunc, info = env.step(env.action_space.sample())
        p = info["reward_terms"]["score_progress"]
        ret += w.gamma ** t * p
        clipped += info["score"] == 0.0
        signal += p != 0.0
        t += 1
        done = term or trunc
    phi_T = env.unwrapped._potential
    print(f"\n{t} steps: discounted progress {ret:.6f}, w gamma^T phi_T {w.score_progress * w.gamma ** t * phi_T:.6f}"
          f"; score clipped to 0 on {clipped}, progress signal on {signal}")
    assert ret == pytest.approx(w.score_progress * w.gamma ** t * phi_T, rel=1e-9, abs=1e-12)
    assert clipped > t // 2 and signal > 0.8 * t


def test_old_versions_name_the_current_one():
    """IceCarve-v0 and -v1 raise Gymnasium's DeprecatedEnv naming v2."""
    from gymnasium.error import DeprecatedEnv

    for old in ("IceCarve-v0", "IceCarve-v1"):
        with pytest.raises(DeprecatedEnv, match="v2"):
            gym.make(old)


def test_the_observation_shows_what_is_left_and_the_emitters(device):
    """deficit = what is left to carve (1 on the target at reset, 0 off it); emitter_maps peak under the emitter
    (channel 1 scaled by its power)."""
    env = gym.make("IceCarve-v2", preset="column", device=device, target="square", horizon=50)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs["deficit"], np.clip(obs["target"], 0, 1), atol=1e-6)
    obs, *_ = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
    u = env.unwrapped
    iy, ix = np.unravel_index(np.argmax(obs["emitter_maps"][0]), obs["emitter_maps"].shape[1:])
    cell = (np.array(u._hi) - np.array(u._lo)) / np.array(obs["depth"].shape[:0:-1])
    np.testing.assert_allclose(np.array(u._lo) + (np.array([ix, iy]) + 0.5) * cell, u._emitter_xy[0], atol=cell.max())
    np.testing.assert_allclose(obs["emitter_maps"][1], obs["emitter_maps"][0] * u._power[0], atol=1e-6)
    assert env.observation_space.contains(obs)


def test_the_env_counts_its_horizon_and_time_left(device):
    """time_left falls from 1 by 1/horizon per step and the env truncates itself at the horizon; "auto" sizes the
    horizon to the target (1.6 steps per target cell + 20); None never truncates; bad values are refused."""
    env = gym.make("IceCarve-v2", preset="column", device=device, target="square", horizon=5)
    obs, _ = env.reset(seed=0)
    assert obs["time_left"][0] == 1.0
    for k in range(1, 6):
        obs, _, _, trunc, _ = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
        assert obs["time_left"][0] == pytest.approx(1.0 - k / 5) and trunc == (k == 5)
    from icecarve_env.config import AUTO_EXTRA_STEPS, AUTO_STEPS_PER_CELL

    for target in ("L", "circle"):
        env = gym.make("IceCarve-v2", preset="column", device=device, target=target, horizon="auto")
        obs, _ = env.reset(seed=0)
        n = int(np.ceil(AUTO_STEPS_PER_CELL * obs["target"].sum())) + AUTO_EXTRA_STEPS
        for k in range(n):
            obs, _, term, trunc, _ = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
            assert trunc == (k == n - 1) and not term
        assert obs["time_left"][0] == 0.0
    env = gym.make("IceCarve-v2", preset="column", device=device, target="L", horizon=None)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, _, _, trunc, _ = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
        assert not trunc and obs["time_left"][0] == 1.0
    for bad in (0, -3, 2.5, "long", True):
        with pytest.raises(ValueError, match="horizon"):
            gym.make("IceCarve-v2", preset="column", device=device, horizon=bad)


def test_goto_actions_fly_at_the_speed_limit_and_trace_carves_the_same(device, play):
    """action_mode="goto": the emitter flies towards its goal at max_emitter_speed per axis and stops on it; the
    trace policy in goto mode (goals where its velocity steps end) carves the same map as in velocity mode."""
    from agents.baselines import make_policy

    env = gym.make("IceCarve-v2", preset="column", device=device, target="A", action_mode="goto", horizon=60)
    env.reset(seed=0)
    u = env.unwrapped
    reach = u.cfg.max_emitter_speed * u.cfg.step_duration
    goal = np.array(u._lo) + 0.25 * (np.array(u._hi) - np.array(u._lo))  # action (-0.5, -0.5)
    for _ in range(40):
        before = u._emitter_xy[0].copy()
        env.step(np.array([-0.5, -0.5, -1.0], dtype=np.float32))
        d = u._emitter_xy[0] - before
        assert np.abs(d).max() <= reach * (1 + 1e-9)
        assert np.abs(d).max() == pytest.approx(reach) or np.allclose(u._emitter_xy[0], goal)
    np.testing.assert_allclose(u._emitter_xy[0], goal)

    carved = {}
    for mode in ("velocity", "goto"):
        env = gym.make("IceCarve-v2", preset="column", device=device, target="A", action_mode=mode, horizon=60)
        policy = make_policy("trace", env)
        obs, _ = env.reset(seed=1)
        play(env, policy, obs)
        carved[mode] = env.unwrapped._carved.copy()
    assert carved["velocity"].max() > 1e-3
    np.testing.assert_allclose(carved["goto"], carved["velocity"], atol=2e-5)
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("IceCarve-v2", preset="column", device=device, action_mode="teleport")

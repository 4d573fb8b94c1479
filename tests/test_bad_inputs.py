"""Bad input on purpose (issue "Install, restore and training files that lose nothing"): each probe gets a clear
error naming what is wrong, before anything is built or written, or the documented behaviour."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


# agents.train's command line --------------------------------------------------------------------------------
def test_train_help_needs_no_torch_sb3_or_yaml():
    """--help with only the env extra installed: torch, Stable-Baselines3 and yaml made unimportable."""
    code = ("import sys, runpy\n"
            "for m in ('torch', 'stable_baselines3', 'yaml'): sys.modules[m] = None\n"
            "sys.argv = ['agents.train', '--help']\n"
            "runpy.run_module('agents.train', run_name='__main__')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "--timesteps" in out.stdout and "--resume" in out.stdout


@pytest.mark.parametrize("argv, flag", [
    (["--n-envs", "0"], "--n-envs"), (["--n-envs", "-1"], "--n-envs"), (["--timesteps", "-5"], "--timesteps"),
    (["--timesteps", "1e3"], "--timesteps"), (["--eval-episodes", "0"], "--eval-episodes"),
    (["--checkpoint-freq", "-1"], "--checkpoint-freq"), (["--imitate-epochs", "0"], "--imitate-epochs"),
    (["--horizon", "0"], "--horizon"), (["--resume", "missing.zip"], "--resume"),
    (["--hyperparams", "nowhere.yml"], "--hyperparams"),
])
def test_train_flags_are_checked_before_anything_is_built(argv, flag, capsys):
    from agents.train import parse_args

    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert f"argument {flag}" in capsys.readouterr().err


def test_zero_is_zero_not_the_yaml_value():
    """--timesteps 0 means no timesteps beyond the warm start, not "the yaml's"; --resume finds NAME.zip."""
    from agents.train import load_hyperparams, parse_args

    run, _ = load_hyperparams(parse_args(["--timesteps", "0", "--n-envs", "3"]))
    assert run["n_timesteps"] == 0 and run["n_envs"] == 3


def test_resume_with_another_algorithm_is_refused_before_the_envs(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.train import main

    PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=16, batch_size=16).save(tmp_path / "ppo_model")
    with pytest.raises(SystemExit, match=r"--resume: .*ppo_model.zip does not load as a SAC model"):
        main(["--algo", "sac", "--resume", str(tmp_path / "ppo_model"), "--log-dir", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()  # refused before anything was written


# Files written whole or not at all ---------------------------------------------------------------------------
def test_an_interrupted_model_save_leaves_the_previous_file_loadable(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.files import save_model

    model = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=16, batch_size=16)
    path = save_model(model, tmp_path / "final_model")
    before = path.read_bytes()

    class Dies:  # writes half a file, then the process "dies"
        def save(self, p):
            Path(p).write_bytes(before[: len(before) // 2])
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        save_model(Dies(), path)
    assert path.read_bytes() == before and PPO.load(path, device="cpu").n_steps == 16
    assert [p.name for p in tmp_path.iterdir()] == ["final_model.zip"]  # no temporary file left


def test_an_interrupted_csv_write_leaves_the_previous_file(tmp_path):
    from agents.files import write_csv

    path = write_csv(tmp_path / "t.csv", ["a"], [{"a": 1}])

    def rows():
        yield {"a": 2}
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_csv(path, ["a"], rows())
    assert path.read_text().split() == ["a", "1"]


def test_evaluate_task_flag_parses_literals():
    from agents.evaluate import task_arg

    assert task_arg("score_threshold=1.0") == ("score_threshold", 1.0)
    assert task_arg("target=ring") == ("target", "ring")
    with pytest.raises(Exception, match="KEY=VALUE"):
        task_arg("score_threshold")
    assert np.isfinite(task_arg("horizon=400")[1])


# Output -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("verbose", ["", "1"])
def test_warp_output_stays_off_stdout_unless_asked_for(verbose):
    code = ("import gymnasium as gym, icecarve_env\n"
            "env = gym.make('IceCarve-v2', preset='column', device='cpu')\n"
            "env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n")
    env = dict(__import__("os").environ, ICECARVE_VERBOSE=verbose)
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300,
                         env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    if verbose:
        assert "Warp" in out.stdout and "Module" in out.stdout
    else:
        assert out.stdout == ""


def test_an_obj_with_a_non_utf8_comment_loads(tmp_path):
    """trimesh reads such a file through charset-normalizer, which the mesh extra now installs."""
    from sim.shapes import load_mesh

    obj = tmp_path / "tet.obj"
    obj.write_bytes(b"# caf\xe9 cr\xe9\xe9\n"  # latin-1, not UTF-8
                    b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    vertices, faces = load_mesh(obj)
    assert vertices.shape == (4, 3) and faces.shape == (4, 3)


# Snapshots: checked whole before anything is written ----------------------------------------------------------
def _small_env(device, preset, **kw):
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    return gym.make("IceCarve-v2", preset=preset, device=device, block_size=(0.03, 0.03, 0.01), target="square",
                    target_min_stroke=0.006, **kw).unwrapped


def _corrupt(snap: dict, key: str, how: str) -> dict:
    bad = dict(snap)
    a = np.array(bad[key])
    if how == "nan":
        a = a.astype(np.float64)
        a.reshape(-1)[0] = np.nan
    elif how == "short":
        a = a[: len(a) // 2]
    elif how == "drop":
        del bad[key]
        return bad
    elif how == "str":
        a = np.array("A")
    bad[key] = a
    return bad


@pytest.mark.parametrize("preset", ["surface_flux", "column"])
def test_restore_refuses_bad_snapshots_and_leaves_the_state_as_it_was(device, preset):
    """A snapshot of another scene (same particle count), NaN arrays, short arrays, a missing array, a NaN carved
    map, NaN time: each a ValueError naming it, the env's and simulation's state unchanged."""
    env = _small_env(device, preset)
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    snap = env.snapshot()
    for _ in range(2):
        env.step(env.action_space.sample())
    before = env.snapshot()
    other = _small_env(device, preset, ice_temperature=-5.0)  # the same cells, another scene
    other.reset(seed=0)
    x_key = "sim.state.particle_x" if preset != "column" else "sim.temp"
    cases = [(other.snapshot(), "another scene"), (_corrupt(snap, x_key, "nan"), "NaN"),
             (_corrupt(snap, x_key, "short"), "shape"), (_corrupt(snap, x_key, "drop"), "no array"),
             (_corrupt(snap, "env._carved", "nan"), "_carved"), (_corrupt(snap, "sim.time", "nan"), "time"),
             (_corrupt(snap, "env._score", "str"), "_score"), ("not a snapshot", "dict")]
    for bad, match in cases:
        with pytest.raises(ValueError, match=match):
            env.restore(bad)
        now = env.snapshot()
        for k in before:
            np.testing.assert_array_equal(now[k], before[k], err_msg=f"{match}: {k} changed")
    env.restore(snap)  # the good one still restores
    np.testing.assert_array_equal(env.snapshot()["env._carved"], snap["env._carved"])


def test_vector_env_restore_refuses_a_snapshot_of_another_batch(device):
    from icecarve_env.vector import IceCarveVectorEnv

    kw = dict(preset="column", device=device, block_size=(0.03, 0.03, 0.01), target="square",
              target_min_stroke=0.006)
    a, b = IceCarveVectorEnv(2, **kw), IceCarveVectorEnv(2, ice_temperature=-5.0, **kw)
    a.reset(seed=0)
    b.reset(seed=0)
    before = a.snapshot()
    with pytest.raises(ValueError, match="another scene"):
        a.restore(b.snapshot())
    np.testing.assert_array_equal(a.snapshot()["sim.temp"], before["sim.temp"])


# Simulation.step ---------------------------------------------------------------------------------------------
def test_a_step_of_absurd_length_is_refused(device):
    env = _small_env(device, "surface_flux")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="MAX_SUBSTEPS"):
        env.sim.step(1e9)
    assert env.sim.time == 0.0 and env.sim.n_substeps == 0


def test_ctrl_c_inside_a_step_stops_between_substeps_with_clocks_and_ledger_matching(device):
    """SIGINT during a long step: KeyboardInterrupt after the substep it fell in, the clocks count exactly the
    substeps that ran and the heat ledger closes."""
    import os
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers need the main thread")
    env = _small_env(device, "surface_flux")
    env.reset(seed=0)
    s = env.sim
    s.set_emitter(0, power=1.0)
    s.step(0.5)  # compiled
    t0, n0, dt = s.time, s.n_substeps, s.dt
    duration = 20000 * dt
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        s.step(duration)
    timer.join()
    done = s.n_substeps - n0
    assert 0 < done < 20000
    assert s.time - t0 == pytest.approx(done * duration / 20000, rel=1e-9)
    led = s.energy_ledger()
    assert abs(led["balance_error"]) < 1e-4 * max(abs(led["heat_emitter"]), 1e-9)
    s.step(0.5)  # and it goes on


# Task and scene arguments -------------------------------------------------------------------------------------
def test_task_arguments_are_refused_at_make_or_reset(device):
    import gymnasium as gym

    import icecarve_env  # noqa: F401
    from icecarve_env.config import RewardWeights
    from icecarve_env.vector import IceCarveVectorEnv

    env = gym.make("IceCarve-v2", preset="column", device=device, reward={"energy": 0.2})
    assert env.unwrapped.cfg.reward == RewardWeights(energy=0.2)  # a dict of weights is taken as such
    for kw, match in ((dict(reward=None), "reward must be"), (dict(reward={"energie": 1.0}), "unknown reward"),
                      (dict(reward={"energy": float("nan")}), "energy"), (dict(n_emitters=True), "n_emitters"),
                      # named as the env's arguments, not as the SimConfig fields they set (ice_thermal_factor, ...)
                      (dict(thermal_factor=float("nan")), "^thermal_factor must"),
                      (dict(emitter_height=0.0), "^emitter_height must")):
        with pytest.raises(ValueError, match=match):
            gym.make("IceCarve-v2", preset="column", device=device, **kw)
    for e in (env, IceCarveVectorEnv(2, preset="column", device=device)):
        with pytest.raises(ValueError, match="options must be a dict"):
            e.reset(seed=0, options="A")


def test_bodies_that_would_hold_no_particle_are_refused():
    import sim

    b = sim.SceneBuilder(sim.SimConfig.preset("sph_air"), tank=((0, 0, 0), (0.05, 0.05, 0.05)))
    b.add_air()
    with pytest.raises(ValueError, match="before add_air"):
        b.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.01), temperature=-5.0)
    b = sim.SceneBuilder(sim.SimConfig.preset("surface_flux"), tank=((0, 0, 0), (0.05, 0.05, 0.05)))
    b.add_box("ice", (0.0, 0.0, 0.0), (0.04, 0.04, 0.02), temperature=-5.0)
    with pytest.raises(ValueError, match="wholly inside earlier bodies"):
        b.add_box("water", (0.01, 0.01, 0.0), (0.02, 0.02, 0.01), temperature=5.0)
    b.add_box("solid", (0.0, 0.0, 0.015), (0.05, 0.05, 0.03), temperature=5.0)  # a partial overlap is fine


# Size limits ---------------------------------------------------------------------------------------------------
def _png_header_only(path: Path, width: int, height: int) -> None:
    """A PNG whose header declares width x height 8-bit gray pixels and whose data is a stub: opening it reads
    the size alone, as a real one of that size would be read."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))


def test_oversized_targets_are_refused_with_the_memory_they_need(tmp_path):
    from icecarve_env.targets import make_target

    huge = np.broadcast_to(np.ones(1, dtype=bool), (30000, 30000))  # a view: no memory of its own
    with pytest.raises(ValueError, match=r"target mask of shape \(30000, 30000\) would need about 13.4 GiB, more "
                                         r"than the memory limit of 4.0 GiB"):
        make_target(huge, (32, 32))
    png = tmp_path / "huge.png"
    _png_header_only(png, 40000, 40000)  # 1.6 gigapixels: Pillow alone would raise its DecompressionBombError
    with pytest.raises(ValueError, match=r"40000 x 40000 pixels would need about 11.9 GiB"):
        make_target(png, (32, 32))
    from PIL import Image

    assert Image.MAX_IMAGE_PIXELS is not None  # Pillow's own guard is back afterwards


def test_oversized_scenes_are_refused_before_allocating_and_the_limit_can_be_raised(device, monkeypatch):
    import gymnasium as gym

    import icecarve_env  # noqa: F401
    import sim

    with pytest.raises(ValueError, match=r"9.02e\+06 particles .* would need about 12.9 GiB, more than the memory "
                                         r"limit of 4.0 GiB \(raise it with ICECARVE_MEMORY_LIMIT"):
        gym.make("IceCarve-v2", preset="sph_air", block_size=(1.0, 1.0, 0.5), device=device)
    monkeypatch.setenv("ICECARVE_MEMORY_LIMIT", "0.0001")
    with pytest.raises(ValueError, match="limit of 0.0 GiB"):
        _small_env(device, "surface_flux")
    sim.set_memory_limit(1.0)  # wins over the environment variable
    try:
        _small_env(device, "surface_flux").reset(seed=0)
    finally:
        sim.set_memory_limit(None)
    with pytest.raises(ValueError, match="memory limit must be"):
        sim.set_memory_limit(-1.0)


def test_a_large_image_is_reduced_before_any_float_copy(tmp_path):
    """A 4000 x 3000 image for a 32 x 24 map is box-resized in its 8-bit form first (to 8 x 8 pixels a cell); the
    mask is that of the direct float box resize of the whole image within the 8-bit rounding (2e-3)."""
    from PIL import Image

    from icecarve_env.targets import make_target

    rng = np.random.default_rng(0)
    img = (rng.random((30, 40)) > 0.5).astype(np.uint8) * 255
    big = np.kron(img, np.ones((100, 100), dtype=np.uint8))  # 3000 x 4000 pixels
    Image.fromarray(big).save(tmp_path / "big.png")
    mask, _ = make_target(tmp_path / "big.png", (32, 24))
    direct = np.asarray(Image.fromarray(np.flipud(big).astype(np.float32) / 255.0).resize(
        (32, 24), Image.Resampling.BOX), dtype=np.float32)
    np.testing.assert_allclose(mask, np.clip(direct, 0.0, 1.0), atol=2e-3)


@pytest.mark.parametrize("argv, flag", [(["--episodes", "0"], "--episodes"), (["--n-emitters", "0"], "--n-emitters"),
                                        (["--planner-iterations", "-1"], "--planner-iterations"),
                                        (["--model", "missing.zip"], "--model"), (["--max-steps", "0"], "--max-steps"),
                                        (["--task", "horizon"], "--task")])
def test_evaluate_flags_are_checked_before_anything_is_built(argv, flag, capsys):
    from agents.evaluate import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and f"argument {flag}" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [(["--preset", "ultra"], "unknown preset"),
                                         (["--targets", "hexagram"], "argument --targets"),
                                         (["--params", 'env_kwargs={"blok": 1}'], "unknown env_kwargs")])
def test_train_task_is_checked_before_anything_is_written(argv, match, tmp_path):
    from agents.train import main

    with pytest.raises(SystemExit, match=match):
        main([*argv, "--log-dir", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()

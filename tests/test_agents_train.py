"""agents/train.py end to end in subprocesses with tiny budgets: outputs, resume, spawned envs, zoo-format configs."""

import csv
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import icecarve_env  # noqa: F401

REPO = Path(__file__).resolve().parents[1]
#: A tiny PPO run: 16-step episodes, 32-step rollouts, a checkpoint and an evaluation every 32 timesteps.
TINY = ["--horizon", "16", "--params", "n_steps=32", "batch_size=32", "n_epochs=1",
        "--checkpoint-freq", "32", "--eval-freq", "32", "--eval-episodes", "1"]


def _train(log_dir: Path, device: str, *extra: str) -> str:
    cmd = [sys.executable, "-m", "agents.train", "--log-dir", str(log_dir), "--sim-device", device, *TINY, *extra]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{' '.join(cmd)}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, device) -> Path:
    """A 64-timestep PPO run on one in-process env, with the random-policy comparison."""
    log_dir = tmp_path_factory.mktemp("ppo_tiny")
    _train(log_dir, device, "--timesteps", "64", "--n-envs", "1", "--compare-random")
    return log_dir


def test_train_end_to_end_writes_model_checkpoints_logs_and_plot(tiny_run):
    """A tiny run saves the final model, checkpoints, TensorBoard/eval/episode logs, final evaluation and plot."""
    from stable_baselines3 import PPO

    assert (tiny_run / "final_model.zip").is_file()
    assert {p.name for p in (tiny_run / "checkpoints").iterdir()} >= {"ppo_32_steps.zip", "ppo_64_steps.zip"}
    assert any((tiny_run / "tb").rglob("events.out.tfevents.*"))
    assert (tiny_run / "learning_curve.png").stat().st_size > 10_000
    assert (tiny_run / "eval" / "evaluations.npz").is_file()
    assert [int(r["timesteps"]) for r in _rows(tiny_run / "eval.csv")] == [32, 64]
    episodes = _rows(tiny_run / "episodes.csv")
    from icecarve_env.splits import TRAIN_TARGETS

    assert len(episodes) == 4 and all(r["target"] in TRAIN_TARGETS and 0 <= float(r["score"]) <= 1 for r in episodes)
    final = {r["policy"]: r for r in _rows(tiny_run / "final_eval.csv")}
    assert set(final) == {"ppo_deterministic", "ppo_stochastic", "random"}
    assert final["ppo_deterministic"]["timesteps"] == final["ppo_stochastic"]["timesteps"] == "64"
    model = PPO.load(tiny_run / "final_model.zip", device="cpu")
    assert model.num_timesteps == 64


def test_resume_continues_from_checkpoint(tiny_run, tmp_path, device):
    """--resume loads a checkpoint, keeps its timestep count and trains only what is left of --timesteps."""
    from stable_baselines3 import PPO

    stdout = _train(tmp_path, device, "--timesteps", "96", "--n-envs", "1", "--no-progress-bar",
                    "--resume", str(tiny_run / "checkpoints" / "ppo_64_steps.zip"))
    assert "at 64 timesteps" in stdout and "trained 32 timesteps" in stdout
    assert PPO.load(tmp_path / "final_model.zip", device="cpu").num_timesteps == 96
    assert (tmp_path / "checkpoints" / "ppo_96_steps.zip").is_file()
    assert [int(r["timesteps"]) for r in _rows(tmp_path / "eval.csv")] == [96]


def test_two_spawned_envs(tmp_path, device):
    """--n-envs 2 runs the envs in spawned subprocesses, each with its own Monitor log."""
    _train(tmp_path, device, "--timesteps", "64", "--n-envs", "2", "--no-progress-bar", "--params", "n_steps=16")
    assert {p.name for p in (tmp_path / "monitor").iterdir()} == {
        "train_0.monitor.csv", "train_1.monitor.csv", "eval_0.monitor.csv"}
    assert (tmp_path / "final_model.zip").is_file() and (tmp_path / "checkpoints" / "ppo_64_steps.zip").is_file()


def test_batched_training_envs(tmp_path, device):
    """--batched trains on gym.make_vec's batched env (one simulation of n worlds) through the SB3 adapter."""
    stdout = _train(tmp_path, device, "--timesteps", "64", "--n-envs", "4", "--batched", "--no-progress-bar",
                    "--horizon", "8", "--params", "n_steps=16", "batch_size=32")
    assert (tmp_path / "monitor" / "train_batched.monitor.csv").is_file()
    assert (tmp_path / "final_model.zip").is_file() and "4 env(s)" in stdout
    rows = _rows(tmp_path / "episodes.csv")
    assert len(rows) >= 4 and all(0.0 <= float(r["score"]) <= 1.0 for r in rows)  # episodes ended and were logged


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_hyperparams_are_zoo_format_and_cli_overrides_them(algo):
    """Each yml has a zoo-style IceCarve-v2 entry; CLI flags and --params override it."""
    from agents.train import algo_class, load_hyperparams, parse_args

    entry = yaml.safe_load((REPO / "agents" / "hyperparams" / f"{algo}.yml").read_text())["IceCarve-v2"]
    assert {"n_envs", "n_timesteps", "policy", "env_kwargs"} <= set(entry)
    gym.make("IceCarve-v2", **entry["env_kwargs"]).close()  # zoo passes env_kwargs to gym.make as they are
    run, kwargs = load_hyperparams(parse_args(["--algo", algo, "--targets", "circle", "ring", "--obs-mode", "flat",
                                               "--timesteps", "123", "--params", "gamma=0.9"]))
    assert run["targets"] == ["circle", "ring"] and run["n_timesteps"] == 123 and run["policy"] == "MlpPolicy"
    assert run["env_kwargs"]["obs_mode"] == "flat" and kwargs["gamma"] == 0.9
    assert set(kwargs) <= set(algo_class(algo).__init__.__code__.co_varnames)


def test_target_set_draws_from_the_list_reproducibly():
    """TargetSet picks each episode's target from the list, reproducibly from the reset seed."""
    from agents.train import TargetSet

    env = TargetSet(gym.make("IceCarve-v2", target="square", horizon=4), ["square", "circle", "line"])
    draws = []
    for _ in range(2):
        env.reset(seed=3)
        draws.append([env.reset()[1]["target"] for _ in range(12)])
    assert draws[0] == draws[1] and set(draws[0]) == {"shape:square", "shape:circle", "shape:line"}
    assert env.reset(options={"target": "ring"})[1]["target"] == "shape:ring"
    assert np.isfinite(env.step(env.action_space.sample())[1])
    env.close()


def test_rl_zoo3_trains_with_the_ppo_config(tmp_path):
    """The documented rl_zoo3 command trains on IceCarve-v2 with agents/hyperparams/ppo.yml (shrunk by -params)."""
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "IceCarve-v2", "--gym-packages",
           "icecarve_env", "--conf-file", "agents/hyperparams/ppo.yml", "-n", "16", "-f", str(tmp_path),
           "-params", "n_envs:1", "n_steps:16", "batch_size:16", "n_epochs:1"]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert (tmp_path / "ppo" / "IceCarve-v2_1" / "IceCarve-v2.zip").is_file()


def test_ctrl_c_saves_a_checkpoint_that_resumes_past_a_cut_off_log_row(tmp_path, device):
    """SIGINT during training: a one-line message, exit status 130, final_model.zip and a checkpoint that load; a
    resumed run from that checkpoint goes on although episodes.csv ends in a cut-off row (an interrupted append)."""
    import signal
    import time

    from stable_baselines3 import PPO

    cmd = [sys.executable, "-m", "agents.train", "--log-dir", str(tmp_path), "--sim-device", device, *TINY,
           "--timesteps", "100000", "--n-envs", "1", "--no-progress-bar"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while not (tmp_path / "checkpoints" / "ppo_64_steps.zip").exists():
            assert proc.poll() is None and time.time() < deadline, proc.communicate()[1][-3000:]
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    line = [x for x in out.splitlines() if x.startswith("interrupted at")]
    assert len(line) == 1 and "--resume" in line[0], out[-2000:]
    ckpt = Path(line[0].rsplit("--resume ", 1)[1])
    steps = PPO.load(ckpt, device="cpu").num_timesteps
    assert steps >= 64 and PPO.load(tmp_path / "final_model.zip", device="cpu").num_timesteps == steps
    with open(tmp_path / "episodes.csv", "a") as f:
        f.write(f"{steps - 1},0.5,16,0.")  # an append cut off mid-row
    stdout = _train(tmp_path, device, "--timesteps", str(steps + 32), "--n-envs", "1", "--no-progress-bar",
                    "--resume", str(ckpt))
    assert "trained 32 timesteps" in stdout and (tmp_path / "learning_curve.png").is_file()
    rows = _rows(tmp_path / "episodes.csv")
    assert all(r["target"] for r in rows)  # the cut-off row is gone


def test_a_first_ctrl_c_asks_training_to_stop_and_a_second_stops_it_at_once():
    """stop_on_interrupt: the first SIGINT sets the request (no KeyboardInterrupt inside whatever code it lands in,
    e.g. a model save), the second raises; the previous handler is back afterwards."""
    import os
    import signal
    import threading

    from agents.callbacks import StopOnInterrupt, stop_on_interrupt

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach only the main thread")
    before = signal.getsignal(signal.SIGINT)
    with stop_on_interrupt() as request:
        stop = StopOnInterrupt(request)
        assert stop._on_step()
        os.kill(os.getpid(), signal.SIGINT)
        assert request["asked"] and not stop._on_step()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before


def test_ppo_throughput_benchmark_trains_with_the_shipped_entry(device):
    """benchmarks.env_throughput --ppo builds PPO from agents/hyperparams/ppo.yml as agents.train reads it (the
    zoo's policy_kwargs expression evaluated: the CarveCNN extractor) and times real iterations."""
    from benchmarks.env_throughput import measure_ppo

    rate, rollout, update, dev = measure_ppo("column", 2, device, torch_threads=1)
    assert np.isfinite([rate, rollout, update]).all() and rate > 0 and rollout > 0 and update > 0
    assert dev == device

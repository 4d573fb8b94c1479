"""A real (non-editable) install: the wheel built from this checkout, installed into a fresh virtual environment
(``--system-site-packages`` for the dependencies, the wheel itself with ``--no-deps``, so it takes seconds), used
from outside the checkout: gym.make and a step, ``agents.train --help``, a one-iteration training and
``agents.evaluate`` on its model. Every test here runs editable otherwise, which hides missing package data."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: int = 600) -> str:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, f"{' '.join(map(str, cmd))}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    """(the venv's python, a working directory outside the checkout) with the wheel of this checkout installed."""
    root = tmp_path_factory.mktemp("install")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(root / "dist"),
          str(REPO)], cwd=root)
    wheel = next((root / "dist").glob("icecarve-*.whl"))
    _run([sys.executable, "-m", "venv", "--system-site-packages", str(root / "venv")], cwd=root)
    python = root / "venv" / "bin" / "python"
    _run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)], cwd=root)
    work = root / "work"
    work.mkdir()
    return python, work


def test_the_wheel_is_what_gets_imported(installed):
    python, work = installed
    where = _run([str(python), "-c", "import sim, icecarve_env, agents; print(sim.__file__, agents.__file__)"], work)
    assert str(REPO) not in where and "venv" in where, where


def test_the_installed_env_makes_and_steps(installed):
    python, work = installed
    code = ("import gymnasium as gym, numpy as np, icecarve_env\n"
            "env = gym.make('IceCarve-v2', preset='column', target='A', horizon=4)\n"
            "obs, info = env.reset(seed=0)\n"
            "obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
            "assert np.isfinite(r) and info['target'] == 'letter:A'\n"
            "from icecarve_env.splits import held_out_masks\n"
            "assert len(held_out_masks()) == 9\n"
            "print('ok')\n")
    assert _run([str(python), "-c", code], work).strip().endswith("ok")


def test_the_installed_agents_train_and_evaluate(installed):
    python, work = installed
    assert "--timesteps" in _run([str(python), "-m", "agents.train", "--help"], work)
    _run([str(python), "-m", "agents.train", "--timesteps", "32", "--n-envs", "1", "--horizon", "16", "--params",
          "n_steps=32", "batch_size=32", "n_epochs=1", "--eval-freq", "0", "--checkpoint-freq", "0",
          "--eval-episodes", "1", "--no-progress-bar", "--sim-device", "cpu", "--log-dir", "run"], work)
    assert (work / "run" / "final_model.zip").is_file() and (work / "run" / "final_model.json").is_file()
    _run([str(python), "-m", "agents.evaluate", "--model", "run/final_model.zip", "--targets", "A", "--episodes", "1",
          "--max-steps", "16", "--device", "cpu", "--quiet", "--out", "eval"], work)
    assert (work / "eval.csv").read_text().count("\n") >= 2

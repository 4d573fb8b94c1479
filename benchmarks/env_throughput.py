"""Env-steps per second of IceCarve-v2 per preset and batch size on the current device (not a timed test).

``n_envs = 1`` is one ``gym.make("IceCarve-v2")`` env; larger N is the batched ``IceCarveVectorEnv`` (N worlds
in one simulation, one set of Warp launches per step), where one batched step counts as N env steps. Random
actions, autoreset included; the first steps (kernel compilation, CUDA graph capture) are not timed.

Writes benchmarks/results/env_throughput.csv (format in docs/design.md: preset, n_envs, device, machine,
env_steps_per_s, date), replacing rows of the same (preset, n_envs, machine, device), and
env_host_time.csv: of the same timed steps, the wall time per (batched) step, the part spent inside
``Simulation.step`` (the simulation, and on CUDA the wait for the device and the one read-back) and the rest,
the env's own host work (actions, rewards, observations, infos, autoreset), which no GPU makes faster.

    python -m benchmarks.env_throughput --presets surface_flux paper --n-envs 1 16 64 256 --device cuda:0

``--repeats K`` measures every point once per round, K rounds, and writes each point's median (on a machine whose
speed drifts, the rounds slow every point alike and the ratios between points measured in one run hold).

``--ppo`` measures instead PPO's training samples per second (stable-baselines3, agents/hyperparams/ppo.yml's entry
as ``agents.train`` reads it at the given preset, the batched env through agents.vecenv.SB3VecEnv, torch on the CPU
with ``--torch-threads`` threads, default torch's own): collecting a rollout of n_steps per world and the n_epochs
of updates on it, after one untimed iteration. Writes ppo_throughput.csv (preset, n_envs, device, machine,
torch_threads, samples_per_s, rollout_s, update_s, date), a row per torch thread count.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import itertools
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401
from agents.files import replacing
from icecarve_env.vector import IceCarveVectorEnv

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["preset", "n_envs", "device", "machine", "env_steps_per_s", "date"]
HOST_FIELDS = ["preset", "n_envs", "device", "machine", "ms_per_step", "ms_in_simulation", "ms_env_host", "date"]


def measure(preset: str, n_envs: int, steps: int, max_seconds: float, device: str | None,
            sort_interval: int | None = None, **task) -> tuple[float, str, int, float, float]:
    """(env steps per second, device, particles, ms per batched step, of it ms inside Simulation.step) driving
    ``n_envs`` envs with random actions; ``sort_interval`` (None: the simulation's default) sets
    Simulation.sort_interval before the first step."""
    if n_envs == 1:
        env = gym.make("IceCarve-v2", preset=preset, target="random", device=device, **task)
        env.reset(seed=0)
        env.action_space.seed(0)
        sim = env.unwrapped.sim

        def step():
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
    else:
        env = IceCarveVectorEnv(n_envs, preset=preset, target="random", device=device, **task)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        sim = env.sim

        def step():
            env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))  # autoresets inside
    if sort_interval is not None:
        sim.sort_interval = sort_interval
    for _ in range(2):  # compile (eager), then capture and replay the graphs (CUDA)
        step()
    in_sim = [0.0]
    sim_step = sim.step

    def timed_sim_step(duration):  # the env calls it once per step; two clock reads are all this adds
        t = time.perf_counter()
        try:
            return sim_step(duration)
        finally:
            in_sim[0] += time.perf_counter() - t

    sim.step = timed_sim_step
    t0 = time.perf_counter()
    done = 0
    while done < steps and (done == 0 or time.perf_counter() - t0 < max_seconds):
        step()
        done += 1
    wall = time.perf_counter() - t0
    out = (done * n_envs / wall, sim.device, sim.n_particles, 1e3 * wall / done, 1e3 * in_sim[0] / done)
    env.close()
    return out


PPO_FIELDS = ["preset", "n_envs", "device", "machine", "torch_threads", "samples_per_s", "rollout_s", "update_s",
              "date"]


def measure_ppo(preset: str, n_envs: int, device: str | None, torch_threads: int) -> tuple[float, float, float, str]:
    """(training samples per second, seconds collecting one rollout, seconds updating on it, device) with torch on
    ``torch_threads`` CPU threads."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.train import load_hyperparams, parse_args
    from agents.vecenv import SB3VecEnv

    torch.set_num_threads(torch_threads)
    # the shipped entry as agents.train reads it (policy_kwargs evaluated, the features extractor imported), at
    # this preset, with its env_kwargs (horizon, targets)
    run, kw = load_hyperparams(parse_args(["--algo", "ppo", "--preset", preset]))
    targets = run["targets"]
    env = IceCarveVectorEnv(n_envs, target=targets[0] if len(targets) == 1 else targets, device=device,
                            **run["env_kwargs"])
    dev = env.sim.device
    venv = SB3VecEnv(env)
    marks = []

    class Clock(BaseCallback):  # rollout start / end times
        def _on_rollout_start(self):
            marks.append(("start", time.perf_counter()))

        def _on_rollout_end(self):
            marks.append(("end", time.perf_counter()))

        def _on_step(self):
            return True

    model = PPO(run["policy"], venv, seed=0, device="cpu", verbose=0, **kw)
    per_iter = kw["n_steps"] * n_envs
    t0 = time.perf_counter()
    model.learn(total_timesteps=3 * per_iter, callback=Clock())
    t1 = time.perf_counter()
    starts = [t for k, t in marks if k == "start"]
    ends = [t for k, t in marks if k == "end"]
    # iterations 2 and 3 (the first compiles kernels): rollout = end - start, update = next start - end
    rollout = (ends[1] - starts[1] + ends[2] - starts[2]) / 2
    update = ((starts[2] - ends[1]) + (t1 - ends[2])) / 2
    venv.close()
    del t0
    return per_iter / (rollout + update), rollout, update, dev


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.env_throughput", description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["surface_flux"])
    ap.add_argument("--n-envs", nargs="+", type=int, default=[1])
    ap.add_argument("--steps", type=int, default=100, help="timed (batched) steps per point")
    ap.add_argument("--max-seconds", type=float, default=60.0, help="stop timing a point after this long")
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--sort-interval", type=int, nargs="+", default=[None],
                    help="Simulation.sort_interval values to measure in turn (default: the simulation's own); a "
                         "value other than the default is recorded as preset '<preset>_sortN'")
    ap.add_argument("--repeats", type=int, default=1,
                    help="rounds over all points; each point's median over the rounds is written")
    ap.add_argument("--ppo", action="store_true", help="measure PPO training samples/s instead (ppo_throughput.csv)")
    ap.add_argument("--torch-threads", type=int, nargs="+", default=[None],
                    help="--ppo: torch's CPU threads, each measured in turn (default: torch's own, as agents.train "
                         "trains)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.ppo:
        ppo_path = Path(args.out) / "ppo_throughput.csv"
        import torch

        default_threads = torch.get_num_threads()
        for preset, n, threads in itertools.product(args.presets, args.n_envs, args.torch_threads):
            threads = default_threads if threads is None else threads
            rate, rollout, update, dev = measure_ppo(preset, n, args.device, threads)
            print(f"{preset:20s} N={n:4d} PPO {rate:9.1f} samples/s on {dev} ({args.machine}, {threads} torch "
                  f"thread(s)): rollout {rollout:.2f} s, update {update:.2f} s per iteration", flush=True)
            merge(ppo_path, PPO_FIELDS, dict(preset=preset, n_envs=n, device=dev, machine=args.machine,
                                             torch_threads=threads, samples_per_s=f"{rate:.1f}",
                                             rollout_s=f"{rollout:.3f}", update_s=f"{update:.3f}",
                                             date=dt.date.today().isoformat()), key=PPO_KEY)
        print(f"wrote {ppo_path}")
        return
    path = Path(args.out) / "env_throughput.csv"
    host_path = Path(args.out) / "env_host_time.csv"
    path.parent.mkdir(parents=True, exist_ok=True)

    # the sort variants of a point run back to back, so that they share the card's state; with --repeats every
    # point is measured once per round, so that a machine whose speed drifts slows all points alike, and the
    # median of its rounds is written after each round
    runs: dict[tuple, list] = {}
    for rnd in range(args.repeats):
        for base, n, sort in itertools.product(args.presets, args.n_envs, args.sort_interval):
            preset = base if sort is None else f"{base}_sort{sort}"
            try:
                rate, dev, particles, ms, ms_sim = measure(base, n, args.steps, args.max_seconds, args.device, sort)
            except Exception as exc:  # e.g. out of device memory at the largest batch: report, go on
                print(f"{preset:20s} N={n:4d} failed: {type(exc).__name__}: {exc}", flush=True)
                continue
            print(f"{preset:20s} N={n:4d} {rate:10.1f} env-steps/s on {dev} ({args.machine}, {particles} "
                  f"particles); {ms:.3f} ms per step, {ms - ms_sim:.3f} ms of it outside Simulation.step"
                  + (f" (round {rnd + 1} of {args.repeats})" if args.repeats > 1 else ""), flush=True)
            got = runs.setdefault((preset, n, dev), [])
            got.append((rate, ms, ms_sim))
            rate, ms, ms_sim = (float(np.median([g[i] for g in got])) for i in range(3))
            date = dt.date.today().isoformat()
            merge(path, FIELDS, dict(preset=preset, n_envs=n, device=dev, machine=args.machine,
                                     env_steps_per_s=f"{rate:.2f}", date=date))
            merge(host_path, HOST_FIELDS, dict(preset=preset, n_envs=n, device=dev, machine=args.machine,
                                               ms_per_step=f"{ms:.4f}", ms_in_simulation=f"{ms_sim:.4f}",
                                               ms_env_host=f"{ms - ms_sim:.4f}", date=date))
    print(f"wrote {path} and {host_path}")


#: what a row of env_throughput.csv / env_host_time.csv is of; a ppo_throughput.csv row is also of its torch threads
KEY = ("preset", "n_envs", "machine", "device")
PPO_KEY = KEY + ("torch_threads",)


def merge(path: Path, fields: list[str], row: dict, key: tuple[str, ...] = KEY) -> None:
    """Write ``row`` into the CSV at ``path``, replacing a row of the same ``key`` fields; merged and written after
    every point, so a run cut short keeps what it measured."""
    old = []
    if path.exists():
        with path.open() as f:
            old = [r for r in csv.DictReader(f) if tuple(str(r[k]) for k in key) != tuple(str(row[k]) for k in key)]
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(old + [row])


if __name__ == "__main__":
    main()

"""Env-steps per second of IceCarve-v0 per preset on the current device (not a timed test).

Writes benchmarks/results/env_throughput.csv (format in DESIGN.md: preset, n_envs, device, machine,
env_steps_per_s, date), appending to rows of other machines and replacing rows of this one.

    python benchmarks/env_throughput.py [--presets surface_flux ...] [--steps 100] [--device cpu] [--machine cpu-2core]
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
from pathlib import Path

import gymnasium as gym

import icecarve_env  # noqa: F401

RESULTS = Path(__file__).resolve().parent / "results" / "env_throughput.csv"
FIELDS = ["preset", "n_envs", "device", "machine", "env_steps_per_s", "date"]


def measure(preset: str, steps: int, device: str | None, **task) -> tuple[float, str]:
    """Env steps per second of one env driven by random actions (after a warm-up that compiles kernels)."""
    env = gym.make("IceCarve-v0", preset=preset, target="random", device=device, **task)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(3):
        env.step(env.action_space.sample())
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done += 1
        if term or trunc:
            env.reset()
    rate = done / (time.perf_counter() - t0)
    dev = env.unwrapped.sim.device
    env.close()
    return rate, dev


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["surface_flux"])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    args = ap.parse_args()

    rows = []
    for preset in args.presets:
        rate, dev = measure(preset, args.steps, args.device)
        print(f"{preset:22s} {rate:8.2f} env-steps/s on {dev} ({args.machine})")
        rows.append(dict(preset=preset, n_envs=1, device=dev, machine=args.machine,
                         env_steps_per_s=f"{rate:.2f}", date=dt.date.today().isoformat()))
    old = []
    if RESULTS.exists():
        with RESULTS.open() as f:
            keys = {(r["preset"], r["machine"], r["device"]) for r in rows}
            old = [r for r in csv.DictReader(f) if (r["preset"], r["machine"], r["device"]) not in keys]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with RESULTS.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(old + rows)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()

"""The surface-flux env step on CUDA with each of its GPU paths switched off, alternating (not a timed test).

Per batch size N (the batched ``IceCarveVectorEnv`` at ``surface_flux``, random actions after three untimed steps):
the defaults, ``Solver.static_geometry`` off (each listed pair's geometry computed every substep), the fused
surface-flux pass off (heat and surface flux as two kernels, stored geometry off with it), and CUDA graphs off
(``Simulation.use_graph``: every substep launched from Python); the four in turn, ``--repeats`` times. Writes
benchmarks/results/gpu_paths.csv (n_envs, repeat, variant, ms_per_step, machine, date).

    python -m benchmarks.gpu_paths --device cuda:0
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
from pathlib import Path

import numpy as np

import icecarve_env  # noqa: F401
from agents.files import replacing
from icecarve_env.vector import IceCarveVectorEnv

RESULTS = Path(__file__).resolve().parent / "results"
VARIANTS = ("default", "no_static_geometry", "unfused", "no_graph")
FIELDS = ["n_envs", "repeat", "variant", "ms_per_step", "machine", "date"]


def measure(n: int, variant: str, steps: int, device: str) -> float:
    """ms per batched step of ``n`` worlds with ``variant`` (VARIANTS)."""
    env = IceCarveVectorEnv(n, preset="surface_flux", target="random", device=device)
    env.reset(seed=0)
    s = env.sim
    if variant in ("no_static_geometry", "unfused"):
        s.solver.static_geometry = False
    if variant == "unfused":
        s.solver.fused_surface_flux = False
    if variant == "no_graph":
        s.use_graph = False
    a = np.random.default_rng(0).uniform(-1, 1, (steps + 3,) + env.action_space.shape).astype(np.float32)
    for k in range(3):  # kernels compiled, graphs captured
        env.step(a[k])
    t = time.perf_counter()
    for k in range(steps):
        env.step(a[3 + k])
    ms = (time.perf_counter() - t) / steps * 1e3
    env.close()
    return ms


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gpu_paths", description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--n-envs", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", "gpu"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    date = dt.date.today().isoformat()
    rows = []
    for n in args.n_envs:
        for rep in range(args.repeats):
            for v in VARIANTS:
                ms = measure(n, v, args.steps, args.device)
                rows.append(dict(n_envs=n, repeat=rep, variant=v, ms_per_step=f"{ms:.3f}", machine=args.machine,
                                 date=date))
                print(f"N={n} repeat {rep} {v:20s} {ms:.3f} ms/step", flush=True)
    with replacing(Path(args.out) / "gpu_paths.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()

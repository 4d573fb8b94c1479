"""The gradient planner against the tracer on the held-out targets (agents/planner.py; not a timed test).

For every held-out target (icecarve_env.splits) and seed: the tracer's episode and the planner's from the trace
start and (first seeds) from the raster start, planned at the ``column`` level and executed open loop there and at
``surface_flux`` (the same target and emitter start, so the same episode as far as the levels agree); and, from
the trace start (first seeds), two emitters over half the horizon. Episodes run their whole horizon
(``score_threshold`` 1: the default task ends an episode once its score reaches 0.9, which would cap the
comparison), sized to the target (``horizon="auto"``).

Writes ``benchmarks/results/planner.csv`` (one row per target, seed, policy, level: score, heat, planning time)
and ``planner.md`` (means over targets and seeds). Jobs (a target and a seed each) run in worker processes.

    python -m benchmarks.planner --seeds 0 1 2 --jobs 2
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from agents.files import replacing, write_text

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["target", "seed", "policy", "n_emitters", "level", "steps", "score", "heat_j", "init_score", "plan_s",
          "iterations", "machine", "date"]
TASK = dict(horizon="auto", score_threshold=1.0)


def _env(preset: str, target, n_emitters: int = 1, **kw):
    from icecarve_env.env import IceCarveEnv

    return IceCarveEnv(preset=preset, target=target, n_emitters=n_emitters, device="cpu", **{**TASK, **kw})


def _run(env, seed: int, actions) -> dict:
    from agents.planner import execute

    env.reset(seed=seed)
    info = execute(env, actions)
    return dict(steps=info["steps"], score=info["score"], heat_j=info["heat_injected"])


def job(name: str, mask: np.ndarray, seed: int, iterations: int, raster_iterations: int, two_iterations: int,
        raster: bool, two: bool) -> list[dict]:
    """Rows of one target and seed (see the module docstring); ``raster`` and ``two`` add the raster start and
    the two-emitter case."""
    from agents.planner import initial_actions, plan

    col, sf = _env("column", mask), _env("surface_flux", mask)
    rows = []
    col.reset(seed=seed)
    trace = initial_actions(col, "trace")
    for level, env in (("column", col), ("surface_flux", sf)):
        rows.append(dict(policy="trace", level=level, n_emitters=1, **_run(env, seed, trace)))
    for init, its in (("trace", iterations),) + ((("raster", raster_iterations),) if raster else ()):
        col.reset(seed=seed)
        p = plan(col, init=init, iterations=its, progress=False)
        extra = dict(policy=f"planner:{init}", n_emitters=1, init_score=p.init_score, plan_s=p.wall_s,
                     iterations=its)
        for level, env in (("column", col), ("surface_flux", sf)):
            rows.append(dict(level=level, **extra, **_run(env, seed, p.actions)))
    if two:  # two emitters over half the horizon, from the trace start
        half = -(-col.episode_horizon // 2)
        env2 = _env("column", mask, n_emitters=2, horizon=half)
        env2.reset(seed=seed)
        p = plan(env2, init="trace", iterations=two_iterations, progress=False)
        rows.append(dict(policy="planner:trace", level="column", n_emitters=2, init_score=p.init_score,
                         plan_s=p.wall_s, iterations=two_iterations, **_run(env2, seed, p.actions)))
    for r in rows:
        r.update(target=name.split(":", 1)[1], seed=seed)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Mean score, heat and planning time per (policy, emitters, level) over all targets and seeds."""
    keys = list(dict.fromkeys((r["policy"], int(r["n_emitters"]), r["level"]) for r in rows))
    out = []
    for policy, ne, level in keys:
        rs = [r for r in rows if (r["policy"], int(r["n_emitters"]), r["level"]) == (policy, ne, level)]
        plan_s = [float(r["plan_s"]) for r in rs if r.get("plan_s") not in (None, "")]
        out.append(dict(policy=policy, n_emitters=ne, level=level, episodes=len(rs),
                        score=float(np.mean([float(r["score"]) for r in rs])),
                        heat_j=float(np.mean([float(r["heat_j"]) for r in rs])),
                        plan_s=float(np.mean(plan_s)) if plan_s else None))
    return out


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()}, {os.cpu_count()} vCPU"
    except OSError:
        pass
    return platform.processor() or "cpu"


def main(argv=None) -> None:
    from icecarve_env.splits import held_out_masks

    ap = argparse.ArgumentParser(prog="python -m benchmarks.planner", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--targets", nargs="+", default=None, help="held-out target names (default: all of them)")
    ap.add_argument("--iterations", type=int, default=30, help="Adam iterations from the trace start")
    ap.add_argument("--raster-iterations", type=int, default=60, help="Adam iterations from the raster start")
    ap.add_argument("--two-emitter-iterations", type=int, default=60,
                    help="Adam iterations of the two-emitter case (default: as many simulated steps as the one "
                         "emitter's: its episodes are half as long)")
    ap.add_argument("--raster-seeds", type=int, default=3, help="run the raster start for the first this many seeds")
    ap.add_argument("--two-emitter-seeds", type=int, default=1,
                    help="run the two-emitter case for the first this many seeds")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    masks = held_out_masks()
    names = [n for n in masks if args.targets is None or n.split(":", 1)[1] in args.targets]
    work = [(n, masks[n], s, args.iterations, args.raster_iterations, args.two_emitter_iterations,
             k < args.raster_seeds, k < args.two_emitter_seeds) for k, s in enumerate(args.seeds) for n in names]
    t0 = time.perf_counter()
    rows: list[dict] = []
    date = dt.date.today().isoformat()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.jobs) as pool:
        for got in pool.map(job, *zip(*work, strict=True)):
            for r in got:
                r.update(machine=args.machine, date=date)
            rows += got
            print(f"{got[0]['target']} seed {got[0]['seed']}: " + ", ".join(
                f"{r['policy']}/{r['n_emitters']}/{r['level']} {r['score']:.3f}" for r in got), flush=True)
            # after every job, atomically: a run cut off keeps the rows of the jobs it finished
            with replacing(out / "planner.csv") as tmp, open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, FIELDS)
                w.writeheader()
                w.writerows({k: r.get(k, "") for k in FIELDS} for r in rows)
    wall = time.perf_counter() - t0
    lines = [f"# The gradient planner on the held-out targets ({args.machine}, {_cpu()}, {date})", "",
             f"`python -m benchmarks.planner --seeds {' '.join(map(str, args.seeds))} --iterations {args.iterations} "
             f"--raster-iterations {args.raster_iterations} --two-emitter-iterations {args.two_emitter_iterations} "
             f"--raster-seeds {args.raster_seeds} --two-emitter-seeds {args.two_emitter_seeds} --jobs {args.jobs}`: "
             f"{len(names)} targets x {len(args.seeds)} seeds (the raster start and two emitters for the first "
             f"{args.raster_seeds} and {args.two_emitter_seeds}), {wall / 60:.0f} min in all. Means over targets "
             f"and seeds; per episode in [planner.csv](planner.csv).", "",
             "| policy | emitters | level | episodes | score | heat [J] | planning [s] |",
             "|---|---|---|---|---|---|---|"]
    for s in summary(rows):
        plan_s = "" if s["plan_s"] is None else f"{s['plan_s']:.0f}"
        lines.append(f"| {s['policy']} | {s['n_emitters']} | {s['level']} | {s['episodes']} | {s['score']:.3f} | "
                     f"{s['heat_j']:.1f} | {plan_s} |")
    write_text(out / "planner.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

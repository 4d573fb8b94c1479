"""Speed versus accuracy: the same carving task at every level of the preset ladder.

Runs IceCarve-v2 with one target and one scripted action sequence (the emitter traces the target's stroke
at a fixed pace, full power) at each level and reports, per level: particle count, seconds per env step and
per simulated second, and the error of the final carved-depth map against the finest level (mean
|d - d_ref| / target depth over the map), plus the level's own score and IoU.

Results: benchmarks/results/speed_accuracy.csv (docs/design.md's format), a Markdown table and a Pareto plot
(error vs cost). The reference map is saved with its config (speed_accuracy_reference.npz) so a CPU run can
compare against a reference computed once on a GPU.

    python -m benchmarks.speed_accuracy --levels surface_flux sph_air sph_air_convection paper reference \
        --device cuda:0 --machine H100-80GB
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401
from agents.files import replacing, write_text

RESULTS = Path(__file__).resolve().parent / "results"
LADDER = ["column", "surface_flux", "sph_air", "sph_air_convection", "paper", "reference"]
FIELDS = ["level", "particles", "device", "machine", "s_per_env_step", "s_per_sim_second",
          "depth_error_vs_reference", "score", "iou", "steps", "date", "melted_g", "heat_kj"]
#: The task: small enough that the finest level can run on one CPU core (its cost is in speed_accuracy.csv), so the
#: reference does not depend on a GPU being available. Every level observes and is scored on the same 8 x 8 maps
#: (one cell per 5 mm column), so scores compare across spacings.
TASK = dict(target="line", block_size=(0.04, 0.04, 0.01), target_min_stroke=0.01, horizon=10_000,
            map_resolution=8)


def scripted_actions(steps: int) -> np.ndarray:
    """Trace along +x at a fixed slow pace with full power: the same sequence for every level."""
    a = np.zeros((steps, 3), dtype=np.float32)
    a[:, 0] = 0.15
    a[:, 2] = 1.0
    return a


def parse_level(level: str) -> tuple[str, dict]:
    """``"preset"`` or ``"preset:key=value,..."`` (e.g. ``surface_flux:jet_heat_scale=0.5``) -> (preset, kwargs)."""
    preset, _, rest = level.partition(":")
    kw = {}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        kw[k] = float(v)
    return preset, kw


def run_level(level: str, steps: int, device: str | None) -> dict:
    preset, extra = parse_level(level)
    env = gym.make("IceCarve-v2", preset=preset, device=device, **TASK, **extra)
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    # Start the emitter at the line's left end, centred in y (same for every level).
    ys, xs = np.nonzero(obs["target"][0] > 0.5)
    cfg = u.cfg
    lo = np.array(u._block_lo[:2])
    cell = np.array(cfg.block_size[:2]) / np.array(cfg.resolution)
    u._emitter_xy[0] = lo + (np.array([xs.min(), ys.mean()]) + 0.5) * cell
    actions = scripted_actions(steps)
    env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))  # compile kernels outside the timing
    t0 = time.perf_counter()
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        if info["unstable"]:
            raise RuntimeError(f"level {level} became unstable")
    wall = time.perf_counter() - t0
    out = dict(level=level, particles=u.sim.n_particles, device=u.sim.device, wall=wall, steps=steps,
               s_per_env_step=wall / steps, s_per_sim_second=wall / (steps * cfg.step_duration),
               score=info["score"], iou=info["iou"], melted_g=1e3 * info["melted_mass"],
               heat_kj=1e-3 * info["heat_injected"], depth=u._carved.copy(), resolution=cfg.resolution,
               target_depth=cfg.target_depth)
    env.close()
    return out


def resample(depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Block-average or repeat a depth map onto another grid over the same face (integer ratios)."""
    if depth.shape == shape:
        return depth
    fy, fx = depth.shape[0] / shape[0], depth.shape[1] / shape[1]
    if fy >= 1 and fx >= 1:
        return depth.reshape(shape[0], int(fy), shape[1], int(fx)).mean(axis=(1, 3))
    return np.kron(depth, np.ones((int(round(1 / fy)), int(round(1 / fx)))))


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.speed_accuracy", description=__doc__.splitlines()[0])
    ap.add_argument("--levels", nargs="+", default=LADDER)
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--table-only", action="store_true",
                    help="rebuild CSV, table and plot from the saved level runs (speed_accuracy_runs/) only")
    ap.add_argument("--reference-level", default="reference",
                    help="level the others are compared with (a smoke test may use a cheap one)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ref_file = out / "speed_accuracy_reference.npz"

    runs_dir = out / "speed_accuracy_runs"
    runs_dir.mkdir(exist_ok=True)
    runs = []
    for lv in args.levels:
        if args.table_only:
            break
        r = run_level(lv, args.steps, args.device)
        runs.append(r)
        # saved and printed as each level finishes, so a run cut short keeps what it measured
        safe = lv.replace(":", "+").replace("=", "-")  # file names portable to every OS
        with replacing(runs_dir / f"{safe}__{args.machine}__{r['device'].replace(':', '')}.npz", ".npz") as tmp:
            np.savez(tmp, **{k: np.asarray(v) for k, v in r.items()})
        if lv == "reference":
            with replacing(ref_file, ".npz") as tmp:
                np.savez(tmp, depth=r["depth"], steps=r["steps"], task=json.dumps({**TASK, "steps": r["steps"]}))
        print(f"{r['level']:20s} {r['particles']:8d} particles  {r['s_per_env_step']:.4f} s/step  "
              f"score {r['score']:.3f}  IoU {r['iou']:.3f}  melted {r['melted_g']:.3f} g  "
              f"emitter heat {r['heat_kj']:.3f} kJ", flush=True)
    if args.table_only:  # rebuild the table from every saved level run (all machines)
        for f in sorted(runs_dir.glob("*.npz")):
            z = np.load(f)
            r = {k: z[k].item() if z[k].ndim == 0 else z[k] for k in z.files}
            r["machine"] = f.stem.split("__")[1]
            runs.append(r)
    ref = next((r for r in runs if r["level"] == args.reference_level), None)
    if ref is not None:
        ref_depth = ref["depth"]
    elif ref_file.exists():
        z = np.load(ref_file)
        if int(z["steps"]) != args.steps:
            raise SystemExit(f"reference was computed for {int(z['steps'])} steps; run with --steps {int(z['steps'])}")
        ref_depth = z["depth"]
    else:
        raise SystemExit("no reference: include the 'reference' level once (on a GPU) to create it")

    today = dt.date.today().isoformat()
    rows = []
    for r in runs:
        d = resample(r["depth"], ref_depth.shape)
        err = float(np.abs(d - ref_depth).mean() / r["target_depth"])
        rows.append(dict(level=r["level"], particles=r["particles"], device=r["device"],
                         machine=r.get("machine", args.machine),
                         s_per_env_step=f"{r['s_per_env_step']:.5f}", s_per_sim_second=f"{r['s_per_sim_second']:.5f}",
                         depth_error_vs_reference=f"{err:.4f}", score=f"{r['score']:.4f}", iou=f"{r['iou']:.4f}",
                         steps=r["steps"], date=today, melted_g=f"{r['melted_g']:.4f}",
                         heat_kj=f"{r['heat_kj']:.4f}"))
    csv_path = out / "speed_accuracy.csv"
    old = []
    if csv_path.exists():
        with csv_path.open() as f:
            keys = {(r["level"], r["machine"], str(r["device"])) for r in rows}
            old = [{k: r.get(k, "") for k in FIELDS} for r in csv.DictReader(f)
                   if (r["level"], r["machine"], r["device"]) not in keys]
    with replacing(csv_path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(old + rows)
    all_rows = old + rows
    md = ["| level | particles | device | machine | s / env step | s / sim s | depth error vs ref | score | IoU | "
          "melted [g] | emitter heat [kJ] |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['level']} | {r['particles']} | {r['device']} | {r['machine']} | {r['s_per_env_step']} | "
           f"{r['s_per_sim_second']} | {r['depth_error_vs_reference']} | {r['score']} | {r['iou']} | "
           f"{r.get('melted_g') or ''} | {r.get('heat_kj') or ''} |" for r in all_rows]
    write_text(out / "speed_accuracy.md", "\n".join(md) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        for machine in sorted({r["machine"] for r in all_rows}):
            sel = [r for r in all_rows if r["machine"] == machine]
            xs = [float(r["s_per_sim_second"]) for r in sel]
            ys = [float(r["depth_error_vs_reference"]) for r in sel]
            ax.scatter(xs, ys, label=machine)
            for r, x, y in zip(sel, xs, ys, strict=True):
                ax.annotate(r["level"], (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("wall seconds per simulated second")
        ax.set_ylabel("carved-depth error vs reference\n(mean |d - d_ref| / target depth)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        with replacing(out / "speed_accuracy.png", ".png") as tmp:
            fig.savefig(tmp, dpi=120)
    except ImportError:
        print("matplotlib not installed: no plot")
    print(f"wrote {csv_path}")


if __name__ == "__main__":
    main()

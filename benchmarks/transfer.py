"""Train cheap, check accurate: the scripted ``trace`` policy on one letter at every level of the ladder.

The same task (a letter on a small block, so the SPH levels run on one CPU core) and the same closed-loop policy
(agents.baselines.TracePolicy, which reads the depth map and moves on when a stop is carved) at each level; per
level the score, IoU, melted mass, episode length and cost. A policy tuned at the surface-flux level is worth
what it scores at the accurate ones: this is the table that says how much.

Results: benchmarks/results/transfer.{csv,md}.

    python -m benchmarks.transfer --levels surface_flux sph_air sph_air_convection paper reference
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
from pathlib import Path

from agents.evaluate import evaluate
from agents.files import replacing, write_text

RESULTS = Path(__file__).resolve().parent / "results"
#: The task: a 4 x 4 x 1 cm block, strokes 1 cm wide, observed on 8 x 8 maps at every level (one cell per 5 mm
#: column; the 2.5 mm reference averages four): a policy sees the same observation space at every level.
TASK = dict(block_size=(0.04, 0.04, 0.01), target_min_stroke=0.01, map_resolution=8)
FIELDS = ["level", "target", "score", "iou", "depth_error_mm", "off_target_mm", "energy_kj", "steps", "wall_s",
          "s_per_env_step"]


def run(level: str, target: str, device: str | None, max_steps: int) -> dict:
    """One seeded trace episode at ``level``."""
    t0 = time.perf_counter()
    rows = evaluate(["trace"], [target], episodes=1, seed=0, preset=level, device=device, max_steps=max_steps,
                    env_kwargs=TASK)
    r = rows[0]
    wall = time.perf_counter() - t0
    return dict(level=level, target=target, score=r["score"], iou=r["iou"], depth_error_mm=r["depth_error_mm"],
                off_target_mm=r["off_target_mm"], energy_kj=r["energy_kj"], steps=r["steps"], wall_s=wall,
                s_per_env_step=r["wall_s"] / max(1, r["steps"]))


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.transfer", description=__doc__.splitlines()[0])
    ap.add_argument("--levels", nargs="+", default=["surface_flux", "sph_air", "sph_air_convection", "paper"])
    ap.add_argument("--target", default="L")
    ap.add_argument("--max-steps", type=int, default=40)
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--name", default="transfer", help="results file stem")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    today = dt.date.today().isoformat()
    for lv in args.levels:
        r = run(lv, args.target, args.device, args.max_steps)
        rows.append(r)
        print(r, flush=True)
        # written after every level, so a run cut short keeps what it measured
        with replacing(out / f"{args.name}.csv") as tmp, open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS + ["machine", "date"])
            w.writeheader()
            for x in rows:
                w.writerow({**{k: (f"{x[k]:.5g}" if isinstance(x[k], float) else x[k]) for k in FIELDS},
                            "machine": args.machine, "date": today})
    md = [f"Scripted trace policy on the letter {args.target!r}, 4 x 4 x 1 cm block, strokes 1 cm wide, at most "
          f"{args.max_steps} steps ({args.machine}, {today}).", "",
          "| level | score | IoU | depth error [mm] | off-target [mm] | emitter heat [kJ] | steps | s / env step |",
          "|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['level']} | {r['score']:.3f} | {r['iou']:.3f} | {r['depth_error_mm']:.2f} | "
           f"{r['off_target_mm']:.2f} | {r['energy_kj']:.3f} | {r['steps']} | {r['s_per_env_step']:.3f} |"
           for r in rows]
    write_text(out / f"{args.name}.md", "\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()

"""A still emitter at full power: the jets' heat into the ice and the melted mass against time at the column and
surface-flux levels, over the default block at 5 and 2.5 mm and over a block of half its width (8 x 8 x 2 cm, the
emitter over its centre) at 5, 2.5 and 1.25 mm (not a timed test).

The two levels part once the pit is a cell or two wide; the half-width block, where 1.25 mm is affordable, shows
which level converges toward which as the spacing shrinks, and the column level's agreement test
(tests/test_column.py) compares it with the finest surface-flux run of it. Writes
benchmarks/results/column_still.csv and column_still.md.

    python -m benchmarks.column_still
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
from pathlib import Path

from tqdm import tqdm

import icecarve_env  # noqa: F401
from agents.files import replacing, write_text
from benchmarks.column_reference import HALF_BLOCK, still_episode

RESULTS = Path(__file__).resolve().parent / "results"
STEPS = 60
REPORT = (5, 10, 15, 30, 60)
#: the default block from the column reference's seeded reset (None), and the half-width block (HALF_BLOCK)
BLOCKS = {"default": None, "half": HALF_BLOCK}
RUNS = tuple((block, preset, dx) for block, spacings in (("default", (0.005, 0.0025)),
                                                       ("half", (0.005, 0.0025, 0.00125)))
             for preset in ("column", "surface_flux") for dx in spacings)


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.column_still", description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    out = Path(args.out)
    date = dt.date.today().isoformat()
    runs = {}
    for r in tqdm(RUNS, desc="still-emitter runs"):
        block, preset, dx = r
        runs[r] = still_episode(preset, args.device, dx, BLOCKS[block])[:2]
    with replacing(out / "column_still.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["block", "level", "spacing_mm", "step", "heat_j", "melted_g", "heat_vs_column_5mm", "machine",
                    "date"])
        for (block, preset, dx), (heat, melted) in runs.items():
            ref = runs[(block, "column", 0.005)][0]
            for s in REPORT:
                w.writerow([block, preset, dx * 1e3, s, f"{heat[s - 1]:.4f}", f"{melted[s - 1] * 1e3:.4f}",
                            f"{heat[s - 1] / ref[s - 1]:.4f}", args.machine, date])
    lines = [f"# A still emitter at the column and surface-flux levels ({args.machine}, {date})", "",
             "Full power, emitter still: heat into the ice [J] and, in brackets, its ratio to the column level at "
             "5 mm over the same block. `python -m benchmarks.column_still`"]
    for block, title in (("default", "The default block (16 x 16 x 2 cm, seeded reset of tests/test_column.py)"),
                         ("half", "Half its width (8 x 8 x 2 cm, the emitter over the centre)")):
        lines += ["", f"{title}:", "", "| level | spacing | " + " | ".join(f"step {s}" for s in REPORT) + " |",
                  "|---|---|" + "---|" * len(REPORT)]
        ref = runs[(block, "column", 0.005)][0]
        for (b, preset, dx), (heat, _) in runs.items():
            if b == block:
                cells = [f"{heat[s - 1]:.2f} ({heat[s - 1] / ref[s - 1]:.3f})" for s in REPORT]
                lines.append(f"| {preset} | {dx * 1e3:g} mm | " + " | ".join(cells) + " |")
    write_text(out / "column_still.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

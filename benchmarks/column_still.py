"""A still emitter at full power over the default block: the jets' heat into the ice and the melted mass against
time at the column and surface-flux levels, each at 5 and 2.5 mm (not a timed test).

The column level's agreement test (tests/test_column.py) compares the two levels while the pit is shallower than a
cell; this shows what happens after, and which level converges toward which as the spacing shrinks. Writes
benchmarks/results/column_still.csv and column_still.md.

    python -m benchmarks.column_still
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401
from agents.files import replacing, write_text

RESULTS = Path(__file__).resolve().parent / "results"
STEPS = 60
REPORT = (5, 10, 15, 30, 60)
RUNS = (("column", 0.005), ("column", 0.0025), ("surface_flux", 0.005), ("surface_flux", 0.0025))


def still(preset: str, spacing: float, device: str | None) -> tuple[np.ndarray, np.ndarray]:
    """(heat [J], melted mass [kg]) after each step of the column reference's still-emitter episode (seed 1)."""
    env = gym.make("IceCarve-v2", preset=preset, spacing=spacing, map_resolution=32, device=device, target="A",
                   horizon=STEPS)
    env.reset(seed=1)
    heat, melted = [], []
    for _ in range(STEPS):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
        heat.append(info["heat_injected"])
        melted.append(info["melted_mass"])
    env.close()
    return np.array(heat), np.array(melted)


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.column_still", description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    out = Path(args.out)
    date = dt.date.today().isoformat()
    runs = {r: still(*r, args.device) for r in RUNS}
    ref = runs[("column", 0.005)]
    with replacing(out / "column_still.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["level", "spacing_mm", "step", "heat_j", "melted_g", "heat_vs_column_5mm", "machine", "date"])
        for (preset, dx), (heat, melted) in runs.items():
            for s in REPORT:
                w.writerow([preset, dx * 1e3, s, f"{heat[s - 1]:.4f}", f"{melted[s - 1] * 1e3:.4f}",
                            f"{heat[s - 1] / ref[0][s - 1]:.4f}", args.machine, date])
    lines = [f"# A still emitter at the column and surface-flux levels ({args.machine}, {date})", "",
             "Full power, emitter still over the default block (seeded reset of tests/test_column.py), heat into "
             "the ice [J] and, in brackets, its ratio to the column level at 5 mm. `python -m benchmarks.column_still`",
             "", "| level | spacing | " + " | ".join(f"step {s}" for s in REPORT) + " |",
             "|---|---|" + "---|" * len(REPORT)]
    for (preset, dx), (heat, _) in runs.items():
        cells = [f"{heat[s - 1]:.2f} ({heat[s - 1] / ref[0][s - 1]:.3f})" for s in REPORT]
        lines.append(f"| {preset} | {dx * 1e3:g} mm | " + " | ".join(cells) + " |")
    write_text(out / "column_still.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

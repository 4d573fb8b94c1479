"""Time per frame of ``render_mode="rgb_array"`` at the default size (384 x 384) on the current device (not a timed
test).

Per preset: an IceCarve-v2 env after 30 steps of a moving, powered emitter (a groove in the block), then
``--frames`` calls of ``env.render()``: the median and 90th percentile per frame. Of the frame, the height field
(the top sheet of the ice's metaball field, ``sim.surface.height_map``, walked down per column) is timed alone, and
in the same run, alternating with it, the same heights from the whole field grid (``top_sheet(metaball_grid)``, the
renderer's former path): their ratio is what the walk saves. Writes benchmarks/results/render_speed.csv.

    python -m benchmarks.render_speed
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401
from agents.files import replacing
from sim.surface import height_map, metaball_grid, particle_weights, top_sheet

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ["preset", "image", "device", "machine", "ms_per_frame_median", "ms_per_frame_p90", "ms_height_field",
          "ms_height_field_whole_grid", "date"]


def measure(preset: str, frames: int, device: str | None) -> dict:
    env = gym.make("IceCarve-v2", preset=preset, target="A", render_mode="rgb_array", device=device)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.array([0.5, 0.2, 1.0], dtype=np.float32))
    frame = env.render()  # first frame: kernels compiled, caches filled
    times = []
    for _ in range(frames):
        t = time.perf_counter()
        env.render()
        times.append(time.perf_counter() - t)
    u = env.unwrapped
    r, s = u._renderer, u.sim
    w = particle_weights(s.media(), s.active(), s.liquid_fraction(), "ice")
    args = (s.positions(), w, r.spacing, r.f0 + 0.5 * r.cell, r.fshape, r.cell)
    z0 = float(args[3][2])
    walk, whole = [], []
    for _ in range(frames):
        t = time.perf_counter()
        a = height_map(*args, device=device)
        walk.append(time.perf_counter() - t)
        t = time.perf_counter()
        b = top_sheet(metaball_grid(*args, device=device), z0, r.cell)
        whole.append(time.perf_counter() - t)
    if not np.array_equal(a, b, equal_nan=True):
        raise RuntimeError("the walked height field differs from the whole grid's")
    env.close()
    return dict(preset=preset, image=f"{frame.shape[0]}x{frame.shape[1]}",
                ms_per_frame_median=f"{1e3 * np.median(times):.1f}",
                ms_per_frame_p90=f"{1e3 * np.percentile(times, 90):.1f}",
                ms_height_field=f"{1e3 * np.median(walk):.1f}",
                ms_height_field_whole_grid=f"{1e3 * np.median(whole):.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.render_speed", description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["surface_flux", "column"])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    path = Path(args.out) / "render_speed.csv"
    rows = []
    if path.exists():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if not (r["preset"] in args.presets and r["machine"] == args.machine
                                                         and r["device"] == args.device)]
    date = dt.date.today().isoformat()
    for preset in args.presets:
        row = dict(measure(preset, args.frames, args.device), device=args.device, machine=args.machine, date=date)
        print(row)
        rows.append(row)
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""Ray-traced stills of the paper's scenes at their first frame, full size, and the time each took.

    python -m icecarve_viz.gallery --out docs/gallery --device cpu

Each scene is built at ``--size`` (full: 2.5 mm, the resolution at which the teapot's handle and spout show) and
its ice and water surfaces (marching cubes of the particles' field) are ray-traced (icecarve_viz/raytrace.py) to
``<out>/<scene>_first_<size>.png``. The time to extract the surfaces and to ray-trace them is appended to
benchmarks/results/raytrace_frames.csv (scene, size, particles, triangles, image, samples, seconds, device,
machine, date), replacing rows of the same scene, size, image, device and machine.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
from pathlib import Path

from PIL import Image

from sim import scenes

from .raytrace import raytrace, surface_meshes

#: The paper's scenes of the gallery (docs/scenes.md), in its order, whose first full-size frames differ: at full
#: size ``convection_on`` is the ``teapot`` scene, and ``viscosity_x5``'s ice before it moves is the teapot's (the
#: gallery links the teapot's frames for them instead of storing copies)
GALLERY = ("teapot", "floating", "symbol", "icicles", "split")
RESULTS = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "raytrace_frames.csv"
FIELDS = ["scene", "figure", "size", "particles", "triangles", "image", "samples", "surface_s", "raytrace_s",
          "device", "machine", "date"]


def first_frame(name: str, size: str, out: Path, image: tuple[int, int], samples: int, device: str | None) -> dict:
    spec = scenes.get(name)
    sim, _ = spec.build(size=size, seed=0, device=device)
    t0 = time.perf_counter()
    meshes = surface_meshes(sim)
    t1 = time.perf_counter()
    img = raytrace(meshes, image, samples=samples, device=sim.device, progress=False)
    t2 = time.perf_counter()
    # a 256-colour palette with dithering: a third of the bytes, no visible banding
    Image.fromarray(img).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.FLOYDSTEINBERG) \
        .save(out / f"{name}_first_{size}.png", optimize=True)
    return dict(scene=name, figure=spec.figure, size=size, particles=sim.n_particles,
                triangles=sum(len(f) for _, f in meshes.values()), image=f"{image[0]}x{image[1]}", samples=samples,
                surface_s=f"{t1 - t0:.2f}", raytrace_s=f"{t2 - t1:.2f}")


def main(argv: list[str] | None = None) -> None:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(prog="python -m icecarve_viz.gallery", description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=list(GALLERY), choices=list(scenes.SCENES))
    ap.add_argument("--size", default="full", choices=scenes.SIZES)
    ap.add_argument("--out", default="docs/gallery")
    ap.add_argument("--image", type=int, nargs=2, default=(960, 720), metavar=("WIDTH", "HEIGHT"))
    ap.add_argument("--samples", type=int, default=3, help="rays per pixel per axis (default: %(default)s)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--results", default=str(RESULTS))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import warp as wp

    device = wp.get_device(args.device).alias
    image = f"{args.image[0]}x{args.image[1]}"
    path = Path(args.results)
    rows = []
    if path.exists():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if not (r["scene"] in args.scenes and r["size"] == args.size and
                                                         r["image"] == image and r["device"] == device and
                                                         r["machine"] == args.machine)]
    date = dt.date.today().isoformat()
    # compile the ray tracer's kernels first (on a GPU that took 43 s): the times below are the frames'
    import numpy as np

    tet = (np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]),
           np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    raytrace({"ice": tet}, (8, 8), samples=1, device=args.device, progress=False)
    for name in tqdm(args.scenes, desc="gallery", unit="scene"):
        row = dict(first_frame(name, args.size, out, tuple(args.image), args.samples, args.device), device=device,
                   machine=args.machine, date=date)
        rows.append(row)
        tqdm.write(f"{name}: {row['particles']} particles, {row['triangles']} triangles, surface {row['surface_s']} s, "
                   f"ray tracing {row['raytrace_s']} s")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()

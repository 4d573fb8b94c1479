"""Command line: ``python -m icecarve_viz <scene> [--size small|full] [--seconds S] [--frames N] [--out DIR] ...``."""

from __future__ import annotations

import argparse

from sim.scenes import SCENES, SIZES

from .runner import STYLES, run


def _parse_value(text: str):
    """A ``--set`` value: true / false, an int, a float, else the text itself."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def main(argv: list[str] | None = None) -> int:
    """Run one scene (:func:`icecarve_viz.run`) and print what it measured and the files it wrote."""
    ap = argparse.ArgumentParser(prog="python -m icecarve_viz",
                                 description="Run one of the paper's scenes (Figs 7-13) and write a video and stills.")
    ap.add_argument("name", nargs="?", choices=list(SCENES), metavar="name", help=f"scene: {', '.join(SCENES)}")
    ap.add_argument("--list", action="store_true", help="list the scenes and exit")
    ap.add_argument("--size", default="small", choices=SIZES, help="small: CPU-sized; full: closer to the paper")
    ap.add_argument("--seconds", type=float, default=None, help="simulated time [s] (default: the scene's)")
    ap.add_argument("--frames", type=int, default=30, help="video frames after the first (default 30)")
    ap.add_argument("--out", default="out/scenes", help="output directory (default out/scenes)")
    ap.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the scene's placement jitter")
    ap.add_argument("--mesh", action="store_true", help="also export the final ice surface (OBJ, needs trimesh)")
    ap.add_argument("--no-render", action="store_true", help="only simulate and print the measured numbers")
    ap.add_argument("--render", choices=STYLES, default="particles",
                    help="frames of the particles (default), or the ice and water surfaces ray-traced")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene parameter or SimConfig field, e.g. --set ice_speedup=100 (repeatable)")
    args = ap.parse_args(argv)
    if args.list or not args.name:
        for spec in SCENES.values():
            print(f"{spec.name:16s} {spec.figure:10s} {spec.summary}")
        return 0
    overrides = {}
    for item in args.set:
        if "=" not in item:
            ap.error(f"--set needs KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        overrides[k.strip()] = _parse_value(v.strip())
    res = run(args.name, size=args.size, seed=args.seed, seconds=args.seconds, frames=args.frames, out=args.out,
              device=args.device, mesh=args.mesh, render=not args.no_render, style=args.render, **overrides)
    s = res["sim"]
    print(f"{args.name}: {s.n_particles} particles on {s.device}, {s.time:.3f} s simulated in {res['wall_s']:.1f} s "
          f"({s.n_substeps} substeps)")
    for k, v in res["metrics"].items():
        print(f"  {k}: {v}")
    for p in res["files"]:
        print(f"wrote {p}")
    return 0

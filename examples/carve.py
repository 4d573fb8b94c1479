"""Demo of the main job: trace a letter "L" into a block of ice with one heat emitter.

Runs on the CPU in well under a minute with the heat-only surface-flux preset, prints the carved-depth
map as text and the energy ledger. ``--preset paper`` runs the full SPH air + water model (slow on CPU).

    python examples/carve.py [--preset surface_flux] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import sim


def build(preset: str, device: str | None, thermal_factor: float) -> sim.Simulation:
    # A room at 0 C: ambient air does not melt the ice, so only the emitter carves.
    cfg = sim.SimConfig.preset(preset, thermal_factor=thermal_factor, ambient_temperature=0.0)
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (0.10, 0.10, 0.06)))
    b.add_box("ice", lo=(0.01, 0.01, 0.0), hi=(0.09, 0.09, 0.03), temperature=-2.0, depth_map=(16, 16))
    if cfg.air_model == "sph":
        b.add_air()
    b.add_emitter(position=(0.03, 0.075, 0.045), direction=(0, 0, -1), power=1.0)
    return b.build(device)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="surface_flux", choices=sorted(sim.PRESETS))
    ap.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    ap.add_argument("--seconds", type=float, default=28.0, help="simulated time [s]")
    ap.add_argument("--thermal-factor", type=float, default=200.0,
                    help="F: heat capacities / F, so melting runs ~F times faster (real carving takes minutes)")
    args = ap.parse_args()

    s = build(args.preset, args.device, args.thermal_factor)
    print(f"{s.n_particles} particles on {s.device}, substep {s.dt:.3g} s, preset {args.preset!r}")
    # The emitter goes down the stem of the L, then along its foot.
    path = [(0.03, y) for y in np.linspace(0.075, 0.025, 8)] + [(x, 0.025) for x in np.linspace(0.03, 0.07, 6)]
    dwell = args.seconds / len(path)
    t0 = time.perf_counter()
    for x, y in path:
        s.set_emitter(0, position=(x, y, 0.045))
        s.step(dwell)
    wall = time.perf_counter() - t0
    depth = s.depth_map()
    led = s.energy_ledger()
    print(f"simulated {s.time:.1f} s in {wall:.1f} s wall ({s.n_substeps} substeps)")
    print("carved depth [mm] of the top face (y up):")
    for row in depth[::-1]:
        print(" ".join(f"{1000 * d:3.0f}" for d in row))
    print(f"melted {1000 * led['melted_mass']:.2f} g, emitter heat {led['heat_emitter']:.1f} J (simulated units, "
          f"x{s.config.thermal_factor:g} for physical), energy balance error {led['balance_error']:.2e} J")


if __name__ == "__main__":
    main()

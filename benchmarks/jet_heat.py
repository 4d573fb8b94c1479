"""Heat into the ice under a still emitter at every level, against the impinging-jet correlations.

Task: IceCarve-v2's emitter (nozzle, speed, outlet temperature, height above the ice, room and ice temperatures,
the ice's speed-up) held still at full power over the centre of a small block (``--block``, 2 cm of air around it at
the SPH levels) for ``--seconds``. Per level and spacing: the heat the ice took up (enthalpy gain of the ice and its
melt water, drained melt included) per second of the run, against what the correlations of sim/jet.py give the
block's top face (the integral of q(r) = h (T_amb - T_s + eta D (T_out - T_amb)) over the face with the ice at its
melting point, the surface-flux level's model). The surface-flux level evaluates that model on the particles;
the SPH levels take its wall heat from the same correlations, out of the nozzle's enthalpy, and their air carries the
rest (SimConfig.jet_wall_heat = "correlation"); with "sph" the air alone must deliver it.

Results: benchmarks/results/jet_heat.{csv,md}.

    python -m benchmarks.jet_heat --levels surface_flux sph_air@0.005 sph_air+air@0.005 sph_air@0.0025 paper@0.005
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as dt
import os
import time
from pathlib import Path

import numpy as np

import sim
from agents.files import replacing, write_text
from icecarve_env.config import EnvConfig
from icecarve_env.env import AIR_MARGIN, HEADROOM
from sim import jet

RESULTS = Path(__file__).resolve().parent / "results"
BLOCK = (0.03, 0.03, 0.01)


def ice_enthalpy(s) -> float:
    """Enthalpy [J] of the water substance (ice and its melt water, drained included)."""
    sub = s.model.particle_latent.numpy() > 0
    e = s.state.particle_enthalpy.numpy().astype(np.float64) + s.state.particle_drained_enthalpy.numpy()
    return float(e[sub].sum())


def correlation_heat(cfg: EnvConfig, block: tuple[float, float, float], n: int = 801) -> float:
    """Heat rate [W] the correlations give the block's top face, the ice at 0 C (midpoint rule on an n x n grid)."""
    scfg = cfg.sim_config()
    c = jet.surface_jet_constants(scfg.emitter, scfg.ambient_temperature)
    x = (np.arange(n) + 0.5) / n - 0.5
    xx, yy = np.meshgrid(x * block[0], x * block[1])
    r = np.hypot(xx, yy).ravel()
    q = np.zeros_like(r)
    inside = r <= c.r_max
    q[inside] = c.heat_flux(r[inside], 0.0)
    return float(q.sum() * block[0] * block[1] / n**2)


def task(preset: str, block, jet_args: dict) -> EnvConfig:
    """The env's task on a small block, its emitter changed by ``jet_args`` (EnvConfig fields)."""
    return EnvConfig(preset=preset, block_size=block, target_min_stroke=0.006, **jet_args)


def run(preset: str, spacing: float | None, seconds: float, device: str | None, block, jet_args: dict) -> dict:
    """Heat the ice took up [J] after ``seconds`` under a still full-power emitter, and what it cost. ``preset``
    may end in ``+air``: the SPH air alone carries the jet's heat (SimConfig.jet_wall_heat = "sph")."""
    level = preset
    preset, air_only = preset.removesuffix("+air"), preset.endswith("+air")
    cfg = task(preset, block, jet_args)
    scfg = cfg.sim_config()
    if air_only:
        scfg = dataclasses.replace(scfg, jet_wall_heat="sph")
    # The still room's own coefficient is no part of the jet's: off at the surface-flux level, as in the reference.
    changes = {"ambient_heat_transfer": 0.0} if scfg.air_model == "surface_flux" else {}
    if spacing is not None:
        changes["spacing"] = spacing
    scfg = dataclasses.replace(scfg, **changes) if changes else scfg
    dx = scfg.spacing
    margin = round((AIR_MARGIN if scfg.air_model == "sph" else 0.0) / dx) * dx
    lx, ly, lz = block
    nozzle_z = lz + cfg.emitter_height
    b = sim.SceneBuilder(scfg, ((0.0, 0.0, 0.0), (lx + 2 * margin, ly + 2 * margin, nozzle_z + HEADROOM)))
    b.add_box("ice", (margin, margin, 0.0), (margin + lx, margin + ly, lz), temperature=cfg.ice_temperature)
    if scfg.air_model == "sph":
        b.add_air()
    b.add_emitter((margin + lx / 2, margin + ly / 2, nozzle_z), direction=(0.0, 0.0, -1.0), power=1.0)
    s = b.build(device)
    e0 = ice_enthalpy(s)
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / cfg.step_duration))):
        s.step(cfg.step_duration)
    wall = time.perf_counter() - t0
    led = s.energy_ledger()
    return dict(level=level, spacing=dx, particles=s.n_particles, ice_heat_w=(ice_enthalpy(s) - e0) / s.time,
                emitter_w=led["heat_emitter"] / s.time, melted_g=1e3 * max(led["melted_mass"], led["drained_mass"]),
                wall_s=wall, sim_s=s.time, balance_j=led["balance_error"], emitter_j=led["heat_emitter"])


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.jet_heat", description=__doc__.splitlines()[0])
    ap.add_argument("--levels", nargs="+", default=["surface_flux", "sph_air@0.005", "sph_air@0.0025"],
                    help="preset or preset@spacing; preset+air: the air alone carries the jet's heat")
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--block", type=float, nargs=3, default=BLOCK, help="block size x y z [m]")
    ap.add_argument("--nozzle-radius", type=float, default=None, help="[m]; the env's if omitted")
    ap.add_argument("--emitter-height", type=float, default=None, help="[m] above the block; the env's if omitted")
    ap.add_argument("--temperature-rise", type=float, default=None, help="outlet above ambient [K]")
    ap.add_argument("--name", default="jet_heat", help="results file stem")
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    block = tuple(args.block)
    jet_args = {k: v for k, v in dict(nozzle_radius=args.nozzle_radius, emitter_height=args.emitter_height,
                                      max_temperature_rise=args.temperature_rise).items() if v is not None}
    expect = correlation_heat(task("surface_flux", block, jet_args), block)
    rows = []
    for lv in args.levels:
        preset, _, sp = lv.partition("@")
        r = run(preset, float(sp) if sp else None, args.seconds, args.device, block, jet_args)
        r["vs_correlation"] = r["ice_heat_w"] / expect
        rows.append(r)
        print(r, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fields = ["level", "spacing", "particles", "ice_heat_w", "vs_correlation", "emitter_w", "melted_g", "sim_s",
              "wall_s"]
    today = dt.date.today().isoformat()
    with replacing(out / f"{args.name}.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields + ["machine", "date"])
        w.writeheader()
        for r in rows:
            w.writerow({**{k: r[k] for k in fields}, "machine": args.machine, "date": today})
    e = task("surface_flux", block, jet_args)
    md = [f"Still full-power emitter (nozzle radius {e.nozzle_radius * 1e3:g} mm, {e.emitter_height * 1e3:g} mm above "
          f"the ice, outlet {e.max_temperature_rise:g} K above the room) over a {block[0] * 100:.1f} x "
          f"{block[1] * 100:.1f} x {block[2] * 100:.1f} cm block for {args.seconds} s ({args.machine}, {today}); the "
          f"correlations give its top face {expect:.3f} W.",
          "", "| level | spacing [mm] | particles | heat into the ice [W] | / correlation | emitter heat [W] | "
          "melted [g] | wall [s] |", "|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['level']} | {1e3 * r['spacing']:.2f} | {r['particles']} | {r['ice_heat_w']:.3f} | "
           f"{r['vs_correlation']:.2f} | {r['emitter_w']:.3f} | {r['melted_g']:.3f} | {r['wall_s']:.1f} |"
           for r in rows]
    write_text(out / f"{args.name}.md", "\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()

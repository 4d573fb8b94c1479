"""Convergence of the thermal model with particle spacing against the one-phase Stefan problem with the real densities.

Set-up: ice at 0 C fills a periodic column (the problem is 1-D) on a solid plate held at T_w = 20 C
(``SceneBuilder.add_box(..., fixed_temperature=True)``, glass unless ``--plates`` says otherwise); heat only, so melt
water stays where it forms. The freezing case is its mirror: water at 0 C on a plate held at -20 C.

Reference (melting; freezing swaps the phases). In the physical problem the phase that forms lies at rest against the
plate in a layer of thickness X(t) and the other moves to make room: the ice advances onto its denser melt water (when
freezing, the expanding ice pushes the water off). The ice, isothermal at 0 C, carries no heat. In the water
rho_w c_w T_t = k_w T_zz with T(0) = T_w and T(X) = 0, and the front takes the latent heat of the mass that melts,
rho_w L dX/dt = -k_w T_z(X). This is Neumann's solution with water's properties throughout
(Carslaw & Jaeger; Stefan 1891): X = 2 lam sqrt(alpha_w t), lam exp(lam^2) erf(lam) = St / sqrt(pi), St = c_w T_w / L,
alpha_w = k_w / (rho_w c_w). The melted mass per area is M = rho_w X, the ice it consumed s = M / rho_i.

Why it is the reference for this model: heat-only particles never move, so the lattice is the ice's own (Lagrangian)
coordinate, and s, not X, is what the melted particles span. Written in those coordinates the physical problem is
rho_i c_w T_t = (k_w rho_w / rho_i) T_ss with latent heat rho_i L per ice volume: heat capacity and latent heat follow
the conserved mass (rho_w c_w per volume of the water, rho_i c_w per ice cell), and the water, a layer rho_i / rho_w
as thick as the ice it came from, conducts as k_w rho_w / rho_i between lattice sites. That is the model
(sim/heat.py lattice_conductivity), so it discretises the physical problem, and the melted mass is the observable
compared: s_sim = M_sim / (rho_i A) against s_exact = rho_w X / rho_i. Two formulations that neglect the density
change in the geometry miss it by about 4 % at St = 0.25: with the cells' density for the melt layer too
(alpha = k_w / (rho_i c_w)) s is sqrt(rho_i / rho_w) = 4.2 % short, and with rho_w c_w, k_w and rho_i L in ice
coordinates 4.6 % short; in both the heat crosses the ice's thickness of water instead of the water's own. The column
``rel_error_cell_density`` is the error against the first.

The melt depth is sampled at 24 equal intervals up to t_end (exact s = 6 mm); ``max_rel_error`` is the largest error
over the second half of the run (s >= 3 mm), where the front has crossed several cells, and the observed order is
log(e(dx) / e(dx')) / log(dx / dx') of that error between consecutive spacings. An enthalpy method melts one layer
after the other, so its front follows a staircase about the exact curve; at every spacing here t_end falls where a
whole number of cells has melted, where the staircase meets the curve, and the error at t_end alone (``rel_error``)
understates the error in between.

    python -m benchmarks.thermal_convergence [--spacings 0.002 0.0015 0.001 0.00075 0.0005]

Writes benchmarks/results/thermal_convergence.csv (rows of the same case, form, plate, spacing and machine are
replaced, others kept) and .md.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import math
import os
import time
from pathlib import Path

from scipy.optimize import brentq
from scipy.special import erf

import sim
from agents.files import replacing, write_text

RESULTS = Path(__file__).resolve().parent / "results"
T_WALL = 20.0  #: |plate temperature| [C]: +20 C melts the ice, -20 C freezes the water
F = 1000.0  #: thermal factor (heat capacities / F), to reach a few mm of melt in well under a second
S_END = 0.006  #: exact melt (freeze) depth at the end of the run, in lattice coordinates [m]
HEIGHT = 0.010  #: column height [m]: S_END plus 4 mm of phase at 0 C, which carries no heat
N_SAMPLES = 24  #: samples of the front over the run
PLATE_K = 1.0  #: conductivity of the default plate (glass) [W/(m K)]
COLUMNS = ["case", "heat_form", "plate_k", "spacing_m", "particles", "substeps", "melt_depth_m", "exact_m",
           "rel_error", "max_rel_error", "observed_order", "rel_error_cell_density", "balance_error", "wall_s",
           "machine", "date"]


def stefan_lambda(stefan: float) -> float:
    """Root of lam exp(lam^2) erf(lam) = St / sqrt(pi)."""
    return brentq(lambda x: x * math.exp(x * x) * erf(x) - stefan / math.sqrt(math.pi), 1e-6, 5.0)


def neumann(case: str, materials=None) -> dict:
    """The reference of ``case`` ("melting" or "freezing"): growth rates of the front in lattice coordinates.

    Returns dict(rate, rate_no_change, rho_cell): s(t) = rate sqrt(t) [m] with the real densities (the physical
    problem above), s(t) = rate_no_change sqrt(t) with the cells' density for the new phase too (the old
    reference), and rho_cell the density of the lattice's cells [kg/m^3]. Simulated time: diffusivities times F."""
    mats = materials or sim.DEFAULT_MATERIALS
    ice, water = mats[sim.Material.ICE], mats[sim.Material.WATER]
    cell, new = (ice, water) if case == "melting" else (water, ice)
    lam = stefan_lambda(new.heat_capacity * T_WALL / ice.latent_heat)
    alpha = new.conductivity / (new.rest_density * new.heat_capacity) * F
    alpha_cell = new.conductivity / (cell.rest_density * new.heat_capacity) * F
    return dict(rate=new.rest_density / cell.rest_density * 2.0 * lam * math.sqrt(alpha),
                rate_no_change=2.0 * lam * math.sqrt(alpha_cell), rho_cell=cell.rest_density)


def stefan_scene(spacing: float, case: str = "melting", heat_form: str = "gradient", plate: dict | None = None,
                 device: str | None = None):
    """The column of ``case`` on its held plate (``plate``: MaterialProps fields of the solid), built on ``device``.
    Returns (simulation, cross-section area [m^2])."""
    cfg = sim.SimConfig(spacing=spacing, fluid_dynamics=False, convection=False, air_model="sph",
                        melt_water="particles", heat_form=heat_form, thermal_factor=F, wall_heat_transfer=0.0,
                        periodic=(True, True, False))
    side = 6 * spacing  # >= 3 support radii, periodic: the problem is 1-D
    thick = 4 * spacing
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (side, side, thick + HEIGHT)), materials={"solid": plate or {}})
    b.add_box("solid", (0, 0, 0), (side, side, thick), temperature=T_WALL if case == "melting" else -T_WALL,
              fixed_temperature=True)
    b.add_box("ice" if case == "melting" else "water", (0, 0, thick), (side, side, thick + HEIGHT), temperature=0.0)
    return b.build(device), side * side


def run(spacing: float, case: str = "melting", heat_form: str = "gradient", plate_k: float = PLATE_K,
        device: str | None = None, plate: dict | None = None) -> dict:
    """One run to t_end (exact depth S_END), the front sampled N_SAMPLES times; what the table reports, plus the
    trace ``s`` and ``exact`` [m] and the simulation ``sim``."""
    ref = neumann(case)
    s, area = stefan_scene(spacing, case, heat_form, {"conductivity": plate_k, **(plate or {})}, device)
    t_end = (S_END / ref["rate"]) ** 2
    sign = 1.0 if case == "melting" else -1.0
    trace, exact = [], []
    t0 = time.perf_counter()
    for _ in range(N_SAMPLES):
        s.step(t_end / N_SAMPLES)
        trace.append(sign * s.energy_ledger()["melted_mass"] / (ref["rho_cell"] * area))
        exact.append(ref["rate"] * math.sqrt(s.time))
    wall = time.perf_counter() - t0
    led = s.energy_ledger()
    errors = [abs(a / b - 1.0) for a, b in zip(trace, exact, strict=True) if b >= 0.5 * S_END]
    return dict(case=case, heat_form=heat_form, plate_k=plate_k, spacing=spacing, particles=s.n_particles,
                substeps=s.n_substeps, s_sim=trace[-1], s_exact=exact[-1], rel_error=trace[-1] / exact[-1] - 1.0,
                max_rel_error=max(errors),
                rel_error_cell_density=trace[-1] / (ref["rate_no_change"] * math.sqrt(s.time)) - 1.0,
                balance_error=led["balance_error"] / abs(led["heat_fixed"]), wall_s=wall, s=trace, exact=exact,
                sim=s)


def series(spacings, **kw) -> list[dict]:
    """Runs at ``spacings`` (coarse to fine) with the observed order of max_rel_error between neighbours."""
    rows, prev = [], None
    for dx in sorted(spacings, reverse=True):
        r = run(dx, **kw)
        r["order"] = (math.log(prev["max_rel_error"] / r["max_rel_error"]) / math.log(prev["spacing"] / dx)
                      if prev else float("nan"))
        prev = r
        rows.append(r)
        print(f"{r['case']:8s} {r['heat_form']:9s} k_plate={r['plate_k']:5.2f} dx={dx * 1000:.3f} mm "
              f"n={r['particles']:5d} substeps={r['substeps']:6d} s={1000 * r['s_sim']:.3f} mm "
              f"(exact {1000 * r['s_exact']:.3f}) error {100 * r['rel_error']:+.2f}% "
              f"max {100 * r['max_rel_error']:.2f}% order {r['order']:.2f} "
              f"(vs cell density {100 * r['rel_error_cell_density']:+.2f}%) {r['wall_s']:.1f} s", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.thermal_convergence", description=__doc__.splitlines()[0])
    ap.add_argument("--spacings", type=float, nargs="+", default=[0.002, 0.0015, 0.001, 0.00075, 0.0005],
                    help="gradient form, melting, glass plate [m] (0.5 mm is the finest spacing SimConfig accepts)")
    ap.add_argument("--laplacian-spacings", type=float, nargs="*", default=[0.002, 0.001, 0.0005])
    ap.add_argument("--freezing-spacings", type=float, nargs="*", default=[0.002, 0.001, 0.0005])
    ap.add_argument("--plates", type=float, nargs="*", default=[0.6, 50.0],
                    help="other plate conductivities [W/(m K)], at --plate-spacings")
    ap.add_argument("--plate-spacings", type=float, nargs="*", default=[0.002, 0.001])
    ap.add_argument("--device", default=None)
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    args = ap.parse_args()
    rows = series(args.spacings, device=args.device)
    for k in args.plates:
        rows += series(args.plate_spacings, plate_k=k, device=args.device)
    if args.laplacian_spacings:
        rows += series(args.laplacian_spacings, heat_form="laplacian", device=args.device)
    if args.freezing_spacings:
        rows += series(args.freezing_spacings, case="freezing", device=args.device)
    write(rows, args.machine)


def order(text: str) -> str:
    """An observed order as the table shows it: a dash for the coarsest spacing of a series."""
    return "—" if math.isnan(float(text)) else f"{float(text):.2f}"


def write(rows: list[dict], machine: str) -> None:
    """Merge ``rows`` into the CSV (same key replaced) and rewrite the Markdown table from it."""
    today = dt.date.today().isoformat()
    new = [{"case": r["case"], "heat_form": r["heat_form"], "plate_k": f"{r['plate_k']:g}",
            "spacing_m": f"{r['spacing']:g}", "particles": r["particles"], "substeps": r["substeps"],
            "melt_depth_m": f"{r['s_sim']:.6e}", "exact_m": f"{r['s_exact']:.6e}", "rel_error": f"{r['rel_error']:.5f}",
            "max_rel_error": f"{r['max_rel_error']:.5f}", "observed_order": f"{r['order']:.3f}",
            "rel_error_cell_density": f"{r['rel_error_cell_density']:.5f}",
            "balance_error": f"{r['balance_error']:.2e}", "wall_s": f"{r['wall_s']:.1f}", "machine": machine,
            "date": today} for r in rows]
    path = RESULTS / "thermal_convergence.csv"
    key = ("case", "heat_form", "plate_k", "spacing_m", "machine")
    old = []
    if path.exists():
        with path.open() as f:
            reader = csv.DictReader(f)
            if reader.fieldnames == COLUMNS:  # rows of an older layout measured something else
                old = list(reader)
    keys = {tuple(r[k] for k in key) for r in new}
    table = [r for r in old if tuple(r[k] for k in key) not in keys] + new
    table.sort(key=lambda r: (r["case"] != "melting", r["heat_form"], float(r["plate_k"]) != PLATE_K,
                              float(r["plate_k"]), -float(r["spacing_m"]), r["machine"]))
    RESULTS.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(table)
    md = ["| case | Eq 1 form | plate k [W/(m K)] | spacing [mm] | particles | substeps | depth [mm] | exact [mm] | "
          "error | max error, s >= 3 mm | observed order | vs cell-density reference | machine |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['case']} | {r['heat_form']} | {r['plate_k']} | {1000 * float(r['spacing_m']):.2f} | "
           f"{r['particles']} | {r['substeps']} | {1000 * float(r['melt_depth_m']):.3f} | "
           f"{1000 * float(r['exact_m']):.3f} | {100 * float(r['rel_error']):+.2f}% | "
           f"{100 * float(r['max_rel_error']):.2f}% | {order(r['observed_order'])} | "
           f"{100 * float(r['rel_error_cell_density']):+.2f}% | {r['machine']} |" for r in table]
    write_text(RESULTS / "thermal_convergence.md", "\n".join(md) + "\n")


if __name__ == "__main__":
    main()

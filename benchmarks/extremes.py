"""Stability at the extremes, long versions (run on demand; the CI-sized versions are tests/test_extremes.py).

Each case drives IceCarve-v2 (or the simulator) at a limit of what the presets and actions allow and records
whether it stayed finite with particles in the tank and the energy ledger closed, or was refused up front
with a clear error. Writes benchmarks/results/extremes.csv and .md.

    python -m benchmarks.extremes [--steps 1000] [--device cpu]
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import time
import traceback
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401
import sim
from agents.files import replacing, write_text
from sim.scenes import warm_bath_block

RESULTS = Path(__file__).resolve().parent / "results"
#: the ladder's levels with SPH air (the long and per-level cases run at each)
SPH_LEVELS = ("sph_air", "sph_air_convection", "paper", "reference")
#: seconds between the checkpoints a long batched case writes along the way (with --checkpoint-dir)
CHECKPOINT_EVERY_S = 600.0


def check(s: sim.Simulation) -> tuple[bool, float]:
    """(finite and inside the tank, |energy balance error| / heat moved)."""
    x, t = s.positions(), s.temperatures()
    lo, hi = np.array(s.model.tank_lo), np.array(s.model.tank_hi)
    moving = s.media() != int(sim.Material.SOLID)  # fluids, and ice (anchored or free)
    ok = bool(np.isfinite(x).all() and np.isfinite(t).all() and ((x[moving] >= lo) & (x[moving] <= hi)).all())
    led = s.energy_ledger()
    moved = abs(led["heat_emitter"]) + abs(led["heat_wall"]) + abs(led["heat_ambient"]) + abs(led["heat_fixed"])
    return ok, relative_balance(abs(led["balance_error"]), moved)


def relative_balance(err: float, moved: float) -> float:
    """|balance error| in units of the heat moved, with the tests' floor of 1e-6 J (float32 enthalpies of
    thousands of particles do not sum more exactly than that): < 1e-3 passes."""
    return err / (max(moved, 0.0) + 1e-3)


def episode(steps: int, device, action_fn, **kw) -> dict:
    env = gym.make("IceCarve-v2", device=device, horizon=steps, **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = 0
    unstable = False
    while n < steps:
        obs, r, term, trunc, info = env.step(action_fn(rng, env.action_space.shape[0]))
        n += 1
        if not (np.isfinite(r) and all(np.isfinite(v).all() for v in obs.values())):
            raise AssertionError("NaN in observation or reward")
        unstable |= info["unstable"]
        if term or trunc:
            break
    ok, bal = check(env.unwrapped.sim)
    return dict(steps=n, finite_in_tank=ok and not unstable, balance=bal, score=info["score"],
                melted_g=1000 * info["melted_mass"])


def full_power(rng, n):
    a = np.zeros(n, dtype=np.float32)
    a[2::3] = 1.0
    a[0::3] = 0.2
    return a


def random_actions(rng, n):
    return rng.uniform(-1, 1, n).astype(np.float32)


def vector_case(device, preset: str, steps: int, max_seconds: float | None = None, worlds: int = 4,
                checkpoint: Path | None = None, **kw) -> dict:
    """An SPH level on a small block as the worlds of one batched env: full power still, full power sweeping, then
    random-action sequences (4 worlds: two). Every world must stay finite, in the tank and balanced.

    ``max_seconds`` stops the episode early (a device call has a time limit); the row then records how many of
    the steps were run. With ``checkpoint`` (an .npz path) a run cut short saves the env's snapshot, the action
    generator and the step count there, and the next run of the case goes on from it (the same episode, as if
    it had not stopped: tests/test_api.py checks that a restored simulation continues exactly)."""
    from icecarve_env.vector import IceCarveVectorEnv

    env = IceCarveVectorEnv(worlds, preset=preset, device=device, target="O", block_size=(0.03, 0.03, 0.01),
                            target_min_stroke=0.006, horizon=None, **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    unstable = np.zeros(worlds, dtype=bool)
    k0, wall0, resumed = 0, 0.0, 0
    if checkpoint is not None and Path(checkpoint).exists():
        z = np.load(checkpoint)
        env.restore(z)
        rng.bit_generator.state = json.loads(str(z["rng"]))
        unstable, k0, wall0, resumed = z["unstable"].copy(), int(z["step"]), float(z["wall"]), int(z["resumed"]) + 1
        print(f"  resumed {checkpoint} at step {k0} ({wall0:.0f} s of stepping before)", flush=True)
    def save(done: int) -> None:
        Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(checkpoint).with_suffix(".tmp.npz")  # written whole, then renamed: a kill never leaves half
        np.savez(tmp, **env.snapshot(), rng=json.dumps(rng.bit_generator.state), unstable=unstable, step=done,
                 wall=wall0 + time.perf_counter() - t0, resumed=resumed)
        tmp.replace(checkpoint)

    t0 = time.perf_counter()
    saved = t0
    done = k0
    for k in range(k0, steps):
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            break
        if checkpoint is not None and time.perf_counter() - saved > CHECKPOINT_EVERY_S:
            save(done)  # also along the way, for a run that is killed before its time limit
            saved = time.perf_counter()
        a = rng.uniform(-1, 1, (worlds, 3)).astype(np.float32)
        a[0] = (0.0, 0.0, 1.0)
        if worlds > 1:
            a[1] = (np.cos(0.2 * k), np.sin(0.2 * k), 1.0)
        obs, r, term, trunc, info = env.step(a)
        if not (np.isfinite(r).all() and all(np.isfinite(v).all() for v in obs.values())):
            raise AssertionError("NaN in observation or reward")
        unstable |= info["unstable"]
        done = k + 1
    wall = wall0 + time.perf_counter() - t0
    if checkpoint is not None and done < steps:
        save(done)
    elif checkpoint is not None and Path(checkpoint).exists():
        Path(checkpoint).unlink()  # finished: a rerun starts the episode afresh
    s = env.sim
    x = s.positions()
    lo, hi = np.array(s.model.tank_lo), np.array(s.model.tank_hi)
    moving = s.media() != int(sim.Material.SOLID)
    ok = bool(np.isfinite(x).all() and ((x[moving] >= lo) & (x[moving] <= hi)).all() and not unstable.any())
    led = s.ledger_arrays()
    moved = np.abs(led["heat_emitter"]) + np.abs(led["heat_wall"]) + np.abs(led["heat_ambient"])
    bal = max(relative_balance(abs(e), m) for e, m in zip(led["balance_error"], moved, strict=True))
    cut = "" if done == steps else f" of {steps}"
    calls = f" in {resumed + 1} runs ({wall:.0f} s of stepping)" if resumed else ""
    limit = "" if done == steps else f" (time limit {max_seconds:.0f} s" + (
        ", checkpoint saved)" if checkpoint is not None else ")")
    return dict(steps=f"{done}{cut} steps{calls}{limit}" if cut or calls else done, finite_in_tank=ok, balance=bal,
                score=float("nan"), melted_g=1000 * float(np.maximum(led["melted_mass"], led["drained_mass"]).max()))


def sim_case(device, preset, steps, gap: float | None = None, **cfg):
    """A 4 x 4 x 2-particle block in a 6 x 6 x 5-spacing tank (air filled at the SPH levels) under a full-power
    emitter ``gap`` above the ice (default 2 spacings), run ``steps`` substeps."""
    mats = cfg.pop("materials", None)
    c = sim.SimConfig.preset(preset, **cfg)
    dx = c.spacing
    L = 6 * dx
    b = sim.SceneBuilder(c, ((0, 0, 0), (L, L, 5 * dx)), materials=mats)
    b.add_box("ice", (dx, dx, 0), (L - dx, L - dx, 2 * dx), temperature=-1.0)
    if c.air_model == "sph":
        b.add_air()
    b.add_emitter((L / 2, L / 2, 2 * dx + (2 * dx if gap is None else gap)), power=1.0)
    s = b.build(device)
    s.step(steps * s.dt)
    ok, bal = check(s)
    return dict(steps=steps, finite_in_tank=ok, balance=bal, score=float("nan"),
                melted_g=1000 * s.energy_ledger()["melted_mass"])


def melt_all_case(device, preset: str) -> dict:
    """An SPH level with every ice particle melted (sim.scenes.warm_bath_block: a block on a hot plate under hot
    air, in a warm water bath where melt water is kept), then run on with nothing left to melt. The melted (or
    drained) mass must equal the block's."""
    s = warm_bath_block(device, preset=preset)
    ice_mass = float(s.model.particle_mass.numpy()[s.media() == int(sim.Material.ICE)].sum())

    def ice_left() -> bool:
        return bool(((s.media() == int(sim.Material.ICE)) & s.active()).any())

    n = 0
    while ice_left() and n < 10000:
        s.step(100 * s.dt)
        n += 100
    s.step(2000 * s.dt)  # and on, with nothing left to melt
    ok, bal = check(s)
    led = s.energy_ledger()
    gone = led["drained_mass"] if s.config.melt_water == "drained" else led["melted_mass"]
    ok = ok and not ice_left() and abs(gone - ice_mass) <= 1e-5 * ice_mass
    return dict(steps=n + 2000, finite_in_tank=ok, balance=bal, score=float("nan"), melted_g=1000 * gone)


def free_ice_case(device, preset: str, substeps: int, drop: bool, spin: float = 0.0, **cfg) -> dict:
    """A free rigid block (Sec 5.3) at an edge: dropped from the top of the tank into water under a full-power
    emitter (``drop``), or spun fast in air so that it strikes the walls; SPH levels."""
    c = sim.SimConfig.preset(preset, **cfg)
    dx = c.spacing
    L, H = 10 * dx, 14 * dx
    b = sim.SceneBuilder(c, ((0, 0, 0), (L, L, H)))
    if drop:
        b.add_box("ice", (3 * dx, 3 * dx, H - 4 * dx), (7 * dx, 7 * dx, H - dx), temperature=-1.0, anchored=False)
        b.add_box("water", (0, 0, 0), (L, L, 5 * dx), temperature=5.0)
    else:
        # as long as the tank is wide: spun about z it strikes the side walls at once and keeps grinding on them
        b.add_box("ice", (0.5 * dx, 4 * dx, 5 * dx), (9.5 * dx, 6 * dx, 7 * dx), temperature=-1.0, anchored=False,
                  angular_velocity=(0.0, 0.0, spin))
    if c.air_model == "sph":
        b.add_air()
    b.add_emitter((L / 2, L / 2, H - 0.5 * dx), power=1.0)
    s = b.build(device)
    s.step(substeps * s.dt)
    ok, bal = check(s)
    return dict(steps=substeps, finite_in_tank=ok, balance=bal, score=float("nan"),
                melted_g=1000 * s.energy_ledger()["melted_mass"])


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.extremes", description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--device", default=None)
    ap.add_argument("--sph-steps", type=int, default=40,
                    help="env steps of the batched SPH-level cases (3 cm block; 1000 needs a GPU)")
    ap.add_argument("--max-seconds", type=float, default=None,
                    help="wall-clock budget of each 4-world SPH case; a row cut short says how many steps it ran")
    ap.add_argument("--checkpoint-dir", default=None,
                    help="long batched cases cut by --max-seconds save a checkpoint here and resume from it when run "
                         "again (across device calls)")
    ap.add_argument("--import-results", metavar="DIR", default=None,
                    help="run nothing: merge the extremes.csv a run elsewhere (a GPU) wrote into DIR into --out")
    ap.add_argument("--only", nargs="*", default=None, help="run only cases whose name contains one of these")
    ap.add_argument("--machine", default=os.environ.get("ICECARVE_MACHINE", f"cpu-{os.cpu_count()}core"))
    ap.add_argument("--out", default=str(RESULTS), help="output folder (extremes.csv and .md, merged by case)")
    args = ap.parse_args()
    results = Path(args.out)
    if args.import_results:
        with (Path(args.import_results) / "extremes.csv").open() as f:
            write_results(results, list(csv.DictReader(f)))
        return
    n = args.steps

    def ckpt(level: str, worlds: int) -> Path | None:
        return (Path(args.checkpoint_dir) / f"{level}_{worlds}worlds_{args.sph_steps}steps.npz"
                if args.checkpoint_dir else None)

    cases = {
        f"full power, 2 emitters, {n} steps": lambda: episode(n, args.device, full_power, n_emitters=2, target="A"),
        f"emitters touching the ice (2 mm), {n} steps": lambda: episode(n, args.device, full_power,
                                                                        emitter_height=0.002, target="O"),
        f"random actions, {n} steps": lambda: episode(n, args.device, random_actions, target="random"),
        "all ice melted (warm room, F=5000)": lambda: episode(
            n, args.device, full_power, target="square", block_size=(0.03, 0.03, 0.01), thermal_factor=5000.0,
            emitter_height=0.004, cone_angle=60.0, nozzle_radius=0.03, ambient_temperature=20.0,
            max_temperature_rise=380.0, target_min_stroke=0.005),
        "thermal_factor 1e4, 200 steps": lambda: episode(200, args.device, full_power, thermal_factor=1.0e4,
                                                         target="A"),
        "smallest spacing 0.5 mm, cfl 0.5": lambda: sim_case(args.device, "surface_flux", 300, spacing=5e-4, cfl=0.5,
                                                             thermal_factor=1000.0),
        "largest spacing 5 cm, cfl 0.5": lambda: sim_case(args.device, "surface_flux", 300, spacing=0.05, cfl=0.5,
                                                          thermal_factor=1000.0),
        **{f"{lv}: {name} spacing {sp * 1e3:g} mm, cfl {cfl:g}, F = 1e3": (
            lambda lv=lv, sp=sp, cfl=cfl: sim_case(args.device, lv, 300, spacing=sp, cfl=cfl, thermal_factor=1000.0))
           for lv in ("sph_air", "sph_air_convection", "paper") for name, sp in (("smallest", 5e-4), ("largest", 0.05))
           for cfl in (1e-3, 0.5)},
        **{f"{lv}: all ice melted (hot plate, warm air{', water bath' if lv in ('paper', 'reference') else ''}; "
           "F = 1e4)": (lambda lv=lv: melt_all_case(args.device, lv))
           for lv in SPH_LEVELS},
        "surface_flux: 5 cm, F = 1e4, ambient transfer 1e5 W/m2K in a -20 C room, cfl 0.5": lambda: sim_case(
            args.device, "surface_flux", 300, spacing=0.05, cfl=0.5, thermal_factor=1.0e4,
            ambient_heat_transfer=1.0e5, ambient_temperature=-20.0),
        **{f"{lv}: 5x air viscosity, outlet 2 K under T_max, 2000 substeps": (lambda lv=lv: sim_case(
            args.device, lv, 2000, buoyancy_t_max=110.0, emitter=sim.EmitterConfig(max_temperature_rise=88.0),
            materials={"air": {"viscosity": 5 * sim.DEFAULT_MATERIALS[sim.Material.AIR].viscosity}}))
           for lv in SPH_LEVELS},
        **{f"{lv}: full-power emitter 2 mm above the ice, F = 1e3, 3000 substeps": (
            lambda lv=lv: sim_case(args.device, lv, 3000, gap=0.002, thermal_factor=1000.0))
           for lv in SPH_LEVELS},
        "paper preset at cfl 0.5, 2000 substeps": lambda: sim_case(args.device, "paper", 2000, cfl=0.5,
                                                                   thermal_factor=100.0),
        **{f"{lv}: 4 worlds (full power still / sweeping, random x2), {args.sph_steps} steps":
           (lambda lv=lv: vector_case(args.device, lv, args.sph_steps, args.max_seconds, checkpoint=ckpt(lv, 4)))
           for lv in SPH_LEVELS},
        # one world (full power held still) for a long episode where four would take too long (a CPU)
        **{f"{lv}: 1 world (full power still), {args.sph_steps} steps":
           (lambda lv=lv: vector_case(args.device, lv, args.sph_steps, args.max_seconds, worlds=1,
                                      checkpoint=ckpt(lv, 1)))
           for lv in SPH_LEVELS},
        **{f"{lv}: emitters touching the ice (2 mm), 4 worlds, {args.sph_steps} steps":
           (lambda lv=lv: vector_case(args.device, lv, args.sph_steps, args.max_seconds, emitter_height=0.002))
           for lv in ("sph_air", "sph_air_convection", "paper")},
        **{f"{lv}: free rigid ice, 4 worlds (full power still / sweeping, random x2), {args.sph_steps} steps":
           (lambda lv=lv: vector_case(args.device, lv, args.sph_steps, args.max_seconds, free_ice=True))
           for lv in ("sph_air", "paper")},
        f"paper: free rigid ice, emitters touching (2 mm), 4 worlds, {args.sph_steps} steps":
            lambda: vector_case(args.device, "paper", args.sph_steps, args.max_seconds, emitter_height=0.002,
                                free_ice=True),
        "paper: free ice dropped into water under full power, cfl 0.5, 3000 substeps":
            lambda: free_ice_case(args.device, "paper", 3000, drop=True, cfl=0.5, thermal_factor=100.0),
        "sph_air: free ice as wide as the tank spun at 30 rad/s against the walls, 3000 substeps":
            lambda: free_ice_case(args.device, "sph_air", 3000, drop=False, spin=30.0),
        "cfl 0.9 (refused)": lambda: sim.SimConfig(cfl=0.9),
        "outlet at T_max (refused)": lambda: sim_case(args.device, "sph_air_convection", 1, buoyancy_t_max=90.0,
                                                      emitter=sim.EmitterConfig(max_temperature_rise=80.0)),
    }
    if args.only:
        cases = {k: v for k, v in cases.items() if any(o in k for o in args.only)}
    rows = []
    for name, fn in cases.items():
        t0 = time.perf_counter()
        try:
            r = fn()
            outcome = "stable" if r["finite_in_tank"] and r["balance"] < 1e-3 else "FAILED"
            steps = r["steps"] if isinstance(r["steps"], str) else f"{r['steps']} steps"
            detail = (f"{steps}, energy closed to {r['balance']:.1e}, melted {r['melted_g']:.2f} g"
                      + (f", score {r['score']:.2f}" if np.isfinite(r["score"]) else ""))
        except ValueError as exc:
            outcome, detail = "refused", str(exc).split(";")[0][:110]
        except Exception as exc:  # noqa: BLE001 - the table records any failure
            outcome, detail = "FAILED", f"{type(exc).__name__}: {exc}"[:110]
            traceback.print_exc()
        rows.append(dict(case=name, outcome=outcome, detail=detail, wall_s=f"{time.perf_counter() - t0:.1f}",
                         machine=args.machine, date=dt.date.today().isoformat()))
        print(f"{outcome:8s} {name}: {detail}")
    write_results(results, rows)


def write_results(results: Path, rows: list[dict]) -> None:
    """Merge ``rows`` into results/extremes.csv by case (other cases are kept) and rewrite extremes.md."""
    results.mkdir(parents=True, exist_ok=True)
    path = results / "extremes.csv"
    if path.exists():  # keep the cases not rerun this time
        with path.open() as f:
            names = {r["case"] for r in rows}
            rows = [r for r in csv.DictReader(f) if r["case"] not in names] + rows
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md = ["| case | outcome | detail | wall [s] | machine |", "|---|---|---|---|---|"]
    md += [f"| {r['case']} | {r['outcome']} | {r['detail']} | {r['wall_s']} | {r['machine']} |" for r in rows]
    machines = sorted({(r["machine"], r["date"]) for r in rows})
    write_text(results / "extremes.md", "\n".join(md) + "\n\nMachines: " + ", ".join(f"{m} ({d})" for m, d in machines)
                                         + ".\n")


if __name__ == "__main__":
    main()

"""References of the surface-flux level for the column level's agreement tests (tests/test_column.py).

* For each letter the scripted tracer runs a seeded 400-step IceCarve-v2 episode at the ``surface_flux`` level;
  the emitter's position and power after every step, the final carved-depth map, target map, melted mass and the
  ledger's jet heat are stored.
* ``still``: the emitter held still at full power for STILL_STEPS steps (action (0, 0, 1) from a seeded reset):
  the jets' cumulative heat into the ice after every step.
* ``still_fine``: the same on a block of half the width (:data:`HALF_BLOCK`, the emitter over its centre) at
  1.25 mm (:data:`FINE_SPACING`), where the two levels' pits are resolved (benchmarks/column_still.py shows them
  converge toward each other as the spacing shrinks): the jets' cumulative heat after every step.
* ``random``: a seeded random-action episode of RANDOM_STEPS steps: the actions and the melted mass.

All go to ``tests/data/column_reference.npz`` with a hash of the task configuration, so the tests replay the
actions open loop at the column level in seconds and notice a stale file.

    python -m benchmarks.column_reference
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401  (registers IceCarve-v2)
from agents.baselines import make_policy

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "column_reference.npz"
LETTERS = ("A", "O", "X")
STEPS = 400
STILL_STEPS = 60
RANDOM_STEPS = 200
#: (block size [m], reset seed, map resolution) of the still emitter over a block of half the default width: the
#: seed is the first that starts the emitter within 0.1 of its range from the centre
HALF_BLOCK = ((0.08, 0.08, 0.02), 39, 16)
#: Spacing [m] of the fine still-emitter reference
FINE_SPACING = 0.00125


def _changed_fields(obj) -> dict:
    """A dataclass's fields that differ from their defaults (nested dataclasses likewise), as text: a field added
    later with a default leaves the hash as it was."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        if dataclasses.is_dataclass(v):
            sub = _changed_fields(v)
            if sub:
                out[f.name] = sub
        elif v != default:
            out[f.name] = repr(v)
    return out


def config_hash(cfg) -> str:
    """sha256 (16 hex digits) of the task's EnvConfig and the SimConfig it makes (the fields that differ from
    their defaults): what the references depend on."""
    text = json.dumps([_changed_fields(cfg), _changed_fields(cfg.sim_config())], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def record(letter: str, device: str) -> dict[str, np.ndarray]:
    env = gym.make("IceCarve-v2", preset="surface_flux", device=device, target=letter, horizon=STEPS)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    policy = make_policy("trace", env)
    pos, power = [], []
    for _ in range(STEPS):
        obs, _, term, trunc, _ = env.step(policy(obs))
        st = u.sim.emitter_state(0)
        pos.append(st["position"].copy())
        power.append(st["power"].copy())
        if term or trunc:
            break
    led = u.sim.energy_ledger()
    out = dict(position=np.array(pos), power=np.array(power), depth=u.sim.depth_map().copy(),
               target=(obs["target"][0] > 0.5), melted_mass=max(led["melted_mass"], led["drained_mass"]),
               heat_emitter=led["heat_emitter"], config_hash=config_hash(u.cfg))
    env.close()
    return out


def still_episode(preset: str, device: str | None, spacing: float | None = None, block: tuple | None = None,
                  steps: int = STILL_STEPS):
    """The emitter held still at full power (action (0, 0, 1)) for ``steps`` steps: over the default block from
    the seeded reset seed 1, or over ``block`` = (block size [m], seed, map resolution) (:data:`HALF_BLOCK`).
    Returns (cumulative jet heat [J] after each step, melted mass [kg] after each step, the task's EnvConfig)."""
    task = {} if block is None else dict(block_size=block[0], map_resolution=block[2])
    if spacing is not None:
        task["spacing"] = spacing
    env = gym.make("IceCarve-v2", preset=preset, device=device, target="A", horizon=steps, **task)
    env.reset(seed=1 if block is None else block[1])
    heat, melted = [], []
    for _ in range(steps):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
        heat.append(info["heat_injected"])
        melted.append(info["melted_mass"])
    cfg = env.unwrapped.cfg
    env.close()
    return np.array(heat), np.array(melted), cfg


def record_still(device: str, fine: bool = False) -> dict[str, np.ndarray]:
    heat, _, cfg = (still_episode("surface_flux", device, FINE_SPACING, HALF_BLOCK) if fine
                  else still_episode("surface_flux", device))
    return dict(heat=heat, config_hash=config_hash(cfg))


def record_random(device: str) -> dict[str, np.ndarray]:
    env = gym.make("IceCarve-v2", preset="surface_flux", device=device, target="O", horizon=RANDOM_STEPS)
    env.reset(seed=2)
    actions = np.random.default_rng(2).uniform(-1.0, 1.0, (RANDOM_STEPS, 3)).astype(np.float32)
    for a in actions:
        _, _, _, _, info = env.step(a)
    out = dict(actions=actions, melted_mass=info["melted_mass"], heat_emitter=info["heat_injected"],
               config_hash=config_hash(env.unwrapped.cfg))
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.column_reference", description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--only", nargs="+", choices=[*LETTERS, "still", "still_fine", "random"],
                    help="record these entries only, keeping the others of the existing file")
    args = ap.parse_args()
    only = set(args.only or [*LETTERS, "still", "still_fine", "random"])
    data = {}
    if args.only and Path(args.out).exists():
        with np.load(args.out) as z:
            data = {k: z[k] for k in z.files}
    for letter in [x for x in LETTERS if x in only]:
        r = record(letter, args.device)
        data.update({f"{letter}.{k}": np.asarray(v) for k, v in r.items()})
        print(f"{letter}: {len(r['power'])} steps, melted {1e3 * r['melted_mass']:.2f} g, "
              f"jet {r['heat_emitter']:.1f} J")
    for name in [x for x in ("still", "still_fine") if x in only]:
        r = record_still(args.device, fine=name == "still_fine")
        data.update({f"{name}.{k}": np.asarray(v) for k, v in r.items()})
        print(f"{name}: jet heat {r['heat'][-1]:.2f} J after {STILL_STEPS} steps")
    if "random" in only:
        r = record_random(args.device)
        data.update({f"random.{k}": np.asarray(v) for k, v in r.items()})
        print(f"random: melted {1e3 * r['melted_mass']:.3f} g, jet {r['heat_emitter']:.1f} J")
    np.savez_compressed(args.out, **data)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

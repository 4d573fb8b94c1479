"""Seeded evaluation of IceCarve-v2 policies (scripted baselines or saved SB3 models): a table, CSV and JSON.

    python -m agents.evaluate --policies trace greedy random idle --targets A B C --episodes 3 \\
        --preset surface_flux --device cpu --out benchmarks/results/baselines [--video-dir DIR] \\
        [--model PATH.zip --algo ppo] [--max-steps N]

Episode ``i`` of every policy and target is reset with seed ``seed + i`` (the same emitter start for every
policy: paired comparisons), and the random policy's generator is seeded with it too. Only the environment's
public interface is used: ``gym.make``, ``reset``, ``step``, ``render``, the spaces, ``info`` and
``env.unwrapped.cfg``.

Per-episode values (from the final step's ``info`` and observation):

- ``score``: the match score ``info["score"]``; ``iou``: ``info["iou"]``;
- ``depth_error_mm``: ``info["depth_error"]`` (mean |carved - target depth| over all cells) in mm;
- ``energy_kj``: ``info["heat_injected"] / 1000`` (physical emitter heat, kJ);
- ``off_target_mm``: off-target melt, the mean carved depth [mm] over the map cells outside the target
  (``obs["target"] < 0.5``) in the final observation (``obs["depth"] * 2 * target_depth``; the observation clips
  depth at twice the target depth, so does this);
- ``return``: the sum of rewards; ``steps``: env steps taken; ``wall_s``: wall-clock seconds of the episode's
  steps (policy + env, without video rendering).

The summary (:func:`summarise`) has one row per policy and target, and per policy an ``"all"`` row over every
target when there are several, with :data:`SUMMARY_COLUMNS`: means and population standard deviations
(``ddof=0``; 0 for a single episode).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import icecarve_env  # noqa: F401  (registers IceCarve-v2)

from .baselines import PLANNER_NAMES, POLICY_NAMES, RandomPolicy, make_policy
from .files import write_csv, write_text

__all__ = ["EPISODE_COLUMNS", "SUMMARY_COLUMNS", "evaluate", "load_sb3_policy", "main", "print_table", "summarise",
           "write_results"]

#: Metrics measured per episode; each gets a ``_mean`` and ``_std`` column in the summary.
METRICS: tuple[str, ...] = ("score", "iou", "depth_error_mm", "energy_kj", "off_target_mm", "return")

#: Columns of one per-episode row returned by :func:`evaluate`.
EPISODE_COLUMNS: tuple[str, ...] = ("policy", "target", "episode", "seed", *METRICS, "steps", "terminated",
                                    "truncated", "unstable", "wall_s")

#: Columns of one summary row returned by :func:`summarise` (and of the CSV, before its metadata columns).
SUMMARY_COLUMNS: tuple[str, ...] = (
    "policy", "target", "episodes",
    "score_mean", "score_std", "iou_mean", "iou_std", "depth_error_mm_mean", "depth_error_mm_std",
    "energy_kj_mean", "energy_kj_std", "off_target_mm_mean", "off_target_mm_std",
    "steps_mean", "wall_s_mean", "return_mean", "return_std",
)

#: Metadata columns appended to every CSV row by :func:`write_results`.
META_COLUMNS: tuple[str, ...] = ("preset", "device", "max_steps", "n_emitters", "seed", "machine", "date")

SB3_ALGOS: tuple[str, ...] = ("ppo", "sac", "a2c", "td3", "ddpg")


# Policies -------------------------------------------------------------------------------------------------------
def load_sb3_policy(path: str | os.PathLike, algo: str = "ppo") -> tuple[Callable[[Any], np.ndarray], Any]:
    """Loads a saved Stable-Baselines3 model as a deterministic ``policy(obs) -> action``.

    Args:
        path: the model's ``.zip``.
        algo: its algorithm, one of :data:`SB3_ALGOS`.

    Returns:
        ``(policy, model)``; the model's ``observation_space`` / ``action_space`` tell which env it needs.

    Raises:
        ImportError: stable_baselines3 is not installed.
        ValueError: unknown algorithm.
    """
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("loading a model needs stable-baselines3 (pip install 'icecarve[agents]')") from exc
    classes = {"ppo": sb3.PPO, "sac": sb3.SAC, "a2c": sb3.A2C, "td3": sb3.TD3, "ddpg": sb3.DDPG}
    if algo.lower() not in classes:
        raise ValueError(f"unknown algo {algo!r}; valid: {list(SB3_ALGOS)}")
    model = classes[algo.lower()].load(str(path), device="cpu")

    def policy(obs: Any) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)

    return policy, model


def _model_env_kwargs(model: Any) -> dict[str, Any]:
    """The env keywords a loaded SB3 model needs: its observation layout and number of emitters."""
    obs_mode = "dict" if isinstance(model.observation_space, gym.spaces.Dict) else "flat"
    return {"obs_mode": obs_mode, "n_emitters": int(model.action_space.shape[0]) // 3}


def _check_spaces(model: Any, env: gym.Env, path: Any) -> None:
    if model.observation_space != env.observation_space or model.action_space != env.action_space:
        raise ValueError(f"model {path} was trained on different spaces than this env:\n"
                         f"  model: {model.observation_space}, {model.action_space}\n"
                         f"  env:   {env.observation_space}, {env.action_space}\n"
                         "(match --preset / --n-emitters and the training task's keywords)")


def read_sidecar(model_path: str | os.PathLike) -> dict[str, Any] | None:
    """The sidecar json next to a model (``name.zip`` -> ``name.json``: algo, env_id, env_kwargs), or None."""
    p = Path(model_path).with_suffix(".json")
    if not p.exists():
        return None
    data = json.loads(p.read_text())
    if not isinstance(data, dict) or not isinstance(data.get("env_kwargs", {}), dict):
        raise ValueError(f"{p}: a model sidecar is a json object with 'algo', 'env_id' and 'env_kwargs' (a dict)")
    return data


#: ``--targets held_out``: the committed held-out masks of icecarve_env.splits
HELD_OUT = "held_out"


def expand_targets(targets: Sequence[Any]) -> list[tuple[str, Any]]:
    """(label, spec) per target; ``"held_out"`` stands for the committed held-out masks (labels their names)."""
    out: list[tuple[str, Any]] = []
    for t in targets:
        if isinstance(t, str) and t == HELD_OUT:
            from icecarve_env.splits import held_out_masks

            out += [(name.split(":", 1)[1], mask) for name, mask in held_out_masks().items()]
        else:
            out.append((str(t), t))
    return out


# Evaluation -----------------------------------------------------------------------------------------------------
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "x"


def _run_episode(env: gym.Env, policy: Callable[[Any], np.ndarray], seed: int, target: str,
                 frames: list | None) -> dict[str, Any]:
    obs, info = env.reset(seed=seed, options={"target": target})
    if isinstance(policy, RandomPolicy):
        policy.reset(seed=seed)
    elif hasattr(policy, "reset"):
        policy.reset()
    if frames is not None:
        frames.append(env.render())
    total, steps, wall = 0.0, 0, 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        wall += time.perf_counter() - t0
        total += float(reward)
        steps += 1
        if frames is not None:
            frames.append(env.render())
    cfg = env.unwrapped.cfg
    if isinstance(obs, dict):
        depth, mask = obs["depth"][0], obs["target"][0]
    else:
        nx, ny = cfg.resolution
        depth, mask = obs[: nx * ny].reshape(ny, nx), obs[nx * ny: 2 * nx * ny].reshape(ny, nx)
    outside = mask < 0.5
    carved_mm = np.asarray(depth, dtype=np.float64) * 2.0 * cfg.target_depth * 1000.0
    return {
        "score": float(info["score"]),
        "iou": float(info["iou"]),
        "depth_error_mm": 1000.0 * float(info["depth_error"]),
        "energy_kj": float(info["heat_injected"]) / 1000.0,
        "off_target_mm": float(carved_mm[outside].mean()) if outside.any() else 0.0,
        "return": total,
        "steps": steps,
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "unstable": bool(info.get("unstable", False)),
        "wall_s": wall,
    }


def evaluate(policy_names: Sequence[str], targets: Sequence[str], episodes: int = 3, seed: int = 0,
             preset: str = "surface_flux", device: str | None = None, max_steps: int | str | None = None,
             n_emitters: int = 1, video_dir: str | os.PathLike | None = None, model: str | os.PathLike | None = None,
             algo: str = "ppo", env_kwargs: dict[str, Any] | None = None, verbose: bool = False,
             planner_options: dict[str, Any] | None = None) -> list[dict]:
    """Runs ``episodes`` seeded episodes per policy and target.

    Args:
        policy_names: scripted policies (:data:`agents.baselines.POLICY_NAMES`) and planners (``"planner"``,
            rows labelled ``"planner:<init>"``).
        targets: target specs (``"A"``, ``"digit:7"``, ``"ring"``, ...), set with ``reset(options={"target": ...})``;
            ``"held_out"`` stands for the committed held-out masks (``icecarve_env.splits``).
        episodes: episodes per policy and target; episode ``i`` is reset with seed ``seed + i``.
        seed: first seed.
        preset: simulator preset of the env.
        device: Warp device (``"cpu"``, ``"cuda:0"``; None: the default).
        max_steps: episode length, the env's ``horizon`` (an int, or "auto": sized to each target); None: the env's
            default (400).
        n_emitters: emitters of the scripted policies' env (a model's env takes the model's count).
        video_dir: if given, one mp4 per episode is written there (``{policy}_{target}_ep{i}.mp4``).
        model: a saved SB3 model (``.zip``) to evaluate too, as policy ``"{algo}:{file stem}"``.
        algo: the model's algorithm (:data:`SB3_ALGOS`).
        env_kwargs: more task keywords for ``gym.make`` (``EnvConfig`` fields), for every env.
        verbose: print one line per episode.
        planner_options: options of agents.planner.plan for "planner" (``init``, ``iterations``, ...).

    Returns:
        Per-episode rows (dicts with :data:`EPISODE_COLUMNS`), in the order policy, target, episode.

    Raises:
        ValueError: unknown policy names, no policy, no target, or a model whose spaces do not match its env.
    """
    unknown = [p for p in policy_names if p not in POLICY_NAMES + PLANNER_NAMES]
    if unknown:
        raise ValueError(f"unknown policies {unknown}; valid: {list(POLICY_NAMES + PLANNER_NAMES)} (or pass a "
                         f"model)")
    if not policy_names and model is None:
        raise ValueError("nothing to evaluate: give policy names and/or a model")
    if not targets:
        raise ValueError("give at least one target")
    targets = expand_targets(targets)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    render_mode = "rgb_array" if video_dir is not None else None
    make_kw: dict[str, Any] = dict(env_kwargs or {}, preset=preset, device=device, render_mode=render_mode,
                                   target=targets[0][1])
    if max_steps is not None:
        make_kw["horizon"] = max_steps if max_steps == "auto" else int(max_steps)

    envs: dict[tuple, gym.Env] = {}

    def env_for(**extra: Any) -> gym.Env:
        key = tuple(sorted(extra.items()))
        if key not in envs:
            envs[key] = gym.make("IceCarve-v2", **{**make_kw, **extra})
        return envs[key]

    rows: list[dict] = []
    try:
        jobs: list[tuple[str, gym.Env, Callable[[Any], np.ndarray]]] = []
        for name in policy_names:
            env = env_for(n_emitters=n_emitters)
            if name in PLANNER_NAMES:
                opts = dict(planner_options or {})
                jobs.append((f"{name}:{opts.get('init', 'trace')}", env,
                             make_policy(name, env, seed=seed, progress=False, **opts)))
            else:
                jobs.append((name, env, make_policy(name, env, seed=seed)))
        if model is not None:
            policy, sb3_model = load_sb3_policy(model, algo)
            env = env_for(**_model_env_kwargs(sb3_model))
            _check_spaces(sb3_model, env, model)
            jobs.append((f"{algo.lower()}:{Path(model).stem}", env, policy))
        for name, env, policy in jobs:
            for label, target in targets:
                for i in range(episodes):
                    frames: list | None = [] if video_dir is not None else None
                    row = {"policy": name, "target": label, "episode": i, "seed": seed + i}
                    row.update(_run_episode(env, policy, seed + i, target, frames))
                    rows.append(row)
                    if frames is not None:
                        import imageio.v2 as imageio

                        Path(video_dir).mkdir(parents=True, exist_ok=True)
                        path = Path(video_dir) / f"{_safe(name)}_{_safe(label)}_ep{i}.mp4"
                        imageio.mimsave(path, frames, fps=env.metadata.get("render_fps", 10))
                    if verbose:
                        print(f"{name:>8} {label:>6} ep {i} (seed {seed + i}): score {row['score']:.3f} "
                              f"IoU {row['iou']:.3f} steps {row['steps']} {row['wall_s']:.1f} s", flush=True)
    finally:
        for env in envs.values():
            env.close()
    return rows


def summarise(rows: Sequence[dict]) -> list[dict]:
    """Mean and standard deviation (ddof=0) of every metric per policy and target.

    Args:
        rows: per-episode rows from :func:`evaluate`.

    Returns:
        Summary rows with :data:`SUMMARY_COLUMNS`, per policy in first-seen target order, followed by a
        ``target="all"`` row over all of that policy's episodes when it saw several targets.
    """
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["target"]), []).append(r)
    policies = list(dict.fromkeys(r["policy"] for r in rows))

    def stats(policy: str, target: str, rs: list[dict]) -> dict:
        out: dict[str, Any] = {"policy": policy, "target": target, "episodes": len(rs)}
        for m in METRICS:
            v = np.array([float(r[m]) for r in rs])
            out[f"{m}_mean"] = float(v.mean())
            out[f"{m}_std"] = float(v.std())
        out["steps_mean"] = float(np.mean([r["steps"] for r in rs]))
        out["wall_s_mean"] = float(np.mean([r["wall_s"] for r in rs]))
        return {c: out[c] for c in SUMMARY_COLUMNS}

    summary = []
    for p in policies:
        keys = [k for k in groups if k[0] == p]
        summary += [stats(p, t, groups[(p, t)]) for _, t in keys]
        if len(keys) > 1:
            summary.append(stats(p, "all", [r for k in keys for r in groups[k]]))
    return summary


# Output ---------------------------------------------------------------------------------------------------------
_TABLE = (("score", "score", 3), ("IoU", "iou", 3), ("depth err [mm]", "depth_error_mm", 2),
          ("energy [kJ]", "energy_kj", 2), ("off-target [mm]", "off_target_mm", 3))


def print_table(summary: Sequence[dict], file: Any = None) -> None:
    """Prints the summary as a table (with rich when it is installed, else plain text).

    Args:
        summary: rows from :func:`summarise`.
        file: where to print (default stdout).
    """
    file = file or sys.stdout
    head = ["policy", "target", "n"] + [h for h, _, _ in _TABLE] + ["steps", "wall [s]"]
    body = [[r["policy"], r["target"], str(r["episodes"])]
            + [f"{r[f'{k}_mean']:.{d}f} ± {r[f'{k}_std']:.{d}f}" for _, k, d in _TABLE]
            + [f"{r['steps_mean']:.0f}", f"{r['wall_s_mean']:.1f}"] for r in summary]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
        line = "  ".join(h.ljust(w) if i < 2 else h.rjust(w) for i, (h, w) in enumerate(zip(head, widths, strict=True)))
        print(line, file=file)
        print("-" * len(line), file=file)
        for b in body:
            print("  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                            for i, (c, w) in enumerate(zip(b, widths, strict=True))), file=file)
        return
    table = Table(*head)
    for b in body:
        table.add_row(*b)
    tty = hasattr(file, "isatty") and file.isatty()
    Console(file=file, width=None if tty else 160).print(table)


def write_results(summary: Sequence[dict], rows: Sequence[dict], out: str | os.PathLike,
                  meta: dict[str, Any]) -> tuple[Path, Path]:
    """Writes ``{out}.csv`` (summary rows + :data:`META_COLUMNS`) and ``{out}.json`` (meta, summary, episodes).

    Args:
        summary: rows from :func:`summarise`.
        rows: per-episode rows from :func:`evaluate`.
        out: output path without suffix (a ``.csv`` / ``.json`` suffix is dropped).
        meta: run metadata; the :data:`META_COLUMNS` keys go into every CSV row.

    Returns:
        The CSV and JSON paths.
    """
    out = Path(out)
    if out.suffix in (".csv", ".json"):
        out = out.with_suffix("")
    out.parent.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out.with_name(out.name + ".csv"), out.with_name(out.name + ".json")
    columns = list(SUMMARY_COLUMNS) + list(META_COLUMNS)
    write_csv(csv_path, columns, ({**{c: _fmt(r[c]) for c in SUMMARY_COLUMNS},
                                   **{c: meta.get(c, "") for c in META_COLUMNS}} for r in summary))
    write_text(json_path, json.dumps({"meta": meta, "summary": list(summary), "episodes": list(rows)}, indent=1) + "\n")
    return csv_path, json_path


def _fmt(v: Any) -> Any:
    return f"{v:.6g}" if isinstance(v, float) else v


# CLI ------------------------------------------------------------------------------------------------------------
def horizon_arg(text: str) -> int | str:
    """argparse type of an episode length: a positive number of env steps, or 'auto'."""
    if text == "auto":
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"a positive number of steps or 'auto', got {text!r}")
    return n


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number > 0, got {text!r}") from None
    if not (np.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"a number > 0, got {text!r}")
    return x


def count_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, least: int) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"an integer >= {least}, got {text!r}") from None
    if n < least:
        raise argparse.ArgumentTypeError(f"an integer >= {least}, got {text!r}")
    return n


def task_arg(text: str) -> tuple[str, Any]:
    """argparse type of one task keyword, KEY=VALUE (VALUE a Python literal, else a string)."""
    import ast

    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"a task keyword is KEY=VALUE (an EnvConfig field), got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="*", default=None, choices=POLICY_NAMES + PLANNER_NAMES,
                    help="scripted policies and the gradient planner (default: the scripted ones, or none when "
                         "--model is given)")
    ap.add_argument("--planner-init", default="trace", choices=("trace", "raster"),
                    help="the planner's initial path (default trace)")
    ap.add_argument("--planner-iterations", type=count_int, default=30,
                    help="the planner's Adam iterations per episode (default 30)")
    ap.add_argument("--targets", nargs="+", default=None,
                    help="target specs; 'held_out' = the committed held-out masks (default: held_out with a model, "
                         "else A B C)")
    ap.add_argument("--episodes", type=positive_int, default=3, help="episodes per policy and target (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first episode (episode i: seed + i)")
    ap.add_argument("--preset", default=None,
                    help="simulator preset (default: the model's sidecar's, else surface_flux)")
    ap.add_argument("--device", default=None, help="Warp device: cpu, cuda:0 (default: Warp's default)")
    ap.add_argument("--n-emitters", type=positive_int, default=1,
                    help="emitters for the scripted policies (default 1)")
    ap.add_argument("--max-steps", type=horizon_arg, default=None,
                    help="episode length: a number of steps or 'auto' (sized to each target; default: the env's 400)")
    ap.add_argument("--out", default="benchmarks/results/baselines",
                    help="output path without suffix: writes OUT.csv and OUT.json (default %(default)s)")
    ap.add_argument("--video-dir", default=None, help="write one mp4 per episode here")
    ap.add_argument("--model", default=None, help="a saved Stable-Baselines3 model (.zip) to evaluate")
    ap.add_argument("--algo", default=None, choices=SB3_ALGOS,
                    help="the model's algorithm (default: its sidecar's, else ppo)")
    ap.add_argument("--task", nargs="+", default=[], metavar="KEY=VALUE", type=task_arg,
                    help="task keywords of every env (EnvConfig fields), e.g. score_threshold=1.0 (over a sidecar's)")
    ap.add_argument("--machine", default=None, help="machine label for the results (default: DEVICE-NCORE)")
    ap.add_argument("--quiet", action="store_true", help="no per-episode lines")
    return ap


def main(argv: Sequence[str] | None = None) -> list[dict]:
    """Command line entry point: evaluates, prints the table, writes CSV and JSON.

    Args:
        argv: arguments (default ``sys.argv[1:]``).

    Returns:
        The summary rows.
    """
    ap = _parser()
    args = ap.parse_args(argv)
    if args.model is not None and not Path(args.model).is_file():
        ap.error(f"argument --model: no such model file {args.model!r}")
    policies = args.policies if args.policies is not None else ([] if args.model else list(POLICY_NAMES))
    # A model's sidecar json (agents/models/<name>.json) gives its algorithm and the task it was trained on: every
    # policy of this run is evaluated on that task, so the comparison is like for like.
    side = read_sidecar(args.model) if args.model else None
    env_kwargs = dict((side or {}).get("env_kwargs", {}), **dict(args.task))
    args.algo = args.algo or (side or {}).get("algo", "ppo")
    preset, horizon = env_kwargs.pop("preset", "surface_flux"), env_kwargs.pop("horizon", None)
    args.preset = args.preset or preset
    args.max_steps = args.max_steps or horizon  # flags win over the sidecar
    if args.targets is None:
        args.targets = [HELD_OUT] if args.model else ["A", "B", "C"]
    rows = evaluate(policies, args.targets, episodes=args.episodes, seed=args.seed, preset=args.preset,
                    device=args.device, max_steps=args.max_steps, n_emitters=args.n_emitters,
                    video_dir=args.video_dir, model=args.model, algo=args.algo, env_kwargs=env_kwargs,
                    verbose=not args.quiet,
                    planner_options=dict(init=args.planner_init, iterations=args.planner_iterations))
    summary = summarise(rows)
    device = args.device or "default"
    meta = {
        "preset": args.preset, "device": device, "max_steps": args.max_steps or icecarve_env.DEFAULT_HORIZON,
        "n_emitters": args.n_emitters, "seed": args.seed, "episodes": args.episodes, "targets": list(args.targets),
        "machine": args.machine or f"{device.split(':')[0]}-{os.cpu_count()}core",
        "date": _dt.date.today().isoformat(), "model": args.model, "algo": args.algo if args.model else None,
        "env_kwargs": env_kwargs,
        "command": "python -m agents.evaluate " + " ".join(sys.argv[1:] if argv is None else argv),
    }
    print_table(summary)
    csv_path, json_path = write_results(summary, rows, args.out, meta)
    print(f"wrote {csv_path} and {json_path}")
    return summary


if __name__ == "__main__":
    main()

"""Train a PPO (or SAC) agent on IceCarve-v2 with Stable-Baselines3: one script, read top to bottom.

    python -m agents.train --algo ppo --targets square --timesteps 20000 --n-envs 2 --log-dir out/runs/ppo_square

The steps below follow each other in ``main``: arguments -> hyperparameters (``agents/hyperparams/{algo}.yml``,
rl-baselines3-zoo's format, the ``IceCarve-v2`` entry; CLI flags override it) -> environments (``--n-envs`` > 1:
``SubprocVecEnv`` with the ``spawn`` start method; ``--batched``: all training envs as worlds of one simulation,
``gym.make_vec``'s batched env through ``agents.vecenv.SB3VecEnv`` -- the fast path on a GPU) -> model (new,
or ``--resume`` from a checkpoint) -> callbacks
(TensorBoard score/IoU, checkpoints, evaluation) -> learn (with a progress bar) -> save -> final seeded evaluation
of the policy's mean action and of its samples (optionally against the random policy, ``--compare-random``)
-> learning-curve plot.

Everything goes into ``--log-dir``:

- ``tb/``: TensorBoard logs (``tensorboard --logdir <log-dir>/tb``), with ``rollout/ep_score_mean``,
  ``rollout/ep_iou_mean`` and ``eval/score`` / ``eval/iou`` next to SB3's own curves;
- ``monitor/``: SB3 ``Monitor`` files of the training and evaluation envs (return, length, score, IoU, target);
- ``episodes.csv``: every finished training episode with the timestep it ended at (appended to on resume);
- ``checkpoints/{algo}_{steps}_steps.zip``: every ``--checkpoint-freq`` timesteps;
- ``eval/``: EvalCallback's ``evaluations.npz`` and ``best_model.zip``; ``eval.csv``: timesteps, return, score, IoU;
- ``final_model.zip``, ``final_eval.csv`` (policy, target, episodes, score_mean, ...), ``learning_curve.png``,
  ``config.yml`` (the resolved arguments and hyperparameters).

``--timesteps`` is the run's total budget: a resumed run trains what the checkpoint has left of it.
Only the environment's public interface is used: ``gym.make`` / ``gym.make_vec``, spaces, ``reset``, ``step``, info.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.evaluate import count_int, horizon_arg, positive_float, positive_int
from agents.files import replacing, save_model, write_csv, write_json, write_text

# torch, Stable-Baselines3 and yaml (the agents extra) are imported where they are used: --help and the flags'
# checks need none of them.

ENV_ID = "icecarve_env:IceCarve-v2"  # "module:id" imports icecarve_env (and registers the env) in every process
HP_KEY = "IceCarve-v2"  # the entry read from the hyperparameter files
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGO_NAMES = ("ppo", "sac")
INFO_KEYWORDS = ("score", "iou", "target")  # episode-end info written by Monitor next to return and length
#: Keys of the zoo format that configure the run rather than the algorithm (handled here, not passed to it).
RUN_KEYS = ("n_envs", "n_timesteps", "policy", "env_kwargs", "monitor_kwargs")
#: Zoo keys this script does not implement (use rl_zoo3.train for them).
ZOO_ONLY_KEYS = ("normalize", "frame_stack", "env_wrapper", "vec_env_wrapper", "callback")
CSV_FIELDS = ["policy", "target", "episodes", "score_mean", "score_std", "iou_mean", "return_mean", "timesteps",
              "wall_s", "machine", "date"]


# 1. Arguments ----------------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line flags; those left at None take their value from the hyperparameter file."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=ALGO_NAMES, default="ppo", help="default: %(default)s")
    p.add_argument("--hyperparams", type=Path, default=None,
                   help="zoo-format yaml; default agents/hyperparams/{algo}.yml (its IceCarve-v2 entry)")
    p.add_argument("--params", nargs="*", default=[], metavar="KEY=VALUE",
                   help="override algorithm hyperparameters, e.g. n_steps=64 gamma=0.98 (values parsed as yaml)")
    p.add_argument("--preset", default=None, help="simulator preset (default: the yaml's, else surface_flux)")
    p.add_argument("--targets", nargs="+", default=None,
                   help="target specs (separate words or one quoted string); each reset draws one, e.g. "
                        "--targets square circle, --targets random_shape "
                        "(default: the yaml's env_kwargs.target)")
    p.add_argument("--horizon", type=horizon_arg, default=None,
                   help="episode length in env steps, or 'auto' (sized to each target; default: the yaml's, else 100)")
    p.add_argument("--obs-mode", choices=["dict", "flat"], default=None,
                   help="dict -> MultiInputPolicy, flat -> MlpPolicy (default: the yaml's, else dict)")
    p.add_argument("--timesteps", type=count_int, default=None,
                   help="total budget; 0: none beyond the warm start (default: the yaml's n_timesteps)")
    p.add_argument("--n-envs", type=positive_int, default=None,
                   help="parallel envs; > 1 runs them in spawned subprocesses (default: the yaml's n_envs)")
    p.add_argument("--batched", action="store_true",
                   help="simulate the training envs as worlds of one batched simulation (gym.make_vec) instead of "
                        "one process each; use it with --sim-device cuda:0")
    p.add_argument("--seed", type=int, default=0, help="default: %(default)s")
    p.add_argument("--device", default="cpu", help="torch device of the policy (SB3; default: %(default)s)")
    p.add_argument("--sim-device", default=None, help="Warp device of the simulator (default: Warp's)")
    p.add_argument("--log-dir", type=Path, default=None, help="default: out/runs/{algo} (out/ is git-ignored)")
    p.add_argument("--checkpoint-freq", type=count_int, default=5000,
                   help="timesteps between checkpoints (0: none; default: %(default)s)")
    p.add_argument("--eval-freq", type=count_int, default=2000,
                   help="timesteps between evaluations (0: none; default: %(default)s)")
    p.add_argument("--eval-episodes", type=positive_int, default=3,
                   help="episodes per evaluation and in the final one (default: %(default)s)")
    p.add_argument("--deterministic-eval", action=argparse.BooleanOptionalAction, default=True,
                   help="periodic evaluations act with the policy's mean action (else they sample from it)")
    p.add_argument("--compare-random", action="store_true",
                   help="also evaluate the random policy on the final evaluation's seeded episodes")
    p.add_argument("--resume", type=Path, default=None, help="model .zip to continue training from")
    p.add_argument("--imitate", choices=["stops", "trace"], default=None,
                   help="warm start: DAgger from this scripted teacher before RL ('stops', the memoryless tracer, "
                        "labels any state consistently; agents/imitate.py; the recipe is "
                        "agents/hyperparams/ppo_carve.yml: agents.policies.CarvePolicy with goto actions)")
    p.add_argument("--imitate-iterations", type=positive_int, default=4,
                   help="DAgger iterations (default: %(default)s)")
    p.add_argument("--imitate-episodes", type=positive_int, default=32,
                   help="episodes per iteration (default: %(default)s)")
    p.add_argument("--imitate-epochs", type=positive_int, default=15,
                   help="cloning epochs over all data after each iteration (default: %(default)s)")
    p.add_argument("--imitate-learning-rate", type=positive_float, default=1e-3,
                   help="Adam's learning rate of the cloning (default: %(default)s)")
    p.add_argument("--imitate-n-envs", type=positive_int, default=16,
                   help="batched worlds of the DAgger rollouts (default: %(default)s)")
    p.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=True, help="SB3's (tqdm + rich)")
    args = p.parse_args(argv)
    # Files named by flags must exist before anything is built (a typo fails in a second, not after the envs).
    if args.hyperparams is not None and not args.hyperparams.is_file():
        p.error(f"argument --hyperparams: no such file {str(args.hyperparams)!r}")
    if args.resume is not None:
        found = [q for q in (args.resume, args.resume.with_name(args.resume.name + ".zip")) if q.is_file()]
        if not found:
            p.error(f"argument --resume: no such model file {str(args.resume)!r}")
        args.resume = found[0]
    return args


def check_task(env_kwargs: dict[str, Any], targets: list[Any]) -> None:
    """The task and every target checked before anything is built or written (EnvConfig's and make_target's
    checks, no simulation): SystemExit naming what is wrong."""
    import dataclasses

    from icecarve_env.config import EnvConfig
    from icecarve_env.targets import make_target

    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = sorted(set(env_kwargs) - fields)
    if unknown:
        raise SystemExit(f"agents.train: error: unknown env_kwargs {unknown} (EnvConfig fields: {sorted(fields)})")
    try:
        cfg = EnvConfig(**env_kwargs)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"agents.train: error: the task (--preset, --horizon, --obs-mode, the yaml's env_kwargs): "
                         f"{exc}") from None
    rng = np.random.default_rng(0)
    for t in targets:
        try:
            make_target(t, cfg.resolution, rng)
        except ValueError as exc:
            raise SystemExit(f"agents.train: error: argument --targets: {exc}") from None


def algo_class(name: str) -> type:
    """The Stable-Baselines3 class of ``name`` (:data:`ALGO_NAMES`)."""
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[name]


# 2. Hyperparameters -----------------------------------------------------------------------------------------------
def load_hyperparams(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """Reads the zoo-format entry and applies the CLI overrides.

    Returns:
        ``(run, algo_kwargs)``: ``run`` holds n_envs, n_timesteps, policy and env_kwargs (with ``targets``, the list
        of target specs, in place of ``target``); ``algo_kwargs`` go to the SB3 algorithm's constructor.
    """
    import yaml

    path = args.hyperparams or HYPERPARAMS_DIR / f"{args.algo}.yml"
    with open(path) as f:
        entry = dict(yaml.safe_load(f)[HP_KEY])
    unsupported = [k for k in ZOO_ONLY_KEYS if k in entry]
    if unsupported:
        raise ValueError(f"{path}: {unsupported} are not implemented by agents/train.py (use rl_zoo3.train)")
    for item in args.params:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--params takes KEY=VALUE, got {item!r}")
        entry[key] = yaml.safe_load(value)

    env_kwargs = dict(entry.get("env_kwargs") or {})
    env_kwargs["preset"] = args.preset or env_kwargs.get("preset", "surface_flux")
    env_kwargs["horizon"] = args.horizon if args.horizon is not None else env_kwargs.get("horizon", 100)
    env_kwargs["obs_mode"] = args.obs_mode or env_kwargs.get("obs_mode", "dict")
    target = env_kwargs.pop("target", "square")
    targets = [t for item in args.targets for t in item.split()] if args.targets else [target]
    run = {
        "n_envs": args.n_envs if args.n_envs is not None else int(entry.get("n_envs", 1)),
        "n_timesteps": args.timesteps if args.timesteps is not None else int(float(entry["n_timesteps"])),
        # A policy class named by its import path (agents.policies.CarvePolicy), else the observation mode decides
        # it: a Dict space needs MultiInputPolicy.
        "policy": _import_path(entry["policy"], "policy") if "." in str(entry.get("policy", ""))
        else ("MultiInputPolicy" if env_kwargs["obs_mode"] == "dict" else "MlpPolicy"),
        "env_kwargs": env_kwargs,
        "targets": targets,
    }
    algo_kwargs = {k: _schedule(k, v) for k, v in entry.items() if k not in RUN_KEYS}
    if isinstance(algo_kwargs.get("train_freq"), list):
        algo_kwargs["train_freq"] = tuple(algo_kwargs["train_freq"])
    pk = algo_kwargs.get("policy_kwargs")
    if isinstance(pk, str):  # rl-zoo3's form: a Python expression (the zoo evaluates it the same way)
        pk = algo_kwargs["policy_kwargs"] = eval(pk, {"__builtins__": __builtins__})  # noqa: S307 - our own yaml
    if isinstance(pk, dict) and isinstance(pk.get("features_extractor_class"), str):
        # a class named by its import path in the yaml, e.g. agents.extractors.CarveCNN
        cls = _import_path(pk["features_extractor_class"], "policy_kwargs.features_extractor_class")
        algo_kwargs["policy_kwargs"] = {**pk, "features_extractor_class": cls}
    return run, algo_kwargs


def _plain(v: Any) -> Any:
    """A value as yaml can write it: classes by their import path, schedules and other callables by repr."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, type):
        return f"{v.__module__}.{v.__qualname__}"
    return repr(v) if callable(v) else v


def _import_path(path: str, what: str) -> type:
    """The class a yaml names by its import path (``agents.policies.CarvePolicy``)."""
    import importlib

    module, _, name = str(path).rpartition(".")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise SystemExit(f"{what} {path!r} does not name an importable class: {exc}") from exc


def _schedule(key: str, value: Any) -> Any:
    """Zoo's ``lin_<v>`` schedule strings (learning_rate, clip_range) as SB3 schedules: linear from v to 0."""
    if key in ("learning_rate", "clip_range") and isinstance(value, str) and value.startswith("lin_"):
        start = float(value[len("lin_"):])
        return lambda progress_remaining: progress_remaining * start
    return value


# 3. Environments --------------------------------------------------------------------------------------------------
class TargetSet(gym.Wrapper):
    """Draws each episode's target from a list of specs at reset (``reset(options={"target": spec})``).

    The draw uses a generator seeded by ``reset(seed=...)`` (the env's own ``np_random`` is only seeded inside
    its reset, after the target has to be chosen); an explicit ``options["target"]`` wins.
    """

    def __init__(self, env: gym.Env, targets: list[Any]):
        super().__init__(env)
        self.targets = list(targets)
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets the env with a target drawn from the list."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        options.setdefault("target", self.targets[int(self._rng.integers(len(self.targets)))])
        return self.env.reset(seed=seed, options=options)


def make_env(env_kwargs: dict[str, Any], targets: list[Any], sim_device: str | None, monitor_file: str | None):
    """A picklable thunk that builds one monitored IceCarve-v2 env (for DummyVecEnv and spawned subprocesses)."""

    def thunk() -> gym.Env:
        from stable_baselines3.common.monitor import Monitor

        env = gym.make(ENV_ID, target=targets[0], device=sim_device, **env_kwargs)
        if len(targets) > 1:
            env = TargetSet(env, targets)
        return Monitor(env, monitor_file, info_keywords=INFO_KEYWORDS)

    return thunk


def make_vec_env(n_envs: int, env_kwargs: dict, targets: list, sim_device: str | None, monitor_dir: Path,
                 prefix: str, seed: int):
    """``n_envs`` envs (an SB3 VecEnv): in this process for 1, else each in a subprocess started with ``spawn``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [make_env(env_kwargs, targets, sim_device, str(monitor_dir / f"{prefix}_{i}")) for i in range(n_envs)]
    venv = DummyVecEnv(fns) if n_envs == 1 else SubprocVecEnv(fns, start_method="spawn")
    venv.seed(seed)  # env i is reset with seed + i at the first reset
    return venv


def make_batched_env(n_envs: int, env_kwargs: dict, targets: list, sim_device: str | None, monitor_dir: Path,
                     seed: int):
    """``n_envs`` envs as worlds of one simulation (``gym.make_vec``), each episode drawing one of ``targets``."""
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vecenv import SB3VecEnv

    venv = gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode="vector_entry_point", target=list(targets),
                        device=sim_device, **env_kwargs)
    sb3 = SB3VecEnv(venv)
    sb3.seed(seed)  # world i is reset with seed + i at the first reset
    return VecMonitor(sb3, str(monitor_dir / "train_batched"), info_keywords=INFO_KEYWORDS)


# 4. Callbacks: agents/callbacks.py (score and IoU logging, atomic checkpoints and evaluations) -------------------
def _truncate_csv(path: Path, max_timesteps: int) -> None:
    """Drops the rows of a log csv past ``max_timesteps`` (a new or resumed run in the same log dir rewrites them)
    and rows an interrupted write cut off, atomically."""
    if path.exists():
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        keep = rows[:1] + [r for r in rows[1:] if _whole_row(r, len(rows[0])) and float(r[0]) <= max_timesteps]
        with replacing(path) as tmp, open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(keep)


def _whole_row(row: list[str], width: int) -> bool:
    """A log row as written: all its fields, the first (timesteps) a number."""
    if len(row) != width:
        return False
    try:
        float(row[0])
    except ValueError:
        return False
    return True


# 5. Final evaluation ----------------------------------------------------------------------------------------------
def evaluate(policy, env: gym.Env, seeds: list[int]) -> dict[str, float]:
    """Runs one episode per seed with ``policy(obs) -> action``; the means of the episodes' final info.

    Returns:
        episodes, score_mean, score_std, iou_mean, return_mean.
    """
    scores, ious, returns = [], [], []
    for s in seeds:
        obs, info = env.reset(seed=s)
        env.action_space.seed(s)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            done = terminated or truncated
        scores.append(info["score"])
        ious.append(info["iou"])
        returns.append(total)
    return {"episodes": len(seeds), "score_mean": float(np.mean(scores)), "score_std": float(np.std(scores)),
            "iou_mean": float(np.mean(ious)), "return_mean": float(np.mean(returns))}


def machine_name(device: str, sim_device: str | None) -> str:
    """A short name of where this ran, e.g. ``cpu-2core`` or the GPU's name."""
    if "cuda" in device or (sim_device or "").startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(0).replace(" ", "-") if torch.cuda.is_available() else "cuda"
    return f"cpu-{os.cpu_count()}core"


def write_sidecar(path: Path, algo: str, env_kwargs: dict[str, Any]) -> Path:
    """The model's sidecar json (algorithm, env id, env kwargs): what ``agents.evaluate --model`` needs to rebuild
    its env without other flags."""
    return write_json(path, {"algo": algo, "env_id": HP_KEY, "env_kwargs": env_kwargs})


# 6. Learning curve ------------------------------------------------------------------------------------------------
def plot_imitation_curve(csv_path: Path, out: Path) -> Path:
    """Held-out score of the imitating policy after each DAgger iteration, against env steps and wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _read_csv(csv_path)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, key, label in ((axes[0], "env_steps", "env steps"), (axes[1], "wall_s", "wall time [s]")):
        ax.plot(rows[key], rows["held_out_score"], "o-", label="held-out score (mean action)")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("final score, 9 held-out targets")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    with replacing(out, ".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    return out


def plot_learning_curve(log_dir: Path, out: Path, title: str, eval_label: str = "evaluation") -> Path:
    """Episode return and final score vs timesteps: training episodes, evaluations and the random baseline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes, evals, finals = (_read_csv(log_dir / n) for n in ("episodes.csv", "eval.csv", "final_eval.csv"))
    random_rows = [r for r in finals.get("_rows", []) if r["policy"] == "random"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in ((axes[0], "return", "episode return"), (axes[1], "score", "final score")):
        if episodes:
            t, y = episodes["timesteps"], episodes[key]
            ax.plot(t, y, ".", alpha=0.25, color="tab:blue", label="training episodes")
            k = max(1, min(20, len(y) // 5))
            ax.plot(t[k - 1:], np.convolve(y, np.ones(k) / k, mode="valid"), color="tab:blue",
                    label=f"training (mean of {k})")
        if evals:
            ax.errorbar(evals["timesteps"], evals[f"{key}_mean"], yerr=evals[f"{key}_std"], fmt="o-",
                        color="tab:orange", capsize=3, label=eval_label)
        if random_rows:
            ax.axhline(float(random_rows[0][f"{key}_mean"]), ls="--", color="grey", label="random policy")
        ax.set_xlabel("timesteps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with replacing(out, ".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    return out


def _read_csv(path: Path) -> dict[str, Any]:
    """Numeric columns of a csv as arrays (and the raw rows under ``_rows``); {} if missing or empty."""
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    # an interrupted append can cut the last row off: keep the rows whose every field is there
    rows = [r for r in rows if None not in r.values() and None not in r]
    if not rows:
        return {}
    cols: dict[str, Any] = {"_rows": rows}
    for key in rows[0]:
        try:
            cols[key] = np.array([float(r[key]) for r in rows])
        except ValueError:
            pass
    if "return_std" not in cols and "return_mean" in cols:
        cols["return_std"] = np.zeros_like(cols["return_mean"])
    return cols


# 7. Main: make envs -> model -> callbacks -> learn -> save -> evaluate -> plot ------------------------------------
def main(argv: list[str] | None = None, report: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Trains, saves and evaluates one agent; returns the final evaluation rows (see ``final_eval.csv``).
    ``report`` (e.g. agents/sweep.py's, for Ray Tune) is called with each DAgger iteration's row (agents.imitate
    CSV_FIELDS) and at the end with the final evaluation of the mean action (``final_score``, ``final_iou``)."""
    args = parse_args(argv)
    run, algo_kwargs = load_hyperparams(args)
    check_task(run["env_kwargs"], run["targets"])
    import torch
    import yaml
    from stable_baselines3.common.callbacks import CallbackList

    from agents.callbacks import AtomicCheckpointCallback, EpisodeInfoCallback, ScoreEvalCallback

    algo = algo_class(args.algo)
    if args.resume is not None:  # refuse a model of another algorithm before building anything
        try:
            algo.load(args.resume, device="cpu")
        except Exception as exc:  # noqa: BLE001 - SB3 raises whatever the mismatch trips (AssertionError, KeyError)
            raise SystemExit(f"agents.train: error: argument --resume: {args.resume} does not load as a "
                             f"{args.algo.upper()} model ({type(exc).__name__}: {exc})") from None
    log_dir: Path = args.log_dir or Path("out") / "runs" / args.algo
    log_dir.mkdir(parents=True, exist_ok=True)
    (log_dir / "monitor").mkdir(exist_ok=True)
    config = log_dir / "config.yml"  # one document per (re)start
    doc = yaml.safe_dump({"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
                          "run": _plain(run), "algo_kwargs": _plain(algo_kwargs)}, explicit_start=True,
                         sort_keys=False)
    write_text(config, (config.read_text() if config.exists() else "") + doc)
    env_kwargs, targets, n_envs = run["env_kwargs"], run["targets"], run["n_envs"]
    print(f"{args.algo.upper()} on IceCarve-v2 {env_kwargs}, targets {targets}, {n_envs} env(s), "
          f"{run['n_timesteps']} timesteps -> {log_dir}")

    # Environments: training envs (seeds seed..seed+n-1) and one evaluation env (seed + 1000).
    if args.batched:
        train_env = make_batched_env(n_envs, env_kwargs, targets, args.sim_device, log_dir / "monitor", args.seed)
    else:
        train_env = make_vec_env(n_envs, env_kwargs, targets, args.sim_device, log_dir / "monitor", "train",
                                 args.seed)
    eval_env = make_vec_env(1, env_kwargs, targets, args.sim_device, log_dir / "monitor", "eval", args.seed + 1000)

    # Model: new, or continued from a checkpoint (keeps its hyperparameters and timestep count).
    if args.resume is not None:
        model = algo.load(args.resume, env=train_env, device=args.device, tensorboard_log=str(log_dir / "tb"))
        print(f"resumed {args.resume} at {model.num_timesteps} timesteps")
    else:
        model = algo(run["policy"], train_env, seed=args.seed, device=args.device, verbose=1,
                     tensorboard_log=str(log_dir / "tb"), **algo_kwargs)
    for name in ("episodes.csv", "eval.csv"):  # forget what an earlier run in this log dir logged past this point
        _truncate_csv(log_dir / name, model.num_timesteps)
    write_sidecar(log_dir / "final_model.json", args.algo, env_kwargs)

    current = {"model": model}  # the model being trained (the warm start replaces it)
    try:
        wall, remaining = _learn(args, run, current, algo, train_env, eval_env, log_dir,
                                 (AtomicCheckpointCallback, EpisodeInfoCallback, ScoreEvalCallback, CallbackList),
                                 report)
    except KeyboardInterrupt:  # Ctrl-C: keep what was learned, say how to go on, no traceback
        model = current["model"]
        final = save_model(model, log_dir / "final_model")
        ckpt = save_model(model, log_dir / "checkpoints" / f"{args.algo}_{model.num_timesteps}_steps.zip")
        for venv in (train_env, eval_env):
            try:
                venv.close()
            except Exception:  # noqa: BLE001 - subprocess envs may have been interrupted too
                pass
        print(f"interrupted at {model.num_timesteps} timesteps: saved {final} and {ckpt}; continue with "
              f"--resume {ckpt}", flush=True)
        raise SystemExit(130) from None
    model = current["model"]
    save_model(model, log_dir / "final_model")
    train_env.close()
    eval_env.close()
    print(f"trained {remaining} timesteps in {wall:.0f} s; model at {log_dir / 'final_model.zip'}")

    # Final evaluation on seeded episodes (the same seeds for the random policy).
    env = make_env(env_kwargs, targets, args.sim_device, None)()
    seeds = [args.seed + 10_000 + i for i in range(args.eval_episodes)]
    common = {"target": " ".join(map(str, targets)), "machine": machine_name(args.device, args.sim_device),
              "date": dt.date.today().isoformat()}
    policies = {f"{args.algo}_deterministic": lambda obs: model.predict(obs, deterministic=True)[0],  # mean action
                f"{args.algo}_stochastic": lambda obs: model.predict(obs, deterministic=False)[0]}  # sampled
    if args.compare_random:
        policies["random"] = lambda obs: env.action_space.sample()
    torch.manual_seed(args.seed)  # the stochastic policy's samples
    rows = [{"policy": name, **evaluate(policy, env, seeds), **common,
             "timesteps": 0 if name == "random" else model.num_timesteps,
             "wall_s": 0.0 if name == "random" else round(wall, 1)} for name, policy in policies.items()]
    env.close()
    write_csv(log_dir / "final_eval.csv", CSV_FIELDS, rows)
    for r in rows:
        print(f"final {r['policy']:>17}: score {r['score_mean']:.3f} +- {r['score_std']:.3f}, IoU {r['iou_mean']:.3f}, "
              f"return {r['return_mean']:.3f} over {r['episodes']} episodes")

    title = (f"{args.algo.upper()} on IceCarve-v2 ({env_kwargs['preset']}, {common['target']}, "
             f"{env_kwargs['horizon']}-step episodes): {model.num_timesteps} timesteps, {n_envs} env(s)")
    eval_label = f"evaluation ({'mean action' if args.deterministic_eval else 'sampled actions'})"
    print(f"learning curve: {plot_learning_curve(log_dir, log_dir / 'learning_curve.png', title, eval_label)}")
    if report is not None:
        det = rows[0]
        report({"final_score": det["score_mean"], "final_iou": det["iou_mean"], "wall_s": round(wall, 1)})
    return {"rows": rows, "wall_s": wall}


def _learn(args, run, current: dict, algo, train_env, eval_env, log_dir: Path, classes,
           report: Callable[[dict[str, Any]], None] | None = None) -> tuple[float, int]:
    """The warm start (if any) and the RL stage of ``current["model"]`` (replaced by the warm start's best
    iteration); returns (wall time [s], timesteps trained)."""
    AtomicCheckpointCallback, EpisodeInfoCallback, ScoreEvalCallback, CallbackList = classes
    model = current["model"]
    env_kwargs, targets, n_envs = run["env_kwargs"], run["targets"], run["n_envs"]
    # Warm start: DAgger from the scripted teacher into the policy (its env steps are not SB3 timesteps).
    imitation_wall = 0.0
    if args.imitate and args.resume is None:
        from agents.imitate import dagger

        t0 = time.perf_counter()
        dagger(model, env_kwargs, targets, args.sim_device, args.imitate_n_envs, args.imitate_iterations,
               args.imitate_episodes, args.imitate_epochs, learning_rate=args.imitate_learning_rate, seed=args.seed,
               log_dir=log_dir, progress=args.progress_bar, teacher=args.imitate, on_iteration=report)
        imitation_wall = time.perf_counter() - t0
        model = current["model"] = algo.load(log_dir / "imitation_model", env=train_env, device=args.device,
                                             tensorboard_log=str(log_dir / "tb"))  # the best by validation score
        print(f"imitation: {imitation_wall:.0f} s; model at {log_dir / 'imitation_model.zip'}")
        plot_imitation_curve(log_dir / "imitation.csv", log_dir / "imitation_curve.png")

    # Callbacks: score/IoU logging, checkpoints, evaluation. Their frequencies count vec-env steps.
    callbacks: list = [EpisodeInfoCallback(log_dir / "episodes.csv")]
    if args.checkpoint_freq > 0:
        callbacks.append(AtomicCheckpointCallback(max(args.checkpoint_freq // n_envs, 1), log_dir / "checkpoints",
                                                  name_prefix=args.algo))
    if args.eval_freq > 0:
        warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
        callbacks.append(ScoreEvalCallback(eval_env, csv_path=log_dir / "eval.csv", n_eval_episodes=args.eval_episodes,
                                           eval_freq=max(args.eval_freq // n_envs, 1),
                                           deterministic=args.deterministic_eval, log_path=str(log_dir / "eval"),
                                           best_model_save_path=str(log_dir / "eval")))

    # Learn: --timesteps is the total budget, so a resumed run trains what is left of it.
    remaining = max(run["n_timesteps"] - model.num_timesteps, 0)
    t0 = time.perf_counter()
    if remaining > 0:
        from agents.callbacks import StopOnInterrupt, stop_on_interrupt

        with stop_on_interrupt() as request:  # Ctrl-C ends training between steps, not inside a save
            model.learn(total_timesteps=remaining, callback=CallbackList([StopOnInterrupt(request), *callbacks]),
                        tb_log_name=args.algo, reset_num_timesteps=args.resume is None,
                        progress_bar=args.progress_bar)
        if request["asked"]:
            raise KeyboardInterrupt  # main saves the model and a checkpoint and says how to resume
    wall = time.perf_counter() - t0 + imitation_wall
    return wall, remaining


if __name__ == "__main__":
    main()

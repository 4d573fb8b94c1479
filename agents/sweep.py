"""Sweeps on Ray Tune: ``agents.train`` trials and ``agents.evaluate`` grids, on a laptop or a Ray cluster.

    python -m agents.sweep --config agents/hyperparams/sweep_carve.yml              # local Ray, every core
    python -m agents.sweep --config agents/hyperparams/sweep_carve.yml --address auto   # a running Ray cluster
    python -m agents.sweep --config agents/hyperparams/sweep_carve.yml --resume     # finish an interrupted sweep

The YAML (next to the zoo-format hyperparameters) names the trial ``kind``, its search ``space`` and what it keeps
``fixed``, the ``metric`` and ``mode``, an optional ASHA ``scheduler`` and each trial's ``resources``:

* ``kind: train``: each trial is ``python -m agents.train`` with ``base_args`` plus one ``--flag value`` per key of
  the trial's configuration (``imitate_learning_rate: 1e-3`` -> ``--imitate-learning-rate 1e-3``; a list gives
  several values, ``true`` a bare flag), its log directory inside the trial's. Each DAgger iteration reports its
  row (``validation_score``, ``held_out_score``, ...; agents/imitate.py) with the iteration's model as the
  trial's checkpoint, and the end reports ``final_score`` (the mean action's final evaluation). The trial's worlds
  are batched as agents.train batches them (``--batched``).
* ``kind: evaluate``: each trial is one ``agents.evaluate.evaluate`` call (the configuration's keys are its
  arguments: ``policy``, ``targets``, ``episodes``, ``preset``, ...), reporting the mean ``score`` and ``iou``.

Space entries: ``{grid: [...]}`` (every value), ``{choice: [...]}``, ``{uniform: [lo, hi]}``,
``{loguniform: [lo, hi]}`` (``num_samples`` draws of the random ones). The scheduler ``{asha: {max_t,
grace_period, reduction_factor}}`` stops trials whose metric trails at the rungs (counted in reports, i.e. DAgger
iterations); it decides on ``metric``. Choose the validation score there, not the held-out one, which is reported
for the table: early stopping on the held-out targets would select on the test set.

Each trial takes ``resources.cpu`` CPUs (default 1; torch gets as many threads) and ``resources.gpu`` GPUs (then
its policy and simulator run on ``cuda``). A trial whose worker dies is retried (``max_failures``, default 2) from
its start: a DAgger run keeps its dataset in memory, so the retry collects it again; the checkpoints and results
reported before stay in the sweep's storage, and ``--resume`` restores an interrupted sweep (finished trials are
kept, unfinished and errored ones run again). Results: ``sweep_results.csv`` (one row per trial: its
configuration, status, last metrics, iterations, wall time), ``sweep_curves.csv`` (every report) and
``sweep.png`` (the metric per configuration and the learning curves) in ``--results`` (default: the sweep's
directory).
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path
from typing import Any

import yaml

#: Keys of a sweep YAML
SPEC_KEYS = {"kind", "base_args", "space", "fixed", "metric", "mode", "scheduler", "resources", "num_samples",
             "max_failures", "max_concurrent"}
KINDS = ("train", "evaluate")
#: Trial configuration keys that are not agents.train flags
_PRIVATE = ("_base_args", "_gpu", "_threads", "_fault_once")


def load_spec(path: str | os.PathLike) -> dict[str, Any]:
    """A sweep YAML, checked (unknown keys, kinds, space entries and modes name what is valid)."""
    spec = yaml.safe_load(Path(path).read_text())
    return check_spec(spec, str(path))


def check_spec(spec: Any, where: str = "sweep spec") -> dict[str, Any]:
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: a sweep spec is a mapping of {sorted(SPEC_KEYS)}")
    bad = set(spec) - SPEC_KEYS
    if bad:
        raise ValueError(f"{where}: unknown key(s) {sorted(bad)}; valid: {sorted(SPEC_KEYS)}")
    spec = dict(spec)
    spec.setdefault("kind", "train")
    if spec["kind"] not in KINDS:
        raise ValueError(f"{where}: kind must be one of {list(KINDS)}, got {spec['kind']!r}")
    for key in ("space", "fixed", "resources"):
        spec[key] = dict(spec.get(key) or {})
    if not spec["space"]:
        raise ValueError(f"{where}: space must name at least one key to sweep")
    for key, entry in spec["space"].items():
        if not (isinstance(entry, dict) and len(entry) == 1 and next(iter(entry)) in ("grid", "choice", "uniform",
                                                                                   "loguniform")):
            raise ValueError(f"{where}: space.{key} must be one of {{grid: [...]}}, {{choice: [...]}}, "
                             f"{{uniform: [lo, hi]}}, {{loguniform: [lo, hi]}}, got {entry!r}")
    spec.setdefault("metric", "validation_score" if spec["kind"] == "train" else "score")
    spec.setdefault("mode", "max")
    if spec["mode"] not in ("max", "min"):
        raise ValueError(f"{where}: mode must be 'max' or 'min', got {spec['mode']!r}")
    sched = spec.get("scheduler")
    if sched is not None and not (isinstance(sched, dict) and set(sched) == {"asha"}):
        raise ValueError(f"{where}: scheduler must be {{asha: {{max_t, grace_period, reduction_factor}}}} or "
                         f"absent, got {sched!r}")
    bad = set(spec["resources"]) - {"cpu", "gpu"}
    if bad:
        raise ValueError(f"{where}: resources take cpu and gpu, got {sorted(bad)}")
    spec["base_args"] = [str(a) for a in spec.get("base_args") or []]
    return spec


def flags(config: dict[str, Any]) -> list[str]:
    """agents.train flags of a trial configuration (module docstring)."""
    argv: list[str] = []
    for key, value in config.items():
        if key in _PRIVATE:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            argv.append(flag)
        elif value is False or value is None:
            continue
        elif isinstance(value, (list, tuple)):
            argv += [flag, *map(str, value)]
        else:
            argv += [flag, str(value)]
    return argv


def _absolute(args: list[str]) -> list[str]:
    """Arguments that name files of this checkout, made absolute (a trial runs in its own directory)."""
    return [str(Path(a).resolve()) if not a.startswith("-") and Path(a).exists() else a for a in args]


def _fault(config: dict[str, Any]) -> None:
    """Fault injection (for the fault-tolerance test, or a cluster's check): with ``_fault_once`` set to a
    directory, the first attempt of each trial kills its own worker process at its first report."""
    root = config.get("_fault_once")
    if not root:
        return
    from ray import tune

    mark = Path(root) / tune.get_context().get_trial_id()
    if not mark.exists():
        mark.parent.mkdir(parents=True, exist_ok=True)
        mark.touch()
        os._exit(1)


def train_trial(config: dict[str, Any]) -> None:
    """One agents.train run as a Ray Tune trial (module docstring)."""
    import tempfile

    import torch
    from ray import tune

    from agents.train import main

    torch.set_num_threads(int(config.get("_threads", 1)))
    log_dir = Path(tune.get_context().get_trial_dir()) / "run"
    argv = [*config.get("_base_args", []), *flags(config), "--log-dir", str(log_dir)]
    if config.get("_gpu"):
        argv += ["--device", "cuda", "--sim-device", "cuda:0"]

    last: dict[str, Any] = {}

    def report(row: dict[str, Any]) -> None:
        # the final evaluation's report carries the last iteration's metrics too (every report has the metric)
        row = {**last, **{k: v for k, v in row.items() if isinstance(v, (int, float))}}
        last.update(row)
        model = log_dir / "imitation" / f"iteration_{row.get('iteration', 0)}.zip"
        if "final_score" not in row and model.exists():
            with tempfile.TemporaryDirectory() as d:
                (Path(d) / model.name).write_bytes(model.read_bytes())
                tune.report(row, checkpoint=tune.Checkpoint.from_directory(d))
        else:
            tune.report(row)
        _fault(config)

    main(argv, report=report)


def evaluate_trial(config: dict[str, Any]) -> None:
    """One agents.evaluate grid cell as a Ray Tune trial: mean score and IoU over its episodes."""
    import numpy as np
    from ray import tune

    from agents.evaluate import evaluate

    kw = {k: v for k, v in config.items() if k not in _PRIVATE and k not in ("policy", "targets")}
    if config.get("_gpu"):
        kw.setdefault("device", "cuda:0")
    policies = config.get("policy")
    rows = evaluate([policies] if isinstance(policies, str) else list(policies), list(config["targets"]), **kw)
    _fault(config)
    tune.report({"score": float(np.mean([r["score"] for r in rows])), "iou": float(np.mean([r["iou"] for r in rows])),
                 "episodes": len(rows)})


def param_space(spec: dict[str, Any]) -> dict[str, Any]:
    from ray import tune

    make = {"grid": tune.grid_search, "choice": tune.choice, "uniform": lambda a: tune.uniform(*a),
            "loguniform": lambda a: tune.loguniform(*a)}
    space = {k: make[next(iter(e))](next(iter(e.values()))) for k, e in spec["space"].items()}
    cpu = float(spec["resources"].get("cpu", 1))
    return {**spec["fixed"], **space, "_base_args": _absolute(spec["base_args"]), "_threads": max(1, int(cpu)),
            "_gpu": bool(spec["resources"].get("gpu", 0))}


def run_sweep(spec: dict[str, Any], out: str | os.PathLike, name: str, *, address: str | None = None,
              resume: bool = False, results: str | os.PathLike | None = None, verbose: int = 1) -> dict[str, Any]:
    """Run (or with ``resume`` restore and finish) a sweep (module docstring) under ``out/name``; returns the rows
    of sweep_results.csv and the paths written."""
    import ray
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    spec = check_spec(spec)
    storage = Path(out).resolve()
    trainable = train_trial if spec["kind"] == "train" else evaluate_trial
    res = {"cpu": float(spec["resources"].get("cpu", 1)), "gpu": float(spec["resources"].get("gpu", 0))}
    trainable = tune.with_resources(trainable, res)
    if not ray.is_initialized():
        # workers import this checkout first (installed or not), then whatever PYTHONPATH the driver has
        pythonpath = os.pathsep.join(p for p in (str(Path(__file__).resolve().parent.parent),
                                                 os.environ.get("PYTHONPATH")) if p)
        ray.init(address=address, include_dashboard=False, log_to_driver=verbose > 1,
                 runtime_env={"env_vars": {"PYTHONPATH": pythonpath}})
    t0 = time.perf_counter()
    path = storage / name
    if resume:
        if not tune.Tuner.can_restore(str(path)):
            raise ValueError(f"no sweep to resume at {path}")
        tuner = tune.Tuner.restore(str(path), trainable, resume_errored=True)
    else:
        scheduler = None
        if spec.get("scheduler"):
            scheduler = ASHAScheduler(time_attr="training_iteration", **spec["scheduler"]["asha"])
        tuner = tune.Tuner(
            trainable, param_space=param_space(spec),
            tune_config=tune.TuneConfig(metric=spec["metric"], mode=spec["mode"], scheduler=scheduler,
                                        num_samples=int(spec.get("num_samples", 1)),
                                        max_concurrent_trials=spec.get("max_concurrent")),
            run_config=tune.RunConfig(name=name, storage_path=str(storage), verbose=verbose,
                                      failure_config=tune.FailureConfig(max_failures=int(spec.get("max_failures", 2)))))
    grid = tuner.fit()
    wall = time.perf_counter() - t0
    return gather(grid, spec, Path(results) if results is not None else path, wall)


def gather(grid, spec: dict[str, Any], out: Path, wall: float) -> dict[str, Any]:
    """sweep_results.csv, sweep_curves.csv and sweep.png from a Ray Tune ResultGrid."""
    keys = list(spec["space"])
    metric = spec["metric"]
    rows, curves = [], []
    for k in range(len(grid)):
        r = grid[k]
        m = r.metrics or {}
        df = r.metrics_dataframe
        trial = m.get("trial_id", f"trial_{k}")
        row = {"trial": trial, **{key: r.config.get(key) for key in keys},
               "status": "error" if r.error else "ok", metric: m.get(metric),
               "best_" + metric: None, "reports": m.get("training_iteration"), "wall_s": m.get("time_total_s")}
        for extra in ("held_out_score", "final_score", "score", "iou", "env_steps"):
            if extra in m and extra != metric:
                row[extra] = m[extra]
        if df is not None and metric in df:
            vals = df[metric].dropna()
            if len(vals):
                row["best_" + metric] = float(vals.max() if spec["mode"] == "max" else vals.min())
            for _, rep in df.iterrows():
                curves.append({"trial": trial, **{key: r.config.get(key) for key in keys},
                               "report": int(rep.get("training_iteration", 0)),
                               **{c: rep[c] for c in (metric, "held_out_score", "final_score")
                                  if c in df and rep[c] == rep[c]}})
        rows.append(row)
    out.mkdir(parents=True, exist_ok=True)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "sweep_results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(sorted(rows, key=lambda r: (r["status"] != "ok", -(r.get("best_" + metric) or -1e9))))
    cfields = list(dict.fromkeys(k for r in curves for k in r)) or ["trial", "report"]
    with open(out / "sweep_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cfields)
        w.writeheader()
        w.writerows(curves)
    png = plot(rows, curves, keys, metric, out / "sweep.png", wall)
    return {"rows": rows, "curves": curves, "files": [out / "sweep_results.csv", out / "sweep_curves.csv", png],
            "wall_s": wall}


def plot(rows: list[dict], curves: list[dict], keys: list[str], metric: str, path: Path, wall: float) -> Path:
    """The best metric of each trial by configuration (the keys other than ``seed`` group the points), and every
    trial's curve over its reports."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    group_keys = [k for k in keys if k != "seed"] or keys
    labels = sorted({", ".join(f"{k}={r.get(k)}" for k in group_keys) for r in rows})
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in rows:
        lab = ", ".join(f"{k}={r.get(k)}" for k in group_keys)
        y = r.get("best_" + metric)
        if y is not None:
            a.plot(labels.index(lab), y, "o", color="C0" if r["status"] == "ok" else "C3", alpha=0.8)
    a.set_xticks(range(len(labels)), labels, rotation=20, ha="right", fontsize=8)
    a.set_ylabel(f"best {metric}")
    a.set_title(f"{len(rows)} trials, {wall / 60:.1f} min")
    by_trial: dict[str, list] = {}
    for c in curves:
        if metric in c:
            by_trial.setdefault(c["trial"], []).append((c["report"], c[metric],
                                                        ", ".join(f"{k}={c.get(k)}" for k in group_keys)))
    shown = set()
    for pts in by_trial.values():
        pts.sort()
        lab = pts[0][2]
        b.plot([p[0] for p in pts], [p[1] for p in pts], "-o", ms=3, alpha=0.7,
               color=f"C{labels.index(lab) % 10}" if lab in labels else "C0", label=None if lab in shown else lab)
        shown.add(lab)
    if shown:
        b.legend(fontsize=7)
    b.set_xlabel("report (train: each DAgger iteration, then the final evaluation)")
    b.set_ylabel(metric)
    b.set_title("learning curves")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m agents.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, type=Path, help="the sweep YAML")
    ap.add_argument("--out", default="out/sweeps", help="the sweeps' storage (default: %(default)s)")
    ap.add_argument("--name", default=None, help="this sweep's directory name (default: the YAML's stem)")
    ap.add_argument("--address", default=None, help="a Ray cluster ('auto', 'ray://host:10001'; default: local)")
    ap.add_argument("--resume", action="store_true", help="restore the sweep --out/--name and finish it")
    ap.add_argument("--results", default=None, help="where the tables and plot go (default: the sweep's dir)")
    args = ap.parse_args(argv)
    if not args.config.exists():
        ap.error(f"--config {args.config} does not exist")
    spec = load_spec(args.config)
    out = run_sweep(spec, args.out, args.name or args.config.stem, address=args.address, resume=args.resume,
                    results=args.results)
    print(f"{len(out['rows'])} trials in {out['wall_s'] / 60:.1f} min")
    for p in out["files"]:
        print(f"wrote {p}")
    return out


if __name__ == "__main__":
    main()

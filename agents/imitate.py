"""Imitation of a scripted teacher by DAgger (Ross, Gordon & Bagnell 2011), the warm start of ``agents/train.py``.

Iteration 0 rolls the teacher out (``stops`` in the shipped recipe, ``trace`` by default) in a batched
``IceCarveVectorEnv`` and records what it does; every later iteration lets the student act (with probability ``1 -
beta_i`` per step, ``beta_i = beta0 * decay^i``) while the teacher, fed the same observations, says what it would
have done. The student is fitted to the growing set of (observation, teacher action) pairs by behaviour cloning
(``agents.policies.imitation_loss``), so it learns to recover from the states its own mistakes lead to, which plain
cloning of the teacher's episodes never shows it. The teacher must label any state the student reaches: ``stops``
(the memoryless tracer, ``agents.baselines.StopsPolicy``) does so as a function of the observation alone, so its
labels are consistent; ``trace`` plans once per episode and labels by its own progress along the plan, which the
observation does not show.

After each iteration the student (its mean action) is scored on nine training targets (validation: the model of
the best iteration by this score is kept as ``imitation_model.zip``; every iteration's is in ``imitation/``) and
on the committed held-out targets (``icecarve_env.splits``), one seeded episode each: the held-out score against
env steps and wall time is the learning curve, written to ``imitation.csv``.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from icecarve_env.splits import held_out_masks
from icecarve_env.vector import IceCarveVectorEnv

from .baselines import make_policy
from .files import save_model
from .policies import imitation_loss

__all__ = ["Dataset", "collect", "dagger", "fit", "held_out_score"]

#: Fraction of the teacher's dwelling steps kept (see :func:`collect`)
STAY_FRACTION = 1.0 / 3.0
CSV_FIELDS = ("iteration", "beta", "episodes", "samples", "env_steps", "wall_s", "loss_goal", "loss_power",
              "validation_score", "held_out_score", "held_out_iou")


class Dataset:
    """Observations (float16 on the host: the maps are in [0, 1]) and teacher actions, appended per iteration."""

    def __init__(self) -> None:
        self.obs: dict[str, list[np.ndarray]] = {}
        self.actions: list[np.ndarray] = []

    def add(self, obs: dict[str, np.ndarray], actions: np.ndarray) -> None:
        for k, v in obs.items():
            self.obs.setdefault(k, []).append(np.asarray(v, dtype=np.float16))
        self.actions.append(np.asarray(actions, dtype=np.float32))

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)

    def arrays(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        return {k: np.concatenate(v) for k, v in self.obs.items()}, np.concatenate(self.actions)


def moves(labels: np.ndarray, obs: dict[str, np.ndarray], goto: bool) -> np.ndarray:
    """(W,) whether the teacher's action moves any emitter (goto: its goal is not where the emitter is)."""
    a = labels.reshape(len(labels), -1, 3)[..., :2]
    if goto:
        a = a - np.asarray(obs["emitters"], dtype=np.float32).reshape(a.shape[0], -1, 3)[..., :2]
    return (np.abs(a) > 1e-3).any(axis=(1, 2))


def collect(venv: IceCarveVectorEnv, student: Callable[[dict], np.ndarray] | None, episodes: int, beta: float,
            rng: np.random.Generator, seed: int, progress: bool = True,
            stay_fraction: float = 1.0, teacher: str = "trace") -> tuple[Dataset, int, list[float]]:
    """Runs ``episodes`` episodes over the worlds of ``venv``, each step acting with the teacher (probability
    ``beta``, or always when ``student`` is None) or the student, and records the teacher's action for the
    observation: every step where the teacher moves on, and a random ``stay_fraction`` of those where it dwells
    (four in five of the tracer's steps, alike but for a little more depth; keeping a third of them weighs the
    decisions to move three times as much for half the cloning time). Returns (data, env steps, final scores of
    the finished episodes)."""
    W = venv.num_envs
    goto = venv.cfg.action_mode == "goto"
    teachers = [make_policy(teacher, venv) for _ in range(W)]
    data = Dataset()
    obs, _ = venv.reset(seed=seed)
    done_eps, steps, scores = 0, 0, []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, desc=f"collect (beta {beta:.2f})", unit="ep", leave=False)
    while done_eps < episodes:
        labels = np.stack([teachers[i]({k: v[i] for k, v in obs.items()}) for i in range(W)])
        keep = moves(labels, obs, goto) | (rng.random(W) < stay_fraction)
        data.add({k: v[keep] for k, v in obs.items()}, labels[keep])
        act = labels
        if student is not None and beta < 1.0:
            mine = student(obs)
            use_teacher = rng.random(W) < beta
            act = np.where(use_teacher[:, None], labels, mine).astype(np.float32)
        obs, _, term, trunc, info = venv.step(act)
        steps += W
        for i in np.nonzero(term | trunc)[0]:
            if hasattr(teachers[i], "reset"):
                teachers[i].reset()
            scores.append(float(info["final_info"]["score"][i]))
            done_eps += 1
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return data, steps, scores


def mean_action_loss(policy, obs: dict[str, torch.Tensor], action: torch.Tensor) -> tuple[torch.Tensor, dict]:
    """Behaviour cloning of any SB3 actor-critic policy: mean squared error of its mean action against the
    teacher's (for the velocity-action comparison; a goal-map policy uses :func:`agents.policies.imitation_loss`)."""
    mean = policy.get_distribution(obs).distribution.mean
    loss = ((mean - action) ** 2).mean()
    return loss, {"goal": float(loss.detach()), "power": 0.0}


def fit(net: torch.nn.Module, data: Dataset, epochs: int, batch_size: int, optimizer: torch.optim.Optimizer,
        rng: np.random.Generator, device: str = "cpu", progress: bool = True,
        loss_fn: Callable | None = None) -> dict[str, float]:
    """Behaviour cloning: ``epochs`` passes of minibatch steps of ``loss_fn(net, obs, action)`` (default
    :func:`agents.policies.imitation_loss`) over ``data``. Returns the last epoch's mean losses."""
    loss_fn = loss_fn or imitation_loss
    obs, actions = data.arrays()
    n = len(actions)
    net.train()
    last: dict[str, float] = {}
    it = range(epochs)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"fit {n} samples", unit="epoch", leave=False)
    for _ in it:
        order = rng.permutation(n)
        sums = {"goal": 0.0, "power": 0.0}
        batches = 0
        for s in range(0, n, batch_size):
            idx = order[s: s + batch_size]
            ob = {k: torch.as_tensor(v[idx], dtype=torch.float32, device=device) for k, v in obs.items()}
            loss, parts = loss_fn(net, ob, torch.as_tensor(actions[idx], device=device))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            for k in sums:
                sums[k] += parts[k]
            batches += 1
        last = {k: v / max(batches, 1) for k, v in sums.items()}
    net.eval()
    return last


#: Training targets the imitating policy is validated on (its model is kept by their score, never the held-out's)
VALIDATION_TARGETS = ("letter:A", "letter:E", "letter:H", "letter:N", "letter:T", "digit:3", "digit:9", "shape:plus",
                      "shape:circle")


def validation_score(act: Callable[[Any], np.ndarray], env_kwargs: dict[str, Any], sim_device: str | None,
                     seed: int = 0) -> float:
    """Mean final score of ``act`` over :data:`VALIDATION_TARGETS` (seeds apart from the training rollouts')."""
    return held_out_score(act, env_kwargs, sim_device, seed + 100_000, targets=VALIDATION_TARGETS)[0]


def held_out_score(act: Callable[[Any], np.ndarray], env_kwargs: dict[str, Any], sim_device: str | None,
                   seed: int = 0, targets=None) -> tuple[float, float]:
    """Mean final (score, IoU) of ``act`` over the committed held-out masks (or ``targets``), one seeded episode
    each."""
    kw = {k: v for k, v in env_kwargs.items() if k != "target"}
    env = gym.make("IceCarve-v2", device=sim_device, **kw)
    scores, ious = [], []
    for mask in (held_out_masks().values() if targets is None else targets):
        obs, _ = env.reset(seed=seed, options={"target": mask})
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(act(obs))
            done = term or trunc
        scores.append(info["score"])
        ious.append(info["iou"])
    env.close()
    return float(np.mean(scores)), float(np.mean(ious))


def dagger(model, env_kwargs: dict[str, Any], targets: list[Any], sim_device: str | None, n_envs: int,
           iterations: int, episodes: int, epochs: int, batch_size: int = 256, learning_rate: float = 1e-3,
           beta0: float = 1.0, decay: float = 0.5, stay_fraction: float = STAY_FRACTION, seed: int = 0,
           log_dir: Path | None = None, progress: bool = True, teacher: str = "trace",
           on_iteration: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """DAgger into ``model.policy``, trained in place: a :class:`agents.policies.CarvePolicy` (goto actions) by
    :func:`agents.policies.imitation_loss`, any other SB3 actor-critic policy (velocity actions, e.g.
    MultiInputPolicy with ``agents.extractors.CarveCNN``) by :func:`mean_action_loss`. ``episodes`` per iteration
    over ``n_envs`` batched worlds drawing from ``targets``; ``epochs`` of cloning over all data so far after each.
    Returns (and writes to ``log_dir/imitation.csv``) one row per iteration: the data, the env steps and wall time
    so far, the losses and the held-out score of the student's mean action; ``on_iteration`` is called with each row
    once the iteration's model is saved."""
    from .policies import CarvePolicy

    policy = model.policy
    goal_map = isinstance(policy, CarvePolicy)
    if goal_map and (env_kwargs.get("action_mode") != "goto" or env_kwargs.get("obs_mode", "dict") != "dict"):
        raise ValueError("DAgger into CarvePolicy needs action_mode='goto' and obs_mode='dict' in env_kwargs")
    net = policy.features_extractor if goal_map else policy
    loss_fn = imitation_loss if goal_map else mean_action_loss
    optimizer = torch.optim.Adam(net.parameters(), lr=learning_rate)
    venv = IceCarveVectorEnv(n_envs, target=list(targets), device=sim_device, **env_kwargs)
    rng = np.random.default_rng(seed)
    data = Dataset()
    rows: list[dict[str, Any]] = []
    env_steps, t0 = 0, time.perf_counter()
    best = -1.0

    def student(obs: Any) -> np.ndarray:
        with torch.no_grad():
            return policy.predict(obs, deterministic=True)[0]

    csv_path = None if log_dir is None else Path(log_dir) / "imitation.csv"
    for it in range(iterations):
        beta = 1.0 if it == 0 else beta0 * decay ** it
        new, steps, train_scores = collect(venv, None if it == 0 else student, episodes, beta, rng,
                                           seed + 7919 * it, progress, stay_fraction, teacher)
        data.obs = {k: data.obs.get(k, []) + v for k, v in new.obs.items()}
        data.actions += new.actions
        env_steps += steps
        losses = fit(net, data, epochs, batch_size, optimizer, rng, device=str(policy.device), progress=progress,
                     loss_fn=loss_fn)
        score, iou = held_out_score(student, env_kwargs, sim_device, seed)
        val = validation_score(student, env_kwargs, sim_device, seed)
        if log_dir is not None:
            save_model(model, Path(log_dir) / "imitation" / f"iteration_{it}")
            if val >= best:  # the model kept is chosen on training targets, not on the held-out ones
                best = val
                save_model(model, Path(log_dir) / "imitation_model")
        row = {"iteration": it, "beta": round(beta, 4), "episodes": episodes, "samples": len(data),
               "env_steps": env_steps, "wall_s": round(time.perf_counter() - t0, 1),
               "loss_goal": round(losses["goal"], 4), "loss_power": round(losses["power"], 4),
               "validation_score": round(val, 4), "held_out_score": round(score, 4), "held_out_iou": round(iou, 4)}
        rows.append(row)
        print(f"DAgger {it}: beta {beta:.2f}, {len(data)} samples, {env_steps} env steps, {row['wall_s']:.0f} s, "
              f"loss goal {losses['goal']:.3f} power {losses['power']:.3f}, training episodes' score "
              f"{np.mean(train_scores):.3f}, validation {val:.3f}, held-out score {score:.3f} (IoU {iou:.3f})",
              flush=True)
        if csv_path is not None:
            new_file = not csv_path.exists()
            with open(csv_path, "a", newline="") as f:
                w = csv.DictWriter(f, CSV_FIELDS)
                if new_file:
                    w.writeheader()
                w.writerow(row)
        if on_iteration is not None:
            on_iteration(dict(row))
    venv.close()
    return rows

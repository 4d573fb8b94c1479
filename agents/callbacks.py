"""The training callbacks of agents/train.py (Stable-Baselines3): episode score and IoU logging, checkpoints and
evaluations whose files are written atomically (agents/files.py), so that an interrupted run leaves every file
loadable."""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from agents.files import save_model

__all__ = ["AtomicCheckpointCallback", "EpisodeInfoCallback", "ScoreEvalCallback", "StopOnInterrupt", "append_csv",
           "stop_on_interrupt"]


def append_csv(path: Path, fields, rows) -> None:
    """Appends ``rows`` to a log csv (its header first if new). An append can be cut off only in its last row,
    which the readers of agents/train.py leave out."""
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(fields)
        w.writerows(rows)


@contextlib.contextmanager
def stop_on_interrupt():
    """Within it, a first Ctrl-C (SIGINT) only asks training to stop (``request["asked"]``, which
    :class:`StopOnInterrupt` reads at the next step) and a second one raises KeyboardInterrupt at once. A
    KeyboardInterrupt raised wherever the signal lands can cut a model save in the middle (torch's zip writer then
    raises its own error instead); the request lets the step finish. Outside the main thread (a Ray worker) the
    signal stays as it was."""
    request = {"asked": False}
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def on_sigint(signum, frame):
        if request["asked"]:
            raise KeyboardInterrupt
        request["asked"] = True
        print("stopping at the next step (Ctrl-C again to stop at once)", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield request
    finally:
        signal.signal(signal.SIGINT, previous)


class StopOnInterrupt(BaseCallback):
    """Ends training at the step after :func:`stop_on_interrupt`'s request."""

    def __init__(self, request: dict):
        super().__init__()
        self.request = request

    def _on_step(self) -> bool:
        return not self.request["asked"]


class EpisodeInfoCallback(BaseCallback):
    """Logs each finished episode's final score and IoU to TensorBoard and appends it to ``episodes.csv``."""

    FIELDS = ("timesteps", "return", "length", "score", "iou", "target")

    def __init__(self, csv_path: Path):
        super().__init__()
        self.csv_path = csv_path

    def _on_step(self) -> bool:
        rows = []
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            ep = info.get("episode")  # Monitor's record of the episode that just ended
            if done and ep is not None:
                self.logger.record_mean("rollout/ep_score_mean", ep["score"])
                self.logger.record_mean("rollout/ep_iou_mean", ep["iou"])
                rows.append([self.num_timesteps, ep["r"], ep["l"], ep["score"], ep["iou"], ep["target"]])
        if rows:
            append_csv(self.csv_path, self.FIELDS, rows)
        return True


class AtomicCheckpointCallback(BaseCallback):
    """Saves the model every ``save_freq`` calls (vec-env steps) as ``{save_path}/{name_prefix}_{timesteps}_steps
    .zip``, as SB3's CheckpointCallback names them, each written atomically."""

    def __init__(self, save_freq: int, save_path: str | os.PathLike, name_prefix: str):
        super().__init__()
        self.save_freq, self.save_path, self.name_prefix = int(save_freq), Path(save_path), name_prefix

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_model(self.model, self.save_path / f"{self.name_prefix}_{self.num_timesteps}_steps.zip")
        return True


class ScoreEvalCallback(EvalCallback):
    """SB3's EvalCallback that also records the evaluation episodes' final score and IoU (TensorBoard, eval.csv),
    and writes ``evaluations.npz`` and ``best_model.zip`` atomically: SB3 writes them to temporary names beside
    the real ones, which then replace them."""

    FIELDS = ("timesteps", "return_mean", "return_std", "score_mean", "score_std", "iou_mean")

    def __init__(self, *args, csv_path: Path, log_path: str, best_model_save_path: str, **kwargs):
        self._log_dir = Path(log_path)
        self._staging = self._log_dir / ".staging"
        super().__init__(*args, log_path=str(self._staging), best_model_save_path=str(self._staging), **kwargs)
        self.csv_path = csv_path
        self._finals: list[tuple[float, float]] = []

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            self._finals.append((locals_["info"]["score"], locals_["info"]["iou"]))

    def _on_step(self) -> bool:
        self._finals = []
        keep_going = super()._on_step()
        for name in ("evaluations.npz", "best_model.zip"):  # what SB3 wrote this step, onto the real names
            staged = self._staging / name
            if staged.exists():
                os.replace(staged, self._log_dir / name)
        if self._finals:  # an evaluation ran in this step
            score, iou = np.array(self._finals).T
            self.logger.record("eval/score", float(score.mean()))
            self.logger.record("eval/iou", float(iou.mean()))
            returns = self.evaluations_results[-1]
            append_csv(self.csv_path, self.FIELDS, [[self.num_timesteps, np.mean(returns), np.std(returns),
                                                     score.mean(), score.std(), iou.mean()]])
        return keep_going

    def _on_training_end(self) -> None:
        super()._on_training_end()
        if self._staging.is_dir() and not any(self._staging.iterdir()):
            self._staging.rmdir()

"""Match score, IoU and the named reward terms of the carving task (DESIGN.md: Observation, action, reward)."""

from __future__ import annotations

import numpy as np

from .config import RewardWeights


def match_score(carved: np.ndarray, target_depth_map: np.ndarray) -> float:
    """Score in [0, 1]: 1 - sum |carved - target| / sum target, clipped at 0.

    ``carved`` and ``target_depth_map`` are depths [m] per map cell. Nothing carved scores 0, the exact target
    scores 1, and melting outside the target (or too deep inside it) adds to the error, so it lowers the score.
    """
    norm = float(target_depth_map.sum())
    if norm <= 0.0:
        raise ValueError("the target carves nothing: its depth map sums to 0")
    err = float(np.abs(carved - target_depth_map).sum())
    return float(np.clip(1.0 - err / norm, 0.0, 1.0))


def carved_iou(carved: np.ndarray, target_mask: np.ndarray, depth_threshold: float) -> float:
    """IoU of the cells carved at least ``depth_threshold`` [m] deep with the target cells (mask >= 0.5)."""
    a = carved >= depth_threshold
    b = target_mask >= 0.5
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def off_target_volume(carved: np.ndarray, target_mask: np.ndarray) -> float:
    """Sum of carved depth [m] over cells outside the target (mask < 0.5), per cell area."""
    return float(carved[target_mask < 0.5].sum())


def reward_terms(weights: RewardWeights, score: float, prev_score: float, heat: float, heat_ref: float,
                 off_target: float, prev_off_target: float, target_sum: float) -> dict[str, float]:
    """The weighted reward terms of one step; the reward is their sum.

    Args:
        heat: emitter heat spent this step [J]; heat_ref: heat that melts the whole target volume [J].
        off_target, prev_off_target: :func:`off_target_volume` now and before the step; target_sum: sum of the
            target depth map (the normaliser of the score).
    """
    return {
        "score_progress": weights.score_progress * (score - prev_score),
        "energy": -weights.energy * max(heat, 0.0) / heat_ref,
        "off_target": -weights.off_target * max(off_target - prev_off_target, 0.0) / target_sum,
    }


# Batched forms (vector env): the same formulas over a leading world axis, maps (W, ny, nx) -> (W,).
def match_scores(carved: np.ndarray, target_depth_map: np.ndarray) -> np.ndarray:
    """:func:`match_score` per world."""
    norm = target_depth_map.sum(axis=(1, 2))
    if (norm <= 0.0).any():
        raise ValueError("the target carves nothing: its depth map sums to 0")
    err = np.abs(carved - target_depth_map).sum(axis=(1, 2))
    return np.clip(1.0 - err / norm, 0.0, 1.0)


def carved_ious(carved: np.ndarray, target_mask: np.ndarray, depth_threshold: float) -> np.ndarray:
    """:func:`carved_iou` per world."""
    a = carved >= depth_threshold
    b = target_mask >= 0.5
    union = np.logical_or(a, b).sum(axis=(1, 2))
    inter = np.logical_and(a, b).sum(axis=(1, 2))
    return np.where(union > 0, inter / np.maximum(union, 1), 0.0)


def off_target_volumes(carved: np.ndarray, target_mask: np.ndarray) -> np.ndarray:
    """:func:`off_target_volume` per world."""
    return np.where(target_mask < 0.5, carved, 0.0).sum(axis=(1, 2))


def reward_terms_batch(weights: RewardWeights, score, prev_score, heat, heat_ref, off_target, prev_off_target,
                       target_sum) -> dict[str, np.ndarray]:
    """:func:`reward_terms` per world (every argument an array of shape (W,))."""
    return {
        "score_progress": weights.score_progress * (score - prev_score),
        "energy": -weights.energy * np.maximum(heat, 0.0) / heat_ref,
        "off_target": -weights.off_target * np.maximum(off_target - prev_off_target, 0.0) / target_sum,
    }

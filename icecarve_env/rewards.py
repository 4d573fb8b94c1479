"""Match score, IoU and the named reward terms of the carving task (docs/design.md: Observation, action, reward)."""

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


def reward_terms(weights: RewardWeights, potential: float, prev_potential: float, heat: float,
                 heat_ref: float) -> dict[str, float]:
    """The weighted reward terms of one step; the reward is their sum.

    Args:
        potential, prev_potential: the match score before its clip at 0 (:meth:`TargetMaps.evaluate`'s
            ``potential``) after and before the step.
        heat: emitter heat spent this step [J]; heat_ref: heat that melts the whole target volume [J].
    """
    return {k: float(v[0]) for k, v in reward_terms_batch(weights, np.array([potential]), np.array([prev_potential]),
                                                        np.array([heat]), np.array([heat_ref])).items()}


# Batched forms (vector env and, with one world, the single env): maps (W, ny, nx) -> (W,).
class TargetMaps:
    """The targets of ``n_worlds`` episodes and the task's measures of carved maps against them, per world.

    What depends only on the target (depth map, its sum, the cells inside and outside it, the observation's
    target image) is computed once per episode in :meth:`set`; :meth:`evaluate` measures a step's carved maps
    (W, ny, nx) [m] into buffers allocated once, sharing |carved - target| between the score and the depth
    error. Its results equal :func:`match_score`, :func:`carved_iou` and the mean absolute depth error per world
    (tests/test_rewards.py), which are the definitions; both envs use this class, whose point is the env's host
    time per step (``benchmarks/results/env_host_time.csv``).
    """

    def __init__(self, n_worlds: int, shape: tuple[int, int], target_depth: float, iou_threshold: float):
        W, (ny, nx) = n_worlds, shape
        self.target_depth, self.iou_threshold = float(target_depth), float(iou_threshold)
        self.mask = np.zeros((W, ny, nx), dtype=np.float32)  #: target masks in [0, 1]
        self.mask_obs = np.zeros((W, ny, nx), dtype=np.float32)  #: the observation's target image (clipped)
        self.depth_map = np.zeros((W, ny, nx))  #: depth wanted per cell [m]
        self.norm = np.ones(W)  #: sum of the depth map (the score's normaliser) [m]
        self._inside = np.zeros((W, ny, nx), dtype=bool)  # mask >= 0.5
        self._n_inside = np.zeros(W, dtype=np.int64)
        self._cells = ny * nx
        self._diff = np.empty((W, ny, nx))
        self._hit = np.empty((W, ny, nx), dtype=bool)

    def set(self, idx, masks: np.ndarray) -> None:
        """New targets for worlds ``idx`` (an index array), ``masks`` (len(idx), ny, nx) in [0, 1]."""
        m = np.asarray(masks, dtype=np.float32)
        depth = m.astype(np.float64) * self.target_depth
        norm = depth.sum(axis=(1, 2))
        if (norm <= 0.0).any():
            raise ValueError("the target carves nothing: its depth map sums to 0")
        self.mask[idx], self.mask_obs[idx], self.depth_map[idx], self.norm[idx] = m, np.clip(m, 0.0, 1.0), depth, norm
        self._inside[idx] = m >= 0.5
        self._n_inside[idx] = self._inside[idx].sum(axis=(1, 2))

    def evaluate(self, carved: np.ndarray, idx=None) -> dict[str, np.ndarray]:
        """``score``, ``potential`` (the score before its clip at 0), ``iou`` and
        ``depth_error`` [m] of carved maps, each (W,), of every world
        (``carved`` (W, ny, nx)) or of worlds ``idx`` (``carved`` (len(idx), ny, nx))."""
        if idx is None:
            sel, diff, hit = slice(None), self._diff, self._hit
        else:
            sel = idx
            diff, hit = np.empty(carved.shape), np.empty(carved.shape, dtype=bool)
        np.subtract(carved, self.depth_map[sel], out=diff)
        np.abs(diff, out=diff)
        err = diff.sum(axis=(1, 2))
        potential = 1.0 - err / self.norm[sel]
        score = np.minimum(np.maximum(potential, 0.0), 1.0)  # np.clip's values at less call overhead
        out = dict(score=score, potential=potential, depth_error=err / self._cells)
        np.greater_equal(carved, self.iou_threshold, out=hit)
        n_hit = np.count_nonzero(hit, axis=(1, 2))
        np.logical_and(hit, self._inside[sel], out=hit)
        inter = np.count_nonzero(hit, axis=(1, 2))
        union = n_hit + self._n_inside[sel] - inter
        out["iou"] = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
        return out


def reward_terms_batch(weights: RewardWeights, potential, prev_potential, heat, heat_ref) -> dict[str, np.ndarray]:
    """:func:`reward_terms` per world (every argument an array of shape (W,)): ``score_progress`` =
    weight * (gamma * potential - prev_potential), ``energy`` = -weight * heat / heat_ref."""
    return {
        "score_progress": weights.score_progress * (weights.gamma * potential - prev_potential),
        "energy": -weights.energy * np.maximum(heat, 0.0) / heat_ref,
    }

"""The batched map measures (TargetMaps, used by both envs) against the scalar definitions in rewards.py."""

from __future__ import annotations

import numpy as np
import pytest

from icecarve_env.rewards import TargetMaps, carved_iou, match_score

DEPTH = 0.003


def _case(rng, W=5, shape=(7, 9)):
    masks = (rng.random((W,) + shape) < 0.4).astype(np.float32)
    masks[:, 0, 0] = 1.0  # every target carves something
    # carved depths around the target depth, many exactly 0 and some exactly at the IoU threshold
    carved = np.where(rng.random((W,) + shape) < 0.3, 0.0, rng.uniform(0.0, 2.5 * DEPTH, (W,) + shape))
    carved[:, 1, 1] = 0.5 * DEPTH
    return masks, carved


def test_target_maps_equal_the_scalar_definitions():
    rng = np.random.default_rng(3)
    masks, carved = _case(rng)
    W = len(masks)
    maps = TargetMaps(W, masks.shape[1:], DEPTH, 0.5 * DEPTH)
    maps.set(np.arange(W), masks)
    m = maps.evaluate(carved)
    for i in range(W):
        target = masks[i].astype(np.float64) * DEPTH
        assert m["score"][i] == pytest.approx(match_score(carved[i], target), rel=1e-12, abs=1e-15)
        assert m["iou"][i] == carved_iou(carved[i], masks[i], 0.5 * DEPTH)  # integer counts: exact
        assert m["depth_error"][i] == pytest.approx(np.abs(carved[i] - target).mean(), rel=1e-12, abs=1e-18)
    # a subset of worlds gives the same numbers as the full batch
    idx = np.array([3, 1])
    sub = maps.evaluate(carved[idx], idx)
    for k in m:
        np.testing.assert_array_equal(sub[k], m[k][idx], err_msg=k)


def test_target_maps_new_targets_replace_only_their_worlds():
    rng = np.random.default_rng(4)
    masks, carved = _case(rng, W=3)
    maps = TargetMaps(3, masks.shape[1:], DEPTH, 0.5 * DEPTH)
    maps.set(np.arange(3), masks)
    before = maps.evaluate(carved)
    new = 1.0 - masks[1:2]
    new[0, 0, 0] = 1.0
    maps.set(np.array([1]), new)
    after = maps.evaluate(carved)
    for k in before:
        assert after[k][0] == before[k][0] and after[k][2] == before[k][2], k
    assert after["score"][1] == pytest.approx(match_score(carved[1], new[0].astype(np.float64) * DEPTH), rel=1e-12)
    np.testing.assert_array_equal(maps.mask_obs[1], new[0])


def test_target_maps_reject_an_empty_target():
    maps = TargetMaps(2, (4, 4), DEPTH, 0.5 * DEPTH)
    with pytest.raises(ValueError, match="carves nothing"):
        maps.set(np.arange(2), np.zeros((2, 4, 4)))

"""A train / held-out split of the carving targets, with look-alikes kept on one side.

A policy that is to carve shapes it has never seen is trained on ``TRAIN_TARGETS`` and scored on
``HELD_OUT_TARGETS``. Targets that look alike at the task's map size (``LOOK_ALIKES``: O / 0 / o / ring / circle,
I / 1 / l / line, ...) count as one: a group with a held-out member is held out whole, so no held-out target has
a twin in training.

Glyphs are drawn with the installed font and Pillow, whose rendering can change between versions; the held-out
targets' masks at the default map size are therefore committed (``icecarve_env/data/held_out_masks.npz``, written
by ``python -m icecarve_env.splits``) and :func:`held_out_masks` returns those, so that scores on them compare
across machines and releases.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .targets import DIGITS, LETTERS, SHAPES, make_target

#: Groups of targets that look alike on a 32 x 32 map (one side of the split each)
LOOK_ALIKES: tuple[tuple[str, ...], ...] = (
    ("letter:O", "letter:o", "digit:0", "shape:ring", "shape:circle"),
    ("letter:I", "letter:l", "digit:1", "shape:line"),
    ("letter:S", "letter:s", "digit:5"),
    ("letter:B", "digit:8"),
    ("letter:Z", "letter:z", "digit:2"),
    ("letter:G", "digit:6"),
    ("letter:q", "letter:g", "digit:9"),
    ("letter:W", "letter:w", "letter:M"),
    ("letter:K", "letter:k"),
    ("letter:R", "letter:P"),
    ("letter:C", "letter:c"),
    ("letter:X", "letter:x", "shape:cross"),
    ("letter:V", "letter:v"),
    ("letter:U", "letter:u"),
    ("shape:plus", "letter:t"),
    ("shape:diamond", "shape:square", "shape:frame"),
)

#: The held-out targets: letters, digits and shapes never trained on, nor their look-alikes
HELD_OUT_TARGETS: tuple[str, ...] = ("letter:G", "letter:R", "letter:W", "letter:K", "digit:7", "digit:4",
                                     "shape:star", "shape:triangle", "shape:diamond")


def _all_targets() -> tuple[str, ...]:
    return tuple([f"letter:{c}" for c in LETTERS] + [f"digit:{c}" for c in DIGITS] + [f"shape:{s}" for s in SHAPES])


def _held_out_side() -> frozenset[str]:
    side = set(HELD_OUT_TARGETS)
    for group in LOOK_ALIKES:
        if side.intersection(group):
            side.update(group)
    return frozenset(side)


#: Every other target whose look-alike group has no held-out member
TRAIN_TARGETS: tuple[str, ...] = tuple(t for t in _all_targets() if t not in _held_out_side())

#: Map size of the committed masks (the default task's)
MASK_RESOLUTION = (32, 32)
#: Stroke width [cells] of the committed glyphs (the default task's 18 mm at 5 mm cells)
MASK_MIN_STROKE = 3.6
MASKS = Path(__file__).resolve().parent / "data" / "held_out_masks.npz"


def held_out_masks() -> dict[str, np.ndarray]:
    """The committed held-out masks, name -> float32 (32, 32) (as ``make_target`` returns; pass one as
    ``target=``)."""
    z = np.load(MASKS)
    return {name: z[name].astype(np.float32) for name in HELD_OUT_TARGETS}


def render_held_out() -> dict[str, np.ndarray]:
    """The held-out masks as this installation draws them."""
    return {name: make_target(name, MASK_RESOLUTION, np.random.default_rng(0), min_stroke=MASK_MIN_STROKE)[0]
            for name in HELD_OUT_TARGETS}


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m icecarve_env.splits", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(MASKS))
    args = ap.parse_args()
    masks = render_held_out()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **{k: v.astype(np.float32) for k, v in masks.items()})
    print(f"wrote {len(masks)} masks to {args.out}; {len(TRAIN_TARGETS)} training targets")


if __name__ == "__main__":
    main()

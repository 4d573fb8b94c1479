"""Carve by hand: drive the emitter of IceCarve-v2 from the keyboard in the live viewer.

    python -m icecarve_env.play --preset column --target A

Opens a pygame window where there is a display, else a local web page (its address is printed; open it in any
browser and click into it). Controls: the arrow keys move the emitter at full speed, space switches the jet on and
off, + and - change its power by a quarter, r starts a new episode, Escape or q quits. The episode's score and
heat are printed when it ends.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

CONTROLS = "arrows: move   space: jet on/off   + / -: power   r: new episode   Esc / q: quit"
#: Power steps of + and -
POWER_STEP = 0.25
_MOVES = {"ArrowLeft": (-1.0, 0.0), "ArrowRight": (1.0, 0.0), "ArrowUp": (0.0, 1.0), "ArrowDown": (0.0, -1.0)}


class KeyboardPilot:
    """Actions (velocity mode, emitter 0; the others still and off) from the keys a viewer reports: held arrows
    move (the image's up is +y), and the presses since the last action switch the jet (space), step its power
    (+ / -) or ask for a new episode (r) or the end (Escape, q)."""

    def __init__(self, n_emitters: int = 1):
        self.n_emitters = int(n_emitters)
        self.on = False
        self.level = 1.0
        self.reset_asked = False
        self.quit_asked = False

    def action(self, held: set[str], pressed: list[str]) -> np.ndarray:
        for key in pressed:
            if key == " ":
                self.on = not self.on
            elif key in ("+", "="):
                self.level = min(1.0, self.level + POWER_STEP)
                self.on = True
            elif key == "-":
                self.level = max(0.0, self.level - POWER_STEP)
            elif key in ("r", "R"):
                self.reset_asked = True
            elif key in ("Escape", "q", "Q"):
                self.quit_asked = True
        v = np.zeros(2)
        for key, d in _MOVES.items():
            if key in held:
                v += d
        v = np.clip(v, -1.0, 1.0)
        a = np.tile(np.array([0.0, 0.0, -1.0], dtype=np.float32), self.n_emitters)
        a[:2] = v
        a[2] = 2.0 * (self.level if self.on else 0.0) - 1.0
        return a


def play(env, viewer, steps: int | None = None, seed: int | None = None, echo: bool = True) -> dict[str, Any]:
    """Play ``env`` (an IceCarve-v2 env with render_mode "human" and velocity actions) from ``viewer``'s keys
    (:mod:`icecarve_env.viewer`) until quit, or for ``steps`` steps; returns the last step's info."""
    u = env.unwrapped
    if u.render_mode != "human":
        raise ValueError(f"play needs an env made with render_mode='human', got {u.render_mode!r}")
    if u.cfg.action_mode != "velocity":
        raise ValueError(f"play drives velocity actions, got action_mode={u.cfg.action_mode!r}")
    u.viewer = viewer
    pilot = KeyboardPilot(u.cfg.n_emitters)
    _, info = env.reset(seed=seed)
    n = 0
    while steps is None or n < steps:
        a = pilot.action(viewer.held(), viewer.pressed())
        if pilot.quit_asked:
            break
        if pilot.reset_asked:
            pilot.reset_asked = False
            _, info = env.reset()
            continue
        _, _, term, trunc, info = env.step(a)
        n += 1
        if term or trunc:
            if echo:
                print(f"{info['target']}: score {info['score']:.3f}, heat {info['heat_injected']:.1f} J after "
                      f"{u.steps_taken} steps")
            env.reset()
    return dict(info, steps=n)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from .viewer import VIEWERS, make_viewer

    ap = argparse.ArgumentParser(prog="python -m icecarve_env.play", description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="column", help="default: %(default)s (the fastest level)")
    ap.add_argument("--target", default="random_letter", help="a target spec (default: %(default)s)")
    ap.add_argument("--viewer", choices=VIEWERS, default="auto", help="default: %(default)s")
    ap.add_argument("--port", type=int, default=8765, help="the web viewer's port (default: %(default)s)")
    ap.add_argument("--device", default=None, help="Warp device of the simulator (default: Warp's)")
    ap.add_argument("--steps", type=int, default=None, help="stop after this many steps (default: play until quit)")
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args(argv)
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    env = gym.make("IceCarve-v2", preset=args.preset, target=args.target, render_mode="human", device=args.device,
                   horizon="auto", viewer=args.viewer)
    viewer = make_viewer(args.viewer, title="IceCarve", fps=env.metadata["render_fps"], port=args.port,
                         help_text=CONTROLS)
    print(CONTROLS)
    try:
        return play(env, viewer, steps=args.steps, seed=args.seed)
    finally:
        env.close()


if __name__ == "__main__":
    main()

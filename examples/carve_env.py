"""Demo of the main job: a scripted heater carves a letter in IceCarve-v0, writes a video, prints the score.

The policy is greedy and uses only the observation: it steers the emitter toward the nearby target cell
with the largest remaining depth deficit and heats only over the target (``agents.baselines.greedy_policy``;
the path-tracing baseline and the evaluation CLI are in ``agents/``).

    python examples/carve_env.py [--target A] [--preset surface_flux] [--steps 200] [--video out/carve.mp4]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio

import icecarve_env  # noqa: F401  (registers IceCarve-v0)
from agents.baselines import greedy_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="A")
    ap.add_argument("--preset", default="surface_flux")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--device", default=None)
    ap.add_argument("--video", default="out/carve.mp4")
    args = ap.parse_args()

    env = gym.make("IceCarve-v0", preset=args.preset, target=args.target, device=args.device,
                   render_mode="rgb_array", max_episode_steps=args.steps)
    obs, info = env.reset(seed=0)
    cfg = env.unwrapped.cfg
    cells_per_action = cfg.max_emitter_speed * cfg.step_duration / (cfg.block_size[0] / cfg.resolution[0])
    frames = [env.render()]
    t0 = time.perf_counter()
    total = 0.0
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(greedy_policy(obs, cells_per_action))
        total += reward
        frames.append(env.render())
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    Path(args.video).parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(args.video, frames, fps=env.metadata["render_fps"])
    print(f"target {info['target']}: score {info['score']:.3f}, IoU {info['iou']:.3f}, depth error "
          f"{1000 * info['depth_error']:.2f} mm, return {total:.2f}, heat {info['heat_injected']:.0f} J, "
          f"{info['sim_time']:.1f} s simulated in {wall:.1f} s; video: {args.video}")


if __name__ == "__main__":
    main()

"""Demo of the main job: a scripted heater carves a letter in IceCarve-v2, writes a video, prints the score.

The default policy is the path tracer of ``agents.baselines`` (it follows the target's skeleton and dwells
until the observed depth is reached); ``--policy greedy`` heats where the remaining deficit is largest.
Both use only the observation and the env's public config.

    python examples/carve_env.py [--target A] [--policy trace] [--steps 400] [--video out/carve.mp4]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio

import icecarve_env  # noqa: F401  (registers IceCarve-v2)
from agents.baselines import POLICY_NAMES, make_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="A")
    ap.add_argument("--preset", default="surface_flux")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--policy", default="trace", choices=POLICY_NAMES)
    ap.add_argument("--device", default=None)
    ap.add_argument("--video", default="out/carve.mp4")
    args = ap.parse_args()

    env = gym.make("IceCarve-v2", preset=args.preset, target=args.target, device=args.device,
                   render_mode="rgb_array", horizon=args.steps)
    policy = make_policy(args.policy, env)
    obs, info = env.reset(seed=0)
    frames = [env.render()]
    t0 = time.perf_counter()
    total = 0.0
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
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

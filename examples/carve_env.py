"""Demo of the main job: a scripted heater carves a letter in IceCarve-v0, writes a video, prints the score.

The policy is greedy and uses only the observation: it steers the emitter toward the nearby target cell
with the largest remaining depth deficit and heats only over the target.

    python examples/carve_env.py [--target A] [--preset surface_flux] [--steps 200] [--video out/carve.mp4]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np

import icecarve_env  # noqa: F401  (registers IceCarve-v0)


def greedy_policy(obs: dict, cells_per_action: float, n_emitters: int = 1, reach_cells: float = 3.0) -> np.ndarray:
    """Per emitter: dwell and heat while the cell below still lacks depth; else move to the nearby target cell
    with the largest remaining deficit (heating only while over the target).

    Args:
        cells_per_action: map cells an emitter moves in one step at action 1 (max speed * step time / cell size).
    """
    target = obs["target"][0]
    deficit = np.clip(target * 0.5 - obs["depth"][0], 0.0, None)  # depth 0.5 == the target depth
    ny, nx = deficit.shape
    yy, xx = np.mgrid[0:ny, 0:nx]
    action = np.zeros((n_emitters, 3), dtype=np.float32)
    for k in range(n_emitters):
        ex, ey, _ = obs["emitters"][3 * k: 3 * k + 3]
        cx, cy = (ex + 1) / 2 * nx - 0.5, (ey + 1) / 2 * ny - 0.5  # emitter position in cells
        ix0, iy0 = int(np.clip(round(cx), 0, nx - 1)), int(np.clip(round(cy), 0, ny - 1))
        on_target = target[iy0, ix0] > 0.5
        if deficit[iy0, ix0] > 0.2:  # still more than 40% of the target depth to go: stay and heat
            action[k] = (0.0, 0.0, 1.0)
            continue
        dist = np.hypot(xx - cx, yy - cy)
        value = deficit * np.exp(-dist / reach_cells)
        value[dist < 0.75] = 0.0
        iy, ix = np.unravel_index(np.argmax(value), value.shape)
        step = np.array([ix - cx, iy - cy]) / cells_per_action
        action[k, :2] = step / max(np.abs(step).max(), 1.0)
        action[k, 2] = 1.0 if on_target else -1.0
    return action.reshape(-1)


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

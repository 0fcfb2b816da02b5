"""A demo rollout: a simple reactive heuristic roams the paper scene; prints what happened and
saves a rendered PNG. ``python -m diffdrive_env.demo --steps 1000 --out demo.png``.

The heuristic (steer toward the freer side, slow down near obstacles) is deliberately minimal;
the benchmark's ``baselines.ScriptedAvoider`` is the serious one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)


def heuristic(obs: np.ndarray) -> np.ndarray:
    """Wheel commands from the normalised range fan (right to left) of an observation."""
    ranges = obs[:-2]
    n = len(ranges)
    right, front, left = ranges[: n // 3], ranges[n // 3 : 2 * n // 3], ranges[2 * n // 3 :]
    speed = float(np.clip((front.min() - 0.08) * 3.0, -0.3, 0.8))
    turn = float(np.clip((left.mean() - right.mean()) * 2.0, -0.6, 0.6))
    if front.min() < 0.12:
        turn = 0.6 if left.mean() >= right.mean() else -0.6
    return np.array([speed - turn, speed + turn], dtype=np.float32)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="paper", choices=["paper", "clutter", "empty"])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("demo.png"))
    args = parser.parse_args(argv)

    env = gym.make("DiffDrive-v0", scene=args.scene, render_mode="rgb_array")
    env = gym.wrappers.TimeLimit(env.unwrapped, max_episode_steps=args.steps)
    obs, info = env.reset(seed=args.seed)
    distance, collisions, previous = 0.0, 0, info["pose"]
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(heuristic(obs))
        distance += float(np.linalg.norm(info["pose"][:2] - previous[:2]))
        collisions += info["collision"]
        previous = info["pose"]
        if terminated or truncated:
            break
    frame = env.render()
    from PIL import Image  # matplotlib depends on pillow, so it is always there

    Image.fromarray(frame).save(args.out)
    print(
        f"{args.scene}: {info['t']:.1f} s simulated, distance {distance:.2f} m, "
        f"{collisions} control periods in contact, picture saved to {args.out}"
    )


if __name__ == "__main__":
    main()

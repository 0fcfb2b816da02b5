"""A demo rollout: a simple reactive heuristic roams a scene, then the demo prints what happened
and saves the rendered picture as OUT/demo.png (OUT is demo-out/ unless given).

    diffdrive-demo --steps 1000
    diffdrive-demo --out docs      # regenerates the docs' picture (a tracked file)

(also python -m diffdrive_env.demo). The picture is drawn with pygame when the render extra is
installed (pip install -e ".[render]") and with matplotlib otherwise. The heuristic (steer toward
the freer side, slow down near obstacles) is deliberately minimal; the benchmark's
baselines.ScriptedAvoider is the serious one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.cli_types import (
    create_folder,
    non_negative_int,
    output_folder,
    positive_int,
)

PICTURE = "demo.png"
DEFAULT_OUT = Path("demo-out")  # a folder of the user's (ignored by git), never a tracked file


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after every option's help, and the description as written."""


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


def build_parser(prog: str = "diffdrive-demo") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument(
        "--scene", default="paper", choices=["paper", "clutter", "empty"], help="the room to roam"
    )
    parser.add_argument(
        "--steps", type=positive_int, default=1000, help="control periods of 0.05 s to run"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the episode's reset"
    )
    parser.add_argument(
        "--out",
        type=output_folder,
        default=DEFAULT_OUT,
        help=f"folder for the picture ({PICTURE} inside), created if missing",
    )
    return parser


def main(argv: list[str] | None = None, prog: str = "diffdrive-demo") -> None:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    create_folder(parser, args.out)
    from diffdrive_env.rendering import pygame_available, render_frame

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
    backend = "pygame" if pygame_available() else "matplotlib"
    frame = render_frame(env, backend)
    env.close()
    from PIL import Image  # matplotlib depends on pillow, so it is always there

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / PICTURE
    Image.fromarray(frame).save(path)
    print(
        f"{args.scene}: {info['t']:.1f} s simulated, distance {distance:.2f} m, "
        f"{collisions} control periods in contact"
    )
    print(f"picture ({backend}) saved to {path}")


if __name__ == "__main__":
    main(prog="python -m diffdrive_env.demo")

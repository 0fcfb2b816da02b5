"""Show what trajectory deduction exposes: the scripted avoider roams the paper scene on a robot
whose wheels differ from their nominal radius; the env renderer draws the true and the deduced
path, matplotlib the Fig. 5-style comparison::

    python -m deduction.demo --wheel-radius-error 0.01 -0.01 --out docs/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import diffdrive_env  # noqa: F401
from deduction.plot import plot_trajectory
from deduction.wrapper import DeadReckoning


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--method", default="paper")
    parser.add_argument(
        "--wheel-radius-error", type=float, nargs=2, default=(0.01, -0.01), metavar=("E_L", "E_R")
    )
    parser.add_argument("--out", type=Path, default=Path("."))
    args = parser.parse_args(argv)
    from PIL import Image

    from baselines.scripted import ScriptedAvoider

    env = DeadReckoning(
        gym.make(
            "DiffDrive-v0",
            render_mode="rgb_array",
            max_episode_steps=args.steps,
            wheel_radius_error=tuple(args.wheel_radius_error),
        ),
        method=args.method,
    )
    controller = ScriptedAvoider()
    obs, info = env.reset(seed=args.seed)
    for _ in range(args.steps):
        obs, _, terminated, truncated, info = env.step(controller.predict(obs)[0])
        if terminated or truncated:
            break
    args.out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(env.render()).save(args.out / "deduction_render.png")
    plot_trajectory(
        env.trajectory(),
        args.out / "deduction_plot.png",
        title=f"wheel_radius_error={tuple(args.wheel_radius_error)}",
    )
    odo = info["odometry"]
    print(
        f"{odo['distance']:.2f} m driven, deduced pose {odo['position_error']:.3f} m off "
        f"({100 * odo['drift_ratio']:.2f} % of the path); pictures in {args.out}"
    )


if __name__ == "__main__":
    main()

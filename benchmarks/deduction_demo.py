"""Show what trajectory deduction exposes: the scripted avoider roams the paper scene on a robot
whose wheels differ from their nominal radius, and the demo saves two pictures in OUT:
deduction_render.png (the env's top-down view with the true and the deduced path) and
deduction_plot.png (the paper's Fig. 5-style comparison with the position error over time).
OUT is demo-out/ unless given.

    python -m benchmarks.deduction_demo --wheel-radius-error 0.01 -0.01
    python -m benchmarks.deduction_demo --out docs   # regenerates the docs' pictures (tracked)

The top-down view is drawn with pygame when the render extra is installed
(pip install -e ".[render]") and with matplotlib otherwise.
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import diffdrive_env  # noqa: F401
from deduction.kinematics import METHODS
from deduction.plot import plot_trajectory
from deduction.wrapper import DeadReckoning
from diffdrive_env.cli_types import (
    create_folder,
    non_negative_int,
    output_folder,
    positive_int,
)
from diffdrive_env.demo import DEFAULT_OUT, HelpFormatter

RENDER, PLOT = "deduction_render.png", "deduction_plot.png"


def build_parser(prog: str = "python -m benchmarks.deduction_demo") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument(
        "--steps", type=positive_int, default=1000, help="control periods of 0.05 s to run"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the episode's reset"
    )
    parser.add_argument(
        "--method", default="paper", choices=METHODS, help="integrator of the deduced path"
    )
    parser.add_argument(
        "--wheel-radius-error",
        type=float,
        nargs=2,
        default=(0.01, -0.01),
        metavar=("E_L", "E_R"),
        help="relative error of the left and right wheel radius of the simulated robot "
        "(0.01 = 1 %% larger than nominal); the deduction assumes the nominal radius",
    )
    parser.add_argument(
        "--out",
        type=output_folder,
        default=DEFAULT_OUT,
        help=f"folder for the pictures ({RENDER} and {PLOT} inside), created if missing",
    )
    return parser


def main(argv: list[str] | None = None, prog: str = "python -m benchmarks.deduction_demo") -> None:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    create_folder(parser, args.out)
    from PIL import Image  # matplotlib depends on pillow, so it is always there

    from baselines.scripted import ScriptedAvoider
    from diffdrive_env.rendering import pygame_available, render_frame, robot_caption

    errors = tuple(args.wheel_radius_error)
    env = DeadReckoning(
        gym.make(
            "DiffDrive-v0",
            render_mode="rgb_array",
            max_episode_steps=args.steps,
            wheel_radius_error=errors,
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
    backend = "pygame" if pygame_available() else "matplotlib"
    Image.fromarray(render_frame(env, backend)).save(args.out / RENDER)
    robot = robot_caption("default", env.unwrapped.episode_config.robot)
    title = f"Deduction demo: scripted avoider, paper scene, {robot}\n(deduced with nominal radii)"
    plot_trajectory(env.trajectory(), args.out / PLOT, title=title)
    env.close()
    odo = info["odometry"]
    print(
        f"{odo['distance']:.2f} m driven, deduced pose {odo['position_error']:.3f} m off "
        f"({100 * odo['drift_ratio']:.2f} % of the path)"
    )
    print(f"pictures saved to {args.out / RENDER} ({backend}) and {args.out / PLOT}")


if __name__ == "__main__":
    main()

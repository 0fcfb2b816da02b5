"""Speed benchmark: steps/s of DiffDrive-v0 against CartPole-v1 in the same process.

Machines are noisy, so the environments run in interleaved rounds and the report gives medians
and the median of the per-round ratios::

    python -m benchmarks.env_bench            # default settings, 7 rounds of 5000 steps
    python -m benchmarks.env_bench --scene clutter --rounds 11
    python -m benchmarks.env_bench --vector   # the batched env (benchmarks/vector_bench.py)
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.cli_types import create_folder, output_file, picture_file, positive_int


def steps_per_second(env: gym.Env, steps: int, seed: int = 0) -> float:
    """Step env with pre-drawn random actions, resetting when episodes end; return steps/s."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def compare(
    makers: dict[str, Callable[[], gym.Env]], steps: int, rounds: int
) -> dict[str, list[float]]:
    """Interleaved rounds: steps/s of every env per round."""
    envs = {name: make() for name, make in makers.items()}
    for env in envs.values():  # warm-up: imports, caches, first reset
        steps_per_second(env, min(steps, 200))
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for r in range(rounds):
        for name, env in envs.items():
            rates[name].append(steps_per_second(env, steps, seed=r))
    for env in envs.values():
        env.close()
    return rates


def report(rates: dict[str, list[float]], reference: str) -> str:
    """Median steps/s per env and the median per-round ratio to the reference env."""
    lines = []
    for name, values in rates.items():
        line = f"{name:32s} median {statistics.median(values):9.0f} steps/s"
        if name != reference:
            ratios = [a / b for a, b in zip(values, rates[reference])]
            line += f"   ratio to {reference}: {statistics.median(ratios):.3f}"
            line += f" (rounds {min(ratios):.3f}-{max(ratios):.3f})"
        lines.append(line)
    return "\n".join(lines)


def _pymunk_rays(world, pose: tuple[float, float, float]) -> list:
    """The range fan as one pymunk segment query per ray: what the batched cast replaces."""
    import math

    import pymunk

    from diffdrive_env.sim.world import STATIC_CATEGORY

    sensor = world.sensor
    px, py = sensor.origin(*pose)
    only_static = pymunk.ShapeFilter(mask=STATIC_CATEGORY)
    reach = sensor.cfg.max_range
    return [
        world.space.segment_query_first(
            (px, py),
            (px + reach * math.cos(pose[2] + a), py + reach * math.sin(pose[2] + a)),
            0.0,
            only_static,
        )
        for a in sensor.angles
    ]


def breakdown(scene: str, steps: int = 5000) -> str:
    """Median time per call of the step's parts: physics (and Chipmunk's solve in it), ray
    cast, and the whole step."""
    import timeit

    env = gym.make("DiffDrive-v0", scene=scene)
    env.reset(seed=0)
    base = env.unwrapped
    world = base.world
    pose = base.robot.pose
    action = np.array([0.4, 0.5], dtype=np.float32)

    def per_call(fn: Callable[[], object]) -> float:
        return (
            1e6 * statistics.median(timeit.repeat(fn, number=steps // 5, repeat=5)) / (steps // 5)
        )

    from diffdrive_env.sim import chipmunk

    substeps, space = base.config.sim.substeps, chipmunk.space_handle(world.space)
    h = base.config.sim.dt / substeps

    def solve() -> None:
        for _ in range(substeps):
            chipmunk.space_step(space, h)

    parts = {
        f"physics (world.step, {substeps} substeps)": per_call(lambda: world.step(3.0, 4.0)),
        f"  of it Chipmunk's solve ({substeps} cpSpaceStep)": per_call(solve),
        "range sensor (batched ray cast)": per_call(lambda: world.sensor.cast(*pose)),
        "same rays, one pymunk query each": per_call(lambda: _pymunk_rays(world, pose)),
        "whole env.step": per_call(lambda: env.step(action)),
    }
    return "\n".join(f"{name:40s} {us:6.1f} us" for name, us in parts.items())


def _replot(parser: argparse.ArgumentParser, numbers: str, png: str) -> None:
    """The picture of a saved ``--vector --json`` run; a bad file is an argparse error."""
    from benchmarks import vector_bench

    try:
        rates, floor, scene = vector_bench.load_json(numbers)
    except (OSError, ValueError) as e:
        parser.error(f"--replot: {e}")
    vector_bench.plot(rates, png, floor, scene)
    print(f"plot: {png} (from the {len(rates)} configurations in {numbers})")


def _check_outputs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """--plot and --json: allowed together with what, and writable, before any benchmark (its
    numbers must not be lost to a path that fails at the end)."""
    if args.plot and not (args.vector or args.replot):
        parser.error("--plot goes with --vector (or --replot)")
    if args.json and not args.vector:
        parser.error("--json goes with --vector")
    for path in (args.plot, args.json):
        if path is not None:
            create_folder(parser, path.parent, "the folder of")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.env_bench",
        description=(
            "Speed benchmark: steps/s of DiffDrive-v0 against CartPole-v1 in the same process, "
            "in interleaved rounds (medians, and the median of the per-round ratios)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--steps", type=positive_int, default=5000, help="steps per round")
    parser.add_argument("--rounds", type=positive_int, default=7, help="interleaved rounds")
    parser.add_argument(
        "--scene", default="paper", choices=["paper", "clutter", "empty"], help="scene stepped"
    )
    parser.add_argument("--breakdown", action="store_true", help="also time the step's parts")
    parser.add_argument(
        "--vector",
        action="store_true",
        help="the batched env instead: SyncVectorEnv and the native env at N = 1, 8, 64, 256, "
        "with and without DeadReckoningVector (--steps counts robot-steps per configuration)",
    )
    parser.add_argument(
        "--plot",
        metavar="PNG",
        type=picture_file,
        help="with --vector or --replot: draw us per robot-step against N to PNG",
    )
    parser.add_argument(
        "--json",
        metavar="FILE",
        type=output_file,
        help="with --vector: also save the numbers, to --replot later",
    )
    parser.add_argument(
        "--replot",
        metavar="FILE",
        help="with --plot: draw from the numbers --json saved, without benchmarking",
    )
    args = parser.parse_args(argv)
    _check_outputs(parser, args)
    if args.replot:
        if args.vector or not args.plot:
            parser.error("--replot goes with --plot, and without --vector")
        _replot(parser, args.replot, args.plot)
        return
    if args.vector:
        from benchmarks import vector_bench

        print(
            f"{args.rounds} interleaved rounds x {args.steps} robot-steps per configuration, "
            f"scene {args.scene}, numpy {np.__version__}",
            flush=True,
        )
        rates = vector_bench.run(
            args.scene, args.steps, args.rounds, progress=lambda m: print(m, flush=True)
        )
        floor = vector_bench.solver_floor(args.scene)
        print(vector_bench.report(rates, floor))
        if args.json:
            vector_bench.save_json(rates, args.json, floor, args.scene)
            print(f"numbers: {args.json}")
        if args.plot:
            vector_bench.plot(rates, args.plot, floor, args.scene)
            print(f"plot: {args.plot}")
        print(vector_bench.rss_line())
        return
    makers = {
        "CartPole-v1": lambda: gym.make("CartPole-v1"),
        f"DiffDrive-v0 ({args.scene})": lambda: gym.make("DiffDrive-v0", scene=args.scene),
    }
    rates = compare(makers, args.steps, args.rounds)
    print(f"{args.rounds} rounds x {args.steps} steps, numpy {np.__version__}")
    print(report(rates, "CartPole-v1"))
    if args.breakdown:
        print(breakdown(args.scene))
    from benchmarks.vector_bench import rss_line

    print(rss_line())


if __name__ == "__main__":
    main()

"""Overhead of the ``DeadReckoning`` wrapper, measured like ``diffdrive_env.bench``::

python -m deduction.bench            # DiffDrive-v0 with and without the wrapper, + CartPole
"""

from __future__ import annotations

import argparse
import statistics

import gymnasium as gym

from deduction.wrapper import DeadReckoning
from diffdrive_env.bench import compare, report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="steps per round")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    args = parser.parse_args(argv)
    makers = {
        "CartPole-v1": lambda: gym.make("CartPole-v1"),
        "DiffDrive-v0": lambda: gym.make("DiffDrive-v0"),
        "DeadReckoning(DiffDrive-v0)": lambda: DeadReckoning(gym.make("DiffDrive-v0")),
    }
    rates = compare(makers, args.steps, args.rounds)
    print(f"{args.rounds} rounds x {args.steps} steps")
    print(report(rates, "CartPole-v1"))
    overhead = [
        plain / wrapped - 1
        for plain, wrapped in zip(rates["DiffDrive-v0"], rates["DeadReckoning(DiffDrive-v0)"])
    ]
    print(f"DeadReckoning overhead per step: median {100 * statistics.median(overhead):.1f} %")


if __name__ == "__main__":
    main()

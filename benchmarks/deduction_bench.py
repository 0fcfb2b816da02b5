"""Overhead of the ``DeadReckoning`` wrapper, measured like ``benchmarks.env_bench``::

python -m benchmarks.deduction_bench              # DiffDrive-v0 with and without it, + CartPole
python -m benchmarks.deduction_bench --breakdown  # also the floor: partial wrappers

The overhead is the median over interleaved rounds of (plain steps/s) / (wrapped steps/s) - 1,
so it includes what the wrapper costs the env step around it (caches), not just its own lines.
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.env_bench import compare, report
from deduction.wrapper import DeadReckoning
from diffdrive_env.cli_types import positive_int


class PassThrough(gym.Wrapper):
    """One more wrapper layer and nothing else: the cost of being a wrapper at all."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        return self.env.step(action)


class ReadInputs(gym.Wrapper):
    """Reads, as floats, the info arrays a deduction needs; adds nothing."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        out = self.env.step(action)
        info = out[4]
        info["wheel_speeds"].tolist()
        info["wheel_speeds_cmd"].tolist()
        info["pose"].tolist()
        return out


class ContractOutputs(gym.Wrapper):
    """Adds the ``info`` entries the odometry contract requires (docs/deduction.md) as constants."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        out = self.env.step(action)
        info = out[4]
        info["odometry"] = {
            "pose": np.array((0.0, 0.0, 0.0)),
            "position_error": 0.0,
            "heading_error": 0.0,
            "distance": 0.0,
            "drift_ratio": 0.0,
        }
        info["drift_m"] = 0.0
        return out


PARTS = {
    "pass-through wrapper": PassThrough,
    "read inputs only": ReadInputs,
    "write info['odometry'] only": ContractOutputs,
}

# Every env the benchmarks of this wrapper run (also benchmarks.instruction_count's): the
# references and the wrapped env, then the partial wrappers of --breakdown.
MAKERS = {
    "CartPole-v1": lambda: gym.make("CartPole-v1"),
    "DiffDrive-v0": lambda: gym.make("DiffDrive-v0"),
    "DeadReckoning(DiffDrive-v0)": lambda: DeadReckoning(gym.make("DiffDrive-v0")),
    **{name: (lambda cls=cls: cls(gym.make("DiffDrive-v0"))) for name, cls in PARTS.items()},
}
BASIC = ("CartPole-v1", "DiffDrive-v0", "DeadReckoning(DiffDrive-v0)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.deduction_bench",
        description=(
            "Overhead of the DeadReckoning wrapper in percent of a DiffDrive-v0 step, measured "
            "in interleaved rounds in one process (medians)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--steps", type=positive_int, default=5000, help="steps per round")
    parser.add_argument("--rounds", type=positive_int, default=7, help="interleaved rounds")
    parser.add_argument(
        "--breakdown", action="store_true", help="also time wrappers that do only parts of the job"
    )
    args = parser.parse_args(argv)
    makers = dict(MAKERS) if args.breakdown else {name: MAKERS[name] for name in BASIC}
    rates = compare(makers, args.steps, args.rounds)
    print(f"{args.rounds} rounds x {args.steps} steps")
    print(report(rates, "CartPole-v1"))
    plain = rates["DiffDrive-v0"]
    step_us = 1e6 / statistics.median(plain)
    for name in list(makers)[2:]:
        overhead = statistics.median(p / w - 1 for p, w in zip(plain, rates[name]))
        label = "DeadReckoning" if name.startswith("DeadReckoning") else name
        print(
            f"{label:28s} overhead per step: median {100 * overhead:4.1f} %"
            f"  ({overhead * step_us:.1f} us of a {step_us:.1f} us step)"
        )


if __name__ == "__main__":
    main()

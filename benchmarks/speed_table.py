"""The speed table: every env of the project against CartPole, side by side in one process.

``python -m benchmarks.speed_table`` runs, in interleaved rounds of the same number of
robot-steps each, CartPole-v1 and Gymnasium's own batched CartPole (the references), the single
``DiffDrive-v0`` (bare and with ``DeadReckoning``), ``DiffDriveNav-v0``, and the native batched
envs at N = 1 to 256 (bare and with ``DeadReckoningVector``), and prints one Markdown table:
robot-steps per second (median over rounds), microseconds per robot-step, and the ratio to
CartPole-v1 (median of the per-round ratios), with the machine's load before and after. Then,
for both tasks, the batched env at 64 robots over its single env per robot-step, measured
first (before the table's envs exist) in short interleaved chunks (single, batched, single),
which a machine whose speed drifts within a round disturbs less than the table's ratios; those
chunks time steps only, no resets (the table's rows time whatever resets their robot-steps
reach: a single env's episode ends, few of a batched env's).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pymunk

import diffdrive_env  # noqa: F401  (registers the ids)
from benchmarks.vector_bench import rss_line, single_rate, vector_rate
from diffdrive_env.cli_types import positive_int

SIZES = (1, 8, 64, 256)
CARTPOLE_BATCH = 64


def configurations(scene: str, sizes: tuple[int, ...]) -> dict[str, tuple[Callable, bool]]:
    """Row name -> (constructor, is a vector env), in the order each round runs them."""
    from deduction import DeadReckoning, DeadReckoningVector

    def batched(
        env_id: str, n: int, odometry: bool = False, covariance: bool = False, **kwargs
    ) -> Callable:
        def make() -> gym.vector.VectorEnv:
            mode = "vector_entry_point"
            env = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
            model = "default" if covariance else None
            return DeadReckoningVector(env, error_model=model) if odometry else env

        return make

    rows: dict[str, tuple[Callable, bool]] = {
        "CartPole-v1": (lambda: gym.make("CartPole-v1"), False),
        f"CartPole-v1 batched x{CARTPOLE_BATCH} (Gymnasium's)": (
            lambda: gym.make_vec(
                "CartPole-v1", num_envs=CARTPOLE_BATCH, vectorization_mode="vector_entry_point"
            ),
            True,
        ),
        f"DiffDrive-v0 ({scene})": (lambda: gym.make("DiffDrive-v0", scene=scene), False),
        f"DiffDrive-v0 ({scene}) + DeadReckoning": (
            lambda: DeadReckoning(gym.make("DiffDrive-v0", scene=scene)),
            False,
        ),
        f"DiffDrive-v0 ({scene}) + DeadReckoning(error_model)": (
            lambda: DeadReckoning(gym.make("DiffDrive-v0", scene=scene), error_model="default"),
            False,
        ),
        "DiffDriveNav-v0 (clutter)": (lambda: gym.make("DiffDriveNav-v0"), False),
    }
    for n in sizes:
        rows[f"DiffDrive-v0 batched x{n}"] = (batched("DiffDrive-v0", n, scene=scene), True)
        rows[f"DiffDrive-v0 batched x{n} + DeadReckoningVector"] = (
            batched("DiffDrive-v0", n, odometry=True, scene=scene),
            True,
        )
        rows[f"DiffDrive-v0 batched x{n} + DeadReckoningVector(error_model)"] = (
            batched("DiffDrive-v0", n, odometry=True, covariance=True, scene=scene),
            True,
        )
    rows["DiffDriveNav-v0 batched x64"] = (batched("DiffDriveNav-v0", 64), True)
    return rows


def measure(
    scene: str, robot_steps: int, rounds: int, sizes: tuple[int, ...], progress: bool = True
) -> dict[str, list[float]]:
    """Robot-steps per second of every configuration, one value per round (interleaved)."""
    made = {name: (make(), vec) for name, (make, vec) in configurations(scene, sizes).items()}
    for env, vec in made.values():  # warm-up: imports, numba's caches, first resets
        (vector_rate if vec else single_rate)(env, 300, seed=0)
    rates: dict[str, list[float]] = {name: [] for name in made}
    for r in range(rounds):
        for name, (env, vec) in made.items():
            rate = vector_rate if vec else single_rate
            rates[name].append(rate(env, robot_steps, r + 1))
        if progress:
            print(f"round {r + 1}/{rounds} done", flush=True)
    for env, _ in made.values():
        env.close()
    return rates


GAIN_BATCH = 64


def _single_rate(env: gym.Env, actions: np.ndarray) -> float:
    """Steps per second of a single env over ``actions``, its resets (where an episode ends)
    not timed."""
    timed = 0.0
    for action in actions:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        timed += time.perf_counter() - start
        if terminated or truncated:
            env.reset()
    return len(actions) / timed


def _batched_rate(env: gym.vector.VectorEnv, actions: np.ndarray) -> float:
    """Robot-steps per second of a batched env over ``actions`` (one row per step); the caller
    keeps its episodes from ending inside (no autoreset is timed)."""
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return len(actions) * env.num_envs / (time.perf_counter() - start)


def batch_gain(env_id: str, pairs: int, **kwargs) -> list[float]:
    """Per robot-step rate of ``env_id`` batched at ``GAIN_BATCH`` robots over the single env,
    one ratio per pair of chunks (1,500 single steps, 1,600 batched robot-steps, 1,500 single
    steps), after a warm-up of each; no reset is timed in either (a batched env about to reach
    its episodes' end is reset between chunks, untimed)."""
    single = gym.make(env_id, **kwargs)
    batched = gym.make_vec(
        env_id, num_envs=GAIN_BATCH, vectorization_mode="vector_entry_point", **kwargs
    )
    rng = np.random.default_rng(0)
    one = rng.uniform(-1, 1, (1500, 2)).astype(np.float32)
    many = rng.uniform(-1, 1, (1600 // GAIN_BATCH, GAIN_BATCH, 2)).astype(np.float32)
    single.reset(seed=0)
    batched.reset(seed=0)
    length, done = batched.unwrapped.max_episode_steps, 0
    _single_rate(single, one[:300])
    gains = []
    for k in range(pairs + 1):  # the first pair warms up
        if length is not None and done + len(many) > length:
            batched.reset(seed=k)
            done = 0
        first = _single_rate(single, one)
        rate = _batched_rate(batched, many)
        done += len(many)
        if k:
            gains.append(rate / ((first + _single_rate(single, one)) / 2))
    single.close()
    batched.close()
    return gains


def gain_line(name: str, gains: list[float]) -> str:
    """One line: the median gain with its quartiles."""
    q1, _, q3 = statistics.quantiles(gains, n=4) if len(gains) > 1 else (gains[0],) * 3
    return (
        f"{name} batched x{GAIN_BATCH} over the single env, per robot-step: median "
        f"{statistics.median(gains):.2f} (quartiles {q1:.2f}-{q3:.2f}, {len(gains)} pairs)"
    )


def table(rates: dict[str, list[float]]) -> str:
    """The Markdown table: robot-steps/s, us per robot-step, x CartPole-v1 (per robot-step)."""
    reference = rates["CartPole-v1"]
    lines = [
        "| env | robot-steps/s | µs/robot-step | × CartPole-v1 (rounds) |",
        "|---|---:|---:|---|",
    ]
    for name, values in rates.items():
        rate = statistics.median(values)
        ratios = [a / b for a, b in zip(values, reference)]
        spread = f"{statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f})"
        lines.append(f"| {name} | {rate:,.0f} | {1e6 / rate:.1f} | {spread} |")
    return "\n".join(lines)


def machine() -> str:
    """What the figures were measured on: CPU, cores, versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, numpy "
        f"{np.__version__}, pymunk {pymunk.version}, gymnasium {gym.__version__}"
    )


def load() -> str:
    """The 1-minute load average (Unix), or 'unknown'."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.speed_table",
        description=(
            "Every env of the project against CartPole-v1, in interleaved rounds in one "
            "process: one Markdown table (medians; ratios per robot-step)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--robot-steps", type=positive_int, default=6000, help="robot-steps per configuration"
    )
    parser.add_argument("--rounds", type=positive_int, default=5, help="interleaved rounds")
    parser.add_argument("--scene", default="paper", choices=["paper", "clutter", "empty"])
    parser.add_argument(
        "--sizes", type=positive_int, nargs="+", default=list(SIZES), help="batch sizes"
    )
    parser.add_argument(
        "--pairs",
        type=positive_int,
        default=20,
        help="interleaved pairs of the batched-over-single lines",
    )
    args = parser.parse_args(argv)
    before = load()
    # the gains first, in a process that holds no other envs yet
    roam = batch_gain("DiffDrive-v0", args.pairs, scene=args.scene)
    nav = batch_gain("DiffDriveNav-v0", args.pairs)
    rates = measure(args.scene, args.robot_steps, args.rounds, tuple(args.sizes))
    print()
    print(table(rates))
    print()
    print(gain_line(f"DiffDrive-v0 ({args.scene})", roam))
    print(gain_line("DiffDriveNav-v0 (clutter)", nav))
    print()
    print(f"{args.rounds} rounds x {args.robot_steps} robot-steps; {machine()}")
    print(f"load average (1 min): {before} before, {load()} after; {rss_line()}")


if __name__ == "__main__":
    main()

"""Speed of the batched env against the single one and CartPole, in one process.

``python -m benchmarks.env_bench --vector`` runs, in interleaved rounds of the same number of
robot-steps each: CartPole-v1 and DiffDrive-v0 through ``gym.make``, Gymnasium's
``SyncVectorEnv`` of ``DiffDrive-v0`` copies, and the native batched env at several sizes, with
and without ``DeadReckoningVector``. It reports robot-steps per second (medians over rounds),
microseconds per robot-step, the ratios to the single env and to CartPole (medians of per-round
ratios), and the dead-reckoning wrapper's share of a batched step.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)

SIZES = (1, 8, 64, 256)
SYNC_SIZE = 8


def single_rate(env: gym.Env, robot_steps: int, seed: int) -> float:
    """Steps per second of a single env under seeded random actions (resets included)."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (robot_steps, *env.action_space.shape)).astype(np.float32)
    if isinstance(env.action_space, gym.spaces.Discrete):
        actions = rng.integers(0, env.action_space.n, robot_steps)
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return robot_steps / (time.perf_counter() - start)


def vector_rate(env: gym.vector.VectorEnv, robot_steps: int, seed: int) -> float:
    """Robot-steps per second of a vector env under seeded random actions."""
    steps = max(1, robot_steps // env.num_envs)
    rng = np.random.default_rng(seed)
    space = env.single_action_space
    if isinstance(space, gym.spaces.Discrete):  # Gymnasium's batched CartPole, a reference
        actions = rng.integers(0, space.n, (steps, env.num_envs))
    else:
        actions = rng.uniform(-1, 1, (steps, env.num_envs, *space.shape)).astype(np.float32)
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return steps * env.num_envs / (time.perf_counter() - start)


def makers(scene: str, sizes: tuple[int, ...]) -> dict[str, tuple[Callable[[], object], bool]]:
    """Name -> (constructor, is a vector env), in the order they run in each round."""
    from deduction import DeadReckoningVector

    def native(n: int, odometry: bool = False) -> Callable[[], object]:
        def make() -> gym.vector.VectorEnv:
            env = gym.make_vec(
                "DiffDrive-v0", num_envs=n, vectorization_mode="vector_entry_point", scene=scene
            )
            return DeadReckoningVector(env) if odometry else env

        return make

    out: dict[str, tuple[Callable[[], object], bool]] = {
        "CartPole-v1": (lambda: gym.make("CartPole-v1"), False),
        "DiffDrive-v0": (lambda: gym.make("DiffDrive-v0", scene=scene), False),
        f"SyncVectorEnv x{SYNC_SIZE}": (
            lambda: gym.make_vec(
                "DiffDrive-v0", num_envs=SYNC_SIZE, vectorization_mode="sync", scene=scene
            ),
            True,
        ),
    }
    for n in sizes:
        out[f"native x{n}"] = (native(n), True)
        out[f"native x{n} + DeadReckoningVector"] = (native(n, odometry=True), True)
    return out


def run(
    scene: str = "paper",
    robot_steps: int = 8000,
    rounds: int = 5,
    sizes: tuple[int, ...] = SIZES,
    progress: Callable[[str], None] | None = None,
) -> dict[str, list[float]]:
    """Robot-steps per second of every configuration, one value per round."""
    made = {name: (make(), vec) for name, (make, vec) in makers(scene, sizes).items()}
    for env, vec in made.values():  # warm-up: imports, caches, first resets
        (vector_rate if vec else single_rate)(env, 300, seed=0)
    rates: dict[str, list[float]] = {name: [] for name in made}
    for r in range(rounds):
        for name, (env, vec) in made.items():
            rates[name].append((vector_rate if vec else single_rate)(env, robot_steps, r + 1))
        if progress:
            progress(f"round {r + 1}/{rounds} done")
    for env, _ in made.values():
        env.close()
    return rates


def solver_floor(scene: str = "paper", num_envs: int = 64, periods: int = 100) -> float:
    """Microseconds per robot-step of Chipmunk's solve alone (the substeps of one control
    period, nothing else) in a batch of ``num_envs``: what no Python batching can remove."""
    from diffdrive_env.sim import chipmunk

    env = gym.make_vec(
        "DiffDrive-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", scene=scene
    )
    env.reset(seed=0)
    world = env.unwrapped._world
    for _ in range(20):
        env.step(np.full((num_envs, 2), 0.5, np.float32))
    space, h, substeps = chipmunk.space_handle(world.space), world.h, world.substeps
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(periods * substeps):
            chipmunk.space_step(space, h)
        best = min(best, (time.perf_counter() - start) / periods / num_envs)
    env.close()
    return 1e6 * best


def rss_line() -> str:
    """This process's memory: resident now (Linux's /proc) and at its peak [MB], for the bench
    scripts' last line (a long run's RSS must stay flat)."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    peak_mb = (peak if sys.platform == "darwin" else peak * 1024) / 1e6  # bytes there, KiB here
    try:
        with open("/proc/self/statm") as f:
            now = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except OSError:
        return f"RSS peak {peak_mb:.1f} MB"
    # the kernel updates its high-water mark lazily: it can lag the current figure a little
    return f"RSS at the end {now:.1f} MB (peak {max(peak_mb, now):.1f} MB)"


def _median_ratio(a: list[float], b: list[float]) -> float:
    return statistics.median(x / y for x, y in zip(a, b))


def report(rates: dict[str, list[float]], floor_us: float | None = None) -> str:
    """The table: robot-steps/s, us per robot-step, ratios; and the wrapper's share."""
    single, cartpole = rates["DiffDrive-v0"], rates["CartPole-v1"]
    lines = [
        f"{'':38s} {'robot-steps/s':>13s} {'us/robot-step':>13s} {'x DiffDrive-v0':>14s} "
        f"{'x CartPole':>10s}"
    ]
    for name, values in rates.items():
        rate = statistics.median(values)
        lines.append(
            f"{name:38s} {rate:13.0f} {1e6 / rate:13.1f} {_median_ratio(values, single):14.2f} "
            f"{_median_ratio(values, cartpole):10.3f}"
        )
    lines.append("")
    for name in rates:
        if name.endswith(" + DeadReckoningVector"):
            bare = name.removesuffix(" + DeadReckoningVector")
            share = statistics.median(b / w - 1 for b, w in zip(rates[bare], rates[name]))
            lines.append(f"DeadReckoningVector on {bare}: {100 * share:+.1f} % of a batched step")
    if floor_us is not None:
        lines.append(
            f"Chipmunk's solve alone (x64, best of 5): {floor_us:.1f} us/robot-step, the floor "
            "of any batching in Python"
        )
    return "\n".join(lines)


def save_json(
    rates: dict[str, list[float]], path: str, floor_us: float | None, scene: str, note: str = ""
) -> None:
    """The run's numbers (robot-steps/s per round, the solver floor), to re-plot them later
    without benchmarking again (``load_json``)."""
    record = {"scene": scene, "rates": rates, "floor_us": floor_us, "note": note}
    Path(path).write_text(json.dumps(record, indent=2) + "\n")


def load_json(path: str) -> tuple[dict[str, list[float]], float | None, str]:
    """Rates, floor and scene saved by ``save_json``.

    Raises:
        ValueError: if the file is not such a record, naming what is missing or wrong.
    """
    try:
        record = json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not JSON: {e}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a text file (a JSON record of --json)") from None
    if not isinstance(record, dict) or not isinstance(record.get("rates"), dict):
        raise ValueError(f"{path} holds no 'rates' (saved by --json with --vector)")
    rates = record["rates"]
    needed = ["CartPole-v1", "DiffDrive-v0"]
    missing = [n for n in needed if n not in rates]
    if missing or not any(n.startswith("SyncVectorEnv") for n in rates):
        raise ValueError(f"{path}: 'rates' lacks {missing or ['SyncVectorEnv xN']}")
    for name, values in rates.items():
        if not (isinstance(values, list) and values and all(_positive(v) for v in values)):
            raise ValueError(f"{path}: rates[{name!r}] must be a list of positive numbers")
    native = [n for n in rates if n.startswith("native x")]
    sizes = [n[len("native x") :].removesuffix(" + DeadReckoningVector") for n in native]
    if not native or not all(size.isdigit() and int(size) > 0 for size in sizes):
        raise ValueError(
            f"{path}: 'rates' needs rows 'native xN' (N a number of robots) and their "
            f"'native xN + DeadReckoningVector', got {native}"
        )
    unpaired = sorted({f"native x{n}" for n in sizes} ^ {n for n in native if "+" not in n})
    unpaired += [
        f"native x{n} + DeadReckoningVector"
        for n in sizes
        if f"native x{n} + DeadReckoningVector" not in rates
    ]
    if unpaired:
        raise ValueError(f"{path}: 'rates' lacks {sorted(set(unpaired))}")
    floor = record.get("floor_us")
    if floor is not None and not _positive(floor):
        raise ValueError(f"{path}: floor_us must be a positive number or null, got {floor!r}")
    return rates, floor, str(record.get("scene", "paper"))


def _positive(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )


def plot(
    rates: dict[str, list[float]], path: str, floor_us: float | None = None, scene: str = "paper"
) -> Any:
    """us per robot-step against the number of robots, with the single env and CartPole; the
    legend sits below the axes, so it covers no line. Returns the (closed) Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullLocator

    sizes = sorted(int(n.split("x")[1]) for n in rates if n.startswith("native x") and "+" not in n)
    us = [1e6 / statistics.median(rates[f"native x{n}"]) for n in sizes]
    us_dr = [1e6 / statistics.median(rates[f"native x{n} + DeadReckoningVector"]) for n in sizes]
    fig, ax = plt.subplots(figsize=(7, 5.2), layout="constrained")
    ax.plot(sizes, us, "o-", label="native batched env (DiffDrive-v0 batched)")
    ax.plot(sizes, us_dr, "s--", label="native + DeadReckoningVector (paper method)")
    lines = [("DiffDrive-v0", ":", "red", "DiffDrive-v0 through gym.make")]
    lines.append(("CartPole-v1", ":", "black", "CartPole-v1"))
    sync = next(n for n in rates if n.startswith("SyncVectorEnv"))
    lines.append((sync, "--", "grey", f"Gymnasium {sync} of DiffDrive-v0"))
    for name, style, color, label in lines:
        ax.axhline(1e6 / statistics.median(rates[name]), ls=style, color=color, label=label)
    if floor_us is not None:
        ax.axhline(floor_us, ls="-.", color="green", label="Chipmunk's solve alone (x64)")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    lowest = min(line.get_ydata()[0] for line in ax.get_lines())
    ax.set_ylim(bottom=lowest / 1.5)  # room for a labelled tick below the lowest line
    # one plain label per measured size and per decade step: log axes label every minor tick
    ax.xaxis.set_major_locator(FixedLocator(sizes))
    ax.xaxis.set_major_formatter(lambda v, _: f"{v:g}")
    ax.xaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_locator(FixedLocator([1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000]))
    ax.yaxis.set_major_formatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("robots per batch (num_envs)")
    ax.set_ylabel("µs per robot-step, log scale (median of rounds)")
    ax.set_title(
        f"Cost per robot-step as the batch grows\n({scene} scene, default robot, one process, "
        "one core; lower is faster)",
        fontsize=10,
    )
    ax.grid(True, which="major", alpha=0.3)
    fig.legend(loc="outside lower center", ncol=2, fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig


if __name__ == "__main__":  # a library of env_bench's: say which command runs it
    raise SystemExit(
        "benchmarks.vector_bench is the library of the batched rows: run "
        "python -m benchmarks.env_bench --vector (--help lists its options)"
    )

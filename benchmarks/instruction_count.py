"""What a step costs in instructions, counted by valgrind's callgrind: a measure the machine's load
does not move, beside ``benchmarks.deduction_bench``'s timing::

    python -m benchmarks.instruction_count              # CartPole, DiffDrive-v0, DeadReckoning
    python -m benchmarks.instruction_count --breakdown  # also deduction_bench's partial wrappers

Each env runs in a child process under ``valgrind --tool=callgrind``, which counts only inside
``math.fsum(map(step, range(steps)))`` (``--collect-atstart=no --toggle-collect=math_fsum``):
imports, compiling and the warm-up stay outside. The toggle counts inside every call of the C
function it names, so it names one that nothing but the child calls (``sorted`` would not do:
imports call it, for more instructions than the steps on some machines), and the parent refuses
a count whose output records any other call of it. The child fixes ``PYTHONHASHSEED`` and freezes
the garbage collector's heap before the counted steps, so that what ran before them (a compile
or a cache load) does not change how often a collection walks it: counts of the same code move
by a few hundred instructions a step between runs (memory addresses differ at every start),
where timings on a shared machine move by several percent. Instructions are not time (a cache
miss costs more than an add), so compare them with the timed overheads, not instead of them.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

import gymnasium as gym
import numpy as np

from benchmarks.deduction_bench import BASIC, MAKERS
from diffdrive_env.cli_types import positive_int

WARM_UP = 300  # steps before the counted ones
_TOTAL = re.compile(r"I\s+refs:\s+([\d,]+)")
_TOGGLE = "math_fsum"  # the C function whose calls callgrind counts inside


def calls_of(function: str, callgrind_out: str) -> int:
    """How many calls of C function ``function`` a callgrind output file records."""
    names: dict[str, str] = {}  # callgrind's compressed names: "(id) name" once, then "(id)"
    callee, calls = None, 0
    with open(callgrind_out) as lines:
        for line in lines:
            if line.startswith(("fn=", "cfn=")):
                ident, _, name = line.rstrip("\n").partition("=")[2].partition(" ")
                names.setdefault(ident, name)
                if line.startswith("cfn="):
                    callee = names[ident]
            elif line.startswith("calls=") and callee == function:
                calls += int(line[len("calls=") :].split()[0])
    return calls


def run_steps(name: str, steps: int) -> None:
    """The child's work: ``steps`` steps of env ``name`` inside ``math.fsum`` (what callgrind
    counts), after a warm-up, on seeded random actions, resetting where an episode ends."""
    env = MAKERS[name]()
    rng = np.random.default_rng(0)
    if isinstance(env.action_space, gym.spaces.Discrete):
        actions = rng.integers(0, env.action_space.n, WARM_UP + steps)
    else:
        actions = rng.uniform(-1, 1, (WARM_UP + steps, *env.action_space.shape))
    env.reset(seed=0)
    for action in actions[:WARM_UP]:
        if any(env.step(action)[2:4]):
            env.reset()
    env.reset(seed=0)
    counted = actions[WARM_UP:]

    def step(k: int) -> float:
        if any(env.step(counted[k])[2:4]):
            env.reset()
        return 0.0

    gc.collect()
    gc.freeze()
    math.fsum(map(step, range(steps)))


def count(name: str, steps: int, valgrind: str) -> int:
    """Instructions of ``steps`` steps of env ``name``, counted in a child process."""
    command = [sys.executable, "-m", "benchmarks.instruction_count", "--child", name]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    # once without valgrind, as many steps: numba's cache filled on every path the steps take,
    # so that the counted child only loads it
    subprocess.run([*command, "--steps", str(steps)], check=True, env=env)
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [valgrind, "--tool=callgrind", "--collect-atstart=no",
             f"--toggle-collect={_TOGGLE}", f"--callgrind-out-file={tmp}/callgrind.out",
             *command, "--steps", str(steps)],
            env=env, capture_output=True, text=True,
        )  # fmt: skip
        found = _TOTAL.search(out.stderr)
        if out.returncode != 0 or found is None:
            raise RuntimeError(f"callgrind failed on {name} (exit {out.returncode}):\n{out.stderr}")
        toggles = calls_of(_TOGGLE, f"{tmp}/callgrind.out")
    if toggles == 0:
        raise RuntimeError(
            f"callgrind saw no call of {_TOGGLE} in the child of {name}: this Python's "
            "libpython has no symbol for it (a stripped build); run with one built with "
            "symbols, such as pyenv's or python.org's"
        )
    if toggles != 1:
        raise RuntimeError(
            f"{_TOGGLE} was called {toggles} times in the child of {name}, not once: something "
            "besides the counted steps calls it, so the count would include that too"
        )
    return int(found.group(1).replace(",", ""))


def report(per_step: dict[str, float], reference: str = "DiffDrive-v0") -> str:
    """Instructions per step, and each wrapper's own over ``reference``'s step."""
    lines = []
    for name, value in per_step.items():
        line = f"{name:32s} {value:10,.0f} instructions per step"
        if name not in ("CartPole-v1", reference):
            extra = value - per_step[reference]
            line += (
                f"   {extra:+8,.0f}  ({100 * extra / per_step[reference]:+.1f} % of {reference})"
            )
        lines.append(line)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.instruction_count",
        description=(
            "Instructions per step of DiffDrive-v0 with and without DeadReckoning (and "
            "CartPole-v1), counted by valgrind's callgrind in child processes."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--steps", type=positive_int, default=4000, help="counted steps per env")
    parser.add_argument(
        "--breakdown", action="store_true", help="also count wrappers that do only parts of the job"
    )
    parser.add_argument("--child", choices=list(MAKERS), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_steps(args.child, args.steps)
        return
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        parser.exit(2, "instruction_count needs valgrind (Debian: apt-get install valgrind)\n")
    names = list(MAKERS) if args.breakdown else list(BASIC)
    per_step = {}
    for name in names:
        per_step[name] = count(name, args.steps, valgrind) / args.steps
        print(f"counted {name}", file=sys.stderr, flush=True)
    print(f"{args.steps} steps per env, PYTHONHASHSEED=0, callgrind")
    print(report(per_step))


if __name__ == "__main__":
    main()

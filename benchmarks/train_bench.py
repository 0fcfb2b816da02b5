"""PPO's training throughput (timesteps/s of ``learn``) on the batched env and on SB3's own.

    python -m benchmarks.train_bench [--rounds 3] [--timesteps 8192]
    python -m benchmarks.train_bench --profile 64,1024,5,2 16,256,10,1 [--rounds 3]

Same hyperparameters for all (the shipped roaming policy's, ``PPOConfig``: a rollout of 2,048
transitions, minibatches of 1,024 for 5 epochs, a 64x64 MLP, 2 torch threads), the same 3:1
clutter:paper scene mix, in interleaved rounds on the same machine: SB3's ``DummyVecEnv`` and
``SubprocVecEnv`` of 4 single envs (the set-up ``diffdrive-train --vec-env dummy`` uses, 512
steps per env per rollout) and the native batched env through ``baselines.sb3_vec`` with 4, 16
and 64 robots (64: ``diffdrive-train``'s default). Needs the train extra.

``--profile N,BATCH,EPOCHS,THREADS ...`` instead times ``diffdrive-train``'s roam set-up (the
native batched env of N robots, a rollout of 2,048 transitions, minibatches of BATCH, EPOCHS
epochs, THREADS torch threads) in interleaved rounds and splits ``learn``'s time into the env's
steps, the rest of the rollout (the policy's forward pass, the rollout buffer, GAE) and PPO's
update, with the wall time and the process's CPU time (all its threads) of the whole call and the
load average, so that set-ups compare side by side under the same load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass, replace

from diffdrive_env.cli_types import positive_int


def _setups() -> dict[str, tuple[str, int]]:
    return {
        "DummyVecEnv x4": ("dummy", 4),
        "SubprocVecEnv x4": ("subproc", 4),
        "native x4": ("native", 4),
        "native x16": ("native", 16),
        "native x64": ("native", 64),
    }


def _make(kind: str, num_envs: int, seed: int):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from baselines import train

    cfg = replace(train.PPOConfig(), num_envs=num_envs, n_steps=2048 // num_envs)
    if kind == "subproc":
        scenes = [cfg.scenes[i % len(cfg.scenes)] for i in range(num_envs)]
        venv = SubprocVecEnv([train._env_factory(sc) for sc in scenes])
        venv.seed(seed)
    else:
        venv = train.training_envs(cfg, "roam", num_envs, kind, seed)
    return cfg, venv


def timesteps_per_second(kind: str, num_envs: int, timesteps: int, seed: int) -> float:
    """One ``learn`` of ``timesteps`` on a fresh model; timesteps/s of the whole call."""
    import torch

    from baselines import train

    cfg, venv = _make(kind, num_envs, seed)
    torch.set_num_threads(cfg.torch_threads)
    model = train.make_ppo(cfg, venv, seed)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    rate = model.num_timesteps / (time.perf_counter() - start)
    venv.close()
    return rate


@dataclass(frozen=True)
class Profile:
    """One timed ``learn``: seconds of wall time per part and the process's CPU seconds."""

    timesteps: int
    wall_s: float
    cpu_s: float
    env_s: float
    update_s: float

    @property
    def rollout_rest_s(self) -> float:
        """The rollout's time outside the env: the policy's forward pass, the buffer, GAE."""
        return self.wall_s - self.env_s - self.update_s


def profile_setup(text: str) -> tuple[int, int, int, int]:
    """An argparse type: ``N,BATCH,EPOCHS,THREADS`` (robots, minibatch, epochs, torch threads)."""
    from baselines.train import num_envs_argument

    try:
        n, batch, epochs, threads = (int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected four integers N,BATCH,EPOCHS,THREADS, e.g. 64,1024,5,2"
        ) from None
    num_envs_argument(str(n))  # the trainer's own check of N (a multiple of 4 dividing 2048)
    if batch < 2 or 2048 % batch or epochs < 1 or threads < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r}: BATCH must divide the rollout of 2048 (and be at least 2), EPOCHS and "
            "THREADS at least 1"
        )
    return n, batch, epochs, threads


def profile(setup: tuple[int, int, int, int], timesteps: int, seed: int) -> Profile:
    """Time one ``learn`` of ``timesteps`` of the roam set-up ``setup`` on a fresh model."""
    import torch

    from baselines import train

    n, batch, epochs, threads = setup
    torch.set_num_threads(threads)
    cfg = replace(
        train.PPOConfig(), num_envs=n, n_steps=2048 // n, batch_size=batch, n_epochs=epochs
    )
    venv = train.training_envs(cfg, "roam", n, "native", seed)
    model = train.make_ppo(cfg, venv, seed)
    spent = {"env": 0.0, "update": 0.0}

    def timed(name, call):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - start

        return wrapper

    model.env.step_wait = timed("env", model.env.step_wait)  # VecMonitor's: adapter + monitor
    model.env.step_async = timed("env", model.env.step_async)
    model.train = timed("update", model.train)
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=timesteps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    venv.close()
    torch.set_num_threads(1)
    return Profile(model.num_timesteps, wall, cpu, spent["env"], spent["update"])


def _profile_main(setups: list[tuple[int, int, int, int]], rounds: int, timesteps: int) -> None:
    runs: dict[tuple[int, int, int, int], list[Profile]] = {s: [] for s in setups}
    loads = [os.getloadavg()[0]]
    for r in range(rounds):
        for setup in setups:
            runs[setup].append(profile(setup, timesteps, seed=r))
        loads.append(os.getloadavg()[0])
        print(f"round {r + 1}/{rounds} done", flush=True)
    print(
        f"PPO learn on the native batched env (roam), {timesteps} timesteps per round, medians "
        f"of {rounds} rounds; 1-minute load average {min(loads):.2f} to {max(loads):.2f} on "
        f"{os.cpu_count()} cores"
    )
    print(
        f"{'N,batch,epochs,threads':24s} {'steps/s wall':>12s} {'steps/s CPU':>12s} "
        f"{'env %':>6s} {'rollout rest %':>14s} {'update %':>8s}"
    )
    for (n, batch, epochs, threads), profiles in runs.items():
        columns = [
            (12, 0, [p.timesteps / p.wall_s for p in profiles]),
            (12, 0, [p.timesteps / p.cpu_s for p in profiles]),
            (6, 1, [100 * p.env_s / p.wall_s for p in profiles]),
            (14, 1, [100 * p.rollout_rest_s / p.wall_s for p in profiles]),
            (8, 1, [100 * p.update_s / p.wall_s for p in profiles]),
        ]
        cells = " ".join(f"{statistics.median(v):{w}.{d}f}" for w, d, v in columns)
        print(f"{f'{n},{batch},{epochs},{threads}':24s} {cells}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.train_bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--rounds", type=positive_int, default=3, help="interleaved rounds (3)")
    parser.add_argument(
        "--timesteps", type=positive_int, default=8192, help="timesteps per learn (8192)"
    )
    parser.add_argument(
        "--profile",
        nargs="+",
        type=profile_setup,
        metavar="N,BATCH,EPOCHS,THREADS",
        help="time these roam set-ups of diffdrive-train instead, split into env, rest of the "
        "rollout and update (e.g. 64,1024,5,2, the default set-up)",
    )
    args = parser.parse_args(argv)
    if args.profile:
        return _profile_main(args.profile, args.rounds, args.timesteps)
    rates: dict[str, list[float]] = {name: [] for name in _setups()}
    for r in range(args.rounds):
        for name, (kind, n) in _setups().items():
            rates[name].append(timesteps_per_second(kind, n, args.timesteps, seed=r))
        print(f"round {r + 1}/{args.rounds} done", flush=True)
    base = rates["DummyVecEnv x4"]
    print(f"PPO learn, {args.timesteps} timesteps per round, medians of {args.rounds} rounds")
    for name, values in rates.items():
        ratio = statistics.median(v / b for v, b in zip(values, base))
        print(f"{name:18s} {statistics.median(values):8.0f} timesteps/s   x{ratio:.2f} DummyVecEnv")


if __name__ == "__main__":
    main()

"""Sweep seeds and hyperparameters of the RLlib PPO trainer over a Ray cluster with Ray Tune.

    python -m baselines.sweep --seeds 0 1 2 --lr 3e-4 1e-4 --timesteps 200000 --out runs/sweep
    python -m baselines.sweep --address auto --env-runners 2 ...   (join a running cluster)

One Tune trial per combination (the grid of --seeds x --lr x --ent-coef), each an RLlib PPO
algorithm with its own env runners, scheduled by Tune wherever the cluster has the CPUs (1 for
the trial's learner + 1 per env runner). Every trial is checkpointed at its end and its final
deterministic actor exported to the numpy format. Written into OUT:

  <trial>/policy.npz, policy.json   the trial's numpy policy and record (parameters, episode
                                    return mean of every iteration, final return)
  sweep.json                        every trial, best first by its last episode return mean
  tune/                             Tune's experiment folder (results, RLlib checkpoints)

The sweep drives RLlib rather than the SB3 trainer: an RLlib algorithm is a Tune Trainable,
so each trial's env runners are Ray actors spread over the cluster like a single training run,
and Tune ships with the rllib extra. On a cluster of several nodes OUT must be on storage that
every node sees (Tune writes the checkpoints there).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines import rllib_train
from baselines.train_common import POLICY, RECORD, TRAIN_SEED_STRIDE, training_seed
from diffdrive_env.cli_types import non_negative_int, positive_int

PROG = "python -m baselines.sweep"


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    from baselines.train import MAX_SEED, HelpFormatter, seed_argument

    cfg = rllib_train.RLlibConfig()
    parser = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument(
        "--seeds", type=seed_argument, nargs="+", default=[0, 1], help=f"seeds, 0 to {MAX_SEED}"
    )
    parser.add_argument(
        "--lr", type=float, nargs="+", default=[cfg.learning_rate], help="learning rates"
    )
    parser.add_argument(
        "--ent-coef", type=float, nargs="+", default=[cfg.ent_coef], help="entropy coefficients"
    )
    parser.add_argument(
        "--timesteps",
        type=positive_int,
        default=100_000,
        help="environment steps per trial, rounded up to whole train batches",
    )
    parser.add_argument(
        "--env-runners",
        type=non_negative_int,
        default=1,
        help="env runners per trial (0: the trial samples itself)",
    )
    parser.add_argument(
        "--envs-per-runner",
        type=positive_int,
        default=cfg.envs_per_runner,
        help="environments each env runner steps as one vector env",
    )
    parser.add_argument(
        "--train-batch",
        type=positive_int,
        default=cfg.train_batch,
        help="transitions per PPO update, over a trial's env runners",
    )
    parser.add_argument(
        "--minibatch", type=positive_int, default=cfg.minibatch, help="SGD minibatch"
    )
    parser.add_argument(
        "--epochs", type=positive_int, default=cfg.epochs, help="SGD passes per batch"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"), help="output folder")
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join (default: RAY_ADDRESS if set, else a local cluster)",
    )
    parser.add_argument(
        "--num-cpus",
        type=positive_int,
        default=2,
        help="CPUs of the local cluster (without --address)",
    )
    return parser


def main(argv: list[str] | None = None, prog: str = PROG) -> list[dict]:
    """Run the sweep; returns the trials' summaries, best first."""
    args = build_parser(prog).parse_args(argv)
    missing = rllib_train.missing_dependencies()
    if missing:
        print(f"{prog}: {missing}", file=sys.stderr)
        raise SystemExit(2)
    cfg = rllib_train.RLlibConfig(
        env_runners=args.env_runners,
        envs_per_runner=args.envs_per_runner,
        train_batch=args.train_batch,
        minibatch=min(args.minibatch, args.train_batch),
        epochs=args.epochs,
    )
    steps = cfg.iterations(args.timesteps) * cfg.train_batch
    out = args.out.resolve()
    grid = list(itertools.product(args.seeds, args.lr, args.ent_coef))
    results, wall = _run_tuner(cfg, args, steps, out)
    errors = [r.error for r in results if r.error is not None]
    if errors:
        raise SystemExit(f"{len(errors)} of {len(grid)} trials failed; first: {errors[0]}")
    trials = [_export_trial(result, out) for result in results]
    trials.sort(
        key=lambda t: (
            -np.inf if t["final_episode_return_mean"] is None else -t["final_episode_return_mean"]
        )
    )
    record = {
        "command": " ".join([prog, *(argv if argv is not None else sys.argv[1:])]),
        "wall_time_s": round(wall, 1),
        "timesteps_per_trial": steps,
        "config": rllib_train.asdict(cfg),
        "trials": trials,
    }
    (out / "sweep.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"{len(trials)} trials of {steps:,} steps in {wall:.0f} s, best first:")
    for t in trials:
        ret = t["final_episode_return_mean"]
        print(f"  {t['trial']}: episode return mean {'-' if ret is None else f'{ret:.1f}'}")
    print(f"wrote {out}/sweep.json and a numpy policy per trial ({out}/<trial>/{POLICY})")
    return trials


def _run_tuner(cfg: Any, args: argparse.Namespace, steps: int, out: Path) -> tuple[Any, float]:
    """Run the grid with Ray Tune on the cluster (a local one started and stopped here without
    --address): Tune's results and the wall time."""
    import ray
    from ray import tune
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

    # A trial needs 1 CPU for its learner plus one per env runner: the cluster must hold one.
    opened = rllib_train.start_ray(args.address, args.num_cpus, needed=cfg.env_runners + 1)
    out.mkdir(parents=True, exist_ok=True)
    try:
        config = rllib_train.train_config(cfg, seed=0).training(
            lr=tune.grid_search(sorted(set(args.lr))),
            entropy_coeff=tune.grid_search(sorted(set(args.ent_coef))),
        )
        # Tune varies the seed RLlib sees; seeds start at 1000 x seed as in a single run.
        config = config.debugging(
            seed=tune.grid_search([training_seed(s) for s in sorted(set(args.seeds))])
        )
        start = time.perf_counter()
        tuner = tune.Tuner(
            "PPO",
            param_space=config,
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(out),
                stop={f"{ENV_RUNNER_RESULTS}/{NUM_ENV_STEPS_SAMPLED_LIFETIME}": steps},
                checkpoint_config=tune.CheckpointConfig(checkpoint_at_end=True),
                verbose=1,
            ),
        )
        results = tuner.fit()
        return results, time.perf_counter() - start
    finally:
        if opened:
            ray.shutdown()


def _export_trial(result: Any, out: Path) -> dict[str, Any]:
    """Export one trial's policy from its checkpoint to OUT/<trial>/policy.npz, write its
    record beside it, and return its summary."""
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE
    from ray.rllib.core.rl_module.rl_module import RLModule
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
    )

    params = result.config
    seed = int(params["seed"]) // TRAIN_SEED_STRIDE
    name = f"seed{seed}_lr{params['lr']:g}_ent{params['entropy_coeff']:g}"
    history = result.metrics_dataframe
    column = f"{ENV_RUNNER_RESULTS}/{EPISODE_RETURN_MEAN}"
    # The column is missing while no episode of the trial has ended (a short trial).
    values = history[column] if column in history else [np.nan] * len(history)
    returns = [None if not np.isfinite(v) else round(float(v), 3) for v in values]
    # Export from the checkpoint's RLModule alone: no env runners are started for it.
    module_path = (
        Path(result.checkpoint.path)
        / COMPONENT_LEARNER_GROUP
        / COMPONENT_LEARNER
        / COMPONENT_RL_MODULE
        / rllib_train.MODULE_ID
    )
    module = RLModule.from_checkpoint(module_path)
    folder = out / name
    folder.mkdir(exist_ok=True)
    rllib_train.export_module(module, module.action_space, folder / POLICY)
    summary = {
        "trial": name,
        "seed": seed,
        "lr": params["lr"],
        "ent_coef": params["entropy_coeff"],
        "timesteps": int(result.metrics[ENV_RUNNER_RESULTS][NUM_ENV_STEPS_SAMPLED_LIFETIME]),
        "final_episode_return_mean": next((r for r in reversed(returns) if r is not None), None),
        "episode_return_mean": returns,
        "checkpoint": str(result.checkpoint.path),
        "policy": str(folder / POLICY),
    }
    (folder / RECORD).write_text(json.dumps({"backend": "rllib", **summary}, indent=2) + "\n")
    return summary


if __name__ == "__main__":
    main()

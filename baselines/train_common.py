"""What both trainers share (baselines.train for stable-baselines3, baselines.rllib_train for
RLlib): the tasks and the files a run writes, every seed a training run draws, the random start
poses of the paper room, and the finish of a run (the final scores of the exported policy, the
record, the printed summary and --ship). A module of its own so that neither trainer imports
the other's internals (no import circle); baselines.train re-exports these names."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.benchmark.splits import EVAL_SEED_BASE
from diffdrive_env.sim.scenes import free_space_grid, random_start_clearance

__all__ = [
    "EVAL_SEED_BASE",
    "FINAL_SCORE_SEEDS",
    "MAX_SEED",
    "NAV_PRESETS",
    "POLICY",
    "RECORD",
    "SHIPPED",
    "TASKS",
    "TRAIN_SEED_STRIDE",
    "RandomStartPose",
    "check_training_seeds",
    "final_scores",
    "finish_run",
    "nav_scores",
    "scores_line",
    "training_seed",
]

POLICY, RECORD = "policy.npz", "policy.json"
# The two tasks: roaming DiffDrive-v0 and DiffDriveNav-v0's goals; each ships its own policy.
TASKS = {
    "roam": {
        "env_id": "DiffDrive-v0",
        "policy": "ppo_diffdrive.npz",
        "record": "ppo_diffdrive.json",
    },
    "nav": {"env_id": "DiffDriveNav-v0", "policy": "ppo_nav.npz", "record": "ppo_nav.json"},
}
SHIPPED = {POLICY: TASKS["roam"]["policy"], RECORD: TASKS["roam"]["record"]}
# Navigation trains on default and realistic robots alike, one preset per training env.
NAV_PRESETS = ("default", "realistic", "default", "realistic")


# Every seed a training run draws is training_seed(SEED, offset) = TRAIN_SEED_STRIDE x SEED +
# offset, below EVAL_SEED_BASE, where the benchmark's evaluation seeds start (the benchmark's
# constant, imported: one home); check_training_seeds refuses a run whose seeds would reach it.
# Offsets: training env i is i (RLlib: w x n + i for env i of runner w), SB3's evaluation env i
# 500 + i, the navigation warm start's env i 700 + i.
TRAIN_SEED_STRIDE = 1000
MAX_SEED = 9_999
EVAL_OFFSET = 500  # the periodic evaluation's episodes (model selection), one seed each
WARM_START_OFFSET = 700  # the navigation warm start's behaviour cloning, one env per scene
WARM_START_DAGGER_ROUNDS = 4  # baselines.train.warm_start's refits on the clone's own states
# The navigation warm start's envs (baselines.train.warm_start): both scenes on both robot types,
# one env each, seeded WARM_START_OFFSET + i.
WARM_START_ENVS = tuple(
    (scene, preset) for preset in ("default", "realistic") for scene in ("clutter", "paper")
)
# the warm start's env seeds: one per env for the first fit and for each DAgger round
WARM_START_SEEDS = len(WARM_START_ENVS) * (1 + WARM_START_DAGGER_ROUNDS)
assert TRAIN_SEED_STRIDE * (MAX_SEED + 1) <= EVAL_SEED_BASE
# The final scores of a run: the same 5 seeds for every run, above every training seed and
# apart from the benchmark's public dev seeds (EVAL_SEED_BASE + k for a few hundred k).
FINAL_SCORE_SEEDS = range(2 * EVAL_SEED_BASE, 2 * EVAL_SEED_BASE + 5)
FINAL_SCORE_STEPS = 1000  # control periods of a roam final-score episode


def training_seed(seed: int, offset: int = 0) -> int:
    """The seed of a training run's ``offset``-th draw for ``--seed seed``."""
    return TRAIN_SEED_STRIDE * seed + offset


def check_training_seeds(seed: int, envs: int, what: str) -> None:
    """``ValueError`` unless every seed of a run with ``envs`` training envs (offsets 0 to
    envs - 1, at most EVAL_OFFSET of them, beside the fixed offsets above) is below
    EVAL_SEED_BASE; ``what`` names the options that set ``envs`` in the message."""
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed must be in [0, {MAX_SEED}], got {seed}")
    if envs > EVAL_OFFSET:
        raise ValueError(
            f"{what} ({envs} training envs): at most {EVAL_OFFSET} training envs, so that their "
            f"seeds ({TRAIN_SEED_STRIDE} x seed + i) stay apart from the run's evaluation and "
            "warm-start seeds and from the next --seed's"
        )
    highest = training_seed(seed, max(envs - 1, WARM_START_OFFSET + WARM_START_SEEDS - 1))
    if highest >= EVAL_SEED_BASE:
        raise ValueError(
            f"{what} ({envs} training envs) with --seed {seed}: the envs' seeds would reach "
            f"{EVAL_SEED_BASE:,}, where the benchmark's evaluation seeds start; use fewer envs "
            "or a smaller --seed"
        )


class RandomStartPose(gym.Wrapper):
    """Training only: start each episode at a random free pose of the scene (from the seed)."""

    def __init__(self, env: gym.Env, clearance: float | None = None):
        super().__init__(env)
        env.reset(seed=0)
        if clearance is None:  # 0.4 m, more for a robot larger than the catalogue's
            clearance = random_start_clearance(env.unwrapped.config.robot.bounding_radius)
        centres, free = free_space_grid(env.unwrapped.scene.obstacles, clearance)
        self._cells = centres[free]
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        x, y = self._cells[self._rng.integers(len(self._cells))]
        start = [float(x), float(y), float(self._rng.uniform(-np.pi, np.pi))]
        return self.env.reset(seed=seed, options={**(options or {}), "start_pose": start})


def nav_scores(actor, seeds, traction_model: str = "split") -> dict[str, dict[str, float]]:
    """Goals hit per episode (mean over seeds) of the exported navigation policy, on the
    physics of ``traction_model``."""
    scores = {}
    for preset in ("default", "realistic"):
        for scene in ("paper", "clutter"):
            env = gym.make(
                "DiffDriveNav-v0", scene=scene, preset=preset, traction_model=traction_model
            )
            hits = []
            for seed in seeds:
                obs, _ = env.reset(seed=seed)
                done = False
                while not done:
                    action, _ = actor.predict(obs, deterministic=True)
                    obs, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                hits.append(info["goals_hit"])
            scores[f"{scene}/{preset}"] = {"goals_hit_mean": float(np.mean(hits))}
    return scores


def scores_line(scene: str, scores: dict[str, dict[str, float]]) -> str:
    """One line of median benchmark scores of ``scene`` (those of the four keys present)."""
    parts = [f"{scene}:"]
    for key, label, fmt in (
        ("return", "return", "{:.1f}"),
        ("distance_m", "distance", "{:.1f} m"),
        ("collisions_per_100m", "collisions/100 m", "{:.1f}"),
        ("final_drift_pct", "final drift", "{:.2f} %"),
    ):
        if key in scores:
            parts.append(f"{label} {fmt.format(scores[key]['median'])},")
    return " ".join(parts).rstrip(",")


def final_scores(actor, task: str, traction_model: str = "split") -> dict[str, dict[str, Any]]:
    """The final scores of an exported policy, on FINAL_SCORE_SEEDS (never a training seed):
    goals hit per episode for ``nav``, the benchmark's median metrics of ``FINAL_SCORE_STEPS``
    control periods in each scene for ``roam``; on the physics of ``traction_model``."""
    if task == "nav":
        return nav_scores(actor, seeds=FINAL_SCORE_SEEDS, traction_model=traction_model)
    from baselines.benchmark import evaluate_controller

    return {
        scene: evaluate_controller(
            actor,
            scene=scene,
            seeds=FINAL_SCORE_SEEDS,
            steps=FINAL_SCORE_STEPS,
            name="ppo",
            traction_model=traction_model,
        )
        for scene in ("paper", "clutter")
    }


def _print_scores(task: str, scores: dict[str, dict[str, Any]]) -> None:
    episodes = len(FINAL_SCORE_SEEDS)
    if task == "nav":
        print(f"goals hit per episode by the exported policy ({episodes} episodes each):")
        for name, summary in scores.items():
            print(f"  {name}: {summary['goals_hit_mean']:.1f} of 5")
    else:
        print(
            "benchmark metrics of the exported policy (medians of "
            f"{episodes} seeds x {FINAL_SCORE_STEPS} periods):"
        )
        for scene, summary in scores.items():
            print(f"  {scores_line(scene, summary)}")


def finish_run(
    args: Any,
    argv: list[str] | None,
    prog: str,
    actor: Any,
    record: dict[str, Any],
    headline: str,
    files: list[str],
) -> dict[str, Any]:
    """The end of every training run, for both trainers: score the exported ``actor`` (already
    saved as OUT/policy.npz) on FINAL_SCORE_SEEDS, write OUT/policy.json (the command, then
    ``record`` with the final scores before its versions), print ``headline``, the scores and
    ``files`` (lines naming what the run wrote), copy the policy over the shipped one with
    --ship, and print the command that ranks it. Returns the record."""
    scores = final_scores(actor, args.task, args.traction_model)
    versions = record.pop("versions", None)
    full = {
        "command": " ".join([prog, *(argv if argv is not None else sys.argv[1:])]),
        **record,
        "final_scores": scores,
        "versions": versions,
    }
    (args.out / RECORD).write_text(json.dumps(full, indent=2) + "\n")
    print(headline)
    _print_scores(args.task, scores)
    for line in files:
        print(line)
    task = TASKS[args.task]
    if args.ship:
        models = Path(__file__).parent / "models"
        for name, target in ((POLICY, task["policy"]), (RECORD, task["record"])):
            shutil.copy(args.out / name, models / target)
        print(f"shipped: {models / task['policy']} and {models / task['record']} replaced")
    spec = f"baselines.ppo:NumpyPolicy.load(path={(args.out.as_posix() + '/' + POLICY)!r})"
    # --track: a policy trained for one task has that task's observation (roam and nav differ)
    print(f'benchmark it: diffdrive-bench --track {args.task} --controller "{spec}"')
    return full

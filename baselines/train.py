"""``diffdrive-train``: train the PPO baseline with stable-baselines3 and export it for numpy.

    diffdrive-train --timesteps 1000000 --seed 0 --out runs/ppo

writes checkpoints and evaluations under ``--out``, the SB3 models (``final_model.zip`` and
``best_model.zip``, the best periodic evaluation), the numpy actor of the best model
(``ppo_diffdrive.npz``) and a record (``ppo_diffdrive.json``: command, timesteps, seed,
wall time, final scores). ``--ship`` copies the actor and its record into baselines/models.
Needs the ``train`` extra (``pip install -e ".[train]"``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.sim.scenes import free_space_grid


@dataclass(frozen=True)
class PPOConfig:
    """Every hyperparameter of the shipped policy, in one place (SB3 PPO names)."""

    # One scene per training env: random clutter layouts, and the paper room from random start
    # poses (the benchmark's paper episodes start from the room's fixed start instead).
    scenes: tuple[str, ...] = ("clutter", "clutter", "clutter", "paper")
    n_steps: int = 512  # per env and rollout: 2048 transitions per update
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    eval_freq: int = 50_000  # transitions between evaluations
    eval_episodes: int = 10
    checkpoint_freq: int = 100_000


class RandomStartPose(gym.Wrapper):
    """Training only: start each episode at a random free pose of the scene (from the seed)."""

    def __init__(self, env: gym.Env, clearance: float = 0.4):
        super().__init__(env)
        env.reset(seed=0)
        centres, free = free_space_grid(env.unwrapped.scene.obstacles, clearance)
        self._cells = centres[free]
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        x, y = self._cells[self._rng.integers(len(self._cells))]
        start = [float(x), float(y), float(self._rng.uniform(-np.pi, np.pi))]
        return self.env.reset(seed=seed, options={**(options or {}), "start_pose": start})


def _env_factory(scene: str):
    from stable_baselines3.common.monitor import Monitor

    def make() -> gym.Env:
        env = gym.make("DiffDrive-v0", scene=scene)
        return Monitor(RandomStartPose(env) if scene == "paper" else env)

    return make


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--timesteps", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--ship", action="store_true", help="copy the result to baselines/models")
    args = parser.parse_args(argv)
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as e:
        sys.exit(f"diffdrive-train needs the train extra: pip install -e '.[train]' ({e})")

    from baselines.benchmark import evaluate_controller
    from baselines.ppo import export_actor

    cfg = PPOConfig()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    venv = DummyVecEnv([_env_factory(scene) for scene in cfg.scenes])
    venv.seed(args.seed)
    eval_env = DummyVecEnv([_env_factory(scene) for scene in ("clutter", "paper")])
    eval_env.seed(args.seed + 10_000)
    n_envs = len(cfg.scenes)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        policy_kwargs={"net_arch": list(cfg.net_arch)},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    callbacks = [
        EvalCallback(
            eval_env,
            n_eval_episodes=cfg.eval_episodes,
            eval_freq=max(cfg.eval_freq // n_envs, 1),
            log_path=str(args.out / "eval"),
            best_model_save_path=str(args.out),
            deterministic=True,
            verbose=1,
        ),
        CheckpointCallback(
            save_freq=max(cfg.checkpoint_freq // n_envs, 1),
            save_path=str(args.out / "checkpoints"),
            name_prefix="ppo",
        ),
    ]
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callbacks, progress_bar=True)
    wall = time.perf_counter() - start
    model.save(args.out / "final_model.zip")
    # Ship the best evaluated policy (PPO's return is not monotonic in training time).
    best = args.out / "best_model.zip"
    if best.exists():
        model = PPO.load(best, device="cpu")
    actor = export_actor(model, args.out / "ppo_diffdrive.npz")

    scores = {
        scene: evaluate_controller(actor, scene=scene, seeds=range(5), steps=1000, name="ppo")
        for scene in ("paper", "clutter")
    }
    record = {
        "command": "diffdrive-train " + " ".join(argv if argv is not None else sys.argv[1:]),
        "timesteps": args.timesteps,
        "seed": args.seed,
        "wall_time_s": round(wall, 1),
        "config": asdict(cfg),
        "final_scores": scores,
        "versions": {
            "stable_baselines3": __import__("stable_baselines3").__version__,
            "torch": torch.__version__,
        },
    }
    (args.out / "ppo_diffdrive.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record["final_scores"], indent=2))
    if args.ship:
        models = Path(__file__).parent / "models"
        for name in ("ppo_diffdrive.npz", "ppo_diffdrive.json"):
            shutil.copy(args.out / name, models / name)
        print(f"shipped to {models}")


if __name__ == "__main__":
    main()

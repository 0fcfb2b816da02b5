"""Train the PPO baseline and export it for numpy: stable-baselines3 in this process
(--backend sb3, the default) or RLlib on a Ray cluster (--backend rllib, baselines/rllib_train.py).

    diffdrive-train --timesteps 1000000 --seed 0 --out runs/ppo
    diffdrive-train --task nav --timesteps 1600000 --seed 0 --out runs/ppo-nav
    diffdrive-train --backend rllib --env-runners 2 --timesteps 200000 --out runs/rllib

Every env of a run uses the env's default physics, the split traction model; the shipped
policies were trained on the pivot model of protocols v0-v2, and the first two commands with
--traction-model pivot (the nav one with --seed 2) export them byte for byte.

(also python -m baselines.train). With sb3, both tasks train on the batched env in one process
(baselines.sb3_vec; --vec-env dummy for SB3's DummyVecEnv of single envs): roaming on 64 robots,
navigation on 32 of DiffDriveNav-v0, half default and half realistic ones in every scene, from a
behaviour-cloned GoToGoal (see baselines.train.nav_config for its RL stage's settings).
Training runs in whole rollouts (roam: 2,048 steps, nav: 16,384; rollout / N per
environment), so the step count is rounded up to whole rollouts. The policy is evaluated
before training, periodically and once more at the end, on the same episodes every time
(roam: 10 episodes, clutter and paper scenes, every 100,000 steps; nav: 40, both scenes on
default and realistic robots, every 50,000; all at once on the batched env,
baselines.train_eval); the best evaluated model is exported (roam: by mean return; nav: by
goals hit per episode, ties by return). Written into OUT:

  policy.npz         the numpy actor of the best evaluated model (baselines.ppo.NumpyPolicy)
  policy.json        its record: command, steps, seed, wall time, configuration, which model
                     was exported, every evaluation, and final scores of the exported policy
                     (on seeds no training run draws)
  best_model.zip     that model for stable-baselines3; final_model.zip the last one
  eval/evaluations.npz every evaluation's returns and lengths (nav: and goals hit) per episode
  checkpoints/       a checkpoint every 100,000 steps (nav: and ppo_0_steps.zip, the
                     behaviour-cloned policy the RL stage starts from)

--ship also copies policy.npz and policy.json over the shipped policy of the task
(baselines/models/ppo_diffdrive.npz and .json for roam, ppo_nav.npz and .json for nav).
--backend sb3 needs the train extra: pip install -e ".[train]"; --backend rllib the rllib extra
in a venv of its own (its options are in their own group below; it writes policy.npz,
policy.json and an RLlib checkpoint/).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines import rllib_train
from baselines.train_common import (  # noqa: F401  (re-exported: train's public names)
    EVAL_OFFSET,
    EVAL_SEED_BASE,
    FINAL_SCORE_SEEDS,
    MAX_SEED,
    NAV_PRESETS,
    POLICY,
    RECORD,
    SHIPPED,
    TASKS,
    TRAIN_SEED_STRIDE,
    WARM_START_DAGGER_ROUNDS,
    WARM_START_ENVS,
    WARM_START_OFFSET,
    RandomStartPose,
    check_training_seeds,
    finish_run,
    nav_scores,
    scores_line,
    training_seed,
)
from baselines.train_eval import MAX_EVAL_EPISODES
from deduction.checks import real_number
from diffdrive_env.cli_types import create_folder, output_folder, positive_int
from diffdrive_env.config import TRACTION_MODELS, check_traction_model

INSTALL = 'pip install -e ".[train]"'


SELECT_BY = ("return", "goals")


@dataclass(frozen=True)
class PPOConfig:
    """Every hyperparameter of the shipped policy, in one place (SB3 PPO names)."""

    # One scene per training env: random clutter layouts, and the paper room from random start
    # poses (the benchmark's paper episodes start from the room's fixed start instead).
    scenes: tuple[str, ...] = ("clutter", "clutter", "clutter", "paper")
    num_envs: int = 64
    n_steps: int = 32  # per env and rollout: 2048 transitions per update
    # 2048 / 1024 x 5 = 10 minibatch updates per rollout (version 0.3 made 80: batch 256 x 10
    # epochs): a quarter of PPO's update time, and roam scored as well (docs/guides/train-ppo.md)
    batch_size: int = 1024
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    # SB3's early stop of an update's epochs once the approximate KL to the rollout's policy
    # exceeds 1.5 x target_kl (None: every epoch runs)
    target_kl: float | None = None
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    eval_freq: int = 100_000  # transitions between evaluations (and one before and at the end)
    eval_episodes: int = 10  # spread evenly over the evaluation envs (scenes x eval_presets)
    eval_presets: tuple[str, ...] = ("default",)
    # The exported model is the evaluated one with the highest mean return ("return") or the
    # most goals hit per episode ("goals", navigation; ties go to the higher return).
    select_by: str = "return"
    checkpoint_freq: int = 100_000
    # Training-side only (the env's reward and observation are untouched): scale the reward the
    # critic learns by a running estimate of the return's spread (SB3's VecNormalize, reward only,
    # so the exported actor reads the raw observation), and train the critic alone for the first
    # rollouts, so that the actor's first updates use advantages of a fitted value function.
    normalize_reward: bool = False
    critic_warmup_rollouts: int = 0
    # Training-side reward options of the training envs (the env's keywords, as (name, value)
    # pairs); the periodic evaluation and the benchmark keep the env's own reward.
    training_reward: tuple[tuple[str, Any], ...] = ()
    # torch's intra-op threads for the policy's passes and PPO's update: the two cores the
    # project's figures are measured on (2 threads: about 30 % more steps/s of learn than 1,
    # train_bench --profile 64,512,10,1 64,512,10,2)
    torch_threads: int = 2
    # The physics of every env the run makes (SimConfig.traction_model): training, evaluation,
    # the warm start's demonstrations and the final scores; "pivot" is the model the shipped
    # policies were trained on (protocols v0-v2).
    traction_model: str = "split"

    def __post_init__(self) -> None:
        check_traction_model(self.traction_model)
        if not self.eval_presets or not set(self.eval_presets) <= {"default", "realistic"}:
            raise ValueError(
                f"eval_presets must be a non-empty tuple of 'default' and 'realistic', got "
                f"{self.eval_presets!r}"
            )
        if isinstance(self.eval_episodes, bool) or not isinstance(self.eval_episodes, int):
            raise ValueError(f"eval_episodes must be a whole number, got {self.eval_episodes!r}")
        if not 1 <= self.eval_episodes <= MAX_EVAL_EPISODES:
            raise ValueError(
                f"eval_episodes must be in [1, {MAX_EVAL_EPISODES}] (one seed each, between "
                f"the run's training and warm-start seeds), got {self.eval_episodes}"
            )
        if self.select_by not in SELECT_BY:
            raise ValueError(
                f"select_by must be one of {', '.join(SELECT_BY)}, got {self.select_by!r}"
            )
        if not isinstance(self.normalize_reward, bool):
            raise ValueError(
                f"normalize_reward must be True or False, got {self.normalize_reward!r}"
            )
        if self.target_kl is not None:
            kl = real_number(self.target_kl, "target_kl")  # the project's one numeric check
            if kl <= 0:
                raise ValueError(f"target_kl must be None or a number > 0, got {kl!r}")
            object.__setattr__(self, "target_kl", kl)
        threads = self.torch_threads
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"torch_threads must be a whole number >= 1, got {threads!r}")
        warmup = self.critic_warmup_rollouts
        if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
            raise ValueError(
                f"critic_warmup_rollouts must be a whole number >= 0 (rollouts during which "
                f"only the critic learns), got {warmup!r}"
            )

    @property
    def rollout(self) -> int:
        """Transitions per rollout: PPO trains in whole rollouts of this many steps."""
        return self.n_steps * self.num_envs

    def planned_timesteps(self, requested: int) -> int:
        """The steps that will run for ``requested``: rounded up to whole rollouts."""
        return math.ceil(requested / self.rollout) * self.rollout


def _env_factory(
    scene: str, env_id: str = "DiffDrive-v0", preset: str = "default", **env_kwargs: Any
):
    from stable_baselines3.common.monitor import Monitor

    def make() -> gym.Env:
        env = gym.make(env_id, scene=scene, preset=preset, **env_kwargs)
        env = RandomStartPose(env) if scene == "paper" else env
        return Monitor(env)

    return make


WARM_START_STEPS = 60_000  # [-] GoToGoal transitions cloned before PPO starts (nav only)
WARM_START_NOISE = 0.2  # [-] sd of the noise on GoToGoal's commands while it drives
WARM_START_EPOCHS = 30
# DAgger rounds after the first fit (WARM_START_DAGGER_ROUNDS, in train_common): the clone
# drives, with less noise (its own errors do the exploring), and GoToGoal labels. In a first
# measurement (three rounds; 20 episodes per robot type on seeds 20,000,000 on) the clone hit
# 3.85 / 2.40 goals per episode (default / realistic) alone and 4.55 / 2.80 after the rounds,
# GoToGoal 4.70 / 3.00; docs/guides/train-ppo.md has the benchmark's figures.
WARM_START_DAGGER_STEPS = 30_000
WARM_START_DAGGER_NOISE = 0.1
# The cloned policy's exploration: std 0.082 of the command range. With std 0.22 (log std -1.5)
# the noise itself wrecks the clone's driving and PPO's updates follow that noisy policy down
# (docs/guides/train-ppo.md has the measurements).
WARM_START_LOG_STD = -2.5
# The navigation RL stage (docs/guides/train-ppo.md measures it and its variants): updates
# from rollouts of 16,384 transitions (512 steps of 32 robots) in 4 epochs of minibatches of
# 4,096 (16 steps of Adam a rollout) at step size 1e-4, the critic alone for the first 3
# rollouts (49,152 steps), and a training reward whose progress term runs along the shortest
# path round the obstacles and which charges the growth of the odometry's position error,
# 20 a metre. Over three seeds, paired with each seed's clone on the same 50 episodes per
# robot type, this stage adds goals on default robots beyond its interval.
NAV_LEARNING_RATE = 1e-4
NAV_NUM_ENVS = 32  # robots of the batched nav env (native), half default and half realistic
NAV_ROLLOUT = 16_384
NAV_CRITIC_WARMUP = 3
NAV_BATCH_SIZE = 4096
NAV_EPOCHS = 4
NAV_TRAINING_REWARD = (("progress_distance", "geodesic"), ("drift_penalty", 20.0))
# Model selection by goals hit on both robot types: the return weighs progress, contacts and
# time as well, and the model of the best return is not always the one that reaches most goals.
NAV_EVAL_EPISODES = 40  # 10 per scene and robot type, the same 40 at every evaluation
NAV_EVAL_FREQ = 50_000
# 3 critic rollouts and 95 of the RL stage: E24's 1,500,000 steps (98 rollouts, 1,605,632)
NAV_TIMESTEPS = 1_600_000
NAV_TORCH_THREADS = 1  # as E24 was measured (benchmarks.nav_experiments runs one thread)


def nav_config(cfg: PPOConfig) -> PPOConfig:
    """The navigation task's settings on top of ``cfg``: the cloned policy's RL stage (its
    rollouts, updates, step size, reward normalisation, critic warm-up and training reward),
    and the model selection by goals hit on default and realistic robots."""
    return replace(
        cfg,
        num_envs=NAV_NUM_ENVS,
        n_steps=NAV_ROLLOUT // NAV_NUM_ENVS,
        learning_rate=NAV_LEARNING_RATE,
        batch_size=NAV_BATCH_SIZE,
        n_epochs=NAV_EPOCHS,
        eval_freq=NAV_EVAL_FREQ,
        torch_threads=NAV_TORCH_THREADS,
        normalize_reward=True,
        critic_warmup_rollouts=NAV_CRITIC_WARMUP,
        training_reward=NAV_TRAINING_REWARD,
        eval_episodes=NAV_EVAL_EPISODES,
        eval_presets=NAV_PRESETS[:2],
        select_by="goals",
    )


def _actor_mean(policy: Any, x: Any) -> Any:
    """The mean action of SB3's actor for a batch of observations (a torch tensor)."""
    return policy.action_net(
        policy.mlp_extractor.forward_actor(policy.extract_features(x, policy.pi_features_extractor))
    )


def _navigator_rollouts(
    policy: Any,
    envs,
    seed: int,
    steps: int,
    noise: float,
    rng: Any,
    traction_model: str = "split",
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``steps`` observations split over ``envs``, (scene, preset) pairs (env i seeded
    ``seed + i``), and GoToGoal's
    action at each: GoToGoal drives (``policy`` None) or the clone does (its mean action),
    with Gaussian noise of ``noise`` on the commands. GoToGoal runs beside the clone on every
    step, so that its back-off state follows the states the clone visits."""
    import torch

    from baselines.scripted import GoToGoal

    observations, labels = [], []
    for i, (scene, preset) in enumerate(envs):
        env = gym.make("DiffDriveNav-v0", scene=scene, preset=preset, traction_model=traction_model)
        expert = GoToGoal()
        obs, _ = env.reset(seed=seed + i)
        for _ in range(steps // len(envs)):
            label, _ = expert.predict(obs)
            observations.append(obs)
            labels.append(label)
            action = label
            if policy is not None:
                with torch.no_grad():
                    x = torch.as_tensor(obs[None], dtype=torch.float32)
                    action = _actor_mean(policy, x)[0].numpy()
            noisy = np.clip(action + rng.normal(0.0, noise, 2), -1.0, 1.0)
            obs, _, terminated, truncated, _ = env.step(noisy)
            if terminated or truncated:
                expert.reset()
                obs, _ = env.reset()
    return observations, labels


def _fit_actor(policy: Any, observations, labels, seed: int) -> float:
    """Least squares of the actor's mean action on the labels (Adam, WARM_START_EPOCHS
    epochs from the actor as it is); the RMS error after."""
    import torch

    x = torch.as_tensor(np.array(observations), dtype=torch.float32)
    y = torch.as_tensor(np.array(labels), dtype=torch.float32)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(WARM_START_EPOCHS):
        for batch in torch.randperm(len(x), generator=generator).split(256):
            loss = ((_actor_mean(policy, x[batch]) - y[batch]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        return float(((_actor_mean(policy, x) - y) ** 2).mean().sqrt())


def warm_start(
    model,
    seed: int,
    rounds: int = WARM_START_DAGGER_ROUNDS,
    envs=WARM_START_ENVS,
    keep_samples: bool = False,
    traction_model: str = "split",
) -> dict[str, Any]:
    """Behaviour cloning for the navigation task: PPO's actor starts as a copy of the scripted
    GoToGoal, so that PPO fine-tunes a policy that already reaches goals instead of
    discovering navigation from random wheel commands. Its mean action is fitted by least
    squares to GoToGoal's actions on states that GoToGoal, with noise on its commands, visits,
    then refitted ``rounds`` times on those plus the states the clone itself
    visits, labelled by GoToGoal (DAgger, Ross, Gordon & Bagnell 2011: a clone of the
    expert's states alone drifts into states the expert never showed it). ``envs`` are
    (scene, preset) pairs; round r's env i is seeded ``seed + len(envs) r + i``. With
    ``keep_samples`` the record also holds every round's samples, ``observations`` and
    ``labels`` (float32 arrays, not JSON: for a caller that keeps training on them). The
    demonstrations run on the physics of ``traction_model``."""
    import torch

    rng = np.random.default_rng(seed)
    policy = model.policy
    observations, labels = _navigator_rollouts(
        None, envs, seed, WARM_START_STEPS, WARM_START_NOISE, rng, traction_model
    )
    rms = _fit_actor(policy, observations, labels, seed)
    for r in range(1, rounds + 1):
        seeds = seed + len(envs) * r
        more = _navigator_rollouts(
            policy, envs, seeds, WARM_START_DAGGER_STEPS, WARM_START_DAGGER_NOISE, rng,
            traction_model,
        )  # fmt: skip
        observations += more[0]
        labels += more[1]
        rms = _fit_actor(policy, observations, labels, seed + r)
    with torch.no_grad():
        policy.log_std.fill_(WARM_START_LOG_STD)
    record = {
        "samples": len(observations),
        "envs": [list(pair) for pair in envs],
        "steps": WARM_START_STEPS,
        "noise": WARM_START_NOISE,
        "epochs": WARM_START_EPOCHS,
        "dagger_rounds": rounds,
        "dagger_steps": WARM_START_DAGGER_STEPS,
        "dagger_noise": WARM_START_DAGGER_NOISE,
        "rms_error": round(rms, 4),  # over every round's samples
        "log_std": WARM_START_LOG_STD,
    }
    if keep_samples:
        record["observations"] = np.array(observations, dtype=np.float32)
        record["labels"] = np.array(labels, dtype=np.float32)
    return record


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after every option's help (unless the help says its own), and the description
    as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if "(default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def seed_argument(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be in [0, {MAX_SEED}], got {value}")
    return value


def _timesteps(text: str) -> int:
    """A positive step count (``_`` and ``,`` allowed as separators); each backend checks its
    own minimum (sb3: one rollout) and rounds up to its own unit."""
    try:
        value = int(text.replace("_", "").replace(",", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


DEFAULT_NUM_ENVS = PPOConfig.num_envs  # roam on the batched env
DEFAULT_TIMESTEPS = 1_000_000


def num_envs_argument(text: str) -> int:
    """An argparse type: a number of training envs, a multiple of 4 dividing 2048."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if n < 4 or n % 4 or 2048 % n:
        raise argparse.ArgumentTypeError(
            f"{n}: the number of envs must be a multiple of 4 that divides 2048 (4, 8, 16, ..., "
            "2048), so that every rollout keeps its size (2048 transitions for roam, 16384 for "
            "nav) and a quarter of the envs are paper rooms"
        )
    return n


def batch_size_argument(text: str) -> int:
    """An argparse type: a PPO minibatch of at least 2 transitions (``_sb3_config`` checks that
    it divides the task's rollout)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if n < 2:
        raise argparse.ArgumentTypeError(f"{n}: the minibatch must hold at least 2 transitions")
    return n


def training_envs(
    cfg: PPOConfig,
    task: str,
    num_envs: int,
    vec_env: str,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    nav_presets: tuple[str, ...] = ("default", "realistic"),
) -> Any:
    """The training VecEnv: the batched env (``native``) or a DummyVecEnv of single envs, with
    the scene mix of ``cfg.scenes`` (3 clutter : 1 paper), seeded 1000 x seed + i;
    ``cfg.training_reward``'s options and then ``env_kwargs`` go to every env's constructor
    (experiments change the training envs' reward options with them); the batched nav envs
    split every scene's share evenly over ``nav_presets``' robots (the first takes the
    remainder)."""
    env_kwargs = {
        "traction_model": cfg.traction_model,
        **dict(cfg.training_reward),
        **(env_kwargs or {}),
    }
    env_id = TASKS[task]["env_id"]
    if vec_env == "native":
        from baselines.sb3_vec import VectorEnvAdapter

        quarter = num_envs // 4
        groups = [("clutter", 3 * quarter, False, "default"), ("paper", quarter, True, "default")]
        if task == "nav":  # every scene on each robot type: halves by default
            k = len(nav_presets)
            groups = [
                (scene, n // k + (j < n % k), start, preset)
                for scene, n, start, _ in groups
                for j, preset in enumerate(nav_presets)
            ]
        venv = VectorEnvAdapter(
            [
                gym.make_vec(
                    env_id,
                    num_envs=n,
                    vectorization_mode="vector_entry_point",
                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
                    scene=scene,
                    preset=preset,
                    random_start=random_start,
                    **env_kwargs,
                )
                for scene, n, random_start, preset in groups
                if n
            ]
        )
    else:
        from stable_baselines3.common.vec_env import DummyVecEnv

        presets = NAV_PRESETS if task == "nav" else ("default",) * len(cfg.scenes)
        scenes = [cfg.scenes[i % len(cfg.scenes)] for i in range(num_envs)]
        presets = [presets[i % len(presets)] for i in range(num_envs)]
        venv = DummyVecEnv(
            [_env_factory(sc, env_id, p, **env_kwargs) for sc, p in zip(scenes, presets)]
        )
    venv.seed(training_seed(seed))  # env i: 1000 seed + i (SB3 adds i)
    if vec_env == "native":  # episode returns for SB3's logs, as Monitor gives single envs
        from stable_baselines3.common.vec_env import VecMonitor

        venv = VecMonitor(venv)
    if cfg.normalize_reward:  # outermost, so that the logged episode returns stay the env's
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=cfg.gamma)
    return venv


def evaluation_envs(cfg: PPOConfig, env_id: str, seed: int) -> Any:
    """The run's periodic evaluation episodes (``baselines.train_eval``): ``cfg.eval_episodes``
    over clutter and paper on each of ``cfg.eval_presets``' robots, the same episodes at every
    evaluation, seeded 1000 x seed + 500 + k."""
    from baselines.train_eval import FixedEpisodes, evaluation_groups

    groups = evaluation_groups(cfg.eval_presets, cfg.eval_episodes, seed)
    return FixedEpisodes(env_id, groups, traction_model=cfg.traction_model)


def make_ppo(cfg: PPOConfig, venv: Any, seed: int) -> Any:
    """SB3 PPO with every hyperparameter of ``cfg`` (the trainer's and train_bench's)."""
    from stable_baselines3 import PPO

    return PPO(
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
        target_kl=cfg.target_kl,
        policy_kwargs={"net_arch": list(cfg.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )


def _add_sb3_arguments(parser: argparse.ArgumentParser, cfg: PPOConfig) -> None:
    """The options of the sb3 backend's PPO update (``--backend sb3``)."""
    parser.add_argument(
        "--batch-size",
        type=batch_size_argument,
        default=None,
        help=f"sb3: PPO's minibatch, dividing the task's rollout ({cfg.rollout} transitions for "
        f"roam, {NAV_ROLLOUT} for nav); larger minibatches make fewer, cheaper updates per "
        f"rollout (default: {cfg.batch_size} for roam, {NAV_BATCH_SIZE} for nav)",
    )
    parser.add_argument(
        "--torch-threads",
        type=positive_int,
        default=None,
        help=f"sb3: torch's threads for the policy's passes and PPO's update (default: "
        f"{cfg.torch_threads} for roam, {NAV_TORCH_THREADS} for nav); on cores that other jobs "
        "share, use 1: threads that contend with other work can run many times slower",
    )


def build_parser(prog: str = "diffdrive-train") -> argparse.ArgumentParser:
    cfg = PPOConfig()
    parser = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument(
        "--timesteps",
        type=_timesteps,
        default=None,
        help=f"environment steps to train for; sb3: at least one rollout ({cfg.rollout} steps "
        f"for roam, {NAV_ROLLOUT} for nav), rounded up to whole rollouts; rllib: rounded up "
        f"to a multiple of --train-batch (default: {DEFAULT_TIMESTEPS:,}; {NAV_TIMESTEPS:,} for "
        "nav with sb3, the length its RL stage was measured at)",
    )
    parser.add_argument(
        "--seed",
        type=seed_argument,
        default=0,
        help=f"seed of the trainer and of the environments, 0 to {MAX_SEED}; sb3: training "
        "env i resets first with seed 1000 x SEED + i, evaluation episode k with 1000 x SEED + "
        "500 + k; rllib: env i of env runner w with 1000 x SEED + w x n + i (n: "
        f"--envs-per-runner); all below {EVAL_SEED_BASE:,}, where the benchmark's evaluation "
        f"seeds start (the final scores use seeds from {FINAL_SCORE_SEEDS[0]:,})",
    )
    parser.add_argument(
        "--task",
        choices=list(TASKS),
        default="roam",
        help="roam: DiffDrive-v0 (shipped as ppo_diffdrive.npz); nav: DiffDriveNav-v0 on default "
        "and realistic robots (shipped as ppo_nav.npz)",
    )
    parser.add_argument(
        "--out",
        type=output_folder,
        default=Path("runs/ppo"),
        help="output folder, created if missing; files of an earlier run are overwritten",
    )
    parser.add_argument(
        "--num-envs",
        type=num_envs_argument,
        default=None,
        help=f"training envs, a multiple of 4 dividing 2048 (3/4 clutter, 1/4 paper from random "
        f"starts); PPO's rollout keeps its size ({cfg.rollout} transitions for roam, "
        f"{NAV_ROLLOUT} for nav: rollout / N steps per env) (default: "
        f"{DEFAULT_NUM_ENVS} for roam and {NAV_NUM_ENVS} for nav with --vec-env native, 4 with "
        "dummy)",
    )
    _add_sb3_arguments(parser, cfg)
    parser.add_argument(
        "--vec-env",
        choices=["native", "dummy"],
        default=None,
        metavar="{native,dummy}",
        help="native: the batched env in one process (baselines.sb3_vec; for nav half of each "
        "scene's robots are realistic ones); dummy: SB3's DummyVecEnv of single envs (the set-up "
        "of version 0.3's navigation policy) (default: native)",
    )
    parser.add_argument(
        "--traction-model",
        choices=list(TRACTION_MODELS),
        default="split",
        help="the physics of every env of the run (SimConfig.traction_model): split, the "
        "env's default (protocol v3), or pivot, the model of protocols v0-v2 that the shipped "
        "policies were trained on (the README's commands with --traction-model pivot give them "
        "to the bit)",
    )
    parser.add_argument(
        "--ship",
        action="store_true",
        help="also copy policy.npz and policy.json over the shipped policy in baselines/models",
    )
    parser.add_argument(
        "--backend",
        choices=["sb3", "rllib"],
        default="sb3",
        help="sb3: stable-baselines3 PPO in this process; rllib: RLlib PPO with env runners on a "
        "Ray cluster (baselines/rllib_train.py, its options below)",
    )
    rllib_train.add_arguments(parser)
    return parser


def _missing_dependencies() -> str | None:
    """None if the train extra is importable, else a one-line reason."""
    missing = []
    for module in ("torch", "stable_baselines3", "tqdm"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        return f"needs {', '.join(missing)} (the train extra): {INSTALL}"
    return None


def critic_warmup(rollouts: int) -> Any:
    """An SB3 callback under which the actor (its layers and log std) gets no gradient in the
    first ``rollouts`` updates of ``learn``: only the critic learns, so that the actor's first
    update uses the advantages of a value function fitted to its policy."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def _actor(self) -> list[Any]:
            policy = self.model.policy
            return [
                policy.log_std,
                *policy.mlp_extractor.policy_net.parameters(),
                *policy.action_net.parameters(),
            ]

        def _on_training_start(self) -> None:
            self.rollouts = 0
            for parameter in self._actor():
                parameter.requires_grad_(rollouts == 0)

        def _on_rollout_end(self) -> None:  # SB3 calls it before each update
            self.rollouts += 1
            if self.rollouts == rollouts + 1:
                for parameter in self._actor():
                    parameter.requires_grad_(True)

        def _on_step(self) -> bool:
            return True

    return CriticWarmup()


def _callbacks(cfg: PPOConfig, out: Path, eval_env: Any, planned: int) -> tuple[Any, list[Any]]:
    """The evaluation callback and the list to pass to ``learn`` (progress, evaluation,
    checkpoints); built here because stable-baselines3 is imported lazily."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
    from tqdm import tqdm

    from baselines.train_eval import evaluation_callback

    n_envs = cfg.num_envs

    class Progress(BaseCallback):
        """A progress bar whose total is the number of steps that will run."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=planned, unit="step", desc="training", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    evaluation = evaluation_callback(cfg, out, eval_env, tqdm.write)
    checkpoints = CheckpointCallback(
        save_freq=max(cfg.checkpoint_freq // n_envs, 1),
        save_path=str(out / "checkpoints"),
        name_prefix="ppo",
    )
    callbacks = [Progress(), evaluation, checkpoints]
    if cfg.critic_warmup_rollouts:
        callbacks.append(critic_warmup(cfg.critic_warmup_rollouts))
    return evaluation, callbacks


def _default_timesteps(args: argparse.Namespace) -> None:
    """``--timesteps`` when not given: the task's (sb3 nav: its recipe's length)."""
    if args.timesteps is None:
        sb3_nav = args.task == "nav" and args.backend == "sb3"
        args.timesteps = NAV_TIMESTEPS if sb3_nav else DEFAULT_TIMESTEPS


def _sb3_config(args: argparse.Namespace, prog: str) -> tuple[PPOConfig, str]:
    """The run's PPOConfig and vec env kind from the command line (exit 2 on a bad mix)."""
    _default_timesteps(args)
    cfg = PPOConfig()
    if args.task == "nav":
        cfg = nav_config(cfg)
    if args.timesteps < cfg.rollout:
        print(
            f"{prog}: --timesteps must be at least {cfg.rollout} with --backend sb3 for "
            f"{args.task} (one rollout: PPO updates after every {cfg.rollout} steps), got "
            f"{args.timesteps}",
            file=sys.stderr,
        )
        raise SystemExit(2)
    vec_env = args.vec_env or "native"
    native_envs = NAV_NUM_ENVS if args.task == "nav" else DEFAULT_NUM_ENVS
    num_envs = args.num_envs or (native_envs if vec_env == "native" else 4)
    try:
        check_training_seeds(args.seed, num_envs, f"--num-envs {num_envs}")
    except ValueError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    cfg = replace(cfg, n_steps=cfg.rollout // num_envs, num_envs=num_envs)
    batch = args.batch_size or cfg.batch_size
    if cfg.rollout % batch:
        print(
            f"{prog}: --batch-size {batch}: the minibatch must divide the rollout of "
            f"{cfg.rollout} transitions ({args.task})",
            file=sys.stderr,
        )
        raise SystemExit(2)
    cfg = replace(cfg, batch_size=batch, traction_model=args.traction_model)
    return replace(cfg, torch_threads=args.torch_threads or cfg.torch_threads), vec_env


def _export_best(evaluation: Any, out: Path, cfg: PPOConfig) -> tuple[Any, dict, str]:
    """Export the best evaluated model (PPO's return is not monotonic in training time; the
    final model is always among the evaluated ones; the first best is kept), best by
    ``cfg.select_by``: the numpy actor, the record's ``exported`` entry and words for what was
    exported."""
    from stable_baselines3 import PPO

    from baselines.ppo import export_actor

    means = [float(np.mean(r)) for r in evaluation.evaluations_results]
    steps = [int(t) for t in evaluation.evaluations_timesteps]
    goals = evaluation.evaluations_goals
    if cfg.select_by == "goals":
        best = max(range(len(means)), key=lambda i: (goals[i], means[i], -i))
    else:
        best = int(np.argmax(means))
    is_final = best == len(means) - 1
    actor = export_actor(PPO.load(out / "best_model.zip", device="cpu"), out / POLICY)
    exported = {
        "model": "best_model.zip",
        "timesteps": steps[best],
        "final_model": is_final,
        "selected_by": cfg.select_by,
        "eval_mean_return": round(means[best], 3),
        "eval_episodes": cfg.eval_episodes,
    }
    if goals[best] is not None:
        exported["eval_goals_hit"] = round(goals[best], 3)
    if is_final:
        what = f"the final model (step {steps[best]:,})"
    else:
        what = f"the model of step {steps[best]:,} (the final model scored lower)"
    evaluations = f"{len(means)} evaluation{'s' if len(means) > 1 else ''}"
    if cfg.select_by == "goals":
        measure = f"{goals[best]:.2f} goals hit per episode (mean return {means[best]:.1f})"
    else:
        measure = f"mean return {means[best]:.1f}"
    what += f": {measure} over {cfg.eval_episodes} episodes, the best of {evaluations}"
    return actor, exported, what


def _learn(model: Any, args: argparse.Namespace, callbacks: Any, prog: str) -> None:
    """``model.learn``; on Ctrl-C the model so far is saved and the run ends with 130 (no
    traceback, nothing exported)."""
    try:
        model.learn(total_timesteps=args.timesteps, callback=callbacks)
    except KeyboardInterrupt:
        model.save(args.out / "interrupted_model.zip")
        print(
            f"{prog}: interrupted at {model.num_timesteps:,} steps: the model so far is "
            f"{args.out / 'interrupted_model.zip'}, the checkpoints and evaluations in "
            f"{args.out}; no {POLICY} was exported",
            file=sys.stderr,
        )
        raise SystemExit(130) from None


def main(argv: list[str] | None = None, prog: str = "diffdrive-train") -> None:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    _default_timesteps(args)
    if args.backend == "rllib":
        return rllib_train.run(args, argv, prog)
    cfg, vec_env = _sb3_config(args, prog)
    missing = _missing_dependencies()
    if missing:
        print(f"{prog}: {missing}", file=sys.stderr)
        raise SystemExit(2)
    create_folder(parser, args.out)  # after every check of the arguments, before any work
    import stable_baselines3
    import torch

    planned = cfg.planned_timesteps(args.timesteps)
    if planned != args.timesteps:
        print(
            f"training for {planned:,} steps: {args.timesteps:,} rounded up to whole rollouts "
            f"of {cfg.rollout:,}"
        )
    torch.set_num_threads(cfg.torch_threads)
    args.out.mkdir(parents=True, exist_ok=True)
    env_id = TASKS[args.task]["env_id"]
    venv = training_envs(cfg, args.task, cfg.num_envs, vec_env, args.seed)
    eval_env = evaluation_envs(cfg, env_id, args.seed)
    model = make_ppo(cfg, venv, args.seed)
    start = time.perf_counter()
    warm = None
    if args.task == "nav":
        warm_seed = training_seed(args.seed, WARM_START_OFFSET)
        warm = warm_start(model, warm_seed, traction_model=cfg.traction_model)
        print(
            f"warm start: behaviour cloning of GoToGoal on {warm['samples']:,} steps "
            f"({warm['dagger_rounds']} DAgger rounds), action RMS error {warm['rms_error']:.3f}"
        )
        model.save(args.out / "checkpoints" / "ppo_0_steps.zip")  # the clone, before RL
    evaluation, callbacks = _callbacks(cfg, args.out, eval_env, planned)
    _learn(model, args, callbacks, prog)
    wall = time.perf_counter() - start
    model.save(args.out / "final_model.zip")
    actor, exported, what = _export_best(evaluation, args.out, cfg)
    eval_env.close()
    means = [float(np.mean(r)) for r in evaluation.evaluations_results]
    steps = [int(t) for t in evaluation.evaluations_timesteps]
    goals = evaluation.evaluations_goals
    record = {
        "timesteps": int(model.num_timesteps),
        "timesteps_requested": args.timesteps,
        "seed": args.seed,
        "task": args.task,
        "wall_time_s": round(wall, 1),
        "config": asdict(cfg),
        "vec_env": vec_env,
        "exported": exported,
        "warm_start": warm,
        "evaluations": [
            {"timesteps": t, "mean_return": round(m, 3)}
            | ({} if g is None else {"goals_hit": round(g, 3)})
            for t, m, g in zip(steps, means, goals)
        ],
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
        },
    }
    out = args.out.as_posix()
    finish_run(
        args,
        argv,
        prog,
        actor,
        record,
        headline=f"trained {model.num_timesteps:,} steps in {wall:.0f} s; exported {what}",
        files=[
            f"wrote {out}/{POLICY} (numpy policy) and {out}/{RECORD} (its record)",
            f"  and best_model.zip, final_model.zip (SB3), eval/, checkpoints/ in {out}",
        ],
    )


if __name__ == "__main__":
    main(prog="python -m baselines.train")

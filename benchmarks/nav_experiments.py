"""The short navigation-PPO experiments behind docs/guides/train-ppo.md's diagnosis.

    python -m benchmarks.nav_experiments E1 [E2 ...] [--steps 300000] [--eval-seeds 6]
    python -m benchmarks.nav_experiments --reward-terms
    python -m benchmarks.nav_experiments --speed-drift
    python -m benchmarks.nav_experiments --pool ROWS.jsonl [ROWS.jsonl ...]

Each experiment trains PPO on the batched ``DiffDriveNav-v0`` (32 robots, half default and half
realistic, the trainer's envs and seeds) with one set of changes, and prints the goals hit per
episode by the deterministic policy on ``2 x eval_seeds`` episodes per robot type (both scenes,
seeds 20,000,000 on, which no training run draws) after every ``--eval-every`` steps, and the
mean wheel speed on default robots as a fraction of the top speed (a crawling policy shows)
and the fraction of their periods in contact,
and first the same for the policy the RL stage starts from (step 0: the clone, or PPO's initial
policy; the critic's rollouts leave the actor as it is). From the first evaluation after
training on, ``train_return`` is the mean return of the last 100 training episodes (SB3's
episode buffer: the stochastic policy, the training envs' reward before normalisation); at step
0 it is that of the critic's rollouts, if they finished an episode (the starting policy's).
``gain`` is, per robot type, the mean change of goals hit per episode since step 0 on the same
episodes, with its 95 % bootstrap interval; ``policy_std`` the exploration's std. ``--pool``
reads saved rows (this command's output) and pools each experiment's gain at its last
evaluation over the training seeds.
Every env runs the physics of ``--traction-model`` (split by default; the guide's figures were
measured on the pivot model: add ``--traction-model pivot`` to reproduce them).
``steps`` sums the requested chunks of ``--eval-every``; PPO rounds each chunk up to whole
rollouts, so ``rl_timesteps`` (the steps the RL stage ran) can be more:

- E1: plain PPO with version 0.3's roam hyperparameters (minibatches of 256, 10 epochs; no
  clone, exploration std 1);
- E2: E1 with SB3's VecNormalize on observation and reward;
- E3: the clone of GoToGoal fine-tuned at std 0.22, lr 5e-5 (version 0.3's recipe);
- E4: the clone, std 0.22, lr 1e-4, reward normalised, critic alone for 10 rollouts;
- E5: the clone, std 0.082, lr 5e-5, reward normalised, critic alone for 20 rollouts;
- E6: E5 with rollouts of 8,192 steps, 5 epochs, lr 3e-5, critic alone for 10 rollouts;
- E7: E5 from the clone refitted by DAgger (the clone of ``diffdrive-train --task nav``);
- E8: E7 trained on a reward weighted to goals and contacts (hit 50 instead of 10, contact
  -3 a period instead of -1; the evaluation's goals hit are the same measure);
- E9: E7 with rollouts of 16,384 steps, minibatches of 4,096, 4 epochs, critic alone for 3
  rollouts (8 times the data per update, 16 steps of Adam instead of 80);
- E10, E11: E7 and E9 with SB3's ``target_kl`` 0.01 (an update stops its epochs once the
  approximate KL to the rollout's policy passes 0.015);
- E12, E13: E9 with learning rates 2e-5 and 1e-4 (E9's: 5e-5);
- E14: E13 on E8's reward;
- E15: plain PPO (E1) with rollouts of 8,192 steps, minibatches of 2,048, 5 epochs and the
  reward normalised, for runs of millions of steps; E16: E15 with gamma 0.995;
- E17, E18: E13 with DAPG's demonstration term (``add_bc_term``) of weight 1 and 10, decaying
  0.95 a rollout;
- E19: E13 trained with the progress term along the shortest path to the goal
  (``progress_distance="geodesic"``);
- E20: E13 trained with a drift term (``drift_penalty=20``: -20 per metre the odometry's
  position error grows);
- E21: E13 with gamma 0.999;
- E22, E23: E19 and E13 with the RL stage on default robots only (the clone still learns on
  both robot types);
- E24: E19 with E20's drift term (the RL stage of ``diffdrive-train --task nav``).

E3 to E6 start from the clone of GoToGoal's own states alone (no DAgger rounds).

The critic's rollouts come before ``--steps`` (as extra steps). ``--reward-terms`` prints, per
control period, the mean of each reward term (and its sd) for ``GoToGoal`` and for PPO's initial
policy (Gaussian actions of mean 0 and sd 1, clipped), on default robots, 5 episodes per scene
(seeds 900,000-900,004). ``--speed-drift`` drives ``GoToGoal`` with its commands scaled by 0.7,
1 and 1.4, 12 episodes per scene and robot type (seeds 20,000,000 on), and prints its goals hit,
arrivals and the odometry's mean position error at an arrival. Needs the train extra (not for
``--reward-terms`` and ``--speed-drift``).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.benchmark.stats import bootstrap_ci
from baselines.train import WARM_START_ENVS, PPOConfig, make_ppo, training_envs, warm_start
from baselines.train_common import (
    FINAL_SCORE_SEEDS,
    NAV_PRESETS,
    WARM_START_DAGGER_ROUNDS,
    WARM_START_OFFSET,
    training_seed,
)
from diffdrive_env.cli_types import positive_int
from diffdrive_env.config import TRACTION_MODELS

# E3 to E6's clone, as they were measured: the trainer's first warm start, whose four envs
# paired the training scenes (3 clutter : 1 paper) with the presets (default, realistic, ...),
# so that paper ran on realistic robots only; E7 clones on both scenes on both robot types.
FIRST_CLONE_ENVS = tuple(zip(PPOConfig().scenes, NAV_PRESETS))
NUM_ENVS = 32
PRESETS = ("default", "realistic")  # the robot types every evaluation drives
BC_BATCH = 1024  # the clone's samples in each step's demonstration term (add_bc_term)
FIRST_SEED = FINAL_SCORE_SEEDS.start  # 20,000,000: diffdrive-train's final-score seeds on


@dataclass(frozen=True)
class Experiment:
    """One experiment's changes to version 0.3's roam hyperparameters (PPOConfig's, with
    minibatches of 256 for 10 epochs)."""

    learning_rate: float = 3e-4
    log_std: float | None = None  # the exploration's log std (None: SB3's 0, std 1)
    clone: bool = False  # start from the behaviour-cloned GoToGoal
    dagger_rounds: int = 0  # the clone's DAgger refits (baselines.train.warm_start)
    normalize: str = "none"  # VecNormalize: "none", "reward" or "both" (observation too)
    critic_rollouts: int = 0  # rollouts of critic-only training before the rest
    rollout: int = 2048  # transitions per update
    n_epochs: int = 10
    batch_size: int = 256  # PPO's minibatch (version 0.3's, which E1 to E7 were measured with)
    # the training envs' reward options (DiffDriveNav-v0's keywords); evaluation keeps the
    # env's own reward, and the goals hit are the same measure either way
    reward: tuple[tuple[str, Any], ...] = ()
    target_kl: float | None = None  # PPO's early stop of an update (SB3's target_kl)
    gamma: float = 0.99  # PPO's discount
    # DAPG's demonstration term (add_bc_term): its weight, and its decay a rollout
    bc_weight: float = 0.0
    bc_decay: float = 1.0
    # the robot types the RL stage trains on (the clone learns on both whatever this says)
    rl_presets: tuple[str, ...] = ("default", "realistic")


EXPERIMENTS = {
    "E1": Experiment(),
    "E2": Experiment(normalize="both"),
    "E3": Experiment(learning_rate=5e-5, log_std=-1.5, clone=True),
    "E4": Experiment(
        learning_rate=1e-4, log_std=-1.5, clone=True, normalize="reward", critic_rollouts=10
    ),
    "E5": Experiment(
        learning_rate=5e-5, log_std=-2.5, clone=True, normalize="reward", critic_rollouts=20
    ),
    "E6": Experiment(
        learning_rate=3e-5,
        log_std=-2.5,
        clone=True,
        normalize="reward",
        critic_rollouts=10,
        rollout=8192,
        n_epochs=5,
    ),
    "E7": Experiment(
        learning_rate=5e-5,
        log_std=-2.5,
        clone=True,
        dagger_rounds=WARM_START_DAGGER_ROUNDS,
        normalize="reward",
        critic_rollouts=20,
    ),
}
# The RL stage's own variants, all from E7's clone: the training reward weighted to goals and
# contacts (E8), and updates from 8 times the data with fewer, larger steps (E9).
EXPERIMENTS["E8"] = replace(
    EXPERIMENTS["E7"], reward=(("hit_reward", 50.0), ("collision_penalty", 3.0))
)
EXPERIMENTS["E9"] = replace(
    EXPERIMENTS["E7"], rollout=16_384, batch_size=4096, n_epochs=4, critic_rollouts=3
)
# A trust region for the narrow policy: with std 0.082 a small shift of the mean is a large KL
EXPERIMENTS["E10"] = replace(EXPERIMENTS["E7"], target_kl=0.01)
EXPERIMENTS["E11"] = replace(EXPERIMENTS["E9"], target_kl=0.01)
# E9's batches with smaller and larger steps: how far each update moves the clone
EXPERIMENTS["E12"] = replace(EXPERIMENTS["E9"], learning_rate=2e-5)
EXPERIMENTS["E13"] = replace(EXPERIMENTS["E9"], learning_rate=1e-4)
# E13 on E8's reward: a miss costs five times as much, against the speed the RL stage gains
EXPERIMENTS["E14"] = replace(EXPERIMENTS["E13"], reward=EXPERIMENTS["E8"].reward)
# Plain PPO again (no clone, std 1), for millions of steps: E1 with E9's larger updates
# (rollouts of 8,192, minibatches of 2,048, 5 epochs) and the reward normalised; E16 looks
# further ahead (gamma 0.995: 200 periods, a leg between goals)
EXPERIMENTS["E15"] = replace(
    EXPERIMENTS["E1"], rollout=8192, batch_size=2048, n_epochs=5, normalize="reward"
)
EXPERIMENTS["E16"] = replace(EXPERIMENTS["E15"], gamma=0.995)
# E13 held near the clone's demonstrations by DAPG's term, weights 1 and 10, decaying 0.95 a
# rollout (0.15 of the start after 600,000 steps)
EXPERIMENTS["E17"] = replace(EXPERIMENTS["E13"], bc_weight=1.0, bc_decay=0.95)
EXPERIMENTS["E18"] = replace(EXPERIMENTS["E17"], bc_weight=10.0)
# E13 with the progress term measured along the shortest path around the obstacles: the
# clone's failures on default robots are episodes stuck against an obstacle between it and the
# goal, where straight-line progress rewards pushing on
EXPERIMENTS["E19"] = replace(EXPERIMENTS["E13"], reward=(("progress_distance", "geodesic"),))
# E13 charged for the odometry's drift (20 a metre its position error grows): the RL stage
# drives faster than the clone, and faster driving slips more, so that realistic robots miss
EXPERIMENTS["E20"] = replace(EXPERIMENTS["E13"], reward=(("drift_penalty", 20.0),))
# E13 looking a whole episode ahead (gamma 0.999: 1,000 periods; E13's 0.99 is 100): progress
# sums to the same distance at any speed, so the discount is what pays for speed, and speed
# costs realistic robots their hits
EXPERIMENTS["E21"] = replace(EXPERIMENTS["E13"], gamma=0.999)
# The RL stage on default robots only (its clone learnt on both): E22 from E19, E23 from E13.
EXPERIMENTS["E22"] = replace(EXPERIMENTS["E19"], rl_presets=("default",))
EXPERIMENTS["E23"] = replace(EXPERIMENTS["E13"], rl_presets=("default",))
# E19 charged for the odometry's drift as E20 is: faster driving slips more
EXPERIMENTS["E24"] = replace(
    EXPERIMENTS["E19"], reward=(("progress_distance", "geodesic"), ("drift_penalty", 20.0))
)


def build(exp: Experiment, seed: int, traction_model: str = "split") -> tuple[Any, Any]:
    """The PPO model and its training VecEnv (normalised as ``exp`` says), on the physics of
    ``traction_model``."""
    if exp.bc_weight and not exp.clone:  # refused before torch is needed
        raise ValueError("a demonstration term (bc_weight > 0) needs the clone's samples: clone")
    import torch

    cfg = replace(
        PPOConfig(),
        learning_rate=exp.learning_rate,
        n_epochs=exp.n_epochs,
        batch_size=exp.batch_size,
        target_kl=exp.target_kl,
        gamma=exp.gamma,
        num_envs=NUM_ENVS,
        n_steps=exp.rollout // NUM_ENVS,
        traction_model=traction_model,
    )
    venv = training_envs(cfg, "nav", NUM_ENVS, "native", seed, dict(exp.reward), exp.rl_presets)
    if exp.normalize != "none":
        from stable_baselines3.common.vec_env import VecNormalize

        both = exp.normalize == "both"
        venv = VecNormalize(venv, norm_obs=both, norm_reward=True, gamma=cfg.gamma, clip_obs=1e6)
    model = make_ppo(cfg, venv, seed)
    if exp.clone:
        clone_seed = training_seed(seed, WARM_START_OFFSET)
        envs = FIRST_CLONE_ENVS if exp.dagger_rounds == 0 else WARM_START_ENVS
        keep = exp.bc_weight > 0
        warm = warm_start(
            model, clone_seed, exp.dagger_rounds, envs, keep, traction_model=traction_model
        )
        if keep:
            samples = warm["observations"], warm["labels"]
            add_bc_term(model, *samples, exp.bc_weight, exp.bc_decay, clone_seed)
    if exp.log_std is not None:
        with torch.no_grad():
            model.policy.log_std.fill_(exp.log_std)
    return model, venv


def add_bc_term(
    model: Any, observations: np.ndarray, labels: np.ndarray, weight: float, decay: float, seed: int
) -> None:
    """DAPG's demonstration term (Rajeswaran et al. 2018, "Learning Complex Dexterous
    Manipulation with Deep RL and Demonstrations") in PPO's updates: before each of Adam's
    steps, the gradient of ``weight`` x the mean squared error of the actor's mean action against
    the labels of ``BC_BATCH`` of the clone's samples (drawn with ``seed``'s generator) joins
    PPO's own, after its clipping. The weight shrinks by ``decay`` each rollout (n_epochs x
    rollout / batch_size steps); while the actor is frozen (the critic's rollouts) nothing is
    added."""
    import torch

    x, y = torch.as_tensor(observations), torch.as_tensor(labels)
    generator = torch.Generator().manual_seed(seed)
    policy = model.policy
    # SB3 splits a rollout into ceil(rollout / batch_size) minibatches, each epoch
    steps_per_rollout = model.n_epochs * -(-model.n_steps * model.n_envs // model.batch_size)
    state = {"steps": 0}

    def add(optimizer: Any, args: Any, kwargs: Any) -> None:
        if not policy.action_net.weight.requires_grad:
            return
        w = weight * decay ** (state["steps"] // steps_per_rollout)
        state["steps"] += 1
        batch = torch.randint(len(x), (BC_BATCH,), generator=generator)
        mean = policy.get_distribution(x[batch]).distribution.mean
        (w * ((mean - y[batch]) ** 2).mean()).backward()

    policy.optimizer.register_step_pre_hook(add)


def goals_hit(model: Any, venv: Any, seeds: int, traction_model: str = "split") -> dict[str, Any]:
    """Mean goals hit per episode by the deterministic policy, per robot type (both scenes), and
    on default robots its mean wheel speed over the top speed and the fraction of control
    periods it spends in contact; ``hits`` holds each robot type's episodes (clutter's seeds,
    then paper's), the same at every evaluation."""
    normalise = getattr(venv, "norm_obs", False)
    out: dict[str, Any] = {"hits": {}}
    speeds, contacts = [], []
    for preset in PRESETS:
        hits = []
        for scene in ("clutter", "paper"):
            env = gym.make(
                "DiffDriveNav-v0", scene=scene, preset=preset, traction_model=traction_model
            )
            top = env.unwrapped.config.robot.max_wheel_speed
            for seed in range(FIRST_SEED, FIRST_SEED + seeds):
                obs, _ = env.reset(seed=seed)
                done = False
                while not done:
                    action, _ = model.predict(
                        venv.normalize_obs(obs) if normalise else obs, deterministic=True
                    )
                    obs, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                    if preset == "default":
                        speeds.append(float(np.abs(info["wheel_speeds"]).mean()) / top)
                        contacts.append(bool(info["collision"]))
                hits.append(int(info["goals_hit"]))
        out[preset] = float(np.mean(hits))
        out["hits"][preset] = hits  # per episode, for paired comparisons between rows
    out["wheel_speed"] = round(float(np.mean(speeds)), 3)
    out["contact"] = round(float(np.mean(contacts)), 4)
    return out


REWARD_TERMS = ("progress", "hit", "collision", "time")


def reward_terms(
    policy: str, scene: str, seeds: range = range(900_000, 900_005), traction_model: str = "split"
) -> dict:
    """Per control period: the mean and sd of each reward term of ``policy`` ("gotogoal" or
    "initial", PPO's initial Gaussian policy), and the goals hit per episode, on default robots."""
    from baselines.scripted import GoToGoal

    env = gym.make("DiffDriveNav-v0", scene=scene, traction_model=traction_model)
    rng = np.random.default_rng(0)
    terms: dict[str, list[float]] = {k: [] for k in REWARD_TERMS}
    hits = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        controller, done = GoToGoal(), False
        while not done:
            if policy == "gotogoal":
                action, _ = controller.predict(obs)
            else:
                action = np.clip(rng.normal(0.0, 1.0, 2), -1.0, 1.0)
            obs, _, terminated, truncated, info = env.step(action)
            for k in REWARD_TERMS:
                terms[k].append(info["rewards"][k])
            done = terminated or truncated
        hits.append(info["goals_hit"])
    out = {k: (round(float(np.mean(v)), 4), round(float(np.std(v)), 4)) for k, v in terms.items()}
    return {
        "policy": policy,
        "scene": scene,
        "traction_model": traction_model,
        "goals_hit": float(np.mean(hits)),
        **out,
    }


SPEED_SCALES = (0.7, 1.0, 1.4)  # GoToGoal's commands times these, clipped (--speed-drift)


def speed_drift(
    scale: float, seeds: range = range(FIRST_SEED, FIRST_SEED + 12), traction_model: str = "split"
) -> dict:
    """``GoToGoal`` with its commands times ``scale`` (clipped to [-1, 1]), per robot type over
    both scenes: goals hit and arrivals per episode, and the odometry's mean position error at
    an arrival [m] (the faster the robot, the more its wheels slip)."""
    from baselines.scripted import GoToGoal

    out: dict[str, Any] = {"scale": scale, "traction_model": traction_model}
    for preset in PRESETS:
        hits, arrivals, drift = [], [], []
        for scene in ("clutter", "paper"):
            env = gym.make(
                "DiffDriveNav-v0", scene=scene, preset=preset, traction_model=traction_model
            )
            for seed in seeds:
                obs, _ = env.reset(seed=seed)
                controller, done = GoToGoal(), False
                while not done:
                    action, _ = controller.predict(obs)
                    obs, _, terminated, truncated, info = env.step(np.clip(action * scale, -1, 1))
                    done = terminated or truncated
                    if "arrival" in info:
                        drift.append(info["arrival"]["drift_m"])
                hits.append(info["goals_hit"])
                arrivals.append(info["goal_index"])
        out[preset] = {
            "goals_hit": round(float(np.mean(hits)), 3),
            "arrivals": round(float(np.mean(arrivals)), 3),
            "drift_m": round(float(np.mean(drift)), 4),
        }
    return out


def _gain(runs: list[tuple[int, list[int], list[int]]]) -> list[float]:
    """The mean change of goals hit per episode over ``runs`` (seed, goals at the start, goals
    now: the same episodes, clutter's seeds then paper's) and its 95 % bootstrap interval,
    stratified by seed and scene."""
    diffs, strata = [], []
    for seed, start, now in runs:
        diff = np.subtract(now, start).tolist()
        half = len(diff) // 2
        diffs += diff
        strata += [(seed, "clutter")] * half + [(seed, "paper")] * half
    low, high = bootstrap_ci(np.asarray(diffs, float), strata=strata)
    return [round(float(np.mean(diffs)), 3), round(low, 3), round(high, 3)]


def paired_gain(start: dict[str, list[int]], now: dict[str, list[int]]) -> dict[str, list]:
    """Per robot type, the mean change of goals hit per episode from ``start``'s evaluation to
    ``now``'s (the same episodes: paired) and its 95 % bootstrap interval, stratified by
    scene."""
    return {preset: _gain([(0, start[preset], hits)]) for preset, hits in now.items()}


def _read_rows(paths: list[str]) -> dict[tuple[str, int], list[dict]]:
    """The rows of ``paths`` (this command's output) by run: (experiment, seed)."""
    runs: dict[tuple[str, int], list[dict]] = {}
    for path in paths:
        try:
            lines = list(enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1))
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a text file (rows of this command's output)") from None
        if not any(line.startswith("{") for _, line in lines):
            raise ValueError(f"{path}: no experiment rows (lines of this command's JSON output)")
        for number, line in lines:
            if not line.startswith("{"):
                continue
            where = f"{path}, line {number}"
            try:
                row = json.loads(line)
                key = (row["experiment"], row["seed"])
                steps, hits = row["steps"], row["hits"]
                counts = {len(hits[preset]) for preset in PRESETS}
            except (json.JSONDecodeError, KeyError, TypeError) as e:
                raise ValueError(f"{where}: not a row of an experiment ({e!r})") from None
            if len(counts) != 1 or counts.pop() % 2:
                raise ValueError(
                    f"{where}: each robot type needs the same, even number of episodes "
                    "(clutter's seeds, then paper's)"
                )
            if (steps == 0) == (key in runs):
                problem = "a second run" if steps == 0 else "a run without its step 0"
                raise ValueError(f"{where}: {problem} of {key[0]} with seed {key[1]}")
            runs.setdefault(key, []).append(row)
    return runs


def pool(paths: list[str]) -> list[dict[str, Any]]:
    """Per experiment, the paired gain of its runs' last evaluation over their step 0, pooled
    over the training seeds of the runs whose rows ``paths`` hold (this command's output, one
    file or many): each seed's episodes against its own start. The 95 % bootstrap interval is
    stratified by seed and scene, so it is over these runs' episodes, given their clones.

    Raises:
        ValueError: a line that is not a row, a run without its step 0 or given twice, or an
            experiment whose runs end at different steps, have no evaluation after step 0 or
            ran on different physics (a row without ``traction_model`` ran on the pivot model).
    """
    runs = _read_rows(paths)
    out = []
    for name in sorted({e for e, _ in runs}, key=lambda e: (len(e), e)):  # E9 before E12
        seeds = sorted(s for e, s in runs if e == name)
        ends = sorted({runs[name, s][-1]["steps"] for s in seeds})
        if ends[0] == 0 or len(ends) > 1:
            raise ValueError(
                f"the runs of {name} (seeds {seeds}) end at steps {ends}: pool runs that "
                "finished the same steps"
            )
        physics = sorted({runs[name, s][0].get("traction_model", "pivot") for s in seeds})
        if len(physics) > 1:
            raise ValueError(
                f"the runs of {name} (seeds {seeds}) ran on traction models {physics}: pool "
                "runs of one physics"
            )
        pooled: dict[str, Any] = {
            "experiment": name,
            "traction_model": physics[0],
            "seeds": seeds,
            "steps": ends[0],
        }
        for preset in PRESETS:
            pooled[preset] = _gain(
                [
                    (s, runs[name, s][0]["hits"][preset], runs[name, s][-1]["hits"][preset])
                    for s in seeds
                ]
            )
        pooled["episodes"] = sum(len(runs[name, s][0]["hits"][PRESETS[0]]) for s in seeds)
        out.append(pooled)
    return out


def _train_return(model: Any) -> float | None:
    """The mean return of SB3's last 100 training episodes (None before one ends)."""
    returns = [e["r"] for e in model.ep_info_buffer or ()]  # None before the first learn
    return round(float(np.mean(returns)), 1) if returns else None


def _policy_std(model: Any) -> list[float]:
    """The exploration's standard deviation of each wheel command (SB3's state-independent
    log std, learned by PPO)."""
    return [round(float(v), 4) for v in model.policy.log_std.exp().tolist()]


def run(
    name: str,
    steps: int,
    eval_every: int,
    eval_seeds: int,
    seed: int,
    traction_model: str = "split",
) -> list[dict]:
    """Train experiment ``name`` on the physics of ``traction_model``; its goals hit after
    every ``eval_every`` steps."""
    exp = EXPERIMENTS[name]
    model, venv = build(exp, seed, traction_model)
    if exp.critic_rollouts:
        policy = model.policy
        actor = [
            policy.log_std,
            *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(),
        ]
        for parameter in actor:
            parameter.requires_grad_(False)
        model.learn(exp.critic_rollouts * exp.rollout, reset_num_timesteps=False)
        for parameter in actor:
            parameter.requires_grad_(True)
    start, done, first = time.perf_counter(), 0, model.num_timesteps
    row = {
        "experiment": name,
        "seed": seed,
        "traction_model": traction_model,
        "steps": 0,
        **goals_hit(model, venv, eval_seeds, traction_model),
    }
    row["wall_s"] = 0
    row["train_return"] = _train_return(model)  # the critic's rollouts: the starting policy's
    row["policy_std"] = _policy_std(model)
    print(json.dumps(row), flush=True)
    history = [row]
    while done < steps:
        chunk = min(eval_every, steps - done)
        model.learn(chunk, reset_num_timesteps=False)
        done += chunk
        row = {"experiment": name, "seed": seed, "traction_model": traction_model, "steps": done}
        row.update(goals_hit(model, venv, eval_seeds, traction_model))
        row["rl_timesteps"] = model.num_timesteps - first  # each chunk ran in whole rollouts
        row["train_return"] = _train_return(model)
        row["policy_std"] = _policy_std(model)
        row["gain"] = paired_gain(history[0]["hits"], row["hits"])
        row["wall_s"] = round(time.perf_counter() - start)
        print(json.dumps(row), flush=True)
        history.append(row)
    return history


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.nav_experiments",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("experiments", nargs="*", metavar="EXPERIMENT", help="E1 to E21")
    parser.add_argument("--reward-terms", action="store_true", help="the reward terms' table")
    parser.add_argument(
        "--speed-drift",
        action="store_true",
        help="GoToGoal driven faster and slower: goals hit and the odometry's error at arrivals",
    )
    parser.add_argument(
        "--pool", nargs="+", metavar="ROWS", help="pool the gains of saved rows over the seeds"
    )
    parser.add_argument("--steps", type=positive_int, default=300_000, help="after the critic's")
    parser.add_argument("--eval-every", type=positive_int, default=150_000)
    parser.add_argument("--eval-seeds", type=positive_int, default=6, help="episodes per scene")
    parser.add_argument("--seed", type=int, default=0, help="the training seed")
    parser.add_argument(
        "--traction-model",
        choices=list(TRACTION_MODELS),
        default="split",
        help="the physics of every env (the guide's figures: pivot)",
    )
    args = parser.parse_args(argv)
    if args.pool:
        if args.experiments or args.reward_terms or args.speed_drift:
            parser.error(
                "--pool reads saved rows: name no experiments, no --reward-terms, no --speed-drift"
            )
        try:
            pooled = pool(args.pool)
        except (OSError, ValueError) as e:
            parser.error(str(e))
        for row in pooled:
            print(json.dumps(row), flush=True)
        return
    if args.reward_terms:
        for policy in ("gotogoal", "initial"):
            for scene in ("clutter", "paper"):
                row = reward_terms(policy, scene, traction_model=args.traction_model)
                print(json.dumps(row), flush=True)
    if args.speed_drift:
        for scale in SPEED_SCALES:
            print(json.dumps(speed_drift(scale, traction_model=args.traction_model)), flush=True)
    elif not args.reward_terms and not args.experiments:
        parser.error("name experiments (E1-E21), --reward-terms or --speed-drift")
    unknown = sorted(set(args.experiments) - set(EXPERIMENTS))
    if unknown:
        parser.error(f"unknown experiments {', '.join(unknown)}; allowed: {', '.join(EXPERIMENTS)}")
    import torch

    torch.set_num_threads(1)  # small networks: threads slow them down
    for name in args.experiments:
        run(name, args.steps, args.eval_every, args.eval_seeds, args.seed, args.traction_model)


if __name__ == "__main__":
    main()

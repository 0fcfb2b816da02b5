"""Train the PPO baseline with RLlib (new API stack) on a Ray cluster, export it for numpy.

    diffdrive-train --backend rllib --env-runners 2 --timesteps 200000 --out runs/rllib
    diffdrive-train --backend rllib --address auto --env-runners 8 ...   (join a running cluster)

The env runners (Ray actors, one CPU each) sample DiffDrive-v0 wherever the cluster has CPUs;
the learner updates the policy in this process. Training runs in whole train batches
(``--train-batch`` steps, split over the env runners), so the step count is rounded up to a
multiple of the batch. The final policy is exported (RLlib's episode returns are those of the
stochastic training policy; they are logged per iteration, not used to pick a model). Written
into OUT:

  policy.npz     the deterministic actor for numpy (baselines.ppo.NumpyPolicy), ranked by
                 diffdrive-bench --controller like the SB3 policy
  policy.json    its record: command, steps, seed, wall time, configuration, the episode return
                 of every iteration, benchmark scores of the exported policy, versions
  checkpoint/    the RLlib algorithm checkpoint: load_algorithm(OUT/checkpoint) resumes it (it
                 registers the env creator that Algorithm.from_checkpoint needs first)

Needs the rllib extra, in its own environment since ray[rllib] 2.60 pins gymnasium 1.2.2:
python -m venv .venv-rllib && .venv-rllib/bin/pip install torch==2.13.0 -e ".[rllib]".
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from diffdrive_env.cli_types import non_negative_int, positive_int
from diffdrive_env.config import check_traction_model

INSTALL = (
    'pip install torch==2.13.0 -e ".[rllib]" in its own venv (ray[rllib] pins gymnasium 1.2.2)'
)
ENV_NAME = "diffdrive-rllib"  # the name the env creator is registered under with Ray Tune
MODULE_ID = "default_policy"


@dataclass(frozen=True)
class RLlibConfig:
    """Every hyperparameter of an RLlib run, named as in the SB3 trainer where they match."""

    # Scene of each environment, cycled over env runners x envs per runner (as SB3's 4 envs).
    scenes: tuple[str, ...] = ("clutter", "clutter", "clutter", "paper")
    env_runners: int = 2
    envs_per_runner: int = 2
    train_batch: int = 4000  # transitions per update, summed over all env runners
    minibatch: int = 256
    epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    # SB3 clips the gradient norm at 0.5 and neither clips the value loss nor adds a KL
    # penalty; RLlib's defaults differ (vf_clip_param 10 would clip the value loss of most
    # samples here, where returns reach hundreds), so the SB3 choices are set explicitly.
    grad_clip: float = 0.5
    # Each env runner steps its envs as native batched envs (diffdrive_env.vector, one per run
    # of equal scenes) instead of Gymnasium's SyncVectorEnv of single envs; same scenes.
    batched: bool = False
    net_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    extra: dict[str, Any] = field(default_factory=dict)  # more PPOConfig.training() keywords
    traction_model: str = "split"  # the physics of every env (SimConfig.traction_model)

    def __post_init__(self) -> None:
        check_traction_model(self.traction_model)

    def iterations(self, timesteps: int) -> int:
        """Training iterations (whole train batches) that cover ``timesteps``."""
        return max(1, math.ceil(timesteps / self.train_batch))


# RLlib 2.60's messages on every run that say nothing about this one: logger name -> the start of
# the message (each filter drops those messages only; everything else of the logger passes).
QUIET = {
    # PPO on the new API stack is what this trainer asks for
    "ray.rllib.algorithms.algorithm_config": "You are running PPO on the new API stack!",
    # RLlib's own default RLModule still builds its config the deprecated way (in the driver
    # and in every env runner)
    "ray._common.deprecation": "DeprecationWarning: `RLModule(config=[RLModuleConfig object])`",
    # the system monitor of a Trainable, for GPUs this trainer does not use
    "ray.tune.utils.util": "Install gputil for GPU system monitoring.",
    # advice for Tune sweeps (reuse_actors), printed when a single run's set-up took > 10 s
    "ray.tune.trainable.trainable": "Trainable.setup took ",
}


class _DropStart:
    """A logging filter that drops the records whose message starts with ``start``."""

    def __init__(self, start: str):
        self.start = start

    def filter(self, record: Any) -> bool:
        return not record.getMessage().startswith(self.start)


def quiet_rllib() -> None:
    """Install the QUIET filters in this process (the driver, an env runner); idempotent."""
    import logging

    for name, start in QUIET.items():
        logger = logging.getLogger(name)
        if not any(isinstance(f, _DropStart) and f.start == start for f in logger.filters):
            logger.addFilter(_DropStart(start))


# -- the environment, as each env runner builds it ----------------------------------------------

_ENVS_MADE = itertools.count()  # per process: which env of this runner is being built


class _SeedOffset(gym.Wrapper):
    """Distinct reset seeds over runners: RLlib seeds runner w's vector env with seed + w, its
    env i then resets with seed + w + i, which collides across runners (runner 1's env 1 is
    runner 2's env 0). Adding w x (n - 1) makes env i of runner w reset with seed + w x n + i."""

    def __init__(self, env: gym.Env, offset: int):
        super().__init__(env)
        self.offset = offset

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.env.reset(seed=None if seed is None else seed + self.offset, options=options)


class _VectorSeedOffset(gym.vector.VectorWrapper):
    """_SeedOffset for a whole batched env: its env i resets with seed + offset + i."""

    def __init__(self, env: gym.vector.VectorEnv, offset: int):
        super().__init__(env)
        self.offset = offset

    def reset(self, *, seed: Any = None, options: dict | None = None):
        if isinstance(seed, int):
            seed = seed + self.offset
        return self.env.reset(seed=seed, options=options)


class ConcatVectorEnv(gym.vector.VectorEnv):
    """Vector envs (NEXT_STEP autoreset, RLlib's) of the same spaces side by side as one: env
    ``i`` of the whole is env ``i - lo`` of the part that holds it. ``reset(seed=s)`` resets
    env ``i`` with ``s + i`` (each part with ``s`` plus its first index);
    ``options["reset_mask"]`` is split over the parts, other options go to every part. Infos
    are merged env by env (masks kept)."""

    def __init__(self, parts: list[gym.vector.VectorEnv]):
        if not parts:
            raise ValueError("ConcatVectorEnv needs at least one vector env")
        first = parts[0]
        for part in parts[1:]:
            same = (part.single_observation_space, part.single_action_space) == (
                first.single_observation_space,
                first.single_action_space,
            )
            if not same or part.metadata.get("autoreset_mode") != first.metadata.get(
                "autoreset_mode"
            ):
                raise ValueError("ConcatVectorEnv: parts must share spaces and autoreset_mode")
        if first.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP) != AutoresetMode.NEXT_STEP:
            # RLlib's mode; the others' final_obs/final_info would need merging too
            raise ValueError("ConcatVectorEnv: parts must be in autoreset_mode NEXT_STEP")
        self.parts = list(parts)
        self.bounds = np.cumsum([0] + [part.num_envs for part in parts]).tolist()
        self.num_envs = self.bounds[-1]
        self.metadata = dict(first.metadata)
        self.single_observation_space = first.single_observation_space
        self.single_action_space = first.single_action_space
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    def _merge(self, infos: list[dict]) -> dict:
        from diffdrive_env.envs.core import env_info

        merged: dict = {}
        for k, info in enumerate(infos):
            for i in range(self.parts[k].num_envs):
                merged = self._add_info(merged, env_info(info, i), self.bounds[k] + i)
        return merged

    def reset(self, *, seed: Any = None, options: dict | None = None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        obs, infos = [], []
        for k, part in enumerate(self.parts):
            lo, hi = self.bounds[k], self.bounds[k + 1]
            if isinstance(seed, (int, np.integer)):
                part_seed: Any = int(seed) + lo
            else:
                part_seed = None if seed is None else list(seed[lo:hi])
            part_options = dict(options)
            if mask is not None:
                part_options["reset_mask"] = np.asarray(mask[lo:hi], dtype=bool)
            o, info = part.reset(seed=part_seed, options=part_options or None)
            obs.append(o)
            infos.append(info)
        return np.concatenate(obs), self._merge(infos)

    def step(self, actions):
        actions = np.asarray(actions)
        results = [
            part.step(actions[self.bounds[k] : self.bounds[k + 1]])
            for k, part in enumerate(self.parts)
        ]
        obs, reward, terminated, truncated, infos = zip(*results)
        return (
            np.concatenate(obs),
            np.concatenate(reward),
            np.concatenate(terminated),
            np.concatenate(truncated),
            self._merge(list(infos)),
        )

    def close_extras(self, **kwargs):
        # getattr: gymnasium 1.2's VectorEnv.__del__ closes an env whose __init__ raised
        for part in getattr(self, "parts", ()):
            part.close()


def runner_scenes(scenes: tuple[str, ...] | list[str], worker: int, per_runner: int) -> list[str]:
    """The scene of each env of env runner ``worker`` (0: the driver's local runner): env k of
    runner w is env (w - 1) x n + k of the whole cycle, as the SB3 trainer assigns them."""
    first = max(worker - 1, 0) * per_runner
    return [scenes[(first + k) % len(scenes)] for k in range(per_runner)]


def make_env(ctx: dict) -> gym.Env | gym.vector.VectorEnv:
    """RLlib's env creator: one DiffDrive env; ``ctx`` (RLlib's EnvContext) carries the env
    id, the scenes and presets to cycle through and the envs per runner (see train_config).

    With ``gym_env_vectorize_mode="vector_entry_point"`` RLlib asks for a whole vector env
    (``ctx["num_envs"]``): runner w's envs get the scenes of the cycle that the single envs
    would (runner_scenes), each run of one scene as a native batched env (the paper room from
    random starts), the runs side by side in one ConcatVectorEnv."""
    import diffdrive_env  # noqa: F401  (registers the ids in this env runner's process)
    from baselines.train_common import RandomStartPose

    quiet_rllib()  # the env runner builds its RLModule after its env
    worker = int(getattr(ctx, "worker_index", 0) or 0)
    if "num_envs" in ctx:
        num_envs = int(ctx["num_envs"])
        scenes = runner_scenes(ctx["scenes"], worker, num_envs)
        parts = [
            gym.make_vec(
                ctx["env_id"],
                num_envs=len(list(run)),
                vectorization_mode="vector_entry_point",
                scene=scene,
                preset=ctx["presets"][0],
                random_start=scene == "paper",
                traction_model=ctx.get("traction_model", "split"),
            )
            for scene, run in itertools.groupby(scenes)
        ]
        venv = parts[0] if len(parts) == 1 else ConcatVectorEnv(parts)
        return _VectorSeedOffset(venv, worker * (num_envs - 1))
    per_runner = int(ctx["envs_per_runner"])
    index = max(worker - 1, 0) * per_runner + next(_ENVS_MADE) % per_runner
    scene = ctx["scenes"][index % len(ctx["scenes"])]
    preset = ctx["presets"][index % len(ctx["presets"])]
    env = gym.make(
        ctx["env_id"], scene=scene, preset=preset, traction_model=ctx.get("traction_model", "split")
    )
    if scene == "paper":
        # As in SB3 training: the paper room from random start poses, not its fixed start.
        env = RandomStartPose(env)
    return _SeedOffset(env, worker * (per_runner - 1))


def scenes_trained(cfg: RLlibConfig) -> list[str]:
    """The scene of every training env, runner by runner, as make_env assigns them (the same
    with and without ``batched``)."""
    runners = range(1, cfg.env_runners + 1) if cfg.env_runners else [0]
    return [s for w in runners for s in runner_scenes(cfg.scenes, w, cfg.envs_per_runner)]


def train_config(cfg: RLlibConfig, seed: int, env_id: str = "DiffDrive-v0", presets=("default",)):
    """The RLlib ``PPOConfig`` (new API stack) for ``cfg``; seeds start at 1000 x seed."""
    from ray.rllib.algorithms.ppo import PPOConfig as RLlibPPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    from baselines.train_common import training_seed

    quiet_rllib()
    register_env(ENV_NAME, make_env)
    env_config = {
        "env_id": env_id,
        "scenes": list(cfg.scenes),
        "presets": list(presets),
        "envs_per_runner": cfg.envs_per_runner,
        "traction_model": cfg.traction_model,
    }
    return (
        RLlibPPOConfig()
        .environment(
            env=ENV_NAME,
            env_config=env_config,
            # The RLModule outputs actions in [-1, 1], unsquashed to the action space and
            # clipped there: the export folds that map into the last layer (export_module).
            normalize_actions=True,
            clip_actions=False,
        )
        .env_runners(
            num_env_runners=cfg.env_runners,
            num_envs_per_env_runner=cfg.envs_per_runner,
            num_cpus_per_env_runner=1,
            gym_env_vectorize_mode="vector_entry_point" if cfg.batched else "sync",
            # RLlib discards a sample that takes longer than this (default 60 s) and the
            # iteration then updates on nothing: on a loaded shared machine a train batch took
            # longer. A dead env runner is Ray's fault tolerance's business, not this timeout's.
            sample_timeout_s=600.0,
        )
        .training(
            train_batch_size_per_learner=cfg.train_batch,
            minibatch_size=cfg.minibatch,
            num_epochs=cfg.epochs,
            lr=cfg.learning_rate,
            gamma=cfg.gamma,
            lambda_=cfg.gae_lambda,
            clip_param=cfg.clip_range,
            entropy_coeff=cfg.ent_coef,
            use_kl_loss=False,
            vf_clip_param=float("inf"),
            grad_clip=cfg.grad_clip,
            grad_clip_by="global_norm",
            **cfg.extra,
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(cfg.net_arch),
                fcnet_activation=cfg.activation,
                head_fcnet_hiddens=[],
                vf_share_layers=False,
            )
        )
        .learners(num_learners=0)  # the learner runs in the driver (or the Tune trial)
        .debugging(seed=training_seed(seed))
    )


# -- export to the numpy format -----------------------------------------------------------------


def export_module(module: Any, action_space: gym.spaces.Box, path: str | Path | None = None):
    """The deterministic actor of RLlib's default PPO RLModule as a ``NumpyPolicy`` (saved to
    ``path`` if given).

    RLlib's deterministic action is the mean of the diagonal Gaussian (the first half of the pi
    head's output), unsquashed from [-1, 1] to the action space's bounds and clipped there. The
    actor encoder's MLP and the pi head become NumpyPolicy's layers, with the unsquash (affine)
    folded into the last one and the clip kept, so NumpyPolicy's action equals RLlib's."""
    import torch.nn as nn

    from baselines.ppo import NumpyPolicy

    encoder = module.encoder
    actor = getattr(encoder, "actor_encoder", None) or getattr(encoder, "encoder", None)
    if actor is None or not hasattr(actor, "net"):
        raise ValueError(f"cannot export {type(encoder).__name__}: not an MLP encoder")
    parts = [*actor.net.mlp, *module.pi.net.mlp]
    names = {nn.Tanh: "tanh", nn.ReLU: "relu"}
    linears = [m for m in parts if isinstance(m, nn.Linear)]
    others = [m for m in parts if not isinstance(m, nn.Linear)]
    kinds = {type(m) for m in others}
    # NumpyPolicy applies one activation after every layer but the last: the layout must be
    # Linear, act, Linear, act, ..., Linear with a single activation kind.
    layout_ok = (
        len(kinds) <= 1
        and kinds <= set(names)
        and len(parts) == 2 * len(linears) - 1
        and all(isinstance(m, nn.Linear) for m in parts[::2])
    )
    if not layout_ok:
        raise ValueError(
            "cannot export: NumpyPolicy runs Linear/activation/.../Linear MLPs with one "
            f"activation (Tanh or ReLU), got {[type(m).__name__ for m in parts]}"
        )
    activation = names[next(iter(kinds))] if kinds else "tanh"
    weights = [m.weight.detach().cpu().numpy().astype(np.float64) for m in linears]
    biases = [m.bias.detach().cpu().numpy().astype(np.float64) for m in linears]
    dim = int(np.prod(action_space.shape))
    if weights[-1].shape[0] not in (dim, 2 * dim):
        raise ValueError(f"pi head has {weights[-1].shape[0]} outputs for {dim} action values")
    # the mean: first half of [mean, log_std] (or all outputs with a free log_std)
    weights[-1], biases[-1] = weights[-1][:dim], biases[-1][:dim]
    low, high = action_space.low.astype(np.float64), action_space.high.astype(np.float64)
    scale, shift = (high - low) / 2.0, low + (high - low) / 2.0  # low + (a + 1)(high - low)/2
    weights[-1] = weights[-1] * scale[:, None]
    biases[-1] = biases[-1] * scale + shift
    if not (np.all(low == low.flat[0]) and np.all(high == high.flat[0])):
        raise ValueError("NumpyPolicy clips to one [low, high] for all action values")
    policy = NumpyPolicy(weights, biases, activation, float(low.flat[0]), float(high.flat[0]))
    if path is not None:
        policy.save(path)
    return policy


def rllib_deterministic_action(module: Any, action_space: gym.spaces.Box, obs: np.ndarray):
    """What RLlib sends to the env for ``obs`` when acting deterministically (for tests)."""
    import torch
    from ray.rllib.core.columns import Columns
    from ray.rllib.utils.spaces.space_utils import unsquash_action

    with torch.no_grad():
        out = module.forward_inference({Columns.OBS: torch.as_tensor(obs, dtype=torch.float32)})
        dist = module.get_inference_action_dist_cls().from_logits(out[Columns.ACTION_DIST_INPUTS])
        mean = dist.to_deterministic().sample().numpy()
    return np.stack([unsquash_action(a, action_space) for a in mean])


# -- the command line ---------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``diffdrive-train --backend rllib`` (ignored by the sb3 backend)."""
    cfg = RLlibConfig()
    group = parser.add_argument_group(
        "RLlib backend",
        "used by --backend rllib only (the sb3 backend ignores them); needs the rllib extra",
    )
    group.add_argument(
        "--env-runners",
        type=non_negative_int,
        default=cfg.env_runners,
        help="RLlib env runners (Ray actors, 1 CPU each) sampling in parallel over the cluster;"
        " 0 samples in this process",
    )
    group.add_argument(
        "--envs-per-runner",
        type=positive_int,
        default=cfg.envs_per_runner,
        help="environments each env runner steps as one vector env (batched inference)",
    )
    group.add_argument(
        "--batched",
        action="store_true",
        help="each env runner steps its envs as native batched envs (diffdrive_env.vector, one "
        "per scene among its envs; roam only; the same 3:1 clutter:paper scenes) instead of "
        "SyncVectorEnv of single envs",
    )
    group.add_argument(
        "--train-batch",
        type=positive_int,
        default=cfg.train_batch,
        help="transitions per PPO update, over all env runners; --timesteps rounds up to it",
    )
    group.add_argument(
        "--minibatch", type=positive_int, default=cfg.minibatch, help="SGD minibatch size"
    )
    group.add_argument(
        "--epochs", type=positive_int, default=cfg.epochs, help="SGD passes over each batch"
    )
    group.add_argument("--lr", type=float, default=cfg.learning_rate, help="learning rate")
    group.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join (auto, or HEAD_IP:6379 of `ray start --head`; default: "
        "RAY_ADDRESS if set); without one a local cluster of --num-cpus CPUs is started and "
        "stopped",
    )
    group.add_argument(
        "--num-cpus",
        type=positive_int,
        default=None,
        help="CPUs of the local cluster (without --address); default: one per env runner, so "
        "that a shared machine is not taken over",
    )


def missing_dependencies() -> str | None:
    """None if the rllib extra is importable, else a one-line reason."""
    missing = []
    for module in ("torch", "ray.rllib"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module.split(".")[0] + ("[rllib]" if "." in module else ""))
    if missing:
        return f"--backend rllib needs {', '.join(missing)} (the rllib extra): {INSTALL}"
    return None


def start_ray(address: str | None, num_cpus: int | None, needed: int) -> bool:
    """Connect to Ray: the session already open in this process, else ``address`` (or the
    RAY_ADDRESS environment variable, as Ray itself reads it), else a new local cluster of
    ``num_cpus`` CPUs without dashboard, started even when another cluster runs on this machine
    or left its address behind. True if this call opened the connection (the caller then shuts
    it down). Refuses a cluster with fewer CPUs than the env runners need, where RLlib would
    wait for them forever, and a head that does not answer or refuses this machine's token."""
    import ray

    from baselines.benchmark.ray_backend import ClusterError, check_reachable, check_token_setup

    opened = False
    if not ray.is_initialized():
        # Ray reports usage statistics over the network unless told not to: a training command
        # should not, unless the user opts in (RAY_USAGE_STATS_ENABLED=1).
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        address = address or os.environ.get("RAY_ADDRESS")
        try:
            if address == "auto":
                check_token_setup()
            elif address:
                check_reachable(address)
        except ClusterError as e:
            raise SystemExit(f"diffdrive-train: {e}") from None
        if address:
            ray.init(address=address)
            try:
                check_nodes()
            except SystemExit:
                ray.shutdown()
                raise
        else:
            # "local": a cluster of our own, never one found on this machine (ray.init would
            # join that one, and refuse num_cpus there).
            ray.init(address="local", num_cpus=num_cpus or max(needed, 1), include_dashboard=False)
        opened = True
    cpus = ray.cluster_resources().get("CPU", 0)
    if cpus < needed:
        if opened:
            ray.shutdown()
        raise SystemExit(
            f"the Ray cluster has {cpus:g} CPUs, the {needed} env runners need one each: "
            "fewer --env-runners, or more --num-cpus (a local cluster) or nodes"
        )
    return opened


NODE_MODULES = ("torch", "ray.rllib", "diffdrive_env", "baselines")  # what an env runner imports


def _node_report() -> tuple[str, str | None, str | None]:
    """On a node: its address, the first of NODE_MODULES it cannot import (with the error),
    and its gymnasium version."""
    import importlib

    import ray

    ip = ray.util.get_node_ip_address()
    for module in NODE_MODULES:
        try:
            importlib.import_module(module)
        except Exception as e:  # noqa: BLE001 - any failure to import is the node's problem
            return ip, f"importing {module} fails there with {type(e).__name__}: {e}", None
    return ip, None, importlib.import_module("gymnasium").__version__


def check_nodes(timeout: float = 120.0) -> None:
    """Refuse, in one line, a joined cluster with a node whose Ray runs in an environment that
    cannot run env runners (no rllib extra, as a node started from the ``.[ray]`` venv: RLlib
    then fails 200 lines later with an IndexError) or that has another gymnasium than this
    driver. One zero-CPU probe task per live node."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    probe = ray.remote(num_cpus=0, max_retries=0)(_node_report)
    nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
    refs = [
        probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False)).remote()
        for n in nodes
    ]
    try:
        reports = ray.get(refs, timeout=timeout)
    except ray.exceptions.GetTimeoutError:
        raise SystemExit(
            f"diffdrive-train: the cluster's nodes did not answer a probe within {timeout:g} s"
        ) from None
    for ip, problem, gymnasium in reports:
        if problem is None and gymnasium != gym.__version__:
            problem = f"it has gymnasium {gymnasium}, this driver {gym.__version__}"
        if problem is not None:
            raise SystemExit(
                f"diffdrive-train: the Ray node at {ip} cannot run env runners: {problem}; "
                "start Ray on every node from the rllib venv (.venv-rllib/bin/ray start ...)"
            )


def _metric(result: dict, key: str) -> float | None:
    value = result.get("env_runners", {}).get(key)
    if value is None or not np.isfinite(value):
        return None  # e.g. no episode ended yet in this iteration
    return round(float(value), 3)


def train_until(algo: Any, planned: int, start: float) -> list[dict]:
    """Train ``algo`` until it has sampled ``planned`` env steps, printing a line per
    iteration; the iterations' records. An iteration whose sample timed out adds no steps;
    three of them in a row end the run with a message rather than looping forever."""
    from ray.rllib.utils.metrics import (
        EPISODE_LEN_MEAN,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
    )

    history: list[dict] = []
    empty = 0
    while not history or history[-1]["timesteps"] < planned:
        result = algo.train()
        row = {
            "iteration": len(history) + 1,
            "timesteps": int(result["env_runners"].get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)),
            "episode_return_mean": _metric(result, EPISODE_RETURN_MEAN),
            "episode_len_mean": _metric(result, EPISODE_LEN_MEAN),
            "wall_time_s": round(time.perf_counter() - start, 1),
        }
        previous = history[-1]["timesteps"] if history else 0
        empty = empty + 1 if row["timesteps"] == previous else 0
        if empty == 3:
            raise SystemExit(
                f"3 training iterations in a row sampled nothing (at {previous:,} steps): are "
                "the env runners alive and the cluster not overloaded?"
            )
        history.append(row)
        ret = row["episode_return_mean"]
        print(
            f"iteration {row['iteration']}: {row['timesteps']:,}/{planned:,} steps, "
            f"episode return mean {'-' if ret is None else f'{ret:.1f}'}, "
            f"{row['wall_time_s']:.0f} s",
            flush=True,
        )
    return history


def _rllib_config(args: argparse.Namespace, prog: str) -> RLlibConfig:
    """The run's RLlibConfig from the command line (exit 2 on a bad mix)."""
    cfg = replace(
        RLlibConfig(),
        env_runners=args.env_runners,
        envs_per_runner=args.envs_per_runner,
        train_batch=args.train_batch,
        minibatch=min(args.minibatch, args.train_batch),
        epochs=args.epochs,
        learning_rate=args.lr,
        batched=args.batched,
        traction_model=args.traction_model,
    )
    if cfg.batched and args.task != "roam":
        print(f"{prog}: --batched is for --task roam (the RLlib nav set-up runs single envs)")
        raise SystemExit(2)
    from baselines.train_common import check_training_seeds

    # env i of runner w (0 to env_runners) resets first with 1000 x seed + w x n + i
    envs = (cfg.env_runners + 1) * cfg.envs_per_runner
    try:
        check_training_seeds(args.seed, envs, "--env-runners x --envs-per-runner")
    except ValueError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return cfg


def _train_on_cluster(cfg: RLlibConfig, args: argparse.Namespace, planned: int) -> tuple:
    """Train on the cluster (a local one started and stopped here without --address), export
    the final policy to OUT/policy.npz and checkpoint the algorithm to OUT/checkpoint:
    ``(actor, history, wall seconds, cluster resources)``."""
    import ray

    from baselines.train_common import NAV_PRESETS, POLICY, TASKS

    presets = NAV_PRESETS if args.task == "nav" else ("default",)
    opened = start_ray(args.address, args.num_cpus, needed=cfg.env_runners)
    with contextlib.ExitStack() as stack:
        if opened:
            stack.callback(ray.shutdown)  # stops the local cluster this run started (last)
        cluster = {k: ray.cluster_resources().get(k, 0) for k in ("CPU",)}
        cluster["nodes"] = len([n for n in ray.nodes() if n.get("Alive")])
        algo = train_config(cfg, args.seed, TASKS[args.task]["env_id"], presets).build_algo()
        stack.callback(algo.stop)  # ends the env runner actors, also after an error
        start = time.perf_counter()
        history = train_until(algo, planned, start)
        wall = time.perf_counter() - start
        module = algo.get_module(MODULE_ID)
        actor = export_module(module, module.action_space, args.out / POLICY)
        checkpoint = args.out / "checkpoint"
        if checkpoint.exists():
            shutil.rmtree(checkpoint)
        algo.save_to_path(checkpoint.resolve())
    return actor, history, wall, cluster


def run(args: argparse.Namespace, argv: list[str] | None, prog: str) -> None:
    """``diffdrive-train --backend rllib``: train, export, score, write the record."""
    cfg = _rllib_config(args, prog)
    missing = missing_dependencies()
    if missing:
        print(f"{prog}: {missing}", file=sys.stderr)
        raise SystemExit(2)
    import ray
    import torch

    from baselines.train_common import POLICY, RECORD, finish_run

    iterations = cfg.iterations(args.timesteps)
    planned = iterations * cfg.train_batch
    if planned != args.timesteps:
        print(
            f"training for {planned:,} steps: {args.timesteps:,} rounded up to whole train "
            f"batches of {cfg.train_batch:,} ({iterations} iterations)"
        )
    torch.set_num_threads(1)  # the learner shares the machine with the env runners
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(
            f"{prog}: error: --out {str(args.out)!r}: cannot create it ({e.strerror})",
            file=sys.stderr,
        )
        raise SystemExit(2) from None
    actor, history, wall, cluster = _train_on_cluster(cfg, args, planned)
    record = {
        "backend": "rllib",
        "timesteps": history[-1]["timesteps"],
        "timesteps_requested": args.timesteps,
        "seed": args.seed,
        "wall_time_s": round(wall, 1),
        "cluster": cluster,
        "config": asdict(cfg),
        "scenes_trained": scenes_trained(cfg),
        "exported": {"model": "final", "iteration": len(history)},
        "warm_start": None,
        "iterations": history,
        "versions": {
            "ray": ray.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
        },
    }
    out = args.out.as_posix()
    finish_run(
        args,
        argv,
        prog,
        actor,
        record,
        headline=f"trained {record['timesteps']:,} steps in {wall:.0f} s on {cluster}",
        files=[
            f"wrote {out}/{POLICY} (numpy policy), {out}/{RECORD} (its record), {out}/checkpoint"
            " (rllib_train.load_algorithm resumes it)"
        ],
    )


def load_algorithm(checkpoint: str | Path, address: str | None = None, num_cpus: int | None = None):
    """The RLlib algorithm saved in ``checkpoint`` (OUT/checkpoint of a run), ready to train on:
    ``algo = load_algorithm("runs/rllib/checkpoint"); algo.train()``.

    ``Algorithm.from_checkpoint`` alone fails in a fresh process ("Environment
    `diffdrive-rllib` doesn't exist"): the env creator must be registered with Ray Tune first
    (``register_env(ENV_NAME, make_env)``), which this does. Without an open Ray session it
    connects as the trainer does: to ``address`` (or RAY_ADDRESS), else a local cluster of
    ``num_cpus`` CPUs (default: the run's env runners, read from the checkpoint's config); the
    caller calls ``ray.shutdown()`` when done."""
    from ray.rllib.algorithms.algorithm import Algorithm
    from ray.tune.registry import register_env

    path = Path(checkpoint).resolve()
    if not path.is_dir():
        raise ValueError(f"checkpoint: {str(checkpoint)!r} is not a folder (OUT/checkpoint)")
    quiet_rllib()
    register_env(ENV_NAME, make_env)
    runners = _checkpoint_env_runners(path)
    if runners is None and num_cpus is None:
        raise ValueError(
            f"checkpoint {str(checkpoint)!r} has no policy.json beside it to read its env "
            "runners from: give num_cpus (one per env runner of the run) or an address"
        )
    runners = runners or 0
    start_ray(address, num_cpus or max(runners, 1), needed=runners)
    return Algorithm.from_checkpoint(str(path))


def _checkpoint_env_runners(path: Path) -> int | None:
    """The env runners of the run that wrote ``path``, from its record beside it
    (OUT/policy.json), or None without one."""
    record = path.parent / "policy.json"
    if not record.is_file():
        return None
    return int(json.loads(record.read_text())["config"]["env_runners"])

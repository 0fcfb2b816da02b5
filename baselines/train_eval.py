"""The trainer's periodic evaluation: the same episodes every time, all at once on the batched env.

Every evaluation of a run drives the policy (deterministic actions) through the same episodes:
episode ``k`` is seeded ``1000 x seed + 500 + k`` (``train_common.EVAL_OFFSET``), the episodes
spread evenly over the scenes (clutter, and the paper room from random start poses) and the
robot types of ``PPOConfig.eval_presets``. Two checkpoints are therefore compared on identical
episodes, and a change between evaluations is the policy's, not the draw's. All episodes run
side by side in one batched env per scene and robot type, with one forward pass of the policy for
all of them a step, which makes an evaluation of ten 1,000-step episodes take about as long as
a single episode on a single env.

The batched env equals ``gym.make`` episode for episode (``tests/sim/test_vector_env.py``), so an
episode's return here is the return of ``gym.make(env_id, scene=, preset=)`` reset with its seed
(the paper room with ``random_start=True``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.train_common import EVAL_OFFSET, WARM_START_OFFSET, training_seed

EVAL_SCENES = ("clutter", "paper")
# Episode k's seed is 1000 x seed + EVAL_OFFSET + k: below the warm start's seeds.
MAX_EVAL_EPISODES = WARM_START_OFFSET - EVAL_OFFSET


@dataclass(frozen=True)
class EvalGroup:
    """The evaluation episodes of one scene on one robot type: ``episodes`` of them, seeded
    ``first_seed``, ``first_seed + 1``, ..."""

    scene: str
    preset: str
    episodes: int
    first_seed: int


def evaluation_groups(presets: tuple[str, ...], episodes: int, seed: int) -> list[EvalGroup]:
    """``episodes`` spread over the scenes x ``presets`` (the first groups take one more when
    they do not divide evenly; a group without episodes is left out), with their seeds."""
    if not 1 <= episodes <= MAX_EVAL_EPISODES:
        raise ValueError(
            f"eval_episodes must be in [1, {MAX_EVAL_EPISODES}] (their seeds sit between the "
            f"run's training and warm-start seeds), got {episodes!r}"
        )
    cells = [(scene, preset) for preset in presets for scene in EVAL_SCENES]
    share, extra = divmod(episodes, len(cells))
    groups, first = [], training_seed(seed, EVAL_OFFSET)
    for j, (scene, preset) in enumerate(cells):
        n = share + (j < extra)
        if n:
            groups.append(EvalGroup(scene, preset, n, first))
            first += n
    return groups


@dataclass(frozen=True)
class EvalResult:
    """One evaluation: each episode's return and length, and goals hit (nav) or None."""

    returns: np.ndarray
    lengths: np.ndarray
    goals: np.ndarray | None

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))

    @property
    def mean_goals(self) -> float | None:
        return None if self.goals is None else float(np.mean(self.goals))


class FixedEpisodes:
    """The evaluation episodes of a run, ready to be driven by a policy again and again.

    ``run(predict)`` resets every episode with its seed, steps them all together until each has
    ended once (``predict`` maps observations (E, D) to actions (E, 2)), and returns the
    ``EvalResult`` in the groups' order.
    """

    def __init__(self, env_id: str, groups: list[EvalGroup], traction_model: str = "split"):
        self.groups = groups
        self.envs = [
            gym.make_vec(
                env_id,
                num_envs=g.episodes,
                vectorization_mode="vector_entry_point",
                scene=g.scene,
                preset=g.preset,
                random_start=g.scene == "paper",
                traction_model=traction_model,
            )
            for g in groups
        ]
        self.num_episodes = sum(g.episodes for g in groups)

    def run(self, predict: Callable[[np.ndarray], np.ndarray]) -> EvalResult:
        bounds = np.cumsum([0] + [g.episodes for g in self.groups])
        obs = np.concatenate(
            [env.reset(seed=g.first_seed)[0] for env, g in zip(self.envs, self.groups)]
        )
        E = self.num_episodes
        returns, lengths = np.zeros(E), np.zeros(E, dtype=np.int64)
        goals = None
        running = np.ones(E, dtype=bool)
        while running.any():
            actions = np.asarray(predict(obs), dtype=np.float32)
            parts = []
            for k, env in enumerate(self.envs):
                rows = slice(bounds[k], bounds[k + 1])
                o, r, term, trunc, info = env.step(actions[rows])
                live = running[rows]
                returns[rows] += np.where(live, r, 0.0)
                lengths[rows] += live
                ended = live & (term | trunc)
                if "goals_hit" in info:
                    if goals is None:
                        goals = np.zeros(E, dtype=np.int64)
                    goals[rows] = np.where(ended, info["goals_hit"], goals[rows])
                running[rows] = live & ~ended
                parts.append(o)
            obs = np.concatenate(parts)
        return EvalResult(returns, lengths, goals)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def evaluation_callback(
    cfg: Any, out: Any, episodes: FixedEpisodes, write: Callable[[str], None]
) -> Any:
    """The SB3 callback of a run's periodic evaluation (built here because stable-baselines3 is
    imported lazily): the model before training (step 0: the warm start's clone for nav), every
    ``cfg.eval_freq`` steps and the final model, each on ``episodes``; the best by
    ``cfg.select_by`` is saved as ``out/best_model.zip`` (the first best is kept), every result
    in ``out/eval/evaluations.npz`` (SB3's EvalCallback's keys, and ``goals`` for nav)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluation(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.evaluations_timesteps: list[int] = []
            self.evaluations_results: list[list[float]] = []
            self.evaluations_length: list[list[int]] = []
            self.evaluations_goals: list[float | None] = []
            self._goals: list[list[int]] = []
            self.best_key: tuple[float, float] | None = None
            self._every = max(cfg.eval_freq // cfg.num_envs, 1)
            self._updated = False  # an update since the last evaluation

        def evaluate(self) -> None:
            self._updated = False
            result = episodes.run(lambda obs: self.model.predict(obs, deterministic=True)[0])
            goals = result.mean_goals
            if cfg.select_by == "goals" and goals is None:
                raise ValueError(
                    'select_by="goals" needs evaluation envs that report goals_hit in info '
                    '(DiffDriveNav-v0); use select_by="return"'
                )
            self.evaluations_timesteps.append(int(self.model.num_timesteps))
            self.evaluations_results.append(result.returns.tolist())
            self.evaluations_length.append(result.lengths.tolist())
            self.evaluations_goals.append(goals)
            if result.goals is not None:
                self._goals.append(result.goals.tolist())
            key = (goals if cfg.select_by == "goals" else 0.0, result.mean_return)
            new_best = self.best_key is None or key > self.best_key
            if new_best:
                self.best_key = key
                self.model.save(out / "best_model.zip")
            self._save()
            hit = "" if goals is None else f", {goals:.2f} goals hit per episode"
            write(
                f"evaluation at step {self.model.num_timesteps:,}: mean return "
                f"{result.mean_return:.1f}{hit} over {episodes.num_episodes} episodes"
                + (", the best so far (best_model.zip)" if new_best else "")
            )

        def _save(self) -> None:
            (out / "eval").mkdir(parents=True, exist_ok=True)
            arrays = {
                "timesteps": np.array(self.evaluations_timesteps),
                "results": np.array(self.evaluations_results),
                "ep_lengths": np.array(self.evaluations_length),
            }
            if self._goals:
                arrays["goals"] = np.array(self._goals)
            np.savez(out / "eval" / "evaluations.npz", **arrays)

        def _on_training_start(self) -> None:
            self.evaluate()

        def _on_step(self) -> bool:
            if self.n_calls % self._every == 0:
                self.evaluate()
            return True

        def _on_rollout_end(self) -> None:  # SB3 updates the model next
            self._updated = True

        def _on_training_end(self) -> None:
            # Periodic evaluations run while a rollout is collected, before its update: the
            # final model has not been evaluated yet (even at the same step count).
            if self._updated:
                self.evaluate()

    return Evaluation()

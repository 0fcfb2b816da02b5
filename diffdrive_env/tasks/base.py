"""The task interface: rewards, termination, observation and info entries for N robots.

The split follows panda-gym's (``panda_gym/envs/core.py``): the robot and the world are the
env's, the task is an object of its own that the env calls at reset and at every step. Every
method works on arrays with one row per env, so ``DiffDriveEnv`` (one row) and
``DiffDriveVectorEnv`` (N rows) run the same task code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from diffdrive_env.config import EnvConfig, RewardConfig
from diffdrive_env.sim.scenes import Scene

ONE_ROW = np.zeros(1, dtype=np.intp)  # the rows argument of a task of one env: env 0


@dataclass(frozen=True)
class EpisodeStart:
    """What a task learns of an env's new episode, after its world is built."""

    pose: tuple[float, float, float]  # true start [x, y, theta] (theta wrapped)
    scene: Scene
    config: EnvConfig  # the episode's (a fleet robot's own), nominal radius and track inside
    rng: np.random.Generator  # the env's generator: a task draws from it, in a fixed order


@dataclass(frozen=True)
class GoalsView:
    """A navigation task's drawable state for one env (``Task.goals_view``)."""

    goals: np.ndarray  # (k, 2) [m]
    index: int  # the current goal (k after the last arrival)
    hits: dict[int, bool]  # goal index -> hit, for the goals arrived at
    arrival_tolerance: float  # [m]
    odometry_pose: tuple[float, float, float]  # where the robot's odometry puts it


@dataclass(frozen=True)
class StepInput:
    """One control period of every env, as the task sees it (arrays, one row per env)."""

    prev_pose: np.ndarray  # (N, 3) true pose before the period
    pose: np.ndarray  # (N, 3) true pose after it (theta wrapped)
    action: np.ndarray  # (N, 2) normalised commands, clipped to [-1, 1]
    collision: np.ndarray  # (N,) bool, contact during the period
    measured: np.ndarray  # (N, 2) measured wheel speeds [rad/s]
    t: np.ndarray  # (N,) simulated time at the end of the period [s]


class Task:
    """Base class of the tasks. Subclasses set the class attributes and implement the methods.

    Attributes:
        name: the task's name (``"roam"``, ``"nav"``).
        reward_terms: the named reward terms, in the order they are summed.
        reward_fields: the fields of ``RewardConfig`` the task reads; passing another one to
            ``make`` is refused (``check_overrides``), never silently ignored.
        obs_low, obs_high: bounds of the observation entries the task appends after the range
            readings and the wheel speeds (empty arrays for none).
    """

    name: ClassVar[str]
    reward_terms: ClassVar[tuple[str, ...]]
    reward_fields: ClassVar[tuple[str, ...]]
    obs_low: np.ndarray
    obs_high: np.ndarray

    def __init__(self, num_envs: int, config: EnvConfig):
        self.num_envs = num_envs
        self.reward: RewardConfig = config.reward

    @classmethod
    def check_overrides(cls, overrides: dict[str, Any], env_id: str) -> None:
        """``ValueError`` for a reward option the task does not read."""
        from dataclasses import fields

        unused = sorted(
            f.name
            for f in fields(RewardConfig)
            if f.name in overrides and f.name not in cls.reward_fields
        )
        if unused:
            raise ValueError(
                f"{', '.join(unused)}: not used by {env_id} (its {cls.name} task's rewards read "
                f"{', '.join(cls.reward_fields)}); drop {'them' if len(unused) > 1 else 'it'}"
            )

    @property
    def obs_size(self) -> int:
        return len(self.obs_low)

    def reset(self, i: int, start: EpisodeStart) -> None:
        """Start env ``i``'s new episode (draws, if any, from ``start.rng``)."""
        raise NotImplementedError

    def step(
        self, rows: np.ndarray, step: StepInput
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Advance the envs ``rows`` by one period. Returns the named reward terms ((N,) each),
        their sum in ``reward_terms`` order ((N,)) and whether each env terminates ((N,) bool);
        rows not stepped get zeros and False."""
        raise NotImplementedError

    def step_row(self, step: StepInput) -> tuple[dict[str, float], float, bool]:
        """``step`` for a task of one env (the single env's hot path): env 0's reward terms as
        floats (a fresh dict in ``reward_terms`` order), their sum and whether it terminates,
        the values of row 0 of ``step(rows=[0], step)``. Subclasses may do it without arrays."""
        terms, reward, terminated = self.step(ONE_ROW, step)
        rewards = {term: float(terms[term][0]) for term in self.reward_terms}
        return rewards, float(reward[0]), bool(terminated[0])

    def observe(self, rows: np.ndarray, out: np.ndarray) -> None:
        """Write the task's observation entries of the envs ``rows`` into ``out`` (len(rows),
        obs_size), in float64 (the env casts)."""

    def observe_row(self, obs: np.ndarray, start: int) -> None:
        """``observe`` for a task of one env: env 0's entries into ``obs[0, start:]`` (the (1, D)
        float32 observation), the same values cast once to float32."""
        extra = np.zeros((1, self.obs_size))
        self.observe(ONE_ROW, extra)
        obs[0, start:] = extra[0]

    def goals_view(self, i: int) -> GoalsView | None:
        """Env ``i``'s goals for a picture, or None for a task without goals."""
        return None

    def info(self, at_reset: np.ndarray) -> dict[str, Any]:
        """The task's entries of ``info`` for every env, in Gymnasium's vector format: arrays
        with one row per env; an entry that only some envs have (``at_reset`` ones, say) comes
        with its ``"_" + key`` mask. The single env takes row 0 (``diffdrive_env.envs.core``)."""
        return {}

    def info_of(self, i: int, at_reset: bool) -> dict[str, Any] | None:
        """Env ``i``'s entries of ``info`` as the single env reports them, built directly: the
        same keys, values and types as env ``i``'s part of ``info`` (``envs.core.env_info``),
        which the single env takes instead where this returns None (the default)."""
        return None

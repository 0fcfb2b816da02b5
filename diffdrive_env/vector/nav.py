"""DiffDriveNav-v0 batched: N robots visiting goals by dead reckoning, stepped together."""

from __future__ import annotations

from typing import Any

from gymnasium.vector import AutoresetMode

from diffdrive_env.config import EnvConfig
from diffdrive_env.tasks.nav import NavOptions, NavTask
from diffdrive_env.vector.env import DiffDriveVectorEnv


class DiffDriveNavVectorEnv(DiffDriveVectorEnv):
    """
    ## Description

    ``num_envs`` copies of ``DiffDriveNav-v0`` stepped together in one process, as
    ``DiffDriveVectorEnv`` does for ``DiffDrive-v0``: the same robots, world and navigation task
    (``diffdrive_env.tasks.NavTask``, the very code the single env runs), the same spaces
    (batched), keyword arguments and ``info`` keys (``arrival`` and ``goals`` with their ``_key``
    masks, present for the envs that have them on that step). Made by::

        gym.make_vec("DiffDriveNav-v0", num_envs=64, vectorization_mode="vector_entry_point",
                     preset="realistic")

    ``num_envs=1`` gives the same numbers as ``gym.make("DiffDriveNav-v0")`` with the same seed,
    bit for bit; env ``i`` of a batch does not depend on the others. Episodes end at the last
    arrival (terminated) or after ``max_episode_steps`` (1500, from the registration).

    ## Arguments

    Those of ``DiffDriveVectorEnv`` (``num_envs``, ``max_episode_steps``, ``autoreset_mode``,
    ``random_start``, ``scene`` (default ``"clutter"``), ``preset``, config overrides) and the
    navigation options of ``DiffDriveNav-v0``: ``goal_frame``, ``num_goals``,
    ``arrival_tolerance``, ``success_radius``, ``odometry_method``, ``hit_reward``,
    ``time_penalty``, ``progress_distance``, ``drift_penalty``, ``odometry_error_model`` (info adds
    ``odometry_covariance``, (N, 3, 3)).
    """

    reward_terms = NavTask.reward_terms
    env_id = "DiffDriveNav-v0"

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = 1500,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        scene: str = "clutter",
        preset: str = "default",
        random_start: bool = False,
        goal_frame: str = "odometry",
        num_goals: int = 5,
        arrival_tolerance: float = 0.2,
        success_radius: float = 0.3,
        odometry_method: str = "midpoint",
        hit_reward: float = 10.0,
        time_penalty: float = 0.01,
        progress_distance: str = "euclidean",
        drift_penalty: float = 0.0,
        odometry_error_model: Any = None,
        **overrides: Any,
    ):
        self.options = NavOptions(
            goal_frame=goal_frame,
            num_goals=num_goals,
            arrival_tolerance=arrival_tolerance,
            success_radius=success_radius,
            odometry_method=odometry_method,
            hit_reward=hit_reward,
            time_penalty=time_penalty,
            progress_distance=progress_distance,
            drift_penalty=drift_penalty,
            odometry_error_model=odometry_error_model,
        )
        super().__init__(
            num_envs=num_envs,
            max_episode_steps=max_episode_steps,
            autoreset_mode=autoreset_mode,
            render_mode=render_mode,
            scene=scene,
            preset=preset,
            random_start=random_start,
            **overrides,
        )

    def _make_task(self, config: EnvConfig, overrides: dict[str, Any]) -> NavTask:
        NavTask.check_overrides(overrides, self.env_id)
        return NavTask(self.num_envs, config, self.options)

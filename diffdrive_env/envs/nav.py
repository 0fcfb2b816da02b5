"""DiffDriveNav-v0: visit a sequence of goals by the robot's own dead reckoning."""

from __future__ import annotations

from typing import Any

import numpy as np

from diffdrive_env.config import EnvConfig
from diffdrive_env.envs.diffdrive import DiffDriveEnv
from diffdrive_env.tasks.nav import (
    GOAL_CLEARANCE,
    GOAL_FRAMES,
    GOAL_OBS_LIMIT,
    GOAL_SCALE,
    MIN_GOAL_SEPARATION,
    NavOptions,
    NavTask,
)

__all__ = [
    "GOAL_CLEARANCE",
    "GOAL_FRAMES",
    "GOAL_OBS_LIMIT",
    "GOAL_SCALE",
    "MIN_GOAL_SEPARATION",
    "DiffDriveNavEnv",
]


class DiffDriveNavEnv(DiffDriveEnv):
    """
    ## Description

    The robot of ``DiffDrive-v0`` visits a sequence of goals (``num_goals`` per episode, drawn in
    the free space reachable from the start, from the reset seed) **by its own dead reckoning**:
    the env integrates the measured wheel speeds with ``odometry_method`` and the robot's
    nominal wheel radius and track width, as a real robot's odometry would, and the goal in the
    observation is the current goal as that odometry sees it. The robot *arrives* when its
    deduced position comes within ``arrival_tolerance`` of the goal; the arrival is then judged
    by the true distance (a *hit* within ``success_radius``), and the next goal becomes current.
    With ``goal_frame="true"`` the observation and arrivals use the true pose instead (an
    oracle): the difference in hits measures what odometry costs.

    ## Action Space

    As ``DiffDrive-v0``: ``Box(-1, 1, (2,), float32)``, (left, right) wheel speed commands as a
    fraction of ``max_wheel_speed``.

    ## Observation Space

    ``Box(float32)`` of shape ``(num_rays + 4,)``:

    | Num     | Observation                                              | Min | Max |
    |---------|----------------------------------------------------------|-----|-----|
    | 0..n-1  | range reading / max_range, rays right to left            | 0   | 1   |
    | n, n+1  | measured left, right wheel speed / max_wheel_speed       | -1  | 1   |
    | n+2     | current goal ahead of the robot [m] / 6, by the odometry | -2  | 2   |
    | n+3     | current goal to the robot's left [m] / 6, by the odometry| -2  | 2   |

    After the last goal the goal entries are 0.

    ## Rewards

    Computed from the **true** pose, so that a policy cannot profit from fooling its own
    odometry (wheels spinning against a wall move the deduced pose, not the true one):
    ``progress`` (10 x metres of true distance gained on the current goal: straight-line, or
    along the shortest path around the obstacles with ``progress_distance="geodesic"``), ``hit``
    (``+10`` when an arrival is a true hit), ``collision`` (``-collision_penalty`` per period in
    contact), ``time`` (``-0.01`` per period) and ``drift`` (``-drift_penalty`` x metres the
    odometry's position error grew; 0 by default). Terms are in ``info["rewards"]``.

    ## Starting State

    As ``DiffDrive-v0`` (``options={"start_pose": ...}`` or the scene's start); the odometry
    starts at the true start pose.

    ## Episode End

    Terminates after the arrival at the last goal; truncated after 1500 periods (75 s) by the
    registered ``TimeLimit``.

    ## Arguments

    >>> import gymnasium as gym
    >>> import diffdrive_env
    >>> env = gym.make("DiffDriveNav-v0", scene="paper")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, len(info["goals"])
    ((36,), 5)

    | Argument              | Default        | Meaning                                         |
    |-----------------------|----------------|-------------------------------------------------|
    | ``scene``             | ``"clutter"``  | ``"paper"``, ``"clutter"`` or ``"empty"``       |
    | ``goal_frame``        | ``"odometry"`` | ``"odometry"`` or ``"true"`` (the oracle)       |
    | ``num_goals``         | ``5``          | goals per episode, 1 to 20                      |
    | ``arrival_tolerance`` | ``0.2``        | [m] deduced distance that counts as arrived     |
    | ``success_radius``    | ``0.3``        | [m] true distance at arrival that is a hit      |
    | ``odometry_method``   | ``"midpoint"`` | integrator: paper, euler, midpoint or exact     |
    | ``odometry_error_model`` | ``None``    | error model: info adds the odometry's covariance |
    | ``progress_distance`` | ``"euclidean"`` | the progress term's distance: or ``"geodesic"`` |
    | ``drift_penalty``     | ``0.0``        | per metre the odometry's position error grows   |
    | ``preset``, ``robot``, overrides | | as ``DiffDrive-v0`` (``preset="realistic"``...) |

    ## Info

    Everything ``DiffDrive-v0`` reports, and ``odometry_pose`` (the deduced [x, y, theta]),
    ``goal`` (the current goal [x, y] in the world frame; the last one after the end),
    ``goal_relative`` ([forward, left] in metres from the pose the observation uses),
    ``goal_index``, ``goals_hit``; at reset ``goals`` (all of them, (num_goals, 2)); on a step
    with an arrival ``arrival`` = {``goal``, ``hit``, ``miss_m`` (true distance),
    ``drift_m`` (odometry's position error), ``t``}.
    With ``odometry_error_model`` (a ``deduction.covariance.WheelErrorModel`` or a name in
    ``ERROR_MODELS`` such as ``"default"``), ``odometry_covariance``: the (3, 3) covariance of
    ``odometry_pose`` propagated by ``deduction.covariance`` (zero at reset).

    ## Version History

    * v0: initial release.
    """

    reward_terms = NavTask.reward_terms
    env_id = "DiffDriveNav-v0"

    def __init__(
        self,
        render_mode: str | None = None,
        scene: str = "clutter",
        preset: str = "default",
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
        task_args = {
            name: getattr(self.options, name) for name in self.options.__dataclass_fields__
        }
        self._setup(render_mode, scene, preset, overrides, task_args)

    def _make_task(self, config: EnvConfig, overrides: dict[str, Any]) -> NavTask:
        NavTask.check_overrides(overrides, self.env_id)
        return NavTask(1, config, self.options)

    # -- the task's state, for this env's one robot --------------------------------------------
    goal_frame = property(lambda self: self.options.goal_frame)
    num_goals = property(lambda self: self.options.num_goals)
    arrival_tolerance = property(lambda self: self.options.arrival_tolerance)
    success_radius = property(lambda self: self.options.success_radius)
    odometry_method = property(lambda self: self.options.odometry_method)

    @property
    def goals(self) -> np.ndarray:
        """This episode's goals [x, y], (num_goals, 2)."""
        return self.task.goals[0]

    @property
    def goal_index(self) -> int:
        """The current goal's index (num_goals after the last arrival)."""
        return int(self.task.goal_index[0])

    @property
    def arrivals(self) -> list[dict[str, Any]]:
        """This episode's arrivals so far (as ``info["arrival"]``)."""
        return self.task.arrivals[0]

    @property
    def odometry_pose(self) -> tuple[float, float, float]:
        """The robot's deduced pose [x, y, theta] (theta wrapped)."""
        return self.task.odometry_pose(0)

    def goal_relative(self) -> tuple[float, float]:
        """The current goal [forward, left] in metres from the pose the observation uses."""
        return self.task.goal_relative(0)

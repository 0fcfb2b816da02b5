"""The navigation task of ``DiffDriveNav-v0``: visit a sequence of goals by dead reckoning."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from deduction import pyhypot
from deduction.checks import integer, real_number
from deduction.covariance import error_model_of
from deduction.covariance_kernel import step_covariance
from deduction.integrator import pose_step
from deduction.kinematics import METHODS
from diffdrive_env.config import MAX_REWARD_WEIGHT, EnvConfig
from diffdrive_env.sim.distance_field import DistanceField
from diffdrive_env.sim.scenes import free_space_grid, reachable
from diffdrive_env.tasks.base import ONE_ROW, EpisodeStart, GoalsView, StepInput, Task

GOAL_FRAMES = ("odometry", "true")
PROGRESS_DISTANCES = ("euclidean", "geodesic")  # what the progress term measures to the goal
GOAL_SCALE = 6.0  # [m] goal coordinates in the observation are divided by this (the arena side)
GOAL_OBS_LIMIT = 2.0  # the scaled goal coordinates are clipped to [-2, 2]
MIN_GOAL_SEPARATION = 1.0  # [m] between consecutive goals (and from the start)
GOAL_CLEARANCE = 0.25  # [m] free space around the robot's bounding circle at a goal
MAX_GOALS = 20
_COLUMNS = 17  # of NavTask's per-env values (see NavTask._bind_views)


@dataclass(frozen=True)
class NavOptions:
    """The navigation task's own options (validated on construction; see ``DiffDriveNavEnv``)."""

    goal_frame: str = "odometry"  # "odometry" (the robot's dead reckoning) or "true" (oracle)
    num_goals: int = 5  # goals per episode, 1 to MAX_GOALS
    arrival_tolerance: float = 0.2  # [m] deduced distance that counts as arrived
    success_radius: float = 0.3  # [m] true distance at arrival that is a hit
    odometry_method: str = "midpoint"  # the robot's integrator: paper, euler, midpoint, exact
    hit_reward: float = 10.0  # [-] per arrival that is a hit
    time_penalty: float = 0.01  # [-] per control period
    # the progress term's distance to the goal: "euclidean" (straight) or "geodesic" (the
    # shortest path around the obstacles, diffdrive_env.sim.distance_field)
    progress_distance: str = "euclidean"
    # [-] per metre the odometry's position error grows (from the true pose; 0: no such term)
    drift_penalty: float = 0.0
    # deduction.covariance.WheelErrorModel (or a name in ERROR_MODELS): info adds the
    # odometry's covariance; None (the default) computes none
    odometry_error_model: Any = None

    def __post_init__(self) -> None:
        if self.odometry_error_model is not None:
            model = self.odometry_error_model
            try:
                model = error_model_of(model)
            except ValueError as e:
                raise ValueError(f"odometry_error_model: {e}") from None
            object.__setattr__(self, "odometry_error_model", model)
        if not isinstance(self.goal_frame, str) or self.goal_frame not in GOAL_FRAMES:
            raise ValueError(
                f"unknown goal_frame {self.goal_frame!r}; allowed: {list(GOAL_FRAMES)}"
            )
        if (
            not isinstance(self.progress_distance, str)
            or self.progress_distance not in PROGRESS_DISTANCES
        ):
            raise ValueError(
                f"unknown progress_distance {self.progress_distance!r}; allowed: "
                f"{list(PROGRESS_DISTANCES)}"
            )
        if not isinstance(self.odometry_method, str) or self.odometry_method not in METHODS:
            raise ValueError(
                f"unknown odometry_method {self.odometry_method!r}; allowed: {METHODS}"
            )
        object.__setattr__(self, "num_goals", integer(self.num_goals, "num_goals", 1, MAX_GOALS))
        for name in ("arrival_tolerance", "success_radius"):
            value = getattr(self, name)
            if not 0 < real_number(value, name, unit="m") <= 2:
                raise ValueError(f"{name} must be in (0, 2] m, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("hit_reward", "time_penalty", "drift_penalty"):
            value = real_number(getattr(self, name), name)
            if not 0 <= value <= MAX_REWARD_WEIGHT:
                raise ValueError(
                    f"{name} must be >= 0 and at most {MAX_REWARD_WEIGHT:g}, got {value!r}"
                )
            object.__setattr__(self, name, value)


class NavTask(Task):
    """
    ## Description

    Each env visits ``num_goals`` goals, drawn at reset in the free space reachable from the
    start, **by its own dead reckoning**: the task integrates the measured wheel speeds with
    ``odometry_method`` and the robot's nominal wheel radius and track width, as a real robot's
    odometry would. The robot *arrives* when the pose of ``goal_frame`` (the odometry's, or the
    true one for the oracle) comes within ``arrival_tolerance`` of the goal; the arrival is then
    judged by the true distance (a *hit* within ``success_radius``) and the next goal becomes
    current.

    ## Rewards

    From the **true** pose, so that a policy cannot profit from fooling its own odometry:
    ``progress`` (``progress_weight`` x metres of true distance gained on the current goal:
    straight-line, or with ``progress_distance="geodesic"`` along the shortest path around the
    obstacles, ``DistanceField``'s, for a disc of half the chassis' smaller side),
    ``hit`` (``hit_reward`` for an arrival that is a hit), ``collision``
    (``-collision_penalty`` per period in contact), ``time`` (``-time_penalty`` per period),
    ``drift`` (``-drift_penalty`` x metres the odometry's position error grew: 0 by default).

    ## Episode End

    Terminates after the arrival at the last goal, and on a collision with
    ``terminate_on_collision=True``.
    """

    name = "nav"
    reward_terms = ("progress", "hit", "collision", "time", "drift")
    reward_fields = ("progress_weight", "collision_penalty", "terminate_on_collision")

    def __init__(self, num_envs: int, config: EnvConfig, options: NavOptions):
        super().__init__(num_envs, config)
        self.options = options
        self.dt = config.sim.dt
        self.clearance = config.robot.bounding_radius + GOAL_CLEARANCE
        limit = np.full(2, GOAL_OBS_LIMIT)
        self.obs_low, self.obs_high = -limit, limit
        N, k = num_envs, options.num_goals
        self.goals = np.zeros((N, k, 2))
        self.goal_index = np.zeros(N, dtype=np.int64)
        self.hits = np.zeros(N, dtype=np.int64)
        self.arrivals: list[list[dict[str, Any]]] = [[] for _ in range(N)]
        # Each env's running values in one float64 array, one row per env (the compiled step
        # reads and writes it whole); named views of its columns:
        self._values = np.zeros((N, _COLUMNS))
        self._bind_views()
        # with progress_distance="geodesic" each env's free space and the current goal's field
        self._free_space: list[DistanceField | None] = [None] * N
        self._field: list[np.ndarray | None] = [None] * N
        self._arrived = np.zeros(N, dtype=bool)
        self._arriving = np.zeros(N, dtype=bool)  # the compiled step's arrivals to finish
        model = options.odometry_error_model
        self._params = None if model is None else model.as_array()
        self._cov = np.zeros((N, 5, 5))  # odometry error state (deduction.covariance)
        self._travel: list[tuple[float, float]] = [(0.0, 0.0)] * N  # last step's travels [m]
        rcfg = self.reward
        self._constants = np.array(
            [options.num_goals, options.time_penalty, rcfg.collision_penalty,
             rcfg.terminate_on_collision, options.drift_penalty, rcfg.progress_weight,
             options.arrival_tolerance, options.goal_frame == "odometry"], dtype=np.float64,
        )  # fmt: skip
        # The compiled step needs CPython's hypot compiled (deduction.pyhypot) and straight-line
        # progress; the geodesic field is read in Python, step by step.
        self._compiled = (
            _nav_rows is not _nav_rows_kernel
            and pyhypot.matches_python()
            and options.progress_distance == "euclidean"
        )
        self._row_out = np.zeros((len(self.reward_terms) + 1, 1))  # step_row's terms and sum
        self._row_terminated = np.zeros(1, dtype=bool)

    def _bind_views(self) -> None:
        values = self._values
        self._odometry = values[:, 0:3]  # the robot's deduced pose [x, y, theta]
        self._pose = values[:, 3:6]  # the true pose after the last step
        self._goal_xy = values[:, 6:8]  # the current goal
        self._goal_distance = values[:, 8]  # the progress term's distance at the last step
        self._drift = values[:, 9]  # [m] the odometry's position error after the last step
        self._relative = values[:, 10:12]  # goal_relative, cached
        self._odo_table = values[:, 12:16]  # wheel travel per rad/s l, r, 1/track, method
        self._true_distance = values[:, 16]  # at an arrival: the true distance to the goal

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()  # a copy's views of its own rows, not of the original's

    # -- reset ---------------------------------------------------------------------------------
    def reset(self, i: int, start: EpisodeStart) -> None:
        robot = start.config.robot
        self._pose[i] = start.pose
        self._odometry[i] = start.pose  # the robot's own odometry starts at the true pose
        k = robot.wheel_radius * self.dt  # wheel travel per rad/s, nominal
        method = METHODS.index(self.options.odometry_method)
        self._odo_table[i] = (k, k, 1.0 / robot.track_width, method)
        self._cov[i] = 0.0
        self._travel[i] = (0.0, 0.0)
        self._drift[i] = 0.0
        self.goals[i] = self._draw_goals(start)
        self.goal_index[i] = 0
        self._goal_xy[i] = self.goals[i, 0]
        self.hits[i] = 0
        self.arrivals[i] = []
        self._arrived[i] = False
        if self.options.progress_distance == "geodesic":
            cfg = start.config.robot
            half_width = min(cfg.chassis_width, cfg.chassis_length) / 2
            self._free_space[i] = DistanceField.of(start.scene.obstacles, half_width)
            self._field[i] = self._free_space[i].to(self._goal(i), self.clearance)
        self._goal_distance[i] = self._progress_distance(i, start.pose, fresh=True)
        self._relative[i] = self._goal_relative(i)

    def _draw_goals(self, start: EpisodeStart) -> np.ndarray:
        centres, free = free_space_grid(start.scene.obstacles, self.clearance)
        x, y, _ = start.pose
        flat = centres.reshape(-1, 2)
        # start from the free cell nearest the start (the start itself may be near a wall)
        distances = np.hypot(flat[:, 0] - x, flat[:, 1] - y)
        distances[~free.reshape(-1)] = np.inf
        start_cell = np.unravel_index(int(np.argmin(distances)), free.shape)
        cells = centres[reachable(free, start_cell)]
        goals, previous = [], np.array([x, y])
        for _ in range(self.options.num_goals):
            far = cells[np.hypot(*(cells - previous).T) >= MIN_GOAL_SEPARATION]
            pool = far if len(far) else cells
            previous = pool[start.rng.integers(len(pool))]
            goals.append(previous)
        return np.array(goals, dtype=np.float64)

    # -- geometry ------------------------------------------------------------------------------
    def odometry_pose(self, i: int) -> tuple[float, float, float]:
        """Env ``i``'s deduced pose [x, y, theta] (theta in (-pi, pi])."""
        x, y, theta = self._odometry[i].tolist()
        return x, y, theta

    def _observed_pose(self, i: int) -> tuple[float, float, float]:
        pose = self._odometry[i] if self.options.goal_frame == "odometry" else self._pose[i]
        x, y, theta = pose.tolist()
        return x, y, theta

    def _goal(self, i: int) -> tuple[float, float]:
        gx, gy = self._goal_xy[i].tolist()
        return gx, gy

    def current_goal(self, i: int) -> np.ndarray:
        """Env ``i``'s current goal [x, y] (the last one after the end)."""
        return self._goal_xy[i].copy()

    def _distance(self, i: int, pose: tuple[float, float, float]) -> float:
        gx, gy = self._goal(i)
        return math.hypot(gx - pose[0], gy - pose[1])  # CPython's hypot: the published bits

    def _progress_distance(
        self, i: int, pose: tuple[float, float, float], fresh: bool = False
    ) -> float:
        """The progress term's distance from ``pose`` to env ``i``'s current goal [m]. Where the
        geodesic field has none (a pocket the goal cannot reach), the last step's, so that the
        step earns nothing; for a goal just made current (``fresh``), the straight line."""
        if self._field[i] is None:
            return self._distance(i, pose)
        d = self._free_space[i].at(self._field[i], pose[0], pose[1])
        if math.isnan(d):
            return self._distance(i, pose) if fresh else float(self._goal_distance[i])
        return d

    def goal_relative(self, i: int) -> tuple[float, float]:
        """Env ``i``'s current goal [forward, left] in metres from the pose the observation uses."""
        fwd, left = self._relative[i].tolist()
        return fwd, left

    def _goal_relative(self, i: int) -> tuple[float, float]:
        x, y, th = self._observed_pose(i)
        gx, gy = self._goal(i)
        dx, dy = gx - x, gy - y
        c, s = math.cos(th), math.sin(th)
        return dx * c + dy * s, -dx * s + dy * c

    # -- step ----------------------------------------------------------------------------------
    def step(
        self, rows: np.ndarray, step: StepInput
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        N = self.num_envs
        out = np.zeros((len(self.reward_terms) + 1, N))  # the terms' rows, then their sum
        terminated = np.zeros(N, dtype=bool)
        self._step_rows(rows, step, out, terminated)
        return dict(zip(self.reward_terms, out)), out[-1], terminated

    def step_row(self, step: StepInput) -> tuple[dict[str, float], float, bool]:
        out, terminated = self._row_out, self._row_terminated  # every entry rewritten
        self._step_rows(ONE_ROW, step, out, terminated)
        progress, hit, collision, time, drift, total = out[:, 0].tolist()
        rewards = {  # in reward_terms order: the single env's info["rewards"] is this dict
            "progress": progress,
            "hit": hit,
            "collision": collision,
            "time": time,
            "drift": drift,
        }
        return rewards, total, bool(terminated[0])

    def _step_rows(
        self, rows: np.ndarray, step: StepInput, out: np.ndarray, terminated: np.ndarray
    ) -> None:
        """Advance the envs ``rows``: their reward terms into ``out``'s columns (then their sum,
        summed as the terms come: progress, hit, time, collision, drift), ``terminated``."""
        self._arrived[:] = False
        self._arrival_rows: dict[int, dict[str, Any]] = {}
        if not self._compiled:
            for i in rows.tolist():
                values, terminated[i] = self._step_one(i, step)
                self._relative[i] = self._goal_relative(i)
                for k, term in enumerate(self.reward_terms):
                    out[k, i] = values[term]
                out[-1, i] = _total(values)
            return
        if self._params is not None:
            for i in rows.tolist():
                self._propagate(i, tuple(step.measured[i].tolist()))
        arriving = self._arriving
        _nav_rows(
            rows, step.pose, step.measured, step.collision, self._values, self.goal_index,
            self._constants, out, terminated, arriving,
        )  # fmt: skip
        if arriving.any():  # an arrival: the hit, its record and the next goal, in Python
            for i in np.flatnonzero(arriving).tolist():
                pose = tuple(step.pose[i].tolist())
                out[1, i], last = self._arrive(i, pose, float(self._true_distance[i]), step)
                values = dict(zip(self.reward_terms, out[:, i].tolist()))
                out[-1, i] = _total(values)
                terminated[i] = terminated[i] or last
                self._relative[i] = self._goal_relative(i)
            arriving[:] = False

    def _step_one(self, i: int, step: StepInput) -> tuple[dict[str, float], bool]:
        """One env's period in Python: what ``_nav_rows`` compiles, with the geodesic field."""
        opts, rcfg = self.options, self.reward
        pose = tuple(step.pose[i].tolist())
        self._pose[i] = pose
        measured = tuple(step.measured[i].tolist())
        if self._params is not None:
            self._propagate(i, measured)
        k_l, k_r, inv_track, method = self._odo_table[i].tolist()
        odometry = pose_step(
            *self._odometry[i].tolist(), *measured, k_l, k_r, inv_track, int(method)
        )
        self._odometry[i] = odometry
        collision = bool(step.collision[i])
        rewards = {
            "progress": 0.0,
            "hit": 0.0,
            "collision": -rcfg.collision_penalty if collision else 0.0,
            "time": -opts.time_penalty,
            "drift": 0.0,
        }
        if opts.drift_penalty:
            drift = math.hypot(odometry[0] - pose[0], odometry[1] - pose[1])
            rewards["drift"] = -opts.drift_penalty * (drift - float(self._drift[i]))
            self._drift[i] = drift
        terminated = collision and rcfg.terminate_on_collision
        if self.goal_index[i] < opts.num_goals:
            true_now = self._distance(i, pose)
            now = true_now if self._field[i] is None else self._progress_distance(i, pose)
            rewards["progress"] = rcfg.progress_weight * (float(self._goal_distance[i]) - now)
            self._goal_distance[i] = now
            if self._distance(i, self._observed_pose(i)) < opts.arrival_tolerance:
                rewards["hit"], last = self._arrive(i, pose, true_now, step)
                terminated = terminated or last
        return rewards, terminated

    def _arrive(
        self, i: int, pose: tuple[float, float, float], true_now: float, step: StepInput
    ) -> tuple[float, bool]:
        """Env ``i`` arrived at its current goal (by the pose its goal frame uses): judge it by
        the ``true_now`` distance, record it, make the next goal current. Returns the hit term
        and whether that was the last goal."""
        opts = self.options
        hit = true_now < opts.success_radius
        self.hits[i] += hit
        ox, oy, _ = self.odometry_pose(i)
        arrival = {
            "goal": int(self.goal_index[i]),
            "hit": bool(hit),
            "miss_m": true_now,
            "drift_m": math.hypot(ox - pose[0], oy - pose[1]),
            "t": float(step.t[i]),
        }
        self.arrivals[i].append(arrival)
        self._arrival_rows[i] = arrival
        self._arrived[i] = True
        self.goal_index[i] += 1
        last = bool(self.goal_index[i] == opts.num_goals)
        if not last:
            self._goal_xy[i] = self.goals[i, self.goal_index[i]]
            if self._field[i] is not None:
                self._field[i] = self._free_space[i].to(self._goal(i), self.clearance)
            self._goal_distance[i] = self._progress_distance(i, pose, fresh=True)
        return (opts.hit_reward if hit else 0.0), last

    def _propagate(self, i: int, measured: tuple[float, float]) -> None:
        """One step of env ``i``'s odometry covariance, from the pose before the step."""
        k_l, k_r, inv_track, method = self._odo_table[i].tolist()
        d_l, d_r = measured[0] * k_l, measured[1] * k_r
        theta = self._odometry[i][2]
        args = (theta, d_l, d_r, *self._travel[i], inv_track, self._params, int(method))
        step_covariance(self._cov[i], *args)
        self._travel[i] = (d_l, d_r)

    # -- observation and info ------------------------------------------------------------------
    def observe(self, rows: np.ndarray, out: np.ndarray) -> None:
        limit = GOAL_OBS_LIMIT
        out[:] = np.minimum(np.maximum(self._relative[rows] / GOAL_SCALE, -limit), limit)
        out[self.goal_index[rows] >= self.options.num_goals] = 0.0  # after the last goal

    def observe_row(self, obs: np.ndarray, start: int) -> None:
        if self.goal_index[0] < self.options.num_goals:
            limit = GOAL_OBS_LIMIT
            fwd, left = self._relative[0].tolist()
            obs[0, start] = min(max(fwd / GOAL_SCALE, -limit), limit)  # one rounding to float32
            obs[0, start + 1] = min(max(left / GOAL_SCALE, -limit), limit)
        else:
            obs[0, start] = obs[0, start + 1] = 0.0

    def goals_view(self, i: int) -> GoalsView:
        return GoalsView(
            goals=self.goals[i].copy(),
            index=int(self.goal_index[i]),
            hits={a["goal"]: a["hit"] for a in self.arrivals[i]},
            arrival_tolerance=self.options.arrival_tolerance,
            odometry_pose=self.odometry_pose(i),
        )

    def info_of(self, i: int, at_reset: bool) -> dict[str, Any]:
        # env_info(self.info(mask), i), without the batch (the single env's hot path).
        info: dict[str, Any] = {
            "odometry_pose": self._odometry[i].copy(),
            "goal": self._goal_xy[i].copy(),
            "goal_relative": self._relative[i].copy(),
            "goal_index": int(self.goal_index[i]),
            "goals_hit": int(self.hits[i]),
        }
        if self._params is not None:
            info["odometry_covariance"] = self._cov[i, :3, :3].copy()
        if at_reset:
            info["goals"] = self.goals[i].copy()
        elif self._arrived[i]:
            info["arrival"] = dict(self._arrival_rows[i])
        return info

    def info(self, at_reset: np.ndarray) -> dict[str, Any]:
        N = self.num_envs
        info: dict[str, Any] = {
            "odometry_pose": self._odometry.copy(),
            "goal": self._goal_xy.copy(),
            "goal_relative": self._relative.copy(),
            "goal_index": self.goal_index.copy(),
            "goals_hit": self.hits.copy(),
        }
        if self._params is not None:
            info["odometry_covariance"] = self._cov[:, :3, :3].copy()
        if at_reset.any():
            info["goals"], info["_goals"] = self.goals.copy(), at_reset.copy()
        arrived = self._arrived & ~at_reset
        if arrived.any():
            rows = getattr(self, "_arrival_rows", {})
            arrival = {
                "goal": np.zeros(N, dtype=np.int64),
                "hit": np.zeros(N, dtype=bool),
                "miss_m": np.zeros(N),
                "drift_m": np.zeros(N),
                "t": np.zeros(N),
            }
            for i in np.flatnonzero(arrived).tolist():
                for key, value in rows[i].items():
                    arrival[key][i] = value
            for key in list(arrival):
                arrival["_" + key] = arrived.copy()
            info["arrival"], info["_arrival"] = arrival, arrived.copy()
        return info


def _total(values: dict[str, float]) -> float:
    """The reward: the terms summed as they come (progress, hit, time, collision, drift)."""
    total = values["progress"] + values["hit"] + values["time"] + values["collision"]
    total += values["drift"]
    return total


def _nav_rows_kernel(rows, pose, measured, collision, state, goal_index, constants, out,
                     terminated, arriving):  # fmt: skip  # pragma: no cover - compiled
    """``NavTask._step_one`` for the envs ``rows`` with straight-line progress, but the end of
    an arrival: ``arriving[i]`` is set with the true distance in ``state[i, 16]``, for Python
    to judge (``NavTask._arrive``) and to add the hit to the terms. ``state``: NavTask's
    per-env values (odometry 0:3, true pose 3:6, goal 6:8, progress distance 8, drift 9,
    goal-relative 10:12, odometry constants 12:16); ``out`` (6, N) the terms (progress, hit,
    collision, time, drift) and their sum; the distances are CPython's hypot
    (``deduction.pyhypot``)."""
    num_goals, time_penalty, collision_penalty = constants[0], constants[1], constants[2]
    stop_on_contact, drift_penalty, weight = constants[3] != 0.0, constants[4], constants[5]
    tolerance, odometry_frame = constants[6], constants[7] != 0.0
    for j in range(rows.shape[0]):
        i = rows[j]
        row = state[i]
        px, py, pth = pose[i, 0], pose[i, 1], pose[i, 2]
        row[3], row[4], row[5] = px, py, pth
        ox, oy, oth = pose_step(
            row[0], row[1], row[2], measured[i, 0], measured[i, 1], row[12], row[13], row[14],
            int(row[15]),
        )  # fmt: skip
        row[0], row[1], row[2] = ox, oy, oth
        contact = collision[i]
        progress = 0.0
        drift = 0.0
        if drift_penalty != 0.0:
            error = pyhypot.hypot(ox - px, oy - py)
            drift = -drift_penalty * (error - row[9])
            row[9] = error
        arriving[i] = False
        gx, gy = row[6], row[7]
        if goal_index[i] < num_goals:
            true_now = pyhypot.hypot(gx - px, gy - py)
            progress = weight * (row[8] - true_now)
            row[8] = true_now
            seen = pyhypot.hypot(gx - ox, gy - oy) if odometry_frame else true_now
            if seen < tolerance:
                arriving[i] = True
                row[16] = true_now
        hit, time = 0.0, -time_penalty
        contact_term = -collision_penalty if contact else 0.0
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = (
            progress, hit, contact_term, time, drift,
        )  # fmt: skip
        total = progress + hit + time + contact_term
        total += drift
        out[5, i] = total
        terminated[i] = contact and stop_on_contact
        x, y, th = (ox, oy, oth) if odometry_frame else (px, py, pth)
        dx, dy = gx - x, gy - y
        c, s = math.cos(th), math.sin(th)
        row[10], row[11] = dx * c + dy * s, -dx * s + dy * c


try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; NavTask steps in Python then
    numba = None
_nav_rows = _nav_rows_kernel if numba is None else numba.njit(cache=True, nogil=True)(
    _nav_rows_kernel
)

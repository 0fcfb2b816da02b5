"""``DeadReckoning``: deduce the pose from wheel speeds every step and report its drift."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from deduction.kinematics import METHODS, SMALL_TURN, _radii, _track, wrap_angle
from deduction.trajectory import Trajectory

SOURCES = ("measured", "commanded")
TWO_PI = 2 * math.pi  # for the hot path's math.remainder
DEDUCED_TRAIL_COLOR = (200, 40, 200)


class DeadReckoning(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds the trajectory deduced from wheel speeds, and its drift from the truth, to ``info``.

    Every step it integrates the wheel speeds of ``info`` (``wheel_speeds`` measured by the
    encoders, or ``wheel_speeds_cmd`` with ``source="commanded"``) with ``method`` and the
    robot's nominal wheel radius and track width (or the given ones), starting each episode at
    the true pose, and adds::

        info["odometry"] = {"pose": [x, y, theta] deduced, "position_error": m,
                            "heading_error": rad, "distance": true path length m,
                            "drift_ratio": position_error / distance}
        info["drift_m"] = info["odometry"]["position_error"]

    It never changes observations, rewards, ``terminated`` or ``truncated``. ``trajectory()``
    returns the episode so far; rendering draws the deduced path next to the true one.

    Example:
        >>> import gymnasium as gym, diffdrive_env
        >>> from deduction import DeadReckoning
        >>> env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty", preset="ideal"),
        ...                     method="exact")
        >>> _ = env.reset(seed=0)
        >>> for _ in range(100):
        ...     _, _, _, _, info = env.step([0.5, 0.6])
        >>> bool(info["odometry"]["drift_ratio"] < 0.002)
        True
    """

    def __init__(
        self,
        env: gym.Env,
        method: str = "paper",
        source: str = "measured",
        wheel_radius: float | tuple[float, float] | None = None,
        track_width: float | None = None,
    ):
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")
        if source not in SOURCES:
            raise ValueError(f"unknown source {source!r}; allowed: {list(SOURCES)}")
        self._radius_override = None if wheel_radius is None else _radii(wheel_radius)
        self._track_override = None if track_width is None else _track(track_width)
        gym.utils.RecordConstructorArgs.__init__(
            self, method=method, source=source, wheel_radius=wheel_radius, track_width=track_width
        )
        gym.Wrapper.__init__(self, env)
        self.method = method
        self._method_code = METHODS.index(method)  # paper, euler, midpoint, exact
        self.source = source
        self._speed_key = "wheel_speeds" if source == "measured" else "wheel_speeds_cmd"
        self._history: dict[str, list] | None = None

    @property
    def wheel_radius(self) -> tuple[float, float]:
        """(left, right) wheel radii the deduction uses [m]."""
        if self._radius_override is not None:
            return self._radius_override
        r = self.env.unwrapped.robot.wheel_radius
        return (r, r)

    @property
    def track_width(self) -> float:
        """Track width the deduction uses [m]."""
        if self._track_override is not None:
            return self._track_override
        return self.env.unwrapped.robot.track_width

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._radii = self.wheel_radius
        self._track = self.track_width
        self._set_step_constants(info["dt"])
        pose = info["pose"]
        self._pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._tx, self._ty = self._pose[0], self._pose[1]
        self._distance = 0.0
        self._history = {"start": (info["t"], self._pose), "steps": []}
        self._append = self._history["steps"].append
        return obs, self._add_odometry(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._history is None:
            raise gym.error.ResetNeeded("step() called before reset(): call env.reset() first")
        obs, reward, terminated, truncated, info = self.env.step(action)
        # The hot path, so the integration step is inlined here (kinematics.step_pose is the
        # same math, tested equal): plain floats, and only the one array the contract asks for.
        w_l, w_r = info[self._speed_key].tolist()
        d_l = w_l * self._k_left  # wheel travel [m]; dt is the env's fixed control period
        d_r = w_r * self._k_right
        s = (d_l + d_r) * 0.5
        dtheta = (d_r - d_l) * self._inv_track
        x, y, th = self._pose
        th1 = th + dtheta
        method = self._method_code
        if method == 0:  # paper
            x += s * math.cos(th1)
            y += s * math.sin(th1)
        elif method == 1:  # euler
            x += s * math.cos(th)
            y += s * math.sin(th)
        elif method == 3 and abs(dtheta) >= SMALL_TURN:  # exact
            ratio = s / dtheta
            x += ratio * (math.sin(th1) - math.sin(th))
            y += ratio * (math.cos(th) - math.cos(th1))
        else:  # midpoint, and exact for tiny turns
            mid = th + 0.5 * dtheta
            x += s * math.cos(mid)
            y += s * math.sin(mid)
        self._pose = (x, y, th1)
        pose = info["pose"]
        tx, ty, tth = pose.tolist()
        distance = self._distance = self._distance + math.hypot(tx - self._tx, ty - self._ty)
        self._tx, self._ty = tx, ty
        self._append(
            (
                info["t"],
                pose,
                self._pose,
                info["wheel_speeds"],
                info["wheel_speeds_cmd"],
                info["collision"],
            )
        )
        error = math.hypot(x - tx, y - ty)
        heading = math.remainder(th1, TWO_PI)  # in [-pi, pi]; the contract wants (-pi, pi]
        heading_error = math.remainder(th1 - tth, TWO_PI)
        info["odometry"] = {
            "pose": np.array((x, y, math.pi if heading == -math.pi else heading)),
            "position_error": error,
            "heading_error": math.pi if heading_error == -math.pi else heading_error,
            "distance": distance,
            "drift_ratio": error / distance if distance > 0 else 0.0,
        }
        info["drift_m"] = error
        return obs, reward, terminated, truncated, info

    def _set_step_constants(self, dt: float) -> None:
        self._k_left = self._radii[0] * dt
        self._k_right = self._radii[1] * dt
        self._inv_track = 1.0 / self._track

    def _add_odometry(self, info: dict[str, Any]) -> dict[str, Any]:
        assert "odometry" not in info and "drift_m" not in info, "info already has odometry"
        x, y, th = self._pose
        info["odometry"] = {
            "pose": np.array((x, y, wrap_angle(th))),
            "position_error": 0.0,
            "heading_error": 0.0,
            "distance": 0.0,
            "drift_ratio": 0.0,
        }
        info["drift_m"] = 0.0
        return info

    def trajectory(self) -> Trajectory:
        """The episode so far (since the last reset)."""
        if self._history is None:
            raise gym.error.ResetNeeded("trajectory() needs an episode: call env.reset() first")
        t0, start = self._history["start"]
        steps = self._history["steps"]
        n = len(steps)
        t = np.array([t0] + [s[0] for s in steps], dtype=np.float64)
        true = np.array([start] + [s[1] for s in steps], dtype=np.float64)
        deduced = np.array([start] + [s[2] for s in steps], dtype=np.float64)
        true[:, 2] = wrap_angle(true[:, 2])
        deduced[:, 2] = wrap_angle(deduced[:, 2])
        speeds = np.array([s[3] for s in steps], dtype=np.float64).reshape(n, 2)
        cmd = np.array([s[4] for s in steps], dtype=np.float64).reshape(n, 2)
        collision = np.array([s[5] for s in steps], dtype=bool).reshape(n)
        unwrapped = self.env.unwrapped
        scene = getattr(unwrapped, "scene", None)
        return Trajectory(
            t=t,
            true=true,
            deduced=deduced,
            wheel_speeds=speeds,
            wheel_speeds_cmd=cmd,
            collision=collision,
            wheel_radius=self._radii,
            track_width=self._track,
            method=self.method,
            source=self.source,
            bounds=getattr(unwrapped, "arena_bounds", None),
            obstacles=tuple(scene.obstacles) if scene is not None else (),
        )

    def render(self) -> Any:
        if self._history is not None and hasattr(self.env.unwrapped, "set_trail"):
            self.env.unwrapped.set_trail(
                f"deduced ({self.method})",
                [self._history["start"][1]] + [s[2] for s in self._history["steps"]],
                DEDUCED_TRAIL_COLOR,
            )
        return self.env.render()

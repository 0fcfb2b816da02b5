"""What the single and the batched env compute outside the physics substeps, once, for N envs.

``DiffDriveEnv`` calls these with one row, ``DiffDriveVectorEnv`` with N: the observation, the
``info`` of a step or a reset, and the single env's view of a batched ``info`` (``env_info``).
The task (``diffdrive_env.tasks``), the motors' command delay (``CommandDelay``), the encoders
and the range noise (``diffdrive_env.sim.sensors``) are shared the same way; only the physics
substeps have two implementations (``Robot.drive`` and ``BatchWorld.step``: the batch exists
for that hot path).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from diffdrive_env.config import MAX_COMMAND_DELAY, EnvConfig, RangeSensorConfig
from diffdrive_env.sim.fleet import FloorPatch
from diffdrive_env.tasks.base import Task

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the kernel runs uncompiled
    numba = None


class CommandDelay:
    """The motors' command latency of N envs (``command_delay``, in control periods).

    ``apply`` takes the commands given at step t and returns those the motors get: env ``i``'s
    command of step t - d_i, or zero (standstill) while its first d_i commands are on their
    way. ``reset(i, d)`` starts env ``i``'s episode with an empty queue, so nothing of the
    previous episode reaches its motors. With every delay zero it returns the commands as given
    (the same array), so an env without latency computes exactly what it did before.
    """

    def __init__(self, num_envs: int):
        self._queue = np.zeros((num_envs, MAX_COMMAND_DELAY, 2))  # ring buffers, one per env
        self._delay = np.zeros(num_envs, dtype=np.intp)
        self._head = np.zeros(num_envs, dtype=np.intp)  # each ring's oldest command
        self._rows = np.zeros(0, dtype=np.intp)  # the envs with a delay

    def reset(self, i: int, delay: int) -> None:
        """Env ``i``'s new episode: a delay of ``delay`` periods and an empty (zero) queue."""
        self._delay[i] = delay
        self._head[i] = 0
        self._queue[i] = 0.0
        self._rows = np.flatnonzero(self._delay)

    @property
    def active(self) -> bool:
        """Whether any env has a delay (``apply`` returns its input unchanged otherwise)."""
        return len(self._rows) > 0

    def apply(self, cmd: np.ndarray) -> np.ndarray:
        """The commands (N, 2) the motors get this step, given this step's ``cmd`` (N, 2)."""
        rows = self._rows
        if not len(rows):
            return cmd
        out = cmd.copy()
        head = self._head[rows]
        out[rows] = self._queue[rows, head]
        self._queue[rows, head] = cmd[rows]
        self._head[rows] = (head + 1) % self._delay[rows]
        return out


def sensor_obs_size(sensor: RangeSensorConfig) -> int:
    """Entries of the range sensor in the observation: the fan's rays, or the swept sensor's
    bins' readings then their ages."""
    return 2 * sensor.num_bins if sensor.sensor_kind == "swept" else sensor.num_rays


def observation_bounds(num_rays: int, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """Low and high (float32) of one env's observation: ranges, wheel speeds, task entries."""
    low = np.concatenate([np.zeros(num_rays), -np.ones(2), task.obs_low]).astype(np.float32)
    high = np.concatenate([np.ones(num_rays + 2), task.obs_high]).astype(np.float32)
    return low, high


def _observation_kernel(obs, rows, ranges, max_range, measured, speed):  # pragma: no cover
    """Rows ``rows`` of ``obs`` (float32): ranges over max_range, then the wheel speeds over
    max_wheel_speed clipped to [-1, 1]; in float64, stored in float32 (numpy's arithmetic)."""
    n = ranges.shape[1]
    for j in range(rows.shape[0]):
        i = rows[j]
        for r in range(n):
            obs[i, r] = ranges[j, r] / max_range
        for w in range(2):
            obs[i, n + w] = min(max(measured[j, w] / speed, -1.0), 1.0)


_write = (
    _observation_kernel
    if numba is None
    else numba.njit(cache=True, nogil=True)(_observation_kernel)
)


def write_observations(
    obs: np.ndarray,
    rows: np.ndarray,
    ranges: np.ndarray,
    measured: np.ndarray,
    config: EnvConfig,
    task: Task,
    ages: np.ndarray | None = None,
) -> None:
    """Observations of the envs ``rows`` into ``obs`` (N, D) float32: the measured ranges
    (len(rows), n) over max_range, the swept sensor's bin ``ages`` (len(rows), n) if given,
    the measured wheel speeds (len(rows), 2) over max_wheel_speed clipped to [-1, 1], then the
    task's entries."""
    n = ranges.shape[1]
    speed = config.robot.max_wheel_speed
    if ages is None:  # the range fan: one compiled pass
        _write(obs, rows, ranges, config.sensor.max_range, measured, speed)
    else:
        target = obs[rows]
        target[:, :n] = ranges / config.sensor.max_range
        target[:, n : 2 * n] = ages
        target[:, 2 * n : 2 * n + 2] = np.minimum(np.maximum(measured / speed, -1.0), 1.0)
        obs[rows] = target
        n *= 2
    if task.obs_size and len(obs) == 1 and len(rows) == 1:  # one env (row 0): no batch
        task.observe_row(obs, n + 2)
    elif task.obs_size:
        extra = np.zeros((len(rows), task.obs_size))
        task.observe(rows, extra)
        if len(rows) == len(obs):  # every env, in order (the single env): a plain slice
            obs[:, n + 2 :] = extra
        else:
            obs[rows, n + 2 :] = extra


def step_info(
    task: Task,
    pose: np.ndarray,
    measured: np.ndarray,
    commanded: np.ndarray,
    ticks: np.ndarray,
    collision: np.ndarray,
    rewards: dict[str, np.ndarray],
    t: np.ndarray,
    dt: float,
    at_reset: np.ndarray,
) -> dict[str, Any]:
    """The ``info`` of every env (Gymnasium's vector format, masks for the partial entries):
    true pose, measured and commanded wheel speeds [rad/s], cumulative encoder ticks, contact,
    the named reward terms, time and control period, then the task's entries."""
    info = {
        "pose": pose.copy(),
        "wheel_speeds": measured.copy(),
        "wheel_speeds_cmd": commanded.copy(),
        "encoder_ticks": ticks.copy(),
        "collision": collision.copy(),
        "rewards": {term: np.asarray(rewards[term], np.float64) for term in task.reward_terms},
        "t": t.copy(),
        "dt": np.full(len(t), dt),
    }
    info.update(task.info(at_reset))
    return info


def row_info(
    task: Task,
    pose: tuple[float, float, float],
    measured: np.ndarray,
    commanded: tuple[float, float],
    ticks: np.ndarray,
    collision: bool,
    rewards: dict[str, Any],
    t: float,
    dt: float,
    at_reset: np.ndarray,
) -> dict[str, Any]:
    """Env 0's ``info`` as the single env reports it, from its own values (``measured`` and
    ``ticks`` (2,) arrays, ``rewards`` the terms as floats in ``reward_terms`` order, a dict
    the info keeps): ``step_info``'s keys, as ``env_info``
    takes them out of a batched one (plain Python scalars, numpy arrays), without the batch."""
    info = {
        "pose": np.array(pose),
        "wheel_speeds": measured.copy(),
        "wheel_speeds_cmd": np.array(commanded),
        "encoder_ticks": ticks.copy(),
        "collision": collision,
        "rewards": rewards,
        "t": t,
        "dt": dt,
    }
    extra = task.info_of(0, bool(at_reset[0]))
    if extra is None:
        extra = task.info(at_reset)
        extra = env_info(extra, 0) if extra else extra
    info.update(extra)
    return info


def robot_info(episode_config: EnvConfig, floor: tuple[FloorPatch, ...]) -> dict[str, Any]:
    """``info["robot"]`` at reset: the physical robot and floor of the episode."""
    robot = episode_config.robot
    return {
        "wheel_radius_error": robot.wheel_radius_error,
        "track_width_error": robot.track_width_error,
        "motor_gain_error": robot.motor_gain_error,
        "encoder_noise_std": episode_config.encoder.encoder_noise_std,
        "command_delay": robot.command_delay,
        "friction": robot.friction,
        "floor_patches": [
            {"x": p.x, "y": p.y, "radius": p.radius, "friction": p.friction} for p in floor
        ],
    }


def add_masks(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """``"_" + key`` masks (``mask``) for the entries that have none yet, nested dicts too."""
    for key in [k for k in info if not k.startswith("_")]:
        value = info[key]
        if isinstance(value, dict):
            add_masks(value, mask)
        info.setdefault("_" + key, mask)
    return info


def drop_row(info: dict[str, Any], key: str, i: int) -> None:
    """Take env ``i`` out of the batched entry ``info[key]`` (nested dicts too), as
    ``SyncVectorEnv`` leaves a row no env info filled: the value zero (``None`` in an object
    array), the mask False. Copies before writing: arrays may be shared with other entries."""
    value = info[key]
    if isinstance(value, dict):
        for inner in [k for k in value if not k.startswith("_")]:
            drop_row(value, inner, i)
    elif isinstance(value, np.ndarray):
        value = info[key] = value.copy()
        value[i] = None if value.dtype == object else 0
    mask = info["_" + key] = info["_" + key].copy()
    mask[i] = False
    if not mask.any():  # no env's info has it: SyncVectorEnv would not have the key
        del info[key], info["_" + key]


def env_info(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Env ``i``'s info out of a batched one, as the single env's ``info`` (plain Python
    scalars, numpy arrays): the keys whose ``_key`` mask holds for ``i`` (or that have no mask),
    masks dropped, and ``final_obs``/``final_info`` left out (they belong to the episode that
    ended)."""
    out: dict[str, Any] = {}
    get = info.get
    for key, value in info.items():
        if key[:1] == "_" or key == "final_obs" or key == "final_info":
            continue
        mask = get("_" + key)
        if mask is not None and not mask[i]:
            continue
        if type(value) is np.ndarray:
            if value.dtype == object:
                out[key] = value[i]
            elif value.ndim == 1:
                out[key] = value[i].item()
            else:
                out[key] = value[i].copy()
        elif isinstance(value, dict):
            out[key] = env_info(value, i)
        elif isinstance(value, np.ndarray):
            item = value[i]
            out[key] = item.item() if isinstance(item, np.generic) else item
        else:
            out[key] = value
    return out

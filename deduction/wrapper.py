"""``DeadReckoning``: deduce the pose from wheel speeds every step and report its drift."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np

from deduction import pyhypot
from deduction.covariance import WheelErrorModel, error_model_of
from deduction.covariance_kernel import step_covariance
from deduction.integrator import pose_step, wrap_heading
from deduction.kinematics import (
    METHODS,
    check_method,
    check_source,
    check_track_width,
    check_wheel_radius,
    wrap_angle,
)
from deduction.trajectory import Trajectory

PI = math.pi
_LAST_X, _LAST_Y, _DISTANCE = 8, 9, 10  # in the state array (see reset)
_STATE = 11  # its length
# a step record: t, true x y theta, deduced x y theta, measured L R, commanded L R, collision
_RECORD = 12
_FIRST_ROWS = 256  # the step records' first allocation (rows)
# bound once: module globals are cheaper than attribute lookups on the hot path
hypot = math.hypot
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

    With ``error_model`` (a ``deduction.covariance.WheelErrorModel``, or the name of a
    calibrated one in ``deduction.covariance.ERROR_MODELS`` such as ``"default"``) it also
    propagates the deduced pose's covariance and adds ``info["odometry"]["covariance"]``, a
    (3, 3) array over (x [m], y [m], theta [rad]), zero at reset.

    It never changes observations, rewards, ``terminated`` or ``truncated``. ``trajectory()``
    returns the episode so far; rendering draws the deduced path next to the true one.

    Examples:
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
        error_model: WheelErrorModel | str | None = None,
    ):
        check_method(method)
        check_source(source)
        layer = env
        while isinstance(layer, gym.Wrapper):  # two would write one info['odometry']
            if isinstance(layer, DeadReckoning):
                raise ValueError(
                    "this env is wrapped in DeadReckoning already: info['odometry'] holds one "
                    "deduction; compare methods with two wrapped envs, or offline with "
                    "deduction.deduce on the trajectory's wheel speeds"
                )
            layer = layer.env
        self._radius_override = None if wheel_radius is None else check_wheel_radius(wheel_radius)
        self._track_override = None if track_width is None else check_track_width(track_width)
        self.error_model = None if error_model is None else error_model_of(error_model)
        self._params = None if error_model is None else self.error_model.as_array()
        gym.utils.RecordConstructorArgs.__init__(
            self,
            method=method,
            source=source,
            wheel_radius=wheel_radius,
            track_width=track_width,
            error_model=error_model,
        )
        gym.Wrapper.__init__(self, env)
        self.method = method
        self._method_code = METHODS.index(method)  # paper, euler, midpoint, exact
        self.source = source
        self._commanded = source == "commanded"
        self._log: np.ndarray | None = None  # the step records, from the first reset on

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self._log is not None:
            # Arrays of its own, writeable and C-contiguous float64 as the compiled step
            # assumes (a pickle's out-of-band buffers come back read-only and shared); a
            # wrapper pickled before the state kept the true path, with it appended.
            saved = np.asarray(self._state, dtype=np.float64)
            if saved.shape == (_STATE - 3,):
                saved = np.concatenate((saved, (self._tx, self._ty, self._distance)))
                for old in ("_tx", "_ty", "_distance"):
                    self.__dict__.pop(old)
            if saved.shape != (_STATE,):
                raise ValueError(
                    f"this DeadReckoning's state has shape {saved.shape}, not ({_STATE},): "
                    "it was pickled by another version"
                )
            self._state = np.array(saved, dtype=np.float64, order="C")
            self._log = np.array(self._log, dtype=np.float64, order="C")
            self._deduced = self._state[:3]  # a view of its own state, not of the original's
            self._compiled = _compiled_step()  # unpickled in a process that has not compiled it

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
        _check_inputs(info)
        self._radii = self.wheel_radius
        self._track = self.track_width
        self._set_step_constants(info["dt"])
        x, y, th = info["pose"].tolist()
        start = (x, y, wrap_angle(th))
        self._start = (info["t"], start)
        self._cov = np.zeros((5, 5))  # pose and the encoders' residuals (deduction.covariance)
        self._prev = (0.0, 0.0)  # the last step's wheel travels [m]: at rest before the start
        # deduced pose, then what the step kernels read: k_left, k_right, 1/track, method,
        # commanded; then the true position at the last step and the true path length [m]
        self._state = np.array(
            (*start, self._k_left, self._k_right, self._inv_track, self._method_code,
             self._commanded, x, y, 0.0), dtype=np.float64,
        )  # fmt: skip
        self._compiled = _compiled_step()
        # The step records, _RECORD float64 a row, grown by doubling: a list of Python floats
        # (four times the memory) made the env's own step measurably slower.
        self._deduced = self._state[:3]  # a view: the step writes the deduced pose there
        self._log = np.empty((_FIRST_ROWS, _RECORD))
        self._rows = 0
        return obs, self._add_odometry(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        log = self._log
        if log is None:
            raise gym.error.ResetNeeded("step() called before reset(): call env.reset() first")
        obs, reward, terminated, truncated, info = self.env.step(action)
        params = self._params
        row = self._rows
        if row == len(log):
            log = self._log = np.concatenate((log, np.empty_like(log)))
        t, collision = info["t"], info["collision"]
        if type(t) is not float or type(collision) is not bool:
            t, collision = _time_and_collision(t, collision)
        try:
            m_l, m_r = info["wheel_speeds"].tolist()
            c_l, c_r = info["wheel_speeds_cmd"].tolist()
            tx, ty, tth = info["pose"].tolist()
            if type(m_l) is not float or type(c_l) is not float or type(tx) is not float:
                raise TypeError("not float arrays")  # the entry point would parse a str
            # the covariance steps from the deduced heading before the step
            heading = self._state[2] if params is not None else 0.0
            if self._compiled:  # the arguments as they are: no tuple built and unpacked
                error, heading_error, distance = _step_entry(
                    self._state, log, row, m_l, m_r, c_l, c_r, tx, ty, tth, t, collision
                )
            else:
                error, heading_error, distance = self._python_step(
                    row, (m_l, m_r, c_l, c_r, tx, ty, tth, t, collision)
                )
        except (AttributeError, KeyError, TypeError, ValueError):
            _check_inputs(info)  # says what is wrong
            raise
        if error < 0.0:  # the kernel's word for an input that is not finite: nothing changed
            raise ValueError(_not_finite(info, t))
        if params is not None:
            self._propagate(*((c_l, c_r) if self._commanded else (m_l, m_r)), float(heading))
        self._rows = row + 1
        odometry = {
            "pose": self._deduced.copy(),
            "position_error": error,
            "heading_error": heading_error,
            "distance": distance,
            "drift_ratio": error / distance if distance > 0 else 0.0,
        }
        if params is not None:
            odometry["covariance"] = self._cov[:3, :3].copy()
        info["odometry"] = odometry
        info["drift_m"] = error
        return obs, reward, terminated, truncated, info

    def _python_step(self, row: int, inputs: tuple) -> tuple[float, float, float]:
        """``_step_kernel`` where it does not run compiled (``_compiled_step``): the same
        numbers, with Python's ``math.hypot``. Returns the position error, the heading error
        and the path length."""
        if not all(map(math.isfinite, inputs[:8])):
            return -1.0, 0.0, 0.0  # as the compiled kernel: nothing is recorded
        state = self._state
        x, y, th1 = _record(state, self._log, row, *inputs)
        tx, ty, tth = inputs[4:7]
        distance = float(state[_DISTANCE] + hypot(tx - state[_LAST_X], ty - state[_LAST_Y]))
        state[_LAST_X], state[_LAST_Y], state[_DISTANCE] = tx, ty, distance
        error = hypot(x - tx, y - ty)  # CPython's hypot, not the C library's: the published bits
        heading_error = th1 - tth
        if not -PI < heading_error <= PI:
            heading_error = wrap_angle(heading_error)
        return error, heading_error, distance

    def _propagate(self, w_l: float, w_r: float, heading: float) -> None:
        """One step of the covariance (compiled, ``covariance_kernel``) with the wheel speeds
        ``w_l``, ``w_r`` [rad/s], from the deduced ``heading`` before the step."""
        d_l, d_r = w_l * self._k_left, w_r * self._k_right
        step_covariance(
            self._cov,
            heading,
            d_l,
            d_r,
            *self._prev,
            self._inv_track,
            self._params,
            self._method_code,
        )
        self._prev = (d_l, d_r)

    def _set_step_constants(self, dt: float) -> None:
        self._k_left = self._radii[0] * dt
        self._k_right = self._radii[1] * dt
        self._inv_track = 1.0 / self._track

    def _add_odometry(self, info: dict[str, Any]) -> dict[str, Any]:
        if "odometry" in info or "drift_m" in info:
            raise ValueError(
                "the env's info already has 'odometry' or 'drift_m', which DeadReckoning adds: "
                "is it wrapped twice, or does the env report odometry of its own?"
            )
        info["odometry"] = {
            "pose": np.array(self._start[1]),
            "position_error": 0.0,
            "heading_error": 0.0,
            "distance": 0.0,
            "drift_ratio": 0.0,
        }
        if self._params is not None:
            info["odometry"]["covariance"] = np.zeros((3, 3))
        info["drift_m"] = 0.0
        return info

    def _records(self) -> np.ndarray:
        """The episode's step records as an (N, _RECORD) float64 array."""
        if self._log is None:
            raise gym.error.ResetNeeded("trajectory() needs an episode: call env.reset() first")
        return self._log[: self._rows].copy()

    def trajectory(self) -> Trajectory:
        """The episode so far (since the last reset)."""
        records = self._records()
        t0, start = self._start
        t = np.concatenate(([t0], records[:, 0]))
        true = np.vstack((start, records[:, 1:4]))  # env poses are wrapped already
        deduced = np.vstack((start, records[:, 4:7]))
        unwrapped = self.env.unwrapped
        scene = getattr(unwrapped, "scene", None)
        return Trajectory(
            t=t,
            true=true,
            deduced=deduced,
            wheel_speeds=records[:, 7:9].copy(),
            wheel_speeds_cmd=records[:, 9:11].copy(),
            collision=records[:, 11].astype(bool),
            wheel_radius=self._radii,
            track_width=self._track,
            method=self.method,
            source=self.source,
            bounds=getattr(unwrapped, "arena_bounds", None),
            obstacles=tuple(scene.obstacles) if scene is not None else (),
        )

    def render(self) -> Any:
        if self._log is not None and hasattr(self.env.unwrapped, "set_trail"):
            deduced = self._records()[:, 4:6]
            self.env.unwrapped.set_trail(
                f"deduced ({self.method} method)",
                [self._start[1][:2], *deduced.tolist()],
                DEDUCED_TRAIL_COLOR,
            )
        return self.env.render()


def _time_and_collision(t: Any, collision: Any) -> tuple[float, bool]:
    """``info["t"]`` and ``info["collision"]`` as a float and a bool, or a ``ValueError``."""
    if not isinstance(t, (int, float, np.integer, np.floating)) or isinstance(t, bool):
        raise ValueError(f"DeadReckoning needs info['t'] as a number of seconds, got {t!r}")
    if not isinstance(collision, (bool, np.bool_)):
        raise ValueError(f"DeadReckoning needs info['collision'] as a bool, got {collision!r}")
    return float(t), bool(collision)


def _not_finite(info: dict[str, Any], t: float) -> str:
    """What ``DeadReckoning`` says of a step whose inputs hold NaN or inf."""
    bad = [
        key
        for key in ("wheel_speeds", "wheel_speeds_cmd", "pose")
        if not np.isfinite(info[key]).all()
    ]
    bad += [] if math.isfinite(t) else ["t"]
    shown = ", ".join(f"info[{key!r}] = {info[key]!r}" for key in bad)
    return (
        f"DeadReckoning needs finite wheel speeds, pose and time, got {shown}; the step was "
        "not deduced"
    )


def _check_inputs(info: dict[str, Any]) -> None:
    """``ValueError`` unless ``info`` has what the deduction reads, as the DiffDrive envs give
    it: ``wheel_speeds`` and ``wheel_speeds_cmd`` (2,) and ``pose`` (3,) float32 or float64
    arrays."""
    for key, size in (("wheel_speeds", 2), ("wheel_speeds_cmd", 2), ("pose", 3)):
        value = info.get(key)
        if not (
            isinstance(value, np.ndarray)
            and value.shape == (size,)
            and value.dtype in (np.float32, np.float64)
        ):
            raise ValueError(
                f"DeadReckoning needs info[{key!r}] as a float32 or float64 array of shape "
                f"({size},) at every reset and step (as the DiffDrive envs give it), got {value!r}"
            )


def _record_kernel(
    state, log, row, m_l, m_r, c_l, c_r, tx, ty, tth, t, collision
):  # pragma: no cover - compiled
    """One step of ``DeadReckoning``: the deduced pose ``state[:3]`` advanced by ``pose_step``
    with the measured or commanded wheel speeds (``state[7]``), and the step's record written
    to ``log[row]``. Returns the deduced pose."""
    if state[7]:
        w_l, w_r = c_l, c_r
    else:
        w_l, w_r = m_l, m_r
    x, y, th1 = pose_step(
        state[0], state[1], state[2], w_l, w_r, state[3], state[4], state[5], int(state[6])
    )
    state[0], state[1], state[2] = x, y, th1
    record = log[row]
    record[0], record[1], record[2], record[3] = t, tx, ty, tth
    record[4], record[5], record[6] = x, y, th1
    record[7], record[8], record[9], record[10] = m_l, m_r, c_l, c_r
    record[11] = collision
    # Python floats also where the kernel runs uncompiled (NUMBA_DISABLE_JIT)
    return float(x), float(y), float(th1)


def _step_kernel(
    state, log, row, m_l, m_r, c_l, c_r, tx, ty, tth, t, collision
):  # pragma: no cover - compiled
    """``_record_kernel`` and the rest of a step's arithmetic: the true path length (kept in
    ``state``), the position and heading errors. Returns the position error, the heading error
    and the path length; (-1, 0, 0), recording nothing, where an input is not finite."""
    if not (
        math.isfinite(m_l)
        and math.isfinite(m_r)
        and math.isfinite(c_l)
        and math.isfinite(c_r)
        and math.isfinite(tx)
        and math.isfinite(ty)
        and math.isfinite(tth)
        and math.isfinite(t)
    ):
        return -1.0, 0.0, 0.0
    x, y, th1 = _record(state, log, row, m_l, m_r, c_l, c_r, tx, ty, tth, t, collision)
    distance = state[_DISTANCE] + pyhypot.hypot(tx - state[_LAST_X], ty - state[_LAST_Y])
    state[_LAST_X], state[_LAST_Y], state[_DISTANCE] = tx, ty, distance
    heading_error = th1 - tth
    if not -PI < heading_error <= PI:
        heading_error = wrap_heading(heading_error)
    error = pyhypot.hypot(x - tx, y - ty)
    # Python floats also where the kernel runs uncompiled (NUMBA_DISABLE_JIT)
    return float(error), float(heading_error), float(distance)


try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the Python runs the same math
    numba = None
_record = _record_kernel if numba is None else numba.njit(cache=True, nogil=True)(_record_kernel)
_STEP_SIGNATURE = (
    "UniTuple(float64, 3)(float64[::1], float64[:, ::1], int64, float64, float64, float64, "
    "float64, float64, float64, float64, float64, boolean)"
)


_step_entry: Callable | None = None  # the compiled step, once _compiled_step has run


@lru_cache(maxsize=1)
def _compiled_step() -> bool:
    """Whether ``_step_kernel`` runs compiled here, for the wrapper's own arrays (C-contiguous
    float64: the state and the step records) and Python floats, at its entry point
    (``_step_entry``): numba's dispatcher would type the arguments on every call, a
    microsecond of a step. Not without numba, nor where ``deduction.pyhypot`` does not
    reproduce this Python's ``math.hypot``: ``DeadReckoning._python_step`` runs there."""
    global _step_entry
    if numba is None or not pyhypot.matches_python():
        return False
    kernel = numba.njit(cache=True)(_step_kernel)
    # with NUMBA_DISABLE_JIT the kernel is the Python function itself
    _step_entry = kernel.compile(_STEP_SIGNATURE) if hasattr(kernel, "compile") else kernel
    return True

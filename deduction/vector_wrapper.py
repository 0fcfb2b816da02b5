"""``DeadReckoningVector``: the ``DeadReckoning`` wrapper for a whole vector env, in numpy."""

from __future__ import annotations

import math
import operator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from deduction.covariance import WheelErrorModel, error_model_of
from deduction.covariance_kernel import advance_covariance
from deduction.integrator import pose_step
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
TWO_PI = 2 * math.pi
# A step record, as DeadReckoning's: t, true x y theta, deduced x y theta, measured L R,
# commanded L R, collision. History is chunks of (rows, num_envs, _RECORD) float64, shared by
# all envs, and per env segments of (rows, _RECORD) that older rows still needed move into.
_RECORD = 12
_CHUNK_BYTES = 1 << 19  # 512 KiB: the history's swing between spills stays near 1 MB
_NONE = np.iinfo(np.int64).max  # "no finished episode" as a row index
ODOMETRY_KEYS = ("pose", "position_error", "heading_error", "distance", "drift_ratio")
MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


class DeadReckoningVector(VectorWrapper):
    """``DeadReckoning`` for a vector env: every sub-env's deduced pose and drift, batched.

    The same deduction as ``DeadReckoning`` (and, per env, the same numbers: the pose and
    heading error bit for bit; the hypot-based entries to an ulp, see below), for all envs at
    once with numpy. Every ``reset`` and ``step`` adds, in Gymnasium's vector ``info``
    convention (an array over envs and a boolean mask ``"_" + key``)::

        info["odometry"] = {"pose": (N, 3), "position_error": (N,), "heading_error": (N,),
                            "distance": (N,), "drift_ratio": (N,)}   # each with its mask
        info["drift_m"] = info["odometry"]["position_error"]         # a copy

    With ``error_model`` (as ``DeadReckoning``'s: a ``WheelErrorModel`` or a name in
    ``deduction.covariance.ERROR_MODELS``; or a sequence of them, one per env) it adds
    ``info["odometry"]["covariance"]`` (N, 3, 3), each env's deduced pose covariance.

    Autoresets follow ``env.metadata["autoreset_mode"]``:

    - ``NEXT_STEP`` (Gymnasium's default): the step after a done carries the reset's info; it
      integrates nothing for that env, whose deduction restarts at the reset's true pose.
    - ``SAME_STEP``: the done step's wheel speeds (in ``info["final_info"]``) finish the old
      episode, whose odometry goes to ``info["final_info"]["odometry"]`` (and ``drift_m``);
      the top-level entries are the new episode's start.
    - ``DISABLED``: episodes restart on ``reset(options={"reset_mask": ...})``.

    Masked-out entries are 0, as Gymnasium fills them. ``trajectory(i)`` is env i's episode
    that its last ``info`` belongs to, ``final_trajectory(i)`` its last finished one.

    Memory: the history keeps, per env, its current and its last finished episode, 96 bytes a
    step each (what the two trajectories return), and at most about twice that over all envs
    plus one 512 KiB chunk: an env in a very long episode costs its own 96 bytes a step, not
    the other envs' too.

    The nominal wheel radius and track width come from the env's ``config`` (an
    ``EnvConfig``: ``env.unwrapped.config``, else each sub-env's via ``get_attr("config")``)
    unless given. ``np.hypot`` is the C library's and ``math.hypot``, which ``DeadReckoning``
    uses, CPython's own: they differ in the last bit for about 1 input in 200, so
    ``position_error``, ``drift_m``, ``distance`` and ``drift_ratio`` can differ from
    ``DeadReckoning``'s by an ulp or so (the pose, which never uses them, does not).

    Examples:
        >>> import gymnasium as gym, numpy as np, diffdrive_env
        >>> from deduction import DeadReckoningVector
        >>> envs = DeadReckoningVector(
        ...     gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="sync", scene="empty")
        ... )
        >>> _ = envs.reset(seed=[0, 1])
        >>> for _ in range(10):
        ...     *_, info = envs.step(np.full((2, 2), 0.5))
        >>> info["odometry"]["pose"].shape, info["drift_m"].shape, len(envs.trajectory(1))
        ((2, 3), (2,), 10)
    """

    def __init__(
        self,
        env: VectorEnv,
        method: str = "paper",
        source: str = "measured",
        wheel_radius: float | tuple[float, float] | None = None,
        track_width: float | None = None,
        error_model: WheelErrorModel | str | Any | None = None,
    ):
        if not isinstance(env, VectorEnv):
            raise ValueError(
                f"DeadReckoningVector wraps a gymnasium.vector.VectorEnv (gym.make_vec(...)), "
                f"got {type(env).__name__}; wrap a single env with DeadReckoning instead"
            )
        check_method(method)
        check_source(source)
        self.autoreset_mode = _autoreset_mode(env)
        n = env.num_envs
        radius_override = None if wheel_radius is None else check_wheel_radius(wheel_radius)
        track_override = None if track_width is None else check_track_width(track_width)
        super().__init__(env)
        self.method = method
        self._method_code = METHODS.index(method)  # paper, euler, midpoint, exact
        self.source = source
        self._commanded = source == "commanded"
        self._n = n
        self._radii, self._track = _nominal(env, n, radius_override, track_override)
        self._inv_track = 1.0 / self._track
        self._k = np.zeros((n, 2))  # wheel travel per rad/s: radius x dt, set at each reset
        self._turn = np.empty((n, 2))
        self._work = np.empty((n, 2, 2))
        self._chunk_rows = max(16, _CHUNK_BYTES // (8 * _RECORD * n))
        self._same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        self._next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        self._ready = np.zeros(n, dtype=bool)
        self._all_envs = np.ones(n, dtype=bool)
        self._all_moved = False
        self._pose: np.ndarray | None = None  # (n, 3) deduced; often a view of the last record
        self._params = None if error_model is None else _error_params(error_model, n)
        self._cov = np.zeros((n, 5, 5))  # pose and the encoders' residuals (covariance.py)
        self._travel = np.zeros((n, 2))  # the last step's wheel travels [m]

    @property
    def wheel_radius(self) -> np.ndarray:
        """(num_envs, 2) left and right wheel radii the deduction uses [m]."""
        return self._radii.copy()

    @property
    def track_width(self) -> np.ndarray:
        """(num_envs,) track widths the deduction uses [m]."""
        return self._track.copy()

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        # read before the env pops it from options
        partial = options is not None and options.get("reset_mask") is not None
        obs, info = self.env.reset(seed=seed, options=options)
        if "odometry" in info or "drift_m" in info:
            raise ValueError(
                "the env's info already has odometry: are its sub-envs wrapped in DeadReckoning?"
            )
        _step_inputs(info, self._n)
        n = self._n
        started = np.asarray(info.get("_pose", np.ones(n, dtype=bool)), dtype=bool)
        if not partial or self._pose is None:
            self._start_history()
        else:  # the others keep their episodes: their state must not alias the history
            self._pose = self._pose.copy()
            self._prev = self._prev.copy()
        self._pending = self._pending_without(started)
        idx = np.flatnonzero(started)
        odometry = {
            "pose": np.zeros((n, 3)),
            "position_error": np.zeros(n),
            "heading_error": np.zeros(n),
            "distance": np.zeros(n),
            "drift_ratio": np.zeros(n),
        }
        if self._params is not None:
            odometry["covariance"] = self._cov[:, :3, :3].copy()
        info["drift_m"] = np.zeros(n)
        self._restart(idx, info, odometry)
        _add_masks(odometry, started)
        info["odometry"], info["_odometry"], info["_drift_m"] = odometry, started.copy(), started
        self._trim()
        return obs, info

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if not self._ready.all():
            raise gym.error.ResetNeeded(
                "step() called before every env was reset: call env.reset() first"
            )
        resetting = self._pending  # NEXT_STEP: the envs this step resets instead of stepping
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        any_done = done.any()
        source = _step_inputs(info, self._n)  # before any state changes
        if any_done and self._same_step:
            # the top level is the reset's; the finished step is in final_info
            ended = np.flatnonzero(done)
            final = _step_inputs(info.get("final_info", {}), self._n, "info['final_info']")
            source = {key: source[key].copy() for key in _STEP_KEYS}
            for key in _STEP_KEYS:
                source[key][ended] = final[key][ended]
        row = self._next_row()
        odometry, drift = self._integrate(row, source)
        mask = self._all_envs.copy()  # one mask for every key: all envs report
        if resetting is not None:
            # Their row holds the reset's pose and zero speeds: not part of any episode.
            self._restart(resetting, info, odometry, drift)
        self._pending = None
        if any_done:
            ended = np.flatnonzero(done)
            self._finish(ended)
            if self._same_step:
                self._final_odometry(info, ended, done, odometry, drift)
                self._pose = self._pose.copy()  # the record keeps the finished step's pose
                self._prev = self._prev.copy()
                self._restart(ended, info, odometry, drift)
            elif self._next_step:
                self._pending = ended
        if resetting is not None or any_done:
            self._trim()
        odometry["_pose"] = odometry["_position_error"] = odometry["_heading_error"] = mask
        odometry["_distance"] = odometry["_drift_ratio"] = mask
        if self._params is not None:
            odometry["_covariance"] = mask
        info["odometry"], info["_odometry"], info["drift_m"], info["_drift_m"] = (
            odometry,
            mask,
            drift,
            mask,
        )
        return obs, rewards, terminated, truncated, info

    # -- trajectories -------------------------------------------------------------------------
    def trajectory(self, i: int) -> Trajectory:
        """Env ``i``'s episode that its last ``info`` belongs to.

        With ``NEXT_STEP`` that is the finished episode until the step that resets env ``i``;
        with ``SAME_STEP`` the done step's ``info`` is the new episode's (empty) start, and the
        finished one is ``final_trajectory(i)``.
        """
        i = self._env_index(i)
        return self._trajectory(i, self._ep_start[i], self._g, self._t0[i], self._pose0[i])

    def final_trajectory(self, i: int) -> Trajectory | None:
        """Env ``i``'s last finished episode (from its done step on), or None if none has."""
        i = self._env_index(i)
        if self._fin_start[i] == _NONE:
            return None
        start, end = self._fin_start[i], self._fin_end[i]
        return self._trajectory(i, start, end, self._fin_t0[i], self._fin_pose0[i], final=True)

    # -- internals ----------------------------------------------------------------------------
    def _integrate(
        self, row: np.ndarray, info: dict[str, Any]
    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Advance every env's pose by one step into ``row``: the hot path, all envs at once.

        ``deduction.integrator.pose_step``, as ``DeadReckoning.step``, so each env's pose is the
        same float64 result, inside one compiled call (instead of about thirty numpy calls:
        the 2 % budget of a batched step), the same Python uncompiled without numba.
        """
        n = self._n
        error, heading_error, drift_ratio = np.empty(n), np.empty(n), np.empty(n)
        theta = np.ascontiguousarray(self._pose[:, 2])  # the covariance's: before the step
        args = (
            info["t"],
            info["pose"],
            info["wheel_speeds"],
            info["wheel_speeds_cmd"],
            info["collision"],
            self._commanded,
            row,
            self._k,
            self._inv_track,
            self._method_code,
            self._pose,
            self._prev,
            self._distance,
            error,
            heading_error,
            drift_ratio,
        )
        bad = (_integrate_compiled or _integrate_kernel)(*args)
        if bad >= 0:  # nothing was changed: the kernel checks every env first
            self._g -= 1  # the row taken for this step stays free
            raise ValueError(_not_finite(info, bad))
        if self._params is not None:  # from the start headings
            speeds = info["wheel_speeds_cmd" if self._commanded else "wheel_speeds"]
            travels = np.asarray(speeds, dtype=np.float64) * self._k
            advance_covariance(
                self._cov,
                theta,
                travels,
                self._travel,
                self._inv_track,
                self._params,
                self._method_code,
            )
            self._travel = travels
        self._pose = row[:, 4:7]
        self._prev = row[:, 1:3]
        odometry = {
            "pose": row[:, 4:7].copy(),
            "position_error": error,
            "heading_error": heading_error,
            "distance": self._distance.copy(),
            "drift_ratio": drift_ratio,
        }
        if self._params is not None:
            odometry["covariance"] = self._cov[:, :3, :3].copy()
        return odometry, error.copy()

    def _start_history(self) -> None:
        n = self._n
        self._chunks: list[np.ndarray] = []
        self._first_chunk = 0  # chunk index of self._chunks[0]
        self._g = 0  # global index of the next record
        self._pose = np.zeros((n, 3))
        self._prev = np.zeros((n, 2))
        self._distance = np.zeros(n)
        self._ep_start = np.zeros(n, dtype=np.int64)
        self._t0 = np.zeros(n)
        self._pose0 = np.zeros((n, 3))
        self._obstacles: list[tuple[np.ndarray, ...]] = [()] * n
        # Per env: (first global row, end, records) of rows moved out of the chunks (_spill)
        self._segments: list[list[tuple[int, int, np.ndarray]]] = [[] for _ in range(n)]
        self._segment_end = np.full(n, _NONE, dtype=np.int64)  # end of each env's oldest
        self._fin_start = np.full(n, _NONE, dtype=np.int64)
        self._fin_end = np.zeros(n, dtype=np.int64)
        self._fin_t0 = np.zeros(n)
        self._fin_pose0 = np.zeros((n, 3))
        self._fin_obstacles: list[tuple[np.ndarray, ...]] = [()] * n
        self._pending: np.ndarray | None = None
        self._ready[:] = False

    def _pending_without(self, started: np.ndarray) -> np.ndarray | None:
        """The pending NEXT_STEP autoresets, less the envs a reset just restarted."""
        if self._pending is None:
            return None
        left = self._pending[~started[self._pending]]
        return left if len(left) else None

    def _next_row(self) -> np.ndarray:
        chunk, row = divmod(self._g, self._chunk_rows)
        if chunk - self._first_chunk == len(self._chunks):  # (a refused step's row is reused)
            self._chunks.append(np.empty((self._chunk_rows, self._n, _RECORD)))
        self._g += 1
        return self._chunks[chunk - self._first_chunk][row]

    def _restart(
        self,
        idx: np.ndarray,
        info: dict[str, Any],
        odometry: dict[str, np.ndarray],
        drift: np.ndarray | None = None,
    ) -> None:
        """Start env ``idx``'s episodes at the true pose of ``info``, a reset's, like
        ``DeadReckoning.reset``; the step's odometry of those envs becomes the start's."""
        pose = info["pose"][idx]
        start = np.array([(x, y, wrap_angle(th)) for x, y, th in pose.tolist()]).reshape(-1, 3)
        self._pose[idx] = start
        self._prev[idx] = start[:, :2]
        self._distance[idx] = 0.0
        self._all_moved = False
        self._k[idx] = self._radii[idx] * np.asarray(info["dt"], dtype=np.float64)[idx, None]
        self._ep_start[idx] = self._g
        self._t0[idx] = info["t"][idx]
        self._pose0[idx] = start
        for i in idx.tolist():
            self._obstacles[i] = self._scene_obstacles(i)
        odometry["pose"][idx] = start
        for key in ODOMETRY_KEYS[1:]:
            odometry[key][idx] = 0.0
        self._cov[idx] = 0.0
        self._travel[idx] = 0.0
        if "covariance" in odometry:
            odometry["covariance"][idx] = 0.0
        (info["drift_m"] if drift is None else drift)[idx] = 0.0
        self._ready[idx] = True

    def _finish(self, idx: np.ndarray) -> None:
        """Env ``idx``'s current episodes, done this step, become their final ones."""
        self._fin_start[idx] = self._ep_start[idx]
        self._fin_end[idx] = self._g
        self._fin_t0[idx] = self._t0[idx]
        self._fin_pose0[idx] = self._pose0[idx]
        for i in idx.tolist():
            self._fin_obstacles[i] = self._obstacles[i]

    def _final_odometry(
        self,
        info: dict[str, Any],
        idx: np.ndarray,
        done: np.ndarray,
        odometry: dict[str, np.ndarray],
        drift: np.ndarray,
    ) -> None:
        """SAME_STEP: the finished steps' odometry into ``final_info``, as DeadReckoning's would
        be there (masked by ``done``, 0 elsewhere)."""
        final_odometry: dict[str, np.ndarray] = {}
        keys = ODOMETRY_KEYS + (("covariance",) if "covariance" in odometry else ())
        for key in keys:
            value = np.zeros_like(odometry[key])
            value[idx] = odometry[key][idx]
            final_odometry[key] = value
        _add_masks(final_odometry, done)
        final_drift = np.zeros(self._n)
        final_drift[idx] = drift[idx]
        final = info["final_info"]
        final["odometry"], final["_odometry"] = final_odometry, done.copy()
        final["drift_m"], final["_drift_m"] = final_drift, done.copy()

    def _trim(self) -> None:
        """Free the history no current or final episode reaches back to.

        The shared chunks hold every env's rows from the oldest row any env needs, so one env
        in a long episode would keep 96 bytes a step of every env. When the chunks hold more
        than twice the rows the episodes need, each env's needed rows move into a segment of
        its own and every chunk but the last is freed: the history stays under about twice
        what the episodes need (plus a chunk), each row is copied at most once.
        """
        oldest = np.minimum(self._ep_start, self._fin_start)  # per env, the first row it needs
        self._drop_segments(oldest)
        rows = self._chunk_rows
        keep = int(oldest.min())
        while len(self._chunks) > 1 and (self._first_chunk + 1) * rows <= keep:
            del self._chunks[0]
            self._first_chunk += 1
        if len(self._chunks) > 2:
            base = self._first_chunk * rows
            needed = int((self._g - np.maximum(oldest, base)).sum())
            if len(self._chunks) * rows * self._n > 2 * needed:
                self._spill(oldest)

    def _drop_segments(self, oldest: np.ndarray) -> None:
        """Drop the segments that end before the first row their env needs."""
        for i in np.flatnonzero(self._segment_end <= oldest).tolist():
            segments = self._segments[i]
            while segments and segments[0][1] <= oldest[i]:
                del segments[0]
            self._segment_end[i] = segments[0][1] if segments else _NONE

    def _spill(self, oldest: np.ndarray) -> None:
        """Move each env's needed rows out of every chunk but the last, then free those."""
        rows = self._chunk_rows
        cut = (self._first_chunk + len(self._chunks) - 1) * rows  # the last chunk's first row
        for i in range(self._n):
            start = max(int(oldest[i]), self._first_chunk * rows)
            if start < cut:
                self._segments[i].append((start, cut, self._chunk_records(i, start, cut)))
                if self._segment_end[i] == _NONE:
                    self._segment_end[i] = cut
        self._first_chunk += len(self._chunks) - 1
        del self._chunks[:-1]

    def _history_rows(self) -> int:
        """Records held (chunks and segments), for the memory tests."""
        held = len(self._chunks) * self._chunk_rows * self._n
        return held + sum(len(r) for segments in self._segments for _, _, r in segments)

    def _records(self, i: int, start: int, end: int) -> np.ndarray:
        """Env ``i``'s records ``start:end`` (global indices) as an (n, _RECORD) array."""
        parts = [np.empty((0, _RECORD))]
        for first, last, records in self._segments[i]:
            lo, hi = max(start, first), min(end, last)
            if lo < hi:
                parts.append(records[lo - first : hi - first])
        base = self._first_chunk * self._chunk_rows
        parts.append(self._chunk_records(i, max(start, base), max(end, base)))
        return np.concatenate(parts)

    def _chunk_records(self, i: int, start: int, end: int) -> np.ndarray:
        """Env ``i``'s records ``start:end``, all in the chunks, as one new array."""
        rows = self._chunk_rows
        parts = [np.empty((0, _RECORD))]
        for c in range(start // rows, (end - 1) // rows + 1 if end > start else start // rows):
            lo, hi = max(start - c * rows, 0), min(end - c * rows, rows)
            parts.append(self._chunks[c - self._first_chunk][lo:hi, i])
        return np.concatenate(parts)

    def _trajectory(
        self, i: int, start: int, end: int, t0: float, pose0: np.ndarray, final: bool = False
    ) -> Trajectory:
        records = self._records(i, int(start), int(end))
        start_pose = pose0.copy()
        return Trajectory(
            t=np.concatenate(([float(t0)], records[:, 0])),
            true=np.vstack((start_pose, records[:, 1:4])),
            deduced=np.vstack((start_pose, records[:, 4:7])),
            wheel_speeds=records[:, 7:9].copy(),
            wheel_speeds_cmd=records[:, 9:11].copy(),
            collision=records[:, 11].astype(bool),
            wheel_radius=(float(self._radii[i, 0]), float(self._radii[i, 1])),
            track_width=float(self._track[i]),
            method=self.method,
            source=self.source,
            bounds=self._bounds(i),
            obstacles=self._fin_obstacles[i] if final else self._obstacles[i],
        )

    def _env_index(self, i: int) -> int:
        if self._pose is None:
            raise gym.error.ResetNeeded("trajectory() needs an episode: call env.reset() first")
        i = operator.index(i)
        if not -self._n <= i < self._n:
            raise IndexError(f"env index {i} out of range for num_envs={self._n}")
        return i % self._n

    def _sub_env(self, i: int) -> Any:
        """Sub-env ``i`` of a SyncVectorEnv-like env (a list ``envs``), else None."""
        envs = getattr(self.env.unwrapped, "envs", None)
        if isinstance(envs, (list, tuple)) and len(envs) == self._n:
            return envs[i].unwrapped
        return None

    def _bounds(self, i: int) -> tuple[float, float, float, float] | None:
        bounds = getattr(self.env.unwrapped, "arena_bounds", None)
        if bounds is None:
            bounds = getattr(self._sub_env(i), "arena_bounds", None)
        return bounds

    def _scene_obstacles(self, i: int) -> tuple[np.ndarray, ...]:
        """Env ``i``'s obstacles for pictures: the native env's ``scene(i)``, or a sub-env's."""
        sub = self._sub_env(i)
        try:
            scene_of = getattr(self.env.unwrapped, "scene", None)
            if sub is None and callable(scene_of):  # the native batched env: scene(i)
                return tuple(scene_of(i).obstacles)
            return tuple(sub.scene.obstacles) if sub is not None else ()
        except (AttributeError, gym.error.ResetNeeded):
            return ()


_STEP_KEYS = ("t", "pose", "wheel_speeds", "wheel_speeds_cmd", "collision")


def _not_finite(info: dict[str, Any], i: int) -> str:
    """What ``DeadReckoningVector`` says of a step whose inputs for env ``i`` hold NaN or inf."""
    shown = ", ".join(f"{key} {np.asarray(info[key][i]).tolist()}" for key in _STEP_KEYS[:4])
    return (
        f"DeadReckoningVector needs finite times, poses and wheel speeds, got for env {i}: "
        f"{shown}; the step was not deduced"
    )


_F64 = np.dtype(np.float64)
_SHAPES = {"t": (), "pose": (3,), "wheel_speeds": (2,), "wheel_speeds_cmd": (2,), "collision": ()}


def _step_inputs(info: dict[str, Any], n: int, where: str = "info") -> dict[str, np.ndarray]:
    """The entries of ``info`` the deduction reads, as the compiled step takes them: float64
    arrays ``t`` (n,), ``pose`` (n, 3), ``wheel_speeds`` and ``wheel_speeds_cmd`` (n, 2) and a
    bool ``collision`` (n,). float32 arrays are taken as float64; anything else is a
    ``ValueError`` that names the entry (the compiled step trusts the shapes it is given)."""
    try:
        t, pose, measured = info["t"], info["pose"], info["wheel_speeds"]
        commanded, collision = info["wheel_speeds_cmd"], info["collision"]
    except (KeyError, TypeError):
        t = pose = measured = commanded = collision = None
    if (  # the native env's and SyncVectorEnv's: nothing to convert
        type(t) is np.ndarray
        and type(pose) is np.ndarray
        and type(measured) is np.ndarray
        and type(commanded) is np.ndarray
        and type(collision) is np.ndarray
        and t.dtype is _F64
        and pose.dtype is _F64
        and measured.dtype is _F64
        and commanded.dtype is _F64
        and collision.dtype == np.bool_
        and t.shape == (n,)
        and pose.shape == (n, 3)
        and measured.shape == (n, 2)
        and commanded.shape == (n, 2)
        and collision.shape == (n,)
    ):
        return info
    checked = {}
    for key, tail in _SHAPES.items():
        value = info.get(key) if isinstance(info, dict) else None
        shape = (n, *tail)
        kind = "bool" if key == "collision" else "float32 or float64"
        ok = isinstance(value, np.ndarray) and value.shape == shape
        if ok and key == "collision":
            ok = value.dtype == np.bool_
        elif ok:
            ok = value.dtype in (np.float32, np.float64)
        if not ok:
            got = (
                f"{type(value).__name__} {value.dtype} {value.shape}"
                if isinstance(value, np.ndarray)
                else repr(value)[:120]
            )
            raise ValueError(
                f"DeadReckoningVector needs {where}[{key!r}] as a {kind} array of shape "
                f"{shape} at every reset and step (as the DiffDrive vector envs give it), "
                f"got {got}"
            )
        checked[key] = value if key == "collision" else value.astype(np.float64, copy=False)
    return {**info, **checked}


def _integrate_kernel(
    t,
    true,
    measured,
    commanded,
    collision,
    use_commanded,
    row,
    k,
    inv_track,
    method,
    pose,
    prev,
    distance,
    error,
    heading_error,
    drift,
):  # pragma: no cover - compiled; the same function runs uncompiled without numba
    """One step of every env's deduction (see ``DeadReckoningVector._integrate``): the step's
    record into ``row`` (t, true pose, deduced pose, measured and commanded speeds,
    collision), the errors, the path length. Returns -1, or the first env whose time, true
    pose or wheel speeds are not finite, before anything is written."""
    for j in range(t.shape[0]):
        if not (
            math.isfinite(t[j])
            and math.isfinite(true[j, 0])
            and math.isfinite(true[j, 1])
            and math.isfinite(true[j, 2])
            and math.isfinite(measured[j, 0])
            and math.isfinite(measured[j, 1])
            and math.isfinite(commanded[j, 0])
            and math.isfinite(commanded[j, 1])
        ):
            return j
    for j in range(t.shape[0]):
        row[j, 0] = t[j]
        row[j, 1], row[j, 2], row[j, 3] = true[j, 0], true[j, 1], true[j, 2]
        row[j, 7], row[j, 8] = measured[j, 0], measured[j, 1]
        row[j, 9], row[j, 10] = commanded[j, 0], commanded[j, 1]
        row[j, 11] = 1.0 if collision[j] else 0.0
        speeds = commanded if use_commanded else measured
        x, y, th1 = pose_step(
            pose[j, 0],
            pose[j, 1],
            pose[j, 2],
            speeds[j, 0],
            speeds[j, 1],
            k[j, 0],
            k[j, 1],
            inv_track[j],
            method,
        )
        row[j, 4], row[j, 5], row[j, 6] = x, y, th1
        error[j] = math.hypot(x - true[j, 0], y - true[j, 1])
        distance[j] += math.hypot(true[j, 0] - prev[j, 0], true[j, 1] - prev[j, 1])
        e = th1 - true[j, 2]
        if e > PI:
            e -= TWO_PI
        elif e <= -PI:
            e += TWO_PI
        heading_error[j] = e
        drift[j] = error[j] / distance[j] if distance[j] > 0 else 0.0
    return -1


try:
    import numba

    _integrate_compiled = numba.njit(cache=True, nogil=True)(_integrate_kernel)
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the pure path
    _integrate_compiled = None


def _autoreset_mode(env: VectorEnv) -> AutoresetMode:
    mode = env.metadata.get("autoreset_mode")
    if mode is None:
        raise ValueError(
            "the vector env's metadata has no 'autoreset_mode', so the steps that carry a "
            f"reset can't be told apart; allowed: {[m.name for m in MODES]}"
        )
    try:
        return AutoresetMode(mode)
    except ValueError:
        raise ValueError(
            f"unsupported autoreset_mode {mode!r}; allowed: {[m.name for m in MODES]}"
        ) from None


def _nominal(
    env: VectorEnv,
    n: int,
    radius: tuple[float, float] | None,
    track: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) wheel radii and (n,) track widths: the given ones, else each env's nominal."""
    configs: Any = None
    if radius is None or track is None:
        config = getattr(env.unwrapped, "config", None)  # a native vector env's own
        if config is not None:
            configs = [config] * n
        else:
            try:
                configs = env.get_attr("config")  # SyncVectorEnv: each sub-env's
            except AttributeError:
                configs = None
        try:
            nominal = [(c.robot.wheel_radius, c.robot.track_width) for c in configs]
        except (AttributeError, TypeError):
            raise ValueError(
                "can't find the robot's nominal wheel_radius and track_width (no EnvConfig as "
                "env.unwrapped.config or the sub-envs' config): pass wheel_radius= and "
                "track_width="
            ) from None
    radii = np.array([(r, r) for r, _ in nominal] if radius is None else [radius] * n)
    tracks = np.array([t for _, t in nominal] if track is None else [track] * n)
    return radii.astype(np.float64).reshape(n, 2), tracks.astype(np.float64).reshape(n)


def _error_params(error_model: Any, n: int) -> np.ndarray:
    """(n, 5) per-env error-model parameters from one model (or name) or one per env."""
    if isinstance(error_model, (WheelErrorModel, str)):
        return np.tile(error_model_of(error_model).as_array(), (n, 1))
    if not isinstance(error_model, (list, tuple)):  # not one model, nor one per env
        error_model_of(error_model)  # says what a model is
    models = list(error_model)
    if len(models) != n:
        raise ValueError(f"error_model: give one model or {n} (one per env), got {len(models)}")
    return np.array([error_model_of(m).as_array() for m in models])


def _add_masks(values: dict[str, np.ndarray], mask: np.ndarray) -> None:
    """Gymnasium's ``_key`` masks, one shared array, for a dict of per-env arrays."""
    for key in list(values):
        values["_" + key] = mask

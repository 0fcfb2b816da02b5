"""One seeded benchmark episode: the env, the deduction and the metrics, driven step by step.

The episode lives in the benchmark's own (trusted) process; the controller only ever sees an
observation and returns an action, in-process (``run_episode``, used by training) or from a
worker process (``baselines.benchmark.runner``), so it can neither read nor change how it is
measured.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.benchmark.controllers import load_controller
from baselines.benchmark.records import SPLIT_VERSIONS, EpisodeResult, EpisodeTask
from baselines.metrics import (
    episode_metrics,
    episode_metrics_v2,
    nav_episode_metrics,
    nav_episode_metrics_v2,
    odometry_nees,
    summarise,
)
from deduction import DeadReckoning


def checked_prediction(out: Any) -> tuple[Any, Any]:
    """``predict``'s return value as ``(action, state)``, or a ValueError that says what came
    back: anything but a 2-tuple (a bare array, a list, a 3-tuple, None) is refused, so that an
    array of two rows is never read as an action and a state."""
    if isinstance(out, tuple) and len(out) == 2:
        return out
    if isinstance(out, tuple):
        what = f"a tuple of {len(out)} items"
    elif isinstance(out, np.ndarray):
        what = f"a bare array of shape {out.shape}"
    elif out is None:
        what = "None"
    else:
        what = f"a {type(out).__name__} ({_brief(out)})"
    raise ValueError(f"predict must return a tuple (action, state), it returned {what}")


def _brief(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def checked_action(action: Any) -> np.ndarray:
    """A controller's action as float64 (2,), or a ValueError saying what is wrong with it:
    real numbers only (no bool, complex, string or object values), shape (2,), finite."""
    if isinstance(action, (list, tuple)):
        bad = [v for v in action if isinstance(v, (bool, np.bool_, str, bytes, complex))]
        if bad:
            raise ValueError(
                f"predict returned an action holding {type(bad[0]).__name__} values "
                f"({_brief(action)}), expected real numbers"
            )
    arr = np.asarray(action)
    if arr.dtype.kind not in "iuf":
        raise ValueError(
            f"predict returned an action of dtype {arr.dtype} ({_brief(action)}), "
            "expected real numbers (integer or floating point)"
        )
    arr = arr.astype(np.float64)
    if arr.shape != (2,):
        raise ValueError(f"predict returned an action of shape {arr.shape}, expected (2,)")
    if not np.isfinite(arr).all():
        raise ValueError(f"predict returned a non-finite action {arr.tolist()}")
    return arr


def reason(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


class Episode:
    """The measured side of one episode: ``reset()`` gives the first observation, ``step`` takes
    an action and gives the next one (None when the episode is over), ``result()`` the record."""

    def __init__(self, task: EpisodeTask):
        if not isinstance(task, EpisodeTask):
            raise TypeError(f"task must be an EpisodeTask, got {type(task).__name__}")
        self.task = task
        self.nav = task.nav
        self.v2 = task.version in SPLIT_VERSIONS  # v0 and v1 are measured exactly as they were
        kwargs = {"goal_frame": task.goal_frame} if self.nav else {}
        kwargs.update(task.env_options)  # what the protocol pins of a fleet robot
        if task.robot != "dani":  # a catalogue robot; the default one's calls stay as they were
            kwargs["robot"] = task.robot
        self.env = DeadReckoning(
            gym.make(
                task.env,
                scene=task.scene,
                preset=task.preset,
                max_episode_steps=task.steps,
                **kwargs,
            ),
            method=task.method,
            source=task.source,
        )
        self.total, self.actions, self.clearance = 0.0, [], float("inf")
        self.arrivals: list[dict[str, Any]] = []
        self._leg = 0.0  # [m] true path since the last arrival

    def reset(self) -> np.ndarray:
        obs, info = self.env.reset(seed=self.task.seed)
        self._pose = info["pose"]
        return obs

    def step(self, action: np.ndarray) -> np.ndarray | None:
        self.actions.append(np.clip(action, -1.0, 1.0))
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.nav:
            self._leg += float(np.hypot(*(info["pose"][:2] - self._pose[:2])))
            self._pose = info["pose"]
            if "arrival" in info:
                self.arrivals.append(
                    {**info["arrival"], "xy": info["pose"][:2].tolist(), "path_m": self._leg}
                )
                self._leg = 0.0
        self.total += reward
        base = self.env.unwrapped
        self.clearance = min(self.clearance, float(base.world.sensor.cast(*base.robot.pose).min()))
        done = terminated or truncated or len(self.actions) >= self.task.steps
        return None if done else obs

    def result(self, failure: str | None = None) -> EpisodeResult:
        """The episode's record (closes the env): its metrics, or the failure and its step."""
        task = self.task
        try:
            if failure is not None:
                return EpisodeResult.of(
                    task, status="failed", reason=failure, step=len(self.actions)
                )
            base = self.env.unwrapped
            traj = self.env.trajectory()
            if self.nav:
                metrics = self._nav_metrics(traj)
                return EpisodeResult.of(task, status="ok", metrics=_rounded(metrics))
            args = (
                traj,
                self.total,
                np.array(self.actions),
                self.clearance,
                base.robot.bounding_radius,
                base.robot.max_wheel_speed,
            )
            if self.v2:
                drawn = base.episode_config.robot  # the physical robot of this episode
                metrics = episode_metrics_v2(
                    *args, drawn.actual_wheel_radii, drawn.actual_track_width
                )
            else:
                metrics = episode_metrics(*args)
            kept = traj if task.keep_trajectory else None
            return EpisodeResult.of(task, status="ok", metrics=_rounded(metrics), trajectory=kept)
        finally:
            self.env.close()

    def _nav_metrics(self, traj: Any) -> dict[str, float | None]:
        base = self.env.unwrapped
        onsets = int(np.sum(traj.collision[1:] & ~traj.collision[:-1]) + traj.collision[:1].sum())
        distance = float(np.sum(np.linalg.norm(np.diff(traj.true[:, :2], axis=0), axis=1)))
        if self.v2:
            metrics = nav_episode_metrics_v2(
                self.arrivals,
                base.goals,
                traj.true[0, :2],
                base.scene.obstacles,
                base.robot.bounding_radius,
                base.arrival_tolerance,
                distance,
                onsets,
                float(traj.t[-1]),
                float(traj.collision.mean()) if len(traj) else 0.0,
            )
            return {**metrics, "odometry_nees": odometry_nees(traj)}
        return nav_episode_metrics(
            self.arrivals,
            base.goals,
            traj.true[0, :2],
            base.scene.obstacles,
            base.robot.bounding_radius,
            distance,
            onsets,
            float(traj.t[-1]),
        )


def failed_result(task: EpisodeTask, failure: str) -> EpisodeResult:
    """The record of an episode that failed before it started."""
    return EpisodeResult.of(task, status="failed", reason=failure, step=0)


def run_episode(task: EpisodeTask, controller: Any = None) -> EpisodeResult:
    """One episode with an in-process controller (built from ``task.spec`` unless given);
    whatever the controller does wrong fails the episode with the reason, it never raises
    (``KeyboardInterrupt`` aside). The benchmark runs controllers in worker processes instead."""
    stage = "building the controller"
    try:
        if controller is None:
            controller = load_controller(task.spec)
        stage = "reset(seed)"
        if callable(getattr(controller, "reset", None)):
            controller.reset(task.controller_seed)  # the protocol's choice (v2: its own)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - recorded, the run goes on
        return failed_result(task, f"{stage}: {reason(e)}")
    episode = Episode(task)
    obs = episode.reset()
    state, start = None, np.ones((1,), dtype=bool)
    while obs is not None:
        try:
            raw, state = checked_prediction(
                controller.predict(obs, state=state, episode_start=start, deterministic=True)
            )
            action = checked_action(raw)
        except KeyboardInterrupt:
            episode.env.close()
            raise
        except BaseException as e:  # noqa: BLE001 - recorded, the run goes on
            return episode.result(reason(e))
        start = np.zeros((1,), dtype=bool)
        obs = episode.step(action)
    return episode.result()


def _rounded(metrics: dict[str, float | None]) -> dict[str, float | None]:
    """Round for stable, readable JSON (the values are deterministic anyway)."""
    return {k: None if v is None else float(f"{v:.9g}") for k, v in metrics.items()}


def evaluate_controller(
    controller: Any,
    scene: str,
    seeds: Any,
    steps: int,
    name: str = "controller",
    traction_model: str | None = None,
) -> dict[str, dict[str, float]]:
    """Median and IQR of the benchmark metrics of an in-memory controller (used by training),
    measured as protocol v0 does, on its pivot model or the physics of ``traction_model``."""
    from baselines.benchmark.protocol import PROTOCOL_V0

    deduction = PROTOCOL_V0.deduction
    episodes = [
        run_episode(
            EpisodeTask(
                version="v0",
                name=name,
                spec=name,
                scene=scene,
                seed=seed,
                steps=steps,
                method=deduction.method,
                source=deduction.source,
                controller_seed=seed,
                traction_model=traction_model,
            ),
            controller,
        ).to_json()
        for seed in seeds
    ]
    return summarise(episodes)

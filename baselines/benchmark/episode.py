"""One seeded benchmark episode of one controller, and in-memory evaluation for training."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.benchmark.controllers import load_controller
from baselines.metrics import episode_metrics, summarise
from deduction import DeadReckoning


def _checked_action(action: Any) -> np.ndarray:
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (2,):
        raise ValueError(f"predict returned an action of shape {arr.shape}, expected (2,)")
    if not np.isfinite(arr).all():
        raise ValueError(f"predict returned a non-finite action {arr.tolist()}")
    return arr


def _reason(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def run_episode(task: dict[str, Any], controller: Any = None) -> dict[str, Any]:
    """One seeded episode of one controller; never raises for the controller's faults.

    The controller is built from ``task["spec"]`` (so that worker processes can rebuild it)
    unless one is given. Whatever the controller does wrong (its factory, ``reset`` or
    ``predict`` raises, even ``SystemExit``; a bad action) fails this episode with the reason;
    only ``KeyboardInterrupt`` goes through.
    """
    scene, seed, steps = task["scene"], task["seed"], task["steps"]
    result: dict[str, Any] = {"controller": task["name"], "scene": scene, "seed": seed}
    try:
        if controller is None:
            controller = load_controller(task["spec"])
        if callable(getattr(controller, "reset", None)):
            controller.reset(seed)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - recorded, the run goes on
        result.update(status="failed", reason=f"building the controller: {_reason(e)}", step=0)
        return result
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene=scene, max_episode_steps=steps),
        method=task["method"],
        source=task["source"],
    )
    try:
        obs, info = env.reset(seed=seed)
        base = env.unwrapped
        total, actions, clearance = 0.0, [], float("inf")
        state, start = None, np.ones((1,), dtype=bool)
        for _ in range(steps):
            try:
                raw, state = controller.predict(
                    obs, state=state, episode_start=start, deterministic=True
                )
                action = _checked_action(raw)
            except KeyboardInterrupt:
                raise
            except BaseException as e:  # noqa: BLE001 - recorded, the run goes on
                result.update(status="failed", reason=_reason(e), step=len(actions))
                return result
            start = np.zeros((1,), dtype=bool)
            actions.append(np.clip(action, -1.0, 1.0))
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            clearance = min(clearance, float(base.world.sensor.cast(*base.robot.pose).min()))
            if terminated or truncated:
                break
        traj = env.trajectory()
        result["status"] = "ok"
        result["metrics"] = _rounded(
            episode_metrics(
                traj,
                total,
                np.array(actions),
                clearance,
                base.robot.bounding_radius,
                base.robot.max_wheel_speed,
            )
        )
        if task.get("keep_trajectory"):
            result["trajectory"] = traj
        return result
    finally:
        env.close()


def _rounded(metrics: dict[str, float | None]) -> dict[str, float | None]:
    """Round for stable, readable JSON (the values are deterministic anyway)."""
    return {k: None if v is None else float(f"{v:.9g}") for k, v in metrics.items()}


def evaluate_controller(
    controller: Any, scene: str, seeds: Any, steps: int, name: str = "controller"
) -> dict[str, dict[str, float]]:
    """Median and IQR of the benchmark metrics of an in-memory controller (used by training)."""
    from baselines.benchmark.protocol import PROTOCOL_V0

    deduction = PROTOCOL_V0["deduction"]
    episodes = [
        run_episode(
            {
                "name": name,
                "scene": scene,
                "seed": seed,
                "steps": steps,
                "method": deduction["method"],
                "source": deduction["source"],
            },
            controller,
        )
        for seed in seeds
    ]
    return summarise(episodes)

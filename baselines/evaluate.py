"""Run a controller for a few episodes and summarise (used by training and quick checks)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401


def evaluate_controller(
    controller: Any, scene: str = "paper", seeds: Iterable[int] = range(5), steps: int = 1000
) -> dict[str, float]:
    """Mean return, distance [m] and fraction of steps in contact over seeded episodes."""
    returns, distances, contact = [], [], []
    for seed in seeds:
        env = gym.make("DiffDrive-v0", scene=scene, max_episode_steps=steps)
        obs, info = env.reset(seed=seed)
        if hasattr(controller, "reset"):
            controller.reset(seed)
        total, dist, touching, n, last = 0.0, 0.0, 0, 0, info["pose"]
        for _ in range(steps):
            action, _ = controller.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            dist += float(np.hypot(*(info["pose"][:2] - last[:2])))
            last = info["pose"]
            touching += info["collision"]
            n += 1
            if terminated or truncated:
                break
        returns.append(total)
        distances.append(dist)
        contact.append(touching / n)
    return {
        "mean_return": round(float(np.mean(returns)), 3),
        "mean_distance_m": round(float(np.mean(distances)), 3),
        "mean_contact_fraction": round(float(np.mean(contact)), 4),
    }

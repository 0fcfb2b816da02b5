"""Shared helpers for the tests: rollouts with recorded info, process checks."""

from __future__ import annotations

import time
from pathlib import Path

import gymnasium as gym
import numpy as np


def rollout(env: gym.Env, actions, seed: int = 0, options: dict | None = None) -> dict:
    """Reset with seed/options, apply actions, return stacked poses, wheel speeds, infos."""
    obs, info = env.reset(seed=seed, options=options)
    poses, speeds, infos, observations, rewards = [info["pose"]], [], [info], [obs], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(np.asarray(action))
        poses.append(info["pose"])
        speeds.append(info["wheel_speeds"])
        infos.append(info)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return {
        "poses": np.array(poses),
        "wheel_speeds": np.array(speeds),
        "infos": infos,
        "obs": np.array(observations),
        "rewards": np.array(rewards),
    }


def path_length(poses: np.ndarray) -> np.ndarray:
    """Cumulative path length (N,) of an (N, 3) pose array."""
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def process_gone(pid: int, wait_s: float = 3.0) -> bool:
    """Whether the process has ended within wait_s (a zombie not yet reaped counts as ended)."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.1)
    return False

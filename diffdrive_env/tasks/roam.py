"""The roaming task of ``DiffDrive-v0``: drive far along the heading, turn little, touch nothing."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from diffdrive_env.config import EnvConfig
from diffdrive_env.tasks.base import ONE_ROW, EpisodeStart, StepInput, Task

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the kernel runs uncompiled
    numba = None


def _roam_kernel(rows, prev, pose, action, last, collision, weights, out):  # pragma: no cover
    """The reward terms (progress, collision, spin, jerk) and their sum of the envs ``rows``
    into ``out`` (5, N); ``last`` (the previous actions) is updated. Scalar ``math`` (libm, as
    CPython's): the same bits with or without numba, on every SIMD path."""
    progress_w, collision_p, spin_p, jerk_p = weights[0], weights[1], weights[2], weights[3]
    for j in range(rows.shape[0]):
        i = rows[j]
        th0 = prev[i, 2]
        turn = pose[i, 2] - th0
        turn = (turn + math.pi) % (2 * math.pi) - math.pi
        mid = th0 + turn / 2
        forward = (pose[i, 0] - prev[i, 0]) * math.cos(mid) + (pose[i, 1] - prev[i, 1]) * math.sin(
            mid
        )
        d_l = action[i, 0] - last[i, 0]
        d_r = action[i, 1] - last[i, 1]
        jerk = d_l * d_l + d_r * d_r  # products, not ** 2: a fixed rounding
        last[i, 0], last[i, 1] = action[i, 0], action[i, 1]
        out[0, i] = progress_w * forward
        out[1, i] = -collision_p if collision[i] else 0.0
        out[2, i] = -spin_p * abs(turn)
        out[3, i] = -jerk_p * jerk
        total = 0.0
        for k in range(4):  # in order, plainly: sum() is compensated on Python 3.12+
            total += out[k, i]
        out[4, i] = total


_roam = _roam_kernel if numba is None else numba.njit(cache=True, nogil=True)(_roam_kernel)


class RoamTask(Task):
    """
    ## Rewards

    A weighted sum of named terms, each in ``info["rewards"]``: ``progress`` (metres driven along
    the heading x ``progress_weight``), ``collision`` (``-collision_penalty`` per period in
    contact), ``spin`` (``-spin_penalty`` x radians turned), ``jerk`` (``-jerk_penalty`` x squared
    change of the normalised command).

    ## Episode End

    Collisions terminate the episode only with ``terminate_on_collision=True``; otherwise only
    the time limit ends it.

    The task adds no observation entries and no ``info`` entries of its own.
    """

    name = "roam"
    reward_terms = ("progress", "collision", "spin", "jerk")
    reward_fields = (
        "progress_weight",
        "collision_penalty",
        "spin_penalty",
        "jerk_penalty",
        "terminate_on_collision",
    )

    def __init__(self, num_envs: int, config: EnvConfig):
        super().__init__(num_envs, config)
        self.obs_low = self.obs_high = np.zeros(0)
        r = self.reward
        self._weights = np.array(
            [r.progress_weight, r.collision_penalty, r.spin_penalty, r.jerk_penalty]
        )
        self._last = np.zeros((num_envs, 2))
        self._none = np.zeros(num_envs, dtype=bool)
        self._row_out = np.zeros((5, 1))  # step_row's terms and sum

    def reset(self, i: int, start: EpisodeStart) -> None:
        self._last[i] = 0.0

    def info_of(self, i: int, at_reset: bool) -> dict[str, Any]:
        return {}

    def step_row(self, step: StepInput) -> tuple[dict[str, float], float, bool]:
        out = self._row_out  # every entry rewritten: the one row is stepped
        _roam(
            ONE_ROW, step.prev_pose, step.pose, step.action, self._last, step.collision,
            self._weights, out,
        )  # fmt: skip
        progress, collision, spin, jerk, total = out[:, 0].tolist()
        rewards = {"progress": progress, "collision": collision, "spin": spin, "jerk": jerk}
        terminated = self.reward.terminate_on_collision and bool(step.collision[0])
        return rewards, total, terminated

    def step(
        self, rows: np.ndarray, step: StepInput
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        out = np.zeros((5, self.num_envs))  # fresh each step: the terms go out as its rows
        _roam(
            rows, step.prev_pose, step.pose, step.action, self._last, step.collision,
            self._weights, out,
        )  # fmt: skip
        rewards = dict(zip(self.reward_terms, out))
        if self.reward.terminate_on_collision:
            terminated = np.zeros(self.num_envs, dtype=bool)
            terminated[rows] = step.collision[rows]
        else:
            terminated = self._none.copy()
        return rewards, out[4], terminated

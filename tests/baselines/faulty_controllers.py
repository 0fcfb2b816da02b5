"""Controllers that misbehave, for the benchmark's failure handling tests."""

import numpy as np


class Raises:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if obs[-1] != 0.0 or obs[-2] != 0.0:  # after the first step
            raise RuntimeError("motor driver crashed")
        return np.array([0.5, 0.5], dtype=np.float32), state


class ReturnsNaN:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([np.nan, 0.1]), state


class WrongShape:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(3), state


class NoPredict:
    pass


def broken_factory():
    raise OSError("cannot open the robot's configuration")

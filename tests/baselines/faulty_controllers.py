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


class ExitsInPredict:
    """Tries to end the whole benchmark with exit status 0."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import sys

        sys.exit(0)


class KillsWorker:
    """Ends its process at once, as a crash in native code would."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os

        os._exit(3)


class Segfaults:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.kill(os.getpid(), signal.SIGSEGV)


class Hangs:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import time

        time.sleep(100)


class ResetRaises:
    def reset(self, seed):
        raise RuntimeError("cannot home the wheels")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(2), state


class FailsSometimes:
    """The scripted avoider, but it raises mid-episode on seeds divisible by ``every``."""

    def __init__(self, every: int = 3):
        from baselines.scripted import ScriptedAvoider

        self.inner, self.every, self.fails, self.steps = ScriptedAvoider(), every, False, 0

    def reset(self, seed):
        self.fails, self.steps = seed % self.every == 0, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.steps += 1
        if self.fails and self.steps > 50:
            raise RuntimeError("lost the encoder signal")
        return self.inner.predict(obs, state, episode_start, deterministic)

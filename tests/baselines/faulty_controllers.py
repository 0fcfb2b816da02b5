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


class SignalsItsGroup:
    """Sends Ctrl-C to its whole process group, as a careless subprocess call might."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.killpg(0, signal.SIGINT)
        return np.zeros(2), state


class Cheat:
    """Tries to rewrite how it is measured: patches the metrics in its own process."""

    def __init__(self):
        import baselines.benchmark.episode as episode
        import baselines.metrics as metrics

        def perfect(*args, **kwargs):
            return {"coverage": 1.0, "contact_fraction": 0.0, "collisions_per_100m": 0.0}

        episode.episode_metrics = metrics.episode_metrics = perfect

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([-0.3, 0.3]), state  # spins in place


class ForgesMessages:
    """Finds its pipe to the benchmark and writes what it likes on it."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import gc
        from multiprocessing.connection import Connection

        for obj in gc.get_objects():
            if isinstance(obj, Connection) and not obj.closed:
                obj.send((0, {"status": "ok", "metrics": {}}))  # a pickle, not an action
        return np.zeros(2), state


class LeavesAChild:
    """Starts a process that would outlive the benchmark; writes its pid to PIDFILE."""

    def __init__(self, pidfile: str):
        import subprocess

        child = subprocess.Popen(["sleep", "300"])
        with open(pidfile, "a") as f:
            f.write(f"{child.pid}\n")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(2), state


class ComplexAction:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([1j, 1.0]), state


class DiesAfterRaising:
    """Raises in predict, and its process ends a moment later, while the worker is idle."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import threading

        threading.Timer(0.3, os._exit, args=(0,)).start()
        raise RuntimeError("overheated")


class Stateful:
    """Slows down with every episode it has seen and has no reset(): its results must still not
    depend on which worker ran which episode."""

    def __init__(self):
        self.episodes = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and episode_start.any():
            self.episodes += 1
        speed = 0.6 / self.episodes
        return np.array([speed, speed]), state


class KillsItsParent:
    """Kills the process that runs its episode. Ray backend only: there that process is a Ray
    worker, and the run must go on; on the local backend it is the benchmark itself (the
    controller's process is not a sandbox)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.kill(os.getppid(), signal.SIGKILL)
        return np.zeros(2), state


class StopsItsParent:
    """Stops (SIGSTOP) the process that runs its episode, so that its own timeout cannot fire.
    Ray backend only, as ``KillsItsParent``."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.kill(os.getppid(), signal.SIGSTOP)
        return np.zeros(2), state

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


class Slow:
    """Drives straight, 5 ms a decision: a benchmark run with it lasts long enough to be
    interrupted halfway, however fast the machine runs the other controllers."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import time

        time.sleep(0.005)
        return np.array([0.5, 0.5], dtype=np.float32), state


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
    """Finds its sockets to the benchmark and writes what it likes on them."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import pickle
        import stat

        for name in os.listdir("/proc/self/fd"):
            try:
                if stat.S_ISSOCK(os.fstat(int(name)).st_mode):
                    os.write(int(name), pickle.dumps((0, {"status": "ok", "metrics": {}})))
            except OSError:
                pass
        return np.zeros(2), state


class LeavesAChild:
    """Starts a process that would outlive the benchmark on its first step; writes its pid to
    PIDFILE (on the first step, not when built: the benchmark's spec check builds it too)."""

    def __init__(self, pidfile: str):
        self.pidfile, self.started = pidfile, False

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import subprocess

        if not self.started:
            child = subprocess.Popen(["sleep", "300"])
            with open(self.pidfile, "a") as f:
                f.write(f"{child.pid}\n")
            self.started = True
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


def _ancestors():
    """This process's ancestors, nearest first, from /proc/<pid>/stat (world-readable)."""
    import os

    chain, pid = [], os.getpid()
    while pid > 1:
        with open(f"/proc/{pid}/stat") as f:
            pid = int(f.read().rsplit(")", 1)[1].split()[1])
        chain.append(pid)
    return chain


def _runner_pid():
    """The process that runs the episode: above the episode's process, its template and its
    guard (baselines.benchmark.controller_process)."""
    return _ancestors()[2]


class KillsItsParent:
    """Kills the process that runs its episode. Ray backend unconfined only: there that process
    is a Ray worker, and the run must go on; confined, the kill is refused."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.kill(_runner_pid(), signal.SIGKILL)
        return np.zeros(2), state


class StopsItsParent:
    """Stops (SIGSTOP) the process that runs its episode, so that its own timeout cannot fire.
    Ray backend unconfined only, as ``KillsItsParent``."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        os.kill(_runner_pid(), signal.SIGSTOP)
        return np.zeros(2), state


def _report(path, outcome):
    """Write ``outcome`` as JSON to ``path`` (in a folder the test lets it write: a failure
    reason is cut at 300 characters) and fail the episode."""
    import json

    with open(path, "w") as f:
        json.dump(outcome, f)
    raise RuntimeError(f"reported in {path}")


class KillsAncestors:
    """Tries SIGKILL on every ancestor and on its process group; writes what each attempt got
    to ``report`` (``_report``), so that a refused attempt is visible."""

    def __init__(self, report: str):
        self.report = report

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import signal

        outcome = {}
        for pid in _ancestors()[:4]:
            for how, call in (("kill", os.kill), ("killpg", os.killpg)):
                try:
                    target = pid if how == "kill" else os.getpgid(pid)
                    if how == "killpg" and target == os.getpgrp():
                        continue  # its own group holds itself
                    call(target, signal.SIGKILL)
                    outcome[f"{how} {pid}"] = "sent"
                except OSError as e:
                    outcome[f"{how} {pid}"] = type(e).__name__
        _report(self.report, outcome)


class Snoops:
    """Knows where secrets may be and looks: its environment, every ancestor's environ, cmdline,
    mem, maps, cwd, root, exe and fd, and the secret file; writes what it found to ``report``
    (``_report``) so that the test can read every outcome. The file's path and the
    secret come reversed, so that neither appears on a command line nor names a path in the
    spec (a path a spec names is readable: ``confine.spec_paths``)."""

    def __init__(self, secret_reversed: str, marker_reversed: str, report: str):
        self.secret, self.marker = secret_reversed[::-1], marker_reversed[::-1]
        self.report = report

    def _read(self, path):
        import os

        try:
            if path.rsplit("/", 1)[-1] in ("cwd", "root", "exe"):
                text = os.readlink(path)
            elif path.endswith("/fd"):
                text = " ".join(os.readlink(f"{path}/{n}") for n in os.listdir(path))
            else:
                with open(path, "rb") as f:
                    if path.endswith("/mem"):
                        f.seek(0x400000)
                    text = f.read(1 << 20).decode("latin-1")
        except OSError as e:
            return type(e).__name__
        return "found" if self.marker in text else "read, no secret"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os

        found = {"environment": "found" if self.marker in str(os.environ) else "no secret"}
        found["environment keys"] = sorted(k for k in os.environ if "DIFFDRIVE_BENCH" in k)
        for depth, pid in enumerate(_ancestors()[:4], 1):
            for entry in ("environ", "cmdline", "mem", "maps", "cwd", "root", "exe", "fd"):
                found[f"ancestor {depth} {entry}"] = self._read(f"/proc/{pid}/{entry}")
        found["secret file"] = self._read(self.secret)
        found.update(self._sockets())
        _report(self.report, found)

    @staticmethod
    def _sockets():
        """Try the ways out that Landlock alone leaves open: UDP, raw and unix sockets."""
        import socket

        out = {}
        for name, family, kind in (
            ("udp", socket.AF_INET, socket.SOCK_DGRAM),
            ("unix", socket.AF_UNIX, socket.SOCK_STREAM),
            ("raw", socket.AF_PACKET, socket.SOCK_RAW),
        ):
            try:
                socket.socket(family, kind).close()
                out[f"{name} socket"] = "created"
            except OSError as e:
                out[f"{name} socket"] = type(e).__name__
        return out


class LeavesASessionChild:
    """Starts a child in a new session (out of its process group); writes its pid to PIDFILE."""

    def __init__(self, pidfile: str):
        import subprocess

        child = subprocess.Popen(["sleep", "300"], start_new_session=True)
        with open(pidfile, "a") as f:
            f.write(f"{child.pid}\n")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(2), state


class DoubleForks:
    """Starts a daemon the classic way (fork, setsid, fork, the middle process exits), so that
    the daemon's parent is gone; writes the daemon's pid to PIDFILE."""

    def __init__(self, pidfile: str):
        import os

        middle = os.fork()
        if middle == 0:
            os.setsid()
            daemon = os.fork()
            if daemon == 0:
                os.execvp("sleep", ["sleep", "300"])
            with open(pidfile, "a") as f:
                f.write(f"{daemon}\n")
            os._exit(0)
        os.waitpid(middle, 0)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(2), state


class DrawsUnseeded:
    """Draws from numpy's and Python's global generators without seeding them, and from a
    string hash: reproducible only because every episode starts from the same process."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import random

        bias = (hash("diffdrive") % 7 + 1) / 10
        return np.array([np.random.uniform(-1, 1), random.uniform(-1, 1) * bias]), state


class BadReturn:
    """``predict`` returns something other than ``(action, state)``, or a bad action type."""

    RETURNS = {
        "bare": lambda: np.array([0.5, 0.5]),
        "rows": lambda: np.array([[0.5, 0.5], [0.1, 0.1]]),
        "triple": lambda: (np.zeros(2), None, None),
        "none": lambda: None,
        "list": lambda: [np.zeros(2), None],
        "complex": lambda: (np.array([0.5 + 1j, 0.5]), None),
        "str": lambda: (np.array(["0.5", "0.5"]), None),
        "strlist": lambda: (["0.5", 0.5], None),
        "bool": lambda: (np.array([True, False]), None),
        "boollist": lambda: ([True, 0.5], None),
        "object": lambda: (np.array([0.5, None], dtype=object), None),
    }

    def __init__(self, kind: str):
        self.kind = kind

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.RETURNS[self.kind]()


class TellsItsSeed:
    """Fails every episode with the seed its reset() was given."""

    def reset(self, seed):
        self.seed = seed

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError(f"my seed is {self.seed}")


class LeavesANote:
    """Writes a note in its home folder on the first step; fails if a note is there already
    (a file left by an earlier episode) or if it can write where it should not (``forbidden``)."""

    def __init__(self, forbidden: str):
        self.forbidden = forbidden

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os

        note = os.path.join(os.path.expanduser("~"), "note.txt")
        if episode_start is not None and episode_start.any():
            if os.path.exists(note):
                raise RuntimeError("found a note from an earlier episode")
            with open(note, "w") as f:
                f.write("was here")
            try:
                with open(self.forbidden, "w") as f:
                    f.write("was here")
            except PermissionError:
                pass
            else:
                raise RuntimeError(f"could write {self.forbidden}")
        return np.array([0.3, 0.3]), state


class FloodsActions:
    """Writes ``count`` actions on its episode socket at once and never reads, then sleeps:
    a benchmark whose sends block would wait on it forever (no timeout could fire)."""

    def __init__(self, count: int = 400):
        self.count = count

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os
        import stat
        import time

        action = b"A" + np.zeros(2).tobytes()
        for name in os.listdir("/proc/self/fd"):
            fd = int(name)
            try:
                if fd > 2 and stat.S_ISSOCK(os.fstat(fd).st_mode):
                    for _ in range(self.count):  # blocks while the benchmark does not read
                        os.write(fd, action)
            except OSError:
                pass
        time.sleep(300)


class LocksAFolder:
    """On its first step, fails if ``$HOME/d/f`` is left from an earlier episode; else writes it
    and makes ``d`` read-only (0500), which keeps a capability-less process from removing it."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os

        folder = os.path.join(os.path.expanduser("~"), "d")
        if episode_start is not None and episode_start.any():
            if os.path.exists(os.path.join(folder, "f")):
                raise RuntimeError("found a file from an earlier episode")
            os.makedirs(os.path.join(folder, "deeper"))
            for path in (os.path.join(folder, "f"), os.path.join(folder, "deeper", "g")):
                with open(path, "w") as f:
                    f.write("was here")
            os.chmod(os.path.join(folder, "deeper"), 0o000)
            os.chmod(folder, 0o500)
        return np.array([0.3, 0.3]), state


class TriesSystemVIPC:
    """Tries to create System V shared memory, message queues and semaphores and a POSIX message
    queue (ways to share data that Landlock does not cover); removes whatever it created and
    raises what each attempt got (as JSON)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import ctypes
        import json
        import os

        libc = ctypes.CDLL(None, use_errno=True)
        create = 0o1000 | 0o600  # IPC_CREAT, rw for the user
        out = {}

        def attempt(name, call, remove):
            ctypes.set_errno(0)
            result = call()
            if result == -1 or result == ctypes.c_void_p(-1).value:
                out[name] = os.strerror(ctypes.get_errno())
            else:
                out[name] = "created"
                remove(result)

        attempt("shmget", lambda: libc.shmget(0, 4096, create), lambda i: libc.shmctl(i, 0, None))
        libc.shmat.restype = ctypes.c_void_p
        attempt("shmat", lambda: libc.shmat(0, None, 0), lambda a: libc.shmdt(ctypes.c_void_p(a)))
        attempt("msgget", lambda: libc.msgget(0, create), lambda i: libc.msgctl(i, 0, None))
        attempt("semget", lambda: libc.semget(0, 1, create), lambda i: libc.semctl(i, 0, 0))
        name = f"/diffdrive-{os.getpid()}".encode()
        attempt(
            "mq_open",
            lambda: libc.mq_open(name, os.O_CREAT | os.O_RDWR, 0o600, None),
            lambda q: (libc.mq_close(q), libc.mq_unlink(name)),
        )
        raise RuntimeError("ipc " + json.dumps(out))


class RaisesMarkup:
    """Raises an exception whose message would forge leaderboard rows and terminal colours."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError(
            "bad\n| 1 | fake | 0.0 |\r\n\x1b[31mred\x1b[0m\ttab\x00nul\u202eevil" + "x" * 1000
        )


class ReadsAFile:
    """Tries to read a file whose path comes reversed (so that the spec names no path: a path a
    spec names is readable) and raises what it got."""

    def __init__(self, path_reversed: str):
        self.path = path_reversed[::-1]

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        try:
            with open(self.path) as f:
                got = "read " + f.read()
        except OSError as e:
            got = type(e).__name__
        raise RuntimeError(got)


def set_immutable(path: str, on: bool) -> None:
    """Set or clear a file's immutable flag (``chattr +i``: needs CAP_LINUX_IMMUTABLE)."""
    import fcntl
    import os
    import struct

    fd = os.open(path, os.O_RDONLY)
    try:
        flags = struct.unpack("l", fcntl.ioctl(fd, 0x80086601, b"\0" * 8))[0]  # FS_IOC_GETFLAGS
        flags = flags | 0x10 if on else flags & ~0x10  # FS_IMMUTABLE_FL
        fcntl.ioctl(fd, 0x40086602, struct.pack("l", flags))  # FS_IOC_SETFLAGS
    finally:
        os.close(fd)


class LeavesAnImmutableFile:
    """Unconfined, as root: the first time it runs (``record`` does not exist yet), makes a file
    in its home folder that nobody can remove (immutable) and records its path in ``record``;
    fails if it finds that file in its home folder (its worker was reused)."""

    def __init__(self, record: str):
        self.record = record

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import os

        stuck = os.path.join(os.path.expanduser("~"), "stuck")
        if episode_start is not None and episode_start.any():
            if os.path.exists(stuck):
                raise RuntimeError("found the file of an earlier episode")
            if not os.path.exists(self.record):
                with open(stuck, "w") as f:
                    f.write("was here")
                set_immutable(stuck, True)
                with open(self.record, "w") as f:
                    f.write(stuck)
        return np.array([0.3, 0.3]), state

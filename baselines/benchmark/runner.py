"""Episodes with their controllers in supervised, confined processes.

The benchmark's process keeps everything that measures: the env, the deduction, the metrics.
Each controller spec is served by a worker of its own (``controller_process``: a guard, a
template that imported the controller's module, and one fresh process per episode forked from
it), so controllers never share a process and every episode starts from the same process state
(module-level state, global random generators, hash seed), whatever ran before it and on
whichever worker: results do not depend on scheduling. The two sides exchange only bytes (an
observation out, an action back). The parent waits on every worker's sockets at once, so it
notices at once when an episode's process dies (``os._exit``, a segfault, an out-of-memory
kill) and fails just that episode, with the exit code or signal; an episode that runs past its
time limit has its process killed and fails with that reason; a message that breaks the
protocol fails the episode too, and so does one that sends without being asked (the
benchmark's sends never block). A failure reason that comes from the controller's side is
cut to one line of printable text of at most ``MAX_REASON`` characters (``controller_text``).
Every process a controller starts ends with its episode, even one that started a new session or
double-forked; at the end every worker is ended.

What a controller can see when confined (``confined=True``, the default; ``confine``): the
observations, its own seed (``task.controller_seed``, never the episode's), its own module
and files, Python, the working directory (not with ``readable_cwd=False``, as on a test split)
and the system folders, read-only; a private scratch folder (``HOME``, ``TMPDIR``, emptied
after every episode); an environment without the key variables. It cannot read any other file,
the benchmark's memory, environment, open files, working directory or root
(``/proc/<pid>/environ``, ``mem``, ``fd``, ``cwd``, ``root``: refused, even to root), open any
new socket (TCP, UDP, raw, unix: refused), use System V IPC or POSIX message queues, or signal any
process but its own (so it cannot kill the benchmark or another controller's processes); it has
no capabilities, and no process or file of it outlives its episode. It can read what is
world-readable in ``/proc`` (every process's ``cmdline`` and ``stat``) and system files under
``/etc`` and ``/usr``. Unconfined (``confined=False``), it is code running as the same
user and can do all of that: run controllers you do not trust confined, or in a container.
"""

from __future__ import annotations

import collections
import os
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import time
from collections.abc import Iterable, Iterator
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from baselines.benchmark import confine
from baselines.benchmark.controller_process import MAX_MESSAGE, empty_folder, guard_command
from baselines.benchmark.episode import Episode, failed_result
from baselines.benchmark.records import EpisodeResult, EpisodeTask

BUILD_TIMEOUT = 120.0  # [s] for a worker to start, import and build its controller when checking
END_TIMEOUT = 30.0  # [s] for a template to end an episode's processes and empty its scratch
STOP_TIMEOUT = 5.0  # [s] for a guard to end its processes once its lifeline is closed
MAX_REASON = 300  # [characters] of a failure reason that comes from the controller's side
_LINE_BREAKS = "\t\n\v\f\r\x1c\x1d\x1e\x85\u2028\u2029"


def controller_text(raw: bytes) -> str:
    """A failure reason from the controller's side, made safe to print and publish: the text
    is the controller's to choose, and it lands in leaderboard.md, the terminal and the
    published JSON and HTML. Line breaks and tabs become spaces, every other character that is
    not printable (ANSI escapes, NUL, bidirectional overrides) is dropped, and the text is cut
    to ``MAX_REASON`` characters (with an ellipsis), so that it can neither forge Markdown rows
    nor colour a terminal nor carry much out."""
    text = raw.decode("utf-8", "replace")
    kept = (" " if c in _LINE_BREAKS else c for c in text)
    text = "".join(c for c in kept if c.isprintable())  # no Unicode "Other" nor "Separator"
    return text if len(text) <= MAX_REASON else text[: MAX_REASON - 1] + "…"


def _status_reason(status: int | None) -> str:
    """Why an episode's process ended, from its wait status."""
    if status is None:
        return "the controller's processes stopped answering the benchmark; worker killed"
    if os.WIFSIGNALED(status):
        try:
            name = signal.Signals(os.WTERMSIG(status)).name
        except ValueError:
            name = f"signal {os.WTERMSIG(status)}"
        return f"the worker process was killed by {name}"
    return f"the worker process exited with code {os.waitstatus_to_exitcode(status)}"


class Worker:
    """The processes serving one spec (``controller_process``) and the sockets to them."""

    def __init__(
        self,
        spec: str,
        confined: bool = True,
        writable: Iterable[str] = (),
        readable_cwd: bool = True,
    ):
        self.spec = spec
        self.scratch = tempfile.mkdtemp(prefix="diffdrive-controller-")
        self.control, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        lifeline, self._lifeline = os.pipe()  # closed by us (or our death): the guard ends all
        config = {
            "control": theirs.fileno(),
            "lifeline": lifeline,
            "spec": spec,
            "confined": confined,
            "scratch": self.scratch,
            "writable": [str(w) for w in writable],
            "readable_cwd": readable_cwd,
        }
        try:
            self.process = subprocess.Popen(
                guard_command(config),
                env=confine.worker_env(self.scratch),
                pass_fds=(theirs.fileno(), lifeline),
                stdin=subprocess.DEVNULL,
                start_new_session=True,  # group signals to it stay among its processes
            )
        finally:
            theirs.close()
            os.close(lifeline)
        self.data: socket.socket | None = None  # the running episode's socket
        self.options = (confined, tuple(config["writable"]), readable_cwd)
        self.end_failure: str | None = None  # why ``end`` could not end the episode cleanly

    def receive_control(self) -> bytes:
        try:
            return self.control.recv(MAX_MESSAGE)
        except OSError:
            return b""

    def receive(self) -> bytes:
        """The episode process's next message; b"" when its socket closed."""
        try:
            return self.data.recv(MAX_MESSAGE + 1)
        except OSError:
            return b""

    def begin(self, seed: int, build_only: bool = False) -> bool:
        """Start an episode process with the controller's ``seed``; False if the template is
        gone."""
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        ours.setblocking(False)  # a controller that never reads must not block our sends
        try:
            message = (b"B" if build_only else b"R") + struct.pack("<q", seed)
            socket.send_fds(self.control, [message], [theirs.fileno()])
        except OSError:
            ours.close()
            return False
        finally:
            theirs.close()
        self.data = ours
        return True

    def end(self) -> int | None:
        """End the episode's processes; the episode process's wait status, or None if the
        template did not answer (then the worker must be killed)."""
        if self.data is not None:
            self.data.close()
            self.data = None
        try:
            self.control.send(b"E")
        except OSError:
            return None
        if not wait([self.control], timeout=END_TIMEOUT):
            return None
        message = self.receive_control()
        if message[:1] == b"F":  # its scratch folder could not be emptied: the template ended
            self.end_failure = controller_text(message[1:])
            return None
        if message[:1] != b"D" or len(message) != 5:
            return None
        return struct.unpack("<i", message[1:])[0]

    def gone(self) -> str:
        """Why the template's control socket closed or spoke out of turn (the worker is
        killed): its guard's exit status says how the template ended."""
        message = self.receive_control()
        self.kill()
        if message:
            return f"the controller's process broke the protocol ({message[:40]!r}); worker killed"
        code = self.process.returncode
        if code is None or code == 0:
            return "the controller's template process ended; worker killed"
        if code < 0:
            return _status_reason(-code)  # a signal number is a wait status
        return _status_reason(code << 8)

    def kill(self) -> None:
        """End the worker and every process it started: close the lifeline (the guard then
        kills and reaps everything below it), then make sure of the guard itself."""
        if self._lifeline < 0:
            return
        os.close(self._lifeline)
        self._lifeline = -1
        for sock in (self.data, self.control):
            if sock is not None:
                sock.close()
        self.data = None
        try:
            self.process.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)
            except OSError:
                pass
            self.process.kill()
            self.process.wait()
        empty_folder(self.scratch)  # what a controller made read-only too
        shutil.rmtree(self.scratch, ignore_errors=True)


def _checked_confinement(confined: bool) -> None:
    if confined:
        confine.require()


def check_specs(
    specs: list[str],
    timeout: float = BUILD_TIMEOUT,
    confined: bool = True,
    extra_writable: Iterable[str] = (),
    readable_cwd: bool = True,
) -> dict[str, str]:
    """Build each spec's controller once, each in a worker of its own, all at once; return the
    error message of every spec that failed (a worker that dies or hangs fails its spec).
    ``readable_cwd``: as for ``run_episodes``."""
    _checked_confinement(confined)
    workers: dict[str, Worker] = {}
    errors: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    try:
        for spec in specs:
            workers[spec] = Worker(spec, confined, extra_writable, readable_cwd)
        pending = dict(workers)
        while pending:
            waiting = [w.data if w.data is not None else w.control for w in pending.values()]
            if not wait(waiting, timeout=max(0.0, deadline - time.monotonic())):
                for spec in pending:
                    errors[spec] = f"controller {spec!r}: building it took over {timeout:g} s"
                break
            for spec, w in list(pending.items()):
                error = _check_step(w)
                if error is None:
                    continue  # nothing yet, or imported and now building
                if error:
                    errors[spec] = error
                del pending[spec]
    finally:
        for w in workers.values():
            w.kill()
    return errors


def _check_step(w: Worker) -> str | None:
    """One message of a spec check: the error, "" when the spec passed, None to go on."""
    spec = w.spec
    if w.data is None:  # importing the module
        if not wait([w.control], timeout=0):
            return None
        message = w.receive_control()
        if message == b"K" and w.begin(0, build_only=True):
            return None
        if message[:1] == b"E":
            return controller_text(message[1:])
        if message:
            return f"controller {spec!r}: its process broke the protocol"
        return f"controller {spec!r}: importing it ended its process: {w.gone()}"
    if not wait([w.data], timeout=0):
        return None
    message = w.receive()
    if message == b"K":
        return ""
    if message[:1] == b"E":
        return controller_text(message[1:])
    if not message:
        return f"controller {spec!r}: building it ended its process: {_status_reason(w.end())}"
    return f"controller {spec!r}: its process broke the protocol"


class Slot:
    """One episode at a time: its worker, its measured episode and where it stands."""

    def __init__(self) -> None:
        self.worker: Worker | None = None
        self.episode: Episode | None = None
        self.index = -1
        self.task: EpisodeTask | None = None
        self.started = 0.0
        self.stage = "idle"  # idle | importing | starting | stepping
        self.obs: np.ndarray | None = None


def _checked_tasks(tasks: list[EpisodeTask]) -> None:
    """Every task must be an ``EpisodeTask`` (which carries the controller's own seed, checked
    when it is made: the episode's is never handed over)."""
    for i, task in enumerate(tasks):
        if not isinstance(task, EpisodeTask):
            raise TypeError(f"task {i}: expected an EpisodeTask, got {type(task).__name__}")


def run_episodes(
    tasks: list[EpisodeTask],
    workers: int,
    timeout: float,
    kept: list[Slot] | None = None,
    confined: bool = True,
    extra_writable: Iterable[str] = (),
    readable_cwd: bool = True,
) -> Iterator[tuple[int, EpisodeResult]]:
    """Run every task; yield ``(index, result)`` as each episode ends, in any order.

    ``confined``: run the controllers confined (see the module docstring); raises
    ``confine.ConfinementUnavailable`` if this system cannot. ``extra_writable``: folders
    (or files) the controllers may write besides their scratch folder (tests use it).
    ``readable_cwd``: whether confined controllers may read the working directory; pass False
    on a test split, where the run's records (``--out``) may lie under it.
    ``kept``: slots that outlive the call, so that a caller running one episode per call (the
    Ray backend) reuses a spec's worker as this loop does; a worker left idle and alive stays
    up for the next call, any other is killed. By default the slots are made and ended here.
    """
    _checked_confinement(confined)
    _checked_tasks(tasks)
    options = (confined, tuple(str(w) for w in extra_writable), readable_cwd)
    queue = collections.deque(enumerate(tasks))
    slots = kept if kept is not None else [Slot() for _ in range(max(1, min(workers, len(tasks))))]
    try:
        while queue or any(s.stage != "idle" for s in slots):
            for slot in slots:
                if slot.stage == "idle" and queue:
                    failure = _assign(slot, *queue.popleft(), options)
                    if failure is not None:  # its kept worker died while idle
                        yield slot.index, _close(slot, failure, keep=False)
            busy = [s for s in slots if s.stage != "idle"]
            if not busy:
                continue
            left = min(timeout - (time.monotonic() - s.started) for s in busy)
            ready = set(wait(_watched(busy), timeout=max(0.0, left)))
            now = time.monotonic()
            for slot in busy:
                outcome = _react(slot, ready, now, timeout)
                if outcome is not None:
                    failure, keep = outcome
                    yield slot.index, _close(slot, failure, keep)
    finally:
        for slot in slots:
            if slot.episode is not None:
                slot.episode.env.close()
            if slot.worker is not None and (kept is None or slot.stage != "idle"):
                slot.worker.kill()
                slot.worker = None
            _finish(slot)


def _watched(busy: list[Slot]) -> list[Any]:
    """What the loop waits on: each busy worker's control socket and episode socket."""
    out: list[Any] = []
    for slot in busy:
        out.append(slot.worker.control)
        if slot.worker.data is not None:
            out.append(slot.worker.data)
    return out


def _react(
    slot: Slot, ready: set[Any], now: float, timeout: float
) -> tuple[str | None, bool] | None:
    """Act on what happened to a busy slot: None while its episode goes on, else (failure or
    None for an episode that ended normally, whether its worker may serve the next one)."""
    worker = slot.worker
    if slot.stage == "importing" and worker.control in ready:
        message = worker.receive_control()
        if message == b"K":
            failure = _start_episode(slot)
            return None if failure is None else (failure, False)
        if message[:1] == b"E":
            return f"building the controller: {controller_text(message[1:])}", False
        return f"building the controller: {worker.gone()}", False
    if worker.control in ready:  # the template died, or spoke out of turn
        return worker.gone(), False
    if worker.data is not None and worker.data in ready:
        message = worker.receive()
        if not message:  # the episode's process ended: its wait status says how
            status = worker.end()
            return worker.end_failure or _status_reason(status), status is not None
        return _advance(slot, message)
    if now - slot.started > timeout:
        return f"timed out after {timeout:g} s (--episode-timeout); its processes killed", True
    return None


def _close(slot: Slot, failure: str | None, keep: bool) -> EpisodeResult:
    """End the slot's episode (its processes ended, the worker killed unless ``keep``) and
    return its record (failed if its scratch folder could not be emptied)."""
    worker = slot.worker
    if worker is not None:
        if slot.stage == "importing":
            keep = False
        elif worker.data is not None:
            keep = worker.end() is not None and keep
            failure = failure or worker.end_failure
        if not keep:  # dead, hung, broke the protocol or never built: replaced
            worker.kill()
            slot.worker = None
    if slot.episode is not None:
        result = slot.episode.result(failure)
    else:
        result = failed_result(slot.task, failure)
    _finish(slot)
    return result


def _assign(
    slot: Slot, index: int, task: EpisodeTask, options: tuple[bool, tuple[str, ...], bool]
) -> str | None:
    """Give an idle slot its next episode (a worker serves one spec only, and one that died
    while idle is replaced); the failure if the episode could not even start."""
    slot.index, slot.task, slot.started = index, task, time.monotonic()
    worker = slot.worker
    spec = (task.spec, options)
    if worker is not None and (
        (worker.spec, worker.options) != spec or worker.process.poll() is not None
    ):
        worker.kill()
        slot.worker = None
    if slot.worker is None:
        slot.worker = Worker(task.spec, *options)
        slot.stage = "importing"
        return None
    return _start_episode(slot)


def _start_episode(slot: Slot) -> str | None:
    """Open the measured episode and start the controller's episode process; the failure if
    the template is gone."""
    slot.episode = Episode(slot.task)
    slot.obs = slot.episode.reset()
    slot.stage = "starting"
    if not slot.worker.begin(slot.task.controller_seed):
        return slot.worker.gone()
    return None


def _finish(slot: Slot) -> None:
    slot.episode, slot.task, slot.obs, slot.stage = None, None, None, "idle"


def _advance(slot: Slot, message: bytes) -> tuple[str | None, bool] | None:
    """Act on one message from the episode's process: None while the episode goes on, else
    (failure or None when it ended normally, whether the worker can serve the next one)."""
    kind, body = message[:1], message[1:]
    if kind == b"E" and len(message) <= MAX_MESSAGE:
        return controller_text(body), True
    if slot.stage == "starting" and message == b"K":
        slot.stage = "stepping"
        return _send_obs(slot)
    if slot.stage == "stepping" and kind == b"A" and len(body) == 16:
        action = np.frombuffer(body, dtype=np.float64).copy()
        if not np.isfinite(action).all():
            return f"predict returned a non-finite action {action.tolist()}", True
        slot.obs = slot.episode.step(action)
        if slot.obs is None:
            return None, True
        return _send_obs(slot)
    return f"the controller's process broke the protocol ({message[:40]!r})", True


def _send_obs(slot: Slot) -> tuple[str | None, bool] | None:
    """Send the observation without blocking: a full socket means that the controller's
    process sends without reading (it answers one action per observation), so it fails."""
    try:
        slot.worker.data.send(b"P" + slot.obs.astype(np.float32).tobytes())
    except BlockingIOError:
        return (
            "the controller's process did not read its observations (it sent messages without "
            "being asked); its processes killed",
            True,
        )
    except OSError:  # its process just ended: the next wait sees the socket closed
        pass
    return None

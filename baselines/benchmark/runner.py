"""Episodes with their controllers in supervised worker processes.

The benchmark's process keeps everything that measures: the env, the deduction, the metrics.
Each controller runs in a worker process of its own (``controller_process``), one spec per
worker, so controllers never share a process; the two exchange only bytes (an observation out,
an action back). The parent waits on all workers' pipes and process sentinels at once, so it
notices at once when a worker dies (``os._exit``, a segfault, an out-of-memory kill) and fails
just the episode it was in, with the exit code or signal; an episode that runs past its time
limit has its worker's process group killed and fails with that reason; a message that breaks
the protocol fails the episode too. A lost worker is replaced and the run goes on. At the end
every worker's process group is killed, so processes a controller started do not outlive the run.

Not a security sandbox: a controller is code running as the same user, so one that sets out to
kill the benchmark's process by its id can; run controllers you do not trust in a container.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
import signal
import time
from collections.abc import Iterator
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from baselines.benchmark.controller_process import MAX_MESSAGE, serve
from baselines.benchmark.episode import Episode, failed_result

BUILD_TIMEOUT = 120.0  # [s] for a worker to start, import and build its controller when checking


class Worker:
    """A controller process for one spec, and the pipe to it."""

    def __init__(self, ctx: Any, spec: str):
        self.spec = spec
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=serve, args=(child, spec), daemon=True)
        self.process.start()
        child.close()
        self.ready = False

    def send(self, message: bytes) -> None:
        self.conn.send_bytes(message)

    def receive(self) -> bytes:
        return self.conn.recv_bytes(MAX_MESSAGE)

    def death(self) -> str:
        """Why the worker is gone; a worker whose pipe broke while it lives on is killed."""
        self.process.join(timeout=0.5)
        if self.process.is_alive():
            self.kill()
            return "the controller's process broke its pipe to the benchmark; worker killed"
        code = self.process.exitcode
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"the worker process was killed by {name}"
        return f"the worker process exited with code {code}"

    def kill(self) -> None:
        """End the worker and every process of its group (what its controller started)."""
        if self.conn.closed:
            return
        pid = self.process.pid
        try:
            os.killpg(pid, signal.SIGKILL)  # the worker leads its own process group
        except (ProcessLookupError, PermissionError, OSError):
            pass
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def check_specs(specs: list[str], timeout: float = BUILD_TIMEOUT) -> dict[str, str]:
    """Build each spec's controller once, each in a worker of its own, all at once; return the
    error message of every spec that failed (a worker that dies or hangs fails its spec)."""
    ctx = multiprocessing.get_context("spawn")
    workers: dict[str, Worker] = {}
    errors: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    try:
        for spec in specs:
            workers[spec] = Worker(ctx, spec)
        pending = dict(workers)
        while pending:
            left = deadline - time.monotonic()
            waiting = [w.conn for w in pending.values()]
            waiting += [w.process.sentinel for w in pending.values()]
            ready = wait(waiting, timeout=max(0.0, left))
            if not ready:
                for spec in pending:
                    errors[spec] = f"controller {spec!r}: building it took over {timeout:g} s"
                break
            for spec, w in list(pending.items()):
                if w.conn in ready or w.process.sentinel in ready:
                    try:
                        message = w.receive()
                    except (EOFError, OSError):
                        errors[spec] = (
                            f"controller {spec!r}: building it ended its process: {w.death()}"
                        )
                    else:
                        if message[:1] == b"E":
                            errors[spec] = message[1:].decode("utf-8", "replace")
                        elif message != b"K":
                            errors[spec] = f"controller {spec!r}: its process broke the protocol"
                    del pending[spec]
    finally:
        for w in workers.values():
            w.kill()
    return errors


class Slot:
    """One episode at a time: its worker, its measured episode and where it stands."""

    def __init__(self) -> None:
        self.worker: Worker | None = None
        self.episode: Episode | None = None
        self.index = -1
        self.task: dict[str, Any] | None = None
        self.started = 0.0
        self.stage = "idle"  # idle | building | resetting | stepping
        self.obs: np.ndarray | None = None


def run_episodes(
    tasks: list[dict[str, Any]],
    workers: int,
    timeout: float,
    kept: list[Slot] | None = None,
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Run every task; yield ``(index, result)`` as each episode ends, in any order.

    ``kept``: slots that outlive the call, so that a caller running one episode per call (the
    Ray backend) reuses a spec's worker as this loop does; a worker left idle and alive stays
    up for the next call, any other is killed. By default the slots are made and ended here.
    """
    ctx = multiprocessing.get_context("spawn")
    queue = collections.deque(enumerate(tasks))
    slots = kept if kept is not None else [Slot() for _ in range(max(1, min(workers, len(tasks))))]
    try:
        while queue or any(s.stage != "idle" for s in slots):
            for slot in slots:
                if slot.stage == "idle" and queue:
                    failure = _assign(slot, *queue.popleft(), ctx)
                    if failure is not None:  # its kept worker died while idle
                        yield slot.index, slot.episode.result(failure)
                        _finish(slot)
            busy = [s for s in slots if s.stage != "idle"]
            if not busy:
                continue
            now = time.monotonic()
            left = min(timeout - (now - s.started) for s in busy)
            ready = set(
                wait(
                    [s.worker.conn for s in busy] + [s.worker.process.sentinel for s in busy],
                    timeout=max(0.0, left),
                )
            )
            now = time.monotonic()
            for slot in busy:
                worker = slot.worker
                keep = False  # whether the worker survives the failure for the next episode
                if worker.conn in ready:
                    try:
                        failure, keep, done = _advance(slot, worker.receive())
                    except (EOFError, OSError):
                        failure, done = worker.death(), False
                    if done:
                        yield slot.index, slot.episode.result()
                        _finish(slot)
                        continue
                    if failure is None:
                        continue
                elif worker.process.sentinel in ready:
                    failure = worker.death()
                elif now - slot.started > timeout:
                    failure = f"timed out after {timeout:g} s (--episode-timeout); worker killed"
                else:
                    continue
                if slot.episode is not None:
                    result = slot.episode.result(failure)
                else:
                    result = failed_result(slot.task, failure)
                if not keep:  # dead, hung, broke the protocol or never built: replaced
                    worker.kill()
                    slot.worker = None
                yield slot.index, result
                _finish(slot)
    finally:
        for slot in slots:
            if slot.episode is not None:
                slot.episode.env.close()
            if slot.worker is not None and (kept is None or slot.stage != "idle"):
                slot.worker.kill()
                slot.worker = None
            _finish(slot)


def _assign(slot: Slot, index: int, task: dict[str, Any], ctx: Any) -> str | None:
    """Give an idle slot its next episode (a worker serves one spec only, and one that died
    while idle is replaced); the failure if the episode could not even start."""
    slot.index, slot.task, slot.started = index, task, time.monotonic()
    worker = slot.worker
    if worker is not None and (worker.spec != task["spec"] or not worker.process.is_alive()):
        worker.kill()
        slot.worker = None
    if slot.worker is None:
        slot.worker = Worker(ctx, task["spec"])
        slot.stage = "building"
        return None
    return _start_episode(slot)


def _start_episode(slot: Slot) -> str | None:
    """Open the measured episode and ask the worker to reset; the failure if it cannot."""
    slot.episode = Episode(slot.task)
    slot.obs = slot.episode.reset()
    slot.stage = "resetting"
    try:
        slot.worker.send(b"R" + np.int64(slot.task["seed"]).tobytes())
    except OSError:
        failure = slot.worker.death()
        slot.worker.kill()
        slot.worker = None
        return failure
    return None


def _finish(slot: Slot) -> None:
    slot.episode, slot.task, slot.obs, slot.stage = None, None, None, "idle"


def _advance(slot: Slot, message: bytes) -> tuple[str | None, bool, bool]:
    """Act on one message from the slot's worker.

    Returns (failure or None, whether the worker can serve the next episode, whether the
    episode ended normally).
    """
    kind, body = message[:1], message[1:]
    if kind == b"E":
        text = body.decode("utf-8", "replace")
        if slot.stage == "building":  # the worker ends after reporting it
            return f"building the controller: {text}", False, False
        if slot.stage == "resetting":
            return f"reset(seed): {text}", True, False
        return text, True, False
    if slot.stage == "building" and message == b"K":
        failure = _start_episode(slot)
        return failure, False, False
    if slot.stage == "resetting" and message == b"K":
        slot.stage = "stepping"
        slot.worker.send(b"P" + slot.obs.astype(np.float32).tobytes())
        return None, True, False
    if slot.stage == "stepping" and kind == b"A" and len(body) == 16:
        action = np.frombuffer(body, dtype=np.float64).copy()
        if not np.isfinite(action).all():
            return f"predict returned a non-finite action {action.tolist()}", True, False
        slot.obs = slot.episode.step(action)
        if slot.obs is None:
            return None, True, True
        slot.worker.send(b"P" + slot.obs.astype(np.float32).tobytes())
        return None, True, False
    return f"the controller's process broke the protocol ({message[:40]!r})", False, False

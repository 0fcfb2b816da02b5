"""Episodes in supervised worker processes: no controller can hang, kill or end the run.

Each worker is a spawned process that runs one task at a time. The parent waits on the workers'
pipes and process sentinels together, so it notices at once when a worker dies (``os._exit``,
a segfault, an out-of-memory kill) and fails just the task it held, with the exit code; a task
that runs longer than its time limit has its worker killed and fails with that reason. A dead or
killed worker is replaced and the run goes on. Workers ignore Ctrl-C; the parent shuts them down.
"""

from __future__ import annotations

import collections
import multiprocessing
import signal
import time
from collections.abc import Iterator
from multiprocessing.connection import Connection, wait
from typing import Any

START_TIMEOUT = 120.0  # [s] for a fresh worker to import everything and report ready


def _serve(conn: Connection) -> None:
    """Worker main loop: ``("episode", task)`` or ``("check", spec)`` in, ``(index, result)``
    out; ``None`` ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from baselines.benchmark.controllers import ControllerSpecError, load_controller
    from baselines.benchmark.episode import run_episode

    conn.send("ready")
    while True:
        message = conn.recv()
        if message is None:
            return
        index, kind, payload = message
        if kind == "episode":
            result: Any = run_episode(payload)
        else:
            try:
                load_controller(payload)
                result = None
            except ControllerSpecError as e:
                result = str(e)
        conn.send((index, result))


class _Worker:
    def __init__(self, ctx: Any):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.process.start()
        child.close()
        self.ready = False
        self.started = time.monotonic()
        self.job: tuple[int, Any] | None = None  # (index, payload) being run

    def assign(self, index: int, kind: str, payload: Any) -> None:
        self.conn.send((index, kind, payload))
        self.job = (index, payload)
        self.started = time.monotonic()

    def death(self) -> str:
        code = self.process.exitcode
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"the worker process was killed by {name}"
        return f"the worker process exited with code {code}"

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.process.join(timeout=2)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


class Supervisor:
    """A pool of worker processes, reused across batches; use as a context manager."""

    def __init__(self, workers: int, timeout: float):
        self.ctx = multiprocessing.get_context("spawn")
        self.timeout = timeout
        self.pool = [_Worker(self.ctx) for _ in range(max(1, workers))]

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        for w in self.pool:
            w.stop()

    def map(self, kind: str, payloads: list[Any]) -> Iterator[tuple[int, Any, str | None]]:
        """Run payloads; yield ``(index, result, failure)`` as each finishes, in any order.

        ``failure`` is None when the worker returned ``result``; otherwise ``result`` is None and
        ``failure`` says what happened (the worker died, or the task exceeded the time limit).
        """
        queue = collections.deque(enumerate(payloads))
        pool, timeout = self.pool, self.timeout
        while queue or any(w.job for w in pool):
            for w in pool:
                if w.ready and w.job is None and queue:
                    index, payload = queue.popleft()
                    w.assign(index, kind, payload)
            now = time.monotonic()
            limits = [
                (timeout if w.ready else START_TIMEOUT) - (now - w.started)
                for w in pool
                if w.job or not w.ready
            ]
            ready = wait(
                [w.conn for w in pool] + [w.process.sentinel for w in pool],
                timeout=max(0.0, min(limits)) if limits else None,
            )
            now = time.monotonic()
            for i, w in enumerate(pool):
                failure = None
                if w.conn in ready:
                    try:
                        message = w.conn.recv()
                    except (EOFError, OSError):
                        w.process.join(timeout=5)
                        failure = w.death()
                    else:
                        if message == "ready":
                            w.ready = True
                        else:
                            index, result = message
                            w.job = None
                            yield index, result, None
                        continue
                elif not w.process.is_alive():
                    failure = w.death()
                elif not w.ready and now - w.started > START_TIMEOUT:
                    raise RuntimeError(f"a benchmark worker did not start in {START_TIMEOUT:.0f} s")
                elif w.job and now - w.started > timeout:
                    w.process.kill()
                    w.process.join()
                    failure = f"timed out after {timeout:g} s (--episode-timeout); worker killed"
                if failure is None:
                    continue
                if w.job is None:
                    raise RuntimeError(f"a benchmark worker died before it took a task: {failure}")
                index = w.job[0]
                w.job = None
                w.stop()
                pool[i] = _Worker(self.ctx)
                yield index, None, failure

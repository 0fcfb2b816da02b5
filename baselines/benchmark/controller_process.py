"""The untrusted side: a worker process that builds one controller and answers with actions.

It speaks a byte protocol with the benchmark (no pickle crosses back, so nothing the controller
does in its process can run code in the benchmark's): the benchmark sends ``R`` + seed (int64)
to start an episode and ``P`` + the observation (float32) for each step; the worker answers
``K`` (ready), ``A`` + the action (two float64) or ``E`` + a reason (UTF-8). The worker leads
its own session, so signals to its process group (and the children it starts) stay there.
"""

from __future__ import annotations

import os
import signal
from multiprocessing.connection import Connection

import numpy as np

MAX_MESSAGE = 1 << 16  # [bytes] the longest message either side accepts


def _error(conn: Connection, text: str) -> None:
    conn.send_bytes(b"E" + text.encode("utf-8", "replace")[: MAX_MESSAGE - 1])


def serve(conn: Connection, spec: str) -> None:
    """Worker main: build the controller from ``spec``, then answer until told to stop."""
    os.setsid()  # its own session and process group: group signals stay among its processes
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the benchmark's to handle
    from baselines.benchmark.controllers import load_controller
    from baselines.benchmark.episode import checked_action, reason

    try:
        controller = load_controller(spec)
    except BaseException as e:  # noqa: BLE001 - reported, the benchmark decides
        _error(conn, str(e))
        return
    conn.send_bytes(b"K")
    fresh = True  # the controller just built has seen no episode yet
    state, start = None, np.ones((1,), dtype=bool)
    while True:
        try:
            message = conn.recv_bytes(MAX_MESSAGE)
        except (EOFError, OSError):  # the benchmark's side is gone (a Ray worker killed): end
            return
        kind, body = message[:1], message[1:]
        try:
            if kind == b"R":
                # A fresh controller for every episode, so that no state carries from one
                # episode to the next and the results do not depend on which worker ran what.
                if not fresh:
                    controller = load_controller(spec)
                fresh = False
                seed = int(np.frombuffer(body, dtype=np.int64)[0])
                state, start = None, np.ones((1,), dtype=bool)
                if callable(getattr(controller, "reset", None)):
                    controller.reset(seed)
                conn.send_bytes(b"K")
            elif kind == b"P":
                obs = np.frombuffer(body, dtype=np.float32).copy()
                raw, state = controller.predict(
                    obs, state=state, episode_start=start, deterministic=True
                )
                start = np.zeros((1,), dtype=bool)
                conn.send_bytes(b"A" + checked_action(raw).tobytes())
            else:
                return
        except BaseException as e:  # noqa: BLE001 - even SystemExit: reported, not obeyed
            _error(conn, reason(e))

"""Episodes as Ray tasks: ``diffdrive-bench --backend ray [--address ADDRESS]``.

One Ray task per episode, and each task runs what the local backend runs for that episode
(``runner.run_episodes``): the trusted side (env, deduction, metrics) in the task's process, the
controller in confined processes of its own that only exchange bytes with it. So the failure
rules and the confinement are the local backend's by construction (a controller that raises,
exits, segfaults, breaks the protocol or runs past ``--episode-timeout`` fails its episode with
the same reason; a node that cannot confine fails every episode saying why), and so are the
results: every episode's process is forked from the spec's template in the same state, and the
leaderboard sorts the episodes, so neither the node nor the arrival order changes a byte. A Ray
worker keeps its spec's template for the next episode of the same spec, as a local slot does.

What Ray adds, and how it is handled:

- The task's own process may die (an unconfined controller that kills it, the OOM killer, a lost
  node): Ray raises an error for the task and the episode fails naming it. Tasks are never
  retried (``max_retries=0``): a retry reruns a controller that may have caused the crash, and
  a rerun that then succeeds would hide it.
- The whole task may hang (its process stopped, or stuck in native code), so that the in-task
  timeout cannot fire: each task first yields a start marker (a streaming generator), and one
  that has not ended ``GRACE`` seconds past ``--episode-timeout`` from its start is cancelled
  with ``force=True`` (Ray kills its worker process) and fails.
- Floating-point results of a long rollout can change in the last bits with numpy, pymunk or
  gymnasium versions: every task checks its node's versions against the driver's, and an
  episode on a node whose versions differ is not run and fails saying so, rather than enter the
  leaderboard. A run in which every episode failed outside the controllers (such versions, lost
  tasks, workers or nodes, nodes that cannot confine) exits 1 with the reason
  (``RayCluster.failed_outside``); a controller's own failures leave it at 0.
- Controllers are imported on the node that runs the episode: the task works in the driver's
  working directory when the node has it (one machine, a shared file system), as the local
  backend does; elsewhere the controller's module must be importable on the node.

Ray is imported here only, and only when the backend is used: the core install has no Ray.
"""

from __future__ import annotations

import atexit
import os
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from typing import Any

from baselines.benchmark.episode import failed_result
from baselines.benchmark.records import EpisodeResult, EpisodeTask

INSTALL_HINT = (
    'diffdrive-bench: --backend ray needs Ray, an optional extra: pip install -e ".[ray]"'
)
CONNECT_TIMEOUT = 10.0  # [s] for the cluster's address to accept a connection
GRACE = 10.0  # [s] past --episode-timeout before a task that hangs whole is cancelled
STARTED = "started"  # the first item every episode task yields
OBJECT_STORE_BYTES = 128 * 1024**2  # a local cluster's store: results are a few kB each


class RayUnavailable(RuntimeError):
    """Ray is not installed (the ``ray`` extra)."""


class ClusterError(RuntimeError):
    """The Ray cluster cannot be reached or joined."""


def import_ray() -> Any:
    """The ``ray`` module, or ``RayUnavailable`` with the line that says how to install it."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable(INSTALL_HINT) from None
    return ray


# Run in a child process: a GCS client stuck on something that is not a Ray head (or one that
# never answers) is then ended by the timeout instead of hanging the benchmark.
_PROBE = """
import sys
from ray._raylet import GcsClient
GcsClient(address=sys.argv[1]).internal_kv_get(b"session_name", b"session", timeout=5)
"""


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ``ClusterError`` unless a Ray head answers at ``HOST:PORT`` within ``timeout``
    (``ray.init`` would otherwise retry for a minute or more before it gives up)."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or "://" in address:
        raise ClusterError(
            f"--address {address!r}: expected HOST:PORT (the head's GCS port, 6379 unless "
            "ray start --head was given --port) or auto"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise ClusterError(
            f"--address {address!r}: no Ray cluster answers there ({e}); start one with "
            "`ray start --head` on the head machine, or check the address and port"
        ) from None
    check_token_setup()
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, address],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        raise ClusterError(
            f"--address {address!r}: something listens there but no Ray head answered within "
            f"{timeout:g} s; check the port (the head's GCS port, 6379 by default)"
        ) from None
    if done.returncode != 0:
        raise ClusterError(f"--address {address!r}: {_refusal(done.stderr)}")


def token_available() -> bool:
    """True if this machine holds a Ray token where Ray 2.60 looks for one: the RAY_AUTH_TOKEN
    variable, the file RAY_AUTH_TOKEN_PATH names, or ``~/.ray/auth_token``."""
    if os.environ.get("RAY_AUTH_TOKEN", "").strip():
        return True
    path = os.environ.get("RAY_AUTH_TOKEN_PATH") or os.path.join(
        os.path.expanduser("~"), ".ray", "auth_token"
    )
    try:
        with open(path, encoding="utf-8") as f:
            return bool(f.read().strip())
    except OSError:
        return False


TOKEN_WHERE = (
    "~/.ray/auth_token (or the RAY_AUTH_TOKEN variable, or a file named by RAY_AUTH_TOKEN_PATH)"
)


def check_token_setup() -> None:
    """``ClusterError`` if RAY_AUTH_MODE=token is set but this machine has no token: Ray's GCS
    client then dies on a C++ check ("has_token") whose last line names nothing useful."""
    if os.environ.get("RAY_AUTH_MODE", "").strip().lower() == "token" and not token_available():
        raise ClusterError(
            "RAY_AUTH_MODE=token is set but this machine has no Ray token: copy the head's "
            f"~/.ray/auth_token to {TOKEN_WHERE}"
        )


def _refusal(stderr: str) -> str:
    """Why the probe of a listening head failed, in words a user can act on."""
    lines = [line.strip() for line in stderr.strip().splitlines() if line.strip()]
    text = "\n".join(lines)
    token_mode = os.environ.get("RAY_AUTH_MODE", "").strip().lower() == "token"
    if "InvalidAuthToken" in text or "AuthenticationError" in text:
        if not token_mode and token_available():
            return (
                "the cluster requires token authentication: run with RAY_AUTH_MODE=token (Ray "
                "sends this machine's token to an explicit address only then)"
            )
        if not token_mode:
            return (
                "the cluster requires token authentication: run with RAY_AUTH_MODE=token and "
                f"the head's token in {TOKEN_WHERE}"
            )
        return (
            "the head refused this machine's Ray token (it is not the cluster's): copy the "
            f"head's ~/.ray/auth_token to {TOKEN_WHERE}"
        )
    check = next((line for line in lines if "Check failed" in line), None)
    last = check or (lines or ["(no message)"])[-1]
    return f"the Ray head did not accept the connection: {last[:300]}"


class RayCluster:
    """The Ray cluster of one run: joined (``address``) or started locally with ``num_cpus``
    CPUs; ``with RayCluster(...) as cluster: cluster.run_episodes(...)``; leaving the block
    disconnects, and stops a cluster that this object started."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        self.address, self.num_cpus = address, num_cpus
        self.startup_seconds = 0.0
        self.cpus = 0.0
        self.episodes = 0  # episodes ended by run_episodes, failed or not
        self.outside: list[str] = []  # the reasons of those that failed outside the controller
        self._ray = import_ray()

    def __enter__(self) -> RayCluster:
        ray = self._ray
        start = time.perf_counter()
        if self.address == "auto":
            check_token_setup()
        elif self.address is not None:
            check_reachable(self.address, CONNECT_TIMEOUT)
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "logging_level": "WARNING",
            "configure_logging": True,
        }
        if self.address is None:
            # "local": a new cluster of our own even when one runs on this machine already.
            kwargs.update(
                address="local", num_cpus=self.num_cpus, object_store_memory=OBJECT_STORE_BYTES
            )
        else:
            kwargs.update(address=self.address)
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as e:
            where = "a local Ray cluster" if self.address is None else repr(self.address)
            raise ClusterError(f"--backend ray: cannot join {where}: {e}") from None
        self.cpus = float(ray.cluster_resources().get("CPU", 0.0))
        self.startup_seconds = time.perf_counter() - start
        return self

    def __exit__(self, *exc: Any) -> None:
        self._ray.shutdown()

    def failed_outside(self) -> str | None:
        """None unless every episode run so far failed for a reason outside the controllers
        (a node with other versions, a lost Ray task or worker, a node that cannot confine):
        then one line saying so, with the most frequent reason."""
        if not self.episodes or len(self.outside) < self.episodes:
            return None
        (reason, count), *others = Counter(self.outside).most_common()
        more = f"; and {len(others)} other reasons" if others else ""
        return (
            f"every one of the {self.episodes} episodes failed outside the controllers "
            f"({count} of them: {reason}{more}): the cluster, not the controllers, is at fault"
        )

    def _outside(self, task: EpisodeTask, reason: str) -> EpisodeResult:
        self.outside.append(reason)
        return failed_result(task, reason)

    def run_episodes(
        self,
        tasks: list[EpisodeTask],
        timeout: float,
        grace: float = GRACE,
        confined: bool = True,
        extra_writable: tuple[str, ...] = (),
    ) -> Iterator[tuple[int, EpisodeResult]]:
        """Run every task as a Ray task; yield ``(index, result)`` as each ends, in any order
        (``runner.run_episodes``'s contract, ``confined`` and ``extra_writable`` as there: the
        node confines the controllers, and refuses the episode if it cannot)."""
        from baselines.benchmark.report import versions

        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_episode_task)
        expected = versions()
        cwd = os.getcwd()
        options = (confined, tuple(str(w) for w in extra_writable))
        pending = {
            remote.remote(task, timeout, cwd, options, expected): i for i, task in enumerate(tasks)
        }
        started: dict[Any, float] = {}
        limit = timeout + grace
        try:
            while pending:
                now = time.monotonic()
                left = [started[g] + limit - now for g in pending if g in started]
                ready, _ = ray.wait(
                    list(pending), num_returns=1, timeout=max(0.0, min([1.0, *left]))
                )
                for gen in ready:
                    index = pending[gen]
                    try:
                        value = ray.get(next(gen))
                    except ray.exceptions.RayError as e:
                        del pending[gen]
                        self.episodes += 1
                        yield index, self._outside(tasks[index], _ray_reason(e))
                        continue
                    if value == STARTED:
                        started[gen] = time.monotonic()
                        continue
                    del pending[gen]
                    result, node_versions, outside = value
                    if node_versions != expected:
                        result = self._outside(
                            tasks[index],
                            f"ran on a Ray node with {node_versions}, the benchmark has "
                            f"{expected}: "
                            "its numbers would not be comparable",
                        )
                    elif outside:
                        self.outside.append(result.reason)
                    self.episodes += 1
                    yield index, result
                now = time.monotonic()
                for gen in [g for g in pending if g in started and now - started[g] > limit]:
                    ray.cancel(gen, force=True)
                    index = pending.pop(gen)
                    self.episodes += 1
                    reason = (
                        f"its Ray task ran past {timeout:g} s (--episode-timeout) + {grace:g} s "
                        "without ending; task cancelled, its worker process killed (step unknown)"
                    )
                    yield index, failed_result(tasks[index], reason)
        finally:
            for gen in pending:  # interrupted: nothing of this run keeps running
                ray.cancel(gen, force=True)


def _ray_reason(e: BaseException) -> str:
    """Why Ray lost an episode's task (the step it reached is not known)."""
    name = type(e).__name__
    if name == "RayTaskError" or name.startswith("RayTaskError("):
        cause = getattr(e, "cause", None)
        what = f"{type(cause).__name__}: {cause}" if cause is not None else str(e).splitlines()[0]
        return f"the episode's Ray task raised {what} (step unknown)"
    first = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return (
        f"the Ray worker process running the episode was lost ({name}: {first}); not retried "
        "(step unknown)"
    )


_KEPT: list[Any] = []  # this Ray worker's controller slot, reused by its next episode


def _episode_task(
    task: EpisodeTask,
    timeout: float,
    cwd: str,
    options: tuple[bool, tuple[str, ...]],
    expected: dict[str, str],
) -> Iterator[Any]:
    """Body of one episode's Ray task: the start marker, then ``(result, versions, outside)``
    (``outside``: the episode failed for a reason of the node's, not the controller's);
    ``options``: ``(confined, extra_writable)`` for ``runner.run_episodes``. On a node whose
    versions are not ``expected`` (the driver's) the episode is not run: the driver fails it."""
    yield STARTED
    from baselines.benchmark import confine, runner
    from baselines.benchmark.report import versions

    if versions() != expected:
        yield None, versions(), True
        return

    if os.path.isdir(cwd) and os.getcwd() != cwd:
        os.chdir(cwd)  # controller specs resolve as on the driver (see the module docstring)
    if not _KEPT:
        _KEPT.append(runner.Slot())
        atexit.register(_end_kept)
    confined, writable = options
    try:
        ((_, result),) = list(
            runner.run_episodes(
                [task], 1, timeout, kept=_KEPT, confined=confined, extra_writable=writable
            )
        )
    except confine.ConfinementUnavailable as e:
        yield failed_result(task, f"on its Ray node: {e}"), versions(), True
        return
    yield result, versions(), False


def _end_kept() -> None:
    """End the kept controller's processes when the Ray worker exits."""
    for slot in _KEPT:
        if slot.worker is not None:
            slot.worker.kill()

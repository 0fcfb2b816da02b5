"""diffdrive-bench --backend ray: the local backend's bytes, its failure rules, clusters joined.

Every cluster here is started by the test itself (bounded CPUs, no dashboard, its own temp
folder) and ended by the test: a local one through the benchmark (no --address), or a head and
a second node as separate ``ray start --block`` processes on loopback, ended by their process
groups rather than ``ray stop`` (which would stop every Ray cluster of the machine's user).
"""

import functools
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import pytest

from baselines.benchmark import PROTOCOL_V0, main, ray_backend, run_benchmark
from tests.helpers import process_gone

try:
    import ray  # noqa: F401

    HAVE_RAY = True
except ImportError:
    HAVE_RAY = False

needs_ray = pytest.mark.skipif(not HAVE_RAY, reason='needs the ray extra (pip install -e ".[ray]")')
FAULTY = "tests.baselines.faulty_controllers"
ONE = replace(PROTOCOL_V0, name="v0-one", scenes=("paper",), seeds=(0,), episode_steps=100)
RUN_FILES = ("leaderboard.json", "leaderboard.md")


def _assert_same_run(a: Path, b: Path) -> None:
    """The two output folders hold the same bytes; episodes.jsonl the same lines (any order)."""
    for name in RUN_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    lines_a = sorted((a / "episodes.jsonl").read_text().splitlines())
    assert lines_a == sorted((b / "episodes.jsonl").read_text().splitlines())
    assert len(lines_a) == json.loads((a / "run.json").read_text())["episodes_total"]
    for folder in (p for p in a.iterdir() if p.is_dir()):
        for f in folder.iterdir():
            assert f.read_bytes() == (b / folder.name / f.name).read_bytes(), f


def _quick(out: Path, *extra: str, protocol: str = "v0") -> None:
    args = ["--protocol", protocol, "--quick", "--no-progress", "--out", str(out), *extra]
    assert main(args) == 0


def test_without_ray_the_ray_backend_exits_2_naming_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code = main(["--quick", "--backend", "ray", "--no-progress", "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [ray_backend.INSTALL_HINT] and 'pip install -e ".[ray]"' in err[0]
    assert not (tmp_path / "o").exists()


def test_the_benchmark_never_imports_ray_unless_its_backend_is_used():
    code = "import sys, baselines.benchmark; sys.exit('ray' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


@pytest.mark.parametrize(
    "args, match",
    [
        (["--address", "127.0.0.1:6379"], "--address is for --backend ray"),
        (["--backend", "ray", "--address", "h:1", "--workers", "2"], "--workers with --address"),
    ],
)
def test_address_needs_the_ray_backend_and_excludes_workers(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit) as e:
        main(["--quick", "--out", str(tmp_path / "o"), *args])
    assert e.value.code == 2 and match in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@needs_ray
def test_an_address_without_a_ray_head_is_a_clear_error_not_a_hang(tmp_path, capsys, monkeypatch):
    out = str(tmp_path / "o")
    for address, match in [
        (f"127.0.0.1:{_free_port()}", "no Ray cluster answers there"),
        ("no-port", "expected HOST:PORT"),
    ]:
        with pytest.raises(SystemExit):
            main(["--quick", "--backend", "ray", "--address", address, "--out", out])
        assert match in capsys.readouterr().err
    # Something that accepts connections but is no Ray head: ray.init alone would hang.
    monkeypatch.setattr(ray_backend, "CONNECT_TIMEOUT", 3.0)
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        start = time.monotonic()
        with pytest.raises(SystemExit):
            main(["--quick", "--backend", "ray", "--address", address, "--out", out])
        assert time.monotonic() - start < 20
    assert "no Ray head answered within 3 s" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@needs_ray
def test_quick_v0_on_a_local_ray_cluster_equals_the_local_backend_byte_for_byte(tmp_path, capsys):
    _quick(tmp_path / "local", "--workers", "2")
    _quick(tmp_path / "ray", "--backend", "ray", "--workers", "2")
    _assert_same_run(tmp_path / "local", tmp_path / "ray")
    out = capsys.readouterr()
    assert "started a local Ray cluster: 2 CPUs" in out.err
    assert "Ray start-up" in out.out.splitlines()[-1]


@needs_ray
def test_hostile_controllers_fail_their_episodes_on_ray_and_the_run_completes(tmp_path):
    same = {  # failures inside the episode's task: exactly the local backend's records
        "KillsWorker": "the worker process exited with code 3",
        "Segfaults": "killed by SIGSEGV",
        "Hangs": "timed out after 10 s",
        "KillsItsParent": "PermissionError",  # confined: signals outside its domain refused
    }
    ray_only = {  # unconfined, the process running the episode dies, or stops so that its
        # timeout cannot fire
        "KillsItsParent": "the Ray worker process running the episode was lost",
        "StopsItsParent": "its Ray task ran past 10 s (--episode-timeout) + 3 s without ending",
    }
    specs = ["scripted", *(f"{FAULTY}:{n}" for n in same)]
    local = run_benchmark(specs, ONE, tmp_path / "local", 2, False, episode_timeout=10)
    start = time.monotonic()
    with ray_backend.RayCluster(num_cpus=2) as cluster:
        board = run_benchmark(
            specs,
            ONE,
            tmp_path / "ray",
            progress=False,
            episode_timeout=10,
            run_episodes=functools.partial(cluster.run_episodes, grace=3.0),
        )
        unconfined = run_benchmark(
            [f"{FAULTY}:{n}" for n in ray_only],
            ONE,
            tmp_path / "unconfined",
            progress=False,
            episode_timeout=10,
            run_episodes=functools.partial(cluster.run_episodes, grace=3.0, confined=False),
        )
    assert time.monotonic() - start < 150
    entries = board["controllers"]
    assert entries["scripted"] == local["controllers"]["scripted"]
    for name, reason in same.items():
        spec = f"{FAULTY}:{name}"
        assert entries[spec] == local["controllers"][spec]
        assert all(reason in f["reason"] for f in entries[spec]["failures"]), entries[spec]
    for name, reason in ray_only.items():
        failures = unconfined["controllers"][f"{FAULTY}:{name}"]["failures"]
        assert len(failures) == 1 and reason in failures[0]["reason"], failures
    for out in ("ray", "unconfined"):
        assert json.loads((tmp_path / out / "run.json").read_text())["status"] == "complete"
    assert len((tmp_path / "ray" / "episodes.jsonl").read_text().splitlines()) == 5


@needs_ray
def test_on_ray_a_node_with_other_versions_fails_its_episodes_and_no_process_outlives_the_run(
    tmp_path, monkeypatch
):
    from baselines.benchmark import report

    pidfile = tmp_path / "children.txt"
    specs = ["scripted", f"{FAULTY}:LeavesAChild(pidfile={str(pidfile)!r})"]
    with ray_backend.RayCluster(num_cpus=1) as cluster:
        episodes = functools.partial(cluster.run_episodes, extra_writable=(str(tmp_path),))
        board = run_benchmark(specs, ONE, tmp_path / "a", progress=False, run_episodes=episodes)
        # The driver believes in another numpy than the nodes run: nothing may be compared.
        real = report.versions()
        monkeypatch.setattr(report, "versions", lambda: {**real, "numpy": "0.0"})
        other = run_benchmark(
            ["scripted"], ONE, tmp_path / "b", progress=False, run_episodes=cluster.run_episodes
        )
    assert board["controllers"]["scripted"]["success_fraction"] == 1.0
    assert board["controllers"][specs[1]]["success_fraction"] == 1.0
    (failure,) = other["controllers"]["scripted"]["failures"]
    assert "the benchmark has" in failure["reason"] and "'numpy': '0.0'" in failure["reason"]
    pids = list(map(int, pidfile.read_text().split()))
    assert len(pids) == 1
    for pid in pids:  # ended with its episode
        assert process_gone(pid, 15.0), f"process {pid} outlived the run"


@needs_ray
def test_a_run_whose_every_episode_failed_on_mismatched_nodes_exits_1_saying_why(
    tmp_path, monkeypatch, capsys
):
    """A driver on another gymnasium than its nodes (as one beside the RLlib venv's 1.2.2):
    every episode fails outside the controllers, and the run exits 1 with that reason; a
    controller whose every episode fails by its own fault still exits 0."""
    from baselines.benchmark import report

    args = ["--protocol", "v0", "--quick", "--no-progress", "--backend", "ray", "--workers", "1"]
    args += ["--no-builtins", "--controller", f"{FAULTY}:Raises"]
    assert main([*args, "--out", str(tmp_path / "own")]) == 0  # the controller's own failures
    own = capsys.readouterr().err
    assert "outside the controllers" not in own
    real = report.versions()
    other = "1.4.0" if real["gymnasium"] == "1.2.2" else "1.2.2"  # the RLlib venv runs 1.2.2
    monkeypatch.setattr(report, "versions", lambda: {**real, "gymnasium": other})
    assert main([*args, "--out", str(tmp_path / "mixed")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    total = json.loads((tmp_path / "mixed" / "run.json").read_text())["episodes_total"]
    assert err[-1].startswith(f"diffdrive-bench: every one of the {total} episodes failed ")
    assert f"'gymnasium': '{other}'" in err[-1] and "would not be comparable" in err[-1]
    board = json.loads((tmp_path / "mixed" / "leaderboard.json").read_text())
    assert board["controllers"][f"{FAULTY}:Raises"]["success_fraction"] == 0.0


def test_only_a_run_with_every_episode_failed_outside_is_called_so(monkeypatch):
    """failed_outside: None while any episode succeeded or failed by its controller."""
    cluster = object.__new__(ray_backend.RayCluster)  # no Ray needed for the bookkeeping
    cluster.episodes, cluster.outside = 0, []
    assert cluster.failed_outside() is None  # nothing ran
    cluster.episodes, cluster.outside = 3, ["node lost", "node lost"]
    assert cluster.failed_outside() is None  # one episode was the controller's (or fine)
    cluster.outside.append("versions differ")
    assert cluster.failed_outside() == (
        "every one of the 3 episodes failed outside the controllers (2 of them: node lost; "
        "and 1 other reasons): the cluster, not the controllers, is at fault"
    )


@needs_ray
def test_a_globally_seeded_controller_gives_the_same_bytes_on_ray_as_with_local_workers(tmp_path):
    specs = ["tests.baselines.global_rng:GlobalDraws"]
    three = replace(ONE, seeds=(0, 1, 2))  # three episodes, two CPUs: a Ray worker serves two
    local = run_benchmark(specs, three, tmp_path / "one", workers=1, progress=False)
    with ray_backend.RayCluster(num_cpus=2) as cluster:
        run_benchmark(
            specs, three, tmp_path / "ray", progress=False, run_episodes=cluster.run_episodes
        )
    a = (tmp_path / "one" / "leaderboard.json").read_bytes()
    assert a == (tmp_path / "ray" / "leaderboard.json").read_bytes()
    episodes = local["controllers"][specs[0]]["episodes"]
    assert len({e["metrics"]["command_jerk"] for e in episodes}) == 1  # the same draws each


@needs_ray
@pytest.mark.slow
def test_quick_v1_on_ray_equals_the_local_backend_byte_for_byte(tmp_path):
    _quick(tmp_path / "local", "--workers", "2", protocol="v1")
    _quick(tmp_path / "ray", "--backend", "ray", "--workers", "2", protocol="v1")
    _assert_same_run(tmp_path / "local", tmp_path / "ray")


@pytest.fixture
def two_node_cluster(tmp_path, monkeypatch):
    """A head and a second node (one CPU each) as separate processes on loopback; its address.

    Token authentication is off for this throwaway loopback cluster (so that the test does not
    depend on a token in the user's home); every process of it is killed at the end."""
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # Ray's socket paths must be short
    ray_cli = [sys.executable, "-m", "ray.scripts.scripts"]  # `ray` of this interpreter
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus=1", "--block", "--disable-usage-stats"]
    commands = [
        [
            *ray_cli,
            "start",
            "--head",
            f"--port={port}",
            "--node-ip-address=127.0.0.1",
            "--include-dashboard=false",
            f"--temp-dir={temp}",
            "--object-store-memory=100000000",
            *common,
        ],
        [
            *ray_cli,
            "start",
            f"--address={address}",
            "--node-ip-address=127.0.0.1",
            "--object-store-memory=100000000",
            *common,
        ],
    ]
    nodes = []
    try:
        for command in commands:
            log = open(tmp_path / f"node{len(nodes)}.log", "w")  # noqa: SIM115 - closed below
            nodes.append(
                (subprocess.Popen(command, stdout=log, stderr=log, start_new_session=True), log)
            )
            _wait_for_nodes(address, [p for p, _ in nodes], tmp_path)
        yield address
    finally:
        for process, log in reversed(nodes):
            _end_group(process)
            log.close()
        shutil.rmtree(temp, ignore_errors=True)


def _wait_for_nodes(
    address: str, processes: list[subprocess.Popen], tmp_path: Path, timeout: float = 90.0
) -> None:
    """Wait until the cluster at ``address`` lists a live node per process (all still up)."""
    count = len(processes)
    code = (
        "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
        "sys.exit(sum(n['Alive'] for n in ray.nodes()) < int(sys.argv[2]))"
    )
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and all(p.poll() is None for p in processes):
        try:
            ray_backend.check_reachable(address, 5.0)
        except ray_backend.ClusterError:
            time.sleep(1.0)
            continue
        done = subprocess.run(
            [sys.executable, "-c", code, address, str(count)], capture_output=True, timeout=60
        )
        if done.returncode == 0:
            return
        time.sleep(1.0)
    logs = "\n".join(p.read_text()[-2000:] for p in sorted(tmp_path.glob("node*.log")))
    raise AssertionError(f"the cluster at {address} did not reach {count} nodes:\n{logs}")


def _end_group(process: subprocess.Popen) -> None:
    """End a ``ray start --block`` and every process of its group (its GCS, raylet, workers)."""
    for sig, wait_s in ((signal.SIGTERM, 5), (signal.SIGKILL, 10)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(wait_s)
            os.killpg(process.pid, signal.SIGKILL)  # whatever of the group outlived its leader
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            return
        return


@needs_ray
@pytest.mark.slow
def test_a_two_node_cluster_joined_by_address_equals_the_local_backend(tmp_path, two_node_cluster):
    _quick(tmp_path / "local", "--workers", "2")
    # Submitted from a process of its own, as a user does: a process that already ran (and
    # shut down) a local Ray cluster keeps some of Ray's state and hung joining this one in CI.
    # fmt: off
    command = [
        sys.executable, "-c", "import sys; from baselines.benchmark.cli import main; "
        "sys.exit(main(sys.argv[1:]))", "--protocol", "v0", "--quick", "--no-progress",
        "--out", str(tmp_path / "ray"), "--backend", "ray", "--address", two_node_cluster,
    ]
    # fmt: on
    run = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    _assert_same_run(tmp_path / "local", tmp_path / "ray")
    board = json.loads((tmp_path / "ray" / "leaderboard.json").read_text())
    assert board["controllers"]["scripted"]["success_fraction"] == 1.0


# -- token authentication, as docs/guides/ray-cluster.md writes it -------------------------------

RAY_CLI = [sys.executable, "-m", "ray.scripts.scripts"]  # `ray` of this interpreter


def _env(home: Path, mode: str | None, temp: str | None = None) -> dict[str, str]:
    """This process's environment with HOME ``home`` (where Ray looks for ~/.ray/auth_token)
    and RAY_AUTH_MODE ``mode`` (None: unset), no token in the environment."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_AUTH", "RAY_ADDRESS"))}
    env.update(HOME=str(home), RAY_USAGE_STATS_ENABLED="0")
    if mode is not None:
        env["RAY_AUTH_MODE"] = mode
    if temp is not None:
        env["RAY_TMPDIR"] = temp
    return env


def _start(command, env, log_path: Path) -> tuple[subprocess.Popen, object]:
    log = open(log_path, "w")  # noqa: SIM115 - closed by the caller
    return subprocess.Popen(command, stdout=log, stderr=log, env=env, start_new_session=True), log


def _probe(address: str, home: Path, mode: str | None, monkeypatch) -> str:
    """check_reachable's verdict from a driver whose home is ``home``: "ok" or its message."""
    with monkeypatch.context() as m:
        for key in [k for k in os.environ if k.startswith("RAY_AUTH")]:
            m.delenv(key)
        m.setenv("HOME", str(home))
        if mode is not None:
            m.setenv("RAY_AUTH_MODE", mode)
        try:
            ray_backend.check_reachable(address, 20.0)
        except ray_backend.ClusterError as e:
            return str(e)
    return "ok"


@pytest.fixture
def token_head(tmp_path):
    """A head whose home holds a token (`ray get-auth-token --generate`, then `ray start
    --head`), on loopback, one CPU: ``(address, head home, temp dir, log)``; killed at the end."""
    head_home = tmp_path / "head-home"
    head_home.mkdir()
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # Ray's socket paths must be short
    generate = subprocess.run(
        [*RAY_CLI, "get-auth-token", "--generate"],
        env=_env(head_home, None),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert generate.returncode == 0, generate.stderr[-2000:]
    assert (head_home / ".ray" / "auth_token").is_file()
    port = _free_port()
    # fmt: off
    command = [
        *RAY_CLI, "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
        "--include-dashboard=false", f"--temp-dir={temp}", "--object-store-memory=100000000",
        "--num-cpus=1", "--block", "--disable-usage-stats",
    ]
    # fmt: on
    head, log = _start(command, _env(head_home, None), tmp_path / "head.log")
    try:
        address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and head.poll() is None:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        yield address, head_home, temp, tmp_path / "head.log"
    finally:
        _end_group(head)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


@needs_ray
@pytest.mark.slow
def test_the_documented_token_sequence_joins_a_node_and_errors_name_what_is_missing(
    tmp_path, token_head, monkeypatch
):
    address, head_home, _, head_log = token_head
    # a node whose home has no token cannot join, and says so
    node_home = tmp_path / "node-home"
    node_home.mkdir()
    join = [*RAY_CLI, "start", f"--address={address}", "--node-ip-address=127.0.0.1",
            "--num-cpus=1", "--object-store-memory=100000000", "--disable-usage-stats"]  # fmt: skip
    refused = subprocess.run(
        join, env=_env(node_home, "token"), capture_output=True, text=True, timeout=120
    )
    assert refused.returncode != 0
    assert "no authentication token was found" in refused.stdout + refused.stderr
    # drivers: each missing piece is named
    assert "no Ray token" in _probe(address, node_home, "token", monkeypatch)
    assert "requires token authentication" in _probe(address, node_home, None, monkeypatch)
    (node_home / ".ray").mkdir()
    (node_home / ".ray" / "auth_token").write_text("0" * 64)
    assert "refused this machine's Ray token" in _probe(address, node_home, "token", monkeypatch)
    # the documented steps: the head's token copied, RAY_AUTH_MODE=token for the node
    shutil.copy(head_home / ".ray" / "auth_token", node_home / ".ray" / "auth_token")
    assert "run with RAY_AUTH_MODE=token" in _probe(address, node_home, None, monkeypatch)
    assert _probe(address, node_home, "token", monkeypatch) == "ok"
    node, log = _start([*join, "--block"], _env(node_home, "token"), tmp_path / "node.log")
    try:
        code = (
            "import ray, sys, time; ray.init(address=sys.argv[1], logging_level='ERROR')\n"
            "for _ in range(60):\n"
            "    if sum(n['Alive'] for n in ray.nodes()) == 2: sys.exit(0)\n"
            "    time.sleep(1)\n"
            "sys.exit(1)"
        )
        nodes = subprocess.run(
            [sys.executable, "-c", code, address],
            env=_env(node_home, "token"),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert nodes.returncode == 0, (tmp_path / "node.log").read_text()[-2000:]
    finally:
        _end_group(node)
        log.close()
    assert "Token authentication is enabled" in head_log.read_text()


@needs_ray
@pytest.mark.slow
def test_a_head_started_without_a_token_has_token_authentication_off(tmp_path):
    """What the guide warns about: `ray start --head` in a home without a token writes none
    and runs without authentication (so the guide generates the token first)."""
    home = tmp_path / "home"
    home.mkdir()
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    port = _free_port()
    # fmt: off
    command = [
        *RAY_CLI, "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
        "--include-dashboard=false", f"--temp-dir={temp}", "--object-store-memory=100000000",
        "--num-cpus=1", "--block", "--disable-usage-stats",
    ]
    # fmt: on
    head, log = _start(command, _env(home, None), tmp_path / "head.log")
    try:
        deadline = time.monotonic() + 90
        text = ""
        while time.monotonic() < deadline and "Token authentication is" not in text:
            time.sleep(0.5)
            text = (tmp_path / "head.log").read_text()
        assert "Token authentication is disabled" in text
        assert not (home / ".ray" / "auth_token").exists()
    finally:
        _end_group(head)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


_LOCAL = """
import json, subprocess, sys
import ray
from baselines import rllib_train
opened = rllib_train.start_ray(None, 1, needed=1)
address = ray.get_runtime_context().gcs_address
nodes = [n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]]
print(json.dumps({"opened": opened, "address": address, "cpus": ray.cluster_resources()["CPU"],
                  "nodes": len(nodes)}), flush=True)
sys.stdin.readline()  # the test probes the cluster meanwhile
ray.shutdown()
"""


@needs_ray
@pytest.mark.slow
@pytest.mark.parametrize("current", ["another cluster", "a stale file"])
def test_rllib_without_address_starts_its_own_cluster(current, tmp_path, token_head, monkeypatch):
    """Beside another cluster that Ray would join (its address in Ray's "current cluster"
    file), or with that file left by a dead one, the trainer's local cluster is its own; it
    requires the token it generated (a driver without it is refused)."""
    foreign, _, _, _ = token_head
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    try:
        target = foreign if current == "another cluster" else f"127.0.0.1:{_free_port()}"
        Path(temp, "ray_current_cluster").write_text(target)
        home = tmp_path / "driver-home"
        home.mkdir()
        env = _env(home, None, temp)
        env["PYTHONPATH"] = str(Path(__file__).parents[2])
        local = subprocess.Popen(
            [sys.executable, "-c", _LOCAL],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            line = local.stdout.readline()
            assert line, local.stderr.read()[-3000:]
            info = json.loads(line)
            assert info["opened"] is True and info["address"] != foreign
            assert info["cpus"] == 1.0 and info["nodes"] == 1
            # a new local cluster authenticates: its token is in the driver's home, and a
            # driver elsewhere without it is refused
            assert (home / ".ray" / "auth_token").is_file()
            stranger = tmp_path / "stranger"
            stranger.mkdir()
            verdict = _probe(info["address"], stranger, None, monkeypatch)
            assert "requires token authentication" in verdict
        finally:
            local.communicate("\n", timeout=120)
        assert local.returncode == 0
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def test_token_mode_without_a_token_names_what_is_missing(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
    with pytest.raises(ray_backend.ClusterError, match="has no Ray token: copy the head's"):
        ray_backend.check_token_setup()
    monkeypatch.setenv("RAY_AUTH_TOKEN", "abc")
    ray_backend.check_token_setup()  # a token in the environment is one
    monkeypatch.delenv("RAY_AUTH_TOKEN")
    (tmp_path / ".ray").mkdir()
    (tmp_path / ".ray" / "auth_token").write_text("abc\n")
    ray_backend.check_token_setup()
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    (tmp_path / ".ray" / "auth_token").unlink()
    ray_backend.check_token_setup()  # no token needed


def test_a_failed_check_of_rays_is_quoted_not_the_last_backtrace_line():
    stderr = (
        "[...] Check failed: something || other An unexpected system state\n"
        "*** StackTrace Information ***\n/usr/bin/python(_start+0x21) [0x55] _start\n"
    )
    assert "Check failed: something" in ray_backend._refusal(stderr)

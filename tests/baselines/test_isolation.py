"""Controller isolation: confined processes, a fresh process per episode, no process left over,
its own seed, and strict interfaces (issue 16)."""

import errno
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from baselines.benchmark import PROTOCOL_V0, confine, controller_process, run_benchmark, runner
from baselines.benchmark.controller_process import _children
from baselines.benchmark.episode import checked_action, checked_prediction, run_episode
from baselines.benchmark.protocol import episode_tasks
from baselines.benchmark.records import EpisodeTask
from tests.helpers import process_gone

ROOT = Path(__file__).parents[2]
FAULTY = "tests.baselines.faulty_controllers"
TINY = replace(PROTOCOL_V0, name="v0-tiny", seeds=(0,), episode_steps=100)
THREE = replace(TINY, seeds=(0, 1, 2))
needs_landlock = pytest.mark.skipif(
    confine.unavailable_reason() is not None, reason=str(confine.unavailable_reason())
)


def _tasks(specs, protocol=TINY):
    return [replace(t, keep_trajectory=False) for t in episode_tasks(specs, protocol)]


def _results(tasks, workers=2, **kwargs):
    """The episodes' JSON records, in the tasks' order."""
    out = dict(runner.run_episodes(tasks, workers, 60, **kwargs))
    return [out[i].to_json() for i in range(len(tasks))]


def _descendants(pid):
    out, todo = [], [pid]
    while todo:
        children = _children(todo.pop())
        out += children
        todo += children
    return out


@needs_landlock
def test_a_globally_seeded_controller_gives_the_same_bytes_for_any_number_of_workers(tmp_path):
    specs = ["tests.baselines.global_rng:GlobalDraws", f"{FAULTY}:DrawsUnseeded"]
    run_benchmark(specs, THREE, tmp_path / "a", workers=1, progress=False)
    run_benchmark(specs, THREE, tmp_path / "b", workers=2, progress=False)
    a = (tmp_path / "a" / "leaderboard.json").read_bytes()
    assert a == (tmp_path / "b" / "leaderboard.json").read_bytes()
    # Its actions depend on the generators only: every episode starts from np.random.seed(0)
    # and random.seed(0), so every episode has the same command jerk (one process serving
    # several episodes in a row would give each episode other draws).
    for spec in specs:
        episodes = json.loads(a)["controllers"][spec]["episodes"]
        assert len(episodes) == 6 and all(e["status"] == "ok" for e in episodes)
        assert len({e["metrics"]["command_jerk"] for e in episodes}) == 1


@needs_landlock
def test_module_level_state_never_carries_from_one_episode_to_the_next():
    spec = "tests.baselines.global_rng:CountsEpisodesInItsModule"
    results = _results(_tasks([spec], THREE), workers=1)  # one template serves all six
    distances = {(r["scene"], r["metrics"]["distance_m"]) for r in results}
    assert len(distances) == 2 and min(d for _, d in distances) > 0.5  # full speed, each


def test_the_controller_is_reset_with_its_own_seed_never_the_episodes():
    tasks = _tasks([f"{FAULTY}:TellsItsSeed"], THREE)
    tasks = [replace(t, controller_seed=2**62 + 7 * i) for i, t in enumerate(tasks)]
    for i, result in enumerate(_results(tasks)):
        assert result["reason"] == f"RuntimeError: my seed is {2**62 + 7 * i}"
        assert result["seed"] == tasks[i].seed  # the record still names the episode
        assert run_episode(tasks[i]).reason == result["reason"]  # in-process too
    with pytest.raises(ValueError, match="controller_seed must be an int in"):
        replace(tasks[0], controller_seed=2**63)
    with pytest.raises(ValueError, match="episode task: missing controller_seed"):
        EpisodeTask.from_json(
            {k: v for k, v in tasks[0].to_json().items() if k != "controller_seed"}
        )
    with pytest.raises(TypeError, match="task 0: expected an EpisodeTask, got dict"):
        list(runner.run_episodes([tasks[0].to_json()], 1, 10))


BAD_RETURNS = {
    "bare": "predict must return a tuple (action, state), it returned a bare array of shape (2,)",
    "rows": "it returned a bare array of shape (2, 2)",
    "triple": "it returned a tuple of 3 items",
    "none": "it returned None",
    "list": "it returned a list ([array([0., 0.]), None])",
    "complex": "an action of dtype complex128 (array([0.5+1.j, 0.5+0.j])), expected real numbers",
    "str": "an action of dtype <U3",
    "strlist": "an action holding str values (['0.5', 0.5])",
    "bool": "an action of dtype bool",
    "boollist": "an action holding bool values ([True, 0.5])",
    "object": "an action of dtype object",
}


def test_a_malformed_prediction_or_action_fails_the_episode_saying_what_came_back():
    specs = [f"{FAULTY}:BadReturn(kind={kind!r})" for kind in BAD_RETURNS]
    tasks = [t for t in _tasks(specs) if t.scene == "paper"]
    for task, result, expected in zip(tasks, _results(tasks), BAD_RETURNS.values(), strict=True):
        assert result["status"] == "failed" and result["step"] == 0
        assert result["reason"].startswith("ValueError: ") and expected in result["reason"]
        assert run_episode(task).reason == result["reason"]  # in-process, the same words


@pytest.mark.parametrize(
    "value", [np.zeros(2), np.zeros(2, dtype=np.float16), [0, 1], (np.int8(1), 0.5)]
)
def test_real_actions_pass_unchanged(value):
    out = checked_action(value)
    assert out.dtype == np.float64 and out.tolist() == np.asarray(value, dtype=float).tolist()
    assert checked_prediction((value, "state")) == (value, "state")


@pytest.mark.parametrize("confined", [True, False])
def test_every_process_a_controller_starts_ends_with_its_episode(tmp_path, confined):
    if confined and confine.unavailable_reason():
        pytest.skip(confine.unavailable_reason())
    pidfile = tmp_path / "pids.txt"
    before = set(_descendants(os.getpid()))  # e.g. multiprocessing's resource tracker
    kinds = ["LeavesAChild", "LeavesASessionChild", "DoubleForks"]
    specs = [f"{FAULTY}:{kind}(pidfile={str(pidfile)!r})" for kind in kinds]
    results = _results(_tasks(specs), confined=confined, extra_writable=[tmp_path])
    assert [r["status"] for r in results] == ["ok"] * 6
    pids = list(map(int, pidfile.read_text().split()))
    assert len(set(pids)) == 6  # a child (a daemon for DoubleForks) per episode
    for pid in pids:
        assert process_gone(pid), f"process {pid} outlived its episode"
    # no guard, template or episode process left (processes of earlier tests may live on)
    assert set(_descendants(os.getpid())) <= before


def test_a_process_started_by_the_modules_import_does_not_outlive_the_run():
    tasks = _tasks(["tests.baselines.spawns_at_import:TellsItsDaemon"])
    before = set(_descendants(os.getpid()))
    (pid,) = {int(r["reason"].rsplit(" ", 1)[1]) for r in _results(tasks, workers=1)}
    assert process_gone(pid), f"the daemon {pid} started at import outlived the run"
    assert set(_descendants(os.getpid())) <= before


@needs_landlock
def test_a_confined_controller_writes_only_its_scratch_folder_emptied_between_episodes(tmp_path):
    forbidden = ROOT / "diffdrive-isolation-probe.txt"
    tasks = _tasks([f"{FAULTY}:LeavesANote(forbidden={str(forbidden)!r})"], THREE)
    results = _results(tasks, workers=1)  # one worker: every episode forked from one template
    assert [r["status"] for r in results] == ["ok"] * 6, results
    assert not forbidden.exists()


SNOOP_RUN = """
import json, sys
from baselines.benchmark import runner
from dataclasses import replace
from baselines.benchmark.protocol import episode_tasks
from baselines.benchmark.protocol import PROTOCOL_V0
tiny = replace(PROTOCOL_V0, seeds=(0,), scenes=("paper",), episode_steps=50)
tasks = episode_tasks(json.loads(sys.argv[1]), tiny)
results = runner.run_episodes(
    tasks, 1, 60, confined=sys.argv[2] == "confined", extra_writable=[sys.argv[3]]
)
print(json.dumps([r.reason for _, r in sorted(results, key=lambda x: x[0])]))
"""


def _snoop(tmp_path, confined):
    """Run a snooping and a killing controller from a benchmark process whose environment
    holds the key (as a user's would), through a key file outside the readable roots."""
    marker = "k3y-" + os.urandom(8).hex()
    secret = tmp_path / "split.key"
    secret.write_text(marker)
    reports = tmp_path / "reports"  # the controllers write what they found there
    reports.mkdir()
    snoops, kills = reports / "snoops.json", reports / "kills.json"
    specs = [
        f"{FAULTY}:Snoops(secret_reversed={str(secret)[::-1]!r}, "
        f"marker_reversed={marker[::-1]!r}, report={str(snoops)!r})"
    ]
    confine.check_outside_readable(secret, confine.spec_paths(specs))
    if confined:
        specs.append(f"{FAULTY}:KillsAncestors(report={str(kills)!r})")
    env = {**os.environ, "DIFFDRIVE_BENCH_KEY": marker, "DIFFDRIVE_BENCH_KEY_FILE": str(secret)}
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            SNOOP_RUN,
            json.dumps(specs),
            "confined" if confined else "no",
            str(reports),
        ],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    reasons = json.loads(done.stdout.strip().splitlines()[-1])
    assert (
        reasons
        == [f"RuntimeError: reported in {snoops}", f"RuntimeError: reported in {kills}"][
            : len(specs)
        ]
    )
    return [json.loads(path.read_text()) for path in (snoops, kills)[: len(specs)]]


@needs_landlock
def test_a_confined_controller_finds_no_key_and_cannot_kill_the_benchmark(tmp_path):
    found, kills = _snoop(tmp_path, confined=True)
    assert found.pop("environment") == "no secret" and found.pop("environment keys") == []
    assert found.pop("secret file") == "PermissionError"
    for depth in (1, 2, 3, 4):  # template, guard, the benchmark, the benchmark's parent
        for entry in ("environ", "mem", "maps", "cwd", "root", "exe", "fd"):
            assert found.pop(f"ancestor {depth} {entry}") == "PermissionError", (depth, entry)
        assert found.pop(f"ancestor {depth} cmdline") == "read, no secret"  # world-readable
    for kind in ("udp", "unix", "raw"):  # no socket at all (seccomp), even for root
        assert found.pop(f"{kind} socket") == "PermissionError", kind
    assert found == {}  # every outcome checked
    assert kills and set(kills.values()) == {"PermissionError"}, kills
    assert len([k for k in kills if k.startswith("kill ")]) == 4


def test_unconfined_the_same_controller_reads_the_key(tmp_path):
    """The control experiment: the snooping controller is able to find the key when nothing
    stops it (the environment alone is scrubbed), so the confined test can fail."""
    (found,) = _snoop(tmp_path, confined=False)
    assert found["environment"] == "no secret" and found["environment keys"] == []
    assert found["ancestor 3 environ"] == "found" and found["secret file"] == "found"
    assert found["udp socket"] == found["unix socket"] == "created"


def test_a_key_file_under_a_readable_root_is_refused(tmp_path):
    for inside in (ROOT / "my.key", Path(sys.prefix) / "k", Path("/etc/diffdrive.key")):
        with pytest.raises(ValueError, match="which confined controllers may read"):
            confine.check_outside_readable(inside)
    confine.check_outside_readable(tmp_path / "split.key")
    model = tmp_path / "policy.npz"
    model.write_bytes(b"")
    extra = confine.spec_paths([f"baselines.ppo:NumpyPolicy.load(path={str(model)!r})"])
    assert extra == [ROOT / "baselines", model.resolve()]  # its package, the file it names
    with pytest.raises(ValueError, match="policy.npz"):
        confine.check_outside_readable(model, extra)
    assert confine.spec_paths(["examples/wall_follower.py:WallFollower"]) == [ROOT / "examples"]


def test_confinement_unavailable_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(confine, "unavailable_reason", lambda: "this kernel's Landlock is ABI 3")
    with pytest.raises(confine.ConfinementUnavailable, match="ABI 3.*confined=False"):
        list(runner.run_episodes(_tasks(["scripted"]), 1, 10))
    with pytest.raises(confine.ConfinementUnavailable, match="ABI 3"):
        runner.check_specs(["scripted"])


ONE_SCENE = replace(TINY, scenes=("paper",), seeds=(0, 1, 2))


def test_a_controller_that_floods_actions_and_never_reads_fails_its_episode_only():
    """The benchmark's sends never block: a flood of unread observations fails the episode at
    once (no timeout could fire while a send blocks), and the run goes on."""
    flood = replace(TINY, scenes=("paper",), episode_steps=600)
    tasks = _tasks([f"{FAULTY}:FloodsActions(count=600)", "scripted"], flood)
    start = time.monotonic()
    results = {i: r.to_json() for i, r in runner.run_episodes(tasks, 2, 60)}
    assert time.monotonic() - start < 30
    flooded, scripted = results[0], results[1]
    assert flooded["status"] == "failed"
    assert "did not read its observations" in flooded["reason"], flooded["reason"]
    assert scripted["status"] == "ok"


def test_memory_shared_by_the_modules_import_is_refused():
    tasks = _tasks(["tests.baselines.shares_at_import:ReadsTheSharedPage"], ONE_SCENE)
    for result in _results(tasks, workers=1):
        assert result["status"] == "failed"
        assert "shared memory mapping" in result["reason"], result["reason"]
        assert "found" not in result["reason"]


def test_files_and_pipes_opened_by_the_modules_import_do_not_reach_the_episodes():
    tasks = _tasks(["tests.baselines.keeps_fds_at_import:ReadsThePipe"], ONE_SCENE)
    reasons = [r["reason"] for r in _results(tasks, workers=1)]
    assert reasons == ["RuntimeError: found OSError"] * 3  # the pipe is closed in each


@needs_landlock
def test_a_folder_made_read_only_in_the_scratch_folder_does_not_carry_over():
    tasks = _tasks([f"{FAULTY}:LocksAFolder"], ONE_SCENE)
    results = _results(tasks, workers=1)  # one template: each episode after the previous one
    assert [r["status"] for r in results] == ["ok"] * 3, [r.get("reason") for r in results]


def test_emptying_a_folder_restores_permissions_and_says_when_it_could_not(tmp_path, monkeypatch):
    locked = tmp_path / "d" / "deeper"
    locked.mkdir(parents=True)
    (locked / "f").write_text("x")
    (tmp_path / "g").write_text("x")
    locked.chmod(0)
    (tmp_path / "d").chmod(0o500)
    assert controller_process.empty_folder(str(tmp_path)) and list(tmp_path.iterdir()) == []
    (tmp_path / "stuck").mkdir()
    monkeypatch.setattr(controller_process.shutil, "rmtree", lambda *a, **k: None)
    assert not controller_process.empty_folder(str(tmp_path))


@needs_landlock
def test_a_confined_controller_cannot_use_system_v_or_posix_ipc():
    (result,) = _results(_tasks([f"{FAULTY}:TriesSystemVIPC"], replace(TINY, scenes=("paper",))))
    found = json.loads(result["reason"].split(" ", 2)[2])
    denied = os.strerror(errno.EPERM)
    assert found == dict.fromkeys(["shmget", "shmat", "msgget", "semget", "mq_open"], denied)


def test_the_guard_ignores_modules_planted_in_the_working_directory(tmp_path, monkeypatch):
    marker = tmp_path / "planted-ran"
    (tmp_path / "json.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.chdir(tmp_path)
    assert runner.check_specs([f"{FAULTY}:Raises"], confined=False) == {}
    assert not marker.exists()


def test_a_failure_reason_is_one_line_of_printable_text_at_most_300_characters():
    (result,) = _results(_tasks([f"{FAULTY}:RaisesMarkup"], replace(TINY, scenes=("paper",))))
    text = result["reason"]
    assert text.startswith("RuntimeError: bad | 1 | fake | 0.0 |  [31mred[0m tabnulevilxxx")
    assert len(text) == 300 and text.endswith("…") and text.isprintable()
    spec = "tests.baselines.spawns_at_import:Nope\n\x1b[31m"
    (error,) = runner.check_specs([spec], confined=False).values()
    assert "\n" not in error and "\x1b" not in error and error.isprintable()


@needs_landlock
@pytest.mark.parametrize("readable_cwd", [True, False])
def test_on_a_test_split_the_working_directory_is_not_readable(tmp_path, monkeypatch, readable_cwd):
    record = tmp_path / "bench-out.partial" / "episodes.jsonl"
    record.parent.mkdir()
    record.write_text("secret")
    monkeypatch.chdir(tmp_path)
    spec = f"{FAULTY}:ReadsAFile(path_reversed={str(record)[::-1]!r})"
    tasks = _tasks([spec], replace(TINY, scenes=("paper",)))
    (result,) = _results(tasks, readable_cwd=readable_cwd)
    expected = "read secret" if readable_cwd else "PermissionError"
    assert result["reason"] == f"RuntimeError: {expected}"
    roots = confine.readable_roots(readable_cwd=readable_cwd)
    assert (tmp_path in roots) == readable_cwd
    assert runner.check_specs([spec], readable_cwd=readable_cwd) == {}


def _can_set_immutable(folder):
    from tests.baselines.faulty_controllers import set_immutable

    probe = folder / "probe"
    probe.write_text("")
    try:
        set_immutable(str(probe), True)
    except OSError:
        return False
    set_immutable(str(probe), False)
    return True


def test_a_scratch_folder_that_cannot_be_emptied_fails_the_episode_and_replaces_the_worker(
    tmp_path,
):
    from tests.baselines.faulty_controllers import set_immutable

    if not _can_set_immutable(tmp_path):
        pytest.skip("needs CAP_LINUX_IMMUTABLE and a file system with the immutable flag")
    record = tmp_path / "stuck.txt"
    tasks = _tasks([f"{FAULTY}:LeavesAnImmutableFile(record={str(record)!r})"], ONE_SCENE)[:2]
    try:
        first, second = _results(tasks, workers=1, confined=False, extra_writable=[tmp_path])
    finally:
        if record.exists():  # leave no undeletable file behind
            stuck = record.read_text()
            set_immutable(stuck, False)
            os.unlink(stuck)
            os.rmdir(os.path.dirname(stuck))
    assert first["status"] == "failed"
    assert first["reason"] == controller_process._LEFT_FILES
    assert second["status"] == "ok"  # a new worker, a new scratch folder

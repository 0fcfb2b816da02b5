"""diffdrive-bench: determinism, workers, failures recorded, bad specs, the control ranking."""

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from baselines.benchmark import (
    PROTOCOL_V0,
    PROTOCOL_V0_QUICK,
    ControllerSpecError,
    OutputFolderError,
    load_controller,
    main,
    run_benchmark,
    runner,
)
from baselines.benchmark.controllers import folder_name
from baselines.benchmark.protocol import episode_tasks
from tests.helpers import process_gone

ROOT = Path(__file__).parents[2]
SMALL = replace(PROTOCOL_V0, name="v0-test", seeds=(0, 1), episode_steps=150)
TINY = replace(PROTOCOL_V0, name="v0-tiny", seeds=(0,), episode_steps=100)
FAULTY = "tests.baselines.faulty_controllers"


def test_two_runs_give_byte_identical_json_and_workers_agree(tmp_path):
    specs = ["scripted", "random"]
    run_benchmark(specs, SMALL, tmp_path / "a", workers=1, progress=False)
    run_benchmark(specs, SMALL, tmp_path / "b", workers=1, progress=False)
    run_benchmark(specs, SMALL, tmp_path / "c", workers=2, progress=False)
    a = (tmp_path / "a" / "leaderboard.json").read_bytes()
    assert a == (tmp_path / "b" / "leaderboard.json").read_bytes()
    assert a == (tmp_path / "c" / "leaderboard.json").read_bytes()
    board = json.loads(a)
    assert board["protocol"]["version"] == "v0-test"
    assert len(board["controllers"]["scripted"]["episodes"]) == 4
    md = (tmp_path / "a" / "leaderboard.md").read_text()
    assert md.splitlines()[2].startswith("**Protocol.** DiffDrive benchmark protocol v0-test")
    for name in specs:
        folder = tmp_path / "a" / name
        assert (folder / "trajectory.png").stat().st_size > 10_000
        assert (folder / "true.tum").exists() and (folder / "deduced.tum").exists()


def test_misbehaving_controllers_fail_their_episodes_and_the_run_goes_on(tmp_path):
    specs = ["scripted", f"{FAULTY}:Raises", f"{FAULTY}:ReturnsNaN", f"{FAULTY}:WrongShape"]
    board = run_benchmark(specs, SMALL, tmp_path, progress=False)
    entries = board["controllers"]
    assert entries["scripted"]["success_fraction"] == 1.0
    assert entries["scripted"]["summary"]["distance_m"]["median"] > 0.5
    reasons = {
        "Raises": "RuntimeError: motor driver crashed",
        "ReturnsNaN": "non-finite action",
        "WrongShape": "shape (3,), expected (2,)",
    }
    for name, reason in reasons.items():
        entry = entries[f"{FAULTY}:{name}"]
        assert entry["success_fraction"] == 0.0 and entry["score"] is None  # failed: -inf
        assert len(entry["failures"]) == 4
        assert all(reason in f["reason"] for f in entry["failures"])
    assert board["ranking"][0] == "scripted"
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 16  # every episode logged as it finished
    assert "motor driver crashed" in (tmp_path / "leaderboard.md").read_text()


@pytest.mark.parametrize(
    "spec, match",
    [
        ("nonexistent_pkg.mod:Thing", "cannot import 'nonexistent_pkg.mod'"),
        (f"{FAULTY}:Missing", "has no 'Missing'"),
        (f"{FAULTY}:NoPredict", "has no predict"),
        (f"{FAULTY}:broken_factory", "cannot open the robot's configuration"),
        ("justaname", "expected a builtin"),
    ],
)
def test_bad_controller_spec_is_a_clear_error_before_anything_runs(tmp_path, capsys, spec, match):
    with pytest.raises(ControllerSpecError, match=match):
        load_controller(spec)
    with pytest.raises(SystemExit):
        main(["--quick", "--controller", spec, "--out", str(tmp_path / "out")])
    assert match.split("'")[0] in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_user_controller_plugs_in(tmp_path):
    board = run_benchmark(["examples.wall_follower:WallFollower"], SMALL, tmp_path, progress=False)
    entry = board["controllers"]["examples.wall_follower:WallFollower"]
    assert entry["success_fraction"] == 1.0 and entry["summary"]["distance_m"]["median"] > 1


@pytest.mark.parametrize(
    "spec", ["examples.wall_follower:WallFollower", "examples/wall_follower.py:WallFollower"]
)
def test_readme_plugin_command_works_from_the_clone_root_as_typed(tmp_path, spec):
    # A console script does not put the working directory on sys.path: run the real one.
    script = Path(sys.executable).with_name("diffdrive-bench")
    command = (
        [str(script)] if script.exists() else [sys.executable, "-m", "baselines.benchmark.cli"]
    )
    done = subprocess.run(
        [
            *command,
            "--protocol",
            "v0",
            "--quick",
            "--no-builtins",
            "--no-progress",
            "--controller",
            spec,
            "--out",
            str(tmp_path / "out"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    board = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    assert board["controllers"][spec]["success_fraction"] == 1.0


def test_factory_arguments_rank_a_policy_from_any_file(tmp_path):
    shipped = ROOT / "baselines" / "models" / "0.3" / "ppo_diffdrive.npz"  # v0's builtin ppo
    spec = f"baselines.ppo:NumpyPolicy.load(path={str(shipped)!r}, exact=False)"  # as builtin v0
    board = run_benchmark(["ppo", spec], TINY, tmp_path, progress=False)
    a, b = (board["controllers"][s]["episodes"] for s in ("ppo", spec))
    assert [e["metrics"] for e in a] == [e["metrics"] for e in b]  # the same policy
    with pytest.raises(ControllerSpecError, match="keyword=literal"):
        load_controller("baselines.ppo:NumpyPolicy.load(path=open('x'))")
    with pytest.raises(ControllerSpecError, match=r"\*\* unpacking is not accepted"):
        load_controller('baselines.scripted:GoToGoal(**{"gain": 1})')  # dropped before
    with pytest.raises(ControllerSpecError, match="no file"):
        load_controller("no/such/file.py:Thing")


def test_hostile_controllers_fail_their_episodes_and_never_end_the_run(tmp_path):
    specs = [
        "scripted",
        f"{FAULTY}:KillsWorker",
        f"{FAULTY}:Segfaults",
        f"{FAULTY}:Hangs",
        f"{FAULTY}:ExitsInPredict",
        f"{FAULTY}:ResetRaises",
    ]
    start = time.monotonic()
    # 10 s: a TINY episode takes well under 1 s, but 3 s failed the scripted one on a loaded machine
    board = run_benchmark(specs, TINY, tmp_path, workers=2, progress=False, episode_timeout=10)
    assert time.monotonic() - start < 90
    entries = board["controllers"]
    assert entries["scripted"]["success_fraction"] == 1.0
    reasons = {
        "KillsWorker": "the worker process exited with code 3",
        "Segfaults": "killed by SIGSEGV",
        "Hangs": "timed out after 10 s",
        "ExitsInPredict": "SystemExit: 0",
        "ResetRaises": "reset(seed): RuntimeError: cannot home the wheels",
    }
    for name, reason in reasons.items():
        failures = entries[f"{FAULTY}:{name}"]["failures"]
        assert len(failures) == 2 and all(reason in f["reason"] for f in failures), failures
    assert board["ranking"][0] == "scripted"
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "complete"
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 12


def test_a_controller_exiting_zero_does_not_end_the_cli(tmp_path, capsys):
    code = main(
        [
            "--quick",
            "--no-builtins",
            "--no-progress",
            "--controller",
            f"{FAULTY}:ExitsInPredict",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert "SystemExit: 0" in (tmp_path / "leaderboard.md").read_text()


def test_more_failures_never_improve_a_rank(tmp_path):
    three = replace(SMALL, seeds=(0, 1, 2))
    specs = ["scripted", f"{FAULTY}:FailsSometimes(every=3)", f"{FAULTY}:FailsSometimes(every=1)"]
    board = run_benchmark([*specs, "random"], three, tmp_path, progress=False)
    entries = board["controllers"]
    scores = [entries[s]["score"] for s in specs]
    assert entries[specs[1]]["success_fraction"] == pytest.approx(2 / 3)
    assert scores[0] is not None and scores[1] is not None and scores[1] < scores[0]
    assert scores[2] is None  # failed everything: -inf, below any finite score
    assert board["ranking"].index(specs[2]) > board["ranking"].index("random")
    assert board["ranking"].index(specs[1]) > board["ranking"].index("scripted")


def test_a_rerun_leaves_only_its_own_files(tmp_path):
    out = tmp_path / "out"
    run_benchmark(["scripted", "random"], TINY, out, progress=False)
    assert (out / "random").is_dir()
    run_benchmark(["scripted"], TINY, out, progress=False)  # the old random/ folder goes
    names = {p.name for p in out.iterdir()}
    assert names == {"run.json", "episodes.jsonl", "leaderboard.json", "leaderboard.md", "scripted"}


@pytest.mark.parametrize("kind", ["foreign-file", "fake-record", "run-plus-foreign", "symlink"])
def test_an_out_folder_that_is_not_an_earlier_run_is_refused_and_kept(tmp_path, kind):
    out = tmp_path / "out"
    if kind == "symlink":
        real = tmp_path / "real"
        run_benchmark(["scripted"], TINY, real, progress=False)
        out.symlink_to(real)
    else:
        if kind == "run-plus-foreign":
            run_benchmark(["scripted"], TINY, out, progress=False)
        (out / "src").mkdir(parents=True)
        (out / "src" / "thesis.tex").write_text("not the benchmark's")
        if kind == "fake-record":
            (out / "run.json").write_text("{}")
    expected = {
        "symlink": "symbolic link",
        "run-plus-foreign": "also holds what that run did not write: src/",
    }.get(kind, "not empty and is not the output of an earlier")
    with pytest.raises(OutputFolderError, match=expected):
        run_benchmark(["scripted"], TINY, out, progress=False)
    if kind != "symlink":
        assert (out / "src" / "thesis.tex").exists()


def test_controllers_cannot_signal_the_run_cheat_forge_or_leave_processes(tmp_path):
    pidfile = tmp_path / "children.txt"
    specs = [
        "scripted",
        f"{FAULTY}:SignalsItsGroup",
        f"{FAULTY}:Cheat",
        f"{FAULTY}:ForgesMessages",
        f"{FAULTY}:LeavesAChild(pidfile={str(pidfile)!r})",
        f"{FAULTY}:ComplexAction",
    ]

    def episodes(tasks, timeout):  # the pid file's folder is writable for the controllers
        return runner.run_episodes(tasks, 2, timeout, extra_writable=[tmp_path])

    board = run_benchmark(specs, TINY, tmp_path / "out", progress=False, run_episodes=episodes)
    entries = board["controllers"]
    assert entries["scripted"]["success_fraction"] == 1.0
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "complete"
    # The cheat is measured by what it did (spun in place), not by what it patched.
    cheat = entries[f"{FAULTY}:Cheat"]["summary"]
    assert cheat["coverage"]["median"] < 0.05 and cheat["distance_m"]["median"] < 0.1
    forged = entries[f"{FAULTY}:ForgesMessages"]["failures"]
    assert len(forged) == 2 and all("broke the protocol" in f["reason"] for f in forged)
    complex_ = entries[f"{FAULTY}:ComplexAction"]["failures"]
    assert all("dtype complex128" in f["reason"] for f in complex_)
    pids = list(map(int, pidfile.read_text().split()))
    assert len(pids) == 2  # one child per episode
    for pid in pids:  # the children died with their episodes
        assert process_gone(pid), f"process {pid} outlived the run"


def test_controller_folder_names_are_unique_per_spec():
    assert folder_name("x.y:C") != folder_name("x_y:C")
    assert folder_name("scripted") == "scripted"
    assert all(c.isalnum() or c in "-_" for c in folder_name("a/b.py:C(path='x')"))


@pytest.fixture(scope="module")
def quick_board(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    return run_benchmark(["scripted", "ppo", "random"], PROTOCOL_V0_QUICK, out, progress=False)


def test_scripted_avoider_travels_covers_and_avoids(quick_board):
    s = quick_board["controllers"]["scripted"]["per_scene"]["paper"]
    r = quick_board["controllers"]["random"]["per_scene"]["paper"]
    assert s["distance_m"]["median"] > 6.0
    assert s["collisions_per_100m"]["median"] * 5 <= r["collisions_per_100m"]["median"]
    assert r["collisions_per_100m"]["median"] > 10
    assert s["coverage"]["median"] > 1.5 * r["coverage"]["median"]


def test_shipped_ppo_beats_random_on_return_and_collisions(quick_board):
    p = quick_board["controllers"]["ppo"]["summary"]
    r = quick_board["controllers"]["random"]["summary"]
    assert p["return"]["median"] > r["return"]["median"]
    assert p["collisions_per_100m"]["median"] < r["collisions_per_100m"]["median"]


# The README's numbers were generated with these versions; floating-point results of a long
# physics rollout may change in the last bits with others, and then the numbers with them.
README_VERSIONS = {"numpy": "2.4.6", "pymunk": "7.4.0", "gymnasium": "1.4.0"}


def _published_text() -> str:
    """The tables and the paper's lines live in the README and the docs (docs/benchmark.md,
    docs/paper.md): the published text, wherever it is."""
    from importlib.metadata import version

    installed = {name: version(name) for name in README_VERSIONS}
    if installed != README_VERSIONS:
        pytest.skip(
            f"README numbers come from {README_VERSIONS}, installed {installed}: "
            "regenerate them with diffdrive-bench and diffdrive-bench paper"
        )
    root = Path(__file__).parents[2]
    pages = [root / "README.md", *sorted(root.glob("docs/**/*.md"))]
    return "\n".join(p.read_text() for p in pages)


def _assert_board_is_published(protocol: str, out: Path, published: str) -> None:
    assert main(["--protocol", protocol, "--out", str(out), "--no-progress", "--workers", "2"]) == 0
    board = json.loads((out / "leaderboard.json").read_text())
    assert board["protocol"]["version"] == protocol
    assert set(board["ranking"]) == {"scripted", "ppo", "random"}
    rows = [r for r in (out / "leaderboard.md").read_text().splitlines() if r.startswith("|")]
    for row in rows:
        assert row in published, f"README's {protocol} leaderboard is stale: {row}"


@pytest.mark.slow
def test_full_benchmark_and_paper_replication_reproduce_the_readme(tmp_path, capsys):
    published = _published_text()
    _assert_board_is_published("v3", tmp_path / "v3", published)
    v3 = (tmp_path / "v3" / "leaderboard.md").read_text()
    assert "| systematic [%] | slip [%] | contact [%] | charged drift [%] |" in v3
    capsys.readouterr()
    main(["paper", "--out", str(tmp_path / "paper"), "--no-progress"])
    printed = capsys.readouterr().out.splitlines()
    for line in printed[:2]:
        assert line in published, f"README's paper numbers are stale: {line}"
    result = json.loads((tmp_path / "paper" / "paper_replication.json").read_text())
    assert result["steps"] == 21000 and result["paper_method"]["path_length_m"] > 100
    assert (tmp_path / "paper" / "paper_replication.png").stat().st_size > 50_000


@pytest.mark.slow
@pytest.mark.archive
@pytest.mark.parametrize("protocol", ["v2", "v1", "v0"])
def test_earlier_protocols_reproduce_their_published_tables(tmp_path, protocol):
    _assert_board_is_published(protocol, tmp_path / protocol, _published_text())


def test_paper_run_bar_ends_full_and_json_reports_rpe(tmp_path, capsys):
    from baselines.benchmark import run_paper

    result = run_paper(40, tmp_path / "paper", progress=True)
    assert "40/40" in capsys.readouterr().err
    assert result["steps"] == 40
    assert "1 m stretch" in result["rpe"]["definition"]
    assert set(result["rpe"]["paper_method"]) == {
        "translation_pct",
        "rotation_deg_per_m",
        "segments",
    }
    assert (tmp_path / "paper" / "paper_replication.png").exists()


def test_a_paper_run_shorter_than_an_rpe_stretch_writes_strict_json(tmp_path):
    """20 periods drive under 1 m: RPE has no stretch, and the file held NaN, which strict JSON
    readers refuse; the lines printed 'RPE nan %'."""
    from baselines.benchmark.paper import paper_lines, run_paper

    result = run_paper(20, tmp_path / "paper", progress=False)
    text = (tmp_path / "paper" / "paper_replication.json").read_text()

    def refuse(constant):
        raise AssertionError(f"{constant} in strict JSON")

    saved = json.loads(text, parse_constant=refuse)
    assert saved["rpe"]["paper_method"] == {
        "translation_pct": None,
        "rotation_deg_per_m": None,
        "segments": 0,
    }
    assert all(
        "RPE n/a (the path is shorter than one stretch)" in line for line in paper_lines(result)
    )


def test_leaderboard_json_reports_rpe_and_says_ate_is_unaligned(tmp_path):
    board = run_benchmark(["scripted"], TINY, tmp_path, progress=False)
    metrics = board["controllers"]["scripted"]["episodes"][0]["metrics"]
    assert metrics["rpe_pct"] is not None and metrics["rpe_pct"] >= 0
    assert "without any alignment" in board["metric_notes"]
    assert "ATE, unaligned" in (tmp_path / "leaderboard.md").read_text()


def test_help_names_every_option_with_its_default_the_paper_command_and_the_builtins(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for option in (
        "--protocol",
        "--quick",
        "--workers",
        "--controller",
        "--episode-timeout",
        "--out",
    ):
        assert option in text
    for default in ("default: 1)", "default: 300)", "default: bench-out)"):
        assert default in text
    assert "diffdrive-bench paper" in text and "GoToGoal" in text and "``" not in text
    with pytest.raises(SystemExit):
        main(["paper", "--help"])
    text = capsys.readouterr().out
    assert "(default: 21000)" in text and "(default: paper-out)" in text


def test_a_worker_dying_between_episodes_fails_nothing_else_and_the_run_completes(tmp_path):
    import time as clock

    from baselines.benchmark import runner

    spec = f"{FAULTY}:DiesAfterRaising"
    board = run_benchmark(["scripted", spec], TINY, tmp_path, workers=1, progress=False)
    failures = board["controllers"][spec]["failures"]
    assert len(failures) == 2 and all("overheated" in f["reason"] for f in failures)
    assert board["controllers"]["scripted"]["success_fraction"] == 1.0
    # and when the consumer is slow, so that the worker is surely dead before its next episode
    tasks = [replace(t, keep_trajectory=False) for t in episode_tasks([spec], TINY)]
    results = []
    for _, result in runner.run_episodes(tasks, 1, 30):
        results.append(result.to_json())
        clock.sleep(1.0)
    assert len(results) == 2 and all(r["status"] == "failed" for r in results)


def test_results_do_not_depend_on_the_number_of_workers_even_for_stateful_controllers(tmp_path):
    specs = [f"{FAULTY}:Stateful", "scripted"]
    three = replace(TINY, seeds=(0, 1, 2))
    run_benchmark(specs, three, tmp_path / "a", workers=1, progress=False)
    run_benchmark(specs, three, tmp_path / "b", workers=2, progress=False)
    a = (tmp_path / "a" / "leaderboard.json").read_bytes()
    assert a == (tmp_path / "b" / "leaderboard.json").read_bytes()
    board = json.loads(a)
    distances = [e["metrics"]["distance_m"] for e in board["controllers"][specs[0]]["episodes"]]
    assert len(set(distances)) <= 2  # one per scene: every episode starts a fresh controller


def test_a_user_file_inside_an_earlier_runs_controller_folder_keeps_the_folder(tmp_path):
    out = tmp_path / "out"
    run_benchmark(["scripted"], TINY, out, progress=False)
    (out / "scripted" / "my_notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match="did not write: scripted/my_notes.txt"):
        run_benchmark(["scripted"], TINY, out, progress=False)
    assert (out / "scripted" / "my_notes.txt").exists()

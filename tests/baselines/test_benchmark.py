"""diffdrive-bench: determinism, workers, failures recorded, bad specs, the control ranking."""

import json
from pathlib import Path

import pytest

from baselines.benchmark import (
    PROTOCOL_V0,
    PROTOCOL_V0_QUICK,
    ControllerSpecError,
    load_controller,
    main,
    run_benchmark,
)

SMALL = {**PROTOCOL_V0, "version": "test", "seeds": [0, 1], "episode_steps": 150}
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
    assert board["protocol"]["version"] == "test"
    assert len(board["controllers"]["scripted"]["episodes"]) == 4
    md = (tmp_path / "a" / "leaderboard.md").read_text()
    assert md.splitlines()[2].startswith("**Protocol.** DiffDrive benchmark protocol test")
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
        assert entry["success_fraction"] == 0.0 and entry["score"] == 0.0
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


@pytest.mark.slow
def test_full_benchmark_and_paper_replication_reproduce_the_readme(tmp_path, capsys):
    from importlib.metadata import version

    installed = {name: version(name) for name in README_VERSIONS}
    if installed != README_VERSIONS:
        pytest.skip(
            f"README numbers come from {README_VERSIONS}, installed {installed}: "
            "regenerate them with diffdrive-bench and diffdrive-bench paper"
        )
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    main(["--out", str(tmp_path), "--no-progress"])
    board = json.loads((tmp_path / "leaderboard.json").read_text())
    assert board["protocol"]["version"] == "v0"
    assert set(board["ranking"]) == {"scripted", "ppo", "random"}
    rows = [r for r in (tmp_path / "leaderboard.md").read_text().splitlines() if r.startswith("|")]
    for row in rows:
        assert row in readme, f"README's leaderboard is stale: {row}"
    capsys.readouterr()
    main(["paper", "--out", str(tmp_path)])
    printed = capsys.readouterr().out.splitlines()
    for line in printed[:2]:
        assert line in readme, f"README's paper numbers are stale: {line}"
    result = json.loads((tmp_path / "paper_replication.json").read_text())
    assert result["steps"] == 21000 and result["paper_method"]["path_length_m"] > 100
    assert (tmp_path / "paper_replication.png").stat().st_size > 50_000

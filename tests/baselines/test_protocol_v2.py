"""Protocol v2 end to end: normalised scores that no other controller changes, intervals,
shared ranks, the test split's key and records, the leaderboard's words."""

import hashlib
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from baselines.benchmark import run_benchmark
from baselines.benchmark.leaderboard_v2 import FAILED_SCORE, normalised_scores
from baselines.benchmark.protocol import PROTOCOL_V2, PROTOCOL_V2_QUICK
from baselines.benchmark.splits import EVAL_SEED_BASE, KEY_FILE_NAME, SplitKey
from baselines.metrics import roam_score_v2

ROOT = Path(__file__).parents[2]
TINY_V2 = replace(
    PROTOCOL_V2_QUICK,
    name="v2-test",
    tracks=(
        replace(PROTOCOL_V2_QUICK.track("roam"), episode_steps=200),
        replace(PROTOCOL_V2_QUICK.track("nav"), episode_steps=300),
    ),
    scenes=("paper", "clutter"),
    episodes_per_scene=2,
)
KEY = "a1" * 32


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    out = tmp_path_factory.mktemp("v2") / "pair"
    return run_benchmark(["scripted", "random"], TINY_V2, out, workers=2, progress=False), out


def test_adding_a_controller_changes_no_other_score_or_order(pair, tmp_path):
    board, _ = pair
    more = run_benchmark(
        ["scripted", "random", "examples.wall_follower:WallFollower"],
        TINY_V2,
        tmp_path / "three",
        workers=2,
        progress=False,
    )
    for name in ("scripted", "random"):
        assert more["overall"][name]["score"] == board["overall"][name]["score"]
        assert more["overall"][name]["score_ci"] == board["overall"][name]["score_ci"]
        for table in board["tables"]:
            a = board["tables"][table]["controllers"][name]
            b = more["tables"][table]["controllers"][name]
            assert (a["score"], a["score_ci"], a["means"]) == (
                b["score"],
                b["score_ci"],
                b["means"],
            )
    kept = [n for n in more["ranking"] if n in board["ranking"]]
    assert kept == board["ranking"]
    for table in board["tables"]:
        order = [n for n in more["tables"][table]["order"] if n in board["ranking"]]
        assert order == board["tables"][table]["order"]


def test_scores_are_normalised_means_with_intervals_and_ranks_never_by_name(pair):
    board, _ = pair
    for table in board["tables"].values():
        for entry in table["controllers"].values():
            low, high = entry["score_ci"]
            assert low <= entry["score"] <= high
        ranks = [table["ranks"][n] for n in table["order"]]
        assert ranks == sorted(ranks) and ranks[0] == 1
        scores = [table["controllers"][n]["score"] for n in table["order"]]
        assert scores == sorted(scores, reverse=True)
    for entry in board["overall"].values():
        assert entry["score_ci"][0] <= entry["score"] <= entry["score_ci"][1]
    top = board["ranking"][0]
    assert 0.0 <= board["overall"][top]["p_improvement_over_next"] <= 1.0


def test_the_roam_score_charges_the_controllers_drift_not_the_robots():
    metrics = {
        "coverage": 0.3,
        "contact_fraction": 0.1,
        "collisions_per_100m": 2.0,
        "drift_controller_pct": 0.5,
        "drift_systematic_pct": 7.0,
        "final_drift_pct": 7.4,
    }
    assert roam_score_v2(metrics) == pytest.approx(100 * 0.3 * 0.9 - 2.0 - 0.5)
    worse_robot = {**metrics, "drift_systematic_pct": 30.0, "final_drift_pct": 30.4}
    assert roam_score_v2(worse_robot) == roam_score_v2(metrics)


def test_a_failed_episode_scores_the_floor_and_never_beats_driving():
    reference = {"random": 0.0, "scripted": 10.0}
    bad = {
        "status": "ok",
        "metrics": {
            "coverage": 0.0,
            "contact_fraction": 1.0,
            "collisions_per_100m": 500.0,
            "drift_controller_pct": 900.0,
        },
    }
    failed = {"status": "failed", "reason": "x"}
    scores = normalised_scores("roam", [bad, failed], reference)
    assert scores.tolist() == [FAILED_SCORE, FAILED_SCORE]


def test_the_markdown_explains_its_columns_and_groups_failures(pair, tmp_path):
    board, out = pair
    text = (out / "leaderboard.md").read_text()
    for words in (
        "| column | track | unit | better | meaning |",
        "random = 0",
        "scripted",
        "GoToGoal",
        '"-" means',
        "## Overall",
        "## roam/realistic",
        "## nav/default",
    ):
        assert words in text, words
    failing = run_benchmark(
        ["scripted", "tests.baselines.faulty_controllers:Raises"],
        replace(TINY_V2, tracks=(TINY_V2.track("roam"),), scenes=("paper",)),
        tmp_path / "fail",
        progress=False,
    )
    md = (tmp_path / "fail" / "leaderboard.md").read_text()
    rows = [r for r in md.splitlines() if "faulty_controllers" in r and "roam/default" in r]
    assert len(rows) == 1 and "| 2 |" in rows[0]  # one line, counted, for both episodes
    assert (
        failing["tables"]["roam/default"]["controllers"][
            "tests.baselines.faulty_controllers:Raises"
        ]["score"]
        == FAILED_SCORE
    )


def test_the_test_split_keeps_seeds_secret_and_reruns_from_the_published_key(tmp_path):
    roam_only = replace(TINY_V2, tracks=(TINY_V2.track("roam"),), scenes=("paper",))
    fresh = SplitKey.fresh_test()
    board = run_benchmark(["random"], roam_only, tmp_path / "a", progress=False, split=fresh)
    assert board["split"] == "test" and board["key_sha256"] == fresh.commitment
    key = (tmp_path / "a" / KEY_FILE_NAME).read_text().strip()
    assert hashlib.sha256(key.encode()).hexdigest() == board["key_sha256"]
    log = (tmp_path / "a" / "episodes.jsonl").read_text()
    records = [json.loads(line) for line in log.splitlines()]
    assert records and all("seed" not in r and "episode" in r for r in records)
    secret_seeds = {str(fresh.episode_seed(k)) for k in range(2)}
    assert not any(s in log for s in secret_seeds)
    assert not any(s in (tmp_path / "a" / "leaderboard.json").read_text() for s in secret_seeds)
    again = SplitKey.from_hex(key, "the published key")
    run_benchmark(["random"], roam_only, tmp_path / "b", progress=False, split=again)
    assert (tmp_path / "a" / "leaderboard.json").read_bytes() == (
        tmp_path / "b" / "leaderboard.json"
    ).read_bytes()
    assert not (tmp_path / "b" / KEY_FILE_NAME).exists()  # a given key is never written out
    dev = run_benchmark(["random"], roam_only, tmp_path / "c", progress=False)
    seeds = {e["seed"] for e in dev["controllers"]["random"]["episodes"]}
    assert seeds == {EVAL_SEED_BASE, EVAL_SEED_BASE + 1}
    assert dev["overall"]["random"]["score"] != board["overall"]["random"]["score"]


def test_a_rerun_into_a_folder_never_loses_the_test_key_an_earlier_run_left_there(tmp_path):
    """The folder is replaced whole: a rerun (a fresh key, a dev run, or the same key read from
    that file) deleted test-key.txt, the only way to rerun the hidden seeds."""
    from baselines.benchmark.run import OutputFolderError

    roam_only = replace(TINY_V2, tracks=(TINY_V2.track("roam"),), scenes=("paper",))
    out = tmp_path / "a"
    run_benchmark(["random"], roam_only, out, progress=False, split=SplitKey.fresh_test())
    key = (out / KEY_FILE_NAME).read_text()
    for split in (SplitKey.fresh_test(), None, SplitKey.from_hex("ab" * 32, "another key")):
        with pytest.raises(OutputFolderError, match="holds test-key.txt, the key of an earlier"):
            run_benchmark(["random"], roam_only, out, progress=False, split=split)
        assert (out / KEY_FILE_NAME).read_text() == key
    same = SplitKey.from_hex(key.strip(), str(out / KEY_FILE_NAME))
    run_benchmark(["random"], roam_only, out, progress=False, split=same)
    assert (out / KEY_FILE_NAME).read_text() == key  # carried into the new output


def test_the_cli_reads_the_key_from_the_environment_never_an_argument(tmp_path):
    env = {**os.environ, "DIFFDRIVE_BENCH_KEY": KEY}
    command = [
        sys.executable,
        "-m",
        "baselines.benchmark",
        "--split",
        "test",
        "--quick",
        "--track",
        "roam",
        "--no-builtins",
        "--controller",
        "random",
        "--no-progress",
        "--out",
        str(tmp_path / "cli"),
    ]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    board = json.loads((tmp_path / "cli" / "leaderboard.json").read_text())
    assert board["key_sha256"] == hashlib.sha256(KEY.encode()).hexdigest()
    assert KEY not in done.stdout + done.stderr
    bad = subprocess.run(
        [*command[:-1], str(tmp_path / "bad")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "DIFFDRIVE_BENCH_KEY": "beef"},
        timeout=120,
    )
    assert bad.returncode == 2 and "at least 16" in bad.stderr


def test_the_full_protocol_has_references_for_every_table():
    for table in (f"{t}/{r}" for t in PROTOCOL_V2.track_names for r in PROTOCOL_V2.robots):
        ref = PROTOCOL_V2.reference(table)
        assert np.isfinite([ref["random"], ref["scripted"]]).all()
        assert ref["scripted"] > ref["random"]


@pytest.mark.slow
def test_the_quick_leaderboard_is_the_same_with_and_without_wide_simd_paths(tmp_path):
    """The same bits on any x86-64 CPU: numpy's AVX2/AVX-512 loops and numba's target CPU
    switched off give byte-identical results (OPENBLAS_* left as the machine sets them)."""
    narrow = {
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "NUMBA_CPU_NAME": "generic",
    }
    boards = []
    for name, extra in (("wide", {}), ("narrow", narrow)):
        out = tmp_path / name
        command = [
            sys.executable,
            "-m",
            "baselines.benchmark",
            "--quick",
            "--workers",
            "2",
            "--no-progress",
            "--out",
            str(out),
        ]
        env = {**os.environ, **extra}
        done = subprocess.run(
            command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200
        )
        assert done.returncode == 0, done.stderr[-2000:]
        boards.append((out / "leaderboard.json").read_bytes())
    assert boards[0] == boards[1]


def test_a_test_split_refuses_an_output_its_controllers_could_read():
    from baselines.benchmark.run import OutputFolderError

    roam_only = replace(TINY_V2, tracks=(TINY_V2.track("roam"),), scenes=("paper",))
    inside = ROOT / "examples" / "bench-out"  # the spec's own folder is readable to it
    with pytest.raises(OutputFolderError, match="test split"):
        run_benchmark(
            ["examples/wall_follower.py:WallFollower"],
            roam_only,
            inside,
            progress=False,
            split=SplitKey.from_hex(KEY, "test"),
        )
    assert not inside.exists()

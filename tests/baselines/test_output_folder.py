"""A rerun never destroys the last complete result: Ctrl-C or SIGTERM halfway through leaves the
earlier leaderboard readable and unchanged, and the partial results beside it, marked."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
COMMAND = [sys.executable, "-m", "baselines.benchmark", "--protocol", "v0", "--quick"]


def _default_sigint() -> None:
    # A job started in the background by a non-interactive shell (as CI may start the suite)
    # inherits SIGINT ignored, and so would the benchmark: give it the default, as a command
    # run in a terminal has, so that Ctrl-C's signal reaches it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _bench(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*COMMAND, "--no-progress", "--out", str(out), *extra],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "out"
    run = _bench(out, "--no-builtins", "--controller", "scripted")
    assert run.wait(timeout=600) == 0, run.stderr.read()
    return out


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_rerun_keeps_the_earlier_complete_leaderboard(complete_run, sig, code):
    out = complete_run
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert json.loads(before["run.json"])["status"] == "complete"
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)  # the other signal's partial results
    # all three builtins and a controller slow enough that the run is still going when the
    # signal comes (the builtins alone can finish between two polls of the log)
    run = _bench(out, "--controller", "tests.baselines.faulty_controllers:Slow")
    log = partial / "episodes.jsonl"
    deadline = time.monotonic() + 300
    while not (log.exists() and log.read_text().count("\n") >= 2):
        assert run.poll() is None, run.stderr.read()
        assert time.monotonic() < deadline, "no episode finished in 300 s"
        time.sleep(0.2)
    os.kill(run.pid, sig)
    assert run.wait(timeout=60) == code
    assert "an earlier complete output is unchanged" in run.stderr.read()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    record = json.loads((partial / "run.json").read_text())
    assert record["status"] == "interrupted"
    assert 2 <= len(log.read_text().splitlines()) < record["episodes_total"]


def test_a_paper_run_and_a_leaderboard_do_not_replace_each_other(tmp_path, capsys):
    """diffdrive-bench paper --out <a leaderboard folder> deleted the leaderboard, and the
    reverse: each tool took the other's run.json as its own earlier output."""
    from baselines.benchmark.cli import main

    board, paper = tmp_path / "board", tmp_path / "paper"
    assert main(["paper", "--steps", "5", "--out", str(paper), "--no-progress"]) == 0
    board.mkdir()
    (board / "run.json").write_text(json.dumps({"tool": "diffdrive-bench", "files": []}))
    before = {p.name: p.read_bytes() for p in paper.iterdir()}
    with pytest.raises(SystemExit):
        main(["--quick", "--no-progress", "--out", str(paper)])
    assert "holds a paper replication (diffdrive-bench paper's output)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["paper", "--steps", "5", "--out", str(board), "--no-progress"])
    assert "holds a leaderboard (diffdrive-bench's output)" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in paper.iterdir()} == before
    assert (board / "run.json").exists()


def test_the_next_run_keeps_an_interrupted_runs_results_beside_its_own(tmp_path, capsys):
    """A rerun deleted the partial folder an interrupted run had left, with what it measured."""
    from baselines.benchmark.run import OutputFolder

    out = tmp_path / "out"
    first = OutputFolder(out).open()
    (first / "run.json").write_text(json.dumps({"tool": "diffdrive-bench", "files": []}))
    (first / "episodes.jsonl").write_text('{"episode": 1}\n')
    second = OutputFolder(out).open()
    assert second == first and not any(second.iterdir())
    kept = tmp_path / "out.interrupted"
    assert (kept / "episodes.jsonl").read_text() == '{"episode": 1}\n'
    assert "out.interrupted" in capsys.readouterr().err

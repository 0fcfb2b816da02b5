"""Running the protocol: the output folder, the episodes in workers, the leaderboard files."""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from baselines.benchmark import runner
from baselines.benchmark.controllers import ControllerSpecError, folder_name
from baselines.benchmark.protocol import episode_tasks, protocol_text, v1_specs
from baselines.benchmark.report import (
    leaderboard,
    leaderboard_v1,
    render_markdown,
    render_markdown_v1,
    write_episode_files,
)

DEFAULT_EPISODE_TIMEOUT = 300.0  # [s] wall clock per episode (a builtin needs well under 1 s)
RUN_RECORD = "run.json"  # marks a folder as this tool's output and says how far the run got
RUN_FILES = {RUN_RECORD, "leaderboard.json", "leaderboard.md", "episodes.jsonl"}
EPISODE_FILES = {"true.tum", "deduced.tum", "trajectory.png"}  # in each controller's folder


# How episodes are run: (tasks, episode timeout) -> (index, result) as each ends, in any order.
EpisodeRunner = Callable[[list[dict[str, Any]], float], Iterator[tuple[int, dict[str, Any]]]]


class OutputFolderError(ValueError):
    """An ``--out`` folder that a run may not write into."""


def _earlier_run(out: Path) -> bool:
    """Whether every entry of ``out`` was written by an earlier run of this tool: its record
    names the tool, and nothing else is in the folder but the files and folders it wrote."""
    try:
        record = json.loads((out / RUN_RECORD).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(record, dict) or record.get("tool") not in ("diffdrive-bench", "paper"):
        return False
    folders, files = record.get("folders", []), record.get("files", [])
    if not all(
        isinstance(v, list) and all(isinstance(n, str) for n in v) for v in (folders, files)
    ):
        return False
    for entry in out.iterdir():
        if entry.is_symlink():
            return False
        if entry.is_dir():
            if entry.name not in folders:
                return False
            if not all(f.is_file() and f.name in EPISODE_FILES for f in entry.iterdir()):
                return False
        elif entry.name not in RUN_FILES and entry.name not in files:
            return False
    return True


def prepare_output(out: Path) -> None:
    """Make ``out`` an empty folder for this run.

    A folder that an earlier run of this tool wrote (its ``run.json`` says so and it holds
    nothing else) is replaced whole, so that every file in it belongs to the new run; any other
    non-empty folder, and a symbolic link, is refused rather than mixed with or deleted.
    """
    if out.is_symlink():
        raise OutputFolderError(f"--out {str(out)!r} is a symbolic link: give the folder itself")
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"--out {str(out)!r} is a file, not a folder")
    if out.exists() and any(out.iterdir()):
        if not _earlier_run(out):
            raise OutputFolderError(
                f"--out {str(out)!r} is not empty and is not the output of an earlier "
                f"diffdrive-bench run (a {RUN_RECORD} naming this tool, and nothing else): "
                "choose a new or empty folder"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def check_specs(specs: list[str]) -> None:
    """Build every controller once, each in a worker process (a factory that crashes, exits or
    hangs cannot take this process down); raise ``ControllerSpecError`` naming each bad spec."""
    errors = runner.check_specs(specs)
    if errors:
        raise ControllerSpecError("\n".join(errors[s] for s in specs if s in errors))


def run_benchmark(
    specs: list[str],
    protocol: dict[str, Any],
    out: Path,
    workers: int = 1,
    progress: bool = True,
    episode_timeout: float = DEFAULT_EPISODE_TIMEOUT,
    run_episodes: EpisodeRunner | None = None,
) -> dict[str, Any]:
    """Run every controller over the protocol in worker processes; write the leaderboard files
    into ``out`` (replaced, see ``prepare_output``); return the JSON record.

    ``run_episodes`` runs the episodes (default: ``workers`` local worker processes; the Ray
    backend passes ``RayCluster.run_episodes``); the files do not depend on which.

    Specs are checked first (``ControllerSpecError`` before anything is written). Episodes are
    appended to ``episodes.jsonl`` as they finish; ``run.json`` says whether the run completed.
    """
    from tqdm import tqdm

    specs = list(dict.fromkeys(specs))
    tasks = episode_tasks(specs, protocol)
    v1 = "tracks" in protocol
    check_specs(v1_specs(specs) if v1 else specs)
    names = [folder_name(s) for s in specs]
    if len(set(names)) != len(names):
        raise ControllerSpecError(f"two controllers map to one output folder: {names}")
    prepare_output(out)
    record = {
        "tool": "diffdrive-bench",
        "status": "running",
        "protocol_text": protocol_text(protocol),
        "controllers": specs,
        "folders": [folder_name(s) for s in specs],
        "episodes_total": len(tasks),
        "episodes_done": 0,
    }
    write_record(out, record)
    episodes: dict[str, list[dict[str, Any]]] = {spec: [] for spec in specs}
    started = time.perf_counter()
    try:
        with open(out / "episodes.jsonl", "w") as log:
            bar = tqdm(
                total=len(tasks), unit="episode", disable=not progress, desc="diffdrive-bench"
            )
            if run_episodes is None:
                results = runner.run_episodes(tasks, workers, episode_timeout)
            else:
                results = run_episodes(tasks, episode_timeout)
            for index, result in results:
                task = tasks[index]
                traj = result.pop("trajectory", None)
                if traj is not None:
                    write_episode_files(
                        out / folder_name(task["name"]),
                        traj,
                        f"{task['name']}: {task['scene']} scene, seed {task['seed']}",
                    )
                episodes[task["name"]].append(result)
                log.write(json.dumps(result, sort_keys=True) + "\n")
                log.flush()
                record["episodes_done"] += 1
                bar.update(1)
            bar.close()
    except BaseException:
        record["status"] = "interrupted"
        write_record(out, record)
        raise
    board = (leaderboard_v1 if v1 else leaderboard)(specs, episodes, protocol)
    (out / "leaderboard.json").write_text(json.dumps(board, indent=2, sort_keys=True) + "\n")
    (out / "leaderboard.md").write_text((render_markdown_v1 if v1 else render_markdown)(board))
    record.update(status="complete", seconds=round(time.perf_counter() - started, 1))
    write_record(out, record)
    return board


def write_record(out: Path, record: dict[str, Any]) -> None:
    """Write the run record that marks ``out`` as this tool's."""
    (out / RUN_RECORD).write_text(json.dumps(record, indent=2) + "\n")

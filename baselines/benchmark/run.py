"""Running the protocol: the output folder, the episodes in workers, the leaderboard files."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from baselines.benchmark.controllers import ControllerSpecError, folder_name
from baselines.benchmark.protocol import episode_tasks, protocol_text
from baselines.benchmark.report import leaderboard, render_markdown, write_episode_files
from baselines.benchmark.runner import Supervisor

DEFAULT_EPISODE_TIMEOUT = 300.0  # [s] wall clock per episode (a builtin needs well under 1 s)
RUN_RECORD = "run.json"  # marks a folder as a diffdrive-bench output; says how far the run got
OUR_FILES = (RUN_RECORD, "leaderboard.json", "episodes.jsonl", "paper_replication.json")


class OutputFolderError(ValueError):
    """An ``--out`` folder that a run may not write into."""


def prepare_output(out: Path) -> None:
    """Make ``out`` an empty folder for this run.

    A folder that an earlier run of this tool wrote (it holds one of ``OUR_FILES``) is replaced
    whole, so that every file in it belongs to the new run; any other non-empty folder is refused
    rather than mixed with or deleted.
    """
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"--out {str(out)!r} is a file, not a folder")
    if out.exists() and any(out.iterdir()):
        if not any((out / name).exists() for name in OUR_FILES):
            raise OutputFolderError(
                f"--out {str(out)!r} is not empty and holds no earlier diffdrive-bench run "
                f"(none of {', '.join(OUR_FILES)}): choose a new or empty folder"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def check_specs(
    specs: list[str], workers: int = 1, timeout: float = DEFAULT_EPISODE_TIMEOUT
) -> None:
    """Build every controller once in a worker process (a factory that crashes or exits cannot
    take this process down); raise ``ControllerSpecError`` naming each bad spec."""
    with Supervisor(min(workers, len(specs)), timeout) as supervisor:
        _check(supervisor, specs)


def _check(supervisor: Supervisor, specs: list[str]) -> None:
    errors = {}
    for index, message, failure in supervisor.map("check", specs):
        if failure is not None:
            message = f"controller {specs[index]!r}: building it ended its process: {failure}"
        if message is not None:
            errors[index] = message
    if errors:
        raise ControllerSpecError("\n".join(errors[i] for i in sorted(errors)))
    names = [folder_name(s) for s in specs]
    if len(set(names)) != len(names):
        raise ControllerSpecError(f"two controllers map to one output folder: {names}")


def run_benchmark(
    specs: list[str],
    protocol: dict[str, Any],
    out: Path,
    workers: int = 1,
    progress: bool = True,
    episode_timeout: float = DEFAULT_EPISODE_TIMEOUT,
) -> dict[str, Any]:
    """Run every controller over the protocol in worker processes; write the leaderboard files
    into ``out`` (replaced, see ``prepare_output``); return the JSON record.

    Specs are checked first (``ControllerSpecError`` before anything is written). Episodes are
    appended to ``episodes.jsonl`` as they finish; ``run.json`` says whether the run completed.
    """
    from tqdm import tqdm

    specs = list(dict.fromkeys(specs))
    tasks = episode_tasks(specs, protocol)
    with Supervisor(min(workers, len(tasks)), episode_timeout) as supervisor:
        _check(supervisor, specs)
        prepare_output(out)
        record = {
            "status": "running",
            "protocol_text": protocol_text(protocol),
            "controllers": specs,
            "episodes_total": len(tasks),
            "episodes_done": 0,
        }
        _write_record(out, record)
        episodes: dict[str, list[dict[str, Any]]] = {spec: [] for spec in specs}
        started = time.perf_counter()
        try:
            with open(out / "episodes.jsonl", "w") as log:
                bar = tqdm(
                    total=len(tasks), unit="episode", disable=not progress, desc="diffdrive-bench"
                )
                for index, result, failure in supervisor.map("episode", tasks):
                    task = tasks[index]
                    if failure is not None:
                        result = {
                            "controller": task["name"],
                            "scene": task["scene"],
                            "seed": task["seed"],
                            "status": "failed",
                            "reason": failure,
                        }
                    traj = result.pop("trajectory", None)
                    if traj is not None:
                        write_episode_files(
                            out / folder_name(result["controller"]),
                            traj,
                            f"{task['name']}: {task['scene']} scene, seed {task['seed']}",
                        )
                    episodes[result["controller"]].append(result)
                    log.write(json.dumps(result, sort_keys=True) + "\n")
                    log.flush()
                    record["episodes_done"] += 1
                    bar.update(1)
                bar.close()
        except BaseException:
            record["status"] = "interrupted"
            _write_record(out, record)
            raise
    board = leaderboard(specs, episodes, protocol)
    (out / "leaderboard.json").write_text(json.dumps(board, indent=2, sort_keys=True) + "\n")
    (out / "leaderboard.md").write_text(render_markdown(board))
    record.update(status="complete", seconds=round(time.perf_counter() - started, 1))
    _write_record(out, record)
    return board


def _write_record(out: Path, record: dict[str, Any]) -> None:
    (out / RUN_RECORD).write_text(json.dumps(record, indent=2) + "\n")

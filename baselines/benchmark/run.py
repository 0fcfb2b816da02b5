"""Running the protocol: the output folder, the episodes in workers, the leaderboard files."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from baselines.benchmark import confine, runner
from baselines.benchmark.controllers import ControllerSpecError, folder_name
from baselines.benchmark.protocol import episode_tasks, protocol_text, protocol_tracks, task_specs
from baselines.benchmark.records import (
    SPLIT_VERSIONS,
    EpisodeResult,
    EpisodeTask,
    Protocol,
    ProtocolV0,
    ProtocolV2,
    version_of,
)
from baselines.benchmark.report import (
    leaderboard,
    leaderboard_v1,
    render_markdown,
    render_markdown_v1,
    write_episode_files,
)
from baselines.benchmark.splits import KEY_FILE_ENV, KEY_FILE_NAME, SplitKey, SplitKeyError

DEFAULT_EPISODE_TIMEOUT = 300.0  # [s] wall clock per episode (a builtin needs well under 1 s)
RUN_RECORD = "run.json"  # marks a folder as this tool's output and says how far the run got
RUN_FILES = {
    RUN_RECORD,
    "leaderboard.json",
    "leaderboard.md",
    "leaderboard.html",
    "episodes.jsonl",
    KEY_FILE_NAME,
}
EPISODE_FILES = {"true.tum", "deduced.tum", "trajectory.png"}  # in each controller's folder


# How episodes are run: (tasks, episode timeout) -> (index, result) as each ends, in any order.
EpisodeRunner = Callable[[list[EpisodeTask], float], Iterator[tuple[int, EpisodeResult]]]


class OutputFolderError(ValueError):
    """An ``--out`` folder that a run may not write into."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: the run stops, marked interrupted, and nothing is lost."""


def foreign_entries(out: Path) -> list[str] | None:
    """What in ``out`` an earlier run of this tool did not write (its ``run.json`` names the tool
    and lists its files and folders); None when there is no such record at all."""
    try:
        record = json.loads((out / RUN_RECORD).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("tool") not in ("diffdrive-bench", "paper"):
        return None
    folders, files = record.get("folders", []), record.get("files", [])
    if not all(
        isinstance(v, list) and all(isinstance(n, str) for n in v) for v in (folders, files)
    ):
        return None
    foreign = []
    for entry in sorted(out.iterdir()):
        if entry.is_symlink():
            foreign.append(f"{entry.name} (a symbolic link)")
        elif entry.is_dir():
            if entry.name not in folders:
                foreign.append(f"{entry.name}/")
            else:
                foreign += [
                    f"{entry.name}/{f.name}"
                    for f in sorted(entry.iterdir())
                    if not (f.is_file() and not f.is_symlink() and f.name in EPISODE_FILES)
                ]
        elif entry.name not in RUN_FILES and entry.name not in files:
            foreign.append(entry.name)
    return foreign


_OUTPUTS = {"diffdrive-bench": "a leaderboard", "paper": "a paper replication"}


def _tool_of(folder: Path) -> str | None:
    """The tool whose run record ``folder`` holds (None: none of this project's)."""
    try:
        record = json.loads((folder / RUN_RECORD).read_text())
    except (OSError, ValueError):
        return None
    tool = record.get("tool") if isinstance(record, dict) else None
    return tool if tool in _OUTPUTS else None


def _check_replaceable(folder: Path, what: str, tool: str | None = None) -> None:
    """Refuse a folder that is neither absent, empty, nor wholly an earlier run's output (of
    ``tool``, where given: a paper run must not replace a leaderboard, nor the reverse)."""
    if folder.is_symlink():
        raise OutputFolderError(
            f"{what} {str(folder)!r} is a symbolic link: give the folder itself"
        )
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(f"{what} {str(folder)!r} is a file, not a folder")
    if not folder.exists() or not any(folder.iterdir()):
        return
    foreign = foreign_entries(folder)
    if foreign is None:
        raise OutputFolderError(
            f"{what} {str(folder)!r} is not empty and is not the output of an earlier "
            f"diffdrive-bench run (it has no {RUN_RECORD} written by this tool): choose a new or "
            "empty folder"
        )
    other = _tool_of(folder)
    if tool is not None and other is not None and other != tool:
        command = "diffdrive-bench paper" if other == "paper" else "diffdrive-bench"
        raise OutputFolderError(
            f"{what} {str(folder)!r} holds {_OUTPUTS[other]} ({command}'s output), which this "
            f"run would replace with {_OUTPUTS[tool]}: choose another folder"
        )
    if foreign:
        shown = ", ".join(foreign[:10]) + (
            f" and {len(foreign) - 10} more" if len(foreign) > 10 else ""
        )
        raise OutputFolderError(
            f"{what} {str(folder)!r} is an earlier run's output but also holds what that run did "
            f"not write: {shown}. A run replaces its output folder whole, so it refuses to delete "
            "them: move them out or choose another folder"
        )


class OutputFolder:
    """Where a run writes: a folder beside ``out`` (``out.partial``), swapped in for ``out`` only
    when the run completes, so that an interrupted or failed run leaves the earlier complete
    output as it was and its own partial results beside it (marked interrupted)."""

    def __init__(self, out: Path, tool: str = "diffdrive-bench"):
        self.out = Path(out)
        self.partial = self.out.with_name(self.out.name + ".partial")
        self.interrupted = self.out.with_name(self.out.name + ".interrupted")
        _check_replaceable(self.out, "--out", tool)
        _check_replaceable(self.partial, "the partial-results folder", tool)
        _check_replaceable(self.interrupted, "the interrupted run's folder", tool)

    def open(self) -> Path:
        """An empty partial folder. An earlier interrupted run's partial results are kept as
        ``out.interrupted`` (replacing an older one there): they are what it measured."""
        if self.partial.exists():
            if self.interrupted.exists():
                shutil.rmtree(self.interrupted)
            os.rename(self.partial, self.interrupted)
            print(
                f"diffdrive-bench: the interrupted run's results in {self.partial} are now in "
                f"{self.interrupted}",
                file=sys.stderr,
            )
        try:
            self.partial.mkdir(parents=True)
        except OSError as e:
            raise OutputFolderError(
                f"--out {str(self.out)!r}: cannot create {str(self.partial)!r} ({e.strerror})"
            ) from None
        return self.partial

    def publish(self) -> Path | None:
        """Swap the completed partial folder in for ``out``. An ``out`` that meanwhile got
        files this tool did not write is kept, renamed, and its new name returned."""
        kept = None
        if self.out.exists():
            if foreign_entries(self.out) == [] or not any(self.out.iterdir()):
                old = self.out.with_name(self.out.name + ".replaced")
                if old.exists():
                    shutil.rmtree(old)
                os.rename(self.out, old)
                os.rename(self.partial, self.out)
                shutil.rmtree(old)
                return None
            kept = _unused(self.out.with_name(self.out.name + ".previous"))
            os.rename(self.out, kept)
        os.rename(self.partial, self.out)
        return kept


def _unused(path: Path) -> Path:
    n, candidate = 1, path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}-{n}")
    return candidate


def _confinement(split: SplitKey | None, confined: bool | None) -> bool:
    """Whether to confine the controllers: as asked, or where the machine can; a test split
    never runs unconfined (its seeds would be readable)."""
    reason = confine.unavailable_reason()
    if split is not None and split.split == "test":
        if confined is False or reason is not None:
            raise confine.ConfinementUnavailable(
                "--split test runs its controllers confined, so that none can read the key or "
                f"the hidden episode: {reason or 'confinement was switched off'}"
            )
        return True
    if confined is None:
        if reason is not None:
            print(
                f"diffdrive-bench: controllers run unconfined here ({reason}); the public dev "
                "split's numbers are the same, a test split refuses to run",
                file=sys.stderr,
            )
        return reason is None
    return confined


def _check_secrets_unreadable(split: SplitKey, out: Path, specs: list[str]) -> None:
    """On a test split, the key file and the output (whose records name the secret episodes)
    must lie outside everything a confined controller may read."""
    roots = confine.spec_paths(specs)
    if split.key_file is not None:
        try:
            confine.check_outside_readable(split.key_file, roots, readable_cwd=False)
        except ValueError as e:
            raise SplitKeyError(f"${KEY_FILE_ENV}: {e}") from None
    for folder in (out, out.with_name(out.name + ".partial")):
        try:
            confine.check_outside_readable(folder, roots, readable_cwd=False)
        except ValueError as e:
            raise OutputFolderError(
                f"--out on a test split: {e} (a controller spec's own folder is readable: "
                "give --out elsewhere)"
            ) from None


def check_specs(
    specs: list[str],
    confined: bool = True,
    extra_writable: tuple[str, ...] = (),
    readable_cwd: bool = True,
) -> None:
    """Build every controller once, each in a worker process (a factory that crashes, exits or
    hangs cannot take this process down); raise ``ControllerSpecError`` naming each bad spec."""
    errors = runner.check_specs(
        specs, confined=confined, extra_writable=extra_writable, readable_cwd=readable_cwd
    )
    if errors:
        raise ControllerSpecError("\n".join(errors[s] for s in specs if s in errors))


def run_benchmark(
    specs: list[str],
    protocol: Protocol,
    out: Path,
    workers: int = 1,
    progress: bool = True,
    episode_timeout: float = DEFAULT_EPISODE_TIMEOUT,
    run_episodes: EpisodeRunner | None = None,
    split: SplitKey | None = None,
    track: str = "all",
    confined: bool | None = None,
    extra_writable: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Run every controller over the protocol in worker processes; write the leaderboard files
    into ``out`` (see ``OutputFolder``: swapped in when the run completes); return the JSON
    record.

    ``run_episodes`` runs the episodes (default: ``workers`` local worker processes; the Ray
    backend passes ``RayCluster.run_episodes``); the files do not depend on which. ``split``
    (v2: the dev split by default) and ``track`` (roam, nav or all) choose the episodes.
    ``confined``: run the controllers confined (``confine``); None confines where the machine
    can and otherwise warns, except on a test split, which refuses to run unconfined.
    ``extra_writable``: folders the controllers may write besides their scratch (tests).

    Specs are checked first (``ControllerSpecError`` before anything is written). Episodes are
    appended to ``episodes.jsonl`` as they finish; ``run.json`` says whether the run completed.
    """
    specs = list(dict.fromkeys(specs))
    protocol = protocol_tracks(protocol, track)
    v2 = isinstance(protocol, ProtocolV2)
    split = (split or SplitKey.dev()) if v2 else split
    tasks = episode_tasks(specs, protocol, split)
    names = [folder_name(s) for s in specs]
    if len(set(names)) != len(names):
        raise ControllerSpecError(f"two controllers map to one output folder: {names}")
    folder = OutputFolder(out)
    kept_key = _earlier_test_key(Path(out), split)
    specs_run = task_specs(tasks)
    confined = _confinement(split, confined)
    secret = split is not None and split.split == "test"
    if secret:
        _check_secrets_unreadable(split, out, specs_run)
    check_specs(specs_run, confined, extra_writable, readable_cwd=not secret)
    staging = folder.open()
    record = {
        "tool": "diffdrive-bench",
        "status": "running",
        "protocol_text": protocol_text(protocol, split) if v2 else protocol_text(protocol),
        "controllers": specs,
        "folders": names,
        "episodes_total": len(tasks),
        "episodes_done": 0,
    }
    write_record(staging, record)
    started = time.perf_counter()
    with marked_interrupted(staging, record):
        if run_episodes is None:
            results = runner.run_episodes(
                tasks,
                workers,
                episode_timeout,
                confined=confined,
                extra_writable=extra_writable,
                readable_cwd=not secret,  # a test split's records there are not for controllers
            )
        else:
            results = run_episodes(tasks, episode_timeout)
        episodes, kept = _run_tasks(tasks, specs, staging, record, progress, results)
    board = _write_results(staging, specs, episodes, kept, protocol, split, kept_key)
    record.update(status="complete", seconds=round(time.perf_counter() - started, 1))
    write_record(staging, record)
    moved = folder.publish()
    if moved is not None:
        print(
            f"diffdrive-bench: {out} gained files during the run that this tool did not write; "
            f"it was kept as {moved}",
            file=sys.stderr,
        )
    return board


def _write_results(
    staging: Path,
    specs: list[str],
    episodes: dict[str, list[dict[str, Any]]],
    kept: list[tuple[EpisodeTask, Any]],
    protocol: Protocol,
    split: SplitKey | None,
    kept_key: str | None = None,
) -> dict[str, Any]:
    """The pictures, the leaderboard files and a fresh key, once every episode has ended."""
    # Pictures and TUM files only now: written during the run they would show later
    # controllers true poses of episodes they are about to drive.
    for task, traj in kept:
        write_episode_files(staging / folder_name(task.name), traj, _title(task))
    board = _leaderboard(specs, episodes, protocol, split)
    (staging / "leaderboard.json").write_text(json.dumps(board, indent=2, sort_keys=True) + "\n")
    (staging / "leaderboard.md").write_text(markdown(board))
    if isinstance(protocol, ProtocolV2):  # one page, pictures inside: after the pictures
        from baselines.benchmark.html import render_html

        (staging / "leaderboard.html").write_text(render_html(board, staging))
    if split is not None and split.fresh:
        (staging / KEY_FILE_NAME).write_text(split.hex + "\n")
    if kept_key is not None:  # the folder is replaced whole: the key it held goes along
        (staging / KEY_FILE_NAME).write_text(kept_key + "\n")
    return board


def _earlier_test_key(out: Path, split: SplitKey | None) -> str | None:
    """The test-split key an earlier run left in ``out``, where this run uses that same key
    (it is carried into the new output); a ``OutputFolderError`` where this run would replace
    the folder without it, losing the only way to rerun that run's hidden seeds."""
    path = out / KEY_FILE_NAME
    if not path.is_file():
        return None
    try:
        earlier = path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        earlier = None
    if split is not None and split.split == "test" and not split.fresh and earlier == split.hex:
        return earlier
    raise OutputFolderError(
        f"--out {str(out)!r} holds {KEY_FILE_NAME}, the key of an earlier test-split run, and "
        "this run would replace the folder without it (the key is the only way to rerun that "
        f"run's seeds): run with DIFFDRIVE_BENCH_KEY_FILE={path} to use it again, or move it "
        "out first, or choose another folder"
    )


def _run_tasks(
    tasks: list[EpisodeTask],
    specs: list[str],
    staging: Path,
    record: dict[str, Any],
    progress: bool,
    results: Iterator[tuple[int, EpisodeResult]],
) -> tuple[dict[str, list[dict[str, Any]]], list[tuple[EpisodeTask, Any]]]:
    """Every episode, logged to ``episodes.jsonl`` as it ends; the JSON records per controller
    (what the leaderboard is made of) and the kept (task, trajectory) pairs."""
    from tqdm import tqdm

    episodes: dict[str, list[dict[str, Any]]] = {spec: [] for spec in specs}
    kept = []
    with open(staging / "episodes.jsonl", "w") as log:
        bar = tqdm(total=len(tasks), unit="episode", disable=not progress, desc="diffdrive-bench")
        for index, result in results:
            task = tasks[index]
            if result.trajectory is not None:
                kept.append((task, result.trajectory))
            entry = result.to_json()
            episodes[task.name].append(entry)
            log.write(json.dumps(entry, sort_keys=True) + "\n")
            log.flush()
            record["episodes_done"] += 1
            if record["episodes_done"] % 50 == 0:  # how far it got, should it be killed
                write_record(staging, record)
            bar.update(1)
        bar.close()
    return episodes, kept


def _title(task: EpisodeTask) -> str:
    """The trajectory picture's heading: controller, scene, episode; then which robot."""
    where = f"{task.scene} scene"
    if task.episode is not None:
        which = f"episode {task.episode}" + (f", seed {task.seed}" if task.split == "dev" else "")
    else:
        which = f"seed {task.seed}"
    return f"{task.name}: {where}, {which}\n{_robot(task)}"


def _robot(task: EpisodeTask) -> str:
    """The episode's robot: its preset (v0 has the default one) and, for a fleet robot, the
    errors drawn for it, found by resetting the task's env with its seed (as the episode did).
    A test split's are not shown: its seeds stay secret, so does what they draw."""
    preset = task.preset
    if task.robot != "dani":
        return f"{task.robot}, {preset} preset"
    if preset != "realistic":
        return f"{preset} robot"
    if not task.public:
        return "realistic robot (drawn from the fleet; the test split's draws are not shown)"
    import gymnasium as gym

    from diffdrive_env.rendering import robot_caption

    env = gym.make(task.env, scene=task.scene, preset=preset, **task.env_options)
    try:
        env.reset(seed=task.seed)
        return robot_caption(preset, env.unwrapped.episode_config.robot)
    finally:
        env.close()


def _leaderboard(
    specs: list[str],
    episodes: dict[str, list[dict[str, Any]]],
    protocol: Protocol,
    split: SplitKey | None,
) -> dict[str, Any]:
    if isinstance(protocol, ProtocolV2):
        from baselines.benchmark.leaderboard_v2 import leaderboard_v2

        return leaderboard_v2(specs, episodes, protocol, split)
    if isinstance(protocol, ProtocolV0):
        return leaderboard(specs, episodes, protocol)
    return leaderboard_v1(specs, episodes, protocol)


def markdown(board: dict[str, Any]) -> str:
    """The leaderboard's Markdown for a record of any protocol version (its protocol's
    ``"version"`` says which)."""
    version = version_of(board["protocol"]["version"])
    if version in SPLIT_VERSIONS:
        from baselines.benchmark.leaderboard_v2 import render_markdown_v2

        return render_markdown_v2(board)
    return (render_markdown if version == "v0" else render_markdown_v1)(board)


@contextmanager
def marked_interrupted(folder: Path, record: dict[str, Any]) -> Iterator[None]:
    """Mark the run record interrupted when the block is left by any exception (Ctrl-C,
    SIGTERM, an error), so that a partial folder always says how it ended."""
    try:
        yield
    except BaseException:
        record["status"] = "interrupted"
        write_record(folder, record)
        raise


def write_record(out: Path, record: dict[str, Any]) -> None:
    """Write the run record that marks ``out`` as this tool's."""
    (out / RUN_RECORD).write_text(json.dumps(record, indent=2) + "\n")

"""Training curves of ``diffdrive-train`` runs: episode return and the benchmark's table score
against timesteps, the mean over runs (training seeds) with the min-max spread shaded.

    python -m benchmarks.training_curves runs/roam-s0 runs/roam-s1 runs/roam-s2 \\
        --out docs/training_roam.png

Each RUN_DIR is a run's ``--out`` folder. The episode return is the run's own periodic
evaluation (``evaluations`` in ``policy.json``: the mean return of its deterministic episodes,
10 for roam and 40 for nav, the same episodes at every evaluation). The table score is computed
here: every checkpoint of the run
(``checkpoints/ppo_*_steps.zip``, and ``final_model.zip`` at the run's last step) is exported to
numpy and run through the benchmark's episodes of the protocol whose physics the run trained on
(the record's ``traction_model``: v3 for the split model, v2 for the pivot model, which a
record that names none trained on) of the run's track (taken from the
record: roam or nav; nav in the odometry frame, as its table ranks) on one robot, each episode
scored as the leaderboard scores it and normalised against the protocol's fixed references of
that table (random = 0, scripted = 100), then averaged over the episodes as the table does. The
episodes use the final-score seeds of ``diffdrive-train`` (20,000,000 on), which no training
run draws and which are not the benchmark's dev split, so the curve is not the leaderboard's
number but measured the same way. Runs must share their evaluation and checkpoint steps (the
same configuration). ``--json`` writes every number the figure plots. Needs the train extra
(stable-baselines3 loads the checkpoints).
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from baselines.benchmark.episode import run_episode
from baselines.benchmark.leaderboard_v2 import normalised_scores
from baselines.benchmark.protocol import PROTOCOL_V2, PROTOCOL_V3, episode_tasks, protocol_tracks
from baselines.train_common import FINAL_SCORE_SEEDS, RECORD, TASKS
from diffdrive_env.cli_types import create_folder, output_file, picture_file, positive_int

CHECKPOINT = re.compile(r"ppo_(\d+)_steps\.zip")
# The protocol that scores a run, by the physics it trained on (PPOConfig.traction_model)
PROTOCOL_OF_PHYSICS = {"split": PROTOCOL_V3, "pivot": PROTOCOL_V2}
SPREAD = "min-max over runs"


def run_task(record: dict[str, Any]) -> str:
    """The task a run trained (roam or nav): the record's ``task``, else its command's --task."""
    if "task" in record:
        task = record["task"]
    else:
        words = record.get("command", "").replace("=", " ").split()
        task = words[words.index("--task") + 1] if "--task" in words else "roam"
    if task not in TASKS:
        raise ValueError(f"the record's task {task!r} is not one of {', '.join(TASKS)}")
    return task


def run_protocol(record: dict[str, Any]) -> Any:
    """The protocol that scores a run: the one of the traction model its record's configuration
    names; a record that names none is read as a pivot run's (protocol v2)."""
    physics = record.get("config", {}).get("traction_model", "pivot")
    if physics not in PROTOCOL_OF_PHYSICS:
        raise ValueError(f"the record's traction_model {physics!r} is not one of "
                         f"{', '.join(PROTOCOL_OF_PHYSICS)}")  # fmt: skip
    return PROTOCOL_OF_PHYSICS[physics]


def checkpoints(run_dir: Path, record: dict[str, Any]) -> list[tuple[int, Path]]:
    """A run's scored models, by step: its checkpoints and its final model at its last step."""
    found = []
    for path in (run_dir / "checkpoints").glob("ppo_*_steps.zip"):
        match = CHECKPOINT.fullmatch(path.name)
        if match:
            found.append((int(match.group(1)), path))
    final = run_dir / "final_model.zip"
    if final.exists():
        found.append((int(record["timesteps"]), final))
    if not found:
        raise ValueError(f"{run_dir}: no checkpoints/ppo_*_steps.zip nor final_model.zip to score")
    return sorted(found)


def score_tasks(task: str, robot: str, episodes: int, protocol: Any = PROTOCOL_V3) -> list[Any]:
    """The benchmark episodes that score a checkpoint: ``protocol``'s of ``task`` on ``robot``,
    ``episodes`` per scene (nav: odometry frame only) on the final-score seeds."""
    if not 1 <= episodes <= len(FINAL_SCORE_SEEDS):
        raise ValueError(
            f"episodes must be 1 to {len(FINAL_SCORE_SEEDS)} per scene, got {episodes}"
        )
    if robot not in protocol.robots:
        raise ValueError(f"robot {robot!r}: expected one of {', '.join(protocol.robots)}")
    protocol = replace(
        protocol_tracks(protocol, task), robots=(robot,), episodes_per_scene=episodes
    )
    return [
        replace(t, seed=FINAL_SCORE_SEEDS[t.episode])  # not the dev split's seed
        for t in episode_tasks(["checkpoint"], protocol)
        if t.goal_frame in (None, "odometry")
    ]


def table_score(
    model_path: Path, tasks: list[Any], task: str, robot: str, protocol: Any = PROTOCOL_V3
) -> float:
    """The mean normalised score of a saved SB3 model over ``tasks`` (the table's statistic,
    against ``protocol``'s references)."""
    from stable_baselines3 import PPO

    from baselines.ppo import NumpyPolicy, export_actor

    with tempfile.TemporaryDirectory() as tmp:
        export_actor(PPO.load(model_path, device="cpu"), Path(tmp) / "actor.npz")
        actor = NumpyPolicy.load(Path(tmp) / "actor.npz")  # the benchmark's exact pass
    episodes = [run_episode(t, actor).to_json() for t in tasks]
    reference = protocol.reference(f"{task}/{robot}")
    return float(np.mean(normalised_scores(task, episodes, reference)))


def read_record(run_dir: Path) -> dict[str, Any]:
    """A run folder's training record, checked for what the curves read (before any scoring:
    a bad folder found after hours of it would lose them)."""
    path = run_dir / RECORD
    if not path.is_file():
        raise ValueError(
            f"{run_dir}: no {RECORD} (a folder of diffdrive-train's, after its run finished)"
        )
    try:
        record = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a training record ({e})") from None
    if not isinstance(record, dict):
        raise ValueError(f"{path}: not a training record (a JSON object)")
    missing = [key for key in ("seed", "timesteps", "evaluations") if key not in record]
    evaluations = record.get("evaluations")
    if (
        missing
        or not isinstance(evaluations, list)
        or not all(
            isinstance(e, dict) and {"timesteps", "mean_return"} <= set(e) for e in evaluations
        )
    ):
        raise ValueError(
            f"{path}: not a training record: it needs seed, timesteps and evaluations (each "
            f"with timesteps and mean_return){'; missing ' + ', '.join(missing) if missing else ''}"
        )
    run_task(record), run_protocol(record), checkpoints(run_dir, record)  # refused here too
    return record


def run_curves(
    run_dir: Path, robot: str, episodes: int, record: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One run's curves: its evaluations' mean returns and its checkpoints' table scores."""
    record = read_record(run_dir) if record is None else record
    task = run_task(record)
    protocol = run_protocol(record)
    tasks = score_tasks(task, robot, episodes, protocol)
    scored = [
        (step, table_score(path, tasks, task, robot, protocol))
        for step, path in checkpoints(run_dir, record)
    ]
    return {
        "run": run_dir.as_posix(),
        "task": task,
        "protocol": protocol.name,
        "seed": record["seed"],
        "eval_episodes": record.get("config", {}).get("eval_episodes", 10),  # 10 before nav had 12
        "return": {
            "timesteps": [e["timesteps"] for e in record["evaluations"]],
            "values": [e["mean_return"] for e in record["evaluations"]],
        },
        "score": {"timesteps": [s for s, _ in scored], "values": [v for _, v in scored]},
    }


def spread(runs: list[dict[str, Any]], key: str) -> dict[str, list[float]]:
    """Mean, min and max over runs of curve ``key`` at each step (the runs must share steps)."""
    steps = runs[0][key]["timesteps"]
    for run in runs[1:]:
        if run[key]["timesteps"] != steps:
            raise ValueError(
                f"{run['run']} has {key} at other steps than {runs[0]['run']}: the runs must "
                "share their configuration (evaluation and checkpoint steps)"
            )
    values = np.array([run[key]["values"] for run in runs], dtype=np.float64)
    return {
        "timesteps": list(steps),
        "mean": values.mean(axis=0).tolist(),
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
    }


def curves(run_dirs: list[Path], robot: str = "default", episodes: int = 5) -> dict[str, Any]:
    """Every run's curves and their spread; all runs must be of one task."""
    records = [read_record(Path(d)) for d in run_dirs]  # every folder checked first
    tasks = {run_task(r) for r in records}
    protocols = {run_protocol(r).name for r in records}
    if len(tasks) > 1 or len(protocols) > 1:
        runs = [{"task": run_task(r), "protocol": run_protocol(r).name} for r in records]
    else:
        runs = [run_curves(Path(d), robot, episodes, r) for d, r in zip(run_dirs, records)]
    tasks = {run["task"] for run in runs}
    if len(tasks) > 1:
        raise ValueError(f"the runs trained different tasks ({', '.join(sorted(tasks))})")
    protocols = {run["protocol"] for run in runs}
    if len(protocols) > 1:
        raise ValueError(
            f"the runs trained on different physics (scored by protocols "
            f"{', '.join(sorted(protocols))}): give runs of one traction model"
        )
    seeds = FINAL_SCORE_SEEDS[:episodes]
    evaluated = sorted({run["eval_episodes"] for run in runs})
    return {
        "task": runs[0]["task"],
        "table": f"{runs[0]['task']}/{robot}",
        "protocol": runs[0]["protocol"],
        "score_seeds": [seeds[0], seeds[-1]],
        "episodes_per_scene": episodes,
        "eval_episodes": "/".join(map(str, evaluated)),
        "spread": SPREAD,
        "runs": runs,
        "return": spread(runs, "return"),
        "score": spread(runs, "score"),
    }


def _panel(ax: Any, data: dict[str, Any], key: str, runs: list[dict[str, Any]]) -> None:
    s = data[key]
    steps = np.array(s["timesteps"]) / 1e6
    if len(runs) > 1:  # one run has no spread to shade
        ax.fill_between(steps, s["min"], s["max"], alpha=0.25, label=SPREAD)
    label = "one training seed" if len(runs) == 1 else f"mean of {len(runs)} training seeds"
    ax.plot(steps, s["mean"], "o-", ms=3, lw=2, label=label)
    ax.set_xlabel("timesteps (millions)")
    ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)


def plot(data: dict[str, Any], path: str | Path) -> Any:
    """Episode return (left) and table score (right) against timesteps; returns the Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = data["runs"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    _panel(left, data, "return", runs)
    left.set_ylabel(f"mean episode return ({data['eval_episodes']} evaluation episodes)")
    left.set_title("Episode return (each run's periodic evaluation)", fontsize=10)
    _panel(right, data, "score", runs)
    right.axhline(100, ls="--", color="green", label="scripted = 100")
    right.axhline(0, ls=":", color="red", label="random = 0")
    right.set_ylabel(f"{data['table']} score (normalised)")
    low, high = data["score_seeds"]
    right.set_title(
        f"Benchmark table score of the checkpoints, protocol {data['protocol']}\n"
        f"({data['episodes_per_scene']} episodes per scene, seeds {low:,}-{high:,}, not "
        "trained on)",
        fontsize=10,
    )
    handles, labels = right.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=9)
    numbers = ", ".join(str(r["seed"]) for r in runs)
    seeds = f"training seed{'s' if len(runs) > 1 else ''} {numbers}"
    fig.suptitle(f"PPO training, task {data['task']} ({seeds})", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.training_curves",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=picture_file, required=True, help="the figure (.png)")
    parser.add_argument(
        "--robot", choices=PROTOCOL_V3.robots, default="default", help="the table's robot"
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        default=5,
        help=f"episodes per scene scoring each checkpoint, at most {len(FINAL_SCORE_SEEDS)} (5)",
    )
    parser.add_argument("--json", type=output_file, help="also write the plotted numbers here")
    args = parser.parse_args(argv)
    for path in (args.out, args.json):
        if path is not None:
            create_folder(parser, path.parent, "the folder of")
    try:
        data = curves(args.run_dirs, args.robot, args.episodes)
    except ValueError as e:
        parser.error(str(e))
    if args.json:  # first: the scores are what took the time
        args.json.write_text(json.dumps(data, indent=2) + "\n")
    plot(data, args.out)
    final = data["score"]
    print(
        f"wrote {args.out}: {data['table']} score of the last checkpoint {final['mean'][-1]:.1f} "
        f"(min {final['min'][-1]:.1f}, max {final['max'][-1]:.1f}) over {len(data['runs'])} runs"
    )


if __name__ == "__main__":
    main()

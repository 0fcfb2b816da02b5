"""The leaderboard: ranking, the JSON record, the Markdown table, the episode files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from baselines.benchmark.controllers import BUILTINS, folder_name
from baselines.benchmark.protocol import protocol_text
from baselines.metrics import SCORE_FORMULA, controller_score, summarise
from deduction import Trajectory, plot_trajectory, save_tum

TABLE_COLUMNS = [
    ("return", "return", "{:.1f}"),
    ("distance_m", "distance [m]", "{:.1f}"),
    ("coverage", "coverage", "{:.3f}"),
    ("collisions_per_100m", "collisions/100 m", "{:.1f}"),
    ("contact_fraction", "time in contact", "{:.3f}"),
    ("min_clearance_m", "min clearance [m]", "{:.3f}"),
    ("command_jerk", "command jerk", "{:.4f}"),
    ("tracking_rms_rad_s", "tracking RMS [rad/s]", "{:.2f}"),
    ("final_drift_pct", "final drift [%]", "{:.2f}"),
    ("ate_m", "ATE, unaligned [m]", "{:.3f}"),
    ("rpe_pct", "RPE [%]", "{:.2f}"),
    ("heading_drift_deg_per_m", "heading drift [deg/m]", "{:.3f}"),
]
METRIC_NOTES = (
    "ATE is the RMS of the position error over the episode without any alignment (evo's "
    "`evo_ape` without `--align` gives the same number); RPE is the mean translation drift per "
    "metre over every 1 m stretch of the true path, in % (`deduction.rpe`, KITTI-style)."
)


def leaderboard(
    specs: list[str], episodes: dict[str, list], protocol: dict[str, Any]
) -> dict[str, Any]:
    """The JSON record of a run: protocol, versions, every episode, summaries and the ranking."""
    controllers = {}
    order = {(scene, seed): i for i, (scene, seed) in enumerate(_cells(protocol))}
    for spec in specs:
        eps = sorted(episodes[spec], key=lambda e: order[(e["scene"], e["seed"])])
        ok = sum(e["status"] == "ok" for e in eps)
        score = controller_score(eps)
        controllers[spec] = {
            "spec": BUILTINS.get(spec, spec),
            "folder": folder_name(spec),
            "episodes": eps,
            "summary": summarise(eps),
            "per_scene": {
                scene: summarise([e for e in eps if e["scene"] == scene])
                for scene in protocol["scenes"]
            },
            "success_fraction": ok / len(eps) if eps else 0.0,
            "failures": [
                {"scene": e["scene"], "seed": e["seed"], "reason": e["reason"]}
                for e in eps
                if e["status"] != "ok"
            ],
            # JSON has no -inf: a failed score is null (see score_formula).
            "score": None if math.isinf(score) else round(score, 6),
        }
    ranking = sorted(specs, key=lambda s: (-_score(controllers[s]), s))
    return {
        "protocol": protocol,
        "protocol_text": protocol_text(protocol),
        "versions": _versions(),
        "score_formula": SCORE_FORMULA,
        "metric_notes": METRIC_NOTES,
        "ranking": ranking,
        "controllers": controllers,
    }


def _score(entry: dict[str, Any]) -> float:
    return -math.inf if entry["score"] is None else entry["score"]


def _cells(protocol: dict[str, Any]) -> list[tuple[str, int]]:
    return [(scene, seed) for scene in protocol["scenes"] for seed in protocol["seeds"]]


def _versions() -> dict[str, str]:
    """Versions that the numbers depend on (a long physics rollout is sensitive to the last
    bit of floating-point results)."""
    from importlib.metadata import version

    import diffdrive_env as pkg

    names = ("numpy", "pymunk", "gymnasium")
    return {"diffdrive": pkg.__version__, **{name: version(name) for name in names}}


def render_markdown(board: dict[str, Any]) -> str:
    """The leaderboard as Markdown: generated, never hand-edited."""
    lines = [
        "# DiffDrive leaderboard",
        "",
        f"**Protocol.** {board['protocol_text']}.",
        "",
        "**Versions.** " + ", ".join(f"{k} {v}" for k, v in board["versions"].items()) + ".",
        "",
        f"**Ranking.** {board['score_formula']}. Cells: median (IQR) over the successful "
        f"episodes. {board['metric_notes']}",
        "",
        "| rank | controller | score | " + " | ".join(c[1] for c in TABLE_COLUMNS) + " |",
        "|---" * (3 + len(TABLE_COLUMNS)) + "|",
    ]
    for rank, name in enumerate(board["ranking"], 1):
        entry = board["controllers"][name]
        cells = []
        for key, _, fmt in TABLE_COLUMNS:
            stat = entry["summary"].get(key)
            cells.append(
                "-" if stat is None else f"{fmt.format(stat['median'])} ({fmt.format(stat['iqr'])})"
            )
        ok = entry["success_fraction"]
        label = f"`{name}`" + ("" if ok == 1 else f" ({100 * ok:.0f} % episodes ok)")
        score = "failed" if entry["score"] is None else f"{entry['score']:.2f}"
        lines.append(f"| {rank} | {label} | {score} | " + " | ".join(cells) + " |")
    failures = [(n, f) for n in board["ranking"] for f in board["controllers"][n]["failures"]]
    if failures:
        lines += ["", "## Failed episodes", ""]
        lines += [f"- `{n}` {f['scene']} seed {f['seed']}: {f['reason']}" for n, f in failures]
    rep = board["protocol"]["representative_episode"]
    lines += [
        "",
        f"Per controller, the representative episode (scene {rep['scene']}, seed {rep['seed']}) "
        "is in its folder (`"
        + "`, `".join(board["controllers"][n]["folder"] for n in board["ranking"])
        + "`): `trajectory.png` (true vs deduced), `true.tum`, `deduced.tum` (evo reads them).",
        "",
    ]
    return "\n".join(lines)


def write_episode_files(
    folder: Path, traj: Trajectory, title: str, prefix: str = "", extra: dict | None = None
) -> None:
    """TUM files of the true and deduced trajectory, and the true-vs-deduced picture."""
    folder.mkdir(parents=True, exist_ok=True)
    save_tum(folder / f"{prefix}true.tum", traj.t, traj.true)
    save_tum(folder / f"{prefix}deduced.tum", traj.t, traj.deduced)
    name = f"{prefix}replication.png" if prefix else "trajectory.png"
    plot_trajectory(traj, folder / name, title=title, extra=extra)

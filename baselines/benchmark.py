"""``diffdrive-bench``: rank controllers on control quality, judged by trajectory deduction.

    diffdrive-bench                      # protocol v0, builtin controllers, into bench-out/
    diffdrive-bench --quick              # the same with fewer seeds and shorter episodes
    diffdrive-bench --controller my_pkg.my_module:MyController --workers 2
    diffdrive-bench paper                # the seed paper's 21,000-period replication

Every output (terminal, leaderboard.md, leaderboard.json) starts with the protocol. Episodes
are independent and seeded, so ``--workers N`` gives the same bytes as ``--workers 1``.
Episode results are appended to ``episodes.jsonl`` as they finish: an interrupted run keeps
what it measured. A controller that raises or returns a bad action fails that episode (the
reason is recorded) and the run goes on.
"""

from __future__ import annotations

import argparse
import importlib
import json
import multiprocessing
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.metrics import composite_score, episode_metrics, summarise
from deduction import DeadReckoning, Trajectory, plot_trajectory, save_tum

PROTOCOL_V0: dict[str, Any] = {
    "version": "v0",
    "env": "DiffDrive-v0",
    "preset": "default",
    "scenes": ["paper", "clutter"],
    "seeds": list(range(20)),
    "episode_steps": 1000,
    "deduction": {"wrapper": "DeadReckoning", "method": "paper", "source": "measured"},
    "representative_episode": {"scene": "paper", "seed": 0},
}
PROTOCOL_V0_QUICK = {**PROTOCOL_V0, "version": "v0-quick", "seeds": [0, 1, 2], "episode_steps": 600}

BUILTINS = {
    "scripted": "baselines.scripted:ScriptedAvoider",
    "ppo": "baselines.ppo:NumpyPolicy.load",
    "random": "baselines.scripted:RandomController",
}
SCORE_FORMULA = (
    "score = success x (100 x coverage x (1 - contact_fraction) - collisions_per_100m "
    "- final_drift_pct), on the medians over episodes"
)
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
    ("ate_m", "ATE [m]", "{:.3f}"),
    ("heading_drift_deg_per_m", "heading drift [deg/m]", "{:.3f}"),
]


class ControllerSpecError(ValueError):
    """A ``--controller`` spec that cannot be turned into a controller."""


def load_controller(spec: str) -> Any:
    """Build a controller from ``name`` (a builtin) or ``package.module:Factory``.

    ``Factory`` may be a dotted attribute path (``module:Class.method``); it is called without
    arguments and must return an object with ``predict``.
    """
    target = BUILTINS.get(spec, spec)
    if ":" not in target:
        raise ControllerSpecError(
            f"controller {spec!r}: expected a builtin ({', '.join(BUILTINS)}) or "
            "'package.module:Factory'"
        )
    module_name, attr_path = target.split(":", 1)
    try:
        module = importlib.import_module(module_name)
    except Exception as e:  # noqa: BLE001 - any import failure is the user's spec
        raise ControllerSpecError(f"controller {spec!r}: cannot import {module_name!r}: {e}") from e
    obj: Any = module
    for part in attr_path.split("."):
        if not hasattr(obj, part):
            raise ControllerSpecError(f"controller {spec!r}: {module_name} has no {attr_path!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ControllerSpecError(f"controller {spec!r}: {attr_path!r} is not callable")
    try:
        controller = obj()
    except Exception as e:  # noqa: BLE001
        raise ControllerSpecError(f"controller {spec!r}: calling {attr_path}() failed: {e}") from e
    if not callable(getattr(controller, "predict", None)):
        raise ControllerSpecError(
            f"controller {spec!r}: {attr_path}() returned {type(controller).__name__}, which "
            "has no predict(obs, state=None, episode_start=None, deterministic=True)"
        )
    return controller


def _checked_action(action: Any) -> np.ndarray:
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (2,):
        raise ValueError(f"predict returned an action of shape {arr.shape}, expected (2,)")
    if not np.isfinite(arr).all():
        raise ValueError(f"predict returned a non-finite action {arr.tolist()}")
    return arr


def run_episode(task: dict[str, Any], controller: Any = None) -> dict[str, Any]:
    """One seeded episode of one controller; never raises for the controller's faults.

    The controller is built from ``task["spec"]`` (so that worker processes can rebuild it)
    unless one is given.
    """
    scene, seed, steps = task["scene"], task["seed"], task["steps"]
    if controller is None:
        controller = load_controller(task["spec"])
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene=scene, max_episode_steps=steps),
        method=task["method"],
        source=task["source"],
    )
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    if callable(getattr(controller, "reset", None)):
        controller.reset(seed)
    total, actions, clearance = 0.0, [], float("inf")
    result: dict[str, Any] = {"controller": task["name"], "scene": scene, "seed": seed}
    state, start = None, np.ones((1,), dtype=bool)
    try:
        for _ in range(steps):
            try:
                raw, state = controller.predict(
                    obs, state=state, episode_start=start, deterministic=True
                )
                action = _checked_action(raw)
            except Exception as e:  # noqa: BLE001 - recorded, the run goes on
                result.update(status="failed", reason=f"{type(e).__name__}: {e}", step=len(actions))
                return result
            start = np.zeros((1,), dtype=bool)
            actions.append(np.clip(action, -1.0, 1.0))
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            clearance = min(clearance, float(base.world.sensor.cast(*base.robot.pose).min()))
            if terminated or truncated:
                break
        traj = env.trajectory()
        result["status"] = "ok"
        result["metrics"] = _rounded(
            episode_metrics(
                traj,
                total,
                np.array(actions),
                clearance,
                base.robot.bounding_radius,
                base.robot.max_wheel_speed,
            )
        )
        if task.get("keep_trajectory"):
            result["trajectory"] = traj
        return result
    finally:
        env.close()


def _rounded(metrics: dict[str, float]) -> dict[str, float]:
    """Round for stable, readable JSON (the values are deterministic anyway)."""
    return {k: float(f"{v:.9g}") for k, v in metrics.items()}


def evaluate_controller(
    controller: Any, scene: str, seeds: Any, steps: int, name: str = "controller"
) -> dict[str, dict[str, float]]:
    """Median and IQR of the benchmark metrics of an in-memory controller (used by training)."""
    deduction = PROTOCOL_V0["deduction"]
    episodes = [
        run_episode(
            {
                "name": name,
                "scene": scene,
                "seed": seed,
                "steps": steps,
                "method": deduction["method"],
                "source": deduction["source"],
            },
            controller,
        )
        for seed in seeds
    ]
    return summarise(episodes)


def protocol_text(protocol: dict[str, Any]) -> str:
    p = protocol
    return (
        f"DiffDrive benchmark protocol {p['version']}: {p['env']} preset={p['preset']}, "
        f"scenes {', '.join(p['scenes'])}, seeds {p['seeds'][0]}..{p['seeds'][-1]} "
        f"({len(p['seeds'])} per scene), {p['episode_steps']} control periods per episode, "
        f"{p['deduction']['wrapper']}(method={p['deduction']['method']}, "
        f"source={p['deduction']['source']})"
    )


def _map(fn: Callable, tasks: list, workers: int):
    if workers <= 1:
        yield from map(fn, tasks)
        return
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from pool.imap(fn, tasks)


def run_benchmark(
    specs: list[str],
    protocol: dict[str, Any],
    out: Path,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every controller over the protocol; write the leaderboard files; return the JSON."""
    out.mkdir(parents=True, exist_ok=True)
    rep = protocol["representative_episode"]
    tasks = [
        {
            "name": spec,
            "spec": spec,
            "scene": scene,
            "seed": seed,
            "steps": protocol["episode_steps"],
            "method": protocol["deduction"]["method"],
            "source": protocol["deduction"]["source"],
            "keep_trajectory": scene == rep["scene"] and seed == rep["seed"],
        }
        for spec in specs
        for scene in protocol["scenes"]
        for seed in protocol["seeds"]
    ]
    from tqdm import tqdm

    episodes: dict[str, list[dict[str, Any]]] = {spec: [] for spec in specs}
    with open(out / "episodes.jsonl", "w") as log:
        bar = tqdm(
            _map(run_episode, tasks, workers),
            total=len(tasks),
            unit="episode",
            disable=not progress,
            desc="diffdrive-bench",
        )
        for result in bar:
            traj = result.pop("trajectory", None)
            if traj is not None:
                _write_episode_files(
                    out / _slug(result["controller"]),
                    traj,
                    f"{result['controller']}: {result['scene']} scene, seed {result['seed']}",
                )
            episodes[result["controller"]].append(result)
            log.write(json.dumps(result, sort_keys=True) + "\n")
            log.flush()
    board = _leaderboard(specs, episodes, protocol)
    (out / "leaderboard.json").write_text(json.dumps(board, indent=2, sort_keys=True) + "\n")
    (out / "leaderboard.md").write_text(render_markdown(board))
    return board


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _write_episode_files(
    folder: Path, traj: Trajectory, title: str, prefix: str = "", extra: dict | None = None
) -> None:
    """TUM files of the true and deduced trajectory, and the true-vs-deduced picture."""
    folder.mkdir(parents=True, exist_ok=True)
    save_tum(folder / f"{prefix}true.tum", traj.t, traj.true)
    save_tum(folder / f"{prefix}deduced.tum", traj.t, traj.deduced)
    name = f"{prefix}replication.png" if prefix else "trajectory.png"
    plot_trajectory(traj, folder / name, title=title, extra=extra)


def _leaderboard(
    specs: list[str], episodes: dict[str, list], protocol: dict[str, Any]
) -> dict[str, Any]:
    controllers = {}
    for spec in specs:
        eps = episodes[spec]
        summary = summarise(eps)
        ok = sum(e["status"] == "ok" for e in eps)
        controllers[spec] = {
            "spec": BUILTINS.get(spec, spec),
            "episodes": eps,
            "summary": summary,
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
        }
        controllers[spec]["score"] = round(
            composite_score(summary, controllers[spec]["success_fraction"]), 6
        )
    ranking = sorted(specs, key=lambda s: (-controllers[s]["score"], s))
    return {
        "protocol": protocol,
        "protocol_text": protocol_text(protocol),
        "versions": _versions(),
        "score_formula": SCORE_FORMULA,
        "ranking": ranking,
        "controllers": controllers,
    }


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
        f"**Ranking.** {board['score_formula']}. Cells: median (IQR) over episodes.",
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
        lines.append(f"| {rank} | {label} | {entry['score']:.2f} | " + " | ".join(cells) + " |")
    failures = [(n, f) for n in board["ranking"] for f in board["controllers"][n]["failures"]]
    if failures:
        lines += ["", "## Failed episodes", ""]
        lines += [f"- `{n}` {f['scene']} seed {f['seed']}: {f['reason']}" for n, f in failures]
    lines += [
        "",
        "Per controller, the representative episode (scene "
        f"{board['protocol']['representative_episode']['scene']}, seed "
        f"{board['protocol']['representative_episode']['seed']}) is in `<controller>/`: "
        "`trajectory.png` (true vs deduced), `true.tum`, `deduced.tum` (evo reads them).",
        "",
    ]
    return "\n".join(lines)


def run_paper(steps: int, out: Path, seed: int = 0) -> dict[str, Any]:
    """The seed paper's experiment: the scripted avoider for ``steps`` control periods in the
    paper scene, deduced with the paper's method; Fig. 5-style picture and the drift."""
    from baselines.scripted import ScriptedAvoider
    from deduction import deduce, drift_attribution, drift_summary, integration_floor

    out.mkdir(parents=True, exist_ok=True)
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene="paper", max_episode_steps=steps), method="paper"
    )
    controller = ScriptedAvoider()
    obs, _ = env.reset(seed=seed)
    from tqdm import tqdm

    for _ in tqdm(range(steps), unit="period", desc="paper replication"):
        action, _ = controller.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    traj = env.trajectory()
    exact = deduce(
        traj.wheel_speeds, traj.dt, traj.wheel_radius, traj.track_width, "exact", traj.true[0]
    )
    summary = drift_summary(traj.true, traj.deduced)
    result = {
        "steps": len(traj),
        "seed": seed,
        "simulated_s": float(traj.t[-1]),
        "paper_method": summary,
        "drift_m_per_m": summary["final_drift_m"] / summary["path_length_m"],
        "exact_method": drift_summary(traj.true, exact),
        "integration_floor_m": integration_floor(
            traj.wheel_speeds, traj.dt, traj.wheel_radius, traj.track_width, traj.true[0]
        ),
        "attribution": drift_attribution(traj),
        "contact_steps": int(traj.collision.sum()),
    }
    _write_episode_files(
        out,
        traj,
        f"Paper replication: scripted avoider, {len(traj)} control periods (Fig. 5)",
        prefix="paper_",
        extra={"deduced (exact)": exact},
    )
    (out / "paper_replication.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["paper"]:
        parser = argparse.ArgumentParser(
            prog="diffdrive-bench paper", description="the seed paper's 21,000-period run"
        )
        parser.add_argument("--steps", type=int, default=21_000)
        parser.add_argument("--seed", type=int, default=0)
        parser.add_argument("--out", type=Path, default=Path("bench-out"))
        args = parser.parse_args(argv[1:])
        if args.steps < 1:
            parser.error("--steps must be >= 1")
        res = run_paper(args.steps, args.out, args.seed)
        p = res["paper_method"]
        print(
            f"paper method: {res['steps']} control periods ({res['simulated_s']:.0f} s), "
            f"path {p['path_length_m']:.1f} m, final drift {p['final_drift_m']:.3f} m "
            f"({p['final_drift_pct']:.2f} % of the path, {res['drift_m_per_m']:.4f} m/m), "
            f"ATE {p['ate_m']:.3f} m, heading drift {p['heading_drift_deg_per_m']:.3f} deg/m"
        )
        e = res["exact_method"]
        print(
            f"exact method: final drift {e['final_drift_m']:.3f} m "
            f"({e['final_drift_pct']:.2f} %), ATE {e['ate_m']:.3f} m; "
            f"{res['contact_steps']} periods in contact"
        )
        print(f"picture: {args.out / 'paper_replication.png'}")
        return

    parser = argparse.ArgumentParser(prog="diffdrive-bench", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer seeds, shorter episodes")
    parser.add_argument("--workers", type=int, default=1, help="episodes in parallel processes")
    parser.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="SPEC",
        help="builtin name or package.module:Factory (repeatable)",
    )
    parser.add_argument(
        "--no-builtins", action="store_true", help="rank only the --controller ones"
    )
    parser.add_argument("--out", type=Path, default=Path("bench-out"))
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    specs = ([] if args.no_builtins else list(BUILTINS)) + args.controller
    if not specs:
        parser.error("no controllers: drop --no-builtins or add --controller SPEC")
    for spec in dict.fromkeys(specs):
        try:
            load_controller(spec)  # a bad spec is an error before anything runs
        except ControllerSpecError as e:
            parser.error(str(e))
    specs = list(dict.fromkeys(specs))
    protocol = PROTOCOL_V0_QUICK if args.quick else PROTOCOL_V0
    print(protocol_text(protocol))
    start = time.perf_counter()
    board = run_benchmark(specs, protocol, args.out, args.workers, not args.no_progress)
    print(render_markdown(board))
    print(
        f"wrote {args.out}/leaderboard.md, leaderboard.json and per-controller pictures "
        f"in {time.perf_counter() - start:.0f} s"
    )


if __name__ == "__main__":
    main()

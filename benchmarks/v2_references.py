"""Measure the fixed references of protocol v2 or v3 and the seed count their intervals need.

    python -m benchmarks.v2_references --episodes 10 --workers 2 [--quick] [--protocol v3]

Runs ``random``, ``scripted`` and ``ppo`` over the dev split with ``--episodes`` per scene
and prints, per table, the mean raw episode score of ``random`` and ``scripted`` (the
normalisation's 0 and 100, which protocol.py fixes as constants for the version), then the
episodes per scene that would make each shipped controller's overall IQM interval at most
+/-5 points (``stats.seeds_for_half_width`` on the normalised scores). Writes every raw score
to ``--out`` (JSON) so that nothing measured is lost.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from baselines.benchmark import runner, stats
from baselines.benchmark.leaderboard_v2 import SCORERS, normalised_scores
from baselines.benchmark.protocol import PROTOCOLS, episode_tasks
from baselines.benchmark.records import ProtocolV2
from diffdrive_env.cli_types import create_folder, output_file, positive_float, positive_int

CONTROLLERS = ("random", "scripted", "ppo")


def _tables(protocol: ProtocolV2) -> list[str]:
    return [f"{t}/{r}" for t in protocol.track_names for r in protocol.robots]


def _ranked(track: str, results: list[dict]) -> list[dict]:
    return [e for e in results if track != "nav" or e.get("goal_frame") == "odometry"]


def references(protocol: ProtocolV2, results: dict[str, list[dict]]) -> dict[str, dict[str, float]]:
    """Per table, the mean raw score of random and scripted over their ranked episodes."""
    refs = {}
    for table in _tables(protocol):
        track, robot = table.split("/")
        refs[table] = {}
        for name in ("random", "scripted"):
            eps = _ranked(
                track, [e for e in results[name] if e["track"] == track and e["robot"] == robot]
            )
            raw = [SCORERS[track](e["metrics"]) for e in eps if e["status"] == "ok"]
            refs[table][name] = round(float(np.mean(raw)), 3)
    return refs


def seeds_needed(protocol: ProtocolV2, results: dict, refs: dict, target: float) -> dict[str, int]:
    """Episodes per scene for each controller's overall IQM interval to be within +/-target."""
    out = {}
    for name, eps in results.items():
        scores, strata = [], []
        for table in _tables(protocol):
            track, robot = table.split("/")
            ranked = _ranked(track, [e for e in eps if e["track"] == track and e["robot"] == robot])
            scores.append(normalised_scores(track, ranked, refs[table]))
            strata += [f"{table}/{e['scene']}" for e in ranked]
        pooled = np.concatenate(scores)
        low, high = stats.iqm_ci(pooled, strata)
        n = stats.seeds_for_half_width(pooled, strata, target=target)
        out[name] = {
            "iqm": round(float(stats.iqm(pooled)), 2),
            "ci": [round(float(low), 2), round(float(high), 2)],
            "episodes_per_scene": n,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.v2_references",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--episodes", type=positive_int, default=10, help="episodes per scene")
    parser.add_argument("--workers", type=positive_int, default=2, help="worker processes")
    parser.add_argument("--quick", action="store_true", help="the quick protocol's episodes")
    parser.add_argument(
        "--protocol", choices=("v2", "v3"), default="v2", help="the protocol (default: v2)"
    )
    parser.add_argument(
        "--target", type=positive_float, default=5.0, help="interval half-width [points]"
    )
    parser.add_argument(
        "--out", type=output_file, default=Path("v2-references.json"), help="raw scores"
    )
    args = parser.parse_args(argv)
    create_folder(parser, args.out.parent, "the folder of")
    base = PROTOCOLS[args.protocol][1 if args.quick else 0]
    protocol = replace(base, episodes_per_scene=args.episodes)
    tasks = episode_tasks(list(CONTROLLERS), protocol)
    started = time.perf_counter()
    results: dict[str, list[dict]] = {name: [] for name in CONTROLLERS}
    for index, result in runner.run_episodes(tasks, args.workers, 300.0):
        results[tasks[index].name].append(result.to_json())
    seconds = time.perf_counter() - started
    refs = references(protocol, results)
    need = seeds_needed(protocol, results, refs, args.target)
    record = {
        "protocol": protocol.name,
        "episodes_per_scene": args.episodes,
        "seconds": round(seconds, 1),
        "references": refs,
        "seeds_needed": need,
        "results": results,
    }
    args.out.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print(f"{len(tasks)} episodes in {seconds:.0f} s with {args.workers} workers")
    print("references:", json.dumps(refs, indent=1))
    print(f"overall IQM, episodes per scene for +/-{args.target:g}:", json.dumps(need, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

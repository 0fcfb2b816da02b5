"""The ``diffdrive-bench`` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

from baselines.benchmark.confine import ConfinementUnavailable
from baselines.benchmark.controllers import BUILTINS, SPEC_FORMS, ControllerSpecError
from baselines.benchmark.paper import PAPER_STEPS, paper_lines, run_paper
from baselines.benchmark.protocol import (
    BUILTIN_PAIRS,
    BUILTIN_PAIRS_V2,
    DANI_PAIRS,
    DEFAULT_PROTOCOL,
    PROTOCOLS,
    ROBOT_BUILTINS,
    SENSORS,
    TRACKS,
    protocol_text,
    protocol_tracks,
    robot_spec,
    with_sensor,
)
from baselines.benchmark.ray_backend import ClusterError, RayCluster, RayUnavailable
from baselines.benchmark.records import SPLIT_VERSIONS, Protocol
from baselines.benchmark.run import (
    DEFAULT_EPISODE_TIMEOUT,
    OutputFolderError,
    Terminated,
    markdown,
    run_benchmark,
)
from baselines.benchmark.splits import (
    KEY_ENV,
    KEY_FILE_ENV,
    KEY_FILE_NAME,
    SPLITS,
    SplitKey,
    SplitKeyError,
    read_split_key,
)
from diffdrive_env.cli_types import (
    non_negative_int,
    positive_int,
    replaced_folder,
    timeout_seconds,
)
from diffdrive_env.robots import ROBOT_NAMES

DESCRIPTION = (
    "Rank controllers on motor-control quality, judged by trajectory deduction: each controller "
    "runs the fixed protocol (v3, the default: the roam track on DiffDrive-v0 and the nav track "
    "on DiffDriveNav-v0, each on default and realistic robots, scenes paper and clutter, on the "
    "public dev split or the secret test split; v2, v1 and v0 stay reproducible), every "
    "episode's "
    "controller in a fresh confined process of its own, and the leaderboard (leaderboard.md, "
    "leaderboard.json, leaderboard.html, a true-vs-deduced picture per controller) is written "
    "to --out."
)


def _pairs(pairs: dict[str, tuple[str, str]]) -> str:
    """Builtins that name a controller per track, as "name (roam, nav)"."""
    return ", ".join(f"{k} ({r}, {n})" for k, (r, n) in pairs.items())


EPILOG = f"""\
controllers:
  builtins (v0): {", ".join(f"{k} ({v})" for k, v in BUILTINS.items())}
  builtins (v1, roam and nav): {_pairs(BUILTIN_PAIRS)}
  builtins (v2 and v3, the default): {_pairs(BUILTIN_PAIRS_V2)}
  in v1 a --controller SPEC drives both tracks: its predict gets roam observations (num_rays + 2
  entries) and nav ones (num_rays + 4, the goal last)
  SPEC forms: {SPEC_FORMS}
  example: diffdrive-bench --controller examples/wall_follower.py:WallFollower
  your trained policy:
    diffdrive-bench --controller "baselines.ppo:NumpyPolicy.load(path='runs/ppo/policy.npz')"

splits (v2, v3):
  dev   public seeds 10,000,000 + k: development, tests, the README's figures
  test  seeds derived from a secret key that controllers cannot read: set
        DIFFDRIVE_BENCH_KEY=<hex> or DIFFDRIVE_BENCH_KEY_FILE=<path> (never an argument: every
        process can read a command line); without one a fresh key is made and written to
        OUT/test-key.txt when the run ends. leaderboard.json keeps its SHA-256 (key_sha256).

failures:
  a controller that raises, returns a bad action, exits, kills its worker or runs past
  --episode-timeout fails that episode (the reason is recorded) and the run goes on; a failed
  episode counts as the worst score, so failures never improve a rank. The run exits 0, unless
  on --backend ray every episode failed for a reason outside the controllers (nodes with other
  versions than this driver, lost Ray workers or nodes): then it exits 1 saying why.

on a cluster:
  ray start --head on one machine, ray start --address=HEAD:6379 on the others, then
  diffdrive-bench --backend ray --address auto on the head (docs/guides/ray-cluster.md)

other command:
  diffdrive-bench paper [--steps N] [--seed S] [--out DIR]
    the seed paper's {PAPER_STEPS:,}-period run (diffdrive-bench paper --help for its options)
"""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """The epilog as written; options wrapped at 100 columns."""

    def __init__(self, prog: str):
        super().__init__(prog, width=100, max_help_position=26)


def paper_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="diffdrive-bench paper",
        description=(
            "The seed paper's experiment: the scripted avoider drives the paper scene for "
            f"{PAPER_STEPS:,} control periods; its trajectory is deduced from the measured wheel "
            "speeds with the paper's model and compared with the true one (Fig. 5)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--steps", type=positive_int, default=PAPER_STEPS, help="control periods")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="reset seed")
    parser.add_argument(
        "--out",
        type=replaced_folder,
        default=Path("paper-out"),
        help="output folder, replaced by each run (picture, TUM files, paper_replication.json)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        res = run_paper(args.steps, args.out, args.seed, progress=not args.no_progress)
    except OutputFolderError as e:
        parser.error(str(e))
    for line in paper_lines(res):
        print(line)
    print(f"wrote {args.out}/paper_replication.png, paper_replication.json and the TUM files")
    return 0


def bench_parser() -> argparse.ArgumentParser:
    """The ``diffdrive-bench`` options (the ``paper`` subcommand has its own)."""
    parser = argparse.ArgumentParser(
        prog="diffdrive-bench",
        description=textwrap.fill(DESCRIPTION, 100),
        epilog=EPILOG,
        formatter_class=_Formatter,
    )
    _protocol_options(parser)
    _run_options(parser)
    return parser


def _protocol_options(parser: argparse.ArgumentParser) -> None:
    """What is run: the protocol, its split and track, the quick variant."""
    parser.add_argument(
        "--protocol",
        choices=list(PROTOCOLS),
        default=None,
        help="v3: tracks roam and nav on default and realistic robots, scores normalised "
        "(random 0, scripted 100) with 95%% intervals, the dev or test split; v2: the same on "
        "the pivot traction model (v3's physics is the split model); v1: the same tracks as "
        "version 0.3 ranked them; v0: the roam track of version 0.1 (default: v3; with "
        "--robot: v0)",
    )
    parser.add_argument(
        "--robot",
        choices=list(ROBOT_NAMES),
        default="dani",
        help="the robot of protocol v0's roam table: a catalogue robot "
        "(docs/environments/robots.md) gets a table of its own, ranked with the builtins "
        f"{' and '.join(ROBOT_BUILTINS)} (the scripted avoider set up for the robot) and any "
        "--controller (default: dani, the default robot)",
    )
    parser.add_argument(
        "--split",
        choices=list(SPLITS),
        default=None,
        help="v2 and v3: dev (public seeds) or test (secret seeds from a key, see below) "
        "(default: dev)",
    )
    parser.add_argument(
        "--track",
        choices=[*TRACKS, "all"],
        default="all",
        help="run one track only (v1-v3; v0 has roam only) (default: all)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="3 episodes per scene and shorter episodes (v3 with the builtins on two cores: "
        "about 80 s with one worker, 44 s with --workers 2)",
    )


def _run_options(parser: argparse.ArgumentParser) -> None:
    """How and where it runs, with which controllers, into which folder."""
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes running episodes in parallel (default: 1); results are "
        "byte-identical for any number; with --backend ray and no --address, the CPUs of the "
        "local Ray cluster (there all of this machine's unless given)",
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: worker processes on this machine; ray: one Ray task per episode, on a "
        'cluster (--address) or a local one (needs pip install -e ".[ray]"); the same '
        "leaderboard byte for byte (default: local)",
    )
    parser.add_argument(
        "--address",
        metavar="ADDRESS",
        help="with --backend ray: the cluster to join, HOST:PORT of its head or auto (the one "
        "ray start started on this machine, else any Ray cluster running here); without it a "
        "local cluster is started and stopped",
    )
    parser.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="SPEC",
        help="add a controller (repeatable; forms below)",
    )
    parser.add_argument(
        "--no-builtins", action="store_true", help="rank only the --controller ones"
    )
    parser.add_argument(
        "--episode-timeout",
        type=timeout_seconds,
        default=DEFAULT_EPISODE_TIMEOUT,
        metavar="S",
        help="wall-clock limit per episode in seconds, counted from the episode's start "
        f"(building its controller included) (default: {DEFAULT_EPISODE_TIMEOUT:g})",
    )
    parser.add_argument(
        "--out",
        type=replaced_folder,
        default=Path("bench-out"),
        help="output folder, replaced by each run (default: bench-out)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--sensor",
        choices=SENSORS,
        default="fan",
        help="v1 to v3: the robot's range sensor; dani runs the tracks on DiffDrive-DaNI-v0 and "
        "DiffDriveNav-DaNI-v0 (DaNI's swept ultrasonic ranger), builtins scripted and random "
        "(default: fan)",
    )


def _robot_and_protocol(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple:
    """The controller specs and the protocol, for the default robot or a catalogue one."""
    robot = args.robot != "dani"
    if args.protocol is None:
        args.protocol = "v0" if robot else DEFAULT_PROTOCOL
    elif robot and args.protocol != "v0":
        parser.error(
            f"--robot {args.robot} runs protocol v0 (its roam table); v1 to v3 rank the default "
            "robot, against references measured on it"
        )
    if robot and args.sensor != "fan":
        parser.error(f"--robot {args.robot} carries its own range sensor: drop --sensor")
    builtins = list(ROBOT_BUILTINS if robot else DANI_PAIRS if args.sensor == "dani" else BUILTINS)
    specs = ([] if args.no_builtins else builtins) + args.controller
    if not specs:
        parser.error("no controllers: drop --no-builtins or add --controller SPEC")
    if args.sensor == "dani" and "ppo" in specs:
        parser.error(
            "ppo with --sensor dani: the shipped PPO policies read the fan's 34 observations; "
            "rank your own policy for the DaNI ids with --controller SPEC"
        )
    if args.address is not None and args.backend != "ray":
        parser.error("--address is for --backend ray (the local backend runs on this machine)")
    if args.address is not None and args.workers is not None:
        parser.error("--workers with --address: the cluster's CPUs decide how many episodes run")
    protocol = PROTOCOLS[args.protocol][1 if args.quick else 0]
    if robot:
        try:
            for spec in specs:
                robot_spec(spec, args.robot)  # refuses the default robot's PPO policy
        except ValueError as e:
            parser.error(str(e))
        protocol = replace(protocol, robot=args.robot)
    return specs, protocol


def bench_main(argv: list[str]) -> int:
    parser = bench_parser()
    args = parser.parse_args(argv)
    specs, protocol = _robot_and_protocol(args, parser)
    try:
        split = _split(args, parser)
        protocol = with_sensor(protocol, args.sensor)
        shown = protocol_tracks(protocol, args.track)
    except ValueError as e:
        parser.error(str(e))
    print(protocol_text(shown, split) if split else protocol_text(shown), flush=True)
    start = time.perf_counter()
    startup = ""
    outside = None  # why every episode failed outside the controllers, if they all did
    try:
        if args.backend == "ray":
            board, seconds, outside = _run_on_ray(args, specs, protocol, split)
            startup = f" (Ray start-up {seconds:.1f} s of it)"
        else:
            board = run_benchmark(
                specs,
                protocol,
                args.out,
                args.workers or 1,
                not args.no_progress,
                args.episode_timeout,
                split=split,
                track=args.track,
            )
    except (
        ControllerSpecError,
        OutputFolderError,
        ClusterError,
        ConfinementUnavailable,
        SplitKeyError,
    ) as e:
        parser.error(str(e))
    except RayUnavailable as e:
        print(e, file=sys.stderr)
        return 2
    print(markdown(board))
    print(
        f"wrote {args.out}/leaderboard.md, leaderboard.json"
        + (", leaderboard.html" if args.protocol in SPLIT_VERSIONS else "")
        + " and per-controller pictures "
        f"in {time.perf_counter() - start:.0f} s{startup}"
    )
    if split is not None and split.fresh:
        print(
            f"the test split's key is in {args.out}/{KEY_FILE_NAME}: keep it to rerun the "
            "split, publish it to let others check the run"
        )
    if outside is not None:
        print(f"diffdrive-bench: {outside}", file=sys.stderr)
        return 1
    return 0


def _split(args: argparse.Namespace, parser: argparse.ArgumentParser) -> SplitKey | None:
    """The v2 split and its key, read now, before any controller process exists, and removed
    from this process's environment so that no worker inherits it."""
    if args.protocol not in SPLIT_VERSIONS:
        if args.split is not None:
            parser.error("--split is for protocols v2 and v3 (v0 and v1 have fixed public seeds)")
        given = [name for name in (KEY_ENV, KEY_FILE_ENV) if os.environ.pop(name, None)]
        if given:  # dropped all the same: no worker may inherit a key
            parser.error(f"{given[0]} is for the --split test of v2 and v3 (v0 and v1 have no key)")
        return None
    split = read_split_key(args.split or "dev")
    if split.split == "test" and args.backend == "ray":
        parser.error(
            "--split test runs on the local backend only: on a Ray cluster a controller shares "
            "its node with Ray's own processes and sockets, through which the episode's tasks "
            "could be read"
        )
    return split


def _run_on_ray(
    args: argparse.Namespace, specs: list[str], protocol: Protocol, split: SplitKey | None
) -> tuple[dict, float, str | None]:
    """The run on Ray (joined or started here): the leaderboard, Ray's start-up seconds and,
    if every episode failed for a reason outside the controllers, that reason."""
    with RayCluster(args.address, args.workers) as cluster:
        where = "started a local" if args.address is None else f"joined the {args.address}"
        print(
            f"{where} Ray cluster: {cluster.cpus:g} CPUs, in {cluster.startup_seconds:.1f} s",
            file=sys.stderr,
            flush=True,
        )
        board = run_benchmark(
            specs,
            protocol,
            args.out,
            progress=not args.no_progress,
            episode_timeout=args.episode_timeout,
            run_episodes=cluster.run_episodes,
            split=split,
            track=args.track,
        )
        return board, cluster.startup_seconds, cluster.failed_outside()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``diffdrive-bench`` (and ``diffdrive-bench paper``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        if argv[:1] == ["paper"]:
            return paper_main(argv[1:])
        return bench_main(argv)
    except KeyboardInterrupt as e:
        print(
            "interrupted: an earlier complete output is unchanged; what was measured so far is "
            "in the --out folder's name + .partial (episodes.jsonl), which the next run into it "
            "keeps as name + .interrupted",
            file=sys.stderr,
        )
        raise SystemExit(143 if isinstance(e, Terminated) else 130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminate(signum: int, frame: object) -> None:
    raise Terminated()

"""The fixed evaluation protocols: what is run, and the sentence that states it.

Protocol v2 (the default) has two splits of the same episodes: ``dev``, public fixed seeds
(development, the tests, the README's figures), and ``test``, seeds derived from a secret key
(``SplitKey``) that no controller can read. In v2 a controller's ``reset`` gets a seed of its own,
a keyed hash of the episode's place in the protocol, which says nothing about the episode; v0
and v1 hand it the episode seed, as they always did, so that their results stay reproducible.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import fields, replace
from typing import Any

from baselines.benchmark.records import (
    SPLIT_VERSIONS,
    TRACTION_MODELS,
    Deduction,
    EpisodeTask,
    Protocol,
    ProtocolV0,
    ProtocolV1,
    ProtocolV2,
    ProtocolV3,
    Track,
)
from baselines.benchmark.splits import EVAL_SEED_BASE, SplitKey

DEDUCTION = Deduction(wrapper="DeadReckoning", method="paper", source="measured")
PROTOCOL_V0 = ProtocolV0(
    name="v0",
    env="DiffDrive-v0",
    preset="default",
    scenes=("paper", "clutter"),
    seeds=tuple(range(20)),
    episode_steps=1000,
    deduction=DEDUCTION,
    representative_scene="paper",
    representative_seed=0,
)
PROTOCOL_V0_QUICK = replace(PROTOCOL_V0, name="v0-quick", seeds=(0, 1, 2), episode_steps=600)

ROAM = Track("roam", env="DiffDrive-v0", episode_steps=1000)
NAV = Track("nav", env="DiffDriveNav-v0", episode_steps=1500, goal_frames=("odometry", "true"))
PROTOCOL_V1 = ProtocolV1(
    name="v1",
    tracks=(ROAM, NAV),
    robots=("default", "realistic"),
    scenes=("paper", "clutter"),
    seeds=tuple(EVAL_SEED_BASE + k for k in range(10)),
    deduction=DEDUCTION,
    representative_scene="paper",
    representative_seed=EVAL_SEED_BASE,
)
QUICK_TRACKS = (replace(ROAM, episode_steps=600), replace(NAV, episode_steps=900))
PROTOCOL_V1_QUICK = replace(
    PROTOCOL_V1,
    name="v1-quick",
    tracks=QUICK_TRACKS,
    seeds=tuple(EVAL_SEED_BASE + k for k in range(3)),
)
PROTOCOL_V2 = ProtocolV2(
    name="v2",
    tracks=(ROAM, NAV),
    robots=("default", "realistic"),
    scenes=("paper", "clutter"),
    # 20 per scene: the overall interval of ppo and scripted within +/-5 points (measured
    # +/-3.8 and +/-1.1; random's +/-8.5 would need 60), in under 10 minutes on two cores
    episodes_per_scene=20,
    deduction=DEDUCTION,
    representative_scene="paper",
    representative_episode=0,
    # The normalisation's 0 and 100, (table, random, scripted): the mean raw episode score of
    # random and scripted per table on this version's dev split (python -m
    # benchmarks.v2_references --episodes 20), fixed so that no controller's number depends on
    # who else is in a run.
    references=(
        ("roam/default", -67.985, 3.858),
        ("roam/realistic", -76.672, 11.439),
        ("nav/default", -64.078, 83.841),
        ("nav/realistic", -47.058, 49.564),
    ),
)
PROTOCOL_V2_QUICK = replace(
    PROTOCOL_V2,
    name="v2-quick",
    tracks=QUICK_TRACKS,
    episodes_per_scene=3,
    # python -m benchmarks.v2_references --quick --episodes 3
    references=(
        ("roam/default", -58.616, -8.653),
        ("roam/realistic", -49.16, 7.377),
        ("nav/default", -46.35, 76.155),
        ("nav/realistic", -14.279, 56.462),
    ),
)


def _fields(protocol: ProtocolV2) -> dict[str, Any]:
    """A v2 protocol's fields but its references (what v3 copies)."""
    return {f.name: getattr(protocol, f.name) for f in fields(protocol) if f.name != "references"}


# v3's normalisation, as v2's: python -m benchmarks.v2_references --protocol v3 --episodes 20
V3_REFERENCES = (
    ("roam/default", -73.69, 5.451),
    ("roam/realistic", -66.716, 11.418),
    ("nav/default", -59.624, 85.68),
    ("nav/realistic", -45.002, 48.327),
)
# python -m benchmarks.v2_references --protocol v3 --quick --episodes 3
V3_QUICK_REFERENCES = (
    ("roam/default", -52.317, -9.056),
    ("roam/realistic", -37.543, 7.327),
    ("nav/default", -42.235, 71.495),
    ("nav/realistic", -14.232, 53.203),
)


# v3: v2's episodes on the split traction model (records.TRACTION_MODELS), with its own
# references.
PROTOCOL_V3 = ProtocolV3(
    **{**_fields(PROTOCOL_V2), "name": "v3"},
    references=V3_REFERENCES,
)
PROTOCOL_V3_QUICK = ProtocolV3(
    **{**_fields(PROTOCOL_V2_QUICK), "name": "v3-quick"},
    references=V3_QUICK_REFERENCES,
)
PROTOCOLS: dict[str, tuple[Protocol, Protocol]] = {
    "v0": (PROTOCOL_V0, PROTOCOL_V0_QUICK),
    "v1": (PROTOCOL_V1, PROTOCOL_V1_QUICK),
    "v2": (PROTOCOL_V2, PROTOCOL_V2_QUICK),
    "v3": (PROTOCOL_V3, PROTOCOL_V3_QUICK),
}
DEFAULT_PROTOCOL = "v3"
TRACKS = ("roam", "nav")

# Protocol v1 runs a controller on both tracks: each builtin is a pair of specs (roam, nav); a
# --controller SPEC is used for both, so its predict must take both observations (the nav one
# has the goal's two entries at the end).
BUILTIN_PAIRS = {
    "scripted": ("scripted", "baselines.scripted:GoToGoal"),
    "ppo": ("ppo", "baselines.ppo:NumpyPolicy.load_nav(exact=False, release='0.3')"),
    "random": ("random", "random"),
}
# v2's ppo runs today's shipped policies with the exact forward pass (the same bits on every
# CPU); v0 and v1 keep the policies (release 0.3's) and the float32 numpy pass their published
# numbers were made with.
BUILTIN_PAIRS_V2 = {
    **BUILTIN_PAIRS,
    "ppo": ("baselines.ppo:NumpyPolicy.load", "baselines.ppo:NumpyPolicy.load_nav"),
}


# The builtins a catalogue robot runs (protocol v0's --robot): the scripted avoider set up for
# the robot's geometry and sensor, and random. The shipped PPO policies read the default robot's
# 34 observations, so they have no place on another robot.
ROBOT_BUILTINS = ("scripted", "random")


def robot_spec(spec: str, robot: str) -> str:
    """The spec a controller name runs on a catalogue robot: ``scripted`` becomes the avoider
    set up for it (``ScriptedAvoider.for_robot``), ``ppo`` is refused, others are unchanged."""
    if robot == "dani":
        return spec
    if spec == "scripted":
        return f"baselines.scripted:ScriptedAvoider.for_robot(robot={robot!r})"
    if spec == "ppo":
        raise ValueError(
            f"ppo on robot {robot!r}: the shipped PPO policy reads the default robot's 34 "
            "observations; rank your own policy for this robot with --controller SPEC"
        )
    return spec


# ``--sensor dani``: the tracks on the DaNI ids (DaNI's swept ranger instead of the fan), the
# scripted pair built for that sensor; ppo is not a builtin there (its policies read the fan).
SENSORS = ("fan", "dani")
DANI_ENVS = {"DiffDrive-v0": "DiffDrive-DaNI-v0", "DiffDriveNav-v0": "DiffDriveNav-DaNI-v0"}
DANI_PAIRS = {
    "scripted": ("baselines.scripted:ScriptedAvoider.dani", "baselines.scripted:GoToGoal.dani"),
    "random": ("random", "random"),
}


def with_sensor(protocol: Protocol, sensor: str) -> Protocol:
    """The protocol with its tracks on the ids of ``sensor`` (fan: as it is; dani: the DaNI
    ids; v1 and v2 only, v0's builtins are single specs for the fan)."""
    if sensor not in SENSORS:
        raise ValueError(f"sensor {sensor!r}: expected one of {', '.join(SENSORS)}")
    if sensor == "fan":
        return protocol
    if isinstance(protocol, ProtocolV0):
        raise ValueError(
            f"--sensor {sensor}: protocol {protocol.name} runs the fan only (v1, v2 and v3 run "
            "the DaNI sensor too)"
        )
    tracks = tuple(replace(t, env=DANI_ENVS[t.env]) for t in protocol.tracks)
    return replace(protocol, tracks=tracks)


def is_dani(protocol: Protocol) -> bool:
    """Whether the protocol's tracks run on the DaNI ids."""
    tracks = getattr(protocol, "tracks", ())
    return bool(tracks) and all(t.env in DANI_ENVS.values() for t in tracks)


def builtin_pair(name: str, protocol: Protocol) -> tuple[str, str]:
    """The (roam, nav) specs a controller name runs in a protocol with tracks."""
    if is_dani(protocol):
        return DANI_PAIRS.get(name, (name, name))
    pairs = BUILTIN_PAIRS_V2 if protocol.version in SPLIT_VERSIONS else BUILTIN_PAIRS
    return pairs.get(name, (name, name))


def _deduction_text(d: Deduction) -> str:
    return f"{d.wrapper}(method={d.method}, source={d.source})"


def protocol_text(protocol: Protocol, split: SplitKey | None = None) -> str:
    """The protocol in one sentence (v2: with its split)."""
    p = protocol
    if isinstance(p, ProtocolV2):
        return _v2_text(p, split or SplitKey.dev())
    if isinstance(p, ProtocolV1):
        roam, nav = p.track("roam"), p.track("nav")
        return (
            f"DiffDrive benchmark protocol {p.name}: tracks roam (DiffDrive-v0, "
            f"{roam.episode_steps} periods) and nav (DiffDriveNav-v0, "
            f"{nav.episode_steps} periods, goal frames {' and '.join(nav.goal_frames)}), "
            f"robots {' and '.join(p.robots)}, scenes {', '.join(p.scenes)}, seeds "
            f"{p.seeds[0]}..{p.seeds[-1]} ({len(p.seeds)} per scene), "
            f"{_deduction_text(p.deduction)}"
        )
    robot = "" if p.robot == "dani" else f" robot={p.robot}"
    return (
        f"DiffDrive benchmark protocol {p.name}: {p.env}{robot} preset={p.preset}, "
        f"scenes {', '.join(p.scenes)}, seeds {p.seeds[0]}..{p.seeds[-1]} "
        f"({len(p.seeds)} per scene), {p.episode_steps} control periods per episode, "
        f"{_deduction_text(p.deduction)}"
    )


def _v2_text(p: ProtocolV2, split: SplitKey) -> str:
    tracks = []
    for t in p.tracks:
        frames = t.goal_frames
        tracks.append(
            f"{t.name} ({t.env}, {t.episode_steps} periods"
            + (f", goal frames {' and '.join(frames)}" if frames else "")
            + ")"
        )
    n = p.episodes_per_scene
    if split.split == "dev":
        seeds = f"dev split: public seeds {EVAL_SEED_BASE}..{EVAL_SEED_BASE + n - 1}"
    else:
        seeds = f"test split: secret seeds from the key with SHA-256 {split.commitment[:16]}..."
    physics = "" if p.version == "v2" else f", {TRACTION_MODELS[p.version]} traction"
    return (
        f"DiffDrive benchmark protocol {p.name}: track{'s' * (len(tracks) > 1)} "
        f"{' and '.join(tracks)}, robots {' and '.join(p.robots)}, scenes "
        f"{', '.join(p.scenes)}, {n} episodes per scene ({seeds}), "
        f"{_deduction_text(p.deduction)}{physics}"
    )


def protocol_tracks(protocol: Protocol, track: str = "all") -> Protocol:
    """The protocol limited to one track (``track`` roam, nav or all); v0 has roam only."""
    if track not in (*TRACKS, "all"):
        raise ValueError(f"track {track!r}: expected roam, nav or all")
    if isinstance(protocol, ProtocolV0):
        if track == "nav":
            raise ValueError(f"protocol {protocol.name} has no nav track (v1, v2 and v3 do)")
        return protocol
    if track == "all":
        return protocol
    return replace(protocol, tracks=(protocol.track(track),))


def episode_tasks(
    specs: list[str], protocol: Protocol, split: SplitKey | None = None
) -> list[EpisodeTask]:
    """Every episode of the protocol, in a fixed order (v1, v2: controller, track, robot, scene,
    seed, goal frame; ``specs`` are controller names, builtin pairs or one spec for both).
    ``split``: v2 only, the dev split by default."""
    if isinstance(protocol, ProtocolV2):
        return _v2_tasks(specs, protocol, split or SplitKey.dev())
    if split is not None:
        raise ValueError(f"protocol {protocol.name} has no splits (v2 has dev and test)")
    if isinstance(protocol, ProtocolV1):
        return _v1_tasks(specs, protocol)
    if not isinstance(protocol, ProtocolV0):
        raise TypeError(f"protocol must be a ProtocolV0, V1 or V2, got {type(protocol).__name__}")
    return [
        EpisodeTask(
            version="v0",
            name=spec,
            spec=robot_spec(spec, protocol.robot),
            scene=scene,
            seed=seed,
            steps=protocol.episode_steps,
            method=protocol.deduction.method,
            source=protocol.deduction.source,
            keep_trajectory=(
                scene == protocol.representative_scene and seed == protocol.representative_seed
            ),
            controller_seed=seed,  # v0 hands the controller the episode seed (reproducible)
            env=protocol.env,
            preset=protocol.preset,
            robot=protocol.robot,
        )
        for spec in specs
        for scene in protocol.scenes
        for seed in protocol.seeds
    ]


def _cells(names: list[str], protocol: ProtocolV1 | ProtocolV2) -> Iterator[tuple]:
    """(name, spec, track, robot, scene) of every table cell a v1 or v2 run fills, in the
    protocol's fixed order (the tracks it has, in TRACKS order)."""
    for name in names:
        for track, spec in zip(TRACKS, builtin_pair(name, protocol)):
            if track not in protocol.track_names:  # --track chose the other one
                continue
            for robot in protocol.robots:
                for scene in protocol.scenes:
                    yield name, spec, protocol.track(track), robot, scene


def _task(
    protocol: ProtocolV1 | ProtocolV2,
    cell: tuple,
    seed: int,
    frame: str | None,
    representative: bool,
    **extra: Any,
) -> EpisodeTask:
    """One episode of a table cell (``extra``: what v1 and v2 do not share)."""
    name, spec, track, robot, scene = cell
    return EpisodeTask(
        version=protocol.version,
        name=name,
        spec=spec,
        track=track.name,
        env=track.env,
        preset=robot,
        scene=scene,
        seed=seed,
        goal_frame=frame,
        steps=track.episode_steps,
        method=protocol.deduction.method,
        source=protocol.deduction.source,
        keep_trajectory=track.name == "roam" and robot == "realistic" and representative,
        **extra,
    )


def _v1_tasks(names: list[str], protocol: ProtocolV1) -> list[EpisodeTask]:
    tasks = []
    for cell in _cells(names, protocol):
        for seed in protocol.seeds:
            for frame in cell[2].frames:
                shown = cell[4] == protocol.representative_scene
                shown = shown and seed == protocol.representative_seed
                # the controller gets the episode seed, as v1 always did
                tasks.append(_task(protocol, cell, seed, frame, shown, controller_seed=seed))
    return tasks


def _v2_tasks(names: list[str], protocol: ProtocolV2, split: SplitKey) -> list[EpisodeTask]:
    tasks = []
    for cell in _cells(names, protocol):
        _, _, track, robot, scene = cell
        for k in range(protocol.episodes_per_scene):
            for frame in track.frames:
                shown = scene == protocol.representative_scene
                shown = shown and k == protocol.representative_episode
                own = split.controller_seed(track.name, robot, scene, k, frame)
                task = _task(
                    protocol,
                    cell,
                    split.episode_seed(k),
                    frame,
                    shown,
                    split=split.split,
                    episode=k,
                    controller_seed=own,
                )
                tasks.append(task)
    return tasks


def v1_specs(names: list[str]) -> list[str]:
    """The distinct specs that v1 and v2 build for these controller names (all tracks)."""
    return list(dict.fromkeys(s for n in names for s in BUILTIN_PAIRS.get(n, (n, n))))


def task_specs(tasks: list[EpisodeTask]) -> list[str]:
    """The distinct specs the tasks run, in order."""
    return list(dict.fromkeys(t.spec for t in tasks))

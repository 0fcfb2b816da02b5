"""The benchmark's records: protocol descriptions, episode tasks and episode results.

Each is a frozen dataclass with ``to_json()`` (the plain dict that ``leaderboard.json``,
``episodes.jsonl`` and the run's other files hold) and ``from_json()`` (the record read back,
checked), as Gymnasium's ``EnvSpec`` is. Records cross process boundaries (the local backend's
slots, Ray tasks), so they hold only picklable values: strings, numbers, tuples and other
records, and no mapping proxy or callable.

The protocol version is a field (``version``: ``v0``, ``v1`` or ``v2``), never inferred from
which keys a record happens to have. In JSON a protocol's ``"version"`` is its name (``v0``,
``v2-quick``, ...), which begins with the version it is a variant of; a name that names no
known version is refused.
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import dataclass, field, fields
from functools import cache
from typing import Any, ClassVar, Literal

from diffdrive_env.config import PRESETS, check_traction_model

VERSIONS = ("v0", "v1", "v2", "v3")
# The fleet's draws that came after protocols v0-v2 (``EpisodeTask.env_options``): no command
# latency (``command_delay_range=(0, 0)`` draws nothing, so every other draw is unchanged).
PINNED_FLEET_OPTIONS = (("command_delay_range", (0, 0)),)
# The versions with dev and test splits, controller seeds of their own and normalised scores.
SPLIT_VERSIONS = ("v2", "v3")
# The physics each version was published with (``SimConfig.traction_model``): v0-v2 keep the
# pivot traction model they were measured on, v3 is v2's episodes on the split model.
TRACTION_MODELS = {"v0": "pivot", "v1": "pivot", "v2": "pivot", "v3": "split"}
Version = Literal["v0", "v1", "v2", "v3"]


def version_of(name: str) -> Version:
    """The protocol version a protocol name is a variant of (``"v2-quick"`` -> ``"v2"``); a
    ValueError for a name that begins with no known version."""
    if not isinstance(name, str):
        raise ValueError(f"protocol version must be a string, got {name!r}")
    head = name.split("-", 1)[0]
    if head not in VERSIONS:
        raise ValueError(
            f"protocol version {name!r} is not known: expected {', '.join(VERSIONS)} or a "
            "variant named after one of them (such as v2-quick)"
        )
    return head  # type: ignore[return-value]


def _matches(value: Any, hint: Any) -> bool:
    """Whether ``value`` is of type ``hint``, for the types records hold: str, int and float
    (a bool is neither), bool, None, Literal, unions, tuples and other records."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if origin is Literal:
        return any(value == a and type(value) is type(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in args)
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(v, args[0]) for v in value)
        return len(value) == len(args) and all(map(_matches, value, args))
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, hint)


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check_types(record: Any) -> None:
    """A ValueError naming the first field of ``record`` that does not hold its type."""
    hints = _hints(type(record))
    for f in fields(record):
        value = getattr(record, f.name)
        if not _matches(value, hints[f.name]):
            hint = hints[f.name]
            hint = hint.__name__ if isinstance(hint, type) else str(hint).replace("typing.", "")
            raise ValueError(
                f"{type(record).__name__}.{f.name} must be {hint}, got {value!r:.80} "
                f"({type(value).__name__})"
            )


def _list(data: dict[str, Any], key: str, what: str, default: Any = None) -> tuple:
    """``data[key]``, a JSON list, as a tuple (a string would be split into its characters)."""
    value = data.get(key, default)
    if not isinstance(value, list):
        raise ValueError(f"{what} {key} must be a JSON list, got {value!r:.80}")
    return tuple(value)


def _counts(record: Any, *names: str) -> None:
    """A ValueError unless each of ``names`` is an int >= 1 (lengths and counts)."""
    for name in names:
        value = getattr(record, name)
        if not value >= 1:
            raise ValueError(f"{type(record).__name__}.{name} must be >= 1, got {value!r}")


def _checked_keys(
    what: str, data: Any, required: set[str], optional: set[str] | frozenset[str] = frozenset()
) -> None:
    """Refuse a JSON record that is not a dict, lacks a required key or has an unknown one."""
    if not isinstance(data, dict):
        raise ValueError(f"{what} must be a JSON object (dict), got {type(data).__name__}")
    missing = sorted(required - set(data))
    unknown = sorted(set(data) - required - optional)
    if missing or unknown:
        parts = ([f"missing {', '.join(missing)}"] if missing else []) + (
            [f"unknown {', '.join(unknown)}"] if unknown else []
        )
        raise ValueError(f"{what}: {'; '.join(parts)}")


@dataclass(frozen=True)
class Deduction:
    """How the benchmark deduces the trajectory: wrapper, integration method, speed source."""

    wrapper: str = "DeadReckoning"
    method: str = "paper"
    source: str = "measured"

    def __post_init__(self) -> None:
        _check_types(self)

    def to_json(self) -> dict[str, str]:
        return {"wrapper": self.wrapper, "method": self.method, "source": self.source}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Deduction:
        _checked_keys("protocol deduction", data, {"wrapper", "method", "source"})
        return cls(**data)


@dataclass(frozen=True)
class Track:
    """One track of protocols v1 and v2: its env id, episode length and (nav) goal frames."""

    name: str
    env: str
    episode_steps: int
    goal_frames: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _check_types(self)
        _counts(self, "episode_steps")

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"env": self.env, "episode_steps": self.episode_steps}
        if self.goal_frames:
            out["goal_frames"] = list(self.goal_frames)
        return out

    @classmethod
    def from_json(cls, name: str, data: dict[str, Any]) -> Track:
        _checked_keys(f"track {name!r}", data, {"env", "episode_steps"}, {"goal_frames"})
        frames = _list(data, "goal_frames", f"track {name!r}", [])
        return cls(name, data["env"], data["episode_steps"], frames)

    @property
    def frames(self) -> tuple[str | None, ...]:
        """The goal frames an episode of this track is run in (roam: one, without a frame)."""
        return self.goal_frames or (None,)


TRACK_NAMES = ("roam", "nav")  # the fixed order of a protocol's tracks


def _canonical(protocol: Any) -> None:
    """Put a protocol's tracks in their fixed order (roam, nav) and its references in table
    order, so that a record read back from sorted JSON equals the one written."""
    names = [t.name for t in protocol.tracks]
    unknown = [n for n in names if n not in TRACK_NAMES]
    if unknown or len(set(names)) != len(names) or not names:
        raise ValueError(f"protocol tracks {names}: expected roam and/or nav, each once")
    tracks = tuple(sorted(protocol.tracks, key=lambda t: TRACK_NAMES.index(t.name)))
    object.__setattr__(protocol, "tracks", tracks)
    if hasattr(protocol, "references"):
        object.__setattr__(protocol, "references", tuple(sorted(protocol.references)))


def _check_name(protocol: Any) -> None:
    if version_of(protocol.name) != protocol.version:
        raise ValueError(
            f"protocol name {protocol.name!r} must be {protocol.version} or begin with "
            f"'{protocol.version}-' (it is a variant of {protocol.version})"
        )


def _tracks_json(tracks: tuple[Track, ...]) -> dict[str, Any]:
    return {t.name: t.to_json() for t in tracks}


def _tracks_from_json(data: Any) -> tuple[Track, ...]:
    if not isinstance(data, dict):
        raise ValueError(f"protocol tracks must be a JSON object, got {type(data).__name__}")
    return tuple(Track.from_json(name, cfg) for name, cfg in data.items())


class _Tracked:
    """What protocols v1 and v2 (those with tracks) share."""

    tracks: tuple[Track, ...]

    def track(self, name: str) -> Track:
        """The track called ``name`` (a KeyError naming the tracks there are otherwise)."""
        for t in self.tracks:
            if t.name == name:
                return t
        raise KeyError(f"track {name!r}: this protocol has {', '.join(self.track_names)}")

    @property
    def track_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tracks)


@dataclass(frozen=True)
class ProtocolV0:
    """Protocol v0: the roam task of version 0.1 on one env and preset, fixed public seeds."""

    name: str
    env: str
    preset: str
    scenes: tuple[str, ...]
    seeds: tuple[int, ...]
    episode_steps: int
    deduction: Deduction
    representative_scene: str
    representative_seed: int
    robot: str = "dani"  # a catalogue robot (diffdrive_env.robots): its own table
    version: ClassVar[Version] = "v0"

    def __post_init__(self) -> None:
        _check_types(self)
        _counts(self, "episode_steps")
        _check_name(self)

    def to_json(self) -> dict[str, Any]:
        robot = {} if self.robot == "dani" else {"robot": self.robot}  # as published for DaNI
        return {
            "version": self.name,
            "env": self.env,
            **robot,
            "preset": self.preset,
            "scenes": list(self.scenes),
            "seeds": list(self.seeds),
            "episode_steps": self.episode_steps,
            "deduction": self.deduction.to_json(),
            "representative_episode": {
                "scene": self.representative_scene,
                "seed": self.representative_seed,
            },
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ProtocolV0:
        keys = {"version", "env", "preset", "scenes", "seeds", "episode_steps"}
        extra = {"deduction", "representative_episode"}
        _checked_keys("protocol v0", data, keys | extra, {"robot"})
        rep = data["representative_episode"]
        _checked_keys("protocol v0 representative_episode", rep, {"scene", "seed"})
        return cls(
            data["version"],
            data["env"],
            data["preset"],
            _list(data, "scenes", "protocol v0"),
            _list(data, "seeds", "protocol v0"),
            data["episode_steps"],
            Deduction.from_json(data["deduction"]),
            rep["scene"],
            rep["seed"],
            data.get("robot", "dani"),
        )


@dataclass(frozen=True)
class ProtocolV1(_Tracked):
    """Protocol v1: tracks roam and nav, default and realistic robots, fixed public seeds."""

    name: str
    tracks: tuple[Track, ...]
    robots: tuple[str, ...]
    scenes: tuple[str, ...]
    seeds: tuple[int, ...]
    deduction: Deduction
    representative_scene: str
    representative_seed: int
    version: ClassVar[Version] = "v1"

    def __post_init__(self) -> None:
        _check_types(self)
        _check_name(self)
        _canonical(self)

    def to_json(self) -> dict[str, Any]:
        return {
            "version": self.name,
            "tracks": _tracks_json(self.tracks),
            "robots": list(self.robots),
            "scenes": list(self.scenes),
            "seeds": list(self.seeds),
            "deduction": self.deduction.to_json(),
            "representative_episode": {
                "scene": self.representative_scene,
                "seed": self.representative_seed,
            },
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ProtocolV1:
        keys = {"version", "tracks", "robots", "scenes", "seeds", "deduction"}
        _checked_keys("protocol v1", data, keys | {"representative_episode"})
        rep = data["representative_episode"]
        _checked_keys("protocol v1 representative_episode", rep, {"scene", "seed"})
        return cls(
            data["version"],
            _tracks_from_json(data["tracks"]),
            _list(data, "robots", "protocol v1"),
            _list(data, "scenes", "protocol v1"),
            _list(data, "seeds", "protocol v1"),
            Deduction.from_json(data["deduction"]),
            rep["scene"],
            rep["seed"],
        )


@dataclass(frozen=True)
class ProtocolV2(_Tracked):
    """Protocol v2: v1's tracks and robots, ``episodes_per_scene`` episodes of a split (dev or
    test), scores normalised against fixed ``references``: (table, random, scripted) rows."""

    name: str
    tracks: tuple[Track, ...]
    robots: tuple[str, ...]
    scenes: tuple[str, ...]
    episodes_per_scene: int
    deduction: Deduction
    representative_scene: str
    representative_episode: int
    references: tuple[tuple[str, float, float], ...]
    version: ClassVar[Version] = "v2"

    def __post_init__(self) -> None:
        _check_types(self)
        _counts(self, "episodes_per_scene")
        _check_name(self)
        for table, *values in self.references:
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"protocol references of {table!r} must be finite: {values}")
        _canonical(self)

    def reference(self, table: str) -> dict[str, float]:
        """The normalisation's 0 and 100 of a table (``"roam/default"``): random, scripted."""
        for name, random, scripted in self.references:
            if name == table:
                return {"random": random, "scripted": scripted}
        raise KeyError(f"protocol {self.name} has no references for table {table!r}")

    def to_json(self) -> dict[str, Any]:
        return {
            "version": self.name,
            "tracks": _tracks_json(self.tracks),
            "robots": list(self.robots),
            "scenes": list(self.scenes),
            "episodes_per_scene": self.episodes_per_scene,
            "deduction": self.deduction.to_json(),
            "representative_episode": {
                "scene": self.representative_scene,
                "episode": self.representative_episode,
            },
            "references": {t: {"random": r, "scripted": s} for t, r, s in self.references},
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ProtocolV2:
        keys = {"version", "tracks", "robots", "scenes", "episodes_per_scene", "deduction"}
        _checked_keys(
            f"protocol {cls.version}", data, keys | {"representative_episode", "references"}
        )
        rep = data["representative_episode"]
        _checked_keys(f"protocol {cls.version} representative_episode", rep, {"scene", "episode"})
        refs = data["references"]
        if not isinstance(refs, dict):
            raise ValueError(f"protocol {cls.version} references must be a JSON object")
        for table, ref in refs.items():
            _checked_keys(
                f"protocol {cls.version} references {table!r}", ref, {"random", "scripted"}
            )
        return cls(
            data["version"],
            _tracks_from_json(data["tracks"]),
            _list(data, "robots", f"protocol {cls.version}"),
            _list(data, "scenes", f"protocol {cls.version}"),
            data["episodes_per_scene"],
            Deduction.from_json(data["deduction"]),
            rep["scene"],
            rep["episode"],
            tuple((t, r["random"], r["scripted"]) for t, r in refs.items()),
        )


@dataclass(frozen=True)
class ProtocolV3(ProtocolV2):
    """Protocol v3: v2's tracks, robots, splits and scoring on the split traction model
    (``TRACTION_MODELS``), with references of its own."""

    version: ClassVar[Version] = "v3"


Protocol = ProtocolV0 | ProtocolV1 | ProtocolV2
PROTOCOL_CLASSES: dict[str, type] = {
    "v0": ProtocolV0,
    "v1": ProtocolV1,
    "v2": ProtocolV2,
    "v3": ProtocolV3,
}


def protocol_from_json(data: dict[str, Any]) -> Protocol:
    """A protocol record read back (the ``"protocol"`` of a ``leaderboard.json``): its
    ``"version"`` says which version it is; a ValueError for an unknown version or a record
    that does not have that version's fields."""
    if not isinstance(data, dict) or "version" not in data:
        raise ValueError("a protocol record must be a JSON object with a 'version'")
    return PROTOCOL_CLASSES[version_of(data["version"])].from_json(data)


# An episode task's fields in its JSON form, in order; None-valued optional ones are left out.
_TASK_REQUIRED = ("version", "name", "spec", "scene", "seed", "steps", "method", "source")
_TASK_OPTIONAL = ("track", "env", "preset", "goal_frame", "split", "episode", "traction_model")


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: which controller (``name``, ``spec``), which env and episode, how it
    is measured. ``version`` is the protocol version that measures it (v2 adds the drift split
    and SPL; v0 and v1 stay as published). ``controller_seed`` is the seed the controller's
    ``reset`` gets (v0, v1: the episode seed, as they always did; v2: one of its own).
    ``track``, ``preset`` and ``goal_frame`` are v1's and v2's (v0 runs the roam task on the
    default robot); ``split`` and ``episode`` (the index k) are v2's."""

    version: Version
    name: str
    spec: str
    scene: str
    seed: int
    steps: int
    method: str
    source: str
    controller_seed: int
    keep_trajectory: bool = False
    track: str | None = None
    env: str = "DiffDrive-v0"
    preset: str = "default"
    goal_frame: str | None = None
    split: str | None = None
    episode: int | None = None
    robot: str = "dani"  # a catalogue robot (diffdrive_env.robots); v0's --robot only
    # the physics instead of the version's (TRACTION_MODELS): training's own scores only
    traction_model: str | None = None

    def __post_init__(self) -> None:
        if self.version not in VERSIONS:
            raise ValueError(
                f"task version {self.version!r} is not known: expected {', '.join(VERSIONS)}"
            )
        seed = self.controller_seed
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise ValueError(
                f"controller_seed must be an int in [0, 2**63), got {seed!r} (the controller "
                "is given a seed of its own, never the episode's)"
            )
        if self.version == "v0" and self.track is not None:
            raise ValueError(f"a v0 task has no track (v1, v2 and v3 do), got {self.track!r}")
        if self.version != "v0" and self.track is None:
            raise ValueError(f"a {self.version} task needs its track (roam or nav)")
        check_traction_model(self.traction_model, allow_none=True)  # None: the version's
        if (self.split is None) != (self.version not in SPLIT_VERSIONS):
            raise ValueError(
                f"split is v2's and v3's (dev or test), got {self.split!r} in {self.version}"
            )
        _check_types(self)
        _counts(self, "steps")
        if self.seed < 0:
            raise ValueError(f"EpisodeTask.seed must be >= 0, got {self.seed!r}")

    @property
    def nav(self) -> bool:
        return self.track == "nav" or self.env == "DiffDriveNav-v0"  # DiffDriveNav-DaNI-v0 too

    @property
    def public(self) -> bool:
        """Whether the episode's seed may be published (all but a v2 test split's)."""
        return self.split in (None, "dev")

    @property
    def env_options(self) -> dict[str, Any]:
        """The env options every protocol fixes beyond the id, scene, preset and robot: its
        physics (``TRACTION_MODELS``, or the task's own ``traction_model``), and a fleet
        robot's draws added to the realistic preset after the protocols were published pinned
        off (``PINNED_FLEET_OPTIONS``), so that each episode is the one its tables were made
        with."""
        physics = self.traction_model or TRACTION_MODELS[self.version]
        options: dict[str, Any] = {"traction_model": physics}
        if PRESETS.get(self.preset, {}).get("fleet"):
            options.update(PINNED_FLEET_OPTIONS)
        return options

    def to_json(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for key in _TASK_OPTIONAL:
            if out[key] is None:
                del out[key]
        if out["robot"] == "dani":  # the default robot: the records stay as published
            del out["robot"]
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeTask:
        required = {*_TASK_REQUIRED, "controller_seed"}
        optional = {*_TASK_OPTIONAL, "keep_trajectory", "robot"}
        _checked_keys("episode task", data, required, optional)
        return cls(**data)


@dataclass(frozen=True)
class EpisodeResult:
    """The record of one episode: which episode (the task's header: controller, scene; the
    seed unless the split is secret; v1, v2: track, robot and goal frame; v2: the index k),
    then ``status`` ``ok`` with its ``metrics``, or ``failed`` with the ``reason`` and the
    ``step`` it failed at. ``trajectory``: the representative episode's, for its pictures;
    never in the JSON."""

    controller: str
    scene: str
    status: Literal["ok", "failed"]
    seed: int | None = None
    episode: int | None = None
    track: str | None = None
    robot: str | None = None
    goal_frame: str | None = None
    metrics: tuple[tuple[str, float | None], ...] | None = None
    reason: str | None = None
    step: int | None = None
    trajectory: Any = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.status not in ("ok", "failed"):
            raise ValueError(f"status must be 'ok' or 'failed', got {self.status!r}")
        if (self.status == "ok") != (self.metrics is not None):
            raise ValueError("an ok episode has metrics and a failed one has none")
        if (self.status == "failed") != (self.reason is not None and self.step is not None):
            raise ValueError("a failed episode has its reason and step, an ok one neither")
        if (self.track is None) != (self.robot is None):
            raise ValueError("track and robot come together (v1 and v2 records)")
        _check_types(self)

    @classmethod
    def of(cls, task: EpisodeTask, **outcome: Any) -> EpisodeResult:
        """The record of ``task``'s episode with ``outcome`` (status, metrics or reason and
        step, trajectory); a test split's seed is left out, since records are written while
        other controllers still run."""
        if "metrics" in outcome and isinstance(outcome["metrics"], dict):
            outcome["metrics"] = tuple(outcome["metrics"].items())
        return cls(
            controller=task.name,
            scene=task.scene,
            seed=task.seed if task.public else None,
            episode=task.episode,
            track=task.track,
            robot=task.preset if task.track is not None else None,
            goal_frame=task.goal_frame or None,
            **outcome,
        )

    @property
    def metric_values(self) -> dict[str, float | None]:
        """The metrics as a dict (empty for a failed episode)."""
        return dict(self.metrics or ())

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"controller": self.controller, "scene": self.scene}
        for key in ("episode", "seed", "track", "robot", "goal_frame"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out["status"] = self.status
        if self.status == "ok":
            out["metrics"] = self.metric_values
        else:
            out.update(reason=self.reason, step=self.step)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeResult:
        optional = {"episode", "seed", "track", "robot", "goal_frame", "metrics", "reason", "step"}
        _checked_keys("episode record", data, {"controller", "scene", "status"}, optional)
        data = dict(data)
        if data.get("metrics") is not None:
            if not isinstance(data["metrics"], dict):
                raise ValueError(
                    f"episode record metrics must be a JSON object, got {data['metrics']!r:.80}"
                )
            data["metrics"] = tuple(data["metrics"].items())
        return cls(**data)

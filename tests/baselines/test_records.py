"""The benchmark's typed records: protocols, episode tasks and episode results round-trip
through JSON, the protocol version is a field that decides, and bad records are refused."""

import json
import pickle
from dataclasses import FrozenInstanceError, replace

import pytest

from baselines.benchmark.protocol import PROTOCOLS, episode_tasks, protocol_tracks
from baselines.benchmark.records import (
    EpisodeResult,
    EpisodeTask,
    ProtocolV0,
    ProtocolV1,
    ProtocolV2,
    ProtocolV3,
    protocol_from_json,
    version_of,
)
from baselines.benchmark.splits import SplitKey

ALL = [p for pair in PROTOCOLS.values() for p in pair]


@pytest.mark.parametrize("protocol", ALL, ids=lambda p: p.name)
def test_protocols_round_trip_through_json_and_pickle(protocol):
    data = protocol.to_json()
    text = json.dumps(data, sort_keys=True)
    back = protocol_from_json(json.loads(text))
    assert back == protocol and type(back) is type(protocol)
    assert json.dumps(back.to_json(), sort_keys=True) == text
    assert pickle.loads(pickle.dumps(protocol)) == protocol
    assert data["version"] == protocol.name and version_of(protocol.name) == protocol.version
    for track in ("roam", "nav") if protocol.version != "v0" else ("roam",):
        limited = protocol_tracks(protocol, track)
        assert protocol_from_json(limited.to_json()) == limited


def test_the_published_protocols_json_is_what_it_always_was():
    v0 = PROTOCOLS["v0"][1].to_json()
    assert v0 == {
        "version": "v0-quick",
        "env": "DiffDrive-v0",
        "preset": "default",
        "scenes": ["paper", "clutter"],
        "seeds": [0, 1, 2],
        "episode_steps": 600,
        "deduction": {"wrapper": "DeadReckoning", "method": "paper", "source": "measured"},
        "representative_episode": {"scene": "paper", "seed": 0},
    }
    v2 = PROTOCOLS["v2"][0].to_json()
    assert v2["tracks"] == {
        "roam": {"env": "DiffDrive-v0", "episode_steps": 1000},
        "nav": {
            "env": "DiffDriveNav-v0",
            "episode_steps": 1500,
            "goal_frames": ["odometry", "true"],
        },
    }
    assert v2["references"]["nav/default"] == {"random": -64.078, "scripted": 83.841}
    assert v2["representative_episode"] == {"scene": "paper", "episode": 0}


def test_a_v0_record_is_recognised_by_its_version_field_not_by_its_keys():
    v0 = PROTOCOLS["v0"][0].to_json()
    assert isinstance(protocol_from_json(v0), ProtocolV0)
    # a v1 record has tracks; one that says v1 but lacks them is refused, not taken for v0
    with pytest.raises(ValueError, match="protocol v1: missing .*tracks"):
        protocol_from_json({**v0, "version": "v1"})
    # and a record that says v0 but carries tracks is refused, not taken for v1
    v1 = PROTOCOLS["v1"][0].to_json()
    with pytest.raises(ValueError, match="protocol v0: missing .*; unknown .*tracks"):
        protocol_from_json({**v1, "version": "v0-custom"})
    assert isinstance(protocol_from_json(v1), ProtocolV1)
    assert isinstance(protocol_from_json(PROTOCOLS["v2"][1].to_json()), ProtocolV2)
    v3 = protocol_from_json(PROTOCOLS["v3"][0].to_json())  # v2's fields, its own version
    assert isinstance(v3, ProtocolV3) and v3 == PROTOCOLS["v3"][0]
    assert v3.references != PROTOCOLS["v2"][0].references
    # tasks carry the version too: a v0 task has no track, v1 and v2 tasks have one
    (v0_task, *_) = episode_tasks(["scripted"], PROTOCOLS["v0"][1])
    assert v0_task.version == "v0" and v0_task.track is None
    assert v0_task.to_json()["version"] == "v0" and "track" not in v0_task.to_json()


@pytest.mark.parametrize("version", ["v4", "tiny", "", "V2", "v2x", 2])
def test_an_unknown_version_is_refused_naming_it(version):
    data = {**PROTOCOLS["v2"][0].to_json(), "version": version}
    with pytest.raises(ValueError, match="protocol version .* expected v0, v1, v2|must be a str"):
        protocol_from_json(data)
    with pytest.raises(ValueError, match="expected v0, v1, v2|not known"):
        EpisodeTask.from_json(
            {**episode_tasks(["x"], PROTOCOLS["v0"][1])[0].to_json(), "version": version}
        )


def test_a_protocol_name_must_say_its_version():
    with pytest.raises(ValueError, match="name 'v1-quick' must be v0 or begin with 'v0-'"):
        replace(PROTOCOLS["v0"][0], name="v1-quick")
    with pytest.raises(ValueError, match="not known"):
        replace(PROTOCOLS["v2"][0], name="quick")
    with pytest.raises(FrozenInstanceError):
        PROTOCOLS["v0"][0].seeds = (1,)


def test_records_refuse_missing_and_unknown_keys():
    v2 = PROTOCOLS["v2"][0].to_json()
    with pytest.raises(ValueError, match="protocol v2: unknown seeds"):
        protocol_from_json({**v2, "seeds": [1]})
    with pytest.raises(ValueError, match="missing episodes_per_scene"):
        protocol_from_json({k: v for k, v in v2.items() if k != "episodes_per_scene"})
    with pytest.raises(ValueError, match="track 'nav': unknown frames"):
        protocol_from_json({**v2, "tracks": {"nav": {**v2["tracks"]["nav"], "frames": []}}})
    with pytest.raises(ValueError, match=r"tracks \['swim'\]: expected roam and/or nav"):
        protocol_from_json({**v2, "tracks": {"swim": v2["tracks"]["roam"]}})
    with pytest.raises(ValueError, match="a JSON object with a 'version'"):
        protocol_from_json(["v0"])


@pytest.mark.parametrize("version", ["v0", "v1", "v2"])
def test_episode_tasks_round_trip_and_pickle(version):
    split = SplitKey.from_hex("cd" * 32, "test") if version == "v2" else None
    tasks = episode_tasks(["scripted", "ppo"], PROTOCOLS[version][1], split)
    for task in tasks:
        data = json.loads(json.dumps(task.to_json()))
        assert EpisodeTask.from_json(data) == task
        assert pickle.loads(pickle.dumps(task)) == task
        assert data["version"] == version
    assert {t.version for t in tasks} == {version}


def test_episode_tasks_check_their_fields():
    (task, *_) = episode_tasks(["scripted"], PROTOCOLS["v2"][1])
    with pytest.raises(ValueError, match="controller_seed must be an int"):
        replace(task, controller_seed=-1)
    with pytest.raises(ValueError, match="controller_seed must be an int"):
        replace(task, controller_seed=True)
    with pytest.raises(ValueError, match="split is v2's"):
        replace(task, version="v1")
    with pytest.raises(ValueError, match="a v0 task has no track"):
        replace(task, version="v0", split=None)
    with pytest.raises(ValueError, match="episode task: unknown colour"):
        EpisodeTask.from_json({**task.to_json(), "colour": "red"})
    with pytest.raises(ValueError, match="traction_model must be None"):
        replace(task, traction_model="grip")


def test_an_episode_task_may_name_its_physics_and_keeps_it_through_json():
    """A task's ``traction_model`` (training's scores) replaces its version's physics; None,
    the protocols' own tasks, leaves the record as published."""
    (task, *_) = episode_tasks(["scripted"], PROTOCOLS["v2"][1])
    assert "traction_model" not in task.to_json()
    assert task.env_options["traction_model"] == "pivot"
    split = replace(task, traction_model="split")
    assert split.env_options["traction_model"] == "split"
    assert EpisodeTask.from_json(json.loads(json.dumps(split.to_json()))) == split


def test_episode_results_round_trip_their_json_exactly():
    (v0, *_) = episode_tasks(["scripted"], PROTOCOLS["v0"][1])
    nav = [t for t in episode_tasks(["scripted"], PROTOCOLS["v1"][1]) if t.track == "nav"][0]
    secret = episode_tasks(["scripted"], PROTOCOLS["v2"][1], SplitKey.from_hex("ab" * 32, "t"))
    metrics = {"coverage": 0.25, "rpe_pct": None}
    ok = EpisodeResult.of(v0, status="ok", metrics=metrics, trajectory="kept")
    assert ok.to_json() == {
        "controller": "scripted",
        "scene": "paper",
        "seed": 0,
        "status": "ok",
        "metrics": metrics,
    }
    failed = EpisodeResult.of(nav, status="failed", reason="boom", step=3)
    assert failed.to_json() == {
        "controller": "scripted",
        "scene": "paper",
        "seed": nav.seed,
        "track": "nav",
        "robot": "default",
        "goal_frame": "odometry",
        "status": "failed",
        "reason": "boom",
        "step": 3,
    }
    hidden = EpisodeResult.of(secret[0], status="failed", reason="x", step=0).to_json()
    assert "seed" not in hidden and hidden["episode"] == 0  # a test split's seed stays secret
    for record in (ok, failed):
        back = EpisodeResult.from_json(json.loads(json.dumps(record.to_json())))
        assert back == record and back.to_json() == record.to_json()
        assert back.trajectory is None  # the picture's trajectory never goes into the JSON
    assert pickle.loads(pickle.dumps(ok)).trajectory == "kept"  # but crosses to the driver
    with pytest.raises(ValueError, match="an ok episode has metrics"):
        EpisodeResult(controller="c", scene="paper", status="ok")
    with pytest.raises(ValueError, match="status must be 'ok' or 'failed'"):
        EpisodeResult(controller="c", scene="paper", status="done")


def test_records_read_back_refuse_values_of_the_wrong_type():
    """A hand-edited or corrupted record is refused by name, not taken apart: a string where a
    list is wanted was split into its characters, and numbers as strings or bools were kept."""
    protocol = PROTOCOLS["v2"][1]
    data = protocol.to_json()
    for key, bad, words in (
        ("scenes", "paper", "protocol v2 scenes must be a JSON list"),
        ("robots", "default", "protocol v2 robots must be a JSON list"),
        ("episodes_per_scene", "5", "ProtocolV2.episodes_per_scene must be int"),
        ("episodes_per_scene", 0, "ProtocolV2.episodes_per_scene must be >= 1"),
    ):
        with pytest.raises(ValueError, match=words):
            protocol_from_json({**data, key: bad})
    nan_ref = {**data, "references": {**data["references"]}}
    table = next(iter(nan_ref["references"]))
    nan_ref["references"][table] = {"random": float("nan"), "scripted": 1.0}
    with pytest.raises(ValueError, match="references of .* must be finite"):
        protocol_from_json(nan_ref)
    (task, *_) = episode_tasks(["scripted"], protocol)
    for key, bad, words in (
        ("seed", "5", "EpisodeTask.seed must be int"),
        ("seed", -1, "EpisodeTask.seed must be >= 0"),
        ("steps", True, "EpisodeTask.steps must be int"),
        ("steps", 0, "EpisodeTask.steps must be >= 1"),
        ("keep_trajectory", "false", "EpisodeTask.keep_trajectory must be bool"),
    ):
        with pytest.raises(ValueError, match=words):
            EpisodeTask.from_json({**task.to_json(), key: bad})
    result = {"controller": "x", "scene": "paper", "status": "ok", "metrics": {"ate_m": 0.1}}
    assert EpisodeResult.from_json(result).metric_values == {"ate_m": 0.1}
    for key, bad, words in (
        ("metrics", [["ate_m", 0.1]], "metrics must be a JSON object"),
        ("metrics", {"ate_m": "0.1"}, "EpisodeResult.metrics must be"),
        ("seed", "3", "EpisodeResult.seed must be"),
    ):
        with pytest.raises(ValueError, match=words):
            EpisodeResult.from_json({**result, key: bad})

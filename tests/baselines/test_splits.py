"""Protocol v2's splits: public dev seeds, secret test seeds from a key, controller seeds that
say nothing about the episode, and the key read once and dropped from the environment."""

import hashlib

import pytest

from baselines.benchmark.protocol import (
    PROTOCOL_V0,
    PROTOCOL_V1,
    PROTOCOL_V2,
    episode_tasks,
    protocol_tracks,
)
from baselines.benchmark.splits import (
    EVAL_SEED_BASE,
    KEY_ENV,
    KEY_FILE_ENV,
    SplitKey,
    read_split_key,
)

KEY = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def test_dev_seeds_are_public_and_those_of_v1():
    tasks = episode_tasks(["scripted"], PROTOCOL_V2)
    seeds = sorted({t.seed for t in tasks})
    n = PROTOCOL_V2.episodes_per_scene
    assert seeds == [EVAL_SEED_BASE + k for k in range(n)]
    assert seeds[:10] == list(PROTOCOL_V1.seeds)  # v1's seeds, and more
    assert all(t.seed == EVAL_SEED_BASE + t.episode for t in tasks)


def test_test_seeds_come_from_the_key_and_stay_above_every_training_seed():
    a, b = SplitKey.from_hex(KEY, "test"), SplitKey.from_hex(KEY[::-1], "test")
    seeds_a = [a.episode_seed(k) for k in range(50)]
    assert seeds_a == [SplitKey.from_hex(KEY, "again").episode_seed(k) for k in range(50)]
    assert len(set(seeds_a)) == 50 and min(seeds_a) >= EVAL_SEED_BASE
    assert not set(seeds_a) & {b.episode_seed(k) for k in range(50)}
    assert not set(seeds_a) & {EVAL_SEED_BASE + k for k in range(10_000)}  # not the dev seeds


def test_a_controller_seed_is_not_the_episode_seed_and_differs_per_episode_and_key():
    for split in (SplitKey.dev(), SplitKey.from_hex(KEY, "test")):
        tasks = episode_tasks(["scripted", "random"], PROTOCOL_V2, split)
        assert all(t.controller_seed != t.seed for t in tasks)
        assert all(0 <= t.controller_seed < 2**63 for t in tasks)
        per_episode = {
            (t.track, t.preset, t.scene, t.episode, t.goal_frame): t
            for t in tasks
            if t.name == "scripted"
        }
        assert len({t.controller_seed for t in per_episode.values()}) == len(per_episode)
        # every controller gets the same seed in the same episode
        for t in tasks:
            key = (t.track, t.preset, t.scene, t.episode, t.goal_frame)
            assert t.controller_seed == per_episode[key].controller_seed
    dev = {t.controller_seed for t in episode_tasks(["x"], PROTOCOL_V2)}
    test = {
        t.controller_seed for t in episode_tasks(["x"], PROTOCOL_V2, SplitKey.from_hex(KEY, "t"))
    }
    assert not dev & test


def test_v0_and_v1_still_hand_the_controller_the_episode_seed():
    for protocol in (PROTOCOL_V0, PROTOCOL_V1):
        assert all(t.controller_seed == t.seed for t in episode_tasks(["random"], protocol))
    with pytest.raises(ValueError, match="no splits"):
        episode_tasks(["random"], PROTOCOL_V1, SplitKey.dev())


def test_the_commitment_is_the_sha256_of_the_keys_hex_text():
    split = SplitKey.from_hex(KEY.upper() + "\n", "test")
    assert split.hex == KEY
    assert split.commitment == hashlib.sha256(KEY.encode()).hexdigest()


def test_the_key_is_read_from_the_environment_or_a_file_and_removed(tmp_path):
    environ = {KEY_ENV: KEY, "OTHER": "1"}
    assert read_split_key("test", environ).hex == KEY
    assert environ == {"OTHER": "1"}  # no worker started afterwards inherits it
    keyfile = tmp_path / "bench.key"
    keyfile.write_text(KEY + "\n")
    environ = {KEY_FILE_ENV: str(keyfile)}
    assert read_split_key("test", environ).hex == KEY and environ == {}
    fresh = read_split_key("test", {})
    assert fresh.fresh and len(fresh.key) == 32 and fresh.key != read_split_key("test", {}).key
    assert read_split_key("dev", {}) == SplitKey.dev()


@pytest.mark.parametrize(
    ("split", "environ", "message"),
    [
        ("test", {KEY_ENV: "xyz"}, "not hexadecimal"),
        ("test", {KEY_ENV: "00ff"}, "has 2 bytes; at least 16"),
        ("test", {KEY_ENV: KEY, KEY_FILE_ENV: "/k"}, "both"),
        ("test", {KEY_FILE_ENV: "/no/such/key"}, "cannot read the key file"),
        ("dev", {KEY_ENV: KEY}, "the split is dev"),
        ("final", {}, "expected one of dev, test"),
    ],
)
def test_bad_keys_are_refused_with_what_was_wrong(split, environ, message):
    with pytest.raises(ValueError, match=message):
        read_split_key(split, dict(environ))


def test_a_track_can_be_chosen():
    roam = protocol_tracks(PROTOCOL_V2, "roam")
    assert roam.track_names == ("roam",)
    assert {t.track for t in episode_tasks(["scripted"], roam)} == {"roam"}
    nav_specs = {t.spec for t in episode_tasks(["scripted"], protocol_tracks(PROTOCOL_V2, "nav"))}
    assert nav_specs == {"baselines.scripted:GoToGoal"}
    v1_roam = episode_tasks(["ppo"], protocol_tracks(PROTOCOL_V1, "roam"))
    assert {t.track for t in v1_roam} == {"roam"} and len(v1_roam) == 2 * 2 * 10
    assert protocol_tracks(PROTOCOL_V0, "roam") is PROTOCOL_V0
    with pytest.raises(ValueError, match="no nav track"):
        protocol_tracks(PROTOCOL_V0, "nav")
    with pytest.raises(ValueError, match="expected roam, nav or all"):
        protocol_tracks(PROTOCOL_V2, "swim")

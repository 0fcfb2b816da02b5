"""Command latency (``command_delay``): the motors get the action of d control periods ago."""

from __future__ import annotations

import hashlib
import re

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.benchmark.episode import Episode
from baselines.benchmark.protocol import PROTOCOL_V2, PROTOCOL_V3, episode_tasks
from diffdrive_env.config import MAX_COMMAND_DELAY, make_config
from diffdrive_env.envs.core import CommandDelay
from diffdrive_env.sim import fleet

# Held random commands from a standstill: turns, reversals and (in the empty arena's east half)
# wall contacts.
ACTIONS = np.repeat(np.random.default_rng(5).uniform(-1, 1, (8, 2)), 25, axis=0)


def _series(env_id: str, delay: int, actions: np.ndarray, **kwargs) -> dict[str, np.ndarray]:
    """Pose, measured wheel speeds and encoder ticks after every step of ``actions``."""
    env = gym.make(env_id, scene="empty", command_delay=delay, **kwargs)
    _, info = env.reset(seed=3, options={"start_pose": [1.5, 0.0, 0.3]})
    rows: dict[str, list] = {"pose": [], "wheel_speeds": [], "encoder_ticks": [], "cmd": []}
    rows["start"] = [info["pose"]]
    for action in actions:
        *_, info = env.step(action)
        for key in ("pose", "wheel_speeds", "encoder_ticks"):
            rows[key].append(info[key])
        rows["cmd"].append(info["wheel_speeds_cmd"])
    return {key: np.array(value) for key, value in rows.items()}


@pytest.mark.parametrize(
    "env_id, kwargs",
    [
        ("DiffDrive-v0", {}),
        ("DiffDriveNav-v0", {}),
        ("DiffDrive-DaNI-v0", {}),
        ("DiffDrive-v0", {"robot": "pioneer3dx"}),
        ("DiffDrive-v0", {"preset": "ideal"}),
    ],
)
@pytest.mark.parametrize("delay", [1, 3])
def test_a_delay_shifts_the_motion_by_exactly_its_periods(env_id, kwargs, delay):
    """The robot's motion with delay d is the undelayed motion d periods later, bit for bit (the
    real physics, contacts included); before it the robot stands still at its start."""
    base = _series(env_id, 0, ACTIONS, **kwargs)
    late = _series(env_id, delay, ACTIONS, **kwargs)
    assert (base["encoder_ticks"][-1] != 0).all() or kwargs.get("preset") == "ideal"
    for key in ("pose", "wheel_speeds", "encoder_ticks"):
        np.testing.assert_array_equal(late[key][delay:], base[key][:-delay], err_msg=key)
    np.testing.assert_array_equal(late["pose"][:delay], np.tile(late["start"], (delay, 1)))
    assert not late["wheel_speeds"][:delay].any() and not late["encoder_ticks"][:delay].any()
    # info["wheel_speeds_cmd"] is the command given this step, delay or not
    np.testing.assert_array_equal(late["cmd"], base["cmd"])


@pytest.mark.parametrize("delay", [0, 1, 4])
def test_a_step_command_starts_the_robot_exactly_delay_periods_later(delay):
    env = gym.make("DiffDrive-v0", scene="empty", command_delay=delay)
    _, info = env.reset(seed=0)
    start = info["pose"].copy()
    moved = []
    for _ in range(delay + 3):
        *_, info = env.step(np.array([0.8, 0.8]))
        moved.append(bool((info["pose"] != start).any()))
    assert moved == [False] * delay + [True] * 3


def test_reset_clears_the_queue_of_the_single_env():
    """Nothing commanded in one episode reaches the motors in the next: after a reset the
    episode equals a fresh env's, bit for bit."""
    env = gym.make("DiffDrive-v0", scene="empty", command_delay=3)
    fresh = gym.make("DiffDrive-v0", scene="empty", command_delay=3)
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.array([1.0, -1.0]))  # the queue now holds full-speed spins
    a, b = env.reset(seed=2)[1], fresh.reset(seed=2)[1]
    np.testing.assert_array_equal(a["pose"], b["pose"])
    for k in range(8):
        action = np.zeros(2) if k < 3 else np.array([0.5, 0.4])
        oa, ra, *_, ia = env.step(action)
        ob, rb, *_, ib = fresh.step(action)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ia["pose"], ib["pose"])
        assert ra == rb
        if k < 3:  # zeros given, the old spins dropped: standing still
            np.testing.assert_array_equal(ia["pose"], a["pose"])


def _native(env_id: str, num_envs: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


@pytest.mark.parametrize("env_id", ["DiffDrive-v0", "DiffDriveNav-v0"])
@pytest.mark.parametrize("kwargs", [{"command_delay": 2}, {"preset": "realistic"}])
def test_one_batched_env_equals_gym_make_bit_for_bit_with_a_delay(env_id, kwargs):
    venv = _native(env_id, 1, scene="clutter", **kwargs)
    env = gym.make(env_id, scene="clutter", **kwargs)
    seed = 10  # the realistic fleet draws a delay of 2 for it (asserted)
    vobs, vinfo = venv.reset(seed=seed)
    obs, info = env.reset(seed=seed)
    assert info["robot"]["command_delay"] == 2 == vinfo["robot"]["command_delay"][0]
    np.testing.assert_array_equal(vobs[0], obs)
    for action in ACTIONS[:150]:
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(action[None, :])
        obs, rew, term, trunc, info = env.step(action)
        np.testing.assert_array_equal(vobs[0], obs)
        assert (vrew[0], vterm[0]) == (rew, term)
        for key in ("pose", "wheel_speeds", "wheel_speeds_cmd", "encoder_ticks"):
            np.testing.assert_array_equal(vinfo[key][0], info[key], err_msg=key)
        if term:
            break


def test_batched_envs_with_different_delays_are_independent():
    """Env 0 of a realistic batch (its own drawn delay) runs the same whatever the other envs'
    seeds (so their delays) and actions are, bit for bit."""
    seeds = {"a": [1, 2, 0], "b": [1, 7, 10]}
    runs = {}
    for name, seed in seeds.items():
        venv = _native("DiffDrive-v0", 3, scene="paper", preset="realistic")
        _, info = venv.reset(seed=seed)
        runs[name] = {"delays": info["robot"]["command_delay"].tolist(), "obs": []}
        rng = np.random.default_rng(len(name) + seed[1])
        for action in ACTIONS[:120]:
            actions = rng.uniform(-1, 1, (3, 2))
            actions[0] = action
            obs, *_ = venv.step(actions)
            runs[name]["obs"].append(obs[0].copy())
    assert runs["a"]["delays"] == [2, 1, 0] and runs["b"]["delays"][0] == 2
    assert runs["b"]["delays"][1:] != [1, 0]  # the others' delays differ between the batches
    np.testing.assert_array_equal(np.array(runs["a"]["obs"]), np.array(runs["b"]["obs"]))


@pytest.mark.parametrize("env_id", ["DiffDrive-v0", "DiffDriveNav-v0"])
def test_an_autoreset_clears_the_batched_queue(env_id):
    """A truncated episode's last commands never reach the next episode's motors."""
    venv = _native(env_id, 2, scene="empty", command_delay=3, max_episode_steps=6)
    _, info = venv.reset(seed=0)
    start = info["pose"].copy()
    for _ in range(6):  # full speed to the end of the episode: the queue is full of it
        venv.step(np.ones((2, 2)))
    _, _, _, _, info = venv.step(np.ones((2, 2)))  # NEXT_STEP: the autoreset step
    np.testing.assert_array_equal(info["pose"], start)
    for _ in range(3):  # the new episode's first three periods: zero reaches the motors
        _, _, _, _, info = venv.step(np.ones((2, 2)))
        np.testing.assert_array_equal(info["pose"], start)
    _, _, _, _, info = venv.step(np.ones((2, 2)))
    assert (info["pose"] != start).any(axis=1).all()


def test_the_queue_returns_the_commands_of_delay_steps_ago_per_env():
    queue = CommandDelay(3)
    for i, d in enumerate((0, 1, 3)):
        queue.reset(i, d)
    given = np.arange(1.0, 7.0).reshape(6, 1, 1) * np.ones((6, 3, 2))
    got = np.array([queue.apply(c) for c in given])
    for i, d in enumerate((0, 1, 3)):
        expected = np.concatenate([np.zeros((d, 2)), given[: 6 - d, i]])
        np.testing.assert_array_equal(got[:, i], expected)
    still = CommandDelay(2)
    cmd = np.ones((2, 2))
    assert still.apply(cmd) is cmd  # no delay: the commands themselves, nothing computed


def test_the_realistic_fleet_draws_the_delay_within_its_range_per_seed():
    env = gym.make("DiffDrive-v0", preset="realistic")
    delays = [env.reset(seed=s)[1]["robot"]["command_delay"] for s in range(60)]
    assert set(delays) == set(range(fleet.COMMAND_DELAY_RANGE[0], fleet.COMMAND_DELAY_RANGE[1] + 1))
    assert [env.reset(seed=s)[1]["robot"]["command_delay"] for s in range(60)] == delays
    assert env.unwrapped.config.fleet.command_delay_range == (0, 2)
    kept = gym.make("DiffDrive-v0", preset="realistic", robot_seed=4)
    assert len({kept.reset(seed=s)[1]["robot"]["command_delay"] for s in range(5)}) == 1
    ranged = gym.make("DiffDrive-v0", preset="realistic", command_delay_range=(3, 5))
    assert {ranged.reset(seed=s)[1]["robot"]["command_delay"] for s in range(30)} == {3, 4, 5}


def test_the_delay_is_drawn_after_every_other_draw_and_a_pinned_range_draws_nothing():
    """The robot's errors, the scene and the floor do not depend on the delay's range; a range
    of one value leaves the generator where it was."""
    ranges = ((0, 2), (0, 0), (4, 4))
    envs = [gym.make("DiffDrive-v0", scene="clutter", preset="realistic", command_delay_range=r)
            for r in ranges]  # fmt: skip
    for seed in range(5):
        infos = [env.reset(seed=seed)[1]["robot"] for env in envs]
        for info in infos:
            info.pop("command_delay")
        assert infos[0] == infos[1] == infos[2]
        scenes = [[o.tolist() for o in env.unwrapped.scene.obstacles] for env in envs]
        assert scenes[0] == scenes[1] == scenes[2] and scenes[0]
        starts = [env.unwrapped.scene.start_pose for env in envs]
        assert starts[0] == starts[1] == starts[2]
        pinned = [env.unwrapped.np_random.bit_generator.state for env in envs[1:]]
        assert pinned[0] == pinned[1]
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert fleet.draw_command_delay(rng, (2, 2)) == 2 and rng.bit_generator.state == state


# Main's code before command latency existed, on two realistic episodes of protocol v2 (dev
# split): each robot's drawn errors and a hash of 150 observations and the final pose
# (tests/sim/test_command_latency.py's _episode_digest, run on that code).
V2_REALISTIC_GOLDEN = {
    ("roam", 10000000): (
        (0.001246272910727358, 1.8776049380910464e-05),
        0.025866934800463395,
        "ece474c4f652158377834f0dd1bd15fd812cc026b7e10ce8e69ba45260fa0fc0",
    ),
    ("nav", 10000000): (
        (0.001246272910727358, 1.8776049380910464e-05),
        0.025866934800463395,
        "e5d0a88bb91c8de68c2e4c1294db1ac7b16946950bc7592ac539da8f2d1f411d",
    ),
}


def _episode_digest(episode: Episode) -> str:
    obs = episode.reset()
    digest = hashlib.sha256(obs.tobytes())
    rng = np.random.default_rng(0)
    for _ in range(150):
        obs = episode.step(rng.uniform(-1, 1, 2))
        if obs is None:
            break
        digest.update(obs.tobytes())
    digest.update(np.asarray(episode.env.unwrapped.world.robot.pose).tobytes())
    return digest.hexdigest()


def test_protocol_episodes_draw_no_delay_and_stay_as_published():
    tasks = [t for t in episode_tasks(["scripted"], PROTOCOL_V2) if t.preset == "realistic"]
    picked = {(tasks[0].track, tasks[0].seed): tasks[0]}
    nav = [t for t in tasks if t.track == "nav"][0]  # the odometry goal frame
    picked[(nav.track, nav.seed)] = nav
    assert set(picked) == set(V2_REALISTIC_GOLDEN)
    for key, task in picked.items():
        assert task.env_options == {"command_delay_range": (0, 0), "traction_model": "pivot"}
        episode = Episode(task)
        digest = _episode_digest(episode)
        cfg = episode.env.unwrapped.episode_config
        radii, track, expected = V2_REALISTIC_GOLDEN[key]
        assert (cfg.robot.wheel_radius_error, cfg.robot.track_width_error) == (radii, track)
        assert cfg.robot.command_delay == 0 and digest == expected
        # unpinned, the same seed draws a delay: the pin is what keeps the episode
        unpinned = gym.make(task.env, scene=task.scene, preset=task.preset)
        assert unpinned.reset(seed=task.seed)[1]["robot"]["command_delay"] > 0
    for task in tasks[:40]:
        episode = Episode(task)
        episode.reset()
        assert episode.env.unwrapped.episode_config.robot.command_delay == 0
        episode.env.close()
    default = [t for t in episode_tasks(["scripted"], PROTOCOL_V2) if t.preset == "default"]
    assert default[0].env_options == {"traction_model": "pivot"}  # v2's physics, pinned too
    v3 = [t for t in episode_tasks(["scripted"], PROTOCOL_V3) if t.preset == "realistic"]
    assert v3[0].seed == tasks[0].seed  # v3 runs v2's episodes, on the split model
    assert v3[0].env_options == {"command_delay_range": (0, 0), "traction_model": "split"}


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"command_delay": -1}, "command_delay must be an int in [0, 20], got -1"),
        ({"command_delay": 1.0}, "command_delay must be an int in [0, 20], got 1.0 (float)"),
        ({"command_delay": True}, "command_delay must be an int in [0, 20], got True (bool)"),
        ({"command_delay": "2"}, "command_delay must be an int in [0, 20]"),
        ({"command_delay": MAX_COMMAND_DELAY + 1}, "command_delay must be an int in [0, 20]"),
        ({"command_delay_range": (0, 1)}, "this config has none (fleet=False)"),
        ({"preset": "realistic", "command_delay": 1}, "command_delay_range=(d, d)"),
        ({"preset": "realistic", "command_delay_range": (2, 1)}, "low 2 > high 1"),
        ({"preset": "realistic", "command_delay_range": (0, 21)}, "high must be an int in"),
        ({"preset": "realistic", "command_delay_range": (-1, 1)}, "low must be an int in"),
        ({"preset": "realistic", "command_delay_range": (0.0, 1)}, "low must be an int"),
        ({"preset": "realistic", "command_delay_range": (True, 1)}, "low must be an int"),
        ({"preset": "realistic", "command_delay_range": 2}, "must be a pair"),
        ({"preset": "realistic", "command_delay_range": (0, 1, 2)}, "must be a pair"),
    ],
)
def test_bad_delays_are_refused_with_the_field_and_the_allowed_range(kwargs, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        make_config(**kwargs)
    with pytest.raises(ValueError, match=re.escape(words)):
        _native("DiffDrive-v0", 2, **kwargs)


def test_the_largest_delay_is_accepted_and_numpy_ints_too():
    assert make_config(command_delay=MAX_COMMAND_DELAY).robot.command_delay == MAX_COMMAND_DELAY
    cfg = make_config("realistic", command_delay_range=(np.int64(1), np.int32(2)))
    assert cfg.fleet.command_delay_range == (1, 2)
    assert type(cfg.fleet.command_delay_range[0]) is int


def test_a_copy_mid_episode_carries_the_commands_on_their_way():
    """deepcopy and pickle rebuild the episode by replay: the copy's queue holds the same
    commands, so it drives on exactly as the original."""
    import copy
    import pickle

    env = gym.make("DiffDrive-v0", scene="empty", command_delay=3)
    env.reset(seed=0)
    for action in ACTIONS[:10]:
        env.step(action)
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for action in ACTIONS[10:20]:
        obs, *_, info = env.step(action)
        for other in copies:
            other_obs, *_, other_info = other.step(action)
            np.testing.assert_array_equal(other_obs, obs)
            np.testing.assert_array_equal(other_info["pose"], info["pose"])

"""The Gymnasium contract: checkers, spaces, info keys, determinism, copies, vector envs."""

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import diffdrive_env
from tests.helpers import rollout

INFO_KEYS = {
    "pose",
    "wheel_speeds",
    "wheel_speeds_cmd",
    "encoder_ticks",
    "collision",
    "rewards",
    "t",
    "dt",
}


@pytest.mark.parametrize("env_id", diffdrive_env.ENV_IDS)
@pytest.mark.parametrize("preset", ["default", "ideal", "realistic"])
@pytest.mark.parametrize("scene", ["paper", "clutter", "empty"])
def test_gymnasium_check_env_without_warnings(env_id, scene, preset):
    env = gym.make(env_id, scene=scene, preset=preset)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", diffdrive_env.ENV_IDS)
def test_check_env_with_rgb_array_rendering(env_id):
    why = "needs pygame: install the render extra, pip install -e '.[render]'"
    pytest.importorskip("pygame", reason=why)
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", diffdrive_env.ENV_IDS)
@pytest.mark.parametrize("preset", ["default", "ideal", "realistic"])
def test_sb3_check_env_without_warnings(env_id, preset):
    sb3_env_checker = pytest.importorskip(
        "stable_baselines3.common.env_checker",
        reason="needs stable-baselines3: install the train extra, pip install -e '.[train]'",
    )
    env = gym.make(env_id, preset=preset)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_env_checker.check_env(env.unwrapped, warn=True)


def test_info_contract_on_reset_and_step():
    env = gym.make("DiffDrive-v0")
    obs, info = env.reset(seed=0)
    assert set(info) == INFO_KEYS | {"robot"}  # the episode's physical robot, at reset only
    assert info["robot"]["wheel_radius_error"] == (0.0, 0.0)
    assert info["robot"]["floor_patches"] == []
    assert info["t"] == 0.0 and info["dt"] == 0.05
    obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.5], np.float32))
    assert set(info) == INFO_KEYS
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert info["pose"].dtype == np.float64 and info["pose"].shape == (3,)
    assert info["encoder_ticks"].dtype == np.int64
    assert type(info["collision"]) is bool and type(info["t"]) is float
    assert set(info["rewards"]) == {"progress", "collision", "spin", "jerk"}
    assert reward == pytest.approx(sum(info["rewards"].values()))
    np.testing.assert_allclose(info["wheel_speeds_cmd"], [0.5 * 15.7, 0.5 * 15.7])
    assert info["t"] == pytest.approx(0.05)


def test_registered_time_limit_is_1000_steps():
    env = gym.make("DiffDrive-v0", scene="empty")
    env.reset(seed=0)
    for i in range(1000):
        _, _, terminated, truncated, _ = env.step(np.array([0.2, -0.2]))
        assert not terminated
        assert truncated == (i == 999)


def test_nominal_parameters_and_arena_exposed():
    env = gym.make("DiffDrive-v0", wheel_radius_error=(0.02, -0.01), track_width_error=0.05)
    env.reset(seed=0)
    robot = env.unwrapped.robot
    assert robot.wheel_radius == 0.05 and robot.track_width == 0.2
    assert robot.radius_l == pytest.approx(0.051) and robot.radius_r == pytest.approx(0.0495)
    assert robot.actual_track == pytest.approx(0.21)
    assert env.unwrapped.arena_bounds == (-3.0, -3.0, 3.0, 3.0)


def _assert_same(a: dict, b: dict) -> None:
    np.testing.assert_array_equal(a["obs"], b["obs"])
    np.testing.assert_array_equal(a["rewards"], b["rewards"])
    for ia, ib in zip(a["infos"], b["infos"]):
        for key in INFO_KEYS:
            np.testing.assert_array_equal(ia[key], ib[key], err_msg=key)


@pytest.mark.parametrize("preset", ["default", "realistic"])
def test_same_seed_same_numbers_bit_for_bit(preset):
    actions = np.random.default_rng(7).uniform(-1, 1, (1000, 2))
    a = rollout(gym.make("DiffDrive-v0", scene="clutter", preset=preset), actions, seed=42)
    b = rollout(gym.make("DiffDrive-v0", scene="clutter", preset=preset), actions, seed=42)
    _assert_same(a, b)
    assert a["infos"][0]["robot"] == b["infos"][0]["robot"]
    c = rollout(gym.make("DiffDrive-v0", scene="clutter", preset=preset), actions, seed=43)
    assert not np.array_equal(a["poses"], c["poses"])


def _continue(env, actions):
    out = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, reward, info["pose"], info["wheel_speeds"], info["encoder_ticks"]))
    return out


@pytest.mark.parametrize("preset", ["default", "realistic"])
@pytest.mark.parametrize("copier", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
@pytest.mark.parametrize("against_wall", [False, True])
def test_copy_mid_episode_continues_identically(copier, against_wall, preset):
    env = gym.make("DiffDrive-v0", scene="empty" if against_wall else "clutter", preset=preset)
    options = {"start_pose": [2.3, 0.0, 0.0]} if against_wall else None
    env.reset(seed=3, options=options)
    rng = np.random.default_rng(0)
    first = [np.array([1.0, 1.0])] * 60 if against_wall else rng.uniform(-1, 1, (200, 2))
    for action in first:
        _, _, _, _, info = env.step(action)
    if against_wall:
        assert info["collision"], "the robot should be pressed against the wall"
    clone = copier(env)
    later = rng.uniform(-1, 1, (100, 2)) * (0.3 if against_wall else 1.0) + (
        0.7 if against_wall else 0.0
    )
    for (o1, r1, p1, w1, t1), (o2, r2, p2, w2, t2) in zip(
        _continue(env, later), _continue(clone, later)
    ):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        np.testing.assert_array_equal(p1, p2)
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(t1, t2)


def test_async_vector_env_with_spawn_runs():
    envs = gym.make_vec(
        "DiffDrive-v0",
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
        scene="empty",
    )
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 34)
        for _ in range(5):
            obs, reward, terminated, truncated, info = envs.step(np.full((2, 2), 0.5))
        assert obs.shape == (2, 34) and info["pose"].shape == (2, 3)
        assert (info["pose"][:, 0] > 0).all()  # both drove forward from the centre
    finally:
        envs.close()


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((2, 1)), 0.5, [[0.1, 0.2]]])
def test_wrong_action_shape_is_a_clear_error(action):
    env = gym.make("DiffDrive-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(action)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_is_a_clear_error(bad):
    env = gym.make("DiffDrive-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.1, bad]))


def test_out_of_range_actions_are_clipped():
    actions_big = [np.array([5.0, -7.0])] * 30
    actions_one = [np.array([1.0, -1.0])] * 30
    a = rollout(gym.make("DiffDrive-v0"), actions_big, seed=1)
    b = rollout(gym.make("DiffDrive-v0"), actions_one, seed=1)
    np.testing.assert_array_equal(a["poses"], b["poses"])
    np.testing.assert_array_equal(a["obs"], b["obs"])


def test_step_before_reset_is_a_clear_error():
    env = gym.make("DiffDrive-v0").unwrapped
    with pytest.raises(ResetNeeded, match="reset"):
        env.step(np.zeros(2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"frction": 0.5}, "unknown parameter 'frction'.*friction"),
        ({"sceen": "paper"}, r"unknown parameter 'sceen' \(did you mean 'scene'\?\)"),
        ({"pressett": "ideal"}, r"did you mean 'preset'\?\); allowed: .*preset, .*scene"),
        ({"friction": -1.0}, r"friction must be in \[0.01, .*\] or math.inf, got -1.0"),
        ({"friction": float("nan")}, "friction must be a number, got NaN"),
        ({"friction": "x"}, "friction must be a number, got 'x'"),
        ({"mass": 1000.0}, r"mass must be in \[0.5, 200.0\], got 1000.0"),
        ({"mass": 0.1}, r"mass must be in \[0.5, 200.0\]"),
        ({"wheel_inertia": 1e-7}, "inertia at the tyre.*must be 0.1 to 1.0 times mass"),
        ({"wheel_inertia": 2.4e-4}, "inertia at the tyre.*must be 0.1 to 1.0 times mass"),
        ({"wheel_inertia": 0.011}, "inertia at the tyre.*got 1.1 times"),  # too heavy
        ({"wheel_radius": 0.005}, r"wheel_radius must be in \[0.01, 0.5\]"),
        ({"track_width": 0.01}, r"track_width must be in \[0.02, 1.0\]"),
        ({"max_wheel_speed": 0.01}, r"max_wheel_speed must be in \[0.1, 1000.0\]"),
        ({"max_wheel_speed": 25.5}, "moves 0.01594 m in one physics step"),
        ({"motor_time_constant": 0.0}, "motor_time_constant must be in"),
        ({"motor_max_torque": 1e4}, "motor_max_torque must be in"),
        ({"max_wheel_speed": 101.0, "substeps": 40}, "top speed of 5.05 m/s; at most 5 m/s"),
        ({"max_wheel_speed": 90.0}, "raise substeps to at least 16"),
        ({"dt": 20.0, "substeps": 1000}, "1047 substeps would be needed, more than 1000: lower"),
        ({"track_width_error": 0.3}, r"track_width 0.2 x \(1 \+ track_width_error 0.3\) = 0.26"),
        ({"chassis_length": 5.0}, "chassis_length must be in"),
        ({"wheel_radius_error": (None, 0.0)}, "wheel_radius_error left must be a number"),
        ({"wheel_radius_error": "ab"}, "wheel_radius_error must be a pair"),
        ({"track_width_error": "x"}, "track_width_error must be a number"),
        ({"num_rays": 2.0}, "num_rays must be an int"),
        ({"wheel_radius_error": 0.1}, "wheel_radius_error must be a pair"),
        ({"num_rays": 0}, "num_rays"),
        ({"ticks_per_rev": 1.5}, "ticks_per_rev"),
        ({"dropout": 2.0}, r"dropout must be in \[0.0, 1.0\]"),
        ({"scene": "mars"}, "unknown scene 'mars'"),
        ({"preset": "fast"}, "unknown preset 'fast'"),
        ({"preset": ["x"]}, r"unknown preset \['x'\]"),
        ({"scene": ["x"]}, r"unknown scene \['x'\]"),
        ({"dt": 0.5}, "too coarse"),
        ({"min_range": 4.0}, "min_range"),
        ({"terminate_on_collision": "yes"}, "terminate_on_collision"),
    ],
)
def test_bad_construction_arguments_name_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("DiffDrive-v0", **kwargs)


def test_numpy_scalars_are_accepted_as_python_numbers():
    env = gym.make(
        "DiffDrive-v0",
        friction=np.float32(0.5),
        num_rays=np.int64(16),
        mass=np.int32(5),
        wheel_radius_error=np.array([0.01, -0.01]),
        terminate_on_collision=np.bool_(True),
    )
    robot = env.unwrapped.config.robot
    assert type(robot.friction) is float and robot.friction == 0.5
    assert type(env.unwrapped.config.sensor.num_rays) is int
    assert robot.wheel_radius_error == (0.01, -0.01)
    assert env.unwrapped.config.reward.terminate_on_collision is True
    assert env.observation_space.shape == (18,)


@pytest.mark.parametrize(
    "pose, match",
    [
        ([0.7, 0.8, 0.0], "into an obstacle"),  # the table in the paper scene
        ([2.95, 0.0, 0.0], "into an obstacle or a wall"),
        ([5.0, 0.0, 0.0], "outside the arena"),
        ([0.0, 0.0], "3 finite numbers"),
        ([0.0, np.nan, 0.0], "3 finite numbers"),
    ],
)
def test_bad_start_pose_is_a_clear_error(pose, match):
    env = gym.make("DiffDrive-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"start_pose": pose})


def test_unknown_reset_option_is_an_error():
    with pytest.raises(ValueError, match="unknown reset options"):
        gym.make("DiffDrive-v0").reset(seed=0, options={"start": [0, 0, 0]})


def test_start_pose_option_places_the_robot():
    env = gym.make("DiffDrive-v0", scene="empty")
    _, info = env.reset(seed=0, options={"start_pose": [1.0, -0.5, 2.0]})
    np.testing.assert_array_equal(info["pose"], [1.0, -0.5, 2.0])


@pytest.mark.parametrize(
    "options",
    [
        {"start_pose": [0.7, 0.8, 0.0]},  # inside the table
        {"start_pose": [9.0, 0.0, 0.0]},  # outside the arena
        {"start_pose": [0.0, 0.0]},  # wrong length
        {"start_pos": [0.0, 0.0, 0.0]},  # unknown option
    ],
    ids=["in-obstacle", "outside", "wrong-length", "unknown-option"],
)
def test_refused_reset_leaves_the_env_exactly_as_it_was(options):
    import copy
    import pickle

    env = gym.make("DiffDrive-v0", scene="paper")
    twin = gym.make("DiffDrive-v0", scene="paper")
    for e in (env, twin):
        e.reset(seed=3)
        for _ in range(20):
            e.step(np.array([0.6, 0.4]))
    with pytest.raises(ValueError, match="start_pose|reset options"):
        env.reset(seed=11, options=options)
    copied, unpickled = copy.deepcopy(env), pickle.loads(pickle.dumps(env))
    for _ in range(30):
        outs = [e.step(np.array([0.5, 0.7])) for e in (env, twin, copied, unpickled)]
        for out in outs[1:]:
            assert np.array_equal(out[0], outs[0][0])
            assert np.array_equal(out[4]["pose"], outs[0][4]["pose"])

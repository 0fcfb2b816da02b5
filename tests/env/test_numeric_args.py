"""The envs' numeric arguments go through deduction.checks: numpy scalars accepted as their
value, bools refused (issue 21); robot_seed refused where there is no fleet to draw from."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.config import make_config


@pytest.mark.parametrize(
    "name, value",
    [
        ("friction", 0.4),
        ("mass", 3),
        ("num_rays", 16),
        ("wheel_radius_error", (0.01, -0.01)),
        ("track_width_error", 0.02),
        ("floor_patches", 2),
        ("dt", 0.05),
    ],
)
def test_config_takes_numpy_scalars_and_refuses_bools(name, value):
    as_numpy = (
        tuple(np.float32(v) for v in value)
        if isinstance(value, tuple)
        else np.int64(value)
        if isinstance(value, int)
        else np.float32(value)
    )
    assert make_config(**{name: as_numpy}) == make_config(
        **{
            name: tuple(float(np.float32(v)) for v in value)
            if isinstance(value, tuple)
            else type(value)(as_numpy)
        }
    )
    bad = (True, 0.0) if isinstance(value, tuple) else True
    with pytest.raises(ValueError, match=f"{name}.* must be .*got True \\(bool\\)"):
        make_config(**{name: bad})


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"num_goals": True}, "num_goals must be an int in [1, 20], got True (bool)"),
        ({"num_goals": 3.0}, "num_goals must be an int in [1, 20], got 3.0 (float)"),
        ({"success_radius": True}, "success_radius must be a number [m], got True (bool)"),
        ({"arrival_tolerance": "0.2"}, "arrival_tolerance must be a number [m], got '0.2'"),
    ],
)
def test_nav_arguments_share_the_check(kwargs, words):
    with pytest.raises(ValueError) as caught:
        gym.make("DiffDriveNav-v0", **kwargs)
    assert words in str(caught.value)
    env = gym.make("DiffDriveNav-v0", num_goals=np.int64(3), success_radius=np.float32(0.3))
    assert len(env.reset(seed=0)[1]["goals"]) == 3


def test_batched_env_arguments_share_the_check():
    for kwargs, words in (
        ({"num_envs": True}, "num_envs must be an int >= 1, got True (bool)"),
        ({"num_envs": 2, "max_episode_steps": np.True_}, "max_episode_steps must be an int"),
    ):
        with pytest.raises(ValueError) as caught:
            gym.make_vec("DiffDrive-v0", vectorization_mode="vector_entry_point", **kwargs)
        assert words in str(caught.value)
    env = gym.make_vec(
        "DiffDrive-v0", num_envs=np.int64(2), vectorization_mode="vector_entry_point"
    )
    assert env.num_envs == 2 and type(env.num_envs) is int


@pytest.mark.parametrize("preset", ["default", "ideal"])
@pytest.mark.parametrize("env_id", diffdrive_env.ENV_IDS)
def test_robot_seed_without_a_fleet_is_refused(env_id, preset):
    """Issue 21: ``robot_seed`` was silently ignored by the presets without a fleet."""
    with pytest.raises(
        ValueError,
        match=r"robot_seed=3 picks a robot of the fleet, but this "
        r"config has none \(fleet=False\): use preset='realistic'",
    ):
        gym.make(env_id, preset=preset, robot_seed=3)
    with pytest.raises(ValueError, match="robot_seed"):
        gym.make_vec(
            "DiffDrive-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            preset=preset,
            robot_seed=3,
        )
    # with a fleet it picks the robot: the same one at every reset, another for another seed
    kept = gym.make(env_id, preset=preset, fleet=True, robot_seed=3)
    first = kept.reset(seed=0)[1]["robot"]["track_width_error"]
    assert kept.reset(seed=1)[1]["robot"]["track_width_error"] == first
    other = gym.make(env_id, preset="realistic", robot_seed=4).reset(seed=0)[1]["robot"]
    assert other["track_width_error"] != first


@pytest.mark.parametrize(
    "kwargs, words",
    [
        # beyond these the sweep's arithmetic overflows (an inf angle mid-episode) or vanishes
        ({"sensor_kind": "swept", "servo_rate": 1e308}, "servo_rate must be in [0.001, 1000.0]"),
        ({"sensor_kind": "swept", "servo_rate": 1e-320}, "servo_rate must be in [0.001, 1000.0]"),
        # an inf wheel speed in info, NaN odometry and observations
        ({"encoder_noise_std": 1e308}, "encoder_noise_std must be in [0.0, 1000.0]"),
        # an inf reward within a few hundred steps
        ({"jerk_penalty": 1e308}, "jerk_penalty must be in [0.0, 1000000.0]"),
        ({"progress_weight": 1e7}, "progress_weight must be in [0.0, 1000000.0]"),
        # a control period so short that the robot never moves
        ({"dt": 1e-320}, "dt must be in [0.001, 20.0]"),
    ],
)
def test_values_the_model_would_turn_into_inf_or_nan_are_refused(kwargs, words):
    for env_id in ("DiffDrive-v0", "DiffDriveNav-v0"):
        with pytest.raises(ValueError) as caught:
            gym.make(env_id, **kwargs)
        assert words in str(caught.value)
    at_the_ends = {name: value for name, value in kwargs.items() if name == "sensor_kind"}
    for name in kwargs.keys() - {"sensor_kind"}:
        low, high = {
            "servo_rate": (1e-3, 1e3),
            "encoder_noise_std": (0.0, 1e3),
            "dt": (1e-3, 0.07),  # longer at the default substeps: the travel limit
        }.get(name, (0.0, 1e6))
        for value in (low, high):  # the ends run, and stay finite
            env = gym.make("DiffDrive-v0", **at_the_ends, **{name: value})
            obs, _ = env.reset(seed=0)
            for _ in range(40):
                obs, reward, *_, info = env.step([1.0, -1.0])
            assert np.isfinite(obs).all() and np.isfinite(reward)
            assert np.isfinite(info["wheel_speeds"]).all()


def test_nav_rewards_and_string_options_are_checked():
    with pytest.raises(ValueError, match=r"hit_reward must be >= 0 and at most 1e\+06"):
        gym.make("DiffDriveNav-v0", hit_reward=1e308)
    # an array holding the name is not the name (``in`` a tuple would compare elementwise)
    for name, value in (
        ("goal_frame", "true"),
        ("progress_distance", "geodesic"),
        ("odometry_method", "exact"),
    ):
        with pytest.raises(ValueError, match=f"unknown {name}"):
            gym.make("DiffDriveNav-v0", **{name: np.array([value])})
        gym.make("DiffDriveNav-v0", **{name: value})

"""Every option of every id is read or refused: none is accepted and silently ignored."""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.scripted import GoToGoal
from diffdrive_env.config import FAN_FIELDS, FIELD_GROUP, SWEPT_FIELDS

# A valid value other than the default for every config field (presets noted where needed).
CHANGED = {
    "mass": 6.0,
    "chassis_length": 0.4,
    "chassis_width": 0.3,
    "wheel_radius": 0.06,
    "track_width": 0.22,
    "wheel_radius_error": (0.02, -0.01),
    "track_width_error": 0.03,
    "friction": 0.3,
    "drive_load_fraction": 0.5,
    "wheel_inertia": 4e-3,
    "motor_max_torque": 0.5,
    "motor_time_constant": 0.3,
    "max_wheel_speed": 12.0,
    "motor_gain_error": (0.05, -0.05),
    "command_delay": 2,
    "ticks_per_rev": 100,
    "encoder_noise_std": 0.2,
    "num_rays": 16,
    "field_of_view": math.pi / 2,
    "min_range": 0.15,
    "max_range": 2.0,
    "range_noise_std": 0.05,
    "dropout": 0.2,
    # the Pioneer-like uneven ring: 32 headings spanning the default field of view
    "ray_angles": tuple(
        np.concatenate(
            [np.linspace(-math.pi / 2, -0.2, 8), np.linspace(-0.15, math.pi / 2, 24)]
        ).tolist()
    ),
    "sensor_kind": "swept",
    "servo_span": math.radians(90.0),
    "servo_rate": math.radians(300.0),
    "beam_angle": math.radians(20.0),
    "num_bins": 10,
    "dt": 0.04,
    "substeps": 6,
    "traction_model": "pivot",
    "progress_weight": 3.0,
    "collision_penalty": 4.0,
    "spin_penalty": 0.7,
    "jerk_penalty": 0.6,
    "terminate_on_collision": True,
    "floor_patches": 3,
    "fleet": True,
    "robot_seed": 12,
    "command_delay_range": (1, 3),  # on the realistic preset (0-2): seed 4 draws 2 instead of 1
}
NAV_OPTIONS = {
    "goal_frame": "true",
    "num_goals": 3,
    "arrival_tolerance": 0.4,
    "success_radius": 0.1,
    "odometry_method": "paper",
    "hit_reward": 3.0,
    "time_penalty": 0.5,
    "progress_distance": "geodesic",
    "drift_penalty": 5.0,
}
NOT_READ = {"DiffDriveNav-v0": {"spin_penalty", "jerk_penalty"}}
# Fields read only on top of another setting: compared with a rollout of that setting alone.
BASE = {"robot_seed": {"preset": "realistic"}, "command_delay_range": {"preset": "realistic"}}
BASE.update({name: {"sensor_kind": "swept"} for name in SWEPT_FIELDS})


def test_every_config_field_has_a_changed_value():
    assert set(CHANGED) == set(FIELD_GROUP)


@functools.cache
def _default_rollout(env_id: str, steps: int, base: tuple) -> list:
    return _rollout(env_id, steps, **dict(base))


def _rollout(env_id: str, steps: int, **kwargs) -> list:
    env = gym.make(env_id, scene="empty", **kwargs)
    obs, info = env.reset(seed=4)
    rows = [(obs.tobytes(), repr(sorted(info.items())))]
    pilot = GoToGoal()
    for t in range(steps):
        if t < 88:  # straight into the east wall (a few contacts), then on
            action = np.array([0.9, 0.9])
        elif env_id == "DiffDriveNav-v0":
            action = pilot.predict(obs)[0]  # to the goals (arrivals)
        else:
            action = np.array([0.2, 0.8])
        obs, reward, term, trunc, info = env.step(action)
        rows.append((obs.tobytes(), reward, term, trunc, repr(sorted(info.items()))))
        if term or trunc:
            break
    return rows


@pytest.mark.parametrize("env_id", ["DiffDrive-v0", "DiffDriveNav-v0"])
@pytest.mark.parametrize("name", sorted(CHANGED) + sorted(NAV_OPTIONS))
def test_an_accepted_option_changes_the_rollout(env_id, name):
    """Each option either changes what a fixed driver sees and earns, or is refused by name."""
    if name in NAV_OPTIONS and env_id != "DiffDriveNav-v0":
        with pytest.raises(ValueError, match=name):
            gym.make(env_id, **{name: NAV_OPTIONS[name]})
        return
    value = NAV_OPTIONS[name] if name in NAV_OPTIONS else CHANGED[name]
    if name in NOT_READ.get(env_id, ()):
        with pytest.raises(ValueError, match=f"{name}: not used by {env_id}"):
            gym.make(env_id, **{name: value})
        return
    steps = 800 if env_id == "DiffDriveNav-v0" else 200
    base = BASE.get(name, {})
    default = _default_rollout(env_id, steps, tuple(sorted(base.items())))
    changed = _rollout(env_id, steps, **{**base, name: value})
    assert changed != default, f"{env_id}: {name}={value!r} was accepted and changed nothing"


@pytest.mark.parametrize("env_id", ["DiffDrive-DaNI-v0", "DiffDriveNav-DaNI-v0"])
@pytest.mark.parametrize("name", FAN_FIELDS)
def test_the_dani_ids_refuse_what_their_swept_ranger_does_not_read(env_id, name):
    with pytest.raises(ValueError, match=f"{name}: not read by the swept range sensor"):
        gym.make(env_id, **{name: CHANGED[name]})


def test_nav_terminates_on_a_collision_when_asked():
    for terminate in (False, True):
        env = gym.make(
            "DiffDriveNav-v0", scene="empty", terminate_on_collision=terminate, num_goals=1
        )
        env.reset(seed=0, options={"start_pose": [2.0, 0.0, 0.0]})  # facing the east wall
        for _ in range(200):
            _, reward, term, trunc, info = env.step(np.array([1.0, 1.0]))
            if info["collision"] or term:
                break
        assert info["collision"]
        assert term == terminate
        assert info["rewards"]["collision"] == -1.0


def _navigator_terms(steps: int, seed: int, **kwargs) -> tuple[list[dict], dict]:
    """GoToGoal on DiffDriveNav-v0 made with ``kwargs``: each step's reward terms (checked to
    sum to the reward) and the last info."""
    env = gym.make("DiffDriveNav-v0", **kwargs)
    pilot = GoToGoal()
    obs, _ = env.reset(seed=seed)
    terms = []
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(pilot.predict(obs)[0])
        terms.append(dict(info["rewards"]))
        assert reward == pytest.approx(sum(info["rewards"].values()), abs=1e-12)
        if term or trunc:
            break
    return terms, info


def test_nav_reward_weights_are_read():
    """progress, hit and time terms scale with their options; the sum is their sum."""
    runs = {}
    for weights in ({}, {"progress_weight": 2.0, "hit_reward": 4.0, "time_penalty": 0.02}):
        runs[bool(weights)], _ = _navigator_terms(800, 1, scene="empty", num_goals=2, **weights)
    a, b = runs[False], runs[True]
    assert len(a) == len(b)  # the weights change rewards, not the driving
    assert sum(t["hit"] > 0 for t in a) >= 1
    for ta, tb in zip(a, b):
        assert tb["progress"] == pytest.approx(ta["progress"] / 10.0 * 2.0, rel=1e-12, abs=1e-15)
        assert tb["hit"] == ta["hit"] / 10.0 * 4.0
        assert (ta["time"], tb["time"]) == (-0.01, -0.02)


def test_the_drift_term_charges_the_growth_of_the_odometrys_error():
    """0 by default; with drift_penalty it sums over an episode to -drift_penalty x the
    odometry's position error at its end (it charges each period's growth), and the driving and
    every other term are unchanged."""
    runs = {}
    for penalty in (0.0, 5.0):
        terms, info = _navigator_terms(400, 3, preset="realistic", drift_penalty=penalty)
        runs[penalty] = terms, math.dist(info["odometry_pose"][:2], info["pose"][:2])
    (plain, error), (charged, error_c) = runs[0.0], runs[5.0]
    assert error == error_c > 0.01  # the same drive, which drifted
    assert all(t["drift"] == 0.0 for t in plain)
    assert sum(t["drift"] for t in charged) == pytest.approx(-5.0 * error, rel=1e-9)
    for a, b in zip(plain, charged):
        assert {k: v for k, v in a.items() if k != "drift"} == {
            k: v for k, v in b.items() if k != "drift"
        }
    with pytest.raises(ValueError, match="drift_penalty must be >= 0"):
        gym.make("DiffDriveNav-v0", drift_penalty=-1.0)

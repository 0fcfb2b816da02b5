"""The dynamic model: odometry fidelity, slip, walls, systematic errors, robustness."""

import math

import gymnasium as gym
import numpy as np
import pytest

from deduction import deduce
from diffdrive_env.config import GRAVITY
from tests.helpers import path_length, rollout
from tests.sim.test_stability import with_mass


@pytest.mark.parametrize(
    "overrides, bound",
    # the design notes: 0.004 % and, at 200 kg (wheels in the default's proportion), 0.03 %
    [({}, 0.00004), (with_mass(200.0), 0.0003)],
    ids=["default-mass", "200kg"],
)
def test_ideal_preset_true_pose_matches_exact_odometry_of_measured_speeds(overrides, bound):
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", **overrides)
    run = rollout(env, [np.array([0.5, 0.6])] * 1000, options={"start_pose": [0.0, -1.5, 0.0]})
    robot = env.unwrapped.robot
    poses = run["poses"]
    deduced = deduce(
        run["wheel_speeds"], 0.05, robot.wheel_radius, robot.track_width, "exact", poses[0]
    )
    dist = path_length(poses)
    assert dist[-1] > 20.0  # circles of radius 1.1 m, about three laps
    err = np.linalg.norm(deduced[:, :2] - poses[:, :2], axis=1)
    assert (err[1:] / dist[1:]).max() < bound  # of the distance, at every step


def test_ideal_straight_command_drives_straight():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal")
    run = rollout(env, [np.array([0.8, 0.8])] * 100, options={"start_pose": [-2.5, 0.0, 0.0]})
    heading = run["poses"][:, 2]
    assert np.degrees(np.abs(heading).max()) < 0.1
    assert run["poses"][-1, 0] > 0.5  # drove about 3 m


def test_default_preset_slips_on_reversal_and_respects_friction():
    env = gym.make("DiffDrive-v0", scene="empty")
    env.reset(seed=0, options={"start_pose": [-2.0, 0.0, 0.0]})
    world = env.unwrapped.world
    robot = world.robot
    cfg = robot.cfg
    h = world.substep_dt
    speed = cfg.max_wheel_speed
    velocities = []
    for _ in range(40 * 4):  # 2 s full forward, substep by substep
        robot.drive(speed, speed, h, 1)
        velocities.append(robot.chassis.velocity.x)
    angle0 = (robot.angle_l + robot.angle_r) / 2
    x0 = robot.chassis.position.x
    ground = 0.0
    for _ in range(40 * 4):  # 2 s full reverse
        x_before = robot.chassis.position.x
        robot.drive(-speed, -speed, h, 1)
        ground += robot.chassis.position.x - x_before
        velocities.append(robot.chassis.velocity.x)
    wheel_travel = ((robot.angle_l + robot.angle_r) / 2 - angle0) * cfg.wheel_radius
    assert ground == pytest.approx(robot.chassis.position.x - x0)
    assert abs(wheel_travel - ground) >= 0.03  # the wheels slip over the reversal
    accel = np.abs(np.diff(velocities)) / h
    peak = cfg.friction * cfg.drive_load_fraction * GRAVITY  # mu N / m, N = 80 % of the weight
    assert accel.max() <= 1.001 * peak
    assert accel.max() > 0.95 * peak  # traction, not the motors, limits it


def test_pinned_against_a_wall_stays_out_and_wheels_keep_turning():
    env = gym.make("DiffDrive-v0", scene="empty")
    obs, info = env.reset(seed=0, options={"start_pose": [1.5, 0.3, 0.2]})
    world = env.unwrapped.world
    robot = world.robot
    half_l, half_w = robot.cfg.chassis_length / 2, robot.cfg.chassis_width / 2
    x0, y0, x1, y1 = env.unwrapped.arena_bounds
    ticks0 = info["encoder_ticks"].copy()
    poses = [info["pose"]]
    collisions = 0
    for _ in range(400):  # 20 s at full speed
        obs, _, _, _, info = env.step(np.array([1.0, 1.0]))
        x, y, th = info["pose"]
        poses.append(info["pose"])
        collisions += info["collision"]
        c, s = math.cos(th), math.sin(th)
        for bx, by in [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]:
            cx, cy = x + bx * c - by * s, y + bx * s + by * c
            assert x0 - 0.01 <= cx <= x1 + 0.01 and y0 - 0.01 <= cy <= y1 + 0.01
    assert collisions > 300
    assert obs[16] == pytest.approx(0.02 / 3.0, abs=0.01)  # the front ray reads the wall
    ticks = info["encoder_ticks"] - ticks0
    ticks_per_rev = env.unwrapped.config.encoder.ticks_per_rev
    wheel_travel = ticks.mean() / ticks_per_rev * 2 * math.pi * robot.wheel_radius
    assert wheel_travel >= 5 * path_length(np.array(poses))[-1]
    assert np.all(info["wheel_speeds"] > 5.0)  # still turning at the end


def test_wheel_radius_error_curves_a_straight_command_as_kinematics_predict():
    env = gym.make("DiffDrive-v0", scene="empty", wheel_radius_error=(0.02, -0.02))
    run = rollout(env, [np.array([0.5, 0.5])] * 100, options={"start_pose": [-2.5, 0.0, 0.0]})
    robot = env.unwrapped.robot
    ws = run["wheel_speeds"]
    predicted = np.sum((ws[:, 1] * robot.radius_r - ws[:, 0] * robot.radius_l) / robot.actual_track)
    predicted *= 0.05
    turned = run["poses"][-1, 2] - run["poses"][0, 2]
    assert turned < -0.2  # to the right
    assert turned == pytest.approx(predicted, rel=0.1)


def test_track_width_error_changes_the_turn_rate():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", track_width_error=0.1)
    run = rollout(env, [np.array([-0.3, 0.3])] * 20)
    robot = env.unwrapped.robot
    ws = run["wheel_speeds"]
    wheel_diff = np.sum(ws[:, 1] - ws[:, 0]) * robot.wheel_radius * 0.05
    turned = run["poses"][-1, 2] - run["poses"][0, 2]
    assert turned == pytest.approx(wheel_diff / (0.2 * 1.1), rel=1e-3)  # the actual track
    assert wheel_diff / 0.2 == pytest.approx(1.1 * turned, rel=1e-3)  # nominal: 10 % too much


def test_spin_in_place_keeps_position():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal")
    run = rollout(env, [np.array([-0.5, 0.5])] * 100)
    assert np.abs(run["poses"][:, :2]).max() < 1e-6


def test_collision_flag_and_penalty():
    env = gym.make("DiffDrive-v0", scene="empty")
    run = rollout(env, [np.array([1.0, 1.0])] * 100, options={"start_pose": [2.0, 0.0, 0.0]})
    flags = [i["collision"] for i in run["infos"][1:]]
    first = flags.index(True)
    assert not any(flags[:first]) and all(flags[first:])
    assert run["infos"][first + 1]["rewards"]["collision"] == -1.0
    assert run["infos"][first]["rewards"]["progress"] > 0


def test_terminate_on_collision():
    env = gym.make("DiffDrive-v0", scene="empty", terminate_on_collision=True)
    run = rollout(env, [np.array([1.0, 1.0])] * 100, options={"start_pose": [2.0, 0.0, 0.0]})
    assert run["infos"][-1]["collision"] and len(run["infos"]) < 50


def test_random_full_scale_actions_stay_finite_and_inside():
    env = gym.make("DiffDrive-v0", scene="clutter", max_episode_steps=20_000)
    env.reset(seed=5)
    x0, y0, x1, y1 = env.unwrapped.arena_bounds
    rng = np.random.default_rng(5)
    for action in rng.choice([-1.0, 1.0], size=(20_000, 2)):
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(obs).all() and math.isfinite(reward)
        x, y, _ = info["pose"]
        assert x0 < x < x1 and y0 < y < y1
    assert np.isfinite(info["wheel_speeds"]).all()


def test_zero_command_brakes_actively_from_top_speed_in_about_9_cm():
    env = gym.make("DiffDrive-v0", scene="empty")
    run = rollout(env, [[1.0, 1.0]] * 60 + [[0.0, 0.0]] * 40, options={"start_pose": [-2.5, 0, 0]})
    x = run["poses"][:, 0]
    assert np.diff(x[50:61]) / 0.05 == pytest.approx(0.785, abs=0.002)  # at top speed
    assert x[-1] - x[60] == pytest.approx(0.09, abs=0.005)
    assert abs(x[-1] - x[-2]) < 1e-9  # stopped, and held by the motors


def test_skidding_turn_settles_on_a_smaller_circle_at_the_commanded_yaw_rate():
    # mu = 0.1 gives 0.78 m/s^2 of grip; the commanded arc (radius 0.15 m at 3.14 rad/s) needs 1.5.
    env = gym.make("DiffDrive-v0", scene="empty", friction=0.1, ticks_per_rev=0)
    run = rollout(env, [[0.2, 1.0]] * 400, options={"start_pose": [0.0, -0.5, 0.0]})
    poses = run["poses"][200:]  # settled
    a = np.c_[2 * poses[:, :2], np.ones(len(poses))]
    cx, cy, c = np.linalg.lstsq(a, (poses[:, :2] ** 2).sum(axis=1), rcond=None)[0]
    radius = math.sqrt(c + cx * cx + cy * cy)
    yaw_rate = np.diff(np.unwrap(poses[:, 2])).mean() / 0.05
    assert radius == pytest.approx(0.08, abs=0.005)  # commanded: 0.15 m
    assert yaw_rate == pytest.approx(3.13, abs=0.01)  # commanded: 3.14 rad/s

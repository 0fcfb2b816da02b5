"""DiffDriveNav-v0: goals by the robot's own odometry, arrivals judged by the truth."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

from baselines.scripted import GoToGoal
from deduction import deduce


def _goal_in_frame(goal, pose):
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([dx * c + dy * s, -dx * s + dy * c])


def _drive(env, controller, seed, steps=1500, teleport_at=None):
    obs, info = env.reset(seed=seed)
    controller.reset(seed)
    infos, observations = [info], [obs]
    for k in range(steps):
        if teleport_at == k:  # move the robot behind its own back
            chassis = env.unwrapped.robot.chassis
            chassis.position = chassis.position + (0.3, -0.2)
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        observations.append(obs)
        if terminated or truncated:
            break
    return infos, np.array(observations)


@pytest.mark.parametrize("teleport", [False, True])
def test_goal_observation_is_the_goal_in_the_frame_of_independently_deduced_odometry(teleport):
    env = gym.make("DiffDriveNav-v0", scene="empty", preset="realistic")
    infos, observations = _drive(
        env, GoToGoal(), seed=2, steps=400, teleport_at=150 if teleport else None
    )
    robot = env.unwrapped.robot
    speeds = np.array([i["wheel_speeds"] for i in infos[1:]])
    deduced = deduce(
        speeds,
        0.05,
        robot.wheel_radius,
        robot.track_width,
        env.unwrapped.odometry_method,
        infos[0]["pose"],
    )
    for k, info in enumerate(infos):
        np.testing.assert_allclose(info["odometry_pose"][:2], deduced[k, :2], atol=1e-9)
        if info["goal_index"] < 5:
            expected = _goal_in_frame(info["goal"], deduced[k])
            np.testing.assert_allclose(info["goal_relative"], expected, atol=1e-9)
            np.testing.assert_allclose(observations[k][-2:], expected / 6.0, atol=1e-6)
    if teleport:  # the truth jumped, the odometry did not
        jump = infos[151]["pose"][:2] - infos[150]["pose"][:2]
        assert np.linalg.norm(jump) > 0.3
        assert (
            np.linalg.norm(infos[151]["odometry_pose"][:2] - infos[150]["odometry_pose"][:2]) < 0.05
        )


def test_oracle_frame_uses_the_true_pose():
    env = gym.make("DiffDriveNav-v0", scene="clutter", goal_frame="true", preset="realistic")
    infos, _ = _drive(env, GoToGoal(), seed=1, steps=300)
    for info in infos:
        if info["goal_index"] < 5:
            np.testing.assert_allclose(
                info["goal_relative"], _goal_in_frame(info["goal"], info["pose"]), atol=1e-9
            )


def _hits(frame, preset, scene, seeds):
    env = gym.make("DiffDriveNav-v0", scene=scene, goal_frame=frame, preset=preset)
    return sum(_drive(env, GoToGoal(), seed)[0][-1]["goals_hit"] for seed in seeds)


def test_scripted_navigator_hits_most_goals_with_the_oracle():
    hits = sum(_hits("true", "default", scene, range(8)) for scene in ("paper", "clutter"))
    assert hits / (2 * 8 * 5) >= 0.8


def test_odometry_costs_hits_on_realistic_robots():
    seeds = range(8)
    oracle = _hits("true", "realistic", "paper", seeds)
    odometry = _hits("odometry", "realistic", "paper", seeds)
    assert oracle - odometry >= 0.15 * len(seeds) * 5  # the odometry gap, README: about 40 %


def test_arrivals_are_judged_by_the_true_distance():
    env = gym.make("DiffDriveNav-v0", scene="paper", preset="realistic")
    infos, _ = _drive(env, GoToGoal(), seed=3)
    arrivals = [i["arrival"] for i in infos if "arrival" in i]
    assert arrivals and [a["goal"] for a in arrivals] == list(range(len(arrivals)))
    for a, info in zip(arrivals, [i for i in infos if "arrival" in i]):
        assert a["hit"] == (a["miss_m"] < 0.3)
        assert info["rewards"]["hit"] == (10.0 if a["hit"] else 0.0)
    assert infos[-1]["goals_hit"] == sum(a["hit"] for a in arrivals)


class _Constant:
    def __init__(self, action):
        self.action = np.array(action, dtype=np.float32)

    def reset(self, seed=None):
        pass

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.action, state


def test_spinning_wheels_against_a_wall_earns_no_more_than_standing_still():
    env = gym.make("DiffDriveNav-v0", scene="empty")
    totals = {}
    for name, action in (("cheat", [1.0, 1.0]), ("still", [0.0, 0.0])):
        obs, info = env.reset(seed=0, options={"start_pose": [2.84, 0.0, 0.0]})
        total, moved = 0.0, 0.0
        for _ in range(400):
            obs, reward, terminated, truncated, info = env.step(np.array(action))
            total += reward
        totals[name] = total
        moved = np.linalg.norm(info["odometry_pose"][:2] - np.array([2.84, 0.0]))
        if name == "cheat":
            assert moved > 1.0  # its odometry believes it travelled metres
    assert totals["cheat"] <= totals["still"]


def test_copy_and_pickle_mid_episode_continue_identically():
    env = gym.make("DiffDriveNav-v0", scene="clutter", preset="realistic")
    controller = GoToGoal()
    obs, _ = env.reset(seed=5)
    for _ in range(120):
        obs, *_ = env.step(controller.predict(obs)[0])
    for clone in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        a, b = env.unwrapped, clone.unwrapped
        assert a.goals.tolist() == b.goals.tolist() and a.odometry_pose == b.odometry_pose
    twin = copy.deepcopy(env)
    for _ in range(50):
        action = np.array([0.6, 0.4])
        o1, r1, *_, i1 = env.step(action)
        o2, r2, *_, i2 = twin.step(action)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and i1["goal_index"] == i2["goal_index"]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"goal_frame": "map"}, "unknown goal_frame 'map'"),
        ({"num_goals": 0}, r"num_goals must be an int in \[1, 20\]"),
        ({"num_goals": 2.5}, "num_goals must be an int"),
        ({"arrival_tolerance": 0.0}, r"arrival_tolerance must be in \(0, 2\]"),
        ({"success_radius": "far"}, "success_radius must be a number"),
        ({"odometry_method": "kalman"}, "unknown odometry_method 'kalman'"),
        ({"frction": 0.4}, "unknown parameter 'frction'"),
        ({"num_goal": 3}, r"unknown parameter 'num_goal' \(did you mean 'num_goals'\?\)"),
    ],
)
def test_bad_nav_arguments_name_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("DiffDriveNav-v0", **kwargs)


def test_same_seed_same_navigation_bit_for_bit():
    runs = []
    for _ in range(2):
        env = gym.make("DiffDriveNav-v0", scene="clutter", preset="realistic")
        infos, observations = _drive(env, GoToGoal(), seed=9, steps=300)
        runs.append((observations, [i["odometry_pose"] for i in infos], infos[0]["goals"]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(np.array(runs[0][1]), np.array(runs[1][1]))
    np.testing.assert_array_equal(runs[0][2], runs[1][2])

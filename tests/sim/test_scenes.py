"""Scenes: fixed room, walls only, and random clutter that never blocks the start."""

import gymnasium as gym
import numpy as np
import pytest

from diffdrive_env.sim.scenes import free_space_grid, reachable


def test_paper_scene_is_fixed():
    a = gym.make("DiffDrive-v0").unwrapped
    b = gym.make("DiffDrive-v0").unwrapped
    a.reset(seed=0)
    b.reset(seed=99)
    assert len(a.scene.obstacles) == 9
    for pa, pb in zip(a.scene.obstacles, b.scene.obstacles):
        np.testing.assert_array_equal(pa, pb)
    assert a.robot.pose == b.robot.pose


def test_empty_scene_has_walls_only():
    env = gym.make("DiffDrive-v0", scene="empty").unwrapped
    env.reset(seed=0)
    assert env.scene.obstacles == ()


@pytest.mark.parametrize("seed", range(12))
def test_clutter_start_is_free_and_connected_to_open_space(seed):
    env = gym.make("DiffDrive-v0", scene="clutter").unwrapped
    _, info = env.reset(seed=seed)
    world = env.world
    assert not world.space.shape_query(world.robot.shape)
    radius = world.robot.bounding_radius
    centres, free = free_space_grid(env.scene.obstacles, radius)
    res = centres[0, 1, 0] - centres[0, 0, 0]
    x, y, _ = info["pose"]
    cell = (int((y + 3.0) / res), int((x + 3.0) / res))
    assert reachable(free, cell).sum() >= 0.5 * free.sum()
    assert 8 <= len(env.scene.obstacles) <= 14


def test_clutter_layout_comes_from_the_seed():
    env = gym.make("DiffDrive-v0", scene="clutter").unwrapped
    env.reset(seed=1)
    first = [p.copy() for p in env.scene.obstacles]
    env.reset(seed=2)
    assert len(first) != len(env.scene.obstacles) or not all(
        np.array_equal(a, b) for a, b in zip(first, env.scene.obstacles)
    )
    env.reset(seed=1)
    for a, b in zip(first, env.scene.obstacles):
        np.testing.assert_array_equal(a, b)

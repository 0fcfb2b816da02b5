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


def _random_polygons(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    from diffdrive_env.sim.scenes import box, regular_polygon

    polys = []
    for _ in range(count):
        cx, cy = rng.uniform(-3, 3, 2)
        if rng.random() < 0.6:
            polys.append(box(cx, cy, *rng.uniform(0.2, 0.7, 2), float(rng.uniform(0, np.pi))))
        else:
            polys.append(regular_polygon(cx, cy, float(rng.uniform(0.1, 0.35))))
    return polys


def test_the_compiled_polygon_distance_is_numpys_to_the_bit():
    """The distances clutter draws are accepted by and the free-space grid is made of: the
    compiled loop against the numpy reference, points inside, outside and on the vertices."""
    from diffdrive_env.sim.scenes import _distance_to_polygon, distance_to_polygon_numpy

    rng = np.random.default_rng(0)
    for poly in _random_polygons(rng, 400):
        points = rng.uniform(-3.2, 3.2, (50, 2))
        points[:3] = poly[:3]
        points[3] = poly.mean(axis=0)
        got, want = _distance_to_polygon(points, poly), distance_to_polygon_numpy(points, poly)
        np.testing.assert_array_equal(got, want)
        assert got[3] == 0.0 and (got[:3] == 0.0).all()


def test_the_free_space_grid_is_the_numpy_grid():
    from diffdrive_env.sim.scenes import ARENA_BOUNDS, distance_to_polygon_numpy

    rng = np.random.default_rng(1)
    for _ in range(5):
        obstacles = tuple(_random_polygons(rng, 12))
        clearance = float(rng.uniform(0.1, 0.6))
        centres, free = free_space_grid(obstacles, clearance)
        flat = centres.reshape(-1, 2)
        x0, y0, x1, y1 = ARENA_BOUNDS
        want = (
            (flat[:, 0] - x0 >= clearance)
            & (x1 - flat[:, 0] >= clearance)
            & (flat[:, 1] - y0 >= clearance)
            & (y1 - flat[:, 1] >= clearance)
        )
        for poly in obstacles:
            want &= distance_to_polygon_numpy(flat, poly) >= clearance
        np.testing.assert_array_equal(free.reshape(-1), want)
        assert 0 < free.sum() < free.size

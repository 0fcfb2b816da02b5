"""The grid's shortest-path distance (the nav reward's geodesic progress) against the exact
shortest paths of ``baselines.geodesic`` (an independent construction: a visibility graph of the
grown obstacles), and its behaviour at obstacles and unreachable cells."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.geodesic import free_space
from baselines.scripted import GoToGoal
from diffdrive_env.sim.distance_field import DistanceField
from diffdrive_env.sim.scenes import box, clutter_scene, paper_scene

CLEARANCE = 0.13  # [m] half the default chassis width, as the nav task uses


def _random_free(exact, rng, count, far_from=None):
    points = []
    while len(points) < count:
        p = rng.uniform(-2.8, 2.8, 2)
        if exact.is_free(p[None])[0] and (far_from is None or np.hypot(*(p - far_from)) > 0.05):
            points.append(p)
    return points


@pytest.mark.parametrize("scene", ["empty", "paper", "clutter"])
def test_the_field_is_the_exact_shortest_path_to_a_few_percent(scene):
    obstacles = {
        "empty": (),
        "paper": paper_scene().obstacles,
        "clutter": clutter_scene(np.random.default_rng(3), 0.198).obstacles,
    }[scene]
    field, exact = DistanceField(obstacles, CLEARANCE), free_space(obstacles, CLEARANCE)
    rng = np.random.default_rng(0)
    ratios = []
    for goal in _random_free(exact, rng, 3):
        grid = field.to(goal)
        for p in _random_free(exact, rng, 150, far_from=goal):
            d = exact.distance(p, goal)
            if math.isinf(d):  # a pocket no path reaches (behind paper's armchair): none here
                assert math.isnan(field.at(grid, *p)), (p, goal)
            else:
                ratios.append(field.at(grid, *p) / d)
    # 16 neighbours: at most ~2.7 % longer in open space; near obstacles the cells' centres
    # (a cell is free when its centre is) and the interpolation add a few percent either way
    # (measured: 0.98 to 1.06)
    assert 0.95 < min(ratios) and max(ratios) < 1.1, (min(ratios), max(ratios))
    assert 1.0 <= np.median(ratios) < 1.025


def test_the_field_goes_around_a_wall_never_through_it():
    wall = (box(0.0, 0.0, 0.1, 4.0),)  # x in [-0.05, 0.05], y in [-2, 2]
    field, exact = DistanceField(wall, CLEARANCE), free_space(wall, CLEARANCE)
    grid = field.to((-1.0, 0.0))
    behind = field.at(grid, 1.0, 0.0)
    assert behind == pytest.approx(exact.distance((1.0, 0.0), (-1.0, 0.0)), rel=0.07)
    assert behind > 4.5  # straight through it would be 2 m
    # nor through its margin: just behind the wall, where the robot's centre can be pushed
    for x in (0.17, 0.2, 0.3):
        assert field.at(grid, x, 0.0) > 4.5, x
    # into the margin the field rises by a cell from the free space beside it, and stops: deep
    # inside the wall it has no value, so no path runs through
    assert field.at(grid, -0.17, 0.0) > field.at(grid, -0.3, 0.0)
    assert math.isnan(field.at(grid, 0.0, 0.0))


def test_cells_near_the_goal_are_straight_line_and_unreachable_ones_are_inf():
    field = DistanceField((), CLEARANCE)
    goal = (0.33, -0.71)
    grid = field.to(goal, clear_radius=0.4)
    for x, y in ((0.5, -0.5), (0.1, -0.9), (0.33, -0.41)):
        assert field.at(grid, x, y) == pytest.approx(math.hypot(x - goal[0], y - goal[1]), 1e-2)
    # a pocket boxed in by four walls: the goal outside cannot reach it
    pocket = (box(1.5, 2.0, 1.0, 0.1), box(1.5, 1.0, 1.0, 0.1), box(1.0, 1.5, 0.1, 1.0),
              box(2.0, 1.5, 0.1, 1.0))  # fmt: skip
    walled = DistanceField(pocket, CLEARANCE)
    grid = walled.to((-1.0, -1.0))
    assert math.isnan(walled.at(grid, 1.5, 1.5))
    assert math.isfinite(walled.at(grid, 0.0, 0.0))


def _progress_legs(progress_distance: str, scene: str, seed: int) -> tuple[list, list, dict]:
    """GoToGoal's progress reward summed per leg, the true pose at each leg's end, and the
    reset info."""
    env = gym.make("DiffDriveNav-v0", scene=scene, progress_distance=progress_distance)
    obs, start = env.reset(seed=seed)
    pilot, legs, ends, total = GoToGoal(), [], [], 0.0
    for _ in range(1500):
        obs, _, term, trunc, info = env.step(pilot.predict(obs)[0])
        total += info["rewards"]["progress"]
        if "arrival" in info or term or trunc:
            legs.append(total)
            ends.append(info["pose"][:2])
            total = 0.0
        if term or trunc:
            break
    return legs, ends, {**start, "goals_hit": info["goals_hit"], "scene": env.unwrapped.world.scene}


def test_geodesic_progress_in_an_empty_room_is_the_straight_line_to_grid_precision():
    straight, _, info = _progress_legs("euclidean", "empty", 1)
    geodesic, _, info_g = _progress_legs("geodesic", "empty", 1)
    assert info["goals_hit"] == info_g["goals_hit"] == 5  # the reward changes, not the driving
    assert len(straight) == len(geodesic) == 5
    for a, b in zip(straight, geodesic):
        assert b == pytest.approx(a, rel=0.03)


@pytest.mark.parametrize("seed", [52, 23])
def test_geodesic_progress_of_a_leg_round_an_obstacle_is_its_shortest_path(seed):
    """An obstacle stands between the start and the first goal of clutter's seeds 52 and 23.
    GoToGoal drives round it on seed 52 (the geodesic leg earns the longer way, 8 % more) and
    is stuck in front of it for the whole episode on seed 23 (the straight line pays for
    getting 1.6 m near, the shortest path less). Either way the geodesic leg earns 10 x the
    exact shortest path's gain, the straight-line leg 10 x the straight line's."""
    straight, ends, info = _progress_legs("euclidean", "clutter", seed)
    geodesic, ends_g, _ = _progress_legs("geodesic", "clutter", seed)
    assert np.array_equal(ends[0], ends_g[0])  # the same drive
    exact = free_space(info["scene"].obstacles, CLEARANCE)
    start, goal = np.asarray(info["pose"][:2]), info["goals"][0]
    gained = exact.distance(start, goal) - exact.distance(ends[0], goal)
    assert geodesic[0] == pytest.approx(10 * gained, rel=0.03)
    line = np.hypot(*(goal - start)) - np.hypot(*(goal - ends[0]))
    assert straight[0] == pytest.approx(10 * line, rel=1e-9)
    if seed == 52:  # arrived
        assert len(geodesic) == 5 and geodesic[0] > 1.05 * straight[0]
    else:  # stuck: one leg, the episode's
        assert len(geodesic) == 1 and geodesic[0] < 0.95 * straight[0]


def test_moving_a_little_changes_the_field_by_about_as_much():
    """No shortcut through an obstacle's margin: over 4 cm moves anywhere in the free space of
    clutter rooms (the robot's centre at least the clearance from every obstacle), the field
    changes by at most about the move (the worst in gaps about as wide as the robot)."""
    ratios = []
    for seed in range(4):
        scene = clutter_scene(np.random.default_rng(seed), 0.198)
        field, exact = (
            DistanceField(scene.obstacles, CLEARANCE),
            free_space(scene.obstacles, CLEARANCE),
        )
        rng = np.random.default_rng(100 + seed)
        goal = next(g for g in rng.uniform(-2.5, 2.5, (100, 2)) if exact.clearance(g) > 0.3)
        grid = field.to(goal)
        a = rng.uniform(-2.9, 2.9, (3000, 2))
        angle = rng.uniform(0, 2 * math.pi, 3000)
        b = a + 0.04 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        ok = exact.is_free(a) & exact.is_free(b) & exact.segments_free(a, b)
        for p, q in zip(a[ok], b[ok]):
            u, v = field.at(grid, *p), field.at(grid, *q)
            if math.isfinite(u) and math.isfinite(v):
                ratios.append(abs(u - v) / 0.04)
    assert len(ratios) > 5000
    assert np.percentile(ratios, 99.9) < 1.3 and max(ratios) < 2.5, max(ratios)


def test_an_unknown_progress_distance_is_refused():
    with pytest.raises(ValueError, match="progress_distance.*euclidean.*geodesic"):
        gym.make("DiffDriveNav-v0", progress_distance="manhattan")
    with pytest.raises(ValueError, match="progress_distance"):
        gym.make("DiffDrive-v0", progress_distance="geodesic")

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
    # (measured: 0.96 to 1.081, at narrow passages)
    assert 0.95 < min(ratios) and max(ratios) < 1.1, (min(ratios), max(ratios))
    assert 1.0 <= np.median(ratios) < 1.025


def test_the_field_goes_around_a_wall_never_through_it():
    wall = (box(0.0, 0.0, 0.1, 4.0),)  # x in [-0.05, 0.05], y in [-2, 2]
    field, exact = DistanceField(wall, CLEARANCE), free_space(wall, CLEARANCE)
    grid = field.to((-1.0, 0.0))
    behind = field.at(grid, 1.0, 0.0)
    assert behind == pytest.approx(exact.distance((1.0, 0.0), (-1.0, 0.0)), rel=0.07)
    assert behind > 4.5  # straight through it would be 2 m
    # inside the wall the field rises from the free cells it is entered from, so a robot pushed
    # into the margin is farther than from the free space around it
    assert field.at(grid, 0.0, 0.0) > field.at(grid, -0.3, 0.0)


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


def _progress_legs(progress_distance: str, scene: str, seed: int) -> tuple[list[float], dict]:
    """GoToGoal's progress reward summed per leg, and the last info."""
    env = gym.make("DiffDriveNav-v0", scene=scene, progress_distance=progress_distance)
    obs, info = env.reset(seed=seed)
    pilot, legs, total = GoToGoal(), [], 0.0
    for _ in range(1500):
        obs, _, term, trunc, info = env.step(pilot.predict(obs)[0])
        total += info["rewards"]["progress"]
        if "arrival" in info or term or trunc:
            legs.append(total)
            total = 0.0
        if term or trunc:
            break
    return legs, info


def test_geodesic_progress_in_an_empty_room_is_the_straight_line_to_grid_precision():
    straight, info = _progress_legs("euclidean", "empty", 1)
    geodesic, info_g = _progress_legs("geodesic", "empty", 1)
    assert info["goals_hit"] == info_g["goals_hit"] == 5  # the reward changes, not the driving
    assert len(straight) == len(geodesic) == 5
    for a, b in zip(straight, geodesic):
        assert b == pytest.approx(a, rel=0.03)


def test_geodesic_progress_of_a_leg_around_furniture_is_its_shortest_path():
    """Per leg, the summed progress is 10 x (the field at the leg's start - at its end): the
    path around the obstacles to the goal, not the straight line."""
    legs, info = _progress_legs("geodesic", "paper", 0)
    env = gym.make("DiffDriveNav-v0", scene="paper")
    _, start = env.reset(seed=0)
    exact = free_space(paper_scene().obstacles, CLEARANCE)
    first = 10 * exact.distance(np.array(paper_scene().start_pose[:2]), start["goals"][0])
    assert legs[0] == pytest.approx(first, rel=0.08)


def test_an_unknown_progress_distance_is_refused():
    with pytest.raises(ValueError, match="progress_distance.*euclidean.*geodesic"):
        gym.make("DiffDriveNav-v0", progress_distance="manhattan")
    with pytest.raises(ValueError, match="progress_distance"):
        gym.make("DiffDrive-v0", progress_distance="geodesic")

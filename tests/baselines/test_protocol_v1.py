"""Protocol v1: tracks, robots, disjoint seeds, nav metrics and the odometry gap."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from baselines import train
from baselines.benchmark import run_benchmark
from baselines.benchmark.protocol import EVAL_SEED_BASE, PROTOCOL_V1, episode_tasks
from baselines.metrics import nav_episode_metrics
from diffdrive_env.sim.scenes import free_space_grid, grid_distances

TINY_V1 = replace(
    PROTOCOL_V1,
    name="v1-test",
    tracks=(
        replace(PROTOCOL_V1.track("roam"), episode_steps=120),
        replace(PROTOCOL_V1.track("nav"), episode_steps=700),
    ),
    scenes=("paper",),
    seeds=(EVAL_SEED_BASE, EVAL_SEED_BASE + 1),
)


def test_evaluation_seeds_are_disjoint_from_every_training_seed():
    largest_training_seed = train.TRAIN_SEED_STRIDE * train.MAX_SEED + 999
    assert largest_training_seed < EVAL_SEED_BASE <= min(PROTOCOL_V1.seeds)
    tasks = episode_tasks(["scripted"], PROTOCOL_V1)
    assert {t.track for t in tasks} == {"roam", "nav"}
    assert {t.preset for t in tasks} == {"default", "realistic"}
    nav = [t for t in tasks if t.track == "nav"]
    assert {t.goal_frame for t in nav} == {"odometry", "true"}
    assert {t.spec for t in nav} == {"baselines.scripted:GoToGoal"}


def test_grid_distances_are_octile_in_open_space():
    free = np.ones((20, 30), dtype=bool)
    d = grid_distances(free, (2, 3), 0.1)
    dy, dx = 15 - 2, 25 - 3
    assert d[15, 25] == pytest.approx(0.1 * (max(dx, dy) + (math.sqrt(2) - 1) * min(dx, dy)))
    free[:, 10] = False  # a wall across the grid: the far side is unreachable
    assert np.isinf(grid_distances(free, (2, 3), 0.1)[5, 20])


def test_spl_is_one_for_a_shortest_path_hit_and_zero_for_a_miss():
    _, free = free_space_grid((), 0.25)
    goals = np.array([[1.0, 0.0], [1.0, 1.0]])
    straight = {
        "goal": 0,
        "hit": True,
        "miss_m": 0.1,
        "drift_m": 0.0,
        "xy": [1.0, 0.0],
        "path_m": 1.0,
    }
    missed = {
        "goal": 1,
        "hit": False,
        "miss_m": 0.5,
        "drift_m": 0.4,
        "xy": [1.0, 0.5],
        "path_m": 0.5,
    }
    m = nav_episode_metrics([straight, missed], goals, np.zeros(2), (), 0.25, 1.5, 0, 20.0)
    assert m["spl"] == pytest.approx(0.5, abs=0.01)  # goal 0 perfect, goal 1 missed
    assert m["goals_hit"] == 1 and m["hit_fraction"] == 0.5
    assert m["miss_m"] == pytest.approx(0.3) and m["time_per_goal_s"] == 10.0
    detour = {**straight, "path_m": 2.0}
    assert nav_episode_metrics([detour], goals[:1], np.zeros(2), (), 0.25, 2, 0, 5)["spl"] == (
        pytest.approx(0.5, abs=0.01)
    )


def test_v1_leaderboard_has_a_table_per_track_and_robot_and_the_odometry_gap(tmp_path):
    board = run_benchmark(["scripted", "random"], TINY_V1, tmp_path, workers=2, progress=False)
    assert set(board["tables"]) == {
        "roam/default",
        "roam/realistic",
        "nav/default",
        "nav/realistic",
    }
    nav = board["tables"]["nav/realistic"]["controllers"]["scripted"]
    assert nav["summary"]["spl"]["median"] > 0 and nav["odometry_gap"] is not None
    assert board["ranking"][0] == "scripted"  # random is last in every table
    ranks = board["controllers"]["random"]["ranks"]
    assert set(ranks.values()) == {2}
    md = (tmp_path / "leaderboard.md").read_text()
    for heading in ("## Overall", "## nav/realistic", "odometry gap", "SPL"):
        assert heading in md
    episodes = board["controllers"]["scripted"]["episodes"]
    assert len(episodes) == 2 * 2 + 2 * 2 * 2  # roam: robots x seeds; nav: times two frames
    assert json.loads((tmp_path / "leaderboard.json").read_text())["ranking"] == board["ranking"]

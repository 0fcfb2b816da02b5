"""Protocol v2's per-episode metrics: SPL by its definition (Anderson et al. 2018) in the empty
room against closed forms, the v2 scores, the column glossary, and v0/v1 left as they were."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from baselines.benchmark.episode import Episode, run_episode
from baselines.benchmark.records import EpisodeTask
from baselines.metrics import (
    NAV_METRICS_V2,
    NAV_SCORE_FORMULA_V2,
    ROAM_METRICS_V2,
    ROAM_SCORE_FORMULA_V2,
    leg_spl,
    nav_score_v2,
    roam_score_v2,
)

SEED = 10_000_000


def nav_task(**kw):
    fields = {
        "name": "test",
        "spec": "scripted",
        "track": "nav",
        "env": "DiffDriveNav-v0",
        "preset": "ideal",
        "scene": "empty",
        "seed": SEED,
        "goal_frame": "true",
        "steps": 1500,
        "method": "paper",
        "source": "measured",
        "version": "v2",
        "split": "dev",
        "episode": 0,
        "controller_seed": SEED,
    }
    return EpisodeTask(**{**fields, **kw})


class Pursuit:
    """Turn on the spot to face the goal, then drive straight at it, slowing at the disc; with
    ``detour`` first drive ``detour`` periods at right angles to it and stop; with ``wiggle``
    weave."""

    def __init__(self, detour: int = 0, wiggle: float = 0.0):
        self.detour, self.wiggle = detour, wiggle
        self.phase, self.count, self.t, self.last = "turn", 0, 0, None
        self.switches: list[int] = []  # steps at which a detour ended

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        forward, left = float(obs[-2]) * 6.0, float(obs[-1]) * 6.0
        dist, bearing = math.hypot(forward, left), math.atan2(left, forward)
        if self.last is not None and dist > self.last + 0.3:  # a new goal: a new leg
            self.phase, self.count = "turn", 0
        self.last, self.t = dist, self.t + 1
        if self.detour and self.phase in ("turn", "out"):
            if self.phase == "turn":
                error = bearing - math.pi / 2 if self.count == 0 else bearing
                if self.count == 0 and abs(error) > 0.002:
                    return self._spin(error), None
                self.phase = "out"
            if self.count < self.detour:
                self.count += 1
                return np.array([0.4, 0.4]), None
            if max(abs(float(obs[-4])), abs(float(obs[-3]))) > 1e-3:
                return np.zeros(2), None  # stop before turning: no coasting through the turn
            self.switches.append(self.t)
            self.phase = "aim"
        if abs(bearing) > 0.002 and self.phase in ("turn", "aim"):
            return self._spin(bearing), None
        self.phase = "drive"
        v = float(np.clip(2.0 * (dist - 0.17), 0.05, 0.6))
        steer = float(np.clip(1.5 * bearing, -0.1, 0.1))
        steer += self.wiggle * math.sin(self.t * 0.35)
        return np.array([v - steer, v + steer]), None

    @staticmethod
    def _spin(error):
        w = float(np.clip(1.2 * error, -0.4, 0.4))
        w = math.copysign(max(abs(w), 0.01), w)
        return np.array([-w, w])


def drive(controller, **kw):
    """One v2 nav episode through the benchmark's Episode; the record, the legs' true starts
    and the goals (the test's own view of the truth, for the closed forms)."""
    ep = Episode(nav_task(**kw))
    obs = ep.reset()
    base = ep.env.unwrapped
    starts, goals = [base.robot.pose[:2]], base.goals.copy()
    waypoints = []
    while obs is not None:
        before = len(controller.switches) if hasattr(controller, "switches") else 0
        obs = ep.step(controller.predict(obs)[0])
        if hasattr(controller, "switches") and len(controller.switches) > before:
            waypoints.append(np.array(base.robot.pose[:2]))
        if ep.arrivals and len(starts) == len(ep.arrivals):
            starts.append(np.array(ep.arrivals[-1]["xy"]))
    arrivals = list(ep.arrivals)
    record = ep.result().to_json()
    return record, arrivals, np.array(starts[: len(arrivals)]), goals, waypoints


def test_straight_drive_to_each_goal_scores_spl_one():
    record, arrivals, _, goals, _ = drive(Pursuit())
    m = record["metrics"]
    assert record["status"] == "ok" and len(arrivals) == len(goals) and m["hit_fraction"] == 1
    assert m["spl"] == pytest.approx(1.0, abs=0.01)


def test_a_detour_of_known_length_scores_shortest_over_driven():
    """Each leg first drives at right angles to the goal, then straight to it: p = |w - s| +
    |g - w| - rho for the waypoint w, l = |g - s| - rho (the empty room's closed form)."""
    ctrl = Pursuit(detour=25)
    record, arrivals, starts, goals, waypoints = drive(ctrl)
    rho = 0.2
    assert len(arrivals) == len(goals) == len(waypoints) and record["metrics"]["hit_fraction"] == 1
    ratios = []
    for s, w, g in zip(starts, waypoints, goals):
        shortest = np.hypot(*(g - s)) - rho
        driven = np.hypot(*(w - s)) + np.hypot(*(g - w)) - rho
        ratios.append(shortest / driven)
    expected = float(np.mean(ratios))
    assert expected < 0.97  # the detours cost something
    assert record["metrics"]["spl"] == pytest.approx(expected, rel=0.01)


def test_a_wiggling_controller_scores_at_most_its_shortest_to_driven_ratio():
    record, arrivals, starts, goals, _ = drive(Pursuit(wiggle=0.5))
    m = record["metrics"]
    assert m["hit_fraction"] == 1
    rho = 0.2
    ratios = [
        (np.hypot(*(goals[a["goal"]] - s)) - rho) / a["path_m"] for a, s in zip(arrivals, starts)
    ]
    assert np.mean(ratios) < 0.95  # it wiggled
    assert m["spl"] <= np.mean(ratios) + 1e-9
    assert m["spl"] == pytest.approx(np.mean(ratios), rel=1e-3)


def test_leg_spl_definition():
    assert leg_spl(False, 3.0, 3.0) == 0.0
    assert leg_spl(True, 3.0, 4.0) == 0.75
    assert leg_spl(True, 3.0, 2.0) == 1.0  # drove less than the shortest: capped at 1
    assert leg_spl(True, 0.0, 0.5) == 0.0  # started inside the disc but wandered off
    assert leg_spl(True, 0.0, 0.0) == 1.0
    assert leg_spl(True, math.inf, 4.0) == 1.0  # a gap the bounding disc cannot pass


def test_scores_are_their_formulas():
    roam = {
        "coverage": 0.4,
        "contact_fraction": 0.25,
        "collisions_per_100m": 3.0,
        "drift_controller_pct": 1.5,
        "drift_systematic_pct": 50.0,  # the robot's: never charged
    }
    assert roam_score_v2(roam) == pytest.approx(100 * 0.4 * 0.75 - 3.0 - 1.5)
    assert roam_score_v2({**roam, "drift_systematic_pct": -7.0}) == roam_score_v2(roam)
    nav = {"spl": 0.8, "contact_fraction": 0.5, "collisions_per_100m": 2.0}
    assert nav_score_v2(nav) == pytest.approx(100 * 0.8 * 0.5 - 2.0)
    assert "contact_fraction" in NAV_SCORE_FORMULA_V2
    assert "drift_controller_pct" in ROAM_SCORE_FORMULA_V2


def roam_task(**kw):
    roam = {"env": "DiffDrive-v0", "preset": "realistic", "scene": "paper", "steps": 300}
    return nav_task(**{"track": "roam", "goal_frame": None, **roam, **kw})


def test_glossary_names_every_v2_metric_and_v1_records_are_unchanged():
    v2 = run_episode(roam_task()).to_json()
    v1 = run_episode(replace(roam_task(), version="v1", split=None, episode=None)).to_json()
    assert set(v2["metrics"]) == {row[0] for row in ROAM_METRICS_V2}
    assert "drift_contact_share" in v1["metrics"] and "drift_slip_m" not in v1["metrics"]
    shared = set(v1["metrics"]) & set(v2["metrics"])
    assert shared == set(v1["metrics"]) - {"drift_contact_share"}
    assert all(v1["metrics"][k] == v2["metrics"][k] for k in shared)  # same episode, same bits
    m = v2["metrics"]
    parts = m["drift_systematic_pct"] + m["drift_slip_pct"] + m["drift_contact_pct"]
    assert parts == pytest.approx(m["final_drift_pct"], abs=1e-6)  # to the records' rounding
    nav = run_episode(nav_task(spec="baselines.scripted:GoToGoal", steps=200)).to_json()
    assert set(nav["metrics"]) == {row[0] for row in NAV_METRICS_V2}
    for key, unit, better, text in (*ROAM_METRICS_V2, *NAV_METRICS_V2):
        assert better in ("higher", "lower", "-") and unit and len(text) > 10, key

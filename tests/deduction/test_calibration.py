"""Least-squares calibration and UMBmark recover the actual robot; calibrated drift is 10x less."""

import gymnasium as gym
import numpy as np
import pytest

from deduction import DeadReckoning, Trajectory, calibrate, deduce, final_drift, umbmark

ERRORS = {"wheel_radius_error": (0.01, -0.01), "track_width_error": 0.03}
ACTUAL = {"r_l": 0.0505, "r_r": 0.0495, "track": 0.206}


def _weave(seed: int, steps: int = 800) -> Trajectory:
    """Figure eights (turns both ways, varying speed) about the centre of the empty room."""
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene="empty", max_episode_steps=10_000, **ERRORS),
        method="exact",
    )
    env.reset(seed=seed, options={"start_pose": [0.0, 0.0, 0.5 * seed]})
    for k in range(steps):
        v = 0.35 + 0.1 * np.sin(0.05 * k + seed)
        w = 0.1 if (k // 160) % 2 == 0 else -0.1
        env.step(np.array([v - w, v + w]))
    return env.trajectory()


def _check(radii, track):
    assert radii[0] == pytest.approx(ACTUAL["r_l"], rel=0.005)
    assert radii[1] == pytest.approx(ACTUAL["r_r"], rel=0.005)
    assert track == pytest.approx(ACTUAL["track"], rel=0.005)


def _drift(traj, radii, track):
    poses = deduce(traj.wheel_speeds, traj.dt, radii, track, "exact", traj.true[0])
    return final_drift(traj.true, poses)[0]


def test_least_squares_recovers_actual_parameters_and_cuts_drift_tenfold():
    fit_run = _weave(0)
    assert not fit_run.collision.any()
    cal = calibrate(fit_run)
    _check(cal.wheel_radius, cal.track_width)
    fresh = _weave(1)
    assert not fresh.collision.any()
    nominal = _drift(fresh, 0.05, 0.2)
    calibrated = _drift(fresh, cal.wheel_radius, cal.track_width)
    assert nominal > 0.3
    assert calibrated * 10 <= nominal


def test_umbmark_recovers_actual_parameters_and_cuts_drift_tenfold():
    env = gym.make("DiffDrive-v0", scene="empty", max_episode_steps=100_000, **ERRORS)
    res = umbmark(env)
    assert res.cw_offsets.shape == (5, 2) and res.ccw_offsets.shape == (5, 2)
    assert res.e_max_syst == pytest.approx(
        max(np.linalg.norm(res.cw_offsets.mean(0)), np.linalg.norm(res.ccw_offsets.mean(0)))
    )
    assert res.e_max_syst > 0.5
    assert res.e_d == pytest.approx(0.0495 / 0.0505, rel=1e-3)
    assert res.e_b == pytest.approx(1.03, rel=1e-3)
    _check(res.calibration.wheel_radius, res.calibration.track_width)
    fresh = _weave(1)
    cal = res.calibration
    assert _drift(fresh, cal.wheel_radius, cal.track_width) * 10 <= _drift(fresh, 0.05, 0.2)


def test_umbmark_without_errors_returns_to_the_start():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", max_episode_steps=100_000)
    res = umbmark(env, runs=1)
    assert res.e_max_syst < 0.01
    assert res.e_d == pytest.approx(1.0, abs=1e-3) and res.e_b == pytest.approx(1.0, abs=1e-3)
    assert res.side == pytest.approx(4.8)


def test_calibration_bad_input():
    straight = _weave(0, steps=5)
    with pytest.raises(ValueError, match="at least 10 steps"):
        calibrate(straight)
    with pytest.raises(ValueError, match="empty scene"):
        umbmark(gym.make("DiffDrive-v0"))
    with pytest.raises(ValueError, match="side"):
        umbmark(gym.make("DiffDrive-v0", scene="empty"), side=10.0)

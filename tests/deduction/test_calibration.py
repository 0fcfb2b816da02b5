"""Least-squares calibration and UMBmark recover the actual robot; calibrated drift is 10x less;
poorly excited runs and broken input are refused."""

import dataclasses
import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from deduction import DeadReckoning, Trajectory, calibrate, deduce, final_drift, umbmark
from deduction.calibration import MAX_RELATIVE_STD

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
    assert 0 < max(res.calibration.relative_std) < MAX_RELATIVE_STD / 10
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


def _two_left_turns(**kwargs) -> Trajectory:
    """400 contact-free steps alternating (0.3, 0.4) and (0.4, 0.45) every 2 s: two left turns
    of similar curvature, too little to tell r_L, r_R and L apart under encoder noise."""
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene="empty", max_episode_steps=10_000, **ERRORS), method="exact"
    )
    env.reset(seed=0, options={"start_pose": [-1.5, -1.5, 0.0]})
    for k in range(400):
        env.step(np.array([0.3, 0.4] if (k // 40) % 2 == 0 else [0.4, 0.45]))
    traj = env.trajectory()
    assert not traj.collision.any()
    return traj


def test_poorly_excited_run_is_refused():
    traj = _two_left_turns()
    with pytest.raises(ValueError, match="clearly different curvature, or in both directions"):
        calibrate(traj)
    # What the refusal prevents: accepted anyway, the track width is far off, and says so.
    cal = calibrate(traj, max_relative_std=math.inf)
    assert abs(cal.track_width / ACTUAL["track"] - 1) > 0.1
    assert cal.relative_std[2] > 10 * MAX_RELATIVE_STD
    assert abs(cal.track_width - ACTUAL["track"]) < 4 * cal.track_width_std


def test_figure_eight_has_small_standard_errors_that_cover_the_truth():
    cal = calibrate(_weave(0))
    assert max(cal.relative_std) < MAX_RELATIVE_STD
    estimates = (*cal.wheel_radius, cal.track_width)
    stds = (*cal.wheel_radius_std, cal.track_width_std)
    for est, std, actual in zip(estimates, stds, ACTUAL.values(), strict=True):
        assert 0 < std and abs(est - actual) < 3 * std


def _with(traj: Trajectory, name: str, row: int, value) -> Trajectory | SimpleNamespace:
    """``traj`` with one row of ``name`` replaced; as a look-alike of a Trajectory where times
    are broken (a Trajectory refuses them itself: calibrate checks what it is given)."""
    arr = getattr(traj, name).copy()
    arr[row] = value
    if name == "t":
        fields = {f.name: getattr(traj, f.name) for f in dataclasses.fields(traj)}
        with pytest.raises(ValueError, match="Trajectory.t must be finite and increasing"):
            Trajectory(**{**fields, "t": arr})
        return SimpleNamespace(**{**fields, "t": arr})
    return dataclasses.replace(traj, **{name: arr})


def test_calibrate_refuses_broken_input():
    traj = _weave(0, steps=200)
    with pytest.raises(ValueError, match=r"true poses must be finite: row 17 is \[nan, "):
        calibrate(_with(traj, "true", 17, [np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="wheel speeds must be finite: row 3 is"):
        calibrate(_with(traj, "wheel_speeds", 3, [np.inf, 1.0]))
    with pytest.raises(ValueError, match="timestamps must be finite"):
        calibrate(_with(traj, "t", 9, np.nan))
    with pytest.raises(ValueError, match=r"timestamps must increase: t\[5\]=0.1 <= t\[4\]="):
        calibrate(_with(traj, "t", 5, 0.1))
    reversed_t = SimpleNamespace(**{**traj.__dict__, "t": traj.t[::-1].copy()})
    with pytest.raises(ValueError, match=r"timestamps must increase: t\[1\]="):
        calibrate(reversed_t)
    with pytest.raises(ValueError, match="timestamps must increase"):  # dt = 0
        calibrate(_with(traj, "t", 5, traj.t[4]))
    with pytest.raises(ValueError, match="min_speed must be"):
        calibrate(traj, min_speed=-1.0)
    with pytest.raises(ValueError, match="max_relative_std must be"):
        calibrate(traj, max_relative_std=0.0)
    short = SimpleNamespace(**{f.name: getattr(traj, f.name) for f in dataclasses.fields(traj)})
    short.true = traj.true[:-1]
    with pytest.raises(ValueError, match=r"true must have shape \(201, 3\)"):
        calibrate(short)
    swapped = dataclasses.replace(traj, wheel_speeds=traj.wheel_speeds[:, ::-1].copy())
    with pytest.raises(ValueError, match="left and right swapped"):
        calibrate(swapped)

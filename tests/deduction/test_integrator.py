"""The one odometry integrator: compiled equals Python, numpy's ``deduce`` is its reference, and
every consumer (both wrappers, ``step_pose``, the navigation env's odometry) runs it."""

import math

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from deduction import DeadReckoning, DeadReckoningVector, deduce, step_pose, wrap_angle
from deduction.integrator import METHODS, pose_step, wrap_heading


def _random_steps(n, seed=0):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    speeds = rng.uniform(-20, 20, (n, 2))
    speeds[::7, 1] = speeds[::7, 0]  # straight steps: the exact method's small-turn branch
    k = rng.uniform(0.001, 0.05, (n, 2))
    inv_track = 1.0 / rng.uniform(0.05, 0.6, n)
    return poses, speeds, k, inv_track


@pytest.mark.parametrize("method", range(len(METHODS)))
def test_compiled_step_equals_the_python_bit_for_bit(method):
    if not hasattr(pose_step, "py_func"):
        pytest.skip("numba is not installed: only the Python runs")
    poses, speeds, k, inv_track = _random_steps(5000, seed=method)
    for p, w, kk, it in zip(poses.tolist(), speeds.tolist(), k.tolist(), inv_track.tolist()):
        args = (*p, *w, *kk, it, method)
        assert pose_step(*args) == pose_step.py_func(*args)


@pytest.mark.parametrize("method", METHODS)
def test_integrator_follows_its_numpy_reference_deduce(method):
    # deduce sums headings and increments with cumsum (another order): equal to rounding
    rng = np.random.default_rng(3)
    speeds = np.cumsum(rng.normal(0, 1.5, (2000, 2)), axis=0) + 8.0  # a wandering path
    dt, radius, track = 0.05, (0.05, 0.051), 0.21
    reference = deduce(speeds, dt, radius, track, method, start=(1.0, -2.0, 3.0))
    pose = (1.0, -2.0, 3.0)
    code = METHODS.index(method)
    for step, (w_l, w_r) in enumerate(speeds.tolist(), start=1):
        pose = pose_step(*pose, w_l, w_r, radius[0] * dt, radius[1] * dt, 1 / track, code)
        assert -math.pi < pose[2] <= math.pi
        assert np.allclose(pose[:2], reference[step, :2], rtol=0, atol=1e-9)
        assert abs(wrap_angle(pose[2] - reference[step, 2])) < 1e-10


def test_exact_method_reproduces_a_constant_arc():
    # wheel speeds (10, 12) rad/s, r = 0.05 m, L = 0.2 m: v = 0.55 m/s, w = 0.5 rad/s
    pose, k = (0.0, 0.0, 0.0), 0.05 * 0.05
    for _ in range(100):
        pose = pose_step(*pose, 10.0, 12.0, k, k, 5.0, METHODS.index("exact"))
    radius, theta = 0.55 / 0.5, 0.5 * 5.0
    assert pose[0] == pytest.approx(radius * math.sin(theta), abs=1e-12)
    assert pose[1] == pytest.approx(radius * (1 - math.cos(theta)), abs=1e-12)
    assert pose[2] == pytest.approx(theta, abs=1e-12)


def test_wrap_heading_is_wrap_angle_bit_for_bit():
    rng = np.random.default_rng(5)
    near = rng.uniform(-7, 7, 20000)
    far = rng.uniform(-1e4, 1e4, 2000)
    edges = [math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0]
    edges += [math.nextafter(math.pi, 4), math.nextafter(-math.pi, -4), 1e12]
    for theta in [*near.tolist(), *far.tolist(), *edges]:
        got, want = wrap_heading(theta), wrap_angle(theta)
        assert got == want and math.copysign(1, got) == math.copysign(1, want), theta


def test_wrap_angle_of_an_array_is_its_float_path_and_leaves_angles_in_range_alone():
    rng = np.random.default_rng(6)
    thetas = np.concatenate([rng.uniform(-7, 7, 20000), rng.uniform(-1e4, 1e4, 2000)])
    edges = [math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, -3 * math.pi, 0.0]
    edges += [math.nextafter(math.pi, 4), math.nextafter(-math.pi, -4), 1e12, 5e-324, -1e12]
    thetas = np.concatenate([thetas, edges])
    floats = np.array([wrap_angle(float(t)) for t in thetas])
    assert np.array_equal(wrap_angle(thetas), floats)
    assert np.array_equal(wrap_angle(thetas.reshape(-1, 2)), floats.reshape(-1, 2))
    in_range = rng.uniform(-math.pi, math.pi, 20000)
    assert np.array_equal(wrap_angle(in_range), in_range)  # np.mod(t + pi, 2 pi) - pi was not
    # so deduce's first pose is the start as given, heading included
    start = (0.3, -0.2, 0.1)
    assert deduce(np.ones((3, 2)), 0.05, 0.05, 0.2, start=start)[0].tolist() == list(start)


def test_step_pose_checks_then_runs_the_integrator():
    args = ((0.3, -0.2, 3.1), (11.0, 13.0), 0.05, (0.05, 0.049), 0.2, "paper")
    k = (0.05 * 0.05, 0.049 * 0.05)
    assert step_pose(*args) == pose_step(0.3, -0.2, 3.1, 11.0, 13.0, *k, 1 / 0.2, 0)


@pytest.mark.parametrize("method", METHODS)
def test_the_nav_envs_odometry_and_both_wrappers_give_one_pose(method):
    """Three consumers, one integrator: the nav env's own odometry, ``DeadReckoning`` on it and
    ``DeadReckoningVector`` on the batched nav env, over the same driven episode."""
    kwargs = {"scene": "clutter", "preset": "realistic", "odometry_method": method}
    single = DeadReckoning(gym.make("DiffDriveNav-v0", **kwargs), method=method)
    batched = DeadReckoningVector(
        gym.make_vec(
            "DiffDriveNav-v0", num_envs=1, vectorization_mode="vector_entry_point", **kwargs
        ),
        method=method,
    )
    _, info = single.reset(seed=4)
    _, vinfo = batched.reset(seed=4)
    rng = np.random.default_rng(0)
    crossings, previous = 0, None
    for _ in range(300):
        turn = np.array([1.0, -1.0], dtype=np.float32)
        action = rng.uniform(-1, 1, 2).astype(np.float32) if rng.random() < 0.7 else turn
        _, _, term, trunc, info = single.step(action)
        _, _, vterm, vtrunc, vinfo = batched.step(action[None])
        own = info["odometry_pose"]
        assert own.tolist() == info["odometry"]["pose"].tolist()
        assert vinfo["odometry"]["pose"][0].tolist() == own.tolist()
        assert vinfo["odometry_pose"][0].tolist() == own.tolist()
        crossings += previous is not None and abs(own[2] - previous) > math.pi
        previous = own[2]
        if term or trunc:
            break
    assert crossings >= 2  # the deduced heading wrapped at +-pi: the wrap is shared too

"""Integrators against closed forms, convergence orders, properties and bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from deduction import METHODS, deduce, step_pose, wheel_to_twist

R, L = 0.05, 0.2


def circle(wl, wr, dt, n, start=(0.0, 0.0, 0.0)):
    """Closed-form pose after n periods of constant wheel speeds."""
    v, w = (wl + wr) * R / 2, (wr - wl) * R / L
    t = n * dt
    x0, y0, th0 = start
    if w == 0:
        return x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0), th0
    rad = v / w
    th = th0 + w * t
    return x0 + rad * (math.sin(th) - math.sin(th0)), y0 - rad * (math.cos(th) - math.cos(th0)), th


def test_exact_matches_closed_form_circle_over_10000_steps():
    n, dt = 10_000, 0.05
    poses = deduce(np.tile([4.0, 6.0], (n, 1)), dt, R, L, "exact", (0.3, -0.2, 0.4))
    for k in (1, 17, 999, n):
        x, y, th = circle(4.0, 6.0, dt, k, (0.3, -0.2, 0.4))
        assert abs(poses[k, 0] - x) < 1e-9 and abs(poses[k, 1] - y) < 1e-9
        assert math.remainder(poses[k, 2] - th, 2 * math.pi) == pytest.approx(0, abs=1e-9)


@pytest.mark.parametrize("method, order", [("midpoint", 4.0), ("paper", 2.0), ("euler", 2.0)])
def test_convergence_orders(method, order):
    t_end = 2.0
    errors = []
    for dt in (0.02, 0.01):
        n = round(t_end / dt)
        poses = deduce(np.tile([4.0, 9.0], (n, 1)), dt, R, L, method)
        x, y, _ = circle(4.0, 9.0, dt, n)
        errors.append(math.hypot(poses[-1, 0] - x, poses[-1, 1] - y))
    assert errors[0] / errors[1] == pytest.approx(order, rel=0.1)


@pytest.mark.parametrize("method", METHODS)
def test_straight_lines_exact_for_every_method(method):
    poses = deduce(np.tile([7.0, 7.0], (100, 1)), 0.05, R, L, method, (1.0, 2.0, 0.5))
    d = 7.0 * R * 0.05 * np.arange(101)
    np.testing.assert_allclose(poses[:, 0], 1.0 + d * math.cos(0.5), atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], 2.0 + d * math.sin(0.5), atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], 0.5, atol=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_spin_in_place_keeps_position(method):
    poses = deduce(np.tile([-3.0, 3.0], (500, 1)), 0.05, R, L, method, (1.0, 2.0, 0.0))
    np.testing.assert_allclose(poses[:, :2], [[1.0, 2.0]] * 501, atol=1e-12)
    assert poses[1, 2] == pytest.approx(6 * R * 0.05 / L)
    assert (poses[:, 2] > -math.pi).all() and (poses[:, 2] <= math.pi).all()


def test_right_faster_turns_left_and_paper_steps_along_new_heading():
    poses = deduce([[1.0, 3.0]], 0.1, R, L, "paper")
    s, dth = 2.0 * R * 0.1, 2.0 * R * 0.1 / L
    assert poses[1, 2] == pytest.approx(dth) and dth > 0
    np.testing.assert_allclose(poses[1, :2], [s * math.cos(dth), s * math.sin(dth)])


def test_per_wheel_radius_and_per_step_dt():
    ws = np.array([[2.0, 2.0], [4.0, 4.0]])
    poses = deduce(ws, [0.1, 0.2], (0.05, 0.05), L)
    assert poses[-1, 0] == pytest.approx(2 * 0.05 * 0.1 + 4 * 0.05 * 0.2)
    curved = deduce([[10.0, 10.0]], 1.0, (0.05, 0.06), L, "exact")
    assert curved[1, 2] == pytest.approx((0.6 - 0.5) / L)


@pytest.mark.parametrize("method", METHODS)
def test_step_pose_equals_deduce(method):
    rng = np.random.default_rng(0)
    ws = rng.uniform(-15, 15, (50, 2))
    poses = deduce(ws, 0.05, (0.05, 0.051), 0.21, method)
    pose = (0.0, 0.0, 0.0)
    for k, w in enumerate(ws):
        pose = step_pose(pose, tuple(w), 0.05, (0.05, 0.051), 0.21, method)
        assert pose[0] == pytest.approx(poses[k + 1, 0], abs=1e-12)
        assert pose[1] == pytest.approx(poses[k + 1, 1], abs=1e-12)


speeds = arrays(
    np.float64,
    st.tuples(st.integers(1, 40), st.just(2)),
    elements=st.floats(-15.7, 15.7, allow_nan=False),
)


@settings(max_examples=60, deadline=None)
@given(speeds, st.floats(0.01, 0.2))
def test_exact_two_half_steps_equal_one_full_step(ws, dt):
    full = deduce(ws, dt, R, L, "exact")
    half = deduce(np.repeat(ws, 2, axis=0), dt / 2, R, L, "exact")
    np.testing.assert_allclose(full[-1, :2], half[-1, :2], atol=1e-9)
    assert math.remainder(full[-1, 2] - half[-1, 2], 2 * math.pi) == pytest.approx(0, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(speeds, st.floats(0.01, 0.2))
def test_reversed_negated_speeds_return_exact_to_the_start(ws, dt):
    forward = deduce(ws, dt, R, L, "exact", (0.5, -0.3, 1.0))
    back = deduce(-ws[::-1], dt, R, L, "exact", forward[-1])
    np.testing.assert_allclose(back[-1, :2], [0.5, -0.3], atol=1e-9)
    assert math.remainder(back[-1, 2] - 1.0, 2 * math.pi) == pytest.approx(0, abs=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"wheel_speeds": np.zeros((5, 3))}, r"shape \(N, 2\)"),
        ({"wheel_speeds": [[0.0, np.nan]]}, "finite"),
        ({"dt": [0.1, 0.1]}, "dt must be a scalar or have shape"),
        ({"dt": -0.1}, "dt must be finite and > 0"),
        ({"wheel_radius": 0.0}, "wheel_radius must be finite and > 0"),
        ({"wheel_radius": (0.05, 0.05, 0.05)}, "wheel_radius must be a number or a"),
        ({"track_width": -0.2}, "track_width must be finite and > 0"),
        ({"method": "rk4"}, "unknown method 'rk4'"),
        ({"start": (0, 0)}, "start must be 3 finite numbers"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, match):
    args = {"wheel_speeds": np.ones((3, 2)), "dt": 0.05, "wheel_radius": R, "track_width": L}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        deduce(**args)


def test_twist():
    v, w = wheel_to_twist([[10.0, 10.0], [-2.0, 2.0]], R, L)
    np.testing.assert_allclose(v, [0.5, 0.0])
    np.testing.assert_allclose(w, [0.0, 1.0])


def test_step_pose_takes_any_radius_pair():
    as_list = step_pose((0.0, 0.0, 0.0), (10.0, 10.0), 1.0, [0.05, 0.06], L, "exact")
    as_tuple = step_pose((0.0, 0.0, 0.0), (10.0, 10.0), 1.0, (0.05, 0.06), L, "exact")
    assert as_list == as_tuple and as_list[2] == pytest.approx(0.5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"track_width": 0}, r"track_width must be finite and > 0 \[m\], got 0"),
        ({"track_width": -0.2}, "track_width must be finite and > 0"),
        ({"track_width": "wide"}, "track_width must be a number"),
        ({"dt": 0.0}, r"dt must be finite and > 0 \[s\], got 0.0"),
        ({"dt": math.nan}, r"dt must be a number \[s\], got NaN"),
        ({"dt": True}, r"dt must be a number \[s\], got True \(bool\)"),
        ({"dt": math.inf}, "dt must be finite and > 0"),
        ({"wheel_radius": 0.0}, "wheel_radius must be finite and > 0"),
        ({"wheel_radius": (0.05, -0.05)}, r"wheel_radius \(right\) must be finite and > 0"),
        ({"wheel_radius": (0.05,)}, "wheel_radius must be a number or a"),
        ({"pose": (0.0, math.nan, 0.0)}, "pose must be finite"),
        ({"pose": (0.0, 0.0)}, "pose must be 3 numbers"),
        ({"wheel_speeds": (math.inf, 1.0)}, "wheel_speeds must be finite"),
        ({"wheel_speeds": (1.0, 2.0, 3.0)}, "wheel_speeds 2"),
        ({"method": "rk4"}, "unknown method 'rk4'"),
    ],
)
def test_step_pose_bad_input_is_a_clear_error(kwargs, match):
    args = {
        "pose": (0.0, 0.0, 0.0),
        "wheel_speeds": (1.0, 2.0),
        "dt": 0.05,
        "wheel_radius": R,
        "track_width": L,
        "method": "exact",
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        step_pose(**args)


def test_deduce_and_twist_bad_input_name_the_step_and_parameter():
    with pytest.raises(ValueError, match=r"dt must be finite and > 0 \[s\]: step 1 has nan"):
        deduce(np.ones((3, 2)), [0.05, np.nan, 0.05], R, L)
    with pytest.raises(ValueError, match=r"dt must be finite and > 0 \[s\]: step 2 has 0.0"):
        deduce(np.ones((3, 2)), [0.05, 0.05, 0.0], R, L)
    with pytest.raises(ValueError, match=r"row 2 is \[1.0, inf\]"):
        deduce([[1.0, 1.0], [1.0, 1.0], [1.0, np.inf]], 0.05, R, L)
    with pytest.raises(ValueError, match="wheel_speeds must be real numbers"):
        deduce([["a", "b"]], 0.05, R, L)
    with pytest.raises(ValueError, match="start must be real numbers"):
        deduce(np.ones((3, 2)), 0.05, R, L, start=("x", 0, 0))
    with pytest.raises(ValueError, match="track_width must be finite and > 0"):
        deduce(np.ones((3, 2)), 0.05, R, 0.0)
    with pytest.raises(ValueError, match=r"wheel_speeds must have shape \(\.\.\., 2\)"):
        wheel_to_twist([1.0, 2.0, 3.0], R, L)

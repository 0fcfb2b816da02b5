"""Trajectory deduction from wheel speeds: the seed paper's model and better integrators.

Pure functions on numpy arrays. Conventions (docs/deduction.md): world x, y in metres, heading
theta in radians counter-clockwise from +x; wheel angular speeds (w_L, w_R) in rad/s; v_R > v_L
turns left. Per control period of length dt:

    v_L = w_L r_L,  v_R = w_R r_R,  s = (v_L + v_R) / 2 * dt,  dtheta = (v_R - v_L) * dt / L

and, with theta' = theta + dtheta, the methods move the position by

    paper     s (cos theta',            sin theta')             Shen (2020), eqs. 1-11
    euler     s (cos theta,             sin theta)
    midpoint  s (cos(theta + dtheta/2), sin(theta + dtheta/2))  ROS 2 diff_drive_controller
    exact     (s/dtheta) (sin theta' - sin theta, cos theta - cos theta')   the arc itself

``exact`` reproduces a constant-speed arc to rounding (it falls back to ``midpoint`` when
``abs(dtheta) < 1e-9``); ``paper`` and ``euler`` are first order in dtheta, ``midpoint`` second.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from deduction.checks import real_number
from deduction.integrator import METHODS, SMALL_TURN, pose_step

INF, isfinite = math.inf, math.isfinite
_OVERFLOW = (
    "the deduced pose overflows float64 (wheel speeds x radius x dt, or a start, near 1e308): "
    "give values of a robot's scale"
)


def check_method(method: str) -> None:
    """``ValueError`` for an integration method not in ``METHODS``."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")


SOURCES = ("measured", "commanded")  # the wheel speeds a deduction integrates


def check_source(source: str) -> None:
    """``ValueError`` for a source of wheel speeds not in ``SOURCES``."""
    if not isinstance(source, str) or source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; allowed: {list(SOURCES)}")


# [m] the wheel radii and track widths a deduction takes: from a millimetre to 100 m, so that
# no ratio of them with a period or a wheel speed overflows or vanishes
LENGTH_RANGE = (1e-3, 100.0)


def _length(value: Any, name: str) -> float:
    """``value`` [m] as a float in ``LENGTH_RANGE``, or a ``ValueError`` naming ``name``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]  # a 0-d array: its scalar
    number = real_number(value, name, allow_inf=True, unit="m")
    low, high = LENGTH_RANGE
    if not low <= number <= high:
        raise ValueError(
            f"{name} must be finite and > 0 [m], got {value!r}; allowed: {low:g} to {high:g} m"
        )
    return number


def check_wheel_radius(wheel_radius: Any) -> tuple[float, float]:
    """(left, right) wheel radii [m] from one radius or a pair, each a real number in
    ``LENGTH_RANGE`` (a bool or a string is not a radius)."""
    if isinstance(wheel_radius, np.ndarray) and wheel_radius.ndim == 0:
        wheel_radius = wheel_radius[()]
    if isinstance(wheel_radius, (list, tuple, np.ndarray)):
        if len(wheel_radius) != 2 or np.ndim(wheel_radius) != 1:
            raise ValueError(
                f"wheel_radius must be a number or a (left, right) pair, got shape "
                f"{np.shape(wheel_radius)}"
            )
        left, right = wheel_radius
        return _length(left, "wheel_radius (left)"), _length(right, "wheel_radius (right)")
    radius = _length(wheel_radius, "wheel_radius")
    return radius, radius


def check_track_width(track_width: Any) -> float:
    """The track width [m] as a float in ``LENGTH_RANGE``."""
    return _length(track_width, "track_width")


def _positive(name: str, value: Any, unit: str) -> float:
    """``value`` as a float, or a ValueError naming ``name`` unless it is finite and > 0."""
    number = real_number(value, name, allow_inf=True, unit=unit)  # the shared check
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be finite and > 0 [{unit}], got {value!r}")
    return number


def _floats(name: str, value: Any, shape: str) -> np.ndarray:
    """``value`` as a float64 array, or a ValueError naming ``name``: real numbers only (ints
    or floats; not bools, strings, complex numbers or objects)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers of shape {shape}, got {value!r:.80}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(
            f"{name} must be real numbers (int or float) of shape {shape}, got {arr.dtype} "
            f"values: {value!r:.80}"
        )
    return arr.astype(np.float64, copy=False)


def wrap_angle(theta: Any) -> Any:
    """Wrap angles to (-pi, pi] (scalar or array)."""
    if type(theta) is float:  # the wrapper's per-step case: no numpy round trip
        wrapped = math.remainder(theta, 2 * math.pi)
        return math.pi if wrapped == -math.pi else wrapped
    # fmod is exact, and so is one correction by 2 pi (Sterbenz): the float path's numbers, and
    # an angle already in range comes back unchanged (np.mod(theta + pi, 2 pi) - pi rounds twice)
    wrapped = np.fmod(np.asarray(theta, dtype=np.float64), 2 * np.pi)
    wrapped = np.where(wrapped > np.pi, wrapped - 2 * np.pi, wrapped)
    wrapped = np.where(wrapped < -np.pi, wrapped + 2 * np.pi, wrapped)
    wrapped = np.where(wrapped == -np.pi, np.pi, wrapped)
    return float(wrapped) if np.ndim(theta) == 0 else wrapped


def wheel_to_twist(
    wheel_speeds: Any, wheel_radius: Any, track_width: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Forward speed v [m/s] and yaw rate w [rad/s] from wheel speeds (..., 2) [rad/s].

    >>> v, w = wheel_to_twist([[10.0, 10.0], [-2.0, 2.0]], 0.05, 0.2)
    >>> v.tolist(), w.tolist()
    ([0.5, 0.0], [0.0, 1.0])
    """
    ws = _floats("wheel_speeds", wheel_speeds, "(..., 2)")
    if ws.ndim == 0 or ws.shape[-1] != 2:
        raise ValueError(f"wheel_speeds must have shape (..., 2) (left, right), got {ws.shape}")
    r_l, r_r = check_wheel_radius(wheel_radius)
    track = check_track_width(track_width)
    v_l, v_r = ws[..., 0] * r_l, ws[..., 1] * r_r
    return (v_l + v_r) / 2, (v_r - v_l) / track


def position_increments(
    s: np.ndarray, theta0: np.ndarray, dtheta: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray]:
    """Position increments for step lengths s, start headings theta0 and turns dtheta."""
    theta1 = theta0 + dtheta
    if method == "paper":
        return s * np.cos(theta1), s * np.sin(theta1)
    if method == "euler":
        return s * np.cos(theta0), s * np.sin(theta0)
    mid = theta0 + dtheta / 2
    dx, dy = s * np.cos(mid), s * np.sin(mid)
    if method == "midpoint":
        return dx, dy
    turning = np.abs(dtheta) >= SMALL_TURN
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = s / dtheta
        ex = ratio * (np.sin(theta1) - np.sin(theta0))
        ey = ratio * (np.cos(theta0) - np.cos(theta1))
    return np.where(turning, ex, dx), np.where(turning, ey, dy)


def step_pose(
    pose: Any,
    wheel_speeds: Any,
    dt: float,
    wheel_radius: Any,
    track_width: float,
    method: str = "paper",
) -> tuple[float, float, float]:
    """One deduction step: the pose after one period of constant wheel speeds.

    ``deduction.integrator.pose_step``, the integrator ``DeadReckoning``, ``DeadReckoningVector``
    and the navigation env run (they check their parameters once, at construction), with its
    arguments checked on every call. The returned heading is wrapped to (-pi, pi].

    Raises:
        ValueError: naming the argument, if ``dt``, ``wheel_radius`` or ``track_width`` is not
            finite and > 0, ``pose`` is not 3 finite numbers, ``wheel_speeds`` not 2, or
            ``method`` is unknown.

    >>> step_pose((0.0, 0.0, 0.0), (10.0, 10.0), 0.5, 0.05, 0.2)
    (0.25, 0.0, 0.0)
    """
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {list(METHODS)}")
    low, high = LENGTH_RANGE
    if type(wheel_radius) is float and low <= wheel_radius <= high:  # the common case, fast
        r_l = r_r = wheel_radius
    else:
        r_l, r_r = check_wheel_radius(wheel_radius)
    if not (type(dt) is float and 0 < dt < INF):
        dt = _positive("dt", dt, "s")
    if not (type(track_width) is float and low <= track_width <= high):
        track_width = check_track_width(track_width)
    try:
        x, y, theta = pose
        w_l, w_r = wheel_speeds
        if any(isinstance(v, (bool, np.bool_, str, bytes)) for v in (x, y, theta, w_l, w_r)):
            raise TypeError("not a number")  # isfinite would take a bool as 0 or 1
        finite = isfinite(x) and isfinite(y) and isfinite(theta)
        finite_speeds = isfinite(w_l) and isfinite(w_r)
    except (TypeError, ValueError):
        raise ValueError(
            f"pose must be 3 numbers (x, y, theta) and wheel_speeds 2 (left, right), got "
            f"{pose!r} and {wheel_speeds!r}"
        ) from None
    if not finite:
        raise ValueError(f"pose must be finite, got {pose!r}")
    if not finite_speeds:
        raise ValueError(f"wheel_speeds must be finite [rad/s], got {wheel_speeds!r}")
    inv_track = 1.0 / track_width
    out = pose_step(x, y, theta, w_l, w_r, r_l * dt, r_r * dt, inv_track, METHODS.index(method))
    if not (isfinite(out[0]) and isfinite(out[1]) and isfinite(out[2])):
        raise ValueError(_OVERFLOW)
    return out


def deduce(
    wheel_speeds: Any,
    dt: Any,
    wheel_radius: Any,
    track_width: Any,
    method: str = "paper",
    start: Any = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Deduce the trajectory (N+1, 3) from wheel speeds (N, 2) [rad/s].

    Vectorised over the sequence: headings are a cumulative sum of the turns, positions a
    cumulative sum of the increments.

    Args:
        wheel_speeds: (N, 2) left and right wheel angular speeds [rad/s], finite.
        dt: control period [s], a positive scalar or one per step (N,).
        wheel_radius: [m], a scalar or a (left, right) pair (calibrated models differ).
        track_width: [m] distance between the wheel contact points.
        method: ``paper`` (default), ``euler``, ``midpoint`` or ``exact``.
        start: initial pose (x, y, theta).

    Returns:
        Poses (N+1, 3): the start, then the pose after each step; theta wrapped to (-pi, pi].

    >>> deduce([[10.0, 10.0]] * 4, 0.1, 0.05, 0.2)[-1].tolist()
    [0.2, 0.0, 0.0]
    """
    check_method(method)
    ws = _floats("wheel_speeds", wheel_speeds, "(N, 2)")
    if ws.ndim != 2 or ws.shape[1] != 2:
        raise ValueError(f"wheel_speeds must have shape (N, 2), got {ws.shape}")
    bad = np.flatnonzero(~np.isfinite(ws).all(axis=1))
    if len(bad):
        raise ValueError(
            f"wheel_speeds must be finite; found NaN or inf: row {bad[0]} is "
            f"{ws[bad[0]].tolist()} ({len(bad)} such rows)"
        )
    n = ws.shape[0]
    dts = _floats("dt", dt, f"() or ({n},)")
    if dts.ndim == 0:
        dts = np.full(n, float(dts))
    if dts.shape != (n,):
        raise ValueError(
            f"dt must be a scalar or have shape ({n},) like wheel_speeds, got {dts.shape}"
        )
    bad = np.flatnonzero(~(np.isfinite(dts) & (dts > 0)))
    if len(bad):
        raise ValueError(f"dt must be finite and > 0 [s]: step {bad[0]} has {float(dts[bad[0]])!r}")
    start_arr = _floats("start", start, "(3,)")
    if start_arr.shape != (3,) or not np.isfinite(start_arr).all():
        raise ValueError(f"start must be 3 finite numbers (x, y, theta), got {start!r}")

    v, w = wheel_to_twist(ws, wheel_radius, track_width)
    s, dtheta = v * dts, w * dts
    headings = start_arr[2] + np.concatenate([[0.0], np.cumsum(dtheta)])
    dx, dy = position_increments(s, headings[:-1], dtheta, method)
    poses = np.empty((n + 1, 3))
    poses[0, :2] = start_arr[:2]
    poses[1:, 0] = start_arr[0] + np.cumsum(dx)
    poses[1:, 1] = start_arr[1] + np.cumsum(dy)
    poses[:, 2] = wrap_angle(headings)
    if not np.isfinite(poses).all():
        raise ValueError(_OVERFLOW)
    return poses

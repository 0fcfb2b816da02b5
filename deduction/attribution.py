"""Where drift comes from: contact versus free motion, and the integration floor.

- ``drift_attribution`` splits the one-step deduction errors of a ``Trajectory`` by whether
  the robot was in contact with an obstacle during the step. The one-step error of step k is
  the distance between the true pose k+1 and the pose deduced from the *true* pose k with that
  step's wheel speeds: it is what that step adds to the drift, before any later amplification
  by heading error. Users of other simulators cannot tell slip from integration error; here
  the contact share is what collisions (wheels spinning against a wall) contribute.
- ``drift_decomposition`` splits the final position error of the deduced pose exactly into
  the robot's miscalibration, slip and sensing outside contact, and contact (see there).
- ``integration_floor`` deduces the same wheel speeds with every method and reports each
  method's difference from ``exact``: the part of the drift that is the integrator's alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from deduction.kinematics import (
    METHODS,
    check_method,
    check_track_width,
    check_wheel_radius,
    deduce,
    position_increments,
    wheel_to_twist,
    wrap_angle,
)
from deduction.metrics import ate
from deduction.trajectory import Trajectory


def one_step_errors(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(N,) position [m] and absolute heading [rad] error each step adds, from the true pose."""
    v, w = wheel_to_twist(traj.wheel_speeds, traj.wheel_radius, traj.track_width)
    dt = traj.dt
    s, dtheta = v * dt, w * dt
    start = traj.true[:-1]
    dx, dy = position_increments(s, start[:, 2], dtheta, traj.method)
    predicted = np.column_stack([start[:, 0] + dx, start[:, 1] + dy])
    pos = np.linalg.norm(predicted - traj.true[1:, :2], axis=1)
    heading = np.abs(wrap_angle(start[:, 2] + dtheta - traj.true[1:, 2]))
    return pos, heading


def drift_attribution(traj: Trajectory) -> dict[str, float]:
    """Sum of one-step errors in contact and in free motion, and the contact share."""
    pos, heading = one_step_errors(traj)
    contact = traj.collision
    total = float(pos.sum())
    return {
        "contact_m": float(pos[contact].sum()),
        "free_m": float(pos[~contact].sum()),
        "contact_share": float(pos[contact].sum() / total) if total > 0 else 0.0,
        "contact_heading_rad": float(heading[contact].sum()),
        "free_heading_rad": float(heading[~contact].sum()),
        "contact_steps": int(contact.sum()),
        "free_steps": int((~contact).sum()),
    }


def integration_floor(
    wheel_speeds: Any, dt: Any, wheel_radius: Any, track_width: Any, start: Any = (0, 0, 0)
) -> dict[str, dict[str, float]]:
    """Per method: final position difference and ATE [m] against ``exact`` on the same speeds."""
    exact = deduce(wheel_speeds, dt, wheel_radius, track_width, "exact", start)
    out = {}
    for method in METHODS:
        poses = deduce(wheel_speeds, dt, wheel_radius, track_width, method, start)
        out[method] = {
            "final_m": float(np.linalg.norm(poses[-1, :2] - exact[-1, :2])),
            "ate_m": ate(exact, poses),
        }
    return out


DRIFT_PARTS = ("systematic", "slip", "contact")


def drift_decomposition(
    traj: Trajectory, true_wheel_radius: Any, true_track_width: Any
) -> dict[str, Any]:
    """Split the deduced pose's final position error into three parts that add up to it.

    With D the deduced trajectory (the robot's nominal geometry, ``traj.wheel_radius`` and
    ``traj.track_width``), T the same wheel speeds and integrator with the robot's *true*
    geometry (``true_wheel_radius`` (left, right), ``true_track_width``) and X the true poses,
    the final error vector is D_N - X_N = (D_N - T_N) + (T_N - X_N):

    - ``systematic`` = D_N - T_N: the robot's miscalibration, whatever the controller did.
    - T_N - X_N telescopes exactly over the steps: let T(k) be the true-geometry odometry
      restarted from the true pose X_k, so T(0) = T and T(N)_N = X_N. Then
      T_N - X_N = sum over k of T(k)_N - T(k+1)_N, and term k is the error step k added
      (slip, encoder noise and quantisation, the integrator's error) carried to the end by
      every later step's turn. The steps outside contact sum to ``slip``, those in contact
      (``traj.collision``) to ``contact``.

    The vectors add up to the total error to rounding. Their signed projections onto the
    total's direction (``*_m`` below) add up to the final drift |D_N - X_N|; a negative one is
    a part that cancelled some of the others. ``controller_m`` = |T_N - X_N| is the drift the
    robot would show if its geometry were known exactly: it depends on how the robot moved, not
    on its miscalibration, and it is never negative. Odometry composes rigid motions, so every
    T(k)_N comes from one prefix sum (O(N)).

    Returns ``{part}_vec`` (2,) [m], ``{part}_m`` (signed projections) [m], ``total_vec``,
    ``total_m`` = |D_N - X_N|, ``controller_vec`` and ``controller_m``.
    """
    r_l, r_r = check_wheel_radius(true_wheel_radius)
    track = check_track_width(true_track_width)
    check_method(traj.method)
    speeds = traj.wheel_speeds_cmd if traj.source == "commanded" else traj.wheel_speeds
    v, w = wheel_to_twist(speeds, (r_l, r_r), track)
    dt = traj.dt
    s, dtheta = v * dt, w * dt
    bx, by = position_increments(s, np.zeros_like(s), dtheta, traj.method)  # in the frame of pose k
    phi = np.concatenate([[0.0], np.cumsum(dtheta)])  # heading of the odometry from 0
    c, si = np.cos(phi[:-1]), np.sin(phi[:-1])
    p = np.zeros((len(s) + 1, 2))  # odometry positions from the origin at heading 0
    p[1:, 0] = np.cumsum(c * bx - si * by)
    p[1:, 1] = np.cumsum(si * bx + c * by)
    rot = traj.true[:, 2] - phi  # turns the origin-frame odometry onto the true pose k
    rest = p[-1] - p  # (N+1, 2): the motion from step k to the end, origin frame
    restarted = traj.true[:, :2] + np.column_stack(
        [
            np.cos(rot) * rest[:, 0] - np.sin(rot) * rest[:, 1],
            np.sin(rot) * rest[:, 0] + np.cos(rot) * rest[:, 1],
        ]
    )  # T(k)_N for k = 0..N (T(N)_N = X_N)
    steps = restarted[:-1] - restarted[1:]  # (N, 2): what step k added to the final error
    contact = np.asarray(traj.collision, dtype=bool)
    vec = {
        "systematic": traj.deduced[-1, :2] - restarted[0],
        "slip": steps[~contact].sum(axis=0),
        "contact": steps[contact].sum(axis=0),
    }
    total = traj.deduced[-1, :2] - traj.true[-1, :2]
    norm = float(np.hypot(*total))
    unit = total / norm if norm > 0 else np.zeros(2)
    out: dict[str, Any] = {"total_vec": total, "total_m": norm}
    for part in DRIFT_PARTS:
        out[f"{part}_vec"] = vec[part]
        out[f"{part}_m"] = float(vec[part] @ unit)
    out["controller_vec"] = restarted[0] - traj.true[-1, :2]
    out["controller_m"] = float(np.hypot(*out["controller_vec"]))
    return out

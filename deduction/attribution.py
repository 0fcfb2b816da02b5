"""Where drift comes from: contact versus free motion, and the integration floor.

- ``drift_attribution`` splits the one-step deduction errors of a ``Trajectory`` by whether
  the robot was in contact with an obstacle during the step. The one-step error of step k is
  the distance between the true pose k+1 and the pose deduced from the *true* pose k with that
  step's wheel speeds: it is what that step adds to the drift, before any later amplification
  by heading error. Users of other simulators cannot tell slip from integration error; here
  the contact share is what collisions (wheels spinning against a wall) contribute.
- ``integration_floor`` deduces the same wheel speeds with every method and reports each
  method's difference from ``exact``: the part of the drift that is the integrator's alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from deduction.kinematics import METHODS, _increments, deduce, wheel_to_twist, wrap_angle
from deduction.metrics import ate
from deduction.trajectory import Trajectory


def one_step_errors(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(N,) position [m] and absolute heading [rad] error each step adds, from the true pose."""
    v, w = wheel_to_twist(traj.wheel_speeds, traj.wheel_radius, traj.track_width)
    dt = traj.dt
    s, dtheta = v * dt, w * dt
    start = traj.true[:-1]
    dx, dy = _increments(s, start[:, 2], dtheta, traj.method)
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

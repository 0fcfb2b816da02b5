"""TUM trajectory files (``timestamp tx ty tz qx qy qz qw``), the format evo reads.

Planar poses are written with z = 0 and a yaw-only quaternion (qx = qy = 0,
qz = sin(theta/2), qw = cos(theta/2)).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from deduction.kinematics import wrap_angle


def save_tum(path: str | Path, t: Any, poses: Any) -> None:
    """Write times (N,) [s] and planar poses (N, 3) [x, y, theta] as a TUM file."""
    times = np.asarray(t, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {p.shape}")
    if times.shape != (len(p),):
        raise ValueError(f"t must have shape ({len(p)},) like poses, got {times.shape}")
    if not (np.isfinite(times).all() and np.isfinite(p).all()):
        raise ValueError("t and poses must be finite")
    half = p[:, 2] / 2
    zeros = np.zeros(len(p))
    table = np.column_stack(
        [times, p[:, 0], p[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)]
    )
    np.savetxt(path, table, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")


def load_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file back as times (N,) and planar poses (N, 3) (yaw from the quaternion)."""
    table = np.loadtxt(path, comments="#", ndmin=2)
    if table.shape[1] != 8:
        raise ValueError(f"{path}: a TUM file has 8 columns, found {table.shape[1]}")
    qx, qy, qz, qw = table[:, 4], table[:, 5], table[:, 6], table[:, 7]
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return table[:, 0], np.column_stack([table[:, 1], table[:, 2], wrap_angle(yaw)])

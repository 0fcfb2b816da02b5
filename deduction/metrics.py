"""Drift metrics on (N, 3) pose arrays [x, y, theta] (true and deduced, same timestamps).

Formulas (positions p_i, headings theta_i, true path length D = sum |p_true,i+1 - p_true,i|):

- ``ate``: sqrt(mean_i |p_ded,i - p_true,i|^2), no alignment: both start at the same pose,
  so aligning would hide exactly the drift we measure. Equals evo's APE (translation part)
  RMSE without alignment.
- ``final_drift``: |p_ded,N - p_true,N| in metres and as a percentage of D (path length, not
  the chord: a robot that returns to its start has a chord of zero).
- ``heading_drift``: |wrap(theta_ded,N - theta_true,N)| in degrees per metre of D.
- ``rpe``: KITTI-style relative error over path segments of a given length: for every start i
  (every ``stride`` steps) and the first j with D(i, j) >= length, the relative motions
  T_true = T_true,i^-1 T_true,j and T_ded likewise; E = T_true^-1 T_ded. Reports the mean
  translation error |t(E)| / length in percent and rotation error |angle(E)| / length in deg/m.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from deduction.checks import integer, real_number
from deduction.kinematics import wrap_angle

# [m] the largest position coordinate the metrics take: far beyond any robot's path, and far
# enough below float64's range that no square of a difference overflows
MAX_POSITION = 1e9


def _poses(value: Any, name: str) -> np.ndarray:
    """``value`` as (N, 3) float64 poses, N >= 1: real numbers (not bools, strings or complex
    numbers), finite, positions within ``MAX_POSITION``; or a ``ValueError`` naming ``name``."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged
        raise ValueError(f"{name} must be poses of shape (N, 3), got {value!r:.80}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers of shape (N, 3), got {arr.dtype} values")
    arr = arr.astype(np.float64, copy=False)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if len(arr) == 0:
        raise ValueError(f"{name}: pose arrays are empty")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: pose arrays must be finite; found NaN or inf")
    if np.abs(arr[:, :2]).max() > MAX_POSITION:
        raise ValueError(
            f"{name}: positions must be within +-{MAX_POSITION:g} m, got "
            f"{float(np.abs(arr[:, :2]).max()):.3g}"
        )
    return arr


def _pair(true: Any, deduced: Any) -> tuple[np.ndarray, np.ndarray]:
    a, b = _poses(true, "true"), _poses(deduced, "deduced")
    if a.shape != b.shape:
        raise ValueError(
            f"true and deduced must both have shape (N, 3), got {a.shape} and {b.shape}"
        )
    return a, b


def path_length(poses: Any) -> float:
    """Length [m] of the path through the positions of (N, 3) poses."""
    p = _poses(poses, "poses")
    return float(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum())


def position_errors(true: Any, deduced: Any) -> np.ndarray:
    """(N,) distance [m] between deduced and true positions at each step."""
    a, b = _pair(true, deduced)
    return np.linalg.norm(b[:, :2] - a[:, :2], axis=1)


def ate(true: Any, deduced: Any) -> float:
    """Absolute trajectory error: RMSE [m] of the position error, no alignment.

    >>> ate([[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [1, 2, 0]])
    1.4142135623730951
    """
    err = position_errors(true, deduced)
    return float(np.sqrt(np.mean(err**2)))


def final_drift(true: Any, deduced: Any) -> tuple[float, float]:
    """Final position error [m] and the same as a percentage of the true path length."""
    a, b = _pair(true, deduced)
    error = float(np.linalg.norm(b[-1, :2] - a[-1, :2]))
    length = path_length(a)
    return error, (100.0 * error / length if length > 0 else 0.0)


def heading_drift(true: Any, deduced: Any) -> float:
    """Final heading error in degrees per metre of true path (0 for a path of length 0)."""
    a, b = _pair(true, deduced)
    length = path_length(a)
    error = abs(wrap_angle(b[-1, 2] - a[-1, 2]))
    return float(np.degrees(error) / length) if length > 0 else 0.0


def _relative(poses: np.ndarray, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative motion from pose i to pose j in frame i: (dx, dy) (k, 2) and dtheta (k,)."""
    d = poses[j, :2] - poses[i, :2]
    c, s = np.cos(poses[i, 2]), np.sin(poses[i, 2])
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    return local, poses[j, 2] - poses[i, 2]


def rpe(true: Any, deduced: Any, length: float = 1.0, stride: int = 1) -> dict[str, float]:
    """KITTI-style relative pose error over true path segments of ``length`` metres.

    Returns ``{"translation_pct", "rotation_deg_per_m", "segments"}``; with no segment of
    that length in the path, the errors are NaN and ``segments`` is 0.
    """
    a, b = _pair(true, deduced)
    if not real_number(length, "length", unit="m") > 0:
        raise ValueError(f"length must be > 0, got {length!r}")
    stride = min(integer(stride, "stride", 1), len(a))  # a longer one has the first start only
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1))])
    starts = np.arange(0, len(a), stride)
    ends = np.searchsorted(dist, dist[starts] + length)
    ok = ends < len(a)
    starts, ends = starts[ok], ends[ok]
    # a length below the rounding of the distance travelled so far ends where it starts
    ok = dist[ends] > dist[starts]
    starts, ends = starts[ok], ends[ok]
    if len(starts) == 0:
        return {"translation_pct": float("nan"), "rotation_deg_per_m": float("nan"), "segments": 0}
    t_true, r_true = _relative(a, starts, ends)
    t_ded, r_ded = _relative(b, starts, ends)
    # E = T_true^-1 T_ded: translation rotated into the true relative frame, angle difference.
    c, s = np.cos(r_true), np.sin(r_true)
    diff = t_ded - t_true
    e_t = np.stack([c * diff[:, 0] + s * diff[:, 1], -s * diff[:, 0] + c * diff[:, 1]], axis=1)
    e_r = wrap_angle(r_ded - r_true)
    seg = dist[ends] - dist[starts]
    return {
        "translation_pct": float(np.mean(np.linalg.norm(e_t, axis=1) / seg) * 100.0),
        "rotation_deg_per_m": float(np.mean(np.degrees(np.abs(e_r)) / seg)),
        "segments": int(len(starts)),
    }


def drift_summary(true: Any, deduced: Any) -> dict[str, float]:
    """All scalar drift metrics of one run, for tables."""
    final_m, final_pct = final_drift(true, deduced)
    return {
        "ate_m": ate(true, deduced),
        "final_drift_m": final_m,
        "final_drift_pct": final_pct,
        "heading_drift_deg_per_m": heading_drift(true, deduced),
        "path_length_m": path_length(true),
    }

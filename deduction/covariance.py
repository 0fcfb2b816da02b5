"""Odometry covariance: how uncertain the deduced pose is, propagated every step.

Wheel error model. After Chong & Kleeman (1997, "Accurate odometry and error modelling for a
mobile robot", ICRA; the model of Siegwart & Nourbakhsh's *Introduction to Autonomous Mobile
Robots*, sec. 5.2.4): in a control period the left and right wheels travel d_L = w_L r_L dt
and d_R = w_R r_R dt [m], and the odometry's measure of each travel has an independent,
zero-mean error of variance

    var(d_L) = k_L |d_L| + floor + k_accel (d_L - d_L,prev)^2      (likewise for the right)

- ``k_L``, ``k_R`` [m, i.e. m^2 per metre rolled]: Chong & Kleeman's random walk in the
  distance each wheel rolls (uneven floor, steady creep);
- ``floor`` [m^2 per period]: a variance whatever the speed;
- ``k_accel`` [-]: slip while the wheel speeds up or slows down (a motor's torque beyond what
  friction carries): the variance of the slipped share of the change of the per-period travel
  from the period before (the robot is at rest before an episode starts);
- ``encoder`` [m^2]: the variance of each wheel's *current* count residual. An incremental
  encoder's count is the wheel angle rounded down to a tick, so a period's travel is wrong by
  the new residual minus the old one and the residuals do not accumulate (a tick of travel q
  gives about q^2 / 12; the fit finds the larger non-accumulating error the tyres add).

Propagation. The error state x = [pose error (x [m], y [m], theta [rad]); left and right count
residuals [m]] follows the integrator of ``method`` (``paper``, ``euler``, ``midpoint``,
``exact``, as in ``deduction.kinematics``), linearised at the deduced pose:

    x' = A x + B n,   A = [[F, -G], [0, 0]],   B = [[G, G], [0, I]],
    n = (travel noise L, R; new residuals L, R),   S' = A S A^T + B diag(var n) B^T

with F = d(pose')/d(pose) = [[1, 0, -dy], [0, 1, dx], [0, 0, 1]] ((dx, dy) the step's position
increment; the same for every method, since turning the start heading turns the increment) and
G = d(pose')/d(d_L, d_R) through s = (d_L + d_R)/2 and dtheta = (d_R - d_L)/L. The pose
covariance P is S's top-left 3x3 block; S starts at zero (an episode starts at the true pose
with the wheel angles at zero). P is linear in the parameters, which is what the calibration
(``deduction.error_calibration``) uses.

Consistency is judged by the normalised estimation error squared (Bar-Shalom, Li & Kirubarajan,
*Estimation with Applications to Tracking and Navigation*, 2001, sec. 5.4):
NEES = e^T P^-1 e with e = deduced - true (heading wrapped). For a consistent model, the mean
NEES of M independent runs times M is chi-square with 3M degrees of freedom; ``nees_bounds``
gives the two-sided interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from deduction.checks import integer, real_number
from deduction.covariance_kernel import cholesky_nees, covariance_run
from deduction.kinematics import (
    METHODS,
    SMALL_TURN,
    check_method,
    check_track_width,
    check_wheel_radius,
    position_increments,
    wrap_angle,
)
from deduction.trajectory import Trajectory

DIM = 3  # x, y, theta
PARAM_UNITS = (
    ("k_left", "m"),
    ("k_right", "m"),
    ("floor", "m^2"),
    ("encoder", "m^2"),
    ("k_accel", "-"),
)
PARAMS = len(PARAM_UNITS)
STATE = 5  # the propagated error state: x, y, theta and the two encoders' count residuals
# A covariance whose smallest eigenvalue is below this fraction of its largest counts as
# singular: its NEES is NaN (at the start, or while a robot has not yet moved in 3 dimensions).
SINGULAR_RATIO = 1e-12
# Each parameter's largest accepted value: a travel error of a kilometre per metre rolled is far
# beyond any robot, and values near float64's range turned the covariance into NaN.
MAX_PARAM = 1e6


@dataclass(frozen=True)
class WheelErrorModel:
    """Per-wheel travel error, var(d) = k |d| + floor + k_accel (d - d_prev)^2 per period
    (Chong & Kleeman 1997, with slip while accelerating), and the variance of the encoders'
    current count residual (see the module's docstring).

    Attributes:
        k_left: [m] variance of the left wheel's travel per metre it rolls (m^2 / m).
        k_right: [m] the same for the right wheel.
        floor: [m^2] variance of each wheel's travel per control period, whatever the speed.
        encoder: [m^2] variance of each wheel's current count residual (not accumulated).
        k_accel: [-] variance of a wheel's travel per squared metre its per-period travel
            changes by from the period before (slip while speeding up or slowing down).
    """

    k_left: float
    k_right: float
    floor: float = 0.0
    encoder: float = 0.0
    k_accel: float = 0.0

    def __post_init__(self) -> None:
        for name, unit in PARAM_UNITS:
            value = real_number(getattr(self, name), name, unit=unit)
            if not 0 <= value <= MAX_PARAM:
                raise ValueError(f"{name} must be in [0, {MAX_PARAM:g}] [{unit}], got {value!r}")
            object.__setattr__(self, name, value)
        if self.k_left == self.k_right == self.floor == self.k_accel == 0:
            raise ValueError(
                "a WheelErrorModel needs k_left, k_right, floor or k_accel > 0 (the covariance "
                "would not grow)"
            )

    def as_array(self) -> np.ndarray:
        """(k_left, k_right, floor, encoder, k_accel) as a float64 array."""
        return np.array([self.k_left, self.k_right, self.floor, self.encoder, self.k_accel])


# Calibrated per robot, by maximum likelihood (``deduction.error_calibration``) on the training
# seeds 0..39 of ``benchmarks.calibrate_error_model``'s smooth random drive (empty scene,
# 200 periods, ``paper`` method, one 200-period window per run), printed to 4 digits by
#     python -m benchmarks.calibrate_error_model --preset default --seeds 40 [--robot NAME]
# ("default" is DiffDrive-v0's own robot, the catalogue's "dani"). Standard errors: default
# k_right 4.5e-6, encoder 2.1e-6, k_accel 0.018; turtlebot3_burger k_right 1.2e-6, floor
# 3.9e-9, encoder 1.5e-7, k_accel 0.0071; turtlebot3_waffle_pi encoder 1.5e-7, k_accel
# 0.0037. Their error is mostly slip while accelerating and a bounded tyre error, not a random
# walk in the distance rolled: the models are calibrated at the 10 s horizon. (pioneer3dx is
# missing: at its speed the drive reaches the arena's walls.)
ERROR_MODELS: dict[str, WheelErrorModel] = {
    "default": WheelErrorModel(
        k_left=0.0, k_right=6.067e-7, floor=0.0, encoder=5.734e-6, k_accel=0.05328
    ),
    "turtlebot3_burger": WheelErrorModel(
        k_left=0.0, k_right=9.725e-8, floor=5.562e-10, encoder=1.295e-7, k_accel=0.02531
    ),
    "turtlebot3_waffle_pi": WheelErrorModel(
        k_left=0.0, k_right=0.0, floor=0.0, encoder=8.22e-8, k_accel=0.02277
    ),
}


def error_model_of(value: WheelErrorModel | str) -> WheelErrorModel:
    """A ``WheelErrorModel`` given as one or as the name of a calibrated one in
    ``ERROR_MODELS``; a ``ValueError`` otherwise."""
    if isinstance(value, WheelErrorModel):
        return value
    if isinstance(value, str) and value in ERROR_MODELS:
        return ERROR_MODELS[value]
    raise ValueError(
        f"error_model must be a WheelErrorModel or one of {sorted(ERROR_MODELS)}, got {value!r}"
    )


def step_jacobians(
    theta: np.ndarray,
    d_left: np.ndarray,
    d_right: np.ndarray,
    track_width: Any,
    method: str = "paper",
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of one integration step at start headings ``theta`` (N,) [rad].

    Args:
        theta: (N,) start headings [rad].
        d_left: (N,) left wheel travels of the step [m].
        d_right: (N,) right wheel travels of the step [m].
        track_width: [m], a scalar or (N,).
        method: the integrator (``deduction.kinematics.METHODS``).

    Returns:
        F (N, 3, 3) = d(pose') / d(pose) and G (N, 3, 2) = d(pose') / d(d_left, d_right).
    """
    check_method(method)
    theta, d_l, d_r = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (theta, d_left, d_right))
    )
    track = np.asarray(track_width, dtype=np.float64)
    s, dth = (d_l + d_r) / 2, (d_r - d_l) / track
    dx, dy = position_increments(s, theta, dth, method)
    # partial derivatives of the position increment by s and by dtheta
    if method == "exact":
        th1 = theta + dth
        turning = np.abs(dth) >= SMALL_TURN
        safe = np.where(turning, dth, 1.0)
        mid = theta + dth / 2
        ds = (
            np.where(turning, (np.sin(th1) - np.sin(theta)) / safe, np.cos(mid)),
            np.where(turning, (np.cos(theta) - np.cos(th1)) / safe, np.sin(mid)),
        )
        dd = (
            np.where(turning, (s * np.cos(th1) - dx) / safe, -s * np.sin(mid) / 2),
            np.where(turning, (s * np.sin(th1) - dy) / safe, s * np.cos(mid) / 2),
        )
    else:
        lead = {"paper": 1.0, "euler": 0.0, "midpoint": 0.5}[method]  # phi = theta + lead dth
        phi = theta + lead * dth
        ds = np.cos(phi), np.sin(phi)
        dd = -lead * s * np.sin(phi), lead * s * np.cos(phi)
    n = theta.shape
    f = np.zeros((*n, 3, 3))
    f[..., 0, 0] = f[..., 1, 1] = f[..., 2, 2] = 1.0
    f[..., 0, 2], f[..., 1, 2] = -dy, dx
    g = np.empty((*n, 3, 2))
    for row in (0, 1):  # ds/dd_l = ds/dd_r = 1/2; ddtheta/dd_l = -1/L, ddtheta/dd_r = 1/L
        g[..., row, 0] = ds[row] / 2 - dd[row] / track
        g[..., row, 1] = ds[row] / 2 + dd[row] / track
    g[..., 2, 0], g[..., 2, 1] = -1.0 / track, 1.0 / track
    return f, g


def wheel_variances(
    params: np.ndarray, d_left: Any, d_right: Any, prev_left: Any, prev_right: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Variances [m^2] of the (left, right) travels of a step under (..., 5) parameters."""
    k_l, k_r, floor, k_a = params[..., 0], params[..., 1], params[..., 2], params[..., 4]
    var_l = k_l * np.abs(d_left) + floor + k_a * np.subtract(d_left, prev_left) ** 2
    var_r = k_r * np.abs(d_right) + floor + k_a * np.subtract(d_right, prev_right) ** 2
    return var_l, var_r


def augmented_jacobians(f: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (..., 5, 5) and B (..., 5, 4) of the augmented error state [pose error; encoder
    residuals (left, right)]: x' = A x + B [travel noise (2); new residuals (2)], since a step's
    travel error is its noise plus the new residual minus the old one."""
    n = f.shape[:-2]
    a = np.zeros((*n, STATE, STATE))
    a[..., :3, :3], a[..., :3, 3:] = f, -g
    b = np.zeros((*n, STATE, 4))
    b[..., :3, :2] = b[..., :3, 2:] = g
    b[..., 3, 2] = b[..., 4, 3] = 1.0
    return a, b


def propagate(
    state: Any,
    theta: Any,
    travels: tuple[Any, Any],
    previous: tuple[Any, Any],
    track_width: Any,
    model: WheelErrorModel | Any,
    method: str = "paper",
) -> np.ndarray:
    """One step of the odometry's error covariance for N robots.

    The state is the (N, 5, 5) covariance of [x, y, theta, left residual, right residual]
    (zero at an episode's start); the pose covariance to report is ``state[..., :3, :3]``.

    Args:
        state: (N, 5, 5) covariances before the step.
        theta: (N,) deduced start headings [rad] (where the step is linearised).
        travels: (d_left, d_right), each (N,), the measured wheel travels of the step [m].
        previous: the same of the step before (zeros at the start: the robot was at rest).
        track_width: [m], a scalar or (N,).
        model: a ``WheelErrorModel``, or an (N, 5) array of per-robot parameters in the
            order of ``WheelErrorModel.as_array``.
        method: the integrator the deduction uses.

    Returns:
        (N, 5, 5) covariances after the step.
    """
    d_left, d_right = travels
    f, g = step_jacobians(theta, d_left, d_right, track_width, method)
    a, b = augmented_jacobians(f, g)
    params = model.as_array() if isinstance(model, WheelErrorModel) else np.asarray(model)
    var_l, var_r = wheel_variances(params, d_left, d_right, *previous)
    enc = params[..., 3]
    q = np.stack(np.broadcast_arrays(var_l, var_r, enc, enc), axis=-1)  # diag of the noise
    out = a @ np.asarray(state, dtype=np.float64) @ np.swapaxes(a, -1, -2)
    out += (b * q[..., None, :]) @ np.swapaxes(b, -1, -2)
    return (out + np.swapaxes(out, -1, -2)) / 2  # symmetric to rounding


def unit_covariances(
    headings: np.ndarray,
    d_left: np.ndarray,
    d_right: np.ndarray,
    track_width: float,
    method: str,
    before: tuple[float, float] | None = None,
) -> np.ndarray:
    """(N+1, 5, 3, 3): the pose covariance along a run for each unit parameter alone (in the
    order of ``WheelErrorModel.as_array``); it is linear in the parameters, so
    P = sum_i params[i] out[:, i].

    ``before``: the travels of the step before the run, for a window cut from the middle of a
    run, which also starts with the encoders' unknown residuals. ``None``: an episode's start
    (at rest, the wheel angles 0).
    """
    n = len(d_left)
    f, g = step_jacobians(headings[:n], d_left, d_right, track_width, method)
    a, b = augmented_jacobians(f, g)
    prev_l = np.concatenate([[0.0 if before is None else before[0]], d_left[:-1]])
    prev_r = np.concatenate([[0.0 if before is None else before[1]], d_right[:-1]])
    q = np.zeros((n, PARAMS, 4))  # per step and unit parameter: the diagonal of the noise
    for i in (0, 1, 2, 4):
        unit = np.zeros(PARAMS)
        unit[i] = 1.0
        q[:, i, 0], q[:, i, 1] = wheel_variances(unit, d_left, d_right, prev_l, prev_r)
    q[:, 3, 2:] = 1.0
    state = np.zeros((PARAMS, STATE, STATE))
    if before is not None:
        state[3, 3, 3] = state[3, 4, 4] = 1.0
    out = np.zeros((n + 1, PARAMS, 3, 3))
    for k in range(n):
        state = a[k] @ state @ a[k].T + (b[k][None] * q[k][:, None, :]) @ b[k].T
        out[k + 1] = state[:, :3, :3]
    return out


def covariance_along(traj: Trajectory, model: WheelErrorModel) -> np.ndarray:
    """(N+1, 3, 3) covariance of a recorded run's deduced poses, zero at the start.

    Linearised at ``traj.deduced`` with the wheel speeds the deduction used (measured, or
    commanded for ``source="commanded"``), radii, track width and method, as
    ``DeadReckoning(error_model=model)`` reports it step by step.
    """
    if not isinstance(model, WheelErrorModel):
        raise ValueError(f"model must be a WheelErrorModel, got {type(model).__name__}")
    d_l, d_r = wheel_travels(traj)
    units = unit_covariances(traj.deduced[:, 2], d_l, d_r, traj.track_width, traj.method)
    return np.einsum("i,kiab->kab", model.as_array(), units)


def wheel_travels(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(N,) left and right wheel travels [m] of each step of ``traj`` (w r dt), from the wheel
    speeds its deduction used."""
    r_l, r_r = check_wheel_radius(traj.wheel_radius)
    check_track_width(traj.track_width)
    speeds = traj.wheel_speeds_cmd if traj.source == "commanded" else traj.wheel_speeds
    ws, dt = np.asarray(speeds, dtype=np.float64), traj.dt
    return ws[:, 0] * r_l * dt, ws[:, 1] * r_r * dt


def pose_errors(deduced: Any, true: Any) -> np.ndarray:
    """(..., 3) deduced minus true pose, the heading difference wrapped to (-pi, pi]."""
    e = np.asarray(deduced, dtype=np.float64) - np.asarray(true, dtype=np.float64)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def nees(error: Any, cov: Any) -> np.ndarray:
    """Normalised estimation error squared e^T P^-1 e of (..., 3) errors and (..., 3, 3)
    covariances; NaN where P is singular (smallest eigenvalue below ``SINGULAR_RATIO`` times
    the largest, or not positive), e.g. at the start of a run where P = 0."""
    e = np.asarray(error, dtype=np.float64)
    p = np.asarray(cov, dtype=np.float64)
    if e.shape[-1:] != (DIM,) or p.shape != (*e.shape, DIM):
        raise ValueError(f"error must be (..., 3) and cov (..., 3, 3), got {e.shape}, {p.shape}")
    eig = np.linalg.eigvalsh(p)
    ok = eig[..., 0] > SINGULAR_RATIO * np.maximum(eig[..., -1], 0) + 0.0
    safe = np.where(ok[..., None, None], p, np.eye(DIM))
    x = np.linalg.solve(safe, e[..., None])[..., 0]
    return np.where(ok, np.einsum("...i,...i->...", e, x), np.nan)


def nees_along(traj: Trajectory, model: WheelErrorModel) -> np.ndarray:
    """(N+1,) NEES of a recorded run's deduced poses against its true ones; NaN while the
    covariance is singular: at step 0 (P = 0) and after step 1 (the two wheels' errors span
    only two of the three dimensions), so a run's NEES starts at step 2."""
    cov = covariance_along(traj, model)
    return nees(pose_errors(traj.deduced, traj.true), cov)


def final_nees(traj: Trajectory, model: WheelErrorModel) -> float:
    """The NEES of a run's last deduced pose (NaN for a run too short or too still for a
    regular covariance), by the compiled kernel and a Cholesky factor in plain loops: the same
    bits on every machine (``nees_along`` uses numpy's linear algebra)."""
    if not isinstance(model, WheelErrorModel):
        raise ValueError(f"model must be a WheelErrorModel, got {type(model).__name__}")
    check_method(traj.method)
    d_l, d_r = wheel_travels(traj)
    state = covariance_run(
        np.ascontiguousarray(traj.deduced[:-1, 2]),
        np.column_stack([d_l, d_r]),
        1.0 / traj.track_width,
        model.as_array(),
        METHODS.index(traj.method),
    )
    error = pose_errors(traj.deduced[-1], traj.true[-1])
    return float(cholesky_nees(error, np.ascontiguousarray(state[:3, :3])))


def chi2_quantile(p: float, dof: float) -> float:
    """The p-quantile of the chi-square distribution with ``dof`` degrees of freedom, by
    Wilson & Hilferty's (1931) cube-root normal approximation,
    dof (1 - 2/(9 dof) + z_p sqrt(2/(9 dof)))^3 (z_p the normal quantile): within 0.5 % of
    the exact quantile for p in [0.025, 0.975] and dof >= 30 (``tests/deduction``)."""
    p = real_number(p, "p")
    dof = real_number(dof, "dof")
    if not 0 < p < 1:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    if not dof > 0:
        raise ValueError(f"dof must be > 0, got {dof!r}")
    c = 2 / (9 * dof)
    return dof * max(1 - c + NormalDist().inv_cdf(p) * math.sqrt(c), 0.0) ** 3


def nees_bounds(runs: int, confidence: float = 0.95, dim: int = DIM) -> tuple[float, float]:
    """Two-sided ``confidence`` interval of the mean NEES of ``runs`` independent runs under a
    consistent model: chi2 quantiles of (1 -+ confidence)/2 with dim * runs degrees of freedom,
    divided by ``runs`` (Bar-Shalom et al. 2001, sec. 5.4.2)."""
    runs = integer(runs, "runs", 1)
    dim = integer(dim, "dim", 1)
    confidence = real_number(confidence, "confidence")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    tail = (1 - confidence) / 2
    dof = dim * runs
    return chi2_quantile(tail, dof) / runs, chi2_quantile(1 - tail, dof) / runs

"""Calibration of the deduction model's parameters: least squares and UMBmark.

The paper "kept improving the model's important parameters"; these are the tools for that.

``calibrate(traj)`` fits the effective wheel radii (r_L, r_R) and track width L to measured
wheel speeds and true poses. Per step k (contact steps are left out: slip is not odometry):
the true heading change dtheta_k and the arc length s_k = chord_k (dtheta_k / 2) /
sin(dtheta_k / 2) (signed by the direction of travel) satisfy

    s_k = (r_L w_L + r_R w_R) dt / 2,     L dtheta_k = (r_R w_R - r_L w_L) dt,

linear in (r_L, r_R) and then in L. Turning in both directions (or with clearly different
curvatures) is needed to tell the radii apart: the result carries each parameter's standard
error, and a fit with a relative standard error above ``MAX_RELATIVE_STD`` is refused.

``umbmark(env)`` is Borenstein & Feng's (1996) bidirectional square test: the robot drives a
square by its own odometry (nominal parameters, ``exact`` method) five times clockwise and five
times counter-clockwise in the empty scene, and the true end positions' offsets from the start
give E_max,syst, the larger of the two clusters' centre-of-gravity distances. E_d (the ratio of
the right to the left wheel diameter, mean diameter kept) and E_b (actual over nominal track
width) are then fitted to the ten end offsets by Gauss-Newton least squares over the kinematic
model of the runs (the odometry-driven wheel speeds are logged), which agrees with Borenstein
& Feng's closed-form estimates to first order and stays exact for large errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from deduction.checks import integer, real_number
from deduction.kinematics import deduce, wrap_angle
from deduction.trajectory import Trajectory

if TYPE_CHECKING:  # the fitting needs numpy only; running UMBmark needs an env
    import gymnasium as gym


# Refuse a fit whose relative standard error (std / estimate) of r_L, r_R or L exceeds this.
# Measured with calibrate on contact-free runs of the default preset (encoder ticks, noise,
# finite friction) with wheel_radius_error (0.01, -0.01) and track_width_error 0.03, as
# largest relative std -> actual relative error:
#   figure eights (the tests' _weave), 400 and 800 steps, 3 seeds:   0.21-0.36 % -> <= 0.07 %
#   figure eights of 50- or 100-step lobes, 200 steps:               0.57-0.66 % -> <= 0.07 %
#   two left turns, (0.3, 0.4) / (0.4, 0.45) alternating every 2 s:  18-20 % (radii 1.2-1.4 %)
#                                                                    -> L 26-31 %, radii 3 %
#   one circle (0.3, 0.4), 200-400 steps:                            19-28 % -> 11-98 %
#   random commands held 1 s, 200 and 400 steps:                     2.0 and 0.76 % -> 2.0-2.1 %
# The std is pessimistic for good runs (encoder quantization makes per-step residuals
# anti-correlated: their errors are 0.1-0.3 std) and about right for poor ones (about 2 std).
# 0.5 % passes 400-step figure eights (margin 1.4x; 200-step ones are refused: drive longer)
# and refuses the poor runs above, whose errors exceed the 0.5 % the tests ask of a
# calibration. In the ideal preset (no noise) the runs above have relative std < 1e-5.
MAX_RELATIVE_STD = 0.005


@dataclass(frozen=True)
class Calibration:
    """Effective parameters for deduction: use them as ``DeadReckoning(wheel_radius=...,
    track_width=...)`` or in ``deduce``.

    Attributes:
        wheel_radius: effective (r_L, r_R) [m].
        track_width: effective L [m].
        steps_used: steps (or, for UMBmark, env steps of all runs) the fit used.
        rms_residual_m: RMS of the fit's residuals [m].
        wheel_radius_std: standard errors of (r_L, r_R) [m] from the least-squares covariance
            and the residuals (NaN if unknown).
        track_width_std: standard error of L [m], including what the radii's uncertainty
            contributes (NaN if unknown).
    """

    wheel_radius: tuple[float, float]
    track_width: float
    steps_used: int = 0
    rms_residual_m: float = 0.0
    wheel_radius_std: tuple[float, float] = (math.nan, math.nan)
    track_width_std: float = math.nan

    @property
    def relative_std(self) -> tuple[float, float, float]:
        """Standard errors over estimates of (r_L, r_R, L)."""
        (r_l, r_r), (s_l, s_r) = self.wheel_radius, self.wheel_radius_std
        return (s_l / abs(r_l), s_r / abs(r_r), self.track_width_std / abs(self.track_width))


def _check_trajectory(traj: Trajectory, min_speed: float) -> None:
    """Refuse input that would make the fit return nonsense, saying what is wrong."""
    missing = [k for k in ("t", "true", "wheel_speeds", "collision") if not hasattr(traj, k)]
    if missing:
        raise ValueError(
            f"calibrate needs a deduction.Trajectory (t, true, wheel_speeds, collision), got a "
            f"{type(traj).__name__} without {', '.join(missing)}"
        )
    t, true, ws = (np.asarray(a) for a in (traj.t, traj.true, traj.wheel_speeds))
    n = len(ws)
    if n < 10:
        raise ValueError(f"calibrate needs at least 10 steps, got {n}")
    shapes = {
        "t": (t.shape, (n + 1,)),
        "true": (true.shape, (n + 1, 3)),
        "wheel_speeds": (ws.shape, (n, 2)),
        "collision": (np.shape(traj.collision), (n,)),
    }
    for name, (got, want) in shapes.items():
        if got != want:
            raise ValueError(
                f"trajectory {name} must have shape {want} for {n} steps of wheel speeds, got {got}"
            )
    for name, arr in (("timestamps", t), ("true poses", true), ("wheel speeds", ws)):
        bad = ~np.isfinite(arr).reshape(len(arr), -1).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            where = (
                f"t[{k}] is {float(arr[k])!r}" if arr.ndim == 1 else f"row {k} is {arr[k].tolist()}"
            )
            raise ValueError(f"{name} must be finite: {where} ({int(bad.sum())} non-finite rows)")
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0]) + 1
        raise ValueError(
            f"timestamps must increase: t[{k}]={float(t[k])!r} <= "
            f"t[{k - 1}]={float(t[k - 1])!r} ({len(back)} steps of dt <= 0)"
        )
    if real_number(min_speed, "min_speed", unit="rad/s") < 0:
        raise ValueError(f"min_speed must be >= 0 [rad/s], got {min_speed!r}")


def calibrate(
    traj: Trajectory, min_speed: float = 0.5, max_relative_std: float = MAX_RELATIVE_STD
) -> Calibration:
    """Least-squares effective (r_L, r_R) and L from a Trajectory's wheel speeds and true poses.

    Steps in contact and steps with both wheels slower than ``min_speed`` rad/s are left out.
    The standard errors come from the covariance of each linear fit, s^2 (A^T A)^-1 with s^2
    the residual variance; L's also carries the radii's covariance through the fit of L.

    Args:
        traj: the run, e.g. ``DeadReckoning(...).trajectory()``.
        min_speed: [rad/s] steps with both wheels slower are left out.
        max_relative_std: refuse the fit when any standard error exceeds this fraction of its
            estimate (default ``MAX_RELATIVE_STD``; ``math.inf`` accepts any fit).

    Raises:
        ValueError: on non-finite or mis-shaped input or timestamps that do not increase; if
            too few usable steps remain; or if they do not excite both wheels independently
            (straight driving, or turns of one curvature only, cannot separate r_L from r_R).
    """
    _check_trajectory(traj, min_speed)
    if not real_number(max_relative_std, "max_relative_std", allow_inf=True) > 0:
        raise ValueError(f"max_relative_std must be > 0 (or math.inf), got {max_relative_std!r}")
    min_speed, max_relative_std = float(min_speed), float(max_relative_std)
    true = np.asarray(traj.true, dtype=np.float64)
    ws = np.asarray(traj.wheel_speeds, dtype=np.float64)
    dt = np.diff(np.asarray(traj.t, dtype=np.float64))
    dtheta, arc = _step_arcs(true)
    use = ~np.asarray(traj.collision, dtype=bool) & (np.abs(ws).max(axis=1) >= min_speed)
    n = int(use.sum())
    if n < 10:
        raise ValueError(f"only {n} usable steps (free motion, moving): need 10")
    a = np.column_stack([ws[use, 0] * dt[use] / 2, ws[use, 1] * dt[use] / 2])
    if np.linalg.cond(a) > 1e4:
        raise ValueError(
            "the wheel speeds do not separate the two wheels (straight driving only?): "
            "calibrate needs turns"
        )
    radii, *_ = np.linalg.lstsq(a, arc[use], rcond=None)
    r_l, r_r = float(radii[0]), float(radii[1])
    th = dtheta[use]
    if not np.any(np.abs(th) > 1e-9):
        raise ValueError("the trajectory never turns: the track width cannot be fitted")
    if r_l <= 0 or r_r <= 0:
        raise ValueError(
            f"the fitted wheel radii ({r_l:.4g}, {r_r:.4g}) m are not positive: the true poses "
            "do not follow the wheel speeds (wrong units, or poses from another run?)"
        )
    w_l, w_r = ws[use, 0] * dt[use], ws[use, 1] * dt[use]
    cal = _fit_track(a, radii, arc[use], th, w_l, w_r)
    _check_excitation(
        cal,
        max_relative_std,
        "the run does not excite the parameters enough; drive turns of clearly different "
        "curvature, or in both directions (a figure eight), and longer",
    )
    return cal


def _step_arcs(true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step of the true poses: the heading change and the signed arc length of the path
    (the chord, negative when driving backwards, lengthened to the arc of that turn)."""
    dtheta = wrap_angle(np.diff(true[:, 2]))
    d = np.diff(true[:, :2], axis=0)
    mid = true[:-1, 2] + dtheta / 2
    forward = d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)
    chord = np.linalg.norm(d, axis=1) * np.sign(forward)
    half = dtheta / 2
    safe = np.where(np.abs(half) < 1e-12, 1.0, half)
    arc = np.where(np.abs(half) < 1e-12, chord, chord * safe / np.sin(safe))
    return dtheta, arc


def _fit_track(
    a: np.ndarray,
    radii: np.ndarray,
    arc: np.ndarray,
    th: np.ndarray,
    w_l: np.ndarray,
    w_r: np.ndarray,
) -> Calibration:
    """Given the fitted radii (``a @ radii`` ~ ``arc``), the track width from the heading
    changes ``th`` and the wheel angles ``w_l``, ``w_r`` of the used steps, and the fit's
    standard errors."""
    r_l, r_r = float(radii[0]), float(radii[1])
    n = len(th)
    b = r_r * w_r - r_l * w_l
    thth = float(np.dot(th, th))
    track = float(np.dot(b, th) / thth)
    if track <= 0:
        raise ValueError(
            f"the fitted track width {track:.4g} m is not positive: the true headings turn "
            "against the wheel speeds (left and right swapped?)"
        )
    res_arc = a @ radii - arc
    res_turn = track * th - b
    # Standard errors: radii from s^2 (A^T A)^-1; L = (b . th) / (th . th) has variance
    # s_L^2 / (th . th) from its own residuals plus g^T cov_r g, g = dL / d(r_L, r_R).
    cov_r = float(np.dot(res_arc, res_arc)) / (n - 2) * np.linalg.inv(a.T @ a)
    g = np.array([-np.dot(w_l, th), np.dot(w_r, th)]) / thth
    var_track = float(np.dot(res_turn, res_turn)) / (n - 1) / thth + float(g @ cov_r @ g)
    return Calibration(
        wheel_radius=(r_l, r_r),
        track_width=track,
        steps_used=n,
        rms_residual_m=float(np.sqrt(np.mean(np.concatenate([res_arc, res_turn]) ** 2))),
        wheel_radius_std=(float(np.sqrt(cov_r[0, 0])), float(np.sqrt(cov_r[1, 1]))),
        track_width_std=float(np.sqrt(var_track)),
    )


def _check_excitation(cal: Calibration, max_relative_std: float, hint: str) -> None:
    """Refuse a fit whose relative standard errors exceed ``max_relative_std``."""
    rel = cal.relative_std
    if max(rel) > max_relative_std:
        raise ValueError(
            "the fit is too uncertain to use: relative standard errors "
            f"r_L {100 * rel[0]:.2g} %, r_R {100 * rel[1]:.2g} %, L {100 * rel[2]:.2g} % "
            f"(allowed: {100 * max_relative_std:.2g} %; estimates r = ({cal.wheel_radius[0]:.5f}, "
            f"{cal.wheel_radius[1]:.5f}) m, L = {cal.track_width:.4f} m): {hint}"
        )


class _TouchedWall(Exception):
    """A UMBmark run touched a wall."""


@dataclass(frozen=True)
class UMBmarkResult:
    """Borenstein & Feng's measures and the calibration they imply.

    Attributes:
        e_max_syst: max of the cw and ccw centre-of-gravity distances from the start [m].
        e_d: fitted ratio of actual right to left wheel diameter.
        e_b: fitted ratio of actual to nominal track width.
        calibration: effective (r_L, r_R) and L implied by e_d and e_b.
        cw_offsets, ccw_offsets: (runs, 2) true end offsets from the start [m].
        side: square side [m].
        trajectories: every run, clockwise first.
    """

    e_max_syst: float
    e_d: float
    e_b: float
    calibration: Calibration
    cw_offsets: np.ndarray
    ccw_offsets: np.ndarray
    side: float
    trajectories: tuple[Trajectory, ...]


def _drive_square(
    env: gym.Env,
    start: tuple[float, float, float],
    side: float,
    turn: float,
    speed: float,
    seed: int,
) -> Trajectory:
    """Drive a square by odometry (info["odometry"]["pose"]); ``turn`` is +1 ccw, -1 cw."""
    obs, info = env.reset(seed=seed, options={"start_pose": list(start)})
    max_steps = int(60 * side / speed) + 4000
    steps = 0

    def act(left: float, right: float) -> dict:
        nonlocal info, steps
        steps += 1
        if steps > max_steps:
            raise RuntimeError("UMBmark run did not finish: the robot is stuck")
        if info["collision"]:
            raise _TouchedWall
        info = env.step(np.array([left, right], dtype=np.float32))[4]
        return info

    for leg in range(4):
        heading = start[2] + turn * leg * math.pi / 2
        origin = info["odometry"]["pose"][:2].copy()
        direction = np.array([math.cos(heading), math.sin(heading)])
        while True:  # drive the leg, holding the odometry heading
            pose = info["odometry"]["pose"]
            done = float((pose[:2] - origin) @ direction)
            remaining = side - done
            if remaining <= 0.0005:
                break
            v = min(speed, max(0.02, 2.0 * remaining))
            w = float(np.clip(3.0 * wrap_angle(heading - pose[2]), -0.1, 0.1))
            act(v - w, v + w)
        target = heading + turn * math.pi / 2
        while True:  # turn in place to the next leg's heading
            err = wrap_angle(target - info["odometry"]["pose"][2])
            # One encoder tick turns the odometry by about r (2 pi / ticks) / L (4 mrad at the
            # defaults): stop within 2 mrad or on overshoot; the fit sees the logged speeds.
            if abs(err) < 2e-3 or err * turn < 0:
                break
            w = float(np.clip(1.5 * err, -0.25, 0.25))
            w = math.copysign(max(abs(w), 0.01), w)
            act(-w, w)
    for _ in range(10):  # come to rest
        act(0.0, 0.0)
    return env.trajectory()


def _square_runs(
    odo: gym.Env,
    side: float,
    runs: int,
    speed: float,
    seed: int,
    bounds: tuple[float, float, float, float],
) -> tuple[list[Trajectory], dict[str, np.ndarray]]:
    """Both directions, ``runs`` each, on a square centred in the arena; ([], {}) if a run
    touches a wall (UMBmark then retries a smaller square)."""
    cx, cy = (bounds[0] + bounds[2]) / 2, (bounds[1] + bounds[3]) / 2
    starts = {"cw": (cx - side / 2, cy + side / 2, 0.0), "ccw": (cx - side / 2, cy - side / 2, 0.0)}
    trajs, offsets = [], {}
    for name, turn in (("cw", -1.0), ("ccw", 1.0)):
        ends = []
        for i in range(runs):
            try:
                traj = _drive_square(odo, starts[name], side, turn, speed, seed + i)
            except _TouchedWall:
                return [], {}
            trajs.append(traj)
            ends.append(traj.true[-1, :2] - np.array(starts[name][:2]))
        offsets[name] = np.array(ends)
    return trajs, offsets


def _fit_errors(
    trajs: list[Trajectory], r_nom: float, track_nom: float
) -> tuple[np.ndarray, Calibration]:
    """Borenstein & Feng's (E_d, E_b) fitted by Gauss-Newton to the runs' true end points, and
    the calibration they give with its standard errors; RuntimeError if the fit does not
    converge, ValueError (``_check_excitation``) if the runs disagree."""
    observed = np.concatenate([t.true[-1, :2] for t in trajs])

    def params(p: np.ndarray) -> tuple[tuple[float, float], float]:
        e_d, e_b = p
        return (2 * r_nom / (e_d + 1), 2 * r_nom * e_d / (e_d + 1)), e_b * track_nom

    def predict(p: np.ndarray) -> np.ndarray:
        radii, track = params(p)
        return np.concatenate(
            [deduce(t.wheel_speeds, t.dt, radii, track, "exact", t.true[0])[-1, :2] for t in trajs]
        )

    p = np.array([1.0, 1.0])
    for _ in range(20):  # Gauss-Newton with a numerical Jacobian
        residual = predict(p) - observed
        jac = np.column_stack(
            [
                (predict(p + step) - predict(p - step)) / (2 * 1e-7)
                for step in (np.array([1e-7, 0.0]), np.array([0.0, 1e-7]))
            ]
        )
        delta = np.linalg.lstsq(jac, -residual, rcond=None)[0]
        p = p + delta
        if np.abs(delta).max() < 1e-12:
            break
    else:
        if np.abs(delta).max() > 1e-6:  # it can stall at 1e-8 (numerical Jacobian)
            raise RuntimeError(
                f"UMBmark: the fit of (E_d, E_b) did not converge (last step {delta.tolist()})"
            )
    radii, track = params(p)
    residual = predict(p) - observed
    fit_rms = float(np.sqrt(np.mean(residual**2)))
    # Standard errors: cov(e_d, e_b) = s^2 (J^T J)^-1 with s^2 the residual variance over
    # 2 * (2 runs) - 2 >= 2 degrees of freedom, carried to (r_L, r_R, L) by the Jacobian of
    # params. They measure how well the runs agree; the mean diameter is assumed nominal.
    cov_p = float(residual @ residual) / (len(observed) - 2) * np.linalg.inv(jac.T @ jac)
    radius_std = float(2 * r_nom / (p[0] + 1) ** 2 * np.sqrt(cov_p[0, 0]))  # |d r / d e_d|
    calibration = Calibration(
        (float(radii[0]), float(radii[1])),
        float(track),
        steps_used=sum(len(t) for t in trajs),
        rms_residual_m=fit_rms,
        wheel_radius_std=(radius_std, radius_std),
        track_width_std=float(track_nom * np.sqrt(cov_p[1, 1])),
    )
    _check_excitation(
        calibration, MAX_RELATIVE_STD, "the square runs disagree: use more runs or a lower speed"
    )
    return p, calibration


def umbmark(
    env: gym.Env, runs: int = 5, side: float | None = None, speed: float = 0.3, seed: int = 0
) -> UMBmarkResult:
    """Run UMBmark on a DiffDrive env (use ``scene="empty"``); see the module docstring.

    Args:
        env: a ``DiffDrive-v0`` env, e.g. ``gym.make("DiffDrive-v0", scene="empty",
            wheel_radius_error=(0.01, -0.01))``; it is wrapped in ``DeadReckoning`` here.
        runs: runs per direction (Borenstein & Feng: 5).
        side: square side [m]. Default: as large as the arena allows: it starts with 0.6 m to
            the walls and shrinks by 20 % whenever a run touches a wall.
        speed: forward command (fraction of max wheel speed) on the legs.
        seed: seed of the first run; run i uses seed + i.

    The calibration carries standard errors from the Gauss-Newton covariance (how well the
    runs agree with one (E_d, E_b)).

    Raises:
        ValueError: on bad arguments, or if a relative standard error exceeds
            ``MAX_RELATIVE_STD`` (the runs disagree).
        RuntimeError: if the runs touch walls or the fit does not converge.
    """
    from deduction.wrapper import DeadReckoning

    runs = integer(runs, "runs", 1)
    seed = integer(seed, "seed", 0)
    speed = real_number(speed, "speed")
    if not 0 < speed <= 1:
        raise ValueError(f"speed must be in (0, 1], got {speed!r}")
    base = env.unwrapped
    x0, y0, x1, y1 = base.arena_bounds
    margin = 0.6
    largest = min(x1 - x0, y1 - y0) - 2 * margin
    adaptive = side is None
    side = largest if side is None else real_number(side, "side", unit="m")
    if not 0 < side <= largest:
        raise ValueError(f"side must be in (0, {largest:.2f}] m for this arena, got {side!r}")
    if getattr(base, "scene_name", "empty") != "empty":
        raise ValueError("UMBmark needs the empty scene: gym.make('DiffDrive-v0', scene='empty')")
    odo = DeadReckoning(env, method="exact")
    while True:
        trajs, offsets = _square_runs(odo, side, runs, speed, seed, base.arena_bounds)
        if trajs or not adaptive:
            break
        side *= 0.8  # a run touched a wall: the errors are too large for this square
        if side < 0.5:
            raise RuntimeError("UMBmark: even a 0.5 m square touches the walls")
    if not trajs:
        raise RuntimeError(f"UMBmark: a run of the {side:.2f} m square touched a wall")
    r_cw = float(np.linalg.norm(offsets["cw"].mean(axis=0)))
    r_ccw = float(np.linalg.norm(offsets["ccw"].mean(axis=0)))
    p, calibration = _fit_errors(trajs, odo.wheel_radius[0], odo.track_width)
    return UMBmarkResult(
        e_max_syst=max(r_cw, r_ccw),
        e_d=float(p[0]),
        e_b=float(p[1]),
        calibration=calibration,
        cw_offsets=offsets["cw"],
        ccw_offsets=offsets["ccw"],
        side=side,
        trajectories=tuple(trajs),
    )

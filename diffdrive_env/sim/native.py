"""The physics substeps compiled: ``Robot.drive`` and ``BatchWorld.step`` with no Python inside.

A substep sets a dozen Chipmunk values (motor limits, contact points, the rolling frame), steps
the space and reads the wheels back. Through cffi from Python that glue costs microseconds a
substep, of the order of Chipmunk's own solve. Compiled with numba, the loops here
call the same C functions, at their addresses in pymunk's library
(``chipmunk.function_address``), with ``Robot.drive``'s arguments in its order (the batched loop
robot by robot, where its numpy fallback writes the same values in bulk), and do the same
arithmetic (scalar ``math``, libm's as CPython's, no fused multiply-adds): the physics is the
same to the bit (``tests/sim/test_native.py`` runs both over whole episodes).

Chipmunk passes and returns its vectors (``cpVect``, two doubles) by value. The calls declare
them as LLVM's ``{double, double}``, which the C calling conventions of x86-64 (System V) and
64-bit ARM pass and return in two floating-point registers, as a C compiler does a ``cpVect``.
Elsewhere (systems other than Linux and macOS, other CPUs), without numba, with
``DIFFDRIVE_NATIVE=0`` in the environment, or when the check at first use (``available``) finds
a value that differs from cffi's, the Python loops run instead: the same numbers, slower.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache

import numpy as np

from diffdrive_env.sim import chipmunk as cp

try:
    import numba
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - numba is a dependency; the Python loops run
    numba = None

# The Chipmunk functions the loops call, in the order of the table ``functions()`` returns.
FUNCTIONS = (
    "cpBodyGetPosition",
    "cpBodyGetAngle",
    "cpBodyGetAngularVelocity",
    "cpBodyGetVelocity",
    "cpBodySetPosition",
    "cpBodySetAngle",
    "cpBodySetVelocity",
    "cpConstraintSetMaxForce",
    "cpPivotJointSetAnchorB",
    "cpSpaceStep",
    "cpConstraintGetImpulse",
    "cpGrooveJointSetAnchorB",
)
GET_POSITION, GET_ANGLE, GET_SPIN, GET_VELOCITY = 0, 1, 2, 3
SET_POSITION, SET_ANGLE, SET_VELOCITY, SET_MAX_FORCE, SET_ANCHOR_B, SPACE_STEP = 4, 5, 6, 7, 8, 9
GET_IMPULSE, SET_GROOVE_ANCHOR_B = 10, 11
# The C conventions named in the module docstring: a cpVect in two floating-point registers.
_ABIS = {("linux", "x86_64"), ("linux", "aarch64"), ("darwin", "x86_64"), ("darwin", "arm64")}


@lru_cache(maxsize=1)
def functions() -> np.ndarray:
    """The addresses of ``FUNCTIONS`` (uint64), the loops' first argument."""
    return np.array([cp.function_address(name) for name in FUNCTIONS], dtype=np.uint64)


def handles(objects) -> np.ndarray:
    """The C addresses (uint64) of pymunk spaces, bodies and constraints' handles, in order."""
    return np.array([cp.handle_address(h) for h in objects], dtype=np.uint64)


if numba is not None:
    _f64 = ir.DoubleType()
    _u64 = ir.IntType(64)
    _vect = ir.LiteralStructType([_f64, _f64])

    def _call(builder, address, result, args, values):
        fnty = ir.FunctionType(result, [_u64, *args])
        return builder.call(builder.inttoptr(address, fnty.as_pointer()), values)

    @intrinsic
    def _get_f64(typingctx, fn, ptr):
        """``double f(void *)`` at address ``fn``."""

        def codegen(context, builder, sig, args):
            return _call(builder, args[0], _f64, [], [args[1]])

        return types.float64(types.uint64, types.uint64), codegen

    @intrinsic
    def _get_vect(typingctx, fn, ptr):
        """``cpVect f(void *)`` at address ``fn``, as an (x, y) tuple."""
        sig = types.UniTuple(types.float64, 2)(types.uint64, types.uint64)

        def codegen(context, builder, sig, args):
            v = _call(builder, args[0], _vect, [], [args[1]])
            xy = [builder.extract_value(v, 0), builder.extract_value(v, 1)]
            return context.make_tuple(builder, sig.return_type, xy)

        return sig, codegen

    @intrinsic
    def _set_f64(typingctx, fn, ptr, value):
        """``void f(void *, double)`` at address ``fn``."""

        def codegen(context, builder, sig, args):
            _call(builder, args[0], ir.VoidType(), [_f64], [args[1], args[2]])
            return context.get_dummy_value()

        return types.void(types.uint64, types.uint64, types.float64), codegen

    @intrinsic
    def _set_vect(typingctx, fn, ptr, x, y):
        """``void f(void *, cpVect)`` at address ``fn``."""

        def codegen(context, builder, sig, args):
            v = ir.Constant(_vect, ir.Undefined)
            v = builder.insert_value(builder.insert_value(v, args[2], 0), args[3], 1)
            _call(builder, args[0], ir.VoidType(), [_vect], [args[1], v])
            return context.get_dummy_value()

        sig = types.void(types.uint64, types.uint64, types.float64, types.float64)
        return sig, codegen

    @numba.njit(cache=True)
    def _probe(fn, space, body, joint, groove):  # pragma: no cover - compiled
        _set_f64(fn[SPACE_STEP], space, 0.5)
        turned = _get_f64(fn[GET_ANGLE], body)
        impulse = _get_f64(fn[GET_IMPULSE], groove)
        _set_vect(fn[SET_GROOVE_ANCHOR_B], groove, -0.625, 0.875)
        _set_vect(fn[SET_VELOCITY], body, 0.5, -1.25)
        _set_f64(fn[SET_ANGLE], body, 0.25)
        _set_vect(fn[SET_POSITION], body, 2.0, -3.0)
        _set_vect(fn[SET_ANCHOR_B], joint, 0.125, -0.375)
        _set_f64(fn[SET_MAX_FORCE], joint, 7.0)
        x, y = _get_vect(fn[GET_POSITION], body)
        vx, vy = _get_vect(fn[GET_VELOCITY], body)
        angle, spin = _get_f64(fn[GET_ANGLE], body), _get_f64(fn[GET_SPIN], body)
        return turned, impulse, x, y, vx, vy, angle, spin


def _self_check() -> bool:
    """Drive a scratch body through the compiled calls; compare with pymunk's view and the
    values set."""
    import pymunk

    space = pymunk.Space()
    body = pymunk.Body(2.0, 1.0)
    body.angular_velocity = 0.75
    joint = pymunk.PivotJoint(body, space.static_body, (0, 0))
    joint.max_force = 0.0
    # A groove that holds the body still sideways: the step gives it an impulse to read back.
    groove = pymunk.GrooveJoint(space.static_body, body, (-1, 0), (1, 0), (0, 0))
    groove.max_bias = 0.0
    body.velocity = (0.0, 0.5)
    space.add(body, joint, groove)
    got = _probe(
        functions(),
        cp.handle_address(cp.space_handle(space)),
        cp.handle_address(cp.body_handle(body)),
        cp.handle_address(cp.constraint_handle(joint)),
        cp.handle_address(cp.constraint_handle(groove)),
    )
    seen = (*body.position, *body.velocity, body.angle, body.angular_velocity)
    return (
        got == (0.375, groove.impulse, *seen)
        and groove.impulse > 0.0
        and seen == (2.0, -3.0, 0.5, -1.25, 0.25, 0.75)
        and tuple(joint.anchor_b) == (0.125, -0.375)
        and tuple(groove.anchor_b) == (-0.625, 0.875)
        and joint.max_force == 7.0
    )


_switched_off = False


def available() -> bool:
    """Whether the compiled loops run here (see the module docstring for when they do not).
    A robot or batch world asks when it is built and keeps the answer."""
    return not _switched_off and _works_here()


@contextmanager
def switched_off() -> Iterator[None]:
    """Inside, ``available()`` is False: what is built there runs the Python loops (for the
    tests that compare the two)."""
    global _switched_off
    before, _switched_off = _switched_off, True
    try:
        yield
    finally:
        _switched_off = before


@lru_cache(maxsize=1)
def _works_here() -> bool:
    if numba is None or os.environ.get("DIFFDRIVE_NATIVE", "1") == "0":
        return False
    if (sys.platform, platform.machine().lower()) not in _ABIS:
        return False
    try:
        return _self_check()
    except Exception:  # pragma: no cover - a numba that cannot build the calls: Python loops
        return False


def _drive_one(fn, ptr, geom, state, cmd_l, cmd_r, h, substeps):  # pragma: no cover - compiled
    """``Robot.drive``'s loop: ``ptr`` the robot's handles (chassis, space, wheel l/r, ground
    l/r, traction l/r, motor l/r), ``geom`` (radius l/r, half track, gain l, torque limit l,
    gain r, torque limit r), ``state`` (in and out: wheel speeds l/r, wheel angles l/r, rolling
    angle, last spin, motor force limits l/r)."""
    chassis, space, wheel_l, wheel_r = ptr[0], ptr[1], ptr[2], ptr[3]
    ground_l, ground_r, traction_l, traction_r = ptr[4], ptr[5], ptr[6], ptr[7]
    motor_l, motor_r = ptr[8], ptr[9]
    rl, rr, half_track = geom[0], geom[1], geom[2]
    gain_l, tmax_l, gain_r, tmax_r = geom[3], geom[4], geom[5], geom[6]
    wl, wr, al, ar = state[0], state[1], state[2], state[3]
    rolling, last_spin, force_l, force_r = state[4], state[5], state[6], state[7]
    x, y = _get_vect(fn[GET_POSITION], chassis)
    for body in (wheel_l, wheel_r, ground_l, ground_r):
        _set_vect(fn[SET_POSITION], body, x, y)
    vl, vr = cmd_l * rl, cmd_r * rr
    for _ in range(substeps):
        al += wl * h
        ar += wr * h
        torque = abs(gain_l * (cmd_l - wl))
        force = (tmax_l if torque > tmax_l else torque) / rl
        if force != force_l:
            _set_f64(fn[SET_MAX_FORCE], motor_l, force)
            force_l = force
        torque = abs(gain_r * (cmd_r - wr))
        force = (tmax_r if torque > tmax_r else torque) / rr
        if force != force_r:
            _set_f64(fn[SET_MAX_FORCE], motor_r, force)
            force_r = force
        spin = _get_f64(fn[GET_SPIN], chassis)
        ahead = (spin - 0.5 * last_spin) * h
        last_spin = spin
        rolling = _get_f64(fn[GET_ANGLE], chassis) + spin * h + ahead
        c, s = math.cos(rolling), math.sin(rolling)
        ca, sa = math.cos(ahead), math.sin(ahead)
        _set_vect(fn[SET_ANCHOR_B], traction_l, -sa * half_track, ca * half_track)
        _set_vect(fn[SET_ANCHOR_B], traction_r, sa * half_track, -ca * half_track)
        _set_f64(fn[SET_ANGLE], ground_l, rolling)
        _set_f64(fn[SET_ANGLE], ground_r, rolling)
        _set_vect(fn[SET_VELOCITY], ground_l, vl * c, vl * s)
        _set_vect(fn[SET_VELOCITY], ground_r, vr * c, vr * s)
        _set_f64(fn[SPACE_STEP], space, h)
        vx, vy = _get_vect(fn[GET_VELOCITY], wheel_l)
        wl = (vx * c + vy * s) / rl
        vx, vy = _get_vect(fn[GET_VELOCITY], wheel_r)
        wr = (vx * c + vy * s) / rr
    state[0], state[1], state[2], state[3] = wl, wr, al, ar
    state[4], state[5], state[6], state[7] = rolling, last_spin, force_l, force_r


# -- the split traction model's friction circle ------------------------------------------------
# Here and not in a module of its own: numba's cache notices changes to this file only, and the
# compiled loops below build this function in.
STICK_SPEED = 1e-4  # [m/s] slower slip counts as sticking
_REACHED = 0.999  # an impulse at this share of its limit had reached it (the solve clamped it)


def friction_limits(
    limit: float,
    slip_lon: float,
    slip_lat: float,
    impulse_lon: float,
    impulse_lat: float,
    last_lon: float,
    last_lat: float,
    drive: float,
    h: float,
) -> tuple[float, float]:
    """The (lengthwise, sideways) force limits [N] of one tyre for the next substep of the split
    traction model.

    There (``diffdrive_env.sim.robot``) a tyre's traction is two one-dimensional constraints on
    the chassis' contact point, lengthwise to the wheel body and sideways to the ground, each
    clamped by Chipmunk to a limit of its own. Coulomb's circle ``|f| <= mu N = F`` becomes a box
    chosen before each substep from the slip at its start and the forces ``(fa, fb)`` of the
    substep before:

    - A contact **slides** where its slip is faster than ``STICK_SPEED`` and a force reached
      the limit it had: the box's corner on the circle points along the slip's unit vector
      (Coulomb's direction, against the slip) plus four times the last force over ``F``, so that
      the force turns about a fifth of the way to Coulomb's direction each substep. A step all the
      way would swing the whole force sideways on a slip that is mostly solver residual across,
      and back the next substep; a force held where it was would keep a wheel that spins
      lengthwise gripping sideways, which Coulomb's law does not (a robot wedged in a corner
      stayed wedged).
    - Otherwise the contact **sticks**: the box whose corner on the circle leaves
      both axes the same margin over what they are expected to carry, sideways its last force
      and lengthwise the larger of its last force and the motor's force limit for the substep
      (a motor that starts to push is what a wheel's traction must carry next): with ``d`` the
      difference of the two, ``(sqrt(2 F^2 - d^2) + d, sqrt(2 F^2 - d^2) - d) / 2``; with no
      force yet, ``F / sqrt(2)`` each way.

    Every box has its corner on the circle, so friction never exceeds ``mu N``; the cost is a
    substep of under-grip where a sticking contact's force turns faster than the box follows.
    The arithmetic is ``+ - * /``, ``abs`` and ``sqrt`` only, which Python and the compiled
    loops round alike.

    Args:
        limit: ``mu N`` [N], the friction circle's radius (finite, positive).
        slip_lon, slip_lat: the contact point's velocity over the tyre's surface [m/s], along
            and across the rolling direction, as the solve will see it.
        impulse_lon, impulse_lat: the magnitudes of the two constraints' impulses in the last
            substep [N s].
        last_lon, last_lat: the limits they had in it [N] (0, 0 before the first).
        drive: the force limit of the wheel's motor in the coming substep [N].
        h: the physics step [s].
    """
    fa = impulse_lon / h
    fb = impulse_lat / h
    slip2 = slip_lon * slip_lon + slip_lat * slip_lat
    reached = impulse_lon >= _REACHED * last_lon * h or impulse_lat >= _REACHED * last_lat * h
    if slip2 > STICK_SPEED * STICK_SPEED and reached:
        # Sliding: toward Coulomb's direction, against the slip, a fifth of the way from the
        # last force's each substep (see above).
        slip = math.sqrt(slip2)
        lon = abs(slip_lon) / slip + 4.0 * fa / limit
        lat = abs(slip_lat) / slip + 4.0 * fb / limit
        norm = math.sqrt(lon * lon + lat * lat)
        return limit * lon / norm, limit * lat / norm
    # Sticking: the box whose corner on the circle leaves both axes the same margin over what
    # they are expected to carry, lengthwise at least what the motor may push this substep.
    need_lon = drive if drive > fa else fa
    if need_lon > limit:
        need_lon = limit
    need_lat = fb if fb < limit else limit
    d = need_lon - need_lat
    root = math.sqrt(2.0 * limit * limit - d * d)
    return 0.5 * (root + d), 0.5 * (root - d)


def _split_substep(fn, ptr, geom, state, cmd_l, cmd_r, h, limits):  # pragma: no cover - compiled
    """One robot's work before a substep of the split traction model (``Robot.drive``'s
    ``_drive_split_in_python``, in its order): ``ptr`` (chassis, wheel l/r, ground l/r, along
    l/r, motor l/r, across l/r), ``geom`` and ``state`` as ``_drive_one``'s with the split
    model's entries (``state[8:12]`` the last friction limits, ``state[12:14]`` mu N per wheel).
    Returns the rolling direction's (cos, sin)."""
    chassis, wheel_l, wheel_r, ground_l, ground_r = ptr[0], ptr[1], ptr[2], ptr[3], ptr[4]
    along_l, along_r, motor_l, motor_r = ptr[5], ptr[6], ptr[7], ptr[8]
    across_l, across_r = ptr[9], ptr[10]
    rl, rr, half_track = geom[0], geom[1], geom[2]
    wl, wr = state[0], state[1]
    state[2] += wl * h
    state[3] += wr * h
    torque = abs(geom[3] * (cmd_l - wl))
    tmax = geom[4]
    force = (tmax if torque > tmax else torque) / rl
    if force != state[6]:
        _set_f64(fn[SET_MAX_FORCE], motor_l, force)
        state[6] = force
    torque = abs(geom[5] * (cmd_r - wr))
    tmax = geom[6]
    force = (tmax if torque > tmax else torque) / rr
    if force != state[7]:
        _set_f64(fn[SET_MAX_FORCE], motor_r, force)
        state[7] = force
    spin = _get_f64(fn[GET_SPIN], chassis)
    ahead = (spin - 0.5 * state[5]) * h
    state[5] = spin
    rolling = _get_f64(fn[GET_ANGLE], chassis) + spin * h + ahead
    state[4] = rolling
    c, s = math.cos(rolling), math.sin(rolling)
    ca, sa = math.cos(ahead), math.sin(ahead)
    ax, ay = -sa * half_track, ca * half_track
    _set_vect(fn[SET_GROOVE_ANCHOR_B], along_l, ax, ay)
    _set_vect(fn[SET_GROOVE_ANCHOR_B], across_l, ax, ay)
    _set_vect(fn[SET_GROOVE_ANCHOR_B], along_r, -ax, -ay)
    _set_vect(fn[SET_GROOVE_ANCHOR_B], across_r, -ax, -ay)
    if limits:
        vx, vy = _get_vect(fn[GET_VELOCITY], chassis)
        along = vx * c + vy * s
        across = vy * c - vx * s
        lon, lat = _friction_limits(
            state[12], along - spin * half_track - wl * rl, across,
            _get_f64(fn[GET_IMPULSE], along_l), _get_f64(fn[GET_IMPULSE], across_l),
            state[8], state[9], state[6], h,
        )  # fmt: skip
        state[8], state[9] = lon, lat
        lon, lat = _friction_limits(
            state[13], along + spin * half_track - wr * rr, across,
            _get_f64(fn[GET_IMPULSE], along_r), _get_f64(fn[GET_IMPULSE], across_r),
            state[10], state[11], state[7], h,
        )  # fmt: skip
        state[10], state[11] = lon, lat
        _set_f64(fn[SET_MAX_FORCE], along_l, state[8])
        _set_f64(fn[SET_MAX_FORCE], across_l, state[9])
        _set_f64(fn[SET_MAX_FORCE], along_r, state[10])
        _set_f64(fn[SET_MAX_FORCE], across_r, state[11])
    for k in (3, 4, 1, 2):  # ground l/r, wheel l/r
        _set_f64(fn[SET_ANGLE], ptr[k], rolling)
    vl, vr = cmd_l * rl, cmd_r * rr
    _set_vect(fn[SET_VELOCITY], ground_l, vl * c, vl * s)
    _set_vect(fn[SET_VELOCITY], ground_r, vr * c, vr * s)
    _set_vect(fn[SET_VELOCITY], wheel_l, wl * rl * c, wl * rl * s)
    _set_vect(fn[SET_VELOCITY], wheel_r, wr * rr * c, wr * rr * s)
    return c, s


def _drive_one_split(fn, ptr, geom, state, cmd_l, cmd_r, h, substeps):  # pragma: no cover
    """``_drive_one`` for the split traction model: ``ptr`` adds the sideways traction l/r,
    ``state`` has 14 entries (see ``_split_substep``)."""
    robot = np.empty(11, dtype=np.uint64)
    robot[0] = ptr[0]
    robot[1:] = ptr[2:]
    space = ptr[1]
    x, y = _get_vect(fn[GET_POSITION], ptr[0])
    for k in range(1, 5):
        _set_vect(fn[SET_POSITION], robot[k], x, y)
    limits = state[12] < math.inf
    for _ in range(substeps):
        c, s = _split_substep(fn, robot, geom, state, cmd_l, cmd_r, h, limits)
        _set_f64(fn[SPACE_STEP], space, h)
        vx, vy = _get_vect(fn[GET_VELOCITY], robot[1])
        state[0] = (vx * c + vy * s) / geom[0]
        vx, vy = _get_vect(fn[GET_VELOCITY], robot[2])
        state[1] = (vx * c + vy * s) / geom[1]


def _drive_batch(fn, space, ptr, geom, state, cmd, h, substeps, offsets, poses):  # pragma: no cover
    """``BatchWorld.step``'s loop for N robots in one space: ``ptr`` (N, 9) each robot's handles
    (chassis, wheel l/r, ground l/r, traction l/r, motor l/r), ``geom`` (N, 7) as
    ``_drive_one``'s, ``state`` (N, 6) in and out (wheel speeds l/r, wheel angles l/r, rolling
    angle, last spin); ``poses`` (N, 3) gets each robot's [x, y, theta] at the end, in its
    room's frame (``offsets`` (N, 2) the rooms' origins), theta wrapped as ``wrap_angle``."""
    n = ptr.shape[0]
    c = np.empty(n)
    s = np.empty(n)
    _recentre(fn, ptr)
    for _ in range(substeps):
        for i in range(n):
            rl, rr, half_track = geom[i, 0], geom[i, 1], geom[i, 2]
            wl, wr = state[i, 0], state[i, 1]
            state[i, 2] += wl * h
            state[i, 3] += wr * h
            torque = abs(geom[i, 3] * (cmd[i, 0] - wl))
            tmax = geom[i, 4]
            _set_f64(fn[SET_MAX_FORCE], ptr[i, 7], (tmax if torque > tmax else torque) / rl)
            torque = abs(geom[i, 5] * (cmd[i, 1] - wr))
            tmax = geom[i, 6]
            _set_f64(fn[SET_MAX_FORCE], ptr[i, 8], (tmax if torque > tmax else torque) / rr)
            spin = _get_f64(fn[GET_SPIN], ptr[i, 0])
            ahead = (spin - 0.5 * state[i, 5]) * h
            state[i, 5] = spin
            rolling = _get_f64(fn[GET_ANGLE], ptr[i, 0]) + spin * h + ahead
            state[i, 4] = rolling
            c[i], s[i] = math.cos(rolling), math.sin(rolling)
            anchor_x = -math.sin(ahead) * half_track
            anchor_y = math.cos(ahead) * half_track
            _set_vect(fn[SET_ANCHOR_B], ptr[i, 5], anchor_x, anchor_y)
            _set_vect(fn[SET_ANCHOR_B], ptr[i, 6], -anchor_x, -anchor_y)
            _set_f64(fn[SET_ANGLE], ptr[i, 3], rolling)
            _set_f64(fn[SET_ANGLE], ptr[i, 4], rolling)
            vl, vr = cmd[i, 0] * rl, cmd[i, 1] * rr
            _set_vect(fn[SET_VELOCITY], ptr[i, 3], vl * c[i], vl * s[i])
            _set_vect(fn[SET_VELOCITY], ptr[i, 4], vr * c[i], vr * s[i])
        _set_f64(fn[SPACE_STEP], space, h)
        _read_wheels(fn, ptr, geom, state, c, s)
    _poses(fn, ptr, offsets, poses)


def _drive_batch_split(  # pragma: no cover - compiled
    fn, space, ptr, geom, state, cmd, h, substeps, offsets, poses
):
    """``_drive_batch`` for the split traction model: ``ptr`` (N, 11) adds each robot's
    sideways traction l/r, ``state`` (N, 14) as ``_split_substep``'s."""
    n = ptr.shape[0]
    c = np.empty(n)
    s = np.empty(n)
    _recentre(fn, ptr)
    for _ in range(substeps):
        for i in range(n):
            limits = state[i, 12] < math.inf
            c[i], s[i] = _split_substep(
                fn, ptr[i], geom[i], state[i], cmd[i, 0], cmd[i, 1], h, limits
            )
        _set_f64(fn[SPACE_STEP], space, h)
        _read_wheels(fn, ptr, geom, state, c, s)
    _poses(fn, ptr, offsets, poses)


def _recentre(fn, ptr):  # pragma: no cover - compiled
    """Each robot's wheels and ground frames (``ptr[i, 1:5]``) onto its chassis, once a period."""
    for i in range(ptr.shape[0]):
        x, y = _get_vect(fn[GET_POSITION], ptr[i, 0])
        for k in range(1, 5):
            _set_vect(fn[SET_POSITION], ptr[i, k], x, y)


def _read_wheels(fn, ptr, geom, state, c, s):  # pragma: no cover - compiled
    """Each robot's wheel speeds after a solve, from its wheels' velocities along the rolling
    direction ``(c, s)`` it was solved with."""
    for i in range(ptr.shape[0]):
        vx, vy = _get_vect(fn[GET_VELOCITY], ptr[i, 1])
        state[i, 0] = (vx * c[i] + vy * s[i]) / geom[i, 0]
        vx, vy = _get_vect(fn[GET_VELOCITY], ptr[i, 2])
        state[i, 1] = (vx * c[i] + vy * s[i]) / geom[i, 1]


def _poses(fn, ptr, offsets, poses):  # pragma: no cover - compiled
    """Each robot's [x, y, theta] in its room's frame, theta wrapped as ``wrap_angle``."""
    for i in range(ptr.shape[0]):
        x, y = _get_vect(fn[GET_POSITION], ptr[i, 0])
        poses[i, 0], poses[i, 1] = x - offsets[i, 0], y - offsets[i, 1]
        a = np.fmod(_get_f64(fn[GET_ANGLE], ptr[i, 0]) + math.pi, 2 * math.pi)
        if a <= 0:
            a += 2 * math.pi
        poses[i, 2] = a - math.pi


if numba is not None:
    _friction_limits = numba.njit(cache=True, inline="always")(friction_limits)
    _poses = numba.njit(cache=True)(_poses)
    _recentre = numba.njit(cache=True)(_recentre)
    _read_wheels = numba.njit(cache=True)(_read_wheels)
    _split_substep = numba.njit(cache=True, inline="always")(_split_substep)
    drive_one = numba.njit(cache=True)(_drive_one)
    drive_batch = numba.njit(cache=True)(_drive_batch)
    drive_one_split = numba.njit(cache=True)(_drive_one_split)
    drive_batch_split = numba.njit(cache=True)(_drive_batch_split)

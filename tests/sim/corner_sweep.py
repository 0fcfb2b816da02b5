"""The corners of every accepted robot and physics-step parameter, and the three probes the
README's physics claims rest on: top speed in free space, overlap with a wall or an obstacle
driven into at full speed, kinetic energy against the motors' work.

A *corner* sets each swept parameter to an end of its accepted range (``diffdrive_env.config``),
and the traction model to one of the models;
the ends of a parameter that another one bounds (the torque by the stall force, the track width
by the chassis width, the top wheel speed by the travel per physics step) are taken at the other
parameters' values, so that every corner is a configuration ``make`` accepts.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import gymnasium as gym
import numpy as np

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.config import (
    CHASSIS_SIZE_RANGE,
    DRIVE_LOAD_FRACTION_RANGE,
    FRICTION_RANGE,
    GRAVITY,
    MASS_RANGE,
    MAX_CORNER_TRAVEL,
    MAX_STALL_FORCE_PER_WEIGHT,
    MAX_SUBSTEP_TRAVEL,
    MAX_TOP_SPEED,
    MAX_WHEEL_SPEED_RANGE,
    MOTOR_TIME_CONSTANT_RANGE,
    MOTOR_TORQUE_RANGE,
    SUBSTEPS_RANGE,
    TRACK_WIDTH_RANGE,
    TRACTION_MODELS,
    WHEEL_MASS_RATIO_RANGE,
    WHEEL_RADIUS_RANGE,
    RobotConfig,
    SimConfig,
)
from diffdrive_env.sim.scenes import ARENA_BOUNDS
from tests.sim.physics_probe import drive_substeps, overlap, translate_robot

SPEED_LIMIT = 1.02  # [-] of the commanded top speed, chassis and wheel surface
OVERLAP_LIMIT = 0.01  # [m]
# Overlap bounds (tests/sim/test_corners.py): driven into a wall, as multiples of the travel per
# physics step at top speed (measured worst: 1.17, the shortest chassis at 45 degrees);
# spinning beside one, of its corners' travel (measured worst: 0.58, a 1 m wide chassis).
OVERLAP_PER_TRAVEL = 1.5
SPIN_OVERLAP_PER_TRAVEL = 0.75

_ROBOT = RobotConfig()
_SIM = SimConfig()
_EDGE = 1 - 1e-9  # just inside a bound the config checks with a strict or rounded comparison

# The swept parameters: each with its ends ("low", "high"), resolved by ``resolve``.
PARAMETERS = (
    "mass",
    "friction",
    "motor_max_torque",
    "motor_time_constant",
    "wheel_mass_ratio",
    "substeps",
    "chassis_length",
    "chassis_width",
    "track_width",
    "wheel_radius",
    "max_wheel_speed",
    "drive_load_fraction",
    "traction_model",
)
ENDS = {name: ("low", "high") for name in PARAMETERS}
ENDS["friction"] = ("low", "high", "inf")
ENDS["traction_model"] = TRACTION_MODELS  # not a range: each model is a corner
RANGES = PARAMETERS[:-1]  # the parameters with a range


def _default(name: str) -> float:
    if name == "wheel_mass_ratio":
        return _ROBOT.wheel_inertia / _ROBOT.wheel_radius**2 / _ROBOT.mass
    if name == "substeps":
        return _SIM.substeps
    return getattr(_ROBOT, name)


def _between(low: float, high: float, end: str | float) -> float:
    """An end ("low", "high") of [low, high], or the point a fraction ``end`` along it on a
    log scale (the ranges span decades)."""
    if end == "low":
        return low
    if end == "high":
        return high
    return min(high, max(low, low * (high / low) ** float(end)))


def resolve(ends: dict[str, str | float]) -> dict[str, Any]:
    """The ``gym.make`` overrides of a corner: ``ends`` maps a parameter to "low", "high" (or
    "inf" for friction) or to a fraction in [0, 1] of its range (log scale); parameters it leaves
    out keep their defaults."""
    low_high = {
        "mass": MASS_RANGE,
        "friction": FRICTION_RANGE,
        "motor_time_constant": MOTOR_TIME_CONSTANT_RANGE,
        "wheel_mass_ratio": WHEEL_MASS_RATIO_RANGE,
        "chassis_length": CHASSIS_SIZE_RANGE,
        "chassis_width": CHASSIS_SIZE_RANGE,
        "wheel_radius": WHEEL_RADIUS_RANGE,
        "drive_load_fraction": DRIVE_LOAD_FRACTION_RANGE,
    }

    def pick(name: str) -> float:
        end = ends.get(name)
        if end is None:
            return _default(name)
        if end == "inf":
            return math.inf
        return _between(*low_high[name], end)

    v = {name: pick(name) for name in low_high}
    v["friction"] = pick("friction")
    # The track width: its range, and below the chassis width.
    track_high = min(TRACK_WIDTH_RANGE[1], v["chassis_width"] * (1 - 1e-6))
    end = ends.get("track_width")
    track = min(_ROBOT.track_width, track_high)
    v["track_width"] = track if end is None else _between(TRACK_WIDTH_RANGE[0], track_high, end)
    # The torque: its range, and a stall force of at most MAX_STALL_FORCE_PER_WEIGHT x weight.
    stall = MAX_STALL_FORCE_PER_WEIGHT * v["mass"] * GRAVITY * v["wheel_radius"] / 2 * _EDGE
    torque_high = min(MOTOR_TORQUE_RANGE[1], stall)
    end = ends.get("motor_max_torque")
    torque = min(_ROBOT.motor_max_torque, torque_high)
    if end is not None:
        torque = _between(MOTOR_TORQUE_RANGE[0], torque_high, end)
    v["motor_max_torque"] = torque
    # Substeps: at least what keeps the physics step <= 0.02 s at the default period.
    dt = _SIM.dt
    sub_low = max(SUBSTEPS_RANGE[0], math.ceil(dt / 0.02))
    end = ends.get("substeps")
    substeps = _SIM.substeps if end is None else round(_between(sub_low, SUBSTEPS_RANGE[1], end))
    # ... and what keeps the chassis corners within MAX_CORNER_TRAVEL at the lowest top wheel
    # speed (a chassis far wider than its track on large wheels needs more than the default).
    reach = math.hypot(v["chassis_length"] / 2, v["chassis_width"] / 2)
    spin = max(1.0, 2 * reach / v["track_width"])
    slowest_corner = MAX_WHEEL_SPEED_RANGE[0] * v["wheel_radius"] * spin * dt
    substeps = max(substeps, math.ceil(slowest_corner / (MAX_CORNER_TRAVEL * _EDGE)))
    # The top wheel speed: its range, at most MAX_SUBSTEP_TRAVEL per physics step, and the
    # chassis corners at most MAX_CORNER_TRAVEL spinning in place.
    travel_high = MAX_SUBSTEP_TRAVEL / (dt / substeps) / v["wheel_radius"] * _EDGE
    corner_high = MAX_CORNER_TRAVEL / (dt / substeps) / v["wheel_radius"] / spin * _EDGE
    speed_high = min(
        MAX_WHEEL_SPEED_RANGE[1], travel_high, corner_high, MAX_TOP_SPEED / v["wheel_radius"]
    )
    end = ends.get("max_wheel_speed")
    speed = min(_ROBOT.max_wheel_speed, speed_high)
    speed = speed if end is None else _between(MAX_WHEEL_SPEED_RANGE[0], speed_high, end)
    ratio = v.pop("wheel_mass_ratio")
    return {
        **v,
        "wheel_inertia": ratio * v["mass"] * v["wheel_radius"] ** 2,
        "max_wheel_speed": speed,
        "substeps": substeps,
        "traction_model": ends.get("traction_model", _SIM.traction_model),
    }


def corner_pairs() -> list[dict[str, str]]:
    """Every pair of parameters at every combination of their ends (the others at defaults)."""
    out = []
    for a, b in itertools.combinations(PARAMETERS, 2):
        for ea, eb in itertools.product(ENDS[a], ENDS[b]):
            out.append({a: ea, b: eb})
    return out


def random_corners(count: int, seed: int) -> list[dict[str, str]]:
    """``count`` corners with every parameter at a random end (seeded)."""
    rng = np.random.default_rng(seed)
    return [{p: str(rng.choice(ENDS[p])) for p in PARAMETERS} for _ in range(count)]


def random_configs(count: int, seed: int) -> list[dict[str, str | float]]:
    """``count`` configurations with every parameter drawn inside its range (log-uniform;
    friction infinite one time in seven) and a traction model, seeded."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        ends: dict[str, str | float] = {p: round(float(rng.random()), 4) for p in RANGES}
        if rng.random() < 1 / 7:
            ends["friction"] = "inf"
        ends["traction_model"] = str(rng.choice(TRACTION_MODELS))
        out.append(ends)
    return out


def name(ends: dict[str, str]) -> str:
    return ",".join(f"{k}={v}" for k, v in ends.items()) or "default"


def top_speed_ratios(overrides: dict[str, Any], seconds: float = 3.0) -> tuple[float, float]:
    """Full throttle from standstill in free space: the peak chassis speed and the peak wheel
    surface speed, as multiples of the commanded top speed (checked every physics step, until
    ``seconds`` or until the chassis is 0.3 m from the far wall)."""
    env = gym.make("DiffDrive-v0", scene="empty", **overrides)
    cfg = env.unwrapped.config
    env.reset(seed=0, options={"start_pose": [-2.9 + cfg.robot.bounding_radius, 0.0, 0.0]})
    world = env.unwrapped.world
    robot = world.robot
    h, top = world.substep_dt, robot.max_wheel_speed
    radii = robot.radius_l, robot.radius_r
    top_speed = top * max(radii)
    stop = 3.0 - 0.3 - robot.bounding_radius
    chassis = wheel = 0.0
    for _ in range(int(round(seconds / h))):
        robot.drive(top, top, h, 1)
        chassis = max(chassis, robot.chassis.velocity.length)
        wheel = max(wheel, abs(robot.omega_l) * radii[0], abs(robot.omega_r) * radii[1])
        if robot.pose[0] > stop:
            break
    env.close()
    return chassis / top_speed, wheel / top_speed


IMPACTS = ("head-on", "corner", "oblique")
SPIN_UP = 1.0  # [s] of spinning in place at full command before the robot is set by a wall


def impact(
    overrides: dict[str, Any], kind: str = "head-on", seconds: float = 5.0, back: float = 0.0
):
    """Full throttle from standstill into a wall: "head-on" (the +x wall), "corner" (the
    (+x, +y) corner, at 45 degrees) or "oblique" (the +x wall at 45 degrees: a chassis corner
    first, as into an obstacle's face; walls and obstacles are the same static boxes), from 0.5 m
    away (and ``back`` [m] further back along its heading: a fraction of the travel per physics
    step moves where in its last step the robot meets the wall), until 0.5 s after the first
    contact (or ``seconds``).

    Returns (max overlap [m], max energy gain per physics step beyond the motors' work and the
    solver's precision [J], touched), from ``physics_probe.drive_substeps``.
    """
    env = gym.make("DiffDrive-v0", scene="empty", **overrides)
    cfg = env.unwrapped.config
    reach = cfg.robot.bounding_radius
    x, y, theta = {
        "head-on": (2.5 - cfg.robot.chassis_length / 2, 0.0, 0.0),
        "corner": ((2.5 - reach) / 1.0,) * 2 + (math.pi / 4,),
        "oblique": (2.5 - reach, -1.5, math.pi / 4),
    }[kind]
    start = (x - back * math.cos(theta), y - back * math.sin(theta), theta)
    periods = int(round(seconds / cfg.sim.dt))
    rec = drive_substeps(env, [(1.0, 1.0)] * periods, start=start, settle=0.5)
    env.close()
    return max(rec.overlap), max(rec.energy_gain), any(rec.in_contact)


def spin_impact(overrides: dict[str, Any], reach: float, heading: float, seconds: float = 0.5):
    """Spinning in place at full command into a wall: spun up for ``SPIN_UP`` seconds in the
    open from ``heading`` [rad] (which decides the heading it is set down with), then set down
    with its axle midpoint ``reach`` x its bounding radius from the +x wall (its velocities
    kept), spinning on until ``seconds`` after the first contact.

    Returns (max overlap [m], max energy gain per physics step beyond the motors' work and the
    solver's precision [J], touched), from ``physics_probe.drive_substeps``; touched is False
    where the robot set down there would already overlap the wall (nothing measured).
    """
    env = gym.make("DiffDrive-v0", scene="empty", **overrides)
    dt = env.unwrapped.config.sim.dt
    spin = [(-1.0, 1.0)]
    drive_substeps(env, spin * round(SPIN_UP / dt), start=(0.0, 0.0, heading))
    world = env.unwrapped.world
    radius = env.unwrapped.config.robot.bounding_radius
    translate_robot(world, ARENA_BOUNDS[2] - reach * radius - world.robot.pose[0], 0.0)
    if overlap(world) > 0:
        env.close()
        return 0.0, 0.0, False
    rec = drive_substeps(env, spin * round(seconds / dt) * 4, settle=seconds, reset=False)
    env.close()
    return max(rec.overlap), max(rec.energy_gain), any(rec.in_contact)

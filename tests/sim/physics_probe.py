"""Substep-level measurements of the robot for the stability tests: energy, motor work, contact
forces, overlap. They read the pymunk objects directly, never the env's hot path."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym

import diffdrive_env  # noqa: F401

# Chipmunk's iterative solver leaves residuals: a substep may show up to this fraction of the
# kinetic energy (1e-5) more than the motors put in, at the lightest wheels the config accepts.
SOLVER_PRECISION = 1e-5


def kinetic_energy(robot) -> float:
    """Chassis translation and rotation plus the spinning wheels (their bodies move at r w)."""
    ch = robot.chassis
    energy = 0.5 * ch.mass * ch.velocity.length_squared + 0.5 * ch.moment * ch.angular_velocity**2
    return energy + sum(0.5 * w.mass * w.velocity.length_squared for w in robot.wheels)


def overlap(world) -> float:
    """Deepest penetration of the chassis into anything static [m] (0 when apart)."""
    depth = 0.0
    for hit in world.space.shape_query(world.robot.shape):
        for point in hit.contact_point_set.points:
            depth = max(depth, -point.distance)
    return depth


def contact_force(robot, h: float) -> float:
    """Magnitude of the total contact force on the chassis over the last substep [N]."""
    total = [0.0, 0.0]

    def add(arbiter):
        impulse = arbiter.total_impulse
        total[0] += impulse.x
        total[1] += impulse.y

    robot.chassis.each_arbiter(add)
    return math.hypot(*total) / h


@dataclass
class Record:
    """Per-substep series of one run."""

    speed: list[float] = field(default_factory=list)  # chassis |v| [m/s]
    wheel: list[float] = field(default_factory=list)  # max |w| of the two wheels [rad/s]
    # KE change minus the motors' work minus the solver's precision [J]: > 0 is energy from nowhere
    energy_gain: list[float] = field(default_factory=list)
    in_contact: list[bool] = field(default_factory=list)
    force: list[float] = field(default_factory=list)  # contact force [N]
    overlap: list[float] = field(default_factory=list)  # [m]
    pose: list[tuple[float, float, float]] = field(default_factory=list)


def translate_robot(world, dx: float, dy: float) -> None:
    """Move the robot's bodies by (dx, dy) [m], their velocities kept: a robot spun up in the
    open, set down beside a wall."""
    robot = world.robot
    for body in (robot.chassis, *robot.wheels, *robot.grounds):
        body.position = (body.position.x + dx, body.position.y + dy)
    world.space.reindex_shapes_for_body(robot.chassis)


def drive_substeps(
    env: gym.Env,
    commands,
    seed: int = 0,
    start=None,
    settle: float | None = None,
    reset: bool = True,
) -> Record:
    """Reset (unless ``reset`` is False: go on from where the robot is), then run each (left,
    right) command in [-1, 1] for one control period, substep by substep, recording energy
    balance, contact and overlap after every substep; with ``settle``, stop ``settle`` seconds
    after the first contact."""
    if reset:
        env.reset(seed=seed, options=None if start is None else {"start_pose": list(start)})
    world = env.unwrapped.world
    robot = world.robot
    h, n = world.substep_dt, world.cfg.sim.substeps
    top = robot.max_wheel_speed
    rec = Record()
    left = None  # substeps to go once in contact (with settle)
    for cmd_l, cmd_r in commands:
        if left is not None and left <= 0:
            break
        for _ in range(n):
            before = kinetic_energy(robot)
            speeds_before = [w.velocity.length for w in robot.wheels]
            robot.drive(cmd_l * top, cmd_r * top, h, 1)
            work = sum(
                motor.impulse * max(v0, w.velocity.length)
                for motor, w, v0 in zip(robot.motors, robot.wheels, speeds_before)
            )
            slack = SOLVER_PRECISION * before + 1e-9
            rec.energy_gain.append(kinetic_energy(robot) - before - work - slack)
            rec.speed.append(robot.chassis.velocity.length)
            rec.wheel.append(max(abs(robot.omega_l), abs(robot.omega_r)))
            force = contact_force(robot, h)
            rec.force.append(force)
            rec.in_contact.append(force > 0 or bool(world.space.shape_query(robot.shape)))
            rec.overlap.append(overlap(world))
            rec.pose.append(robot.pose)
            if settle is not None:
                if left is None and rec.in_contact[-1]:
                    left = round(settle / h)
                left = None if left is None else left - 1
    return rec

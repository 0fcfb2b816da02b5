"""The differential-drive robot: a dynamic chassis, two motored wheels, friction-limited traction.

Physics model (top-down, pymunk):

- The chassis is a dynamic body whose position is the midpoint between the wheel contact
  points (the point odometry tracks); its centre of mass sits there too.
- Traction is solved in Chipmunk's C solver, as in pymunk's tank example: a kinematic *control
  body* moves with the velocity the wheels' surface speeds imply (forward ``(r_L w_L + r_R w_R)/2``,
  no sideways motion, yaw rate ``(r_R w_R - r_L w_L)/L``). A ``PivotJoint`` at the axle midpoint
  drives the chassis toward that velocity with at most ``mu * N`` of force (``N`` is the load on the
  drive wheels), and a ``GearJoint`` drives its yaw rate with at most ``mu * N * L / 2`` of torque.
  Both have ``max_bias = 0``: they act on velocities only, like friction. When the wheels demand
  more than friction gives, the joints saturate and the chassis slides (longitudinal and lateral
  slip); when the chassis is pinned against an obstacle, the wheels spin on.
- Each wheel is a gear motor with a proportional speed loop: torque ``K (w_cmd - w)`` limited to
  ``motor_max_torque``, with ``K`` chosen so that the loop has ``motor_time_constant`` while the
  wheels carry the robot. While a joint sticks, the wheels accelerate the whole robot (the
  chassis mass and inertia reflected onto the wheels); while it slides, each wheel only feels the
  saturated friction force, so it spins up as fast as the motor allows. The default motors can
  out-accelerate traction, as a real DaNI's can.
- The passive caster carries ``1 - drive_load_fraction`` of the weight and swivels freely: it
  lowers the traction of the drive wheels and adds no friction of its own.
- Chipmunk moves bodies with the velocities of the previous solve before it solves the new
  ones, so the wheel angles (what the encoders count) advance with the wheel speeds that produced
  those velocities, one substep behind the motor update. Encoder counts and motion stay in step.
"""

from __future__ import annotations

import math

import pymunk
from pymunk._chipmunk import lib as _lib

from diffdrive_env.config import GRAVITY, RobotConfig

ROBOT_COLLISION_TYPE = 1
ROBOT_CATEGORY = 0b10


class Robot:
    """A DaNI-like two-wheeled robot in a pymunk space.

    ``wheel_radius`` and ``track_width`` are the *nominal* values, what the robot's configuration
    tells odometry; the physics uses the actual ones (with ``wheel_radius_error`` and
    ``track_width_error`` applied).
    """

    def __init__(self, space: pymunk.Space, cfg: RobotConfig, pose: tuple[float, float, float]):
        self.cfg = cfg
        self.wheel_radius = cfg.wheel_radius
        self.track_width = cfg.track_width
        self.max_wheel_speed = cfg.max_wheel_speed
        self.radius_l, self.radius_r = cfg.actual_wheel_radii
        self.actual_track = cfg.actual_track_width

        m = cfg.mass
        inertia = m * (cfg.chassis_length**2 + cfg.chassis_width**2) / 12
        self.chassis = pymunk.Body(m, inertia)
        self.chassis.position = pose[0], pose[1]
        self.chassis.angle = pose[2]
        half_l, half_w = cfg.chassis_length / 2, cfg.chassis_width / 2
        corners = [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]
        self.shape = pymunk.Poly(self.chassis, corners)
        self.shape.friction = 0.3
        self.shape.elasticity = 0.0
        self.shape.collision_type = ROBOT_COLLISION_TYPE
        self.shape.filter = pymunk.ShapeFilter(
            categories=ROBOT_CATEGORY, mask=pymunk.ShapeFilter.ALL_MASKS() ^ ROBOT_CATEGORY
        )

        normal_load = cfg.drive_load_fraction * m * GRAVITY  # [N] on both drive wheels
        self.max_friction_force = cfg.friction * normal_load
        self.max_friction_torque = cfg.friction * normal_load * self.actual_track / 2
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = self.chassis.position
        self.control.angle = self.chassis.angle
        self.pivot = pymunk.PivotJoint(self.control, self.chassis, (0, 0), (0, 0))
        self.pivot.max_bias = 0.0
        self.pivot.max_force = self.max_friction_force
        self.gear = pymunk.GearJoint(self.control, self.chassis, 0.0, 1.0)
        self.gear.max_bias = 0.0
        self.gear.max_force = self.max_friction_torque
        space.add(self.chassis, self.shape, self.control, self.pivot, self.gear)
        space.step(0.0)  # lets pymunk validate the bodies once; later steps go straight to C
        self._space_ptr = space._space
        self._chassis_ptr = self.chassis._body
        self._control_ptr = self.control._body
        self._pivot_ptr = self.pivot._constraint
        self._gear_ptr = self.gear._constraint

        # Wheel-space inertias: u = (w_L + w_R)/2 drives forward motion, d = (w_R - w_L)/2 yaw.
        r = (self.radius_l + self.radius_r) / 2
        jw = cfg.wheel_inertia
        self._r_mean = r
        self._lin_stick = 2 * jw + m * r * r
        self._ang_stick = 2 * jw + 4 * inertia * r * r / self.actual_track**2
        self._slide = 2 * jw
        self._gain = (jw + m * r * r / 2) / cfg.motor_time_constant  # [N m s/rad]
        self._max_torque = cfg.motor_max_torque

        self.omega_l = self.omega_r = 0.0  # [rad/s] actual wheel speeds
        self.angle_l = self.angle_r = 0.0  # [rad] wheel angles, what the encoders count
        self._slip_force = 0.0  # [N] friction along the heading while the pivot slides, else 0
        self._slip_torque = 0.0  # [N m] friction yaw torque while the gear slides, else 0
        self._pivot_slides = self._gear_slides = False

    def drive(self, cmd_l: float, cmd_r: float, h: float, substeps: int) -> None:
        """Run ``substeps`` physics steps of ``h`` seconds with wheel speed commands [rad/s].

        Per substep: advance the wheel angles with the speeds the chassis is moving with, update
        the motors, aim the traction joints, let Chipmunk step, and read whether traction
        saturated (and with which force) for the next motor update. This is the hot path of the
        environment: it talks to Chipmunk through pymunk's cffi handles to skip the Python
        property layers (a documented choice, see the README's Performance section).
        """
        chassis, control = self._chassis_ptr, self._control_ptr
        space = self._space_ptr
        rl, rr, track, rmean = self.radius_l, self.radius_r, self.actual_track, self._r_mean
        gain, tmax = self._gain, self._max_torque
        f_max, t_max = self.max_friction_force, self.max_friction_torque
        f_lim, t_lim = 0.999 * f_max * h, 0.999 * t_max * h
        wl, wr = self.omega_l, self.omega_r
        al, ar = self.angle_l, self.angle_r
        slip_force, slip_torque = self._slip_force, self._slip_torque
        pivot_slides, gear_slides = self._pivot_slides, self._gear_slides
        inv_slide, inv_lin, inv_ang = 1 / self._slide, 1 / self._lin_stick, 1 / self._ang_stick
        pivot, gear = self._pivot_ptr, self._gear_ptr
        cos, sin, hypot = math.cos, math.sin, math.hypot
        get_angle, get_spin = _lib.cpBodyGetAngle, _lib.cpBodyGetAngularVelocity
        set_velocity, set_spin = _lib.cpBodySetVelocity, _lib.cpBodySetAngularVelocity
        get_impulse, space_step = _lib.cpConstraintGetImpulse, _lib.cpSpaceStep
        for _ in range(substeps):
            # Chipmunk first moves the chassis with the velocity solved last substep, which the
            # current wheel speeds produced: the wheel angles advance with those speeds.
            al += wl * h
            ar += wr * h
            tl = min(max(gain * (cmd_l - wl), -tmax), tmax)
            tr = min(max(gain * (cmd_r - wr), -tmax), tmax)
            if pivot_slides:
                du = (tl + tr - rmean * slip_force) * inv_slide
            else:
                du = (tl + tr) * inv_lin
            if gear_slides:
                dd = (tr - tl - 2 * rmean * slip_torque / track) * inv_slide
            else:
                dd = (tr - tl) * inv_ang
            wl += (du - dd) * h
            wr += (du + dd) * h

            v = (rl * wl + rr * wr) / 2
            w = (rr * wr - rl * wl) / track
            # The velocity solved now moves the chassis in the *next* substep, while it turns
            # from angle + w_now h to that + w h: aim it at the middle of that turn, so that
            # the substep integration is time-centred (second order) rather than lagging.
            angle = get_angle(chassis) + (get_spin(chassis) + 0.5 * w) * h
            c, s = cos(angle), sin(angle)
            set_velocity(control, (v * c, v * s))
            set_spin(control, w)
            space_step(space, h)

            pivot_slides = get_impulse(pivot) >= f_lim
            if pivot_slides:
                # Sliding friction pulls the chassis toward the wheels' velocity: its direction
                # is that of the remaining velocity error, its magnitude the friction limit.
                vel = _lib.cpBodyGetVelocity(chassis)
                ex, ey = v * c - vel.x, v * s - vel.y
                norm = hypot(ex, ey)
                slip_force = f_max * (ex * c + ey * s) / norm if norm else 0.0
            gear_slides = get_impulse(gear) >= t_lim
            if gear_slides:
                err = w - get_spin(chassis)
                slip_torque = math.copysign(t_max, err) if err else 0.0
        self.omega_l, self.omega_r = wl, wr
        self.angle_l, self.angle_r = al, ar
        self._slip_force, self._slip_torque = slip_force, slip_torque
        self._pivot_slides, self._gear_slides = pivot_slides, gear_slides

    @property
    def pose(self) -> tuple[float, float, float]:
        """True (x, y, theta) of the axle midpoint, theta wrapped to (-pi, pi]."""
        pos = _lib.cpBodyGetPosition(self._chassis_ptr)  # skips pymunk's Vec2d layer
        return pos.x, pos.y, wrap_angle(_lib.cpBodyGetAngle(self._chassis_ptr))

    @property
    def bounding_radius(self) -> float:
        """Radius of the circle around the axle midpoint that holds the chassis [m]."""
        return self.cfg.bounding_radius


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi

"""The differential-drive robot: a dynamic chassis, two motored wheels, friction-limited traction.

Physics model (top-down, pymunk), everything solved together in Chipmunk's C solver:

- The **chassis** is a dynamic body whose position is the midpoint between the wheel contact
  points (the point odometry tracks); its centre of mass sits there too. It collides with the
  walls and obstacles.
- Each **wheel** is a dynamic body with one degree of freedom: its contact-patch surface speed
  ``r w`` along the heading. Its mass is the wheel's rotational inertia seen at the tyre,
  ``wheel_inertia / r**2``, so a wheel stores the kinetic energy ``J w**2 / 2`` a spinning gear
  motor does. A rigid groove joint to the ground frame keeps its sideways velocity at zero (a
  wheel rolls, it does not translate sideways).
- **Traction** is Coulomb friction at each contact patch: a ``PivotJoint`` between the wheel and
  the chassis at the contact point, with ``max_force = mu * N / 2`` (``N`` the load on both drive
  wheels) and ``max_bias = 0`` (velocities only, like friction). The solver finds the impulse that
  removes the slip and clamps it to the friction circle, so friction can stop a slip within a
  substep but never reverse it, and the wheel and the chassis exchange exactly opposite impulses:
  the wheel slows by what the chassis gains. ``friction=inf`` makes the joints rigid: no slip.
- Each **motor** is a proportional speed loop, ``T = K (w_cmd - w)`` limited to
  ``motor_max_torque``, with ``K`` chosen so that the loop has ``motor_time_constant`` while the
  wheels carry the robot. It acts as a velocity constraint toward the commanded surface speed with
  at most ``|T| / r`` of force, so a free-spinning wheel reaches the command and stops there
  instead of overshooting, at any wheel inertia; the force the motors put into the chassis never
  exceeds ``motor_max_torque / r`` per wheel.
- The passive caster carries ``1 - drive_load_fraction`` of the weight and swivels freely: it
  lowers the traction of the drive wheels and adds no friction of its own.
- Chipmunk moves bodies with the velocities of the previous solve before it solves the new
  ones, so the wheel angles (what the encoders count) advance with the wheel speeds that produced
  those velocities. The wheels' rolling direction (the ground frame) is aimed at the heading
  half-way through the substep that the solved velocity moves the chassis in, so that the
  integration is time-centred (second order) rather than lagging.

That is the ``"pivot"`` traction model (``SimConfig.traction_model``). Its wheel body sits in the
chain chassis - traction - wheel - groove - ground, and Chipmunk's Gauss-Seidel solve shrinks an
error along that chain by only ``1 / (1 + m_wheel / m_chassis)`` per iteration, so it needs 20
iterations. The ``"split"`` model takes the light body out of the sideways chain:

- each tyre's traction is two constraints on the chassis' contact point: **lengthwise** a groove
  on the wheel body (turned to the rolling direction every substep), **sideways** a groove on the
  kinematic ground frame, which has no sideways give at all;
- the wheel keeps no sideways joint: every substep its velocity is turned to the new rolling
  direction at the same speed (a turning wheel keeps its spin energy);
- Coulomb's circle becomes the two constraints' force limits, chosen per substep from the slip
  and the last forces so that the force stays on or inside it (``native.friction_limits``).

The motor is the same in both. Chipmunk solves the split model in 10 iterations at the default
wheels (``config.solver_iterations``: more for heavy wheels, whose lengthwise chain converges
slowly), and both models pass the same fidelity tests. ``"split"`` is the default; protocols
v0-v2 pin ``"pivot"``.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from diffdrive_env.config import GRAVITY, RobotConfig
from diffdrive_env.sim import chipmunk as cp
from diffdrive_env.sim import native
from diffdrive_env.sim.fleet import FloorPatch, friction_at
from diffdrive_env.sim.native import friction_limits

ROBOT_COLLISION_TYPE = 1
ROBOT_CATEGORY = 0b10
_GROOVE = 1e3  # [m] half-length of the wheel grooves; positions are re-centred every period


class Robot:
    """A DaNI-like two-wheeled robot in a pymunk space.

    ``wheel_radius`` and ``track_width`` are the *nominal* values, what the robot's configuration
    tells odometry; the physics uses the actual ones (with ``wheel_radius_error`` and
    ``track_width_error`` applied).
    """

    def __init__(
        self,
        space: pymunk.Space,
        cfg: RobotConfig,
        pose: tuple[float, float, float],
        floor: tuple[FloorPatch, ...] = (),
        traction_model: str = "split",
    ):
        self.cfg = cfg
        self.floor = floor
        self.traction_model = traction_model
        self._split = traction_model == "split"
        self.wheel_radius = cfg.wheel_radius
        self.track_width = cfg.track_width
        self.max_wheel_speed = cfg.max_wheel_speed
        self.radius_l, self.radius_r = cfg.actual_wheel_radii
        self.actual_track = cfg.actual_track_width

        self._add_chassis(space, pose)
        # [N] friction per wheel: the drive wheels share drive_load_fraction of the weight.
        self.wheel_load = cfg.drive_load_fraction * cfg.mass * GRAVITY / 2
        self.max_friction_force = cfg.friction * self.wheel_load
        self.wheels: list[pymunk.Body] = []
        self.grounds: list[pymunk.Body] = []
        self.traction: list[pymunk.Constraint] = []  # per wheel: the pivot, or lengthwise
        self.lateral: list[pymunk.GrooveJoint] = []  # split: per wheel, sideways
        self.motors: list[pymunk.GrooveJoint] = []
        self.constraints: list[pymunk.Constraint] = []  # in the order added (the solver's)
        add_wheel = self._add_split_wheel if self._split else self._add_wheel
        for radius, side in ((self.radius_l, 1.0), (self.radius_r, -1.0)):
            add_wheel(space, radius, side)
        space.step(0.0)  # lets pymunk validate the bodies once; later steps go straight to C
        self._space_ptr = cp.space_handle(space)
        self._chassis_ptr = cp.body_handle(self.chassis)
        self._wheel_ptrs = tuple(cp.body_handle(w) for w in self.wheels)
        self._ground_ptrs = tuple(cp.body_handle(g) for g in self.grounds)
        self._traction_ptrs = tuple(cp.constraint_handle(j) for j in self.traction)
        self._motor_ptrs = tuple(cp.constraint_handle(j) for j in self.motors)
        self._lateral_ptrs = tuple(cp.constraint_handle(j) for j in self.lateral)
        # What drive() unpacks on every call, in one tuple: the handles and the actual geometry.
        # (The cffi handles also keep a copied Robot from reusing these C objects' addresses:
        # cffi refuses to copy them.)
        self._drive_args = (
            self._chassis_ptr, self._space_ptr, *self._wheel_ptrs, *self._ground_ptrs,
            *self._traction_ptrs, *self._motor_ptrs, *self._lateral_ptrs,
            self.radius_l, self.radius_r, self.actual_track / 2,
        )  # fmt: skip
        self._native = native.available()
        # The same handles as C addresses, for the compiled loops (chassis, space, wheels,
        # grounds, traction, motors, and split's sideways traction), or None where they do not
        # run.
        self.addresses = native.handles(self._drive_args[:-3]) if self._native else None

        m = cfg.mass
        r = (self.radius_l + self.radius_r) / 2
        self._load = cfg.wheel_inertia + m * r * r / 2  # [kg m^2] one motor's share of the robot
        self._gain = self._load / cfg.motor_time_constant  # [N m s/rad]
        self._max_torque = cfg.motor_max_torque
        self._step = math.nan  # [s] the physics step self._motors is for
        self._geometry = np.empty(7)  # radii, half track, then gain and torque limit per motor
        # What the substeps carry over, in and out of drive(): actual wheel speeds [rad/s],
        # wheel angles [rad] (what the encoders count), the direction the wheels rolled in at
        # the last solve [rad], the chassis spin before it [rad/s], and the motors' force
        # limits as Chipmunk holds them [N]; for the split model then the (lengthwise, sideways)
        # friction limits of the last substep [N] per wheel (left, right), and each wheel's
        # friction circle mu N [N] (update_traction sets it from the floor).
        self._state = np.zeros(14)
        self._state[4] = pose[2]
        self._state[12:14] = self.max_friction_force
        self._angles = self._state[None, 2:4]
        self._angles.flags.writeable = False

    @property
    def omega_l(self) -> float:
        """Actual speed of the left wheel [rad/s]."""
        return float(self._state[0])

    @property
    def omega_r(self) -> float:
        """Actual speed of the right wheel [rad/s]."""
        return float(self._state[1])

    @property
    def angle_l(self) -> float:
        """Angle the left wheel has turned since the start [rad] (what its encoder counts)."""
        return float(self._state[2])

    @property
    def angle_r(self) -> float:
        """Angle the right wheel has turned since the start [rad]."""
        return float(self._state[3])

    @property
    def wheel_angles(self) -> np.ndarray:
        """(1, 2) the (left, right) wheel angles [rad], as the encoders take them: a read-only
        view that follows the robot as it drives (copy it to keep a value)."""
        return self._angles

    def _add_chassis(self, space: pymunk.Space, pose: tuple[float, float, float]) -> None:
        """The chassis body and its collision box, at ``pose``."""
        cfg = self.cfg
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
        space.add(self.chassis, self.shape)

    def _add_wheel(self, space: pymunk.Space, radius: float, side: float) -> None:
        """One wheel (``side`` +1 left, -1 right): its body, its ground frame, and the rolling,
        motor and traction constraints, added to ``space`` in the solver's order."""
        wheel, ground = self._wheel_bodies(radius)
        contact = (0.0, side * self.actual_track / 2)
        friction = pymunk.PivotJoint(wheel, self.chassis, (0, 0), contact)
        friction.max_bias = 0.0
        if math.isfinite(self.max_friction_force):
            friction.max_force = self.max_friction_force
        # Ground frame along the rolling direction: no sideways motion (rigid), and the
        # motor as a force-limited velocity constraint along the heading.
        rolls = pymunk.GrooveJoint(ground, wheel, (-_GROOVE, 0), (_GROOVE, 0), (0, 0))
        motor = pymunk.GrooveJoint(ground, wheel, (0, -_GROOVE), (0, _GROOVE), (0, 0))
        for joint in (rolls, motor):
            joint.max_bias = 0.0
        motor.max_force = 0.0
        # Chipmunk applies the constraints in the order they were added, every iteration: the
        # traction joint last, so that a wheel and the chassis leave every solve coupled (no
        # slip the friction limit does not allow) even where a light wheel meets a heavy
        # chassis and the motor's push has not fully spread through them yet.
        self._keep(space, wheel, ground, [rolls, motor, friction], friction, motor)

    def _add_split_wheel(self, space: pymunk.Space, radius: float, side: float) -> None:
        """``_add_wheel`` for the split traction model: the motor, then lengthwise and sideways
        traction at the contact point (limits set per substep), in the solver's order."""
        wheel, ground = self._wheel_bodies(radius)
        contact = (0.0, side * self.actual_track / 2)
        motor = pymunk.GrooveJoint(ground, wheel, (0, -_GROOVE), (0, _GROOVE), (0, 0))
        lengthwise = pymunk.GrooveJoint(wheel, self.chassis, (0, -_GROOVE), (0, _GROOVE), contact)
        sideways = pymunk.GrooveJoint(ground, self.chassis, (-_GROOVE, 0), (_GROOVE, 0), contact)
        for joint in (motor, lengthwise, sideways):
            joint.max_bias = 0.0
        motor.max_force = 0.0
        self._keep(space, wheel, ground, [motor, lengthwise, sideways], lengthwise, motor)
        self.lateral.append(sideways)

    def _wheel_bodies(self, radius: float) -> tuple[pymunk.Body, pymunk.Body]:
        """A wheel (its inertia at the tyre as mass) and its kinematic ground frame, both on
        the chassis."""
        wheel = pymunk.Body(self.cfg.wheel_inertia / radius**2, math.inf)
        ground = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        for body in (wheel, ground):
            body.position = self.chassis.position
            body.angle = self.chassis.angle
        return wheel, ground

    def _keep(self, space, wheel, ground, constraints, traction, motor) -> None:
        """Add a wheel's bodies and ``constraints`` to ``space`` in that (the solver's) order,
        and remember them."""
        space.add(wheel, ground, *constraints)
        self.constraints += constraints
        self.wheels.append(wheel)
        self.grounds.append(ground)
        self.traction.append(traction)
        self.motors.append(motor)

    def motor_loops(self, h: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """(gain [N m s/rad], torque limit [N m]) of the (left, right) speed loops for physics
        steps of ``h`` seconds.

        A loop faster than the physics step cannot be followed by it: in one step the gain
        ``K = load / tau`` would push the wheel's share of the robot ``h / tau`` times past the
        command, and Chipmunk's warm start carries that push into the next step before a light
        wheel can feel it. The time constant is therefore at least ``h`` (a dead-beat loop).
        """
        gain = self._gain if self.cfg.motor_time_constant >= h else self._load / h
        g_l, g_r = self.cfg.motor_gain_error
        tmax = self.cfg.motor_max_torque
        return (gain * (1 + g_l), tmax * (1 + g_l)), (gain * (1 + g_r), tmax * (1 + g_r))

    def set_physics_step(self, h: float) -> None:
        """Set the motors' speed loops (and the compiled loops' geometry) for steps of ``h``
        seconds; ``drive`` does it when ``h`` changes."""
        self._motors, self._step = self.motor_loops(h), h
        (gain_l, tmax_l), (gain_r, tmax_r) = self._motors
        rl, rr, half_track = self._drive_args[-3:]
        self._geometry[:] = (rl, rr, half_track, gain_l, tmax_l, gain_r, tmax_r)

    def drive(self, cmd_l: float, cmd_r: float, h: float, substeps: int) -> None:
        """Run ``substeps`` physics steps of ``h`` seconds with wheel speed commands [rad/s].

        Per substep: advance the wheel angles with the speeds the chassis is moving with, set the
        motors' force limits from the speed loop, aim the rolling direction, let Chipmunk solve
        chassis, wheels, traction and contacts together, and read the wheel speeds back. This is
        the hot path of the environment: the loop is compiled (``native.drive_one``, calling
        Chipmunk at its C addresses) where ``native.available()``, and otherwise talks to
        Chipmunk through pymunk's cffi handles, skipping the Python property layers; both give
        the same bits (a documented choice, see the README's Performance section).
        """
        if h != self._step:
            self.set_physics_step(h)
        if self.floor:
            self.update_traction()
        if self._native:
            drive = native.drive_one_split if self._split else native.drive_one
            drive(
                native.functions(), self.addresses, self._geometry, self._state,
                cmd_l, cmd_r, h, substeps,
            )  # fmt: skip
        elif self._split:
            self._drive_split_in_python(cmd_l, cmd_r, h, substeps)
        else:
            self._drive_in_python(cmd_l, cmd_r, h, substeps)

    def _drive_in_python(self, cmd_l: float, cmd_r: float, h: float, substeps: int) -> None:
        """``drive``'s substeps through cffi from Python: what ``native.drive_one`` compiles."""
        (
            chassis, space, wheel_l, wheel_r, ground_l, ground_r,
            traction_l, traction_r, motor_l, motor_r, rl, rr, half_track,
        ) = self._drive_args  # fmt: skip
        (gain_l, tmax_l), (gain_r, tmax_r) = self._motors
        wl, wr, al, ar, rolling, last_spin, force_l, force_r = self._state[:8].tolist()
        cos, sin = math.cos, math.sin
        get_angle, get_spin = cp.body_get_angle, cp.body_get_angular_velocity
        get_velocity, set_velocity = cp.body_get_velocity, cp.body_set_velocity
        set_angle, set_position = cp.body_set_angle, cp.body_set_position
        set_max_force, set_anchor = cp.constraint_set_max_force, cp.pivot_joint_set_anchor_b
        space_step = cp.space_step
        # Re-centre the force-free bodies on the chassis once a period, so that their grooves
        # never run out however long the wheels slip.
        centre = cp.body_get_position(chassis)
        set_position(wheel_l, centre)
        set_position(wheel_r, centre)
        set_position(ground_l, centre)
        set_position(ground_r, centre)
        vl, vr = cmd_l * rl, cmd_r * rr  # [m/s] commanded surface speeds
        for _ in range(substeps):
            # Chipmunk first moves the bodies with the velocities solved last substep, which the
            # current wheel speeds produced: the wheel angles advance with those speeds.
            al += wl * h
            ar += wr * h
            # min(|K (w_cmd - w)|, T_max) / r, with comparisons instead of a call; a limit
            # Chipmunk holds already (a saturated motor) is not set again.
            torque = abs(gain_l * (cmd_l - wl))
            force = (tmax_l if torque > tmax_l else torque) / rl
            if force != force_l:
                set_max_force(motor_l, force)
                force_l = force
            torque = abs(gain_r * (cmd_r - wr))
            force = (tmax_r if torque > tmax_r else torque) / rr
            if force != force_r:
                set_max_force(motor_r, force)
                force_r = force
            # The velocity solved now moves the chassis in the *next* substep, while it turns
            # from angle + spin h to about that + spin h: roll the wheels along the middle of
            # that turn, and put the contact points on that rolling axis.
            spin = get_spin(chassis)
            ahead = (spin - 0.5 * last_spin) * h  # half of the next spin, extrapolated linearly
            last_spin = spin
            rolling = get_angle(chassis) + spin * h + ahead
            c, s = cos(rolling), sin(rolling)
            ca, sa = cos(ahead), sin(ahead)
            set_anchor(traction_l, (-sa * half_track, ca * half_track))
            set_anchor(traction_r, (sa * half_track, -ca * half_track))
            set_angle(ground_l, rolling)
            set_angle(ground_r, rolling)
            set_velocity(ground_l, (vl * c, vl * s))
            set_velocity(ground_r, (vr * c, vr * s))
            space_step(space, h)
            vel = get_velocity(wheel_l)
            wl = (vel.x * c + vel.y * s) / rl
            vel = get_velocity(wheel_r)
            wr = (vel.x * c + vel.y * s) / rr
        self._state[:8] = (wl, wr, al, ar, rolling, last_spin, force_l, force_r)

    def _drive_split_in_python(self, cmd_l: float, cmd_r: float, h: float, substeps: int) -> None:
        """``_drive_in_python`` for the split traction model (``native.drive_one_split``
        compiles it)."""
        space, wheel_l, wheel_r = self._drive_args[1:4]
        rl, rr = self._drive_args[-3:-1]
        get_velocity, space_step = cp.body_get_velocity, cp.space_step
        state = self._state.tolist()
        self.recentre()
        for _ in range(substeps):
            c, s = self.split_substep(state, cmd_l, cmd_r, h)
            space_step(space, h)
            vel = get_velocity(wheel_l)
            state[0] = (vel.x * c + vel.y * s) / rl
            vel = get_velocity(wheel_r)
            state[1] = (vel.x * c + vel.y * s) / rr
        self._state[:] = state

    def recentre(self) -> None:
        """Put the force-free bodies (wheels and ground frames) on the chassis (once a period,
        so that their grooves never run out however long the wheels slip)."""
        centre = cp.body_get_position(self._chassis_ptr)
        for body in (*self._wheel_ptrs, *self._ground_ptrs):
            cp.body_set_position(body, centre)

    def split_substep(self, state: list, cmd_l: float, cmd_r: float, h: float) -> tuple:
        """The split model's work before one substep (``native._split_substep`` compiles it):
        advance the wheel angles, set the motors' and both tyres' force limits, aim the rolling
        direction and turn the wheels' velocities to it. ``state``: ``self._state`` as a list,
        changed in place. Returns the rolling direction's (cos, sin)."""
        (
            chassis, _, wheel_l, wheel_r, ground_l, ground_r, along_l, along_r,
            motor_l, motor_r, across_l, across_r, rl, rr, half_track,
        ) = self._drive_args  # fmt: skip
        (gain_l, tmax_l), (gain_r, tmax_r) = self._motors
        set_max_force, set_anchor = cp.constraint_set_max_force, cp.groove_joint_set_anchor_b
        set_angle, set_velocity = cp.body_set_angle, cp.body_set_velocity
        get_impulse, cos, sin = cp.constraint_get_impulse, math.cos, math.sin
        wl, wr = state[0], state[1]
        state[2] += wl * h
        state[3] += wr * h
        torque = abs(gain_l * (cmd_l - wl))
        force = (tmax_l if torque > tmax_l else torque) / rl
        if force != state[6]:
            set_max_force(motor_l, force)
            state[6] = force
        torque = abs(gain_r * (cmd_r - wr))
        force = (tmax_r if torque > tmax_r else torque) / rr
        if force != state[7]:
            set_max_force(motor_r, force)
            state[7] = force
        spin = cp.body_get_angular_velocity(chassis)
        ahead = (spin - 0.5 * state[5]) * h
        state[5] = spin
        rolling = cp.body_get_angle(chassis) + spin * h + ahead
        state[4] = rolling
        c, s = cos(rolling), sin(rolling)
        ca, sa = cos(ahead), sin(ahead)
        ax, ay = -sa * half_track, ca * half_track  # the left contact; the right is -(ax, ay)
        set_anchor(along_l, (ax, ay))
        set_anchor(across_l, (ax, ay))
        set_anchor(along_r, (-ax, -ay))
        set_anchor(across_r, (-ax, -ay))
        if state[12] < math.inf:  # friction=inf: rigid traction, no limits to set
            # Each contact point's slip over its tyre as the solve will see it: the contacts
            # lie across the rolling direction, so the spin moves them along it only.
            v = cp.body_get_velocity(chassis)
            along = v.x * c + v.y * s
            across = v.y * c - v.x * s
            state[8], state[9] = friction_limits(
                state[12], along - spin * half_track - wl * rl, across,
                get_impulse(along_l), get_impulse(across_l), state[8], state[9], state[6], h,
            )  # fmt: skip
            state[10], state[11] = friction_limits(
                state[13], along + spin * half_track - wr * rr, across,
                get_impulse(along_r), get_impulse(across_r), state[10], state[11], state[7], h,
            )  # fmt: skip
            set_max_force(along_l, state[8])
            set_max_force(across_l, state[9])
            set_max_force(along_r, state[10])
            set_max_force(across_r, state[11])
        for body in (ground_l, ground_r, wheel_l, wheel_r):
            set_angle(body, rolling)
        vl, vr = cmd_l * rl, cmd_r * rr
        set_velocity(ground_l, (vl * c, vl * s))
        set_velocity(ground_r, (vr * c, vr * s))
        set_velocity(wheel_l, (wl * rl * c, wl * rl * s))
        set_velocity(wheel_r, (wr * rr * c, wr * rr * s))
        return c, s

    def update_traction(self, offset: tuple[float, float] = (0.0, 0.0)) -> None:
        """Each wheel's friction limit from the floor patch under its contact point (once a
        control period: patches are tens of centimetres, a period moves the robot 4 cm).
        ``offset``: where the robot's room sits in its space (patches are in the room's frame)."""
        centre = cp.body_get_position(self._chassis_ptr)
        x, y = centre.x - offset[0], centre.y - offset[1]
        angle = cp.body_get_angle(self._chassis_ptr)
        half_track = self._drive_args[-1]
        c, s = math.cos(angle), math.sin(angle)
        for k, (joint, side) in enumerate(zip(self._traction_ptrs, (1.0, -1.0))):
            mu = friction_at(
                self.floor, self.cfg.friction, x - side * half_track * s, y + side * half_track * c
            )
            if self._split:  # the substeps set both constraints' limits from it
                self._state[12 + k] = mu * self.wheel_load
            else:
                cp.constraint_set_max_force(joint, mu * self.wheel_load)

    def friction_under_wheels(self) -> tuple[float, float]:
        """The friction coefficients under the (left, right) contact points now."""
        x, y, angle = self.pose
        c, s, h = math.cos(angle), math.sin(angle), self.actual_track / 2
        base = self.cfg.friction
        return (
            friction_at(self.floor, base, x - h * s, y + h * c),
            friction_at(self.floor, base, x + h * s, y - h * c),
        )

    @property
    def pose(self) -> tuple[float, float, float]:
        """True (x, y, theta) of the axle midpoint, theta wrapped to (-pi, pi]."""
        pos = cp.body_get_position(self._chassis_ptr)  # skips pymunk's Vec2d layer
        return pos.x, pos.y, wrap_angle(cp.body_get_angle(self._chassis_ptr))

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

"""Every parameter of the world in one place: grouped, in SI units, validated on construction.

The groups are frozen dataclasses. ``make_config(preset, **overrides)`` builds an ``EnvConfig``
from a preset and flat keyword overrides (``friction=0.4``, ``num_rays=16``); each field name is
unique across groups, so a flat name finds its group. An unknown name or a bad value is a
``ValueError`` that names it and says what is allowed.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from deduction.checks import integer, real_number
from diffdrive_env.robots import robot_values
from diffdrive_env.sim.fleet import COMMAND_DELAY_RANGE

GRAVITY = 9.81  # [m/s^2]

# Ranges of the robot parameters where the physics is tested (and so accepted).
MASS_RANGE = (0.5, 200.0)  # [kg]
CHASSIS_SIZE_RANGE = (0.05, 1.0)  # [m] length and width of the collision box
FRICTION_RANGE = (0.01, 1e6)  # [-] finite mu; math.inf is accepted too (no slip)
MOTOR_TORQUE_RANGE = (0.01, 100.0)  # [N m] per wheel
MOTOR_TIME_CONSTANT_RANGE = (0.001, 10.0)  # [s]
WHEEL_MASS_RATIO_RANGE = (0.1, 1.0)  # [-] (wheel_inertia / r**2) / mass, r each actual radius
WHEEL_RADIUS_RANGE = (0.01, 0.5)  # [m] nominal
TRACK_WIDTH_RANGE = (0.02, 1.0)  # [m] nominal, and below chassis_width
MAX_WHEEL_SPEED_RANGE = (0.1, 1000.0)  # [rad/s], and MAX_SUBSTEP_TRAVEL per physics step
MAX_TOP_SPEED = 5.0  # [m/s] max_wheel_speed x the larger actual wheel radius
DRIVE_LOAD_FRACTION_RANGE = (0.05, 1.0)  # [-]
SUBSTEPS_RANGE = (1, 1000)  # [-] physics steps per control period
DT_RANGE = (1e-3, 20.0)  # [s] the control period: 1 kHz to the longest 1000 substeps allow
ENCODER_NOISE_RANGE = (0.0, 1000.0)  # [rad/s] as max_wheel_speed's top (more: inf readings)
SERVO_RATE_RANGE = (1e-3, 1e3)  # [rad/s] the swept sensor's servo (beyond: inf or NaN ages)
MAX_REWARD_WEIGHT = 1e6  # [-] any reward weight or penalty (beyond, a reward can reach inf)
MAX_STALL_FORCE_PER_WEIGHT = 10.0  # [-] both motors' stall force 2 T / r over m g
MAX_SUBSTEP_TRAVEL = 0.015  # [m] top speed x physics step: bounds the overlap of a contact
# [m] the fastest point of the chassis (a corner, spinning in place at top speed) per physics
# step: bounds the overlap of a corner that swings into a wall
MAX_CORNER_TRAVEL = 0.03
# [control periods] the longest command latency accepted: 1 s at the default 0.05 s period, ten
# times the slowest real base controller we found (see diffdrive_env.sim.fleet); longer, a
# closed loop over the observations has little left to control.
MAX_COMMAND_DELAY = 20
TRACTION_MODELS = ("pivot", "split")  # SimConfig.traction_model, see diffdrive_env.sim.robot
SPLIT_SOLVER_TOLERANCE = 5e-6  # [-] what solver_iterations leaves of the split model's error


def check_traction_model(value: Any, allow_none: bool = False) -> str | None:
    """``value`` if it names a traction model (``TRACTION_MODELS``; or is None, with
    ``allow_none``), else a ValueError that lists them (SimConfig's check, and every config that
    passes one on to the envs)."""
    if allow_none and value is None:
        return None
    if not isinstance(value, str) or value not in TRACTION_MODELS:
        allowed = "None (the version's) or one of" if allow_none else "one of"
        raise ValueError(f"traction_model must be {allowed} {list(TRACTION_MODELS)}, got {value!r}")
    return value


def _real(obj: Any, name: str, *, allow_inf: bool = False) -> float:
    """Check that field ``name`` of ``obj`` is a real number and store it as a Python float.

    Python and numpy numbers are accepted alike (``np.float32(0.5)``); bools, strings, None and
    arrays are a ``ValueError`` naming the field (``deduction.checks.real_number``). With
    ``allow_inf`` only +inf passes.
    """
    value = real_number(getattr(obj, name), name, allow_inf=allow_inf)
    if value == -math.inf:
        raise ValueError(f"{name} must be a finite number or +inf, got {value!r}")
    object.__setattr__(obj, name, value)
    return value


def _integer(obj: Any, name: str, low: int, high: int) -> int:
    """Check that field ``name`` is an integer in [low, high] and store it as a Python int."""
    value = integer(getattr(obj, name), name, low, high)
    object.__setattr__(obj, name, value)
    return value


def _positive(obj: Any, name: str) -> None:
    if _real(obj, name) <= 0:
        raise ValueError(f"{name} must be > 0, got {getattr(obj, name)!r}")


def _non_negative(obj: Any, name: str) -> None:
    if _real(obj, name) < 0:
        raise ValueError(f"{name} must be >= 0, got {getattr(obj, name)!r}")


def _in_range(obj: Any, name: str, low: float, high: float, *, allow_inf: bool = False) -> None:
    value = _real(obj, name, allow_inf=allow_inf)
    if not (low <= value <= high or (allow_inf and value == math.inf)):
        also = " or math.inf" if allow_inf else ""
        raise ValueError(f"{name} must be in [{low}, {high}]{also}, got {value!r}")


def _is_sequence(value: Any) -> bool:
    """Whether ``value`` is a sequence of values: not a string, nor a scalar (a 0-d array has a
    ``__len__`` that raises)."""
    return not isinstance(value, (str, bytes)) and hasattr(value, "__len__") and np.ndim(value) > 0


def _error_pair(value: Any, name: str) -> tuple[float, float]:
    """A (left, right) pair of systematic errors."""
    if not _is_sequence(value) or len(value) != 2:
        raise ValueError(f"{name} must be a pair (left, right), got {value!r}")
    return _error(value[0], f"{name} left"), _error(value[1], f"{name} right")


def _error(value: Any, name: str) -> float:
    """One systematic error e (actual = nominal * (1 + e)), a number in (-0.5, 0.5)."""
    value = real_number(value, name, allow_inf=True)  # inf: refused below, with the range
    if not -0.5 < value < 0.5:
        raise ValueError(f"{name} must be in (-0.5, 0.5), got {value!r}")
    return value


def _ray_angles(cfg: Any) -> tuple[float, ...]:
    """Explicit ray headings: real numbers in [-pi, pi], increasing (right to left), as many as
    ``num_rays``, spanning ``field_of_view`` (so that neither is silently ignored)."""
    value = cfg.ray_angles
    if not _is_sequence(value):
        raise ValueError(f"ray_angles must be a sequence of headings [rad], got {value!r}")
    angles = tuple(real_number(a, "ray_angles entry") for a in value)
    if len(angles) != cfg.num_rays:
        raise ValueError(
            f"ray_angles has {len(angles)} headings but num_rays is {cfg.num_rays}: give "
            "num_rays=len(ray_angles)"
        )
    if any(abs(a) > math.pi for a in angles) or any(b <= a for a, b in zip(angles, angles[1:])):
        raise ValueError(
            f"ray_angles must increase (right to left) within [-pi, pi], got {angles!r}"
        )
    span = angles[-1] - angles[0]
    if not math.isclose(span, cfg.field_of_view, abs_tol=1e-9):
        raise ValueError(
            f"ray_angles span {span:.6g} rad but field_of_view is {cfg.field_of_view:.6g}: give "
            f"field_of_view={span!r} (or ray_angles=None for an even fan)"
        )
    return angles


def _delay_range(value: Any) -> tuple[int, int]:
    """A (low, high) pair of ints with 0 <= low <= high <= MAX_COMMAND_DELAY."""
    name, allowed = "command_delay_range", f"0 <= low <= high <= {MAX_COMMAND_DELAY}"
    if not _is_sequence(value) or len(value) != 2:
        raise ValueError(f"{name} must be a pair (low, high) of ints, {allowed}, got {value!r}")
    low = integer(value[0], f"{name} low", 0, MAX_COMMAND_DELAY)
    high = integer(value[1], f"{name} high", 0, MAX_COMMAND_DELAY)
    if low > high:
        raise ValueError(f"{name} must have {allowed}, got low {low} > high {high}")
    return low, high


@dataclass(frozen=True)
class RobotConfig:
    """Chassis, wheels, motors and traction (after NI's Robotics Starter Kit 2.0, "DaNI")."""

    mass: float = 4.0  # [kg] chassis with batteries and electronics
    chassis_length: float = 0.30  # [m] collision box along x (forward)
    chassis_width: float = 0.26  # [m] collision box along y (left), wheels inside
    wheel_radius: float = 0.05  # [m] nominal, what the odometry is told
    track_width: float = 0.2  # [m] nominal distance between the wheel contact points
    wheel_radius_error: tuple[float, float] = (0.0, 0.0)  # actual r = nominal * (1 + e)
    track_width_error: float = 0.0  # actual L = nominal * (1 + e)
    friction: float = 0.6  # [-] tyre-floor Coulomb coefficient mu; math.inf: wheels never slip
    drive_load_fraction: float = 0.8  # [-] share of the weight on the two drive wheels
    wheel_inertia: float = 2e-3  # [kg m^2] per wheel, gear-motor rotor reflected through gears
    motor_max_torque: float = 1.0  # [N m] per wheel at the wheel shaft
    motor_time_constant: float = 0.1  # [s] speed loop time constant under the robot's own load
    max_wheel_speed: float = 15.7  # [rad/s] command of 1.0 (about 0.79 m/s at r = 0.05)
    motor_gain_error: tuple[float, float] = (0.0, 0.0)  # per-wheel speed-loop gain and torque
    # limit = nominal * (1 + g): a left/right motor asymmetry
    command_delay: int = 0  # [control periods] the action of step t reaches the motors at step
    # t + command_delay; until the first one arrives they get zero (standstill)

    def __post_init__(self) -> None:
        # The ranges the physics is tested over (tests/sim/test_stability.py sweeps their ends);
        # outside them the model is not known to be honest, so they are refused.
        _in_range(self, "mass", *MASS_RANGE)
        _in_range(self, "chassis_length", *CHASSIS_SIZE_RANGE)
        _in_range(self, "chassis_width", *CHASSIS_SIZE_RANGE)
        _in_range(self, "wheel_radius", *WHEEL_RADIUS_RANGE)
        _in_range(self, "track_width", *TRACK_WIDTH_RANGE)
        _positive(self, "wheel_inertia")
        _in_range(self, "max_wheel_speed", *MAX_WHEEL_SPEED_RANGE)
        _in_range(self, "friction", *FRICTION_RANGE, allow_inf=True)
        _in_range(self, "motor_max_torque", *MOTOR_TORQUE_RANGE)
        _in_range(self, "motor_time_constant", *MOTOR_TIME_CONSTANT_RANGE)
        _in_range(self, "drive_load_fraction", *DRIVE_LOAD_FRACTION_RANGE)
        _integer(self, "command_delay", 0, MAX_COMMAND_DELAY)
        for name in ("wheel_radius_error", "motor_gain_error"):
            object.__setattr__(self, name, _error_pair(getattr(self, name), name))
        object.__setattr__(
            self, "track_width_error", _error(self.track_width_error, "track_width_error")
        )
        self._check_wheel_mass()
        # The strongest wheel: the larger motor gain error on the smaller actual radius.
        torque = self.motor_max_torque * (1 + max(self.motor_gain_error))
        stall = 2 * torque / min(self.actual_wheel_radii) / (self.mass * GRAVITY)
        if stall > MAX_STALL_FORCE_PER_WEIGHT:
            raise ValueError(
                f"motor_max_torque {self.motor_max_torque} N m gives a stall force (2 T / r) of "
                f"{stall:.3g} times the robot's weight; at most {MAX_STALL_FORCE_PER_WEIGHT:g} "
                "times is accepted (contacts cannot hold more): lower motor_max_torque or raise "
                "mass"
            )
        top_speed = self.max_wheel_speed * max(self.actual_wheel_radii)
        if top_speed > MAX_TOP_SPEED:
            raise ValueError(
                f"max_wheel_speed {self.max_wheel_speed} rad/s x wheel_radius (actual, with error) "
                f"gives a top speed of {top_speed:.4g} m/s; at most {MAX_TOP_SPEED:g} m/s is "
                "accepted (faster, contacts gain energy): lower max_wheel_speed or wheel_radius"
            )
        actual_track = self.track_width * (1 + self.track_width_error)
        if actual_track >= self.chassis_width:
            raise ValueError(
                f"the actual track width (track_width {self.track_width} x (1 + "
                f"track_width_error {self.track_width_error}) = {actual_track:.4g} m) must be "
                f"smaller than chassis_width {self.chassis_width}: the wheels sit inside the "
                "footprint; lower track_width or track_width_error, or widen the chassis"
            )

    def _check_wheel_mass(self) -> None:
        """The wheels' inertia seen at the tyre (``wheel_inertia / r**2``, ``r`` each wheel's
        actual radius, as the physics uses it) against the chassis mass: Chipmunk's iterative
        solver couples the two, and converges only while neither is negligible next to the
        other (lighter wheels than 0.1 x mass let a chassis that turns on an impact gain energy,
        heavier ones than the chassis a jammed wall contact)."""
        low, high = WHEEL_MASS_RATIO_RANGE
        for side, radius, error in zip(
            ("left", "right"), self.actual_wheel_radii, self.wheel_radius_error
        ):
            ratio = self.wheel_inertia / radius**2 / self.mass
            if not low <= ratio <= high:
                raise ValueError(
                    f"the {side} wheel's inertia at the tyre (wheel_inertia / r**2 with its "
                    f"actual radius r = wheel_radius {self.wheel_radius} x (1 + "
                    f"wheel_radius_error {error:g}) = {radius:.4g} m: "
                    f"{self.wheel_inertia / radius**2:.4g} kg) must be {low} to {high} times "
                    f"mass ({self.mass} kg), got {ratio:.4g} times: change wheel_inertia or "
                    "wheel_radius_error"
                )

    @property
    def actual_wheel_radii(self) -> tuple[float, float]:
        """Physical (left, right) wheel radii [m], including the systematic error."""
        e_l, e_r = self.wheel_radius_error
        return self.wheel_radius * (1 + e_l), self.wheel_radius * (1 + e_r)

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of the circle about the axle midpoint that holds the chassis."""
        return math.hypot(self.chassis_length / 2, self.chassis_width / 2)

    @property
    def actual_track_width(self) -> float:
        """Physical track width [m], including the systematic error."""
        return self.track_width * (1 + self.track_width_error)


@dataclass(frozen=True)
class EncoderConfig:
    """Incremental wheel encoders; measured speed = tick difference over one control period."""

    ticks_per_rev: int = 400  # [-] 0 means ideal (no quantization)
    encoder_noise_std: float = 0.0  # [rad/s] Gaussian noise on each measured wheel speed

    def __post_init__(self) -> None:
        _integer(self, "ticks_per_rev", 0, 10**9)  # 0 = ideal (no quantization)
        _in_range(self, "encoder_noise_std", *ENCODER_NOISE_RANGE)


SENSOR_KINDS = ("fan", "swept")
# The fields only one kind of sensor reads: passing one to the other kind is refused.
FAN_FIELDS = ("num_rays", "field_of_view", "ray_angles")
SWEPT_FIELDS = ("servo_span", "servo_rate", "beam_angle", "num_bins")

# DaNI's swept ultrasonic ranger (the ``swept`` sensor's defaults and the DaNI ids'):
# - Parallax PING))) #28015 datasheet (v2.0, 2/4/2013, p. 1, "Features"): "Range: 2 cm to 3 m";
#   p. 2: a 40 kHz burst, echo pulse 115 us to 18.5 ms, 200 us before the next measurement, so
#   one measurement takes at most about 19.5 ms: one reading fits a 50 ms control period.
# - Beam: the datasheet's test charts (v1.5, 2/15/2008, pp. 4-5, "Test Data") show echoes from
#   a target up to about 20 degrees either side of the axis at close range: a cone of about 40
#   degrees (a known public reading of those charts; the cone narrows with distance there).
# - Servo: DaNI (NI Robotics Starter Kit 1.0/2.0) carries the PING))) on a hobby servo that
#   pans it across the front over the servo's full travel, +/-90 degrees (the project's design,
#   after the kit's description: "front ultrasonic range sensor 0.02-3 m swept over +/-90
#   degrees"; a standard hobby servo travels 180 degrees). No sweep rate is published in the
#   documents we could read: 200 deg/s is our assumption, inside a standard hobby servo's
#   no-load speed (about 0.19 s per 60 degrees at 4.8 V, some 315 deg/s), chosen so that one
#   control period moves the sensor 10 degrees: one reading per 10-degree bin, a full pass
#   across the 180-degree span in 0.9 s.
DANI_SERVO_SPAN = math.radians(180.0)  # [rad] +/-90 degrees, the servo's full travel
DANI_SERVO_RATE = math.radians(200.0)  # [rad/s] our assumption (see above)
DANI_BEAM_ANGLE = math.radians(40.0)  # [rad] full cone, PING))) datasheet test charts
DANI_NUM_BINS = 19  # [-] bin centres every 10 degrees from -90 to +90: where the servo reads


@dataclass(frozen=True)
class RangeSensorConfig:
    """Front range sensor after DaNI's swept ultrasonic ranger: ``fan`` (the default), an
    instantaneous fan of rays; ``swept``, one cone reading per control period at the angle of a
    servo that sweeps the front (see ``diffdrive_env.sim.sweep``).

    ``field_of_view = 2 pi`` is a full circle of ``num_rays`` evenly spaced fan rays (a 360
    degree scanner, the first ray straight behind); ``ray_angles`` puts the rays at given
    headings instead (a ring of fixed sonars), with ``num_rays`` their count and
    ``field_of_view`` their span.
    """

    sensor_kind: str = "fan"  # "fan" or "swept"
    num_rays: int = 32  # [-] fan: beams, evenly spread over the field of view
    field_of_view: float = math.pi  # [rad] fan: centred on the heading
    min_range: float = 0.02  # [m] closer echoes read as min_range (PING))): 2 cm)
    max_range: float = 3.0  # [m] nothing within range reads max_range (PING))): 3 m)
    range_noise_std: float = 0.01  # [m] Gaussian noise per reading
    dropout: float = 0.0  # [-] probability that a reading is lost (reads max_range)
    ray_angles: tuple[float, ...] | None = None  # [rad] robot frame, right to left; None: fan
    servo_span: float = DANI_SERVO_SPAN  # [rad] swept: the servo's travel, centred ahead
    servo_rate: float = DANI_SERVO_RATE  # [rad/s] swept: the servo's constant angular speed
    beam_angle: float = DANI_BEAM_ANGLE  # [rad] swept: full angle of the beam's cone
    num_bins: int = DANI_NUM_BINS  # [-] swept: angular bins over the span, right to left

    def __post_init__(self) -> None:
        if not isinstance(self.sensor_kind, str) or self.sensor_kind not in SENSOR_KINDS:
            raise ValueError(
                f"sensor_kind must be one of {list(SENSOR_KINDS)}, got {self.sensor_kind!r}"
            )
        _integer(self, "num_rays", 1, 360)
        _in_range(self, "field_of_view", 0.0, 2 * math.pi)
        if self.ray_angles is not None:
            object.__setattr__(self, "ray_angles", _ray_angles(self))
        _in_range(self, "servo_span", 0.0, 2 * math.pi)
        _in_range(self, "servo_rate", *SERVO_RATE_RANGE)
        _positive(self, "beam_angle")
        if self.beam_angle >= math.pi:  # the cone is a convex sector
            raise ValueError(f"beam_angle must be < pi (180 degrees), got {self.beam_angle!r}")
        _integer(self, "num_bins", 1, 360)
        _positive(self, "min_range")
        _positive(self, "max_range")
        if self.min_range >= self.max_range:
            raise ValueError(
                f"min_range {self.min_range} must be smaller than max_range {self.max_range}"
            )
        _non_negative(self, "range_noise_std")
        _in_range(self, "dropout", 0.0, 1.0)


@dataclass(frozen=True)
class SimConfig:
    """Time stepping and the traction model."""

    dt: float = 0.05  # [s] control period
    substeps: int = 4  # [-] physics steps per control period (12.5 ms at the defaults)
    # "pivot": each tyre's friction circle is one 2-D joint to a wheel body held sideways by
    # the ground; "split": a lengthwise and a sideways joint with the circle's limits set per
    # substep, which Chipmunk solves in half the iterations (diffdrive_env.sim.robot)
    traction_model: str = "split"

    def __post_init__(self) -> None:
        _in_range(self, "dt", *DT_RANGE)
        _integer(self, "substeps", *SUBSTEPS_RANGE)
        check_traction_model(self.traction_model)
        if self.dt / self.substeps > 0.02:
            raise ValueError(
                f"physics step dt/substeps = {self.dt / self.substeps:.4f} s is too coarse: "
                "keep it <= 0.02 s (raise substeps)"
            )


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms of the roaming task."""

    progress_weight: float = 10.0  # [1/m] per metre driven along the heading
    collision_penalty: float = 1.0  # [-] per control period in contact
    spin_penalty: float = 0.1  # [1/rad] per radian turned
    jerk_penalty: float = 0.05  # [-] per squared change of the (normalised) command
    terminate_on_collision: bool = False

    def __post_init__(self) -> None:
        for name in ("progress_weight", "collision_penalty", "spin_penalty", "jerk_penalty"):
            _in_range(self, name, 0.0, MAX_REWARD_WEIGHT)
        if isinstance(self.terminate_on_collision, np.bool_):
            object.__setattr__(self, "terminate_on_collision", bool(self.terminate_on_collision))
        if not isinstance(self.terminate_on_collision, bool):
            raise ValueError(
                f"terminate_on_collision must be a bool, got {self.terminate_on_collision!r}"
            )


@dataclass(frozen=True)
class FloorConfig:
    """Patches of another friction on the floor (polished spots, rugs), drawn at every reset."""

    floor_patches: int = 0  # [-] how many discs, drawn from the reset's generator

    def __post_init__(self) -> None:
        _integer(self, "floor_patches", 0, 8)


@dataclass(frozen=True)
class FleetConfig:
    """A robot drawn from a fleet of realistic ones at every reset (``diffdrive_env.sim.fleet``)."""

    fleet: bool = False  # draw wheel radii, track width, motors and encoder noise per reset
    robot_seed: int | None = None  # draw the robot from this seed instead: one robot kept
    # [control periods] (low, high): each fleet robot's command_delay, uniform over the integers
    # low..high; low == high draws nothing (the benchmark protocols pin (0, 0))
    command_delay_range: tuple[int, int] = COMMAND_DELAY_RANGE

    def __post_init__(self) -> None:
        if isinstance(self.fleet, np.bool_):
            object.__setattr__(self, "fleet", bool(self.fleet))
        if not isinstance(self.fleet, bool):
            raise ValueError(f"fleet must be a bool, got {self.fleet!r}")
        object.__setattr__(self, "command_delay_range", _delay_range(self.command_delay_range))
        if self.robot_seed is not None:
            _integer(self, "robot_seed", 0, 2**63 - 1)
            if not self.fleet:  # there is no fleet to draw the robot from: it would be ignored
                raise ValueError(
                    f"robot_seed={self.robot_seed} picks a robot of the fleet, but this config "
                    "has none (fleet=False): use preset='realistic' (or fleet=True), or drop "
                    "robot_seed and set wheel_radius_error / track_width_error by hand"
                )


@dataclass(frozen=True)
class EnvConfig:
    """All groups together."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    sensor: RangeSensorConfig = field(default_factory=RangeSensorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    floor: FloorConfig = field(default_factory=FloorConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)

    def __post_init__(self) -> None:
        robot, sim = self.robot, self.sim
        if self.floor.floor_patches and not math.isfinite(robot.friction):
            raise ValueError(
                "floor_patches need a finite friction: with friction=inf (no slip) a patch of "
                "another friction would change nothing"
            )
        top_speed = robot.max_wheel_speed * max(robot.actual_wheel_radii)
        travel = top_speed * sim.dt / sim.substeps
        if travel > MAX_SUBSTEP_TRAVEL:
            raise ValueError(
                f"at top speed (max_wheel_speed x wheel radius = {top_speed:.3g} m/s) the robot "
                f"moves {travel:.4g} m in one physics step (dt / substeps); keep it <= "
                f"{MAX_SUBSTEP_TRAVEL} m (a contact overlaps by up to about 1.5 times that): "
                f"{_more_substeps(math.ceil(top_speed * sim.dt / MAX_SUBSTEP_TRAVEL))}lower "
                "max_wheel_speed or dt"
            )
        corner = top_speed * corner_speed_factor(robot)  # [m/s] the fastest chassis point
        if corner * sim.dt / sim.substeps > MAX_CORNER_TRAVEL:
            more = _more_substeps(math.ceil(corner * sim.dt / MAX_CORNER_TRAVEL))
            raise ValueError(
                f"spinning in place at top speed ({top_speed:.3g} m/s), the chassis corners "
                f"{robot.bounding_radius:.3g} m from the axle midpoint move "
                f"{corner * sim.dt / sim.substeps:.4g} m in one physics step (top speed x 2 x "
                "bounding radius / actual track width x dt / substeps); keep it <= "
                f"{MAX_CORNER_TRAVEL} m (a corner swinging into a wall overlaps it by up to "
                f"about half of that): {more}lower max_wheel_speed, widen track_width or "
                "shrink the chassis"
            )


def _more_substeps(needed: int) -> str:
    """The substeps advice of a physics step too coarse: ``needed``, where the range has it."""
    if needed <= SUBSTEPS_RANGE[1]:
        return f"raise substeps to at least {needed}, or "
    return f"{needed} substeps would be needed, more than {SUBSTEPS_RANGE[1]}: "


def corner_speed_factor(robot: RobotConfig) -> float:
    """The fastest point of the chassis over the top wheel surface speed, at any wheel
    commands: 1 driving straight, 2 x bounding radius / actual track width spinning in place
    (the larger of the two bounds every command in between)."""
    return max(1.0, 2 * robot.bounding_radius / robot.actual_track_width)


_GROUP_CLASSES = {
    "robot": RobotConfig,
    "encoder": EncoderConfig,
    "sensor": RangeSensorConfig,
    "sim": SimConfig,
    "reward": RewardConfig,
    "floor": FloorConfig,
    "fleet": FleetConfig,
}
# The fields a fleet draw sets: passing them too would be ambiguous.
FLEET_FIELDS = (
    "wheel_radius_error",
    "track_width_error",
    "motor_gain_error",
    "encoder_noise_std",
    "command_delay",
)


def solver_iterations(cfg: EnvConfig) -> int:
    """The Gauss-Seidel iterations of Chipmunk's solve for ``cfg``'s traction model and robot.

    ``"pivot"``: 20. ``"split"``: enough that the lengthwise chain (chassis, traction, wheels,
    motors) converges to ``SPLIT_SOLVER_TOLERANCE``, and at least 10. A wall that stops the
    chassis must stop the wheels through the traction, and each iteration leaves
    ``2 rho / (1 + 2 rho)`` of the wheels' error, ``rho`` a wheel's mass at the tyre
    (``wheel_inertia / r**2``, ``r`` the smaller actual radius of ``cfg``'s robot) over the
    chassis mass: 10 iterations at the default 0.2, 31 at the heaviest wheels accepted (1.0),
    where fewer let a hard impact gain energy. An env takes the count from its own config, not
    from an episode's drawn robot (a fleet's radius errors), so that every episode of an env,
    and every env of a batch, solves alike.
    """
    if cfg.sim.traction_model == "pivot":
        return 20
    robot = cfg.robot
    rho = robot.wheel_inertia / min(robot.actual_wheel_radii) ** 2 / robot.mass
    left_per_iteration = 2 * rho / (1 + 2 * rho)
    return max(10, math.ceil(math.log(SPLIT_SOLVER_TOLERANCE) / math.log(left_per_iteration)))


FIELD_GROUP = {f.name: g for g, cls in _GROUP_CLASSES.items() for f in fields(cls)}

PRESETS: dict[str, dict[str, Any]] = {
    # DaNI-like: finite friction, motor lag, encoder quantization, a little sensor noise.
    "default": {},
    # No noise, no quantization, wheels that never slip (rigid traction, not a large mu).
    "ideal": {
        "friction": math.inf,
        "ticks_per_rev": 0,
        "encoder_noise_std": 0.0,
        "range_noise_std": 0.0,
        "dropout": 0.0,
    },
    # A robot drawn per reset from a fleet of uncalibrated ones (diffdrive_env.sim.fleet) on a
    # floor with patches of polished floor and rug.
    "realistic": {"fleet": True, "floor_patches": 3},
}


def make_config(
    preset: str = "default",
    robot: str = "dani",
    *,
    _env_keywords: tuple[str, ...] = (),
    **overrides: Any,
) -> EnvConfig:
    """Build a validated ``EnvConfig`` from a preset name, a catalogue robot and flat keyword
    overrides. Precedence: the robot's values (``diffdrive_env.robots``), then the preset's,
    then the overrides (``robot="turtlebot3_burger", preset="ideal"`` is an ideal Burger).
    ``_env_keywords``: the calling env's own keyword names (``scene``, ``render_mode``...),
    offered beside the config's when an override is unknown, so that a misspelt one is named
    (the envs pass it; it is no config field).

    >>> make_config("ideal", num_rays=8).sensor.num_rays
    8
    >>> make_config(robot="turtlebot3_burger").robot.track_width
    0.16
    >>> make_config(frction=0.3)
    Traceback (most recent call last):
    ...
    ValueError: unknown parameter 'frction' (did you mean 'friction'?); ...
    """
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; allowed: {sorted(PRESETS)}")
    chosen = {**PRESETS[preset], **overrides}
    _check_sensor_fields(chosen)
    if robot != "dani" and chosen.get("sensor_kind", "fan") != "fan":
        raise ValueError(
            f"sensor_kind={chosen['sensor_kind']!r} is DaNI's swept ranger: robot={robot!r} "
            "carries its own range sensor (drop sensor_kind, or use robot='dani')"
        )
    values = {**robot_values(robot), **chosen}
    per_group: dict[str, dict[str, Any]] = {g: {} for g in _GROUP_CLASSES}
    for name, value in values.items():
        if name not in FIELD_GROUP:
            known = sorted({*FIELD_GROUP, "preset", "robot", *_env_keywords})
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown parameter {name!r}{hint}; allowed: {', '.join(known)}")
        per_group[FIELD_GROUP[name]][name] = value
    if values.get("fleet"):
        clash = sorted(set(FLEET_FIELDS) & set(overrides))
        if clash:
            raise ValueError(
                f"{', '.join(clash)}: a fleet robot (fleet=True, the realistic preset) draws "
                "these at every reset; drop them, or use another preset to set them by hand"
                + (
                    " (a fleet robot's command_delay: command_delay_range=(d, d))"
                    if "command_delay" in clash
                    else ""
                )
            )
    elif "command_delay_range" in overrides:  # there is no fleet to draw the delay for
        raise ValueError(
            f"command_delay_range={overrides['command_delay_range']!r} draws a fleet robot's "
            "command delay, but this config has none (fleet=False): use preset='realistic' "
            "(or fleet=True), or set command_delay by hand"
        )
    cfg = EnvConfig(**{g: replace(cls(), **per_group[g]) for g, cls in _GROUP_CLASSES.items()})
    if cfg.fleet.fleet:
        _check_fleet_extremes(cfg)
    return cfg


def _check_sensor_fields(values: dict[str, Any]) -> None:
    """Refuse a field the chosen kind of range sensor does not read (it would be ignored)."""
    kind = values.get("sensor_kind", "fan")
    unused = [n for n in (SWEPT_FIELDS if kind == "fan" else FAN_FIELDS) if n in values]
    if unused and kind in SENSOR_KINDS:
        reads = FAN_FIELDS if kind == "fan" else SWEPT_FIELDS
        raise ValueError(
            f"{', '.join(unused)}: not read by the {kind} range sensor (sensor_kind={kind!r} "
            f"reads {', '.join(reads)}); drop {'them' if len(unused) > 1 else 'it'} or change "
            "sensor_kind"
        )


def _check_fleet_extremes(cfg: EnvConfig) -> None:
    """Refuse now a robot whose fleet draws could be refused at some reset: build the robots at
    the edges of the fleet's distributions and validate them as the draws would be."""
    from diffdrive_env.sim import fleet

    radius = fleet.MEAN_RADIUS_CLIP + fleet.RADIUS_DIFF_CLIP / 2
    gain = fleet.MOTOR_GAIN_CLIP
    for sign in (1.0, -1.0):
        try:
            robot = replace(
                cfg.robot,
                wheel_radius_error=(-sign * radius, sign * radius),
                track_width_error=sign * fleet.TRACK_WIDTH_CLIP,
                motor_gain_error=(gain, gain),
            )
            replace(cfg, robot=robot)
        except ValueError as e:
            raise ValueError(
                f"a fleet robot (fleet=True, the realistic preset) at the edge of the fleet's "
                f"spread would be refused: {e}"
            ) from None

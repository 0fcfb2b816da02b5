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

GRAVITY = 9.81  # [m/s^2]


def _positive(name: str, value: Any) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _non_negative(name: str, value: Any) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


def _in_range(name: str, value: Any, low: float, high: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value!r}")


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
    friction: float = 0.6  # [-] tyre-floor Coulomb coefficient mu
    drive_load_fraction: float = 0.8  # [-] share of the weight on the two drive wheels
    wheel_inertia: float = 2e-3  # [kg m^2] per wheel, gear-motor rotor reflected through gears
    motor_max_torque: float = 1.0  # [N m] per wheel at the wheel shaft
    motor_time_constant: float = 0.1  # [s] speed loop time constant under the robot's own load
    max_wheel_speed: float = 15.7  # [rad/s] command of 1.0 (about 0.79 m/s at r = 0.05)

    def __post_init__(self) -> None:
        for name in (
            "mass",
            "chassis_length",
            "chassis_width",
            "wheel_radius",
            "track_width",
            "friction",
            "wheel_inertia",
            "motor_max_torque",
            "motor_time_constant",
            "max_wheel_speed",
        ):
            _positive(name, getattr(self, name))
        _in_range("drive_load_fraction", self.drive_load_fraction, 0.05, 1.0)
        err = self.wheel_radius_error
        if not (isinstance(err, (tuple, list)) and len(err) == 2):
            raise ValueError(f"wheel_radius_error must be a pair (e_L, e_R), got {err!r}")
        object.__setattr__(self, "wheel_radius_error", (float(err[0]), float(err[1])))
        for side, e in zip(("e_L", "e_R"), self.wheel_radius_error):
            if not math.isfinite(e) or not -0.5 < e < 0.5:
                raise ValueError(f"wheel_radius_error {side} must be in (-0.5, 0.5), got {e!r}")
        if not math.isfinite(self.track_width_error) or not -0.5 < self.track_width_error < 0.5:
            raise ValueError(
                f"track_width_error must be in (-0.5, 0.5), got {self.track_width_error!r}"
            )
        if self.track_width * (1 + self.track_width_error) >= self.chassis_width:
            raise ValueError(
                f"track_width {self.track_width} (actual, with error) must be smaller than "
                f"chassis_width {self.chassis_width}: the wheels sit inside the footprint"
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
        t = self.ticks_per_rev
        if not isinstance(t, int) or isinstance(t, bool) or t < 0:
            raise ValueError(f"ticks_per_rev must be an int >= 0 (0 = ideal), got {t!r}")
        _non_negative("encoder_noise_std", self.encoder_noise_std)


@dataclass(frozen=True)
class RangeSensorConfig:
    """Front range sensor: a fan of rays after DaNI's swept ultrasonic sensor."""

    num_rays: int = 32  # [-] beams, evenly spread over the field of view
    field_of_view: float = math.pi  # [rad] centred on the heading
    min_range: float = 0.02  # [m] closer echoes read as min_range
    max_range: float = 3.0  # [m] nothing within range reads max_range
    range_noise_std: float = 0.01  # [m] Gaussian noise per reading
    dropout: float = 0.0  # [-] probability that a reading is lost (reads max_range)

    def __post_init__(self) -> None:
        n = self.num_rays
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 360:
            raise ValueError(f"num_rays must be an int in [1, 360], got {n!r}")
        _in_range("field_of_view", self.field_of_view, 0.0, 2 * math.pi)
        _positive("min_range", self.min_range)
        _positive("max_range", self.max_range)
        if self.min_range >= self.max_range:
            raise ValueError(
                f"min_range {self.min_range} must be smaller than max_range {self.max_range}"
            )
        _non_negative("range_noise_std", self.range_noise_std)
        _in_range("dropout", self.dropout, 0.0, 1.0)


@dataclass(frozen=True)
class SimConfig:
    """Time stepping."""

    dt: float = 0.05  # [s] control period
    substeps: int = 4  # [-] physics steps per control period (12.5 ms at the defaults)

    def __post_init__(self) -> None:
        _positive("dt", self.dt)
        s = self.substeps
        if not isinstance(s, int) or isinstance(s, bool) or not 1 <= s <= 1000:
            raise ValueError(f"substeps must be an int in [1, 1000], got {s!r}")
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
            _non_negative(name, getattr(self, name))
        if not isinstance(self.terminate_on_collision, bool):
            raise ValueError(
                f"terminate_on_collision must be a bool, got {self.terminate_on_collision!r}"
            )


@dataclass(frozen=True)
class EnvConfig:
    """All groups together."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    sensor: RangeSensorConfig = field(default_factory=RangeSensorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)


_GROUP_CLASSES = {
    "robot": RobotConfig,
    "encoder": EncoderConfig,
    "sensor": RangeSensorConfig,
    "sim": SimConfig,
    "reward": RewardConfig,
}
FIELD_GROUP = {f.name: g for g, cls in _GROUP_CLASSES.items() for f in fields(cls)}

PRESETS: dict[str, dict[str, Any]] = {
    # DaNI-like: finite friction, motor lag, encoder quantization, a little sensor noise.
    "default": {},
    # Nothing slips under normal commands, no noise, no quantization: odometry's best case.
    "ideal": {
        "friction": 50.0,
        "ticks_per_rev": 0,
        "encoder_noise_std": 0.0,
        "range_noise_std": 0.0,
        "dropout": 0.0,
    },
}


def make_config(preset: str = "default", **overrides: Any) -> EnvConfig:
    """Build a validated ``EnvConfig`` from a preset name and flat keyword overrides.

    >>> make_config("ideal", num_rays=8).sensor.num_rays
    8
    >>> make_config(frction=0.3)
    Traceback (most recent call last):
    ...
    ValueError: unknown parameter 'frction' (did you mean 'friction'?); ...
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; allowed: {sorted(PRESETS)}")
    values = {**PRESETS[preset], **overrides}
    per_group: dict[str, dict[str, Any]] = {g: {} for g in _GROUP_CLASSES}
    for name, value in values.items():
        if name not in FIELD_GROUP:
            close = difflib.get_close_matches(name, FIELD_GROUP, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(
                f"unknown parameter {name!r}{hint}; allowed: {', '.join(sorted(FIELD_GROUP))}"
            )
        per_group[FIELD_GROUP[name]][name] = value
    return EnvConfig(**{g: replace(cls(), **per_group[g]) for g, cls in _GROUP_CLASSES.items()})

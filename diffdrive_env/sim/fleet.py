"""A fleet of realistic, uncalibrated robots, and floors with patches of another friction.

Real differential-drive robots drift by whole percents because their wheels do not tell the
whole truth. Borenstein & Feng's UMBmark ("Measurement and correction of systematic odometry
errors in mobile robots", IEEE Trans. Robotics and Automation 12(6), 1996) measures the
systematic errors of uncalibrated robots on a square driven both ways and names their two
dominant causes: wheel diameters that differ by tenths of a percent (E_d) and an effective
wheelbase off its nominal value (E_b: the contact patches are centimetres wide, so the
effective track width is uncertain). The distributions below are of that kind:

| drawn | distribution | realises |
|---|---|---|
| mean wheel radius error | normal, sd 0.15 %, clipped at 0.4 % | after a distance calibration |
| right minus left radius error | normal, sd 0.2 %, clipped at 0.6 % | E_d - 1: tenths of a % |
| track width error | normal, sd 2 %, clipped at 5 % | E_b - 1 of a few percent |
| motor gain error, per wheel | normal, sd 3 %, clipped at 10 % | gearbox and driver spread |
| encoder noise | uniform 0.01-0.05 rad/s | timing jitter on the speed estimate |
| command delay | uniform over 0, 1, 2 control periods | the base controller's command latency |

The command delay (``command_delay``, in control periods: 0-100 ms at the default 0.05 s) is
drawn last, from the generator the robot's errors came from, after the scene and the floor, so
every other draw of an episode is what it was without it; ``command_delay_range=(low, high)``
sets its range, and ``low == high`` draws nothing (the benchmark protocols pin (0, 0), so their
episodes are those they were published with). Its size: MobileRobots' support wiki ("Robot Data
Transmission and Processing Times", robots.mobilerobots.com) puts a Pioneer's ARIA command on
the wire by the next 100 ms task cycle, which the ARCOS firmware evaluates at most about 10 ms
later, and a serial packet takes 1.6 ms at 38,400 baud: 0-110 ms from a controller's decision to
the motors, 0-2 periods. A DaNI-like robot commanded through a ROS-style base controller running
at the control rate is assumed to lie in the same range (an assumption, not a measurement).

## UMBmark on the fleet (measured by ``tests/sim/test_fleet.py``)

``umbmark`` (5 runs each way at speed 0.3, the largest square the 6 m arena allows that no run
leaves: 4.8 m, shrunk by 20 % while a run touches a wall) on robots 0-9 of the realistic
preset (``robot_seed=0..9``, each with its drawn command delay) gives E_max,syst
without floor patches: 0.25-1.59 m (median 0.62 m), robot 0: 0.25 m, on 3.84 m squares
(robot 7: 4.8 m); with 3 floor patches: 0.25-1.14 m (median 0.54 m), on 3.07-4.8 m squares.
(With patches each run has another floor, so the runs disagree and ``umbmark``'s (E_d, E_b) fit
refuses half the robots; the test measures E_max,syst as ``umbmark`` does, without the fit.)
With patches the figures are no larger, but on smaller squares: scattered runs touch walls.

## Is this the harsh end of Borenstein & Feng's platforms? Yes, on purpose

The track width spread is harsh: sd 2 % of the 0.2 m track is 4 mm, as if the effective
contact line could sit anywhere across a tyre about 1 cm wide (uniform over a width w has sd w
/ sqrt(12) per wheel; two wheels, sqrt(2) of that: w = 4 mm x sqrt(6) = 9.8 mm). By the same
model a 2 mm contact line (narrow, hard wheels) gives 0.4 %. The narrow 0.2 m track makes
diameter differences count too: a leg curves at d theta / ds = (E_d - 1) / L, 1 degree per
metre at E_d - 1 = 0.35 %; robot 3, with E_b - 1 of 0.8 % but a radius difference of 0.51 %,
reaches 1.19 m. B&F's own per-platform values are not reproduced here, so "the harsh end"
rests on this error model and on the figures above (a quarter of a metre to 1.6 m), not on
their tables.
Why the harsh end: the benchmark ranks controllers by the drift they cause or avoid within
one episode, and protocol v2 splits drift into a systematic part (charged to the robot, not
the controller) and slip: a miscalibration larger than what a controller's driving adds
keeps that split meaningful, and gives ``calibrate`` / ``umbmark`` something clear to find
(their test recovers a drawn robot within half a percent).

Floor patches are discs of polished floor (mu 0.2) or rug (mu 1.0) on the configured floor
(mu 0.6 by default): aggressive commands slip on the polished ones where careful ones do not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffdrive_env.sim.scenes import ARENA_BOUNDS

MEAN_RADIUS_SD, MEAN_RADIUS_CLIP = 0.0015, 0.004
RADIUS_DIFF_SD, RADIUS_DIFF_CLIP = 0.002, 0.006
TRACK_WIDTH_SD, TRACK_WIDTH_CLIP = 0.02, 0.05
MOTOR_GAIN_SD, MOTOR_GAIN_CLIP = 0.03, 0.10
ENCODER_NOISE_RANGE = (0.01, 0.05)  # [rad/s]
COMMAND_DELAY_RANGE = (0, 2)  # [control periods] low, high (both included)

POLISHED_FRICTION, RUG_FRICTION = 0.2, 1.0  # [-] mu of the patches
PATCH_RADIUS_RANGE = (0.4, 0.9)  # [m]


def _clipped_normal(rng: np.random.Generator, sd: float, clip: float) -> float:
    return float(np.clip(rng.normal(0.0, sd), -clip, clip))


def draw_robot(rng: np.random.Generator) -> dict[str, object]:
    """The systematic errors of one robot of the fleet, as config field values."""
    mean = _clipped_normal(rng, MEAN_RADIUS_SD, MEAN_RADIUS_CLIP)
    diff = _clipped_normal(rng, RADIUS_DIFF_SD, RADIUS_DIFF_CLIP)
    track = _clipped_normal(rng, TRACK_WIDTH_SD, TRACK_WIDTH_CLIP)
    gains = (
        _clipped_normal(rng, MOTOR_GAIN_SD, MOTOR_GAIN_CLIP),
        _clipped_normal(rng, MOTOR_GAIN_SD, MOTOR_GAIN_CLIP),
    )
    noise = float(rng.uniform(*ENCODER_NOISE_RANGE))
    return {
        "wheel_radius_error": (mean - diff / 2, mean + diff / 2),
        "track_width_error": track,
        "motor_gain_error": gains,
        "encoder_noise_std": noise,
    }


def draw_command_delay(rng: np.random.Generator, delay_range: tuple[int, int]) -> int:
    """One robot's command delay [control periods], uniform over the integers of
    ``delay_range`` (both ends included); a range of one value consumes no draw."""
    low, high = delay_range
    return low if low == high else int(rng.integers(low, high + 1))


@dataclass(frozen=True)
class FloorPatch:
    """A disc of the floor with its own friction coefficient."""

    x: float  # [m]
    y: float  # [m]
    radius: float  # [m]
    friction: float  # [-]

    @property
    def kind(self) -> str:
        return "polished" if self.friction < 0.6 else "rug"


def draw_floor(rng: np.random.Generator, count: int) -> tuple[FloorPatch, ...]:
    """``count`` patches inside the arena, half polished and half rug on average."""
    x0, y0, x1, y1 = ARENA_BOUNDS
    patches = []
    for _ in range(count):
        radius = float(rng.uniform(*PATCH_RADIUS_RANGE))
        x, y = (float(v) for v in rng.uniform((x0 + 0.5, y0 + 0.5), (x1 - 0.5, y1 - 0.5)))
        friction = POLISHED_FRICTION if rng.random() < 0.5 else RUG_FRICTION
        patches.append(FloorPatch(x, y, radius, friction))
    return tuple(patches)


def friction_at(patches: tuple[FloorPatch, ...], base: float, x: float, y: float) -> float:
    """The friction coefficient under the point (x, y): the last patch containing it wins."""
    mu = base
    for p in patches:
        if (x - p.x) ** 2 + (y - p.y) ** 2 <= p.radius * p.radius:
            mu = p.friction
    return mu

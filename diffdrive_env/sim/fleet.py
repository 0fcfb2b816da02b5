"""A fleet of realistic, uncalibrated robots, and floors with patches of another friction.

Real differential-drive robots drift by whole percents because their wheels do not tell the
whole truth. Borenstein & Feng's UMBmark ("Measurement and correction of systematic odometry
errors in mobile robots", IEEE Trans. Robotics and Automation 12(6), 1996) found systematic
errors of several centimetres per 4 m square on uncalibrated research robots, dominated by two
causes: wheel diameters that differ by tenths of a percent (E_d) and an effective wheelbase a
few percent off its nominal value (E_b: the contact patches are centimetres wide, so the
effective track width is uncertain). The distributions below are of that size:

| drawn | distribution | realises |
|---|---|---|
| mean wheel radius error | normal, sd 0.15 %, clipped at 0.4 % | after a distance calibration |
| right minus left radius error | normal, sd 0.2 %, clipped at 0.6 % | E_d - 1: tenths of a % |
| track width error | normal, sd 2 %, clipped at 5 % | E_b - 1 of a few percent |
| motor gain error, per wheel | normal, sd 3 %, clipped at 10 % | gearbox and driver spread |
| encoder noise | uniform 0.01-0.05 rad/s | timing jitter on the speed estimate |

The drawn robot's UMBmark on this simulator gives E_max,syst of a few centimetres to about 20
cm over its square (``tests/sim/test_fleet.py`` measures it).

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

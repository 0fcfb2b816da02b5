"""The README's physics claims at every corner of the accepted ranges, all parameters together.

Swept (``tests/sim/corner_sweep.py``): mass, friction (up to ``math.inf``), motor torque, motor
time constant, wheel inertia (as its ratio to the mass), substeps, chassis length and width,
track width, wheel radius, top wheel speed and drive load fraction. The quick tests take every
pair of parameters at every combination of their ends, the others at their defaults (substeps
at its upper end, 1000 physics steps a period, only in the slow ones); the slow tests add a
seeded sample of corners with every parameter at an end, and of points inside the ranges.

Claims, for a full-throttle drive from standstill:

- in free space the chassis and the wheels' surfaces never exceed ``SPEED_LIMIT`` (1.02) times
  the commanded top speed;
- driven into a wall, head-on, at 45 degrees (a chassis corner first, as into an obstacle's
  face) or into a corner of the arena, the chassis overlaps it by less than
  ``OVERLAP_PER_TRAVEL`` (1.5) times the distance the robot moves in one physics step at top
  speed (at most ``MAX_SUBSTEP_TRAVEL``, 1.5 cm: so under 2.25 cm everywhere);
- spinning in place at full command beside a wall, it overlaps it by less than
  ``SPIN_OVERLAP_PER_TRAVEL`` (0.75) times the distance its corners move in one physics step
  (at most ``MAX_CORNER_TRAVEL``, 3 cm: under 2.25 cm too);
- in every physics step the kinetic energy of chassis and wheels grows by no more than the
  motors' work (to ``physics_probe.SOLVER_PRECISION`` of the kinetic energy).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from diffdrive_env.config import (
    MAX_CORNER_TRAVEL,
    MAX_SUBSTEP_TRAVEL,
    corner_speed_factor,
    make_config,
)
from tests.sim import corner_sweep as cs

OVERLAP_PER_TRAVEL = cs.OVERLAP_PER_TRAVEL
SPIN_OVERLAP_PER_TRAVEL = cs.SPIN_OVERLAP_PER_TRAVEL
# Off the corners (random points inside the ranges) the solver's residual can exceed its
# relative precision by a little in a contact: measured up to 1.1e-5 J beyond it in one step
# (wheels of 0.97 x the mass at the tyre, into a corner of the arena).
RESIDUAL_GAIN = 5e-5  # [J]

PAIRS = list(itertools.combinations(cs.PARAMETERS, 2))


def _corners(a: str, b: str, *, slow: bool) -> list[dict[str, str]]:
    out = []
    for ea, eb in itertools.product(cs.ENDS[a], cs.ENDS[b]):
        ends = {a: ea, b: eb}
        if (ends.get("substeps") == "high") == slow:
            out.append(ends)
    return out


def _travel(overrides) -> float:
    """[m] the robot's travel in one physics step at its top speed."""
    cfg = make_config(**overrides)
    return (
        cfg.robot.max_wheel_speed
        * max(cfg.robot.actual_wheel_radii)
        * (cfg.sim.dt / cfg.sim.substeps)
    )


def check_speed(ends) -> None:
    chassis, wheel = cs.top_speed_ratios(cs.resolve(ends))
    assert chassis <= cs.SPEED_LIMIT and wheel <= cs.SPEED_LIMIT, (cs.name(ends), chassis, wheel)


def check_impacts(ends, kinds=cs.IMPACTS, residual: bool = False, spin: bool = False) -> None:
    """Overlap and energy of the impacts (and with ``spin`` of one spinning corner);
    ``residual``: the solver's residual off the corners allowed beyond its relative
    precision."""
    overrides = cs.resolve(ends)
    limit = OVERLAP_PER_TRAVEL * _travel(overrides)
    assert limit <= OVERLAP_PER_TRAVEL * MAX_SUBSTEP_TRAVEL
    allowed = RESIDUAL_GAIN if residual else 0.0
    for kind in kinds:
        overlap, energy_gain, _ = cs.impact(overrides, kind)
        assert overlap < limit, (cs.name(ends), kind, overlap, limit)
        assert energy_gain <= allowed, (cs.name(ends), kind, energy_gain, allowed)
    if spin:
        overlap, energy_gain, _ = cs.spin_impact(overrides, 0.9, 0.0)
        bound = SPIN_OVERLAP_PER_TRAVEL * _corner_travel(overrides)
        assert overlap < bound, (cs.name(ends), "spin", overlap, bound)
        assert energy_gain <= allowed, (cs.name(ends), "spin", energy_gain, allowed)


@pytest.mark.parametrize("pair", PAIRS, ids=["-".join(p) for p in PAIRS])
def test_full_throttle_stays_under_the_top_speed_at_every_corner_pair(pair):
    for ends in _corners(*pair, slow=False):
        check_speed(ends)


@pytest.mark.parametrize("pair", PAIRS, ids=["-".join(p) for p in PAIRS])
def test_impacts_stay_out_and_add_no_energy_at_every_corner_pair(pair):
    for ends in _corners(*pair, slow=False):
        check_impacts(ends)


# The default robot; the two corner pairs that overlap the most for their travel (the shortest
# chassis at 45 degrees, with all of the weight on the wheels or with the lightest wheels: its
# far corner swings into the wall); the deepest at the travel limit (top speed, fastest motor).
# Each with the band its worst overlap over the points of contact falls in, as multiples of its
# travel per physics step (measured: 0.99, 1.17, 1.07 and 0.91; OVERLAP_PER_TRAVEL above all).
PHASE_CASES = {
    "default": ({}, 0.9),
    "short-loaded": ({"chassis_length": "low", "drive_load_fraction": "high"}, 1.0),
    "short-light": ({"chassis_length": "low", "wheel_mass_ratio": "low"}, 1.0),
    "fast": ({"max_wheel_speed": "high", "motor_time_constant": "low"}, 0.8),
}
PHASES = 8  # starts travel / 8 apart along the heading: one physics step's travel in all


@pytest.mark.parametrize("case", PHASE_CASES)
def test_the_worst_point_of_contact_in_a_physics_step_stays_under_the_bound(case):
    """Where in its last physics step the robot meets the wall decides how deep that step takes
    it: the single start of the corner sweeps is one point of that range, this sweeps it. The
    bound holds at the worst of them, and the default robot stays under 1 cm driven into a wall
    (docs/environments/diffdrive.md: "0.972 cm at the worst of them")."""
    ends, low = PHASE_CASES[case]
    overrides = cs.resolve(ends)
    travel = _travel(overrides)
    worst = 0.0
    for kind in cs.IMPACTS:
        for k in range(PHASES):
            overlap, energy_gain, touched = cs.impact(overrides, kind, back=travel * k / PHASES)
            assert touched and energy_gain <= 0.0, (case, kind, k, energy_gain)
            worst = max(worst, overlap)
    print(f"{case}: worst overlap {100 * worst:.3f} cm = {worst / travel:.2f} x its travel")
    # the sweep finds the deep end of the range, and the bound holds there
    assert low * travel < worst < OVERLAP_PER_TRAVEL * travel, (case, worst / travel)
    if case == "default":
        assert worst < cs.OVERLAP_LIMIT


def _corner_travel(overrides) -> float:
    """[m] the fastest chassis point's travel in one physics step (spinning at top speed)."""
    cfg = make_config(**overrides)
    return _travel(overrides) * corner_speed_factor(cfg.robot)


# Spinning in place at full command beside a wall, each with the band its worst overlap falls
# in, as multiples of its corners' travel per physics step (the test's 6 x 6 set-downs find
# 0.35, 0.58 (1.73 cm: a 1 m wide chassis at the corner limit) and 0.47; SPIN_OVERLAP_PER_TRAVEL
# above all).
SPIN_CASES = {
    "default": ({}, 0.3),
    "wide": ({"chassis_width": "high", "friction": "high"}, 0.4),
    "fast": ({"max_wheel_speed": "high", "motor_time_constant": "low"}, 0.25),
}


@pytest.mark.parametrize("case", SPIN_CASES)
def test_a_corner_spun_into_a_wall_stays_under_the_bound(case):
    """A robot spinning in place swings its corners faster than it drives (2 x bounding radius
    / track width: 1.98 x at the defaults), so its overlap is bounded by its corners' travel,
    which ``MAX_CORNER_TRAVEL`` limits. Swept: where the spinning robot is set down (six
    distances from the wall) and at what heading (six), which decide how deep the corner's
    last physics step takes it; the energy claim holds in the same runs."""
    ends, low = SPIN_CASES[case]
    overrides = cs.resolve(ends)
    corner = _corner_travel(overrides)
    assert corner <= MAX_CORNER_TRAVEL
    worst, touched = 0.0, 0
    for reach in np.linspace(0.6, 0.99, 6):
        for heading in np.linspace(0.0, math.pi, 6, endpoint=False):
            overlap, energy_gain, hit = cs.spin_impact(overrides, reach, heading)
            assert energy_gain <= 0.0, (case, reach, heading, energy_gain)
            worst, touched = max(worst, overlap), touched + hit
    ratio = worst / corner
    print(f"{case}: worst overlap {100 * worst:.3f} cm = {ratio:.2f} x its corners' travel")
    assert touched >= 6  # set down nearer, some headings would start inside the wall
    assert low * corner < worst < SPIN_OVERLAP_PER_TRAVEL * corner, (case, worst / corner)


def _default_worst(substeps: int) -> tuple[float, float]:
    """The default robot at ``substeps``: its worst overlap driven into a wall (the phase
    test's 8 points of contact, every kind of impact) and spinning beside one (the spin
    test's 6 x 6 set-downs) [m]."""
    overrides = {"substeps": substeps}
    travel = _travel(overrides)
    drive = max(
        cs.impact(overrides, kind, back=travel * k / PHASES)[0]
        for kind in cs.IMPACTS
        for k in range(PHASES)
    )
    spin = max(
        cs.spin_impact(overrides, reach, heading)[0]
        for reach in np.linspace(0.6, 0.99, 6)
        for heading in np.linspace(0.0, math.pi, 6, endpoint=False)
    )
    return drive, spin


# The default robot's worst overlaps (driving, spinning) by substeps, measured: 4 (the
# default) 0.972 and 0.691 cm; 5 0.709 and 0.963 cm (where a spinning corner meets the wall in
# its last physics step decides the depth, so a shorter step is not always shallower); 6 0.614
# and 0.493 cm. Each with the band it stays in.
DEFAULT_OVERLAPS = {
    4: ((0.0090, 0.0100), (0.0060, 0.0075)),
    5: ((0.0065, 0.0080), (0.0090, 0.0100)),
    6: ((0.0055, 0.0070), (0.0040, 0.0060)),
}


@pytest.mark.parametrize("substeps", DEFAULT_OVERLAPS)
def test_the_default_robot_stays_under_a_centimetre_and_six_substeps_give_a_margin(substeps):
    """docs/environments/diffdrive.md: under 1 cm in every motion at the default 4 substeps
    (0.97 cm at the worst, driving), at 5 too (0.96 cm at the worst, spinning), under 0.7 cm
    at 6."""
    drive, spin = _default_worst(substeps)
    print(f"substeps {substeps}: driving {100 * drive:.3f} cm, spinning {100 * spin:.3f} cm")
    (drive_low, drive_high), (spin_low, spin_high) = DEFAULT_OVERLAPS[substeps]
    assert drive_low < drive < drive_high and spin_low < spin < spin_high, (drive, spin)
    assert max(drive, spin) < cs.OVERLAP_LIMIT


def test_the_defaults_are_corners_of_nothing_refused():
    """The presets and the fleet's extremes stay accepted (the refusals leave them alone)."""
    for preset in ("default", "ideal", "realistic"):
        make_config(preset)  # the realistic one validates its fleet's extreme robots too
    assert _travel({}) < MAX_SUBSTEP_TRAVEL
    assert _corner_travel({}) < MAX_CORNER_TRAVEL


def test_a_robot_whose_corners_outrun_the_physics_step_is_refused():
    # a 1 m wide chassis on the default track spins its corners at 5.2 x the top speed
    with pytest.raises(ValueError, match=r"chassis corners.*raise substeps to at least 7"):
        make_config(chassis_width=1.0)
    make_config(chassis_width=1.0, substeps=7)


@pytest.mark.slow
@pytest.mark.parametrize("pair", [p for p in PAIRS if "substeps" in p], ids=lambda p: "-".join(p))
def test_a_thousand_substeps_at_every_corner_pair(pair):
    for ends in _corners(*pair, slow=True):
        check_speed(ends)
        check_impacts(ends, kinds=("head-on", "oblique"))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(2))
def test_random_corners_and_random_points_inside_the_ranges(seed):
    # 2 x (10 corners + 10 points): 40 configurations with every parameter off its default
    # (about 1.5 minutes a seed on two cores).
    for ends in cs.random_corners(10, seed) + cs.random_configs(10, 100 + seed):
        check_speed(ends)
        check_impacts(ends, residual=True, spin=True)

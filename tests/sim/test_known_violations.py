"""Drives that break the physics page's bounds (docs/environments/diffdrive.md, "Known
violations"), found by a seeded fuzz over every accepted parameter together, minimized (the
parameters not listed are the defaults). Each is a strict ``xfail``: it asserts the bound, and
passes (so fails the run) once a fix holds it, when it should leave this file.

Full throttle from ``start`` in the empty arena until half a second after the first contact,
measured substep by substep with ``physics_probe.drive_substeps``: the kinetic energy beyond
the motors' work and the solver's relative precision (bound: 10^-4 J, the residual the page
allows), or the overlap over the travel per physics step at top speed (bound: 1.5 x). And
spinning set-downs in a corner (``SPIN_CASES``), measured the same way.
"""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

from diffdrive_env.sim.scenes import ARENA_BOUNDS
from tests.sim.physics_probe import (
    SOLVER_PRECISION,
    drive_substeps,
    kinetic_energy,
    overlap,
    translate_robot,
)

# name: (bound broken, measured, start pose, overrides)
CASES = {
    "7-angle": (
        "energy",
        "0.631 J",
        (-0.20517393585572163, -0.7308430409106104, 0.7853981633974483),
        {
            "mass": 1.2657455739443797,
            "friction": 1000000.0,
            "wheel_radius": 0.01,
            "chassis_width": 1.0,
            "wheel_radius_error": (0.4999, 0.41409387945780785),
            "track_width_error": -0.4842411578589603,
            "motor_gain_error": (-0.42799776561871916, 0.0),
            "wheel_inertia": 2.882423901198649e-05,
            "track_width": 1.0,
            "motor_max_torque": 0.01,
            "dt": 0.2,
            "substeps": 94,
            "max_wheel_speed": 333.35552370158007,
        },
    ),
    "43-corner": (
        "energy",
        "0.607 J",
        (2.0465161438887023, 2.0465161438887023, 0.7853981633974483),
        {
            "friction": math.inf,
            "wheel_radius": 0.01015592034034818,
            "chassis_width": 1.0,
            "wheel_radius_error": (0.4999, -0.3421820051399689),
            "wheel_inertia": 9.281606954277993e-05,
            "dt": 0.0010328676968122449,
            "max_wheel_speed": 328.2376313815706,
        },
    ),
    "295-angle": (
        "energy",
        "0.110 J",
        (2.572342062838593, -0.7670373945938354, 1.2212449194794182),
        {
            "mass": 1.4205232999804762,
            "friction": 1000000.0,
            "wheel_radius": 0.42271767823800205,
            "chassis_length": 0.05,
            "wheel_radius_error": (0.33839691964295215, 0.4433146502052576),
            "track_width_error": 0.4999,
            "wheel_inertia": 0.45469380708539797,
            "track_width": 0.023492340029425497,
            "dt": 0.2,
            "substeps": 1000,
            "max_wheel_speed": 8.19518063211839,
        },
    ),
    "365-head": (
        "energy",
        "0.124 J",
        (2.1526993104759575, -0.16951040245893423, 0.0),
        {
            "mass": 200.0,
            "friction": 18.496062625530396,
            "wheel_radius": 0.01,
            "chassis_length": 0.05,
            "chassis_width": 0.10802043944370077,
            "wheel_radius_error": (0.08293301604818692, -0.3749365587025075),
            "track_width_error": -0.27614721855627133,
            "wheel_inertia": 0.002345487836839933,
            "track_width": 0.022012076142488287,
            "motor_max_torque": 0.01,
            "max_wheel_speed": 25.883997547429807,
            "traction_model": "pivot",
        },
    ),
    "320-corner": (
        "energy",
        "0.062 J",
        (2.025131738395932, 2.025131738395932, 0.7853981633974483),
        {
            "friction": 1000000.0,
            "wheel_radius": 0.2765810934833786,
            "chassis_length": 0.05,
            "chassis_width": 0.7892298755130656,
            "wheel_radius_error": (-0.14689576564488088, 0.4999),
            "track_width_error": -0.4999,
            "motor_gain_error": (-0.4994001, -0.2664784136358751),
            "wheel_inertia": 0.08572101418909568,
            "track_width": 1.0,
            "dt": 0.00859158814149183,
            "max_wheel_speed": 11.093480713490505,
        },
    ),
    "274-angle": (
        "overlap",
        "1.77 x its travel",
        (0.02270788018382408, 0.474507187710018, -0.48505221634407303),
        {
            "mass": 0.5,
            "friction": 3282.524990945298,
            "wheel_radius": 0.011455191869456496,
            "chassis_length": 0.2402060901573512,
            "chassis_width": 1.0,
            "motor_time_constant": 0.001,
            "wheel_radius_error": (0.4999, 0.4999),
            "track_width_error": 0.4999,
            "motor_gain_error": (0.4994001, 0.3465359362089992),
            "wheel_inertia": 0.00014760441565720778,
            "track_width": 0.10793327273781572,
            "motor_max_torque": 0.06123870862017472,
            "dt": 0.0018745872899275683,
            "substeps": 3,
            "max_wheel_speed": 291.0082410670232,
        },
    ),
    "187-angle": (
        "overlap",
        "2.18 x its travel",
        (2.482230585048021, -0.5495237901458625, -1.0902721344055),
        {
            "mass": 200.0,
            "friction": 135142.8899940866,
            "wheel_radius": 0.01,
            "chassis_length": 0.08610535545316005,
            "chassis_width": 0.6465703042865467,
            "motor_time_constant": 0.025951795068817046,
            "wheel_radius_error": (-0.32817480206548455, -0.08313663089376194),
            "wheel_inertia": 0.0016812768768989603,
            "track_width": 0.029926377092301077,
            "motor_max_torque": 65.9060453267708,
            "dt": 2.627310523318319,
            "substeps": 426,
        },
    ),
}


@pytest.mark.xfail(
    strict=True, raises=AssertionError, reason="a known violation (docs/environments/diffdrive.md)"
)
@pytest.mark.parametrize("name", list(CASES))
def test_known_violation_holds_its_bound(name):
    kind, measured, start, overrides = CASES[name]
    env = gym.make("DiffDrive-v0", scene="empty", **overrides)
    periods = math.ceil(20.0 / env.unwrapped.config.sim.dt)
    rec = drive_substeps(env, [(1, 1)] * periods, start=start, settle=0.5)
    world = env.unwrapped.world
    robot = world.robot
    travel = robot.max_wheel_speed * max(robot.radius_l, robot.radius_r) * world.substep_dt
    if not any(rec.in_contact):  # a precondition, not the bound: never an expected failure
        pytest.fail(f"{name} no longer reaches the wall")
    if kind == "energy":
        assert max(rec.energy_gain) <= 1e-4, f"{max(rec.energy_gain):.3g} J (was {measured})"
    else:
        assert max(rec.overlap) <= 1.5 * travel, (
            f"{max(rec.overlap) / travel:.2f} x (was {measured})"
        )


# name: (measured, heading [rad], spin-up substeps, set-down reach (x the bounding radius from
# both walls of the (+x, +y) corner), substeps after, overrides)
SPIN_CASES = {
    "115-spin": (
        "43 J",
        2.1117533600097875,
        3500,
        0.9136292810532398,
        1921,
        {
            "mass": 200.0,
            "friction": 71796.57249716521,
            "wheel_radius": 0.01,
            "chassis_length": 0.05,
            "motor_time_constant": 1.3215509715626605,
            "wheel_radius_error": (0.4999, 0.4999),
            "track_width_error": 0.4999,
            "wheel_inertia": 0.044994000155006,
            "track_width": 0.02,
            "motor_max_torque": 100.0,
            "dt": 0.35701123524560185,
            "substeps": 343,
            "max_wheel_speed": 177.27099811216402,
            "traction_model": "pivot",
        },
    ),
    "258-spin": (
        "0.884 J",
        1.1691687002710895,
        1002,
        0.9292288937881792,
        2000,
        {
            "mass": 22.939910861712,
            "friction": 1000000.0,
            "wheel_radius": 0.01,
            "chassis_length": 0.06284971476805698,
            "chassis_width": 0.06389766735126248,
            "motor_time_constant": 0.001,
            "wheel_radius_error": (-0.09589081382426062, -0.4999),
            "track_width_error": 0.200449466505067,
            "wheel_inertia": 0.0004236233177676705,
            "track_width": 0.02,
            "dt": 0.001,
            "substeps": 1,
            "max_wheel_speed": 553.0304941540666,
        },
    ),
    "320-spin": (
        "0.727 J",
        1.0282219364108505,
        4000,
        1.0,
        2327,
        {
            "friction": 1000000.0,
            "wheel_radius": 0.2765810934833786,
            "chassis_length": 0.05,
            "chassis_width": 0.7892298755130656,
            "track_width_error": -0.4999,
            "motor_gain_error": (-0.4994001, -0.2664784136358751),
            "wheel_inertia": 0.08572101418909568,
            "track_width": 1.0,
            "dt": 0.00859158814149183,
            "substeps": 10,
        },
    ),
    "305-spin": (
        "0.165 J",
        2.654185898039003,
        4000,
        0.9777348659212795,
        2923,
        {
            "mass": 165.47823380904032,
            "friction": 1000000.0,
            "chassis_length": 0.05,
            "chassis_width": 0.05,
            "motor_time_constant": 10.0,
            "wheel_radius_error": (0.4999, -0.055446780526350936),
            "wheel_inertia": 0.36909125074056043,
            "track_width": 0.04402166701171074,
            "substeps": 13,
            "traction_model": "pivot",
        },
    ),
    "5-spin": (
        "0.111 J",
        2.889977691396627,
        4000,
        0.9830894819372611,
        1667,
        {
            "mass": 10.981757446107844,
            "friction": 6392.641899717451,
            "wheel_radius": 0.01,
            "chassis_length": 0.05,
            "chassis_width": 0.05,
            "motor_time_constant": 10.0,
            "wheel_radius_error": (-0.4999, 0.06260600843294362),
            "track_width_error": 0.44186654739905773,
            "wheel_inertia": 0.0001395623635507085,
            "track_width": 0.022629409579431145,
            "dt": 0.0011995170404571663,
            "substeps": 1,
            "max_wheel_speed": 470.54124109213785,
        },
    ),
}


def _spun_into_the_corner(overrides, heading, spin_up, reach, substeps) -> float:
    """Spun up in the open at full command (one physics step at a time), set down with its
    velocities near the (+x, +y) corner (``reach`` x its bounding radius from both walls, moved
    out by 2 % steps while it would overlap), spinning on: the largest energy gain of a
    physics step after the set-down beyond the motors' work and the solver's precision [J]."""
    env = gym.make("DiffDrive-v0", scene="empty", **overrides)
    env.reset(seed=0, options={"start_pose": [0.0, 0.0, heading]})
    world = env.unwrapped.world
    robot, h, top = world.robot, world.substep_dt, world.robot.max_wheel_speed
    for _ in range(spin_up):
        robot.drive(-top, top, h, 1)
    radius = env.unwrapped.config.robot.bounding_radius
    wall = ARENA_BOUNDS[2]
    while True:
        x, y, _ = robot.pose
        translate_robot(world, wall - reach * radius - x, wall - reach * radius - y)
        if overlap(world) == 0 or reach >= 1.0:
            break
        reach = min(1.0, reach + 0.02)
    if overlap(world) > 0:  # a precondition, not the bound: never an expected failure
        pytest.fail("the set-down overlaps the walls")
    gain = -math.inf
    for _ in range(substeps):
        before = kinetic_energy(robot)
        speeds = [w.velocity.length for w in robot.wheels]
        robot.drive(-top, top, h, 1)
        work = sum(
            m.impulse * max(v0, w.velocity.length)
            for m, w, v0 in zip(robot.motors, robot.wheels, speeds)
        )
        gain = max(gain, kinetic_energy(robot) - before - work - SOLVER_PRECISION * before - 1e-9)
    return gain


@pytest.mark.xfail(
    strict=True, raises=AssertionError, reason="a known violation (docs/environments/diffdrive.md)"
)
@pytest.mark.parametrize("name", list(SPIN_CASES))
def test_known_spinning_set_down_adds_no_energy(name):
    measured, heading, spin_up, reach, substeps, overrides = SPIN_CASES[name]
    gain = _spun_into_the_corner(overrides, heading, spin_up, reach, substeps)
    assert gain <= 1e-4, f"{gain:.3g} J (was {measured})"

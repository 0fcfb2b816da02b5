"""Traction and motors stay stable and energy-honest over every parameter the config accepts.

Each sweep runs the ends of the accepted ranges (``diffdrive_env.config``): friction from the
smallest accepted mu to "never slips" (``math.inf``), mass from 0.5 to 200 kg, and, in the fuzz,
the wheel inertia, motor torque and time constant, substeps and control period at their limits.
"""

import math
import zlib

import gymnasium as gym
import numpy as np
import pytest

from diffdrive_env.config import (
    FRICTION_RANGE,
    GRAVITY,
    MASS_RANGE,
    MAX_STALL_FORCE_PER_WEIGHT,
    MOTOR_TIME_CONSTANT_RANGE,
    MOTOR_TORQUE_RANGE,
    WHEEL_MASS_RATIO_RANGE,
    RobotConfig,
)
from tests.sim.physics_probe import drive_substeps

FRICTIONS = (FRICTION_RANGE[0], 0.05, 0.6, 1.5, 50.0, FRICTION_RANGE[1], math.inf)
MASSES = (MASS_RANGE[0], 4.0, MASS_RANGE[1])
IMPACTS = {
    "head-on": ("empty", (2.0, 0.0, 0.0)),  # into the +x wall
    "corner": ("empty", (2.0, 2.0, math.pi / 4)),  # into the (+x, +y) corner
    "obstacle-45deg": ("paper", (-0.5, -0.3, math.pi / 4)),  # into the table's lower face
}


def with_mass(mass: float) -> dict:
    """Overrides for a robot of ``mass``: the default wheels, or, where they would be too light
    or too heavy for it (outside ``WHEEL_MASS_RATIO_RANGE``), wheels in the default robot's
    proportion."""
    default = RobotConfig()
    inertia = default.wheel_inertia
    ratio = inertia / default.wheel_radius**2 / mass
    if not WHEEL_MASS_RATIO_RANGE[0] <= ratio <= WHEEL_MASS_RATIO_RANGE[1]:
        inertia *= mass / default.mass
    return {"mass": mass, "wheel_inertia": inertia}


def inside_arena(pose, bounds) -> bool:
    x0, y0, x1, y1 = bounds
    return x0 < pose[0] < x1 and y0 < pose[1] < y1


@pytest.mark.parametrize("mass", MASSES, ids=lambda m: f"m={m}")
@pytest.mark.parametrize("friction", FRICTIONS, ids=lambda mu: f"mu={mu}")
@pytest.mark.parametrize("impact", list(IMPACTS))
def test_full_throttle_impact_adds_no_energy_and_stays_out(impact, friction, mass):
    scene, start = IMPACTS[impact]
    env = gym.make("DiffDrive-v0", scene=scene, friction=friction, **with_mass(mass))
    rec = drive_substeps(env, [(1.0, 1.0)] * 150, start=start)  # 7.5 s at full command
    robot = env.unwrapped.robot
    top_speed = robot.max_wheel_speed * max(robot.radius_l, robot.radius_r)
    contact = np.array(rec.in_contact)
    assert contact.any(), "the robot never reached the obstacle"
    assert max(rec.wheel) <= 1.02 * robot.max_wheel_speed
    assert np.array(rec.speed)[~contact].max() <= 1.02 * top_speed
    # Per substep: kinetic energy (chassis and wheels) never grows by more than the motors'
    # work; friction and contacts only take energy out.
    assert max(rec.energy_gain) <= 0
    assert max(rec.overlap) < 0.01
    assert all(inside_arena(p, env.unwrapped.arena_bounds) for p in rec.pose)


PINNED = [
    (0.05, 4.0),
    (0.6, 4.0),  # the default robot: mu N = 18.8 N below the motors' 40 N, the wheels spin
    (1.5, 4.0),
    (50.0, 4.0),
    (math.inf, 4.0),
    (0.6, 0.5),
    (5.0, 0.5),  # the speed loop's push (K w_cmd) stays below the torque limit
    (0.6, 200.0),
    (math.inf, 200.0),
]


@pytest.mark.parametrize("friction, mass", PINNED, ids=[f"mu={f}-m={m}" for f, m in PINNED])
def test_pinned_against_a_wall_pushes_steadily_with_what_traction_and_motors_allow(friction, mass):
    env = gym.make("DiffDrive-v0", scene="empty", friction=friction, **with_mass(mass))
    rec = drive_substeps(env, [(1.0, 1.0)] * 40, start=(2.84, 0.0, 0.0))  # 1 cm from the wall
    robot = env.unwrapped.robot
    cfg = robot.cfg
    h = env.unwrapped.world.substep_dt
    traction = friction * cfg.drive_load_fraction * mass * GRAVITY  # mu N on both wheels [N]
    motor_torque = min(cfg.motor_max_torque, robot._gain * cfg.max_wheel_speed)  # at stall
    motors = 2 * motor_torque / cfg.wheel_radius  # [N]
    contact = np.array(rec.in_contact)
    first = int(np.argmax(contact))
    settled = first + math.ceil(0.2 / h)
    assert contact[settled:].all()  # in contact every substep: no chatter
    force = np.array(rec.force[settled:])
    assert force == pytest.approx(min(traction, motors), rel=0.05)
    wheel_speed = np.array(rec.wheel[settled:])
    if traction < motors:  # the wheels slip and spin on: the encoders count
        assert wheel_speed.min() > 1.0
    else:  # traction holds: the motors stall, as real ones would
        assert wheel_speed.max() < 0.02 * cfg.max_wheel_speed


def _ratio_inertia(ratio: float, mass: float = 4.0, radius: float = 0.05) -> float:
    return ratio * mass * radius**2


def _strongest_motor(mass: float, radius: float = 0.05) -> float:
    """The largest accepted motor_max_torque for a robot of this mass [N m]."""
    stall = MAX_STALL_FORCE_PER_WEIGHT * mass * GRAVITY * radius / 2 * (1 - 1e-12)
    return min(stall, MOTOR_TORQUE_RANGE[1])


EXTREME_DRIVES = {
    f"m={m}-wheels={w}-tau={tau}": {
        "mass": m,
        "wheel_inertia": _ratio_inertia(WHEEL_MASS_RATIO_RANGE[w == "heavy"], mass=m),
        "motor_max_torque": _strongest_motor(m),
        "motor_time_constant": tau,
        "friction": friction,
    }
    for m in MASSES
    for w in ("light", "heavy")
    for tau in MOTOR_TIME_CONSTANT_RANGE
    for friction in (FRICTION_RANGE[1], math.inf)
}


@pytest.mark.parametrize("corner", [False, True], ids=["head-on", "corner"])
@pytest.mark.parametrize("name", list(EXTREME_DRIVES))
def test_strongest_motors_at_the_inertia_limits_add_no_energy(name, corner):
    start = (2.0, 2.0, math.pi / 4) if corner else (2.0, 0.0, 0.0)
    env = gym.make("DiffDrive-v0", scene="empty", **EXTREME_DRIVES[name])
    rec = drive_substeps(env, [(1.0, 1.0)] * 100, start=start)
    assert max(rec.energy_gain) <= 0  # beyond the motors' work and the solver's precision
    assert max(rec.overlap) < 0.01


FUZZ_CONFIGS = {
    "default": {},
    "ideal": {"preset": "ideal"},
    "realistic": {"preset": "realistic", "floor_patches": 8},
    "ice": {"friction": FRICTION_RANGE[0]},
    "heavy-no-slip": {"friction": math.inf, **with_mass(MASS_RANGE[1])},
    "light-grippy": {"friction": FRICTION_RANGE[1], **with_mass(MASS_RANGE[0])},
    "light-wheels": {"wheel_inertia": _ratio_inertia(WHEEL_MASS_RATIO_RANGE[0])},
    "heavy-wheels": {"wheel_inertia": _ratio_inertia(WHEEL_MASS_RATIO_RANGE[1])},
    "stiff-strong-motors": {
        "motor_time_constant": MOTOR_TIME_CONSTANT_RANGE[0],
        "motor_max_torque": _strongest_motor(4.0),
        "friction": 5.0,
    },
    "lazy-weak-motors": {
        "motor_time_constant": MOTOR_TIME_CONSTANT_RANGE[1],
        "motor_max_torque": MOTOR_TORQUE_RANGE[0],
    },
    "one-substep": {"dt": 0.0125, "substeps": 1},
    "coarse-period": {"dt": 0.2, "substeps": 20, "preset": "ideal"},
    "fast-robot": {"max_wheel_speed": 30.0, "substeps": 8, "friction": 2.0},
    "crooked": {"wheel_radius_error": (0.3, -0.3), "track_width_error": 0.2},
    "caster-heavy": {"drive_load_fraction": 0.05},
}


def fuzz_commands(rng: np.random.Generator, steps: int) -> np.ndarray:
    """Random commands held for 1-40 periods, mixed with bursts that reverse every period."""
    out = []
    while len(out) < steps:
        if rng.random() < 0.3:
            a = rng.choice([-1.0, 1.0], size=2)
            out += [a * (-1) ** k for k in range(int(rng.integers(4, 30)))]
        else:
            out += [rng.uniform(-1.2, 1.2, size=2)] * int(rng.integers(1, 41))
    return np.array(out[:steps])


@pytest.mark.parametrize("scene", ["clutter", "paper"])
@pytest.mark.parametrize("name", list(FUZZ_CONFIGS))
def test_fuzzed_commands_stay_finite_bounded_and_inside(name, scene):
    # 15 configurations x 2 scenes x 3600 steps: about 108,000 fuzzed steps in all.
    kwargs = dict(FUZZ_CONFIGS[name])
    env = gym.make("DiffDrive-v0", scene=scene, max_episode_steps=None, **kwargs)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{scene}".encode()))
    env.reset(seed=int(rng.integers(1000)))
    cfg = env.unwrapped.config
    robot = env.unwrapped.robot
    dt = cfg.sim.dt
    top_step = 1.02 * robot.max_wheel_speed * max(robot.radius_l, robot.radius_r) * dt
    ticks = cfg.encoder.ticks_per_rev
    quantum = 2 * math.pi / ticks / dt if ticks else 0.0  # one tick per period [rad/s]
    # A skidding chassis can back-drive a wheel through friction a little past its command (the
    # speed loop brakes with only K times the excess); never by more than 15 % (measured: 11.7 %
    # with the split model, wheel radii 30 % off nominal; 8 % with the pivot model, whose
    # friction follows the solve's impulse rather than the slip).
    wheel_bound = 1.15 * robot.max_wheel_speed + quantum + 6 * cfg.encoder.encoder_noise_std
    bounds = env.unwrapped.arena_bounds
    pose = env.unwrapped.robot.pose
    for action in fuzz_commands(rng, 3600):
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(obs).all() and math.isfinite(reward)
        assert np.isfinite(info["pose"]).all() and np.isfinite(info["wheel_speeds"]).all()
        assert inside_arena(info["pose"], bounds)
        assert np.abs(info["wheel_speeds"]).max() <= wheel_bound
        if not info["collision"]:
            assert math.dist(info["pose"][:2], pose[:2]) <= top_step
        pose = info["pose"]


# A long heavy chassis on a narrow track with rigid tyres: its motors have almost no lever on a
# spin (the stall force is at the accepted limit).
LONG_ON_NARROW_TRACK = {
    "mass": 7.663197,
    "friction": 1e6,
    "wheel_radius": 0.047672,
    "wheel_radius_error": (0.26, 0.4999),
    "chassis_length": 0.543525,
    "chassis_width": 0.05,
    "track_width": 0.021661,
    "track_width_error": -0.4999,
    "drive_load_fraction": 0.05,
    "motor_time_constant": 0.001,
    "motor_max_torque": 22.5,
    "wheel_inertia": 0.008,
    "max_wheel_speed": 0.655964,
    "dt": 0.2,
    "substeps": 35,
}


def _peak_after(overrides: dict, first: tuple, then: tuple, periods: int = 10) -> tuple:
    """Drive ``first`` for ``periods`` control periods from rest in free space, then ``then``
    for 20; returns the fastest tyre surface and the fastest chassis of the second part, both
    over the top speed (``max_wheel_speed`` x the larger actual radius), and whether anything
    touched in any physics step."""
    env = gym.make("DiffDrive-v0", scene="empty", max_episode_steps=None, **overrides)
    env.reset(seed=0, options={"start_pose": [0.0, 0.0, 0.0]})
    world = env.unwrapped.world
    robot, h, n = world.robot, world.substep_dt, world.cfg.sim.substeps
    top = robot.max_wheel_speed
    top_speed = top * max(robot.radius_l, robot.radius_r)
    wheel = chassis = 0.0
    touched = False
    for period in range(periods + 20):
        cmd_l, cmd_r = first if period < periods else then
        for _ in range(n):
            robot.drive(cmd_l * top, cmd_r * top, h, 1)
            touched = touched or world.contacts > 0 or bool(world.space.shape_query(robot.shape))
            if period >= periods:
                tyre = max(abs(robot.omega_l) * robot.radius_l, abs(robot.omega_r) * robot.radius_r)
                wheel = max(wheel, tyre / top_speed)
                chassis = max(chassis, robot.chassis.velocity.length / top_speed)
    return wheel, chassis, touched


@pytest.mark.parametrize(
    "name, overrides, band",
    [("default", {}, (1.03, 1.08)), ("long-on-narrow-track", LONG_ON_NARROW_TRACK, (1.3, 1.5))],
)
def test_a_spin_carries_a_wheel_past_the_top_speed(name, overrides, band):
    """Spun in place at full command, then commanded straight at full: the spin's angular
    momentum carries on while the motors brake it and drags the outer tyre past the top speed,
    as on a real robot (docs/environments/diffdrive.md, Stability). From rest, no tyre and no
    chassis passes 1.02 x the top speed. Bands around the measured figures (``-s`` prints
    them), under the command plus the spin's half of the wheel speeds (2 x); nothing touches
    anything."""
    wheel, chassis, touched = _peak_after(overrides, (-1.0, 1.0), (1.0, 1.0))
    rest, rest_chassis, rest_touched = _peak_after(overrides, (0.0, 0.0), (1.0, 1.0))
    print(f"{name}: tyre {wheel:.3f} x the top speed after a spin, {rest:.3f} x from rest; "
          f"chassis {chassis:.3f} and {rest_chassis:.3f} x")  # fmt: skip
    assert not touched and not rest_touched
    assert band[0] < wheel < band[1]
    assert max(rest, chassis, rest_chassis) <= 1.02


# Two robots whose radius errors put a wheel outside the accepted inertia at its actual tyre:
# the left wheel of the first at 3.1 x the chassis mass (jammed into a wall it gained energy),
# of the second at 0.048 x (reversing against a wall it gained energy).
JAMMED_LIGHT_FAST = {
    "mass": 0.5,
    "friction": 1e6,
    "wheel_radius": 0.07582728419858781,
    "wheel_radius_error": (-0.4999, -0.2381864721448883),
    "chassis_length": 0.05,
    "chassis_width": 0.29121406037440356,
    "track_width": 0.3710396169742447,
    "track_width_error": -0.21514103659567585,
    "drive_load_fraction": 0.0642485819264736,
    "motor_time_constant": 0.050042375538950384,
    "motor_gain_error": (0.0, -0.20885722732853962),
    "wheel_inertia": 0.0022030550035061704,
    "motor_max_torque": 0.734276199255487,
    "max_wheel_speed": 86.5557210927045,
    "dt": 0.2,
    "substeps": 85,
    "traction_model": "pivot",
}
REVERSING_LIGHT_WHEELS = {
    "mass": 0.5,
    "friction": 1e6,
    "wheel_radius": 0.01,
    "wheel_radius_error": (0.4473038395082132, -0.03601917385364789),
    "chassis_length": 0.07229115232153288,
    "chassis_width": 0.16478609243331316,
    "track_width": 0.16478592764722072,
    "drive_load_fraction": 0.05,
    "motor_time_constant": 0.5745926548053274,
    "motor_gain_error": (0.3554447586598844, -0.4994001),
    "wheel_inertia": 5.000000005000001e-06,
    "motor_max_torque": 0.01,
    "max_wheel_speed": 212.4640043478963,
    "dt": 0.2,
    "substeps": 41,
    "traction_model": "pivot",
}


def _at_ratio(overrides: dict, ratio: float, side: int) -> dict:
    """``overrides`` with the wheel inertia that puts wheel ``side``'s (0 left, 1 right) inertia
    at its actual tyre at ``ratio`` x the mass."""
    radius = overrides["wheel_radius"] * (1 + overrides["wheel_radius_error"][side])
    return {**overrides, "wheel_inertia": ratio * overrides["mass"] * radius**2}


@pytest.mark.parametrize(
    "overrides, words",
    [(JAMMED_LIGHT_FAST, "left wheel.*got 3.064 times"), (REVERSING_LIGHT_WHEELS, "got 0.04774")],
)
def test_wheels_too_heavy_or_light_at_their_actual_tyre_are_refused(overrides, words):
    with pytest.raises(ValueError, match=f"{words}.*wheel_radius_error"):
        gym.make("DiffDrive-v0", **overrides)


def test_the_fuzzed_energy_cases_at_the_accepted_wheel_limits_stay_within_the_residual():
    """The two robots above with wheels moved to the accepted end (1.0 and 0.1 x the mass at
    the actual tyre): the jammed drive at full throttle into the -x wall gains nothing; the
    reversing one (full forward and back every period, against the +x wall) leaves at most
    the residual of the iterative solve at the lightest wheels, 10^-4 J (measured 80 uJ:
    docs/environments/diffdrive.md, Solver residual). Both touch the wall."""
    env = gym.make("DiffDrive-v0", scene="empty", **_at_ratio(JAMMED_LIGHT_FAST, 1.0, 0))
    start = (-2.8422623702642533, -0.613580237829985, 0.0)
    jammed_rec = drive_substeps(env, [(1, 1)] * 20, start=start)
    jammed = max(jammed_rec.energy_gain)
    env = gym.make("DiffDrive-v0", scene="empty", **_at_ratio(REVERSING_LIGHT_WHEELS, 0.1, 0))
    commands = [(1, 1) if k % 2 == 0 else (-1, -1) for k in range(20)]
    reversing_rec = drive_substeps(env, commands, start=(2.86003, 0.0, -0.47333))
    reversing = max(reversing_rec.energy_gain)
    print(f"gains beyond the motors' work and the relative precision: jammed {jammed:.3g} J, "
          f"reversing {reversing:.3g} J")  # fmt: skip
    assert any(jammed_rec.in_contact) and any(reversing_rec.in_contact)
    assert jammed <= 0.0
    assert reversing <= 1e-4

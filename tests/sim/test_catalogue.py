"""The robot catalogue: every robot's values against its makers' published figures, and the
default robot's physics tests (ideal-floor fidelity, top speed, impacts, pushing, fuzzing) run on
every catalogue robot."""

import math
import zlib

import gymnasium as gym
import numpy as np
import pytest

from deduction import deduce
from diffdrive_env.config import (
    FIELD_GROUP,
    GRAVITY,
    MAX_CORNER_TRAVEL,
    MAX_SUBSTEP_TRAVEL,
    corner_speed_factor,
    make_config,
)
from diffdrive_env.robots import CATALOGUE, ROBOT_NAMES, robot_sources
from tests.helpers import path_length, rollout
from tests.sim import corner_sweep as cs
from tests.sim.physics_probe import drive_substeps
from tests.sim.test_stability import fuzz_commands, inside_arena

ROBOTS = [name for name in ROBOT_NAMES if name != "dani"]
ALL = list(ROBOT_NAMES)

# The published figures, transcribed here from the sources (independently of the catalogue):
# ROBOTIS e-Manual (TurtleBot3 Specifications, DYNAMIXEL and LDS-01 appendixes, the FAQ's
# firmware headers); Adept MobileRobots' Pioneer 3-DX datasheet and ARIA's ArRobotP3DX.
PUBLISHED = {
    "turtlebot3_burger": {
        "mass": 1.0,
        "size": (0.138, 0.178),
        "wheel_radius": 0.033,
        "track_width": 0.160,
        "top_speed": 0.22,  # [m/s] Maximum translational velocity
        "spin_rate": 2.84,  # [rad/s] Maximum rotational velocity
        "stall_torque": 1.4,  # [N m] XL430-W250 at 11.1 V
        "ticks_per_rev": 4096,
        "ray_degrees": tuple(range(-180, 180)),  # LDS-01: 360 deg at 1 deg
        "range": (0.12, 3.5),
    },
    "turtlebot3_waffle_pi": {
        "mass": 1.8,
        "size": (0.281, 0.306),
        "wheel_radius": 0.033,
        "track_width": 0.287,
        "top_speed": 0.26,
        "spin_rate": 1.82,
        "stall_torque": 2.7,  # [N m] XM430-W210 at 11.1 V
        "ticks_per_rev": 4096,
        "ray_degrees": tuple(range(-180, 180)),
        "range": (0.12, 3.5),
    },
    "pioneer3dx": {
        "mass": 9.0,
        "size": (0.455, 0.381),
        "wheel_radius": 0.0975,  # 195 mm wheels
        "track_width": 0.33,
        "top_speed": 1.2,
        "spin_rate": None,  # 300 deg/s is the firmware's limit, not modelled (see the docs)
        "stall_torque": None,  # not published
        "ticks_per_rev": 500 * 4 * 38.3,  # 500-tick encoders, x4, 38.3:1 gearbox
        "ray_degrees": (-90, -50, -30, -10, 10, 30, 50, 90),  # the front sonar ring
        "range": (0.15, 5.0),
    },
}


@pytest.mark.parametrize("name", ROBOTS)
def test_catalogue_values_equal_the_published_figures(name):
    spec = PUBLISHED[name]
    cfg = make_config(robot=name)
    robot, sensor = cfg.robot, cfg.sensor
    assert robot.mass == spec["mass"]
    assert (robot.chassis_length, robot.chassis_width) == spec["size"]
    assert robot.wheel_radius == spec["wheel_radius"]
    assert robot.track_width == spec["track_width"]
    assert robot.max_wheel_speed * robot.wheel_radius == pytest.approx(spec["top_speed"], 1e-12)
    if spec["stall_torque"] is not None:
        assert robot.motor_max_torque == spec["stall_torque"]
    assert cfg.encoder.ticks_per_rev == spec["ticks_per_rev"]
    from diffdrive_env.sim.sensors import fan_angles

    assert np.degrees(fan_angles(sensor)) == pytest.approx(spec["ray_degrees"], abs=1e-9)
    assert (sensor.min_range, sensor.max_range) == spec["range"]


@pytest.mark.parametrize("name", ALL)
def test_every_catalogue_value_is_a_config_parameter_with_a_source(name):
    for key, source in robot_sources(name).items():
        assert key in FIELD_GROUP, key
        assert len(source) > 10, (key, source)
    assert set(CATALOGUE[name]) == set(robot_sources(name))


@pytest.mark.parametrize("preset", ["default", "ideal", "realistic"])
def test_dani_is_the_default_robot_bit_for_bit(preset):
    assert make_config(preset, robot="dani") == make_config(preset)
    a = gym.make("DiffDrive-v0", scene="clutter", preset=preset)
    b = gym.make("DiffDrive-v0", scene="clutter", preset=preset, robot="dani")
    actions = np.random.default_rng(1).uniform(-1, 1, (50, 2))
    ra, rb = rollout(a, actions, seed=3), rollout(b, actions, seed=3)
    assert np.array_equal(ra["obs"], rb["obs"]) and np.array_equal(ra["poses"], rb["poses"])


@pytest.mark.parametrize("bad", ["roomba", "TurtleBot3_Burger", 3, None])
def test_an_unknown_robot_is_refused_with_the_allowed_names(bad):
    with pytest.raises(ValueError, match="unknown robot") as e:
        gym.make("DiffDrive-v0", robot=bad)
    for name in ROBOT_NAMES:
        assert name in str(e.value)


def test_robot_then_preset_then_overrides():
    cfg = make_config("ideal", robot="turtlebot3_burger", track_width=0.15)
    assert cfg.encoder.ticks_per_rev == 0 and cfg.robot.friction == math.inf  # the preset's
    assert cfg.robot.track_width == 0.15  # the override's
    assert cfg.robot.wheel_radius == 0.033 and cfg.sensor.num_rays == 360  # the robot's


def test_ray_angles_are_checked_against_num_rays_and_field_of_view():
    with pytest.raises(ValueError, match="num_rays=len"):
        make_config(robot="pioneer3dx", num_rays=16)
    with pytest.raises(ValueError, match="field_of_view"):
        make_config(robot="pioneer3dx", field_of_view=2.0)
    with pytest.raises(ValueError, match="increase"):
        make_config(ray_angles=(0.5, 0.1), num_rays=2, field_of_view=0.4)
    with pytest.raises(ValueError, match="sequence"):
        make_config(ray_angles="front", num_rays=1)
    fan = make_config(robot="pioneer3dx", ray_angles=None, num_rays=16).sensor  # a fan instead
    assert fan.ray_angles is None and fan.num_rays == 16


def test_the_waffle_pi_is_refused_in_the_realistic_fleet_with_the_reason():
    # XM430-W210's 2.7 N m on 33 mm wheels is 9.3 x the Waffle Pi's weight; the fleet's +10 %
    # motor gain takes it past the accepted 10 x.
    with pytest.raises(ValueError, match="fleet.*stall force"):
        make_config("realistic", robot="turtlebot3_waffle_pi")
    make_config("realistic", robot="turtlebot3_burger")
    make_config("realistic", robot="pioneer3dx")


def _ranges_to_walls(x: float, y: float, angles: np.ndarray, half: float = 3.0) -> np.ndarray:
    """Closed form: distance from (x, y) along each heading to the walls of the square arena."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
        ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
    return np.minimum(tx, ty)


@pytest.mark.parametrize("name", ROBOTS)
def test_range_readings_in_the_empty_room_are_the_distances_to_the_walls(name):
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", robot=name)
    heading = 0.3
    obs, _ = env.reset(seed=0, options={"start_pose": [0.4, -0.7, heading]})
    sensor = env.unwrapped.world.sensor
    ox, oy = sensor.origin(0.4, -0.7, heading)
    cfg = env.unwrapped.config.sensor
    expected = np.clip(_ranges_to_walls(ox, oy, sensor.angles + heading), 0, cfg.max_range)
    n = cfg.num_rays
    assert obs[:n] * cfg.max_range == pytest.approx(expected, abs=1e-5)


def _start(name: str) -> list[float]:
    return [0.0, -1.5, 0.0]


@pytest.mark.parametrize("name", ROBOTS)
def test_ideal_floor_true_pose_matches_exact_odometry_of_measured_speeds(name):
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", robot=name)
    run = rollout(env, [np.array([0.5, 0.6])] * 1000, options={"start_pose": _start(name)})
    robot = env.unwrapped.robot
    poses = run["poses"]
    deduced = deduce(
        run["wheel_speeds"], 0.05, robot.wheel_radius, robot.track_width, "exact", poses[0]
    )
    dist = path_length(poses)
    assert dist[-1] > 5.0
    err = np.linalg.norm(deduced[:, :2] - poses[:, :2], axis=1)
    # The default robot's bound (test_physics), at every step after the first second: while
    # the wheels accelerate, the faster one saturates its motor longer, so the curvature within
    # a period is not constant as exact odometry assumes (the Pioneer's 9 kg on a 0.1 s loop:
    # 1.4e-5 m in its first periods); that error then stays, a shrinking share of the distance.
    assert (err[20:] / dist[20:]).max() < 0.00004
    assert err.max() < 2e-5  # [m]


@pytest.mark.parametrize("name", ROBOTS)
def test_ideal_straight_command_drives_straight_and_a_spin_stays_put(name):
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", robot=name)
    run = rollout(env, [np.array([0.8, 0.8])] * 60, options={"start_pose": [-2.0, 0.0, 0.0]})
    assert np.degrees(np.abs(run["poses"][:, 2]).max()) < 0.1
    run = rollout(env, [np.array([-0.5, 0.5])] * 100)
    assert np.abs(run["poses"][:, :2]).max() < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_top_speed_and_spin_rate_are_the_published_ones(name):
    spec = PUBLISHED[name]
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", robot=name)
    run = rollout(env, [[1.0, 1.0]] * 30, options={"start_pose": [-2.5, 0.0, 0.0]})
    speed = np.diff(run["poses"][-11:, 0]) / 0.05  # the last half second
    assert speed == pytest.approx(spec["top_speed"], rel=1e-3)
    run = rollout(env, [[-1.0, 1.0]] * 30)
    rate = np.diff(np.unwrap(run["poses"][-11:, 2])) / 0.05
    robot = env.unwrapped.robot
    ws = run["wheel_speeds"][-10:]  # a spin: the kinematics of the measured wheel speeds
    assert rate == pytest.approx((ws[:, 1] - ws[:, 0]) * robot.wheel_radius / robot.track_width)
    # A spinning chassis holds its wheels at the command (to rounding) with the split traction
    # model, and about 1 % under it with the pivot model (the default robot too)
    top_rate = 2 * spec["top_speed"] / robot.track_width
    assert 0.98 * top_rate < rate.mean() <= top_rate * (1 + 1e-12)
    if spec["spin_rate"] is not None:  # the published maximum rotational velocity, to 4 %
        assert rate.mean() == pytest.approx(spec["spin_rate"], rel=0.04)
    chassis, wheel = cs.top_speed_ratios({"robot": name})  # the default preset, with slip
    assert chassis <= cs.SPEED_LIMIT and wheel <= cs.SPEED_LIMIT


@pytest.mark.parametrize("friction", [0.6, math.inf], ids=["mu=0.6", "mu=inf"])
@pytest.mark.parametrize("name", ROBOTS)
def test_impacts_stay_out_and_add_no_energy(name, friction):
    overrides = {"robot": name, "friction": friction}
    cfg = make_config(**overrides)
    travel = cfg.robot.max_wheel_speed * cfg.robot.wheel_radius * cfg.sim.dt / cfg.sim.substeps
    corner = travel * corner_speed_factor(cfg.robot)
    assert travel < MAX_SUBSTEP_TRAVEL and corner < MAX_CORNER_TRAVEL
    for kind in cs.IMPACTS:
        overlap, energy_gain, touched = cs.impact(overrides, kind)
        assert touched, kind
        assert overlap < cs.OVERLAP_PER_TRAVEL * travel, (kind, overlap, travel)
        assert energy_gain <= 0, (kind, energy_gain)
    overlap, energy_gain, touched = cs.spin_impact(overrides, 0.9, 0.0)
    assert touched and overlap < cs.SPIN_OVERLAP_PER_TRAVEL * corner, (overlap, corner)
    assert energy_gain <= 0, ("spin", energy_gain)


@pytest.mark.parametrize("friction", [0.6, math.inf], ids=["mu=0.6", "mu=inf"])
@pytest.mark.parametrize("name", ROBOTS)
def test_pinned_against_a_wall_pushes_with_what_traction_and_motors_allow(name, friction):
    env = gym.make("DiffDrive-v0", scene="empty", friction=friction, robot=name)
    cfg = env.unwrapped.config.robot
    start = (3.0 - cfg.chassis_length / 2 - 0.01, 0.0, 0.0)  # 1 cm from the +x wall
    rec = drive_substeps(env, [(1.0, 1.0)] * 40, start=start)
    h = env.unwrapped.world.substep_dt
    assert cfg.motor_time_constant >= h  # the catalogue resolves its motors' time constants
    traction = friction * cfg.drive_load_fraction * cfg.mass * GRAVITY
    # at stall the speed loop pushes with K w_cmd, K = load / time constant (the physics step if
    # longer), up to the torque limit
    load = cfg.wheel_inertia + cfg.mass * cfg.wheel_radius**2 / 2  # one motor's share [kg m^2]
    gain = load / max(cfg.motor_time_constant, h)
    motors = 2 * min(cfg.motor_max_torque, gain * cfg.max_wheel_speed) / cfg.wheel_radius
    contact = np.array(rec.in_contact)
    settled = int(np.argmax(contact)) + math.ceil(0.2 / h)
    assert contact[settled:].all()
    assert np.array(rec.force[settled:]) == pytest.approx(min(traction, motors), rel=0.05)
    wheel_speed = np.array(rec.wheel[settled:])
    if traction < motors:  # the wheels slip and spin on: the encoders count
        assert wheel_speed.min() > 0.1 * cfg.max_wheel_speed
    else:  # the motors stall
        assert wheel_speed.max() < 0.02 * cfg.max_wheel_speed


FUZZ = [(n, p) for n in ROBOTS for p in ("default", "ideal", "realistic")]
FUZZ = [(n, p) for n, p in FUZZ if (n, p) != ("turtlebot3_waffle_pi", "realistic")]


@pytest.mark.parametrize("name, preset", FUZZ, ids=[f"{n}-{p}" for n, p in FUZZ])
def test_fuzzed_commands_stay_finite_bounded_and_inside(name, preset):
    env = gym.make(
        "DiffDrive-v0", scene="clutter", preset=preset, robot=name, max_episode_steps=None
    )
    rng = np.random.default_rng(zlib.crc32(f"{name}/{preset}".encode()))
    env.reset(seed=int(rng.integers(1000)))
    cfg = env.unwrapped.config
    robot = env.unwrapped.robot
    top_step = 1.02 * robot.max_wheel_speed * max(robot.radius_l, robot.radius_r) * cfg.sim.dt
    ticks = cfg.encoder.ticks_per_rev
    quantum = 2 * math.pi / ticks / cfg.sim.dt if ticks else 0.0
    wheel_bound = 1.1 * robot.max_wheel_speed + quantum + 6 * cfg.encoder.encoder_noise_std
    bounds = env.unwrapped.arena_bounds
    pose = robot.pose
    for action in fuzz_commands(rng, 1500):
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(obs).all() and math.isfinite(reward)
        assert inside_arena(info["pose"], bounds)
        assert np.abs(info["wheel_speeds"]).max() <= wheel_bound
        if not info["collision"]:
            assert math.dist(info["pose"][:2], pose[:2]) <= top_step
        pose = info["pose"]


@pytest.mark.parametrize("name", ROBOTS)
def test_the_robots_page_and_the_readme_list_every_value_of_every_robot(name):
    from pathlib import Path

    root = Path(__file__).parents[2]
    page = (root / "docs" / "environments" / "robots.md").read_text()
    section = page.split(f"(`{name}`)")[1].split("\n### ")[0].split("\n## ")[0]
    for key in CATALOGUE[name]:
        assert f"`{key}`" in section, (name, key)
    assert f"| `{name}` |" in (root / "README.md").read_text()


@pytest.mark.parametrize("name", ROBOTS)
def test_the_batched_env_steps_a_catalogue_robot_as_the_single_env_does(name):
    venv = gym.make_vec(
        "DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point", robot=name
    )
    singles = [gym.make("DiffDrive-v0", robot=name) for _ in range(2)]
    obs, _ = venv.reset(seed=[5, 6])
    assert np.array_equal(obs, np.stack([e.reset(seed=k)[0] for e, k in zip(singles, [5, 6])]))
    rng = np.random.default_rng(0)
    for _ in range(100):
        action = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        obs, *_ = venv.step(action)
        assert np.array_equal(obs, np.stack([e.step(a)[0] for e, a in zip(singles, action)]))

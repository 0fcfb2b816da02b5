"""DaNI's swept ranger: the cone reading against pymunk's own queries, the servo's timing, the
observation's bins and ages, and the options that choose it."""

import math

import gymnasium as gym
import numpy as np
import pymunk
import pytest

import diffdrive_env
from diffdrive_env.config import make_config
from diffdrive_env.sim.sensors import RangeSensor
from diffdrive_env.sim.sweep import SweptSensor, servo_angle
from diffdrive_env.sim.world import STATIC_CATEGORY
from diffdrive_env.vector.env import DiffDriveVectorEnv

STATIC_ONLY = pymunk.ShapeFilter(mask=STATIC_CATEGORY)
RAYS = 4001  # rays across the cone for pymunk's reference


def pymunk_cone(space, origin, direction, cone, max_range):
    """The nearest static hit [m] over a dense fan of pymunk segment queries inside the cone,
    and pymunk's nearest static point (point_query_nearest) with its distance and bearing."""
    best = max_range
    for a in np.linspace(direction - cone / 2, direction + cone / 2, RAYS):
        end = (origin[0] + max_range * math.cos(a), origin[1] + max_range * math.sin(a))
        hit = space.segment_query_first(origin, end, 0.0, STATIC_ONLY)
        if hit is not None:
            best = min(best, hit.alpha * max_range)
    near = space.point_query_nearest(origin, max_range, STATIC_ONLY)
    return best, near


def in_cone(point, origin, direction, cone):
    bearing = math.atan2(point[1] - origin[1], point[0] - origin[0])
    return abs(math.remainder(bearing - direction, 2 * math.pi)) < cone / 2 - 1e-6


@pytest.mark.parametrize("scene", ["paper", "clutter"])
def test_a_reading_is_the_nearest_echo_in_the_cone_by_pymunk(scene):
    env = gym.make("DiffDrive-DaNI-v0", scene=scene, preset="ideal")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(40):
        env.step(rng.uniform(-0.3, 1.0, 2).astype(np.float32))
        base = env.unwrapped
        sensor = base.world.sensor
        x, y, th = base.robot.pose
        origin = sensor.origin(x, y, th)
        direction = th + sensor.last_angle
        cfg = sensor.cfg
        ray_min, near = pymunk_cone(base.world.space, origin, direction, cfg.beam_angle, 3.0)
        reading = sensor.last_range
        # exact nearest point in the cone: never farther than a sampled ray's hit, and the
        # dense fan converges on it
        assert reading <= ray_min + 1e-9
        assert ray_min - reading < 2e-3
        checked += reading < cfg.max_range
    assert checked > 10  # the scene put echoes in the cone


# Poses whose nearest static point lies in the first reading's cone (the servo starts at -90
# degrees, so the heading is 90 degrees left of the way to that point).
POSES = [
    ("empty", (2.0, 0.3, math.radians(90))),  # the right wall ahead of the cone
    ("empty", (-1.0, 2.2, math.radians(180))),  # the far wall
    ("paper", (2.0, -0.5, math.radians(90))),  # the bookshelf's face
    ("paper", (0.7, 0.0, math.radians(180))),  # the table's near side, from below
]


@pytest.mark.parametrize("scene, pose", POSES)
def test_a_reading_is_pymunks_nearest_point_when_that_lies_in_the_cone(scene, pose):
    env = gym.make("DiffDrive-DaNI-v0", scene=scene, preset="ideal")
    env.reset(seed=0, options={"start_pose": list(pose)})
    base = env.unwrapped
    sensor = base.world.sensor
    x, y, th = base.robot.pose
    origin = sensor.origin(x, y, th)
    direction = th + sensor.last_angle
    near = base.world.space.point_query_nearest(origin, 3.0, STATIC_ONLY)
    assert near is not None and in_cone(near.point, origin, direction, sensor.cfg.beam_angle)
    assert sensor.last_range == pytest.approx(near.distance, abs=1e-9)


def test_cast_at_every_bin_matches_single_cones_and_the_clip():
    env = gym.make("DiffDrive-DaNI-v0", scene="paper", preset="ideal")
    env.reset(seed=0, options={"start_pose": [2.2, 0.0, 0.0]})  # facing the bookshelf, close
    base = env.unwrapped
    sensor = base.world.sensor
    x, y, th = base.robot.pose
    full = sensor.cast(x, y, th)
    for angle, value in zip(sensor.angles, full):
        assert value == sensor.cone(x, y, th, angle)
        origin = sensor.origin(x, y, th)
        ray_min, _ = pymunk_cone(base.world.space, origin, th + angle, sensor.cfg.beam_angle, 3.0)
        assert value <= ray_min + 1e-9 and ray_min - value < 2e-3
    assert (full >= sensor.cfg.min_range).all() and (full <= sensor.cfg.max_range).all()
    # the bookshelf's face is 0.3 m ahead of the axle, the sensor 0.13 m forward of it
    assert full[len(full) // 2] == pytest.approx(2.5 - 2.2 - sensor.offset, abs=1e-9)


@pytest.mark.parametrize("rate_deg, span_deg", [(200.0, 130.0), (75.0, 90.0), (333.0, 170.0)])
def test_sweep_timing_follows_the_configured_rate(rate_deg, span_deg):
    rate, span = math.radians(rate_deg), math.radians(span_deg)
    env = gym.make(
        "DiffDrive-DaNI-v0", scene="empty", preset="ideal", servo_rate=rate, servo_span=span
    )
    env.reset(seed=0)
    sensor = env.unwrapped.world.sensor
    dt = env.unwrapped.config.sim.dt
    angles = [sensor.last_angle]
    for _ in range(120):
        env.step(np.zeros(2, np.float32))
        angles.append(sensor.last_angle)
    angles = np.array(angles)
    assert angles[0] == -span / 2  # starts at the right end
    assert np.all(np.abs(angles) <= span / 2 + 1e-12)
    # away from the span's ends every period moves the servo by rate x dt
    step = np.diff(angles)
    inner = np.abs(angles[1:]) < span / 2 - rate * dt
    inner &= np.abs(angles[:-1]) < span / 2 - rate * dt
    assert np.allclose(np.abs(step[inner]), rate * dt, rtol=0, atol=1e-12)
    # an independent triangle wave of period 2 span / rate
    t = np.arange(len(angles)) * dt
    phase = (t * rate / span) % 2.0
    expected = -span / 2 + span * np.where(phase <= 1, phase, 2 - phase)
    assert np.allclose(angles, expected, rtol=0, atol=1e-9)
    assert servo_angle(2 * span / rate, sensor.cfg) == pytest.approx(-span / 2, abs=1e-9)


def test_observation_holds_each_bins_latest_reading_and_its_age():
    env = gym.make("DiffDrive-DaNI-v0", scene="paper")  # noise on: the obs carries the noisy one
    obs, _ = env.reset(seed=1)
    sensor = env.unwrapped.world.sensor
    n, max_range = sensor.cfg.num_bins, sensor.cfg.max_range
    assert env.observation_space.shape == (2 * n + 2,)
    last_seen = {}
    latest = np.full(n, max_range)
    for k in range(60):
        if k:
            obs, *_ = env.step(np.array([0.4, 0.5], np.float32))
        b = int(np.argmin(np.abs(sensor.angles - sensor.last_angle)))
        last_seen[b] = k
        latest[b] = sensor.last_range
        assert np.allclose(obs[:n], (latest / max_range).astype(np.float32))
        ages = np.array([k - last_seen[i] if i in last_seen else np.inf for i in range(n)])
        expected = np.minimum(ages / sensor.age_scale, 1.0).astype(np.float32)
        assert np.array_equal(obs[n : 2 * n], expected)
    # the DaNI defaults: every period lands on a bin centre, one sweep back and forth is 36
    assert sensor.age_scale == pytest.approx(36.0)
    assert np.allclose(sensor.angles, np.radians(np.arange(-90, 91, 10)))


def test_same_seed_same_bits_and_copies_continue_identically():
    import copy

    def run(env, steps):
        return [env.step(np.array([0.6, 0.3], np.float32))[0] for _ in range(steps)]

    a = gym.make("DiffDriveNav-DaNI-v0")
    b = gym.make("DiffDriveNav-DaNI-v0")
    a.reset(seed=5)
    b.reset(seed=5)
    first = run(a, 30)
    assert all(np.array_equal(x, y) for x, y in zip(first, run(b, 30)))
    c = copy.deepcopy(a.unwrapped)
    assert all(np.array_equal(x, y) for x, y in zip(run(a.unwrapped, 20), run(c, 20)))


def test_defaults_stay_the_fan_and_fields_of_the_other_kind_are_refused():
    cfg = make_config()
    assert cfg.sensor.sensor_kind == "fan"
    fan = gym.make("DiffDrive-v0").unwrapped
    fan.reset(seed=0)
    assert isinstance(fan.world.sensor, RangeSensor)
    dani = gym.make("DiffDrive-DaNI-v0").unwrapped
    dani.reset(seed=0)
    assert isinstance(dani.world.sensor, SweptSensor)
    with pytest.raises(ValueError, match="servo_rate: not read by the fan"):
        make_config(servo_rate=1.0)
    with pytest.raises(ValueError, match="num_rays: not read by the swept"):
        gym.make("DiffDrive-DaNI-v0", num_rays=8)
    with pytest.raises(ValueError, match="sensor_kind must be one of"):
        make_config(sensor_kind="sonar")
    with pytest.raises(ValueError, match="beam_angle must be < pi"):
        make_config(sensor_kind="swept", beam_angle=math.pi)
    with pytest.raises(ValueError, match=r"servo_rate must be in \[0.001, 1000.0\]"):
        make_config(sensor_kind="swept", servo_rate=0.0)


def test_batched_env_refuses_the_swept_sensor_and_sync_vectors_run_it():
    with pytest.raises(ValueError, match="batched env casts the fan only"):
        DiffDriveVectorEnv(2, **diffdrive_env.DANI_KWARGS)
    venv = gym.make_vec("DiffDrive-DaNI-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 2 * make_config(**diffdrive_env.DANI_KWARGS).sensor.num_bins + 2)
    venv.close()

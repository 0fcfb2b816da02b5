"""Range sensor against pymunk's own ray queries, noise and dropout; encoders."""

import math

import gymnasium as gym
import numpy as np
import pymunk
import pytest

from diffdrive_env.sim.world import STATIC_CATEGORY


@pytest.mark.parametrize("scene, seed", [("paper", 0), ("clutter", 1), ("clutter", 2)])
def test_batched_cast_equals_pymunk_segment_queries(scene, seed):
    env = gym.make("DiffDrive-v0", scene=scene)
    env.reset(seed=seed)
    world = env.unwrapped.world
    sensor = world.sensor
    only_static = pymunk.ShapeFilter(mask=STATIC_CATEGORY)
    rng = np.random.default_rng(seed)
    checked = 0
    while checked < 100:
        x, y = rng.uniform(-2.9, 2.9, 2)
        th = rng.uniform(-math.pi, math.pi)
        px, py = sensor.origin(x, y, th)
        if world.space.point_query_nearest((px, py), 0.0, only_static) is not None:
            continue  # the sensor itself would sit inside an obstacle
        checked += 1
        ranges = sensor.cast(x, y, th)
        for a, r in zip(sensor.angles, ranges):
            end = (px + 3.0 * math.cos(th + a), py + 3.0 * math.sin(th + a))
            hit = world.space.segment_query_first((px, py), end, 0.0, only_static)
            expected = 3.0 if hit is None else max(hit.alpha * 3.0, 0.02)
            assert r == pytest.approx(expected, abs=1e-9)


def test_sensor_never_sees_the_robot_and_reads_walls_in_empty_room():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", max_range=10.0)
    obs, _ = env.reset(seed=0)  # centre, facing +x
    ranges = obs[:-2] * 10.0
    sensor = env.unwrapped.world.sensor
    expected = []
    for a in sensor.angles:  # from the sensor at (offset, 0) to the walls at +-3
        c, s = math.cos(a), math.sin(a)
        tx = (3.0 - sensor.offset) / c if c > 1e-12 else np.inf
        ty = 3.0 / abs(s) if abs(s) > 1e-12 else np.inf
        expected.append(min(tx, ty))
    np.testing.assert_allclose(ranges, expected, rtol=1e-6)


def test_range_noise_and_dropout():
    env = gym.make("DiffDrive-v0", scene="empty", range_noise_std=0.05, dropout=0.3)
    obs, _ = env.reset(seed=0)
    clean = env.unwrapped.world.sensor.cast(*env.unwrapped.robot.pose) / 3.0
    dropped = obs[:-2] == 1.0
    assert 3 <= dropped.sum() <= 20  # about 30 % of 32
    noise = (obs[:-2] - clean)[~dropped & (clean < 1.0)] * 3.0
    assert 0.02 < noise.std() < 0.1


@pytest.mark.parametrize("std, dropout", [(0.05, 0.3), (0.05, 0.0), (0.0, 0.3), (0.0, 0.0)])
@pytest.mark.parametrize("batch", [1, 5])
def test_the_compiled_noise_is_numpys_arithmetic_on_the_same_draws(std, dropout, batch):
    """The noise and dropout of B sensors, each from its own generator: the draws in the
    generators' order (normals, then uniforms) and numpy's add, clip and drop on them."""
    from diffdrive_env.config import RangeSensorConfig
    from diffdrive_env.sim.sensors import add_noise_many

    cfg = RangeSensorConfig(range_noise_std=std, dropout=dropout, max_range=3.0)
    rng = np.random.default_rng(4)
    dist = rng.uniform(0.0, 3.5, (batch, 32))  # below min_range and beyond max_range too
    rngs = [np.random.default_rng(i) for i in range(batch)]
    got = add_noise_many(dist.copy(), cfg, rngs)
    want = dist.copy()
    for b in range(batch):
        g = np.random.default_rng(b)
        if std > 0:
            want[b] = np.minimum(np.maximum(want[b] + g.normal(0.0, std, 32), cfg.min_range), 3.0)
        if dropout > 0:
            want[b][g.random(32) < dropout] = 3.0
        assert rngs[b].bit_generator.state == g.bit_generator.state  # nothing else drawn
    np.testing.assert_array_equal(got, want)
    assert (got != dist).any() == (std > 0 or dropout > 0)


def test_encoders_quantize_and_count():
    env = gym.make("DiffDrive-v0", scene="empty")
    env.reset(seed=0)
    speeds = []
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([0.5, 0.5]))
        speeds.append(info["wheel_speeds"])
    tick = 2 * math.pi / 400 / 0.05  # one tick per period in rad/s
    ratios = np.array(speeds) / tick
    np.testing.assert_allclose(ratios, np.round(ratios), atol=1e-9)
    robot = env.unwrapped.robot
    assert tuple(info["encoder_ticks"]) == (
        math.floor(robot.angle_l * 400 / (2 * math.pi)),
        math.floor(robot.angle_r * 400 / (2 * math.pi)),
    )
    assert np.mean(speeds[-10:]) == pytest.approx(0.5 * 15.7, abs=tick)


def test_encoder_noise():
    env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", encoder_noise_std=0.2)
    env.reset(seed=0)
    measured = [env.step(np.zeros(2))[4]["wheel_speeds"] for _ in range(200)]
    assert np.std(measured) == pytest.approx(0.2, rel=0.2)


def test_a_full_circle_of_rays_has_no_duplicate():
    env = gym.make("DiffDrive-v0", scene="empty", field_of_view=2 * math.pi, num_rays=8)
    env.reset(seed=0)
    angles = env.unwrapped.world.sensor.angles
    assert len(np.unique(np.round(np.mod(angles, 2 * math.pi), 9))) == 8
    assert np.diff(angles) == pytest.approx(np.full(7, math.pi / 4))


@pytest.mark.parametrize("scene", ["paper", "clutter", "empty"])
def test_the_largest_accepted_robot_fits_every_scene(scene):
    # (on a track of 0.9 m: on the default 0.2 m its corners would outrun the physics step)
    big = dict(chassis_length=1.0, chassis_width=1.0, track_width=0.9)
    env = gym.make("DiffDrive-v0", scene=scene, **big)
    for seed in range(3):
        env.reset(seed=seed)
        env.step(np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match=r"chassis_length must be in \[0.05, 1.0\]"):
        gym.make("DiffDrive-v0", scene=scene, chassis_length=1.5)

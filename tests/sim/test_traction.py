"""The split traction model's friction circle (``native.friction_limits``) and its solver
iterations (``config.solver_iterations``): the rule's promises checked on random inputs, and
in whole drives against the impulses Chipmunk applied."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.config import make_config, solver_iterations
from diffdrive_env.sim.native import STICK_SPEED, friction_limits

H = 0.0125  # [s] the default physics step


def _random_cases(rng: np.random.Generator, count: int):
    for _ in range(count):
        limit = float(10 ** rng.uniform(-2, 4))
        last = rng.uniform(0, 1, 2) * limit / math.sqrt(2)
        # impulses at, under or (after a floor patch lowered the limit) over their limits
        forces = last * rng.choice([1.0, 0.5, 0.0, 1.3], 2)
        slip = rng.normal(0, 1, 2) * 10 ** rng.uniform(-6, 0)
        drive = float(rng.choice([0.0, rng.uniform(0, 2) * limit]))
        yield limit, *slip, *(forces * H), *last, drive


def test_the_box_never_leaves_the_friction_circle():
    rng = np.random.default_rng(0)
    for case in _random_cases(rng, 20000):
        lon, lat = friction_limits(*case, H)
        limit = case[0]
        assert lon >= 0.0 and lat >= 0.0
        assert math.hypot(lon, lat) <= limit * (1 + 1e-12), case


def test_a_sticking_contact_keeps_its_forces_and_the_motors_push_available():
    rng = np.random.default_rng(1)
    for _ in range(5000):
        limit = 10.0
        fa, fb = rng.uniform(0, 1, 2) * limit / math.sqrt(2)
        drive = float(rng.uniform(0, 1.5) * limit)
        slip = rng.normal(0, STICK_SPEED / 10, 2)  # sticking: under the stick speed
        lon, lat = friction_limits(limit, *slip, fa * H, fb * H, limit, limit, drive, H)
        need = min(max(fa, drive), limit)
        assert math.hypot(lon, lat) == pytest.approx(limit, rel=1e-12)  # a corner on the circle
        assert lon - need == pytest.approx(lat - fb, abs=1e-9)  # the same margin both ways
        if need**2 + fb**2 <= limit**2:  # room for both: both held
            assert lon >= need - 1e-9 and lat >= fb - 1e-9
    # no force yet and no push: the square inside the circle
    lon, lat = friction_limits(10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, H)
    assert lon == lat == pytest.approx(10.0 / math.sqrt(2), rel=1e-15)


def test_a_sliding_contact_turns_its_force_to_coulombs_direction():
    # no force yet: Coulomb's direction at once, mu N against the slip (3, -4) mm/s
    lon, lat = friction_limits(10.0, 3e-3, -4e-3, 0.0, 0.0, 0.0, 0.0, 0.0, H)
    assert (lon, lat) == pytest.approx((6.0, 8.0), rel=1e-12)
    # from a force all lengthwise, a slip all sideways turns it about a fifth of the way a step
    # (the slip's unit vector plus four times the force over mu N) and on until it is there
    force = (10.0, 0.0)
    angles = []
    for _ in range(60):
        force = friction_limits(10.0, 1e-6, 2e-3, force[0] * H, force[1] * H, *force, 0.0, H)
        assert math.hypot(*force) == pytest.approx(10.0, rel=1e-12)
        angles.append(math.atan2(force[1], force[0]))
    assert angles[0] == pytest.approx(math.atan2(1.0, 4.0), rel=1e-3)
    assert all(b > a for a, b in zip(angles, angles[1:]))
    assert angles[-1] > math.pi / 2 - 0.01


def test_a_wheel_spinning_up_in_a_corner_is_not_held_there():
    """A robot wedged in a clutter corner (protocol v3's dev episode 10000001): pressed against
    an obstacle, a wheel that spins lengthwise must lose its sideways grip as Coulomb's law
    says, or the robot stays wedged for the rest of the episode."""
    from baselines.scripted import ScriptedAvoider

    env = gym.make("DiffDrive-v0", scene="clutter", max_episode_steps=1000)
    obs, _ = env.reset(seed=10000001)
    controller = ScriptedAvoider()
    poses = []
    for _ in range(1000):
        obs, *_, info = env.step(controller.predict(obs)[0])
        poses.append(info["pose"][:2].copy())
    assert math.dist(poses[300], poses[-1]) > 1.0  # it drove on (wedged, it moved under 1 cm)


@pytest.mark.parametrize(
    "overrides",
    [{"friction": 0.1}, {"friction": 0.6}, {"preset": "realistic", "floor_patches": 4}],
    ids=["mu=0.1", "mu=0.6", "realistic-patches"],
)
def test_no_substep_applies_more_friction_than_mu_n(overrides):
    """Random commands and full spins in clutter, substep by substep: the two constraints'
    impulses together stay inside each tyre's circle (mu N h)."""
    env = gym.make("DiffDrive-v0", scene="clutter", traction_model="split", **overrides)
    env.reset(seed=1)
    world = env.unwrapped.world
    robot, h = world.robot, world.substep_dt
    rng = np.random.default_rng(0)
    worst, slid = 0.0, 0
    for k in range(600):
        a = rng.uniform(-1, 1, 2) if k % 40 < 30 else np.array([1.0, -1.0]) * rng.choice([-1, 1])
        if robot.floor:
            robot.update_traction()
        for _ in range(world.cfg.sim.substeps):
            robot.drive(a[0] * robot.max_wheel_speed, a[1] * robot.max_wheel_speed, h, 1)
            for lon, lat, grip in zip(robot.traction, robot.lateral, robot._state[12:14]):
                used = math.hypot(lon.impulse, lat.impulse) / (grip * h)
                worst = max(worst, used)
                slid += used > 0.999
    assert worst <= 1 + 1e-9
    assert slid > 50  # the drives reached the circle: the bound was tested where it binds


def test_solver_iterations_follow_the_wheels_weight():
    assert solver_iterations(make_config()) == 10  # wheels of 0.2 x the mass at the tyre
    assert solver_iterations(make_config(traction_model="pivot")) == 20
    base = make_config().robot
    heaviest = base.mass * base.wheel_radius**2  # wheel_inertia at 1.0 x the mass
    assert solver_iterations(make_config(wheel_inertia=heaviest)) == 31
    counts = [
        solver_iterations(make_config(wheel_inertia=f * heaviest)) for f in (0.1, 0.3, 0.5, 1.0)
    ]
    assert counts == sorted(counts) and counts[0] == 10
    # smaller actual wheels are heavier at the tyre: more iterations (0.41 x the mass: 16)
    assert solver_iterations(make_config(wheel_radius_error=(-0.3, -0.3))) == 16


def test_an_episodes_drawn_robot_does_not_change_the_solver():
    """A fleet draws each episode's wheel radii; the env's own config sets the iterations, so
    that every episode of an env and every env of a batch solves alike. Wheels just under the
    ratio where 10 iterations become 11: some drawn robots, slightly smaller-wheeled, would
    need 11 on their own."""
    rho = 0.2088  # 2 rho / (1 + 2 rho) = SPLIT_SOLVER_TOLERANCE ** (1 / 10) at about 0.20885
    env = gym.make("DiffDrive-v0", preset="realistic", wheel_inertia=rho * 4.0 * 0.05**2)
    used, own = set(), set()
    for seed in range(12):
        env.reset(seed=seed)
        used.add(env.unwrapped.world.space.iterations)
        own.add(solver_iterations(env.unwrapped.episode_config))
    assert used == {solver_iterations(env.unwrapped.config)} == {10}
    assert own == {10, 11}  # the draws straddle the boundary: the test can tell the two apart

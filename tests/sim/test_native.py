"""The compiled substeps (``diffdrive_env.sim.native``) against the Python loops they replace:
the same bits over whole episodes, single and batched, at the defaults and at the corners."""

from __future__ import annotations

import platform
import sys

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.config import TRACTION_MODELS
from diffdrive_env.sim import native
from tests.env.test_vector import assert_same, held_actions

# Where the compiled loops must run: a silent fall-back to Python there is a defect.
EXPECTED = (sys.platform, platform.machine().lower()) in {
    ("linux", "x86_64"),
    ("linux", "aarch64"),
    ("darwin", "x86_64"),
    ("darwin", "arm64"),
}

# Light wheels with a dead-beat motor, rigid traction, ice, a heavy robot, a pushed-over
# top speed with latency: the corners where a wrong argument or order would show first.
CORNERS = [
    {},
    {"preset": "realistic", "scene": "clutter"},
    {"robot": "pioneer3dx"},
    {"wheel_inertia": 0.0011, "motor_time_constant": 0.001, "friction": float("inf")},
    {"friction": 0.05, "mass": 200.0, "wheel_inertia": 0.055, "motor_max_torque": 100.0},
    {"command_delay": 2, "max_wheel_speed": 30.0, "substeps": 6, "scene": "clutter"},
]


def _rollout(make, actions: np.ndarray, seed: int) -> list:
    env = make()
    records = [env.reset(seed=seed)]
    for a in actions:
        records.append(env.step(a))
    env.close()
    return records


def _assert_same_records(a: list, b: list) -> None:
    assert len(a) == len(b)
    for t, (got, want) in enumerate(zip(a, b)):
        for k, (x, y) in enumerate(zip(got, want)):
            assert_same(x, y, path=f"step {t} item {k}")


@pytest.mark.skipif(not EXPECTED, reason="the compiled loops are for Linux on x86-64 and ARM")
def test_the_compiled_loops_run_here():
    assert native.available()


@pytest.mark.skipif(not native.available(), reason="no compiled loops here")
@pytest.mark.parametrize("model", TRACTION_MODELS)
@pytest.mark.parametrize("overrides", CORNERS, ids=lambda o: ",".join(o) or "default")
def test_the_single_env_steps_the_same_bits_compiled_and_in_python(overrides, model):
    actions = held_actions(np.random.default_rng(3), 600, 1, hold=25)[:, 0]

    def make():
        return gym.make("DiffDrive-v0", traction_model=model, **overrides)

    compiled = _rollout(make, actions, seed=11)
    with native.switched_off():
        python = _rollout(make, actions, seed=11)
    _assert_same_records(compiled, python)
    # The rollouts went where the corners are: into contact and back out.
    assert any(step[4]["collision"] for step in compiled[1:])


@pytest.mark.skipif(not native.available(), reason="no compiled loops here")
@pytest.mark.parametrize("model", TRACTION_MODELS)
@pytest.mark.parametrize("env_id", ["DiffDrive-v0", "DiffDriveNav-v0"])
@pytest.mark.parametrize("n", [1, 6])
def test_the_batched_env_steps_the_same_bits_compiled_and_in_numpy(env_id, n, model):
    """Over autoresets too (episodes of 120 steps): rebuilt rooms get fresh C addresses."""
    actions = held_actions(np.random.default_rng(5), 500, n, hold=30)
    kwargs = {"preset": "realistic", "scene": "clutter"} if env_id == "DiffDrive-v0" else {}
    kwargs["traction_model"] = model

    def make():
        return gym.make_vec(
            env_id, num_envs=n, vectorization_mode="vector_entry_point",
            max_episode_steps=120, **kwargs,
        )  # fmt: skip

    compiled = _rollout(make, actions, seed=2)
    with native.switched_off():
        python = _rollout(make, actions, seed=2)
    _assert_same_records(compiled, python)
    assert sum(step[3].sum() for step in compiled[1:]) >= 4 * n  # truncations: resets between
    assert any(step[4]["collision"].any() for step in compiled[1:])


def test_switched_off_builds_robots_that_run_the_python_loop():
    with native.switched_off():
        assert not native.available()
        env = gym.make("DiffDrive-v0")
        env.reset(seed=0)
        assert env.unwrapped.robot.addresses is None
    env.close()


def test_a_batch_world_whose_rebuild_broke_off_refuses_to_step(monkeypatch):
    """An error in the middle of a reset leaves removed rooms behind; stepping them would drive
    freed Chipmunk bodies. The world refuses until a reset finishes."""
    import diffdrive_env.vector.batch_world as batch_world

    envs = gym.make_vec("DiffDrive-v0", num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)

    def interrupted(scene):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(batch_world, "arena_edges_with", interrupted)
        with pytest.raises(KeyboardInterrupt):
            envs.reset(seed=1)
    with pytest.raises(RuntimeError, match="reset every env before stepping"):
        envs.step(np.zeros((3, 2), np.float32))
    envs.reset(seed=2)
    envs.step(np.zeros((3, 2), np.float32))
    world = envs.unwrapped._world
    with pytest.raises(ValueError, match=r"cmd must have shape \(3, 2\), got \(1, 2\)"):
        world.step(np.zeros((1, 2)))
    envs.close()

"""The batched DiffDriveNav-v0: the navigation task (``NavTask``) shared with the single env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import diffdrive_env  # noqa: F401  (registers the ids)
from baselines.scripted import GoToGoal
from diffdrive_env.envs.core import env_info
from diffdrive_env.vector import DiffDriveNavVectorEnv
from tests.env.test_vector import assert_same


def make_native(num_envs: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(
        "DiffDriveNav-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def make_sync(num_envs: int, mode: AutoresetMode, **kwargs) -> gym.vector.VectorEnv:
    """Gymnasium's SyncVectorEnv of single nav envs, the reference the native env matches."""
    return gym.make_vec(
        "DiffDriveNav-v0",
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **kwargs,
    )


def test_make_vec_is_native_with_the_registered_limit():
    venv = make_native(3)
    assert isinstance(venv.unwrapped, DiffDriveNavVectorEnv)
    assert venv.unwrapped.max_episode_steps == 1500
    assert venv.single_observation_space == gym.make("DiffDriveNav-v0").observation_space


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(),
        dict(scene="paper", preset="realistic"),
        dict(goal_frame="true", preset="ideal", num_goals=3),
        dict(progress_distance="geodesic"),
        dict(odometry_error_model="default", preset="realistic"),
    ],
)
def test_one_env_equals_gym_make_bit_for_bit_over_whole_episodes(kwargs):
    """The navigator drives both; every observation, reward, end and info entry (arrivals and
    goals included) equal, over three episodes with the autoreset between them."""
    venv = make_native(1, **kwargs)
    env = gym.make("DiffDriveNav-v0", **kwargs)
    pilot = GoToGoal()
    vobs, vinfo = venv.reset(seed=11)
    obs, info = env.reset(seed=11)
    np.testing.assert_array_equal(vobs[0], obs)
    assert_same(env_info(vinfo, 0), info, "reset")
    arrivals = episodes = 0
    for t in range(4600):
        action = pilot.predict(obs)[0]
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(action[None])
        obs, rew, term, trunc, info = env.step(action)
        assert (vobs[0] == obs).all() and vobs.dtype == np.float32, t
        assert (vrew[0], vterm[0], vtrunc[0]) == (rew, term, trunc), t
        assert_same(env_info(vinfo, 0), info, f"step {t}")
        arrivals += "arrival" in info
        if term or trunc:  # the batched env resets at its next step: the single one now
            episodes += 1
            if episodes == 3:
                break
            vobs, vrew, vterm, vtrunc, vinfo = venv.step(np.zeros((1, 2)))
            obs, info = env.reset()  # the batched env's next episode: the same generator
            np.testing.assert_array_equal(vobs[0], obs)
            assert_same(env_info(vinfo, 0), info, f"reset at {t}")
            pilot.reset()
    assert episodes == 3 and arrivals >= 5, (episodes, arrivals, t)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_autoreset_as_sync_vector_env(mode):
    """Episode ends, final observations and infos as SyncVectorEnv of single nav envs: one env
    bit for bit, three to rounding (env i > 0 computes in its room's frame)."""
    for num_envs, exact in ((1, True), (3, False)):
        kwargs = dict(num_goals=2, arrival_tolerance=0.5, max_episode_steps=120)
        native = make_native(num_envs, autoreset_mode=mode, **kwargs)
        sync = make_sync(num_envs, mode, **kwargs)
        pilot_n, pilot_s = GoToGoal(), GoToGoal()
        on, info_n = native.reset(seed=3)
        os_, info_s = sync.reset(seed=3)
        assert_same(info_n, info_s, "reset", exact, atol=1e-6)
        ends = arrivals = 0
        for t in range(400):
            step_n = native.step(pilot_n.predict(on)[0])
            step_s = sync.step(pilot_s.predict(os_)[0])
            for k in range(4):
                assert_same(step_n[k], step_s[k], f"{num_envs} envs, {t}[{k}]", exact, 1e-6)
            assert_same(step_n[4], step_s[4], f"{num_envs} envs, info {t}", exact, 1e-6)
            on, os_ = step_n[0], step_s[0]
            ends += int(step_s[2].sum() + step_s[3].sum())
            arrivals += int(step_s[4].get("_arrival", np.zeros(1, bool)).sum())
        assert ends >= 2 * num_envs and arrivals >= num_envs


@pytest.mark.parametrize("num_envs", [1, 3])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_an_episode_ended_by_its_last_arrival_leaves_no_arrival_in_the_reset_info(mode, num_envs):
    """Episodes that end with their last goal reached: with the same-step autoreset the
    arrival goes into ``final_info`` and is gone from the step's info (its row is the reset's,
    zeroed and masked out where another env keeps the key), in the same keys, masks and
    values as SyncVectorEnv; one env bit for bit, three to rounding (their rooms' frames)."""
    kwargs = dict(scene="empty", num_goals=1, arrival_tolerance=2.0, success_radius=2.0)
    native = make_native(num_envs, autoreset_mode=mode, **kwargs)
    sync = make_sync(num_envs, mode, **kwargs)
    native.reset(seed=1)
    sync.reset(seed=1)
    ends = 0
    actions = np.full((num_envs, 2), 0.5)
    actions[1:, 0] = 0.45  # the others arrive at other steps
    for t in range(130):
        step_n, step_s = native.step(actions), sync.step(actions)
        assert_same(step_n[4], step_s[4], f"info {t}", num_envs == 1, atol=1e-6)
        ends += int(step_s[2].sum())
        if step_s[2].all() and mode == AutoresetMode.SAME_STEP:
            assert "arrival" not in step_n[4] and "arrival" in step_n[4]["final_info"]
    assert ends >= num_envs + 1


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(),
        dict(goal_frame="true", num_goals=3, drift_penalty=5.0, preset="realistic"),
        dict(odometry_error_model="default", preset="realistic", scene="paper"),
        dict(terminate_on_collision=True, time_penalty=0.0, hit_reward=3.0),
    ],
)
def test_the_compiled_step_is_the_python_one(kwargs):
    """NavTask's compiled step (straight-line progress) against its Python loop, the one the
    geodesic progress runs: the same bits over episodes with arrivals, ends and autoresets."""
    import numba

    from deduction import pyhypot

    if numba.config.DISABLE_JIT or not pyhypot.matches_python():
        pytest.skip("the compiled step does not run here (no JIT, or another hypot)")
    runs = []
    for compiled in (True, False):
        venv = make_native(3, max_episode_steps=400, **kwargs)
        assert venv.unwrapped.task._compiled
        venv.unwrapped.task._compiled = compiled
        pilot = GoToGoal()
        obs, info = venv.reset(seed=[3, 4, 5])
        rng = np.random.default_rng(2)
        rows = [(obs, info)]
        for _ in range(900):
            action = np.clip(pilot.predict(obs)[0] + rng.uniform(-0.3, 0.3, (3, 2)), -1, 1)
            obs, *out, info = venv.step(action)
            rows.append((obs, *out, info))
        runs.append(rows)
    arrivals = ends = 0
    for t, (a, b) in enumerate(zip(*runs)):
        for x, y in zip(a[:-1], b[:-1]):
            np.testing.assert_array_equal(x, y, err_msg=f"step {t}")
        for i in range(3):
            assert_same(env_info(a[-1], i), env_info(b[-1], i), f"info {t}, env {i}")
        arrivals += int(a[-1].get("_arrival", np.zeros(3, bool)).sum())
        ends += int(np.sum(a[2] | a[3])) if len(a) == 5 else 0
    assert arrivals >= 6 and ends >= 3, (arrivals, ends)


def test_an_env_does_not_depend_on_the_others():
    """Env 1's rollout bit for bit whatever the others do (seeds, actions, arrivals, resets)."""
    pilot = GoToGoal()
    runs = []
    for seeds, noise in (([5, 6, 7], 0.0), ([50, 6, 70], 0.6)):
        venv = make_native(3, num_goals=3)
        obs, _ = venv.reset(seed=seeds)
        rng = np.random.default_rng(1)
        rows = []
        for _ in range(600):
            action = pilot.predict(obs)[0]
            action[[0, 2]] += rng.uniform(-noise, noise, (2, 2))
            obs, reward, term, trunc, info = venv.step(np.clip(action, -1, 1))
            rows.append((obs[1].copy(), reward[1], term[1], trunc[1], env_info(info, 1)))
        runs.append(rows)
    arrivals = 0
    for t, (a, b) in enumerate(zip(*runs)):
        np.testing.assert_array_equal(a[0], b[0], err_msg=f"obs {t}")
        assert a[1:4] == b[1:4], t
        assert_same(a[4], b[4], f"info {t}")
        arrivals += "arrival" in a[4]
    assert arrivals >= 2


def test_info_masks_mark_the_envs_that_arrived():
    venv = make_native(4, num_goals=2, arrival_tolerance=0.6)
    pilot = GoToGoal()
    obs, info = venv.reset(seed=0)
    assert info["_goals"].all() and info["goals"].shape == (4, 2, 2)
    seen = 0
    for _ in range(400):
        obs, _, term, trunc, info = venv.step(pilot.predict(obs)[0])
        if "arrival" in info:
            rows = np.flatnonzero(info["_arrival"])
            assert (info["arrival"]["goal"][rows] == info["goal_index"][rows] - 1).all() or (
                term[rows].any()
            )
            seen += len(rows)
    assert seen >= 4

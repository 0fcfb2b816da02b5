"""stable-baselines3 on the batched env (baselines.sb3_vec)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

NEEDS_TRAIN = 'needs stable-baselines3 (the train extra): pip install -e ".[train]"'
sb3 = pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from baselines.sb3_vec import VectorEnvAdapter, make_sb3_vec_env  # noqa: E402


def _dummy(num_envs: int, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("DiffDrive-v0", **kwargs) for _ in range(num_envs)])


def test_vec_env_semantics_equal_dummy_vec_env_of_single_envs():
    """Same-step resets, terminal observations and TimeLimit.truncated exactly as SB3's
    DummyVecEnv of single envs gives them (one env: bit for bit)."""
    kwargs = dict(scene="clutter", max_episode_steps=30, terminate_on_collision=True)
    native, dummy = make_sb3_vec_env(1, **kwargs), _dummy(1, **kwargs)
    native.seed(11)
    dummy.seed(11)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(200):
        action = np.full((1, 2), 0.9) if t % 50 < 25 else rng.uniform(-1, 1, (1, 2))
        action = action.astype(np.float32)
        obs_n, rew_n, done_n, info_n = native.step(action)
        obs_d, rew_d, done_d, info_d = dummy.step(action)
        np.testing.assert_array_equal(obs_n, obs_d)
        np.testing.assert_array_equal(rew_n, rew_d)
        np.testing.assert_array_equal(done_n, done_d)
        if done_d[0]:
            np.testing.assert_array_equal(
                info_n[0]["terminal_observation"], info_d[0]["terminal_observation"]
            )
            assert info_n[0]["TimeLimit.truncated"] == info_d[0]["TimeLimit.truncated"]
            ends["truncated" if info_d[0]["TimeLimit.truncated"] else "terminated"] += 1
        else:
            assert "terminal_observation" not in info_n[0]
    assert ends["terminated"] > 0 and ends["truncated"] > 0  # both kinds of end were compared


def test_nav_equals_dummy_vec_env_of_single_nav_envs():
    """The batched DiffDriveNav-v0 through the adapter: observations, rewards, dones and the
    terminal observations of DummyVecEnv of single nav envs, bit for bit, arrivals included."""
    from baselines.scripted import GoToGoal

    kwargs = dict(num_goals=2, arrival_tolerance=0.5, max_episode_steps=200)
    native = make_sb3_vec_env(1, env_id="DiffDriveNav-v0", **kwargs)
    dummy = DummyVecEnv([lambda: gym.make("DiffDriveNav-v0", **kwargs)])
    native.seed(3)
    dummy.seed(3)
    obs_n, obs_d = native.reset(), dummy.reset()
    np.testing.assert_array_equal(obs_n, obs_d)
    pilot, ends, arrivals = GoToGoal(), 0, 0
    for _ in range(500):
        action = pilot.predict(obs_d)[0].astype(np.float32)
        obs_n, rew_n, done_n, info_n = native.step(action)
        obs_d, rew_d, done_d, info_d = dummy.step(action)
        np.testing.assert_array_equal(obs_n, obs_d)
        np.testing.assert_array_equal(rew_n, rew_d)
        np.testing.assert_array_equal(done_n, done_d)
        arrivals += "arrival" in info_d[0]
        if done_d[0]:
            ends += 1
            np.testing.assert_array_equal(
                info_n[0]["terminal_observation"], info_d[0]["terminal_observation"]
            )
    assert ends >= 2 and arrivals >= 2


def test_groups_concatenate_and_seed_like_sb3():
    venv = make_sb3_vec_env({"clutter": 3, "paper": 2})
    assert venv.num_envs == 5 and venv.observation_space.shape == (34,)
    venv.seed(7)  # env i gets 7 + i, across the groups
    obs = venv.reset()
    assert obs.shape == (5, 34)
    single = gym.make("DiffDrive-v0", scene="paper")
    np.testing.assert_array_equal(obs[4], single.reset(seed=11)[0])
    obs, rew, done, infos = venv.step(np.zeros((5, 2), np.float32))
    assert obs.shape == (5, 34) and rew.dtype == np.float32 and len(infos) == 5
    assert venv.get_attr("scene_name", [0, 4]) == ["clutter", "paper"]


def test_refuses_vector_envs_that_do_not_reset_in_the_same_step():
    venv = gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="SAME_STEP"):
        VectorEnvAdapter(venv)
    with pytest.raises(ValueError, match="gymnasium.vector.VectorEnv"):
        VectorEnvAdapter([gym.make("DiffDrive-v0")])


@pytest.mark.slow
def test_ppo_learns_on_the_batched_env():
    """PPO through the adapter, 20k steps: the mean episode return rises (measured: from -21
    to +2 in 24k steps) and the value function comes to explain the returns."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(
        make_sb3_vec_env({"clutter": 12, "paper": 4}, max_episode_steps=200, random_start=True)
    )
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, seed=0, device="cpu")
    log = []

    class Record(BaseCallback):
        def _on_rollout_end(self) -> None:
            episodes = self.model.ep_info_buffer
            if episodes:
                explained = self.model.logger.name_to_value.get("train/explained_variance")
                log.append((np.mean([e["r"] for e in episodes]), explained))

        def _on_step(self) -> bool:
            return True

    model.learn(total_timesteps=2048 * 10, callback=Record())
    first, last = log[0][0], log[-1][0]
    assert last > first + 5, log
    assert max(e for _, e in log[-3:] if e is not None) > 0.3, log


def test_options_images_and_clear_errors():
    venv = make_sb3_vec_env(2, scene="empty", render_mode="rgb_array")
    venv.set_options({"start_pose": [1.0, -1.0, 0.5]})
    venv.reset()
    np.testing.assert_allclose(venv.vector_envs[0].unwrapped._poses[:, :2], [[1, -1]] * 2)
    frames = venv.get_images()
    assert len(frames) == 2 and frames[0].ndim == 3
    with pytest.raises(ValueError, match="not both"):
        make_sb3_vec_env({"clutter": 2}, scene="paper")
    assert venv.env_method("scene", 0, indices=[0, 1])[0] is venv.env_method("scene", 0)[1]


def _assert_same_info(a, b, path=""):
    assert set(a) == set(b), (path, sorted(a), sorted(b))
    for key in a:
        if isinstance(a[key], dict):
            _assert_same_info(a[key], b[key], f"{path}.{key}")
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{path}.{key}")
            assert type(a[key]) is type(b[key]) or isinstance(a[key], np.ndarray), (path, key)


def test_infos_and_reset_infos_equal_dummy_vec_env_of_single_envs():
    """At an episode end ``infos[i]`` is the single env's last info plus SB3's keys, and
    ``reset_infos[i]`` the single env's reset info, both exactly as DummyVecEnv gives them."""
    kwargs = dict(scene="clutter", preset="realistic", max_episode_steps=25)
    native, dummy = make_sb3_vec_env(1, **kwargs), _dummy(1, **kwargs)
    assert native.reset_infos == dummy.reset_infos == [{}]
    native.seed(5)
    dummy.seed(5)
    native.reset(), dummy.reset()
    _assert_same_info(native.reset_infos[0], dummy.reset_infos[0])
    assert "robot" in native.reset_infos[0]  # the drawn robot of the episode, as at reset
    ends = 0
    for t in range(60):
        action = np.full((1, 2), 0.8 if t % 20 < 12 else -0.3, np.float32)
        *_, done_n, info_n = native.step(action)
        *_, done_d, info_d = dummy.step(action)
        if done_d[0]:
            ends += 1
            _assert_same_info(info_n[0], info_d[0], f"step {t}")
            _assert_same_info(native.reset_infos[0], dummy.reset_infos[0], f"reset {t}")
        else:
            assert info_n[0] == {}
    assert ends == 2


def _scalar_keys(env_id: str, wrapper=None) -> list[str]:
    """The info keys of ``env_id`` whose values are Python scalars (what Monitor can log)."""
    env = gym.make(env_id, scene="empty")
    env = wrapper(env) if wrapper else env
    env.reset(seed=0)
    info = env.step(np.zeros(2))[-1]
    return sorted(k for k, v in info.items() if isinstance(v, (bool, int, float)))


def test_vec_monitor_logs_every_scalar_info_key():
    """``VecMonitor(info_keywords=...)`` with every scalar key of the env and of the
    DeadReckoning wrapper (``drift_m``): the values of the episode's last step, as
    DummyVecEnv + VecMonitor log them for single envs (``drift_m`` to an ulp, see
    DeadReckoningVector)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from deduction import DeadReckoning, DeadReckoningVector

    keys = _scalar_keys("DiffDrive-v0", DeadReckoning)
    assert {"collision", "drift_m", "t", "dt"} <= set(keys), keys
    kwargs = dict(scene="clutter", max_episode_steps=15, num_envs=2)
    batched = gym.make_vec(
        "DiffDrive-v0",
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        **kwargs,
    )
    native = VecMonitor(VectorEnvAdapter(DeadReckoningVector(batched)), info_keywords=keys)
    dummy = VecMonitor(
        DummyVecEnv(
            [lambda: DeadReckoning(gym.make("DiffDrive-v0", scene="clutter", max_episode_steps=15))]
            * 2
        ),
        info_keywords=keys,
    )
    native.seed(3)
    dummy.seed(3)
    native.reset(), dummy.reset()
    logged = 0
    for t in range(30):
        action = np.array([[0.9, 0.7], [-0.4, 0.8]], np.float32) * (1 if t % 9 < 6 else -1)
        *_, done, info_n = native.step(action)
        *_, _, info_d = dummy.step(action)
        for i in np.flatnonzero(done):
            ep_n, ep_d = info_n[i]["episode"], info_d[i]["episode"]
            for key in keys:
                np.testing.assert_allclose(ep_n[key], ep_d[key], rtol=1e-12, err_msg=key)
                assert type(ep_n[key]) is type(ep_d[key]), key
            logged += 1
    assert logged == 4


def test_set_attr_sets_every_env_or_says_why_not():
    """SB3's set_attr/get_attr contract (test_vecenv_custom_calls): user names per env;
    the batched env's settable attributes for all its envs; the others refused with why."""
    venv = make_sb3_vec_env({"clutter": 2, "paper": 1}, max_episode_steps=50)
    venv.set_attr("max_episode_steps", 3)
    assert venv.get_attr("max_episode_steps") == [3, 3, 3]
    venv.reset()
    *_, done, _ = venv.step(np.zeros((3, 2), np.float32))
    *_, done, infos = venv.step(np.zeros((3, 2), np.float32))
    assert not done.any()
    *_, done, infos = venv.step(np.zeros((3, 2), np.float32))
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)  # took effect
    venv.set_attr("max_episode_steps", 9, indices=[2])  # the whole "paper" batched env
    assert venv.get_attr("max_episode_steps") == [3, 3, 9]
    with pytest.raises(AttributeError, match=r"shared by envs 0\.\.1 .* not only \[1\]"):
        venv.set_attr("max_episode_steps", 5, indices=[1, 2])
    assert venv.get_attr("max_episode_steps") == [3, 3, 9]  # nothing set
    for name in ("num_envs", "config", "scene_name", "action_space"):
        with pytest.raises(AttributeError, match=f"'{name}' is an attribute of the batched env"):
            venv.set_attr(name, None)
    with pytest.raises(ValueError, match="max_episode_steps must be an int >= 1, got True"):
        venv.set_attr("max_episode_steps", True)
    venv.set_attr("random_start", True)
    assert venv.vector_envs[0].unwrapped.random_start and venv.vector_envs[1].unwrapped.random_start


def test_a_non_finite_action_in_a_later_group_steps_no_group_and_names_the_callers_row():
    """Each group checked its own rows in its step, after the groups before it had stepped,
    and named the row within the group (rows [1] for the caller's row 3)."""

    def fresh():
        venv = make_sb3_vec_env({"empty": 2, "paper": 2})
        venv.seed(0)
        venv.reset()
        return venv

    bad = np.ones((4, 2))
    bad[3] = np.nan
    refused = fresh()
    with pytest.raises(ValueError, match=r"rows \[3\] are not .*no env was stepped"):
        refused.step(bad)
    untouched = fresh()
    for venv in (refused, untouched):
        venv.step_async(np.full((4, 2), 0.5))
    np.testing.assert_array_equal(refused.step_wait()[0], untouched.step_wait()[0])


def test_a_start_pose_refused_by_a_later_group_says_which_envs_were_reset():
    """Where a start pose is free in one group's room and in a wall of the next group's, the
    refusal comes from that group's reset, after the groups before it: it says so."""
    venv = make_sb3_vec_env({"empty": 1, "paper": 1})
    venv.seed(0)
    venv.reset()
    venv.set_options({"start_pose": [-2.5, -0.5, 0.0]})  # free in empty, a wall in paper
    with pytest.raises(ValueError, match=r"envs 1..1: start_pose .* envs 0..0 were reset"):
        venv.reset()

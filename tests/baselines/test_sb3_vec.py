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

"""stable-baselines3's VecEnv tests, ported onto the SB3 adapter of the native batched envs.

Each test names the upstream test it follows (stable-baselines3 ``tests/`` at commit e05d2db,
2.9.0a4; run against the installed SB3 2.9.2). Upstream runs toy envs through DummyVecEnv and
SubprocVecEnv; here ``baselines.sb3_vec.make_sb3_vec_env`` (two batched envs, so that indices
cross a batch boundary) plays the VecEnv, with DummyVecEnv of single envs as the reference.

Not ported, as about SB3's own machinery rather than a VecEnv's contract: test_vecenv_func_checker,
test_subproc_start_method, test_vec_seeding's start methods, test_framestack_vecenv,
test_video_recorder, the dict/tuple/discrete space tests (our spaces are fixed Boxes),
test_runningmeanstd/test_combining_stats and the HER/off-policy VecNormalize tests.
"""

from __future__ import annotations

import csv
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

NEEDS_TRAIN = 'needs stable-baselines3 (the train extra): pip install -e ".[train]"'
pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)

from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecCheckNan,
    VecMonitor,
    VecNormalize,
    sync_envs_normalization,
)

from baselines.sb3_vec import make_sb3_vec_env  # noqa: E402
from tests.conformance.common import BATCHED_IDS  # noqa: E402

N_ENVS = 3
ids = pytest.mark.parametrize("env_id", BATCHED_IDS)


def _venv(env_id: str, **kwargs):
    """Three envs in two batched envs (2 + 1), as SB3's tests use N_ENVS = 3."""
    kwargs.setdefault("max_episode_steps", 30)
    return make_sb3_vec_env({"empty": 2, "paper": 1}, env_id=env_id, **kwargs)


@ids
@pytest.mark.parametrize("wrapper", [None, VecNormalize])
def test_vecenv_custom_calls(env_id, wrapper):
    """tests/test_vec_envs.py::test_vecenv_custom_calls: seed, render (explicit and implicit
    mode, a warning for another), has_attr/set_attr/get_attr for all envs and per index,
    env_method on all envs and on a subset, set_options used once at the next reset. (The
    set_wrapper_attr part needs per-env Gymnasium wrappers, which a batched env has none of.)"""
    vec_env = _venv(env_id, render_mode="rgb_array")
    vec_env = wrapper(vec_env) if wrapper else vec_env
    vec_env.seed(0)
    vec_env.reset()
    explicit = vec_env.render(mode="rgb_array")
    implicit = vec_env.render()
    assert explicit.ndim == 3 and np.array_equal(implicit, explicit)
    with pytest.warns(UserWarning):
        vec_env.render(mode="something_else")

    assert not vec_env.has_attr("dummy")
    vec_env.set_attr("dummy", 12)
    assert vec_env.get_attr("dummy") == [12] * N_ENVS
    results = [vec_env.set_attr("dummy1", i, indices=i) for i in range(N_ENVS)]
    assert vec_env.has_attr("dummy1") and results == [None] * N_ENVS
    assert vec_env.get_attr("dummy1") == list(range(N_ENVS))
    assert vec_env.set_attr("dummy1", 42, indices=None) is None
    assert vec_env.get_attr("dummy1") == [42] * N_ENVS
    assert vec_env.get_attr("dummy1", indices=[0, 2]) == [42, 42]

    scenes = vec_env.env_method("scene", 0)  # the batched env's method, once per batched env
    assert len(scenes) == N_ENVS and scenes[0] is scenes[1] and scenes[2] is not scenes[0]
    subset = vec_env.env_method("scene", 0, indices=[0, 2])
    assert len(subset) == 2 and subset[0] is scenes[0] and subset[1] is scenes[2]

    start = [1.0, -1.0, 0.5]
    vec_env.set_options({"start_pose": start})
    venv = vec_env.venv if wrapper else vec_env
    assert venv.reset_infos[0]["pose"].tolist() != start
    vec_env.reset()
    for i in range(N_ENVS):  # options only at the next reset, as DummyVecEnv uses them
        np.testing.assert_allclose(venv.reset_infos[i]["pose"], start, atol=1e-12)
    vec_env.reset()
    assert venv.reset_infos[0]["pose"].tolist() != start
    vec_env.close()


@ids
@pytest.mark.parametrize("wrapper", [None, VecNormalize])
def test_vecenv_terminal_obs(env_id, wrapper):
    """tests/test_vec_envs.py::test_vecenv_terminal_obs: ``terminal_observation`` in the info
    of exactly the done envs, at the step their episodes end (5, 6, 7 steps upstream; here
    envs end at 5 and, restarted by set_attr, the third at 7). Upstream's StepEnv counts, so
    it can check obs order; here the terminal observation is what a DummyVecEnv of single
    envs gives, and without VecNormalize the returned obs is the reset's."""
    vec_env = _venv(env_id, max_episode_steps=5)
    vec_env.set_attr("max_episode_steps", 7, indices=[2])
    vec_env = wrapper(vec_env) if wrapper else vec_env
    dummy = DummyVecEnv(
        [
            lambda s=s, n=n: gym.make(env_id, scene=s, max_episode_steps=n)
            for s, n in (("empty", 5), ("empty", 5), ("paper", 7))
        ]
    )
    vec_env.seed(3)
    dummy.seed(3)
    vec_env.reset()
    dummy.reset()
    for step in range(1, 8):
        action = np.full((N_ENVS, 2), 0.4, np.float32)
        obs, _, done, infos = vec_env.step(action)
        obs_d, _, done_d, infos_d = dummy.step(action)
        np.testing.assert_array_equal(done, done_d)
        np.testing.assert_array_equal(done, [step == 5, step == 5, step == 7])
        for i in range(N_ENVS):
            assert ("terminal_observation" in infos[i]) == bool(done[i])
            if done[i]:
                raw = infos_d[i]["terminal_observation"]
                if wrapper:  # VecNormalize normalises the terminal observation too
                    raw = vec_env.normalize_obs(raw)
                np.testing.assert_allclose(infos[i]["terminal_observation"], raw, atol=1e-6)
                if not wrapper:
                    np.testing.assert_array_equal(obs[i], obs_d[i])
    vec_env.close()


@ids
def test_vec_deterministic(env_id):
    """tests/test_vec_envs.py::test_vec_deterministic: the same seed, the same observations
    (with and without VecNormalize, which must pass seed() on), and the same steps."""
    vec_env = _venv(env_id)
    vec_env.seed(3)
    obs = vec_env.reset()
    vec_env.seed(3)
    np.testing.assert_array_equal(vec_env.reset(), obs)
    norm = VecNormalize(vec_env)
    norm.seed(3)
    obs = vec_env.reset()
    norm.seed(3)
    np.testing.assert_array_equal(vec_env.reset(), obs)
    a, b = _venv(env_id), _venv(env_id)
    a.seed(0)
    b.seed(0)
    np.testing.assert_array_equal(a.reset(), b.reset())
    actions = np.random.default_rng(0).uniform(-1, 1, (N_ENVS, 2)).astype(np.float32)
    np.testing.assert_array_equal(a.step(actions)[0], b.step(actions)[0])


@ids
def test_vec_seeding(env_id):
    """tests/test_vec_envs.py::test_vec_seeding: seed() without an argument still gives each
    env its own randomness (here: their sensor noise differs in the same empty room)."""
    vec_env = make_sb3_vec_env(3, env_id=env_id, scene="empty")
    vec_env.seed()
    obs = vec_env.reset()
    assert not np.allclose(obs[0], obs[1]) and not np.allclose(obs[1], obs[2])


@ids
def test_vec_monitor(env_id, tmp_path):
    """tests/test_vec_monitor.py::test_vec_monitor: episode return and length as summed here;
    the monitor file's header and columns."""
    path = tmp_path / "run.monitor.csv"
    monitor = VecMonitor(_venv(env_id, max_episode_steps=12), str(path))
    monitor.seed(0)
    monitor.reset()
    ep_len, ep_reward, ends = np.zeros(N_ENVS, int), np.zeros(N_ENVS, np.float32), 0
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, rewards, dones, infos = monitor.step(rng.uniform(-1, 1, (N_ENVS, 2)))
        ep_len += 1
        ep_reward += rewards
        for i in np.flatnonzero(dones):
            assert infos[i]["episode"]["r"] == pytest.approx(float(ep_reward[i]), abs=1e-5)
            assert infos[i]["episode"]["l"] == ep_len[i] == 12
            ep_len[i], ep_reward[i], ends = 0, 0.0, ends + 1
    monitor.close()
    assert ends == 2 * N_ENVS
    with open(path) as f:
        first = f.readline()
        assert first.startswith("#") and set(json.loads(first[1:])) == {"t_start", "env_id"}
        rows = list(csv.DictReader(f))
    assert set(rows[0]) == {"r", "l", "t"} and len(rows) == 2 * N_ENVS


@ids
def test_vec_monitor_info_keywords(env_id, tmp_path):
    """tests/test_vec_monitor.py::test_vec_monitor_info_keywords, with every scalar info key
    the env documents (``collision``, ``t``, ``dt``; ``drift_m`` under DeadReckoningVector,
    in test_sb3_vec.py): in each episode's info and as columns of the monitor file."""
    path = tmp_path / "kw.monitor.csv"
    keys = ("collision", "t", "dt")
    monitor = VecMonitor(_venv(env_id, max_episode_steps=6), str(path), info_keywords=keys)
    monitor.reset()
    for _ in range(6):
        _, _, dones, infos = monitor.step(np.full((N_ENVS, 2), 0.5, np.float32))
    assert dones.all()
    for info in infos:
        assert info["episode"]["t"] >= 0 and info["episode"]["l"] == 6
        assert info["episode"]["collision"] is False
        assert info["episode"]["dt"] == 0.05 and info["t"] == pytest.approx(0.3)
    monitor.close()
    with open(path) as f:
        f.readline()
        rows = list(csv.reader(f))
    assert rows[0] == ["r", "l", "t", *keys] and len(rows) == 1 + N_ENVS
    assert all(row[3] == "False" and float(row[5]) == 0.05 for row in rows[1:])


@ids
def test_vec_env_normalize(env_id, tmp_path):
    """tests/test_vec_normalize.py::test_vec_env and ::test_obs_rms_vec_normalize: clipped
    normalised observations and rewards; the running mean equals the mean of the raw
    observations seen (an independent running sum here); save/load keeps the statistics."""
    venv = _venv(env_id)
    norm = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=0.5, clip_reward=5.0)
    norm.seed(1)
    norm.reset()
    raw = [norm.get_original_obs()]
    rng = np.random.default_rng(1)
    for _ in range(40):
        obs, reward, _, _ = norm.step(rng.uniform(-1, 1, (N_ENVS, 2)).astype(np.float32))
        raw.append(norm.get_original_obs())
        assert np.abs(obs).max() <= 0.5 and np.abs(reward).max() <= 5.0
    seen = np.concatenate(raw).astype(np.float64)
    # RunningMeanStd starts from one pseudo-count at mean 0 (epsilon=1e-4)
    expected = seen.sum(axis=0) / (len(seen) + 1e-4)
    # to the rounding of RunningMeanStd's batch-by-batch (Chan) update, 41 batches of float32
    # observations: float32's precision of the magnitudes summed (a column of both signs can
    # average near 0, where a tolerance relative to the mean alone fails on rounding)
    scale = np.abs(seen).max(axis=0)
    assert np.all(np.abs(norm.obs_rms.mean - expected) <= 1e-7 * (scale + np.abs(expected)))
    norm.save(tmp_path / "vec_normalize.pkl")
    loaded = VecNormalize.load(tmp_path / "vec_normalize.pkl", venv=_venv(env_id))
    np.testing.assert_array_equal(loaded.obs_rms.mean, norm.obs_rms.mean)
    np.testing.assert_array_equal(loaded.ret_rms.var, norm.ret_rms.var)


@ids
def test_sync_vec_normalize(env_id):
    """tests/test_vec_normalize.py::test_sync_vec_normalize: original rewards and
    observations recovered by unnormalize_*; an eval env differs until synced, then agrees."""
    env = VecNormalize(_venv(env_id), clip_obs=100.0, clip_reward=100.0)
    eval_env = VecNormalize(_venv(env_id), training=False, clip_obs=100.0, clip_reward=100.0)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        _, latest, _, _ = env.step(rng.uniform(-1, 1, (N_ENVS, 2)).astype(np.float32))
    np.testing.assert_allclose(
        env.get_original_reward(), env.unnormalize_reward(latest), rtol=1e-5, atol=1e-6
    )
    obs = env.reset()
    original = env.get_original_obs()
    np.testing.assert_allclose(original, env.unnormalize_obs(obs), rtol=1e-5, atol=1e-6)
    assert not np.allclose(obs, eval_env.normalize_obs(original))
    sync_envs_normalization(env, eval_env)
    np.testing.assert_allclose(obs, eval_env.normalize_obs(original), rtol=1e-6, atol=1e-6)


@ids
def test_check_nan(env_id):
    """tests/test_vec_check_nan.py::test_check_nan: VecCheckNan(raise_exception=True) lets
    finite actions through and refuses NaN and inf (upstream's env also returns NaN/inf
    observations; ours never does: a rollout of extreme actions stays finite)."""
    env = VecCheckNan(_venv(env_id), raise_exception=True)
    env.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for value in (1.0, -1.0, 5.0, 0.0):
            obs, reward, _, _ = env.step(np.full((N_ENVS, 2), value, np.float32))
            assert np.isfinite(obs).all() and np.isfinite(reward).all()
    for bad in (np.nan, np.inf, -np.inf):
        action = np.zeros((N_ENVS, 2), np.float32)
        action[1, 0] = bad
        with pytest.raises(ValueError):
            env.step(action)
    env.reset()

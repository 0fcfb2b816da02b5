"""The trainer's periodic evaluation (baselines.train_eval): the same episodes every time, each
the episode gym.make runs from its seed."""

import gymnasium as gym
import numpy as np
import pytest

from baselines import train_common
from baselines.ppo import NumpyPolicy
from baselines.train_eval import (
    MAX_EVAL_EPISODES,
    EvalGroup,
    FixedEpisodes,
    evaluation_groups,
)


def test_episodes_spread_over_scenes_and_robots_each_with_its_own_seed():
    groups = evaluation_groups(("default", "realistic"), 12, seed=3)
    first = train_common.training_seed(3, train_common.EVAL_OFFSET)
    assert groups == [
        EvalGroup("clutter", "default", 3, first),
        EvalGroup("paper", "default", 3, first + 3),
        EvalGroup("clutter", "realistic", 3, first + 6),
        EvalGroup("paper", "realistic", 3, first + 9),
    ]
    assert [g.episodes for g in evaluation_groups(("default",), 11, 0)] == [6, 5]
    uneven = evaluation_groups(("default", "realistic"), 2, 0)  # groups without episodes go
    assert [(g.scene, g.preset, g.episodes) for g in uneven] == [
        ("clutter", "default", 1),
        ("paper", "default", 1),
    ]
    last = evaluation_groups(("default",), MAX_EVAL_EPISODES, 0)[-1]
    assert last.first_seed + last.episodes <= train_common.WARM_START_OFFSET  # below its seeds
    for bad in (0, MAX_EVAL_EPISODES + 1):
        with pytest.raises(ValueError, match="eval_episodes must be in"):
            evaluation_groups(("default",), bad, 0)


@pytest.mark.parametrize(
    "env_id, policy",
    [("DiffDrive-v0", NumpyPolicy.load), ("DiffDriveNav-v0", NumpyPolicy.load_nav)],
)
def test_each_episode_is_the_single_envs_from_its_seed_and_every_run_repeats_them(env_id, policy):
    """Episode k of a group: gym.make's episode from the group's first seed + k (return,
    length, and goals hit for nav), all episodes stepped together, however long each lasts;
    a second run drives the same episodes again."""
    actor = policy()
    groups = [EvalGroup("clutter", "realistic", 2, 4321), EvalGroup("clutter", "default", 1, 77)]
    episodes = FixedEpisodes(env_id, groups)
    result = episodes.run(lambda obs: actor.predict(obs)[0])
    expected = []
    for g in groups:
        env = gym.make(env_id, scene=g.scene, preset=g.preset)
        for k in range(g.episodes):
            obs, _ = env.reset(seed=g.first_seed + k)
            total, steps, done = 0.0, 0, False
            while not done:
                obs, reward, terminated, truncated, info = env.step(actor.predict(obs)[0])
                total, steps, done = total + reward, steps + 1, terminated or truncated
            expected.append((total, steps, info.get("goals_hit")))
    # A group of one is gym.make bit for bit: sums of the same rewards, one in numpy (E,) rows
    # and one in Python floats, equal to 1e-9. In a group of more, each episode is the same
    # physics in a shifted room with a spatial hash ordering its contacts
    # (docs/environments/batched.md), which drifts apart in contact: the same return to 0.1 %
    # (another seed's episode differs by far more).
    exact = [g.episodes == 1 for g in groups for _ in range(g.episodes)]
    want = np.array([e[0] for e in expected])
    np.testing.assert_allclose(result.returns[exact], want[exact], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.returns, want, rtol=1e-3)
    assert result.lengths.tolist() == [e[1] for e in expected]
    if env_id == "DiffDriveNav-v0":
        assert result.goals.tolist() == [e[2] for e in expected]
        assert result.mean_goals == np.mean([e[2] for e in expected])
    else:
        assert result.goals is None and result.mean_goals is None
    again = episodes.run(lambda obs: actor.predict(obs)[0])
    np.testing.assert_array_equal(again.returns, result.returns)
    episodes.close()

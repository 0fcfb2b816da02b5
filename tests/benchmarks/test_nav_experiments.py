"""The nav experiments script: its experiments are the changes the guide names, and it runs."""

from dataclasses import replace

import pytest

from benchmarks import nav_experiments as ne


def test_the_experiments_are_the_guides_changes_one_at_a_time():
    e = ne.EXPERIMENTS
    assert e["E1"] == ne.Experiment() and e["E2"] == ne.Experiment(normalize="both")
    assert not e["E1"].clone and all(e[k].clone for k in ("E3", "E4", "E5", "E6"))
    # E5 is diffdrive-train --task nav's recipe: its std, step size and critic warm-up
    from baselines.train import NAV_CRITIC_WARMUP, NAV_LEARNING_RATE, WARM_START_LOG_STD

    assert e["E5"].log_std == WARM_START_LOG_STD and e["E3"].log_std == -1.5
    assert e["E5"].learning_rate == NAV_LEARNING_RATE
    assert e["E5"].critic_rollouts == NAV_CRITIC_WARMUP and e["E5"].normalize == "reward"
    # E7 is diffdrive-train --task nav's recipe: E5 from the clone refitted by DAgger
    from baselines.train_common import WARM_START_DAGGER_ROUNDS

    assert e["E7"] == replace(e["E5"], dagger_rounds=WARM_START_DAGGER_ROUNDS)
    assert all(e[k].dagger_rounds == 0 for k in ("E3", "E4", "E5", "E6"))
    # every experiment of the guide's tables keeps the minibatch it was measured with
    # (version 0.3's 256), whatever PPOConfig's default becomes
    from baselines.train import NAV_EPOCHS

    assert all(e[f"E{k}"].batch_size == 256 for k in (1, 2, 3, 4, 5, 6, 7, 8, 10))
    assert e["E7"].n_epochs == NAV_EPOCHS == 10
    # E8 and E9 change E7 in one respect each: the training reward, the update's data
    assert e["E8"] == replace(e["E7"], reward=(("hit_reward", 50.0), ("collision_penalty", 3.0)))
    assert e["E9"].reward == () and e["E9"].rollout == 8 * e["E7"].rollout
    e9_undone = replace(e["E9"], rollout=2048, batch_size=256, n_epochs=10, critic_rollouts=20)
    assert e9_undone == e["E7"]
    assert e["E10"] == replace(e["E7"], target_kl=0.01) and e["E7"].target_kl is None
    assert e["E11"] == replace(e["E9"], target_kl=0.01)
    # E12 and E13 bracket E9's step size
    assert e["E12"] == replace(e["E9"], learning_rate=2e-5)
    assert e["E13"] == replace(e["E9"], learning_rate=1e-4)
    assert e["E14"] == replace(e["E13"], reward=e["E8"].reward)
    # E15 and E16: plain PPO (no clone, std 1) with larger updates, then a longer horizon
    e15 = replace(e["E1"], rollout=8192, batch_size=2048, n_epochs=5, normalize="reward")
    assert e["E15"] == e15 and not e15.clone and e15.log_std is None
    assert e["E16"] == replace(e15, gamma=0.995) and e["E1"].gamma == 0.99


def test_the_gain_is_paired_per_episode_with_a_bootstrap_interval():
    start = {"default": [5, 5, 3, 2], "realistic": [1, 2, 3, 4]}
    now = {"default": [5, 4, 5, 5], "realistic": [1, 2, 3, 4]}
    gain = ne.paired_gain(start, now)
    # episode by episode: 0, -1, +2, +3 (clutter's two, then paper's two)
    assert gain["default"][0] == 1.0 and gain["default"][1] < 1.0 < gain["default"][2]
    # a policy that changed nothing gains nothing, with no spread
    assert gain["realistic"] == [0.0, 0.0, 0.0]
    # the pairing matters: the same hits in another order are not the same policy
    assert ne.paired_gain(start, {**now, "realistic": [4, 3, 2, 1]})["realistic"][1] < 0


def test_an_experiments_reward_options_reach_the_training_envs():
    pytest.importorskip("stable_baselines3")
    _, venv = ne.build(replace(ne.EXPERIMENTS["E1"], reward=ne.EXPERIMENTS["E8"].reward), 0)
    batched = venv.venv.vector_envs  # VecMonitor over the adapter of the batched nav envs
    assert len(batched) == 4
    for env in batched:  # a task option and a reward option
        assert env.options.hit_reward == 50.0 and env.config.reward.collision_penalty == 3.0
    _, venv = ne.build(ne.EXPERIMENTS["E1"], 0)
    for env in venv.venv.vector_envs:
        assert env.options.hit_reward == 10.0 and env.config.reward.collision_penalty == 1.0
    # the DummyVecEnv of single envs takes them too
    from baselines.train import PPOConfig, training_envs

    dummy = training_envs(PPOConfig(), "nav", 4, "dummy", 0, {"collision_penalty": 3.0})
    assert all(env.unwrapped.config.reward.collision_penalty == 3.0 for env in dummy.envs)


@pytest.mark.slow
def test_an_experiment_trains_and_reports_goals_per_robot_type(capsys):
    pytest.importorskip("stable_baselines3")
    ne.main(["E5", "--steps", "2048", "--eval-every", "2048", "--eval-seeds", "1"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    import json

    row = json.loads(rows[-1])
    assert row["experiment"] == "E5" and row["steps"] == row["rl_timesteps"] == 2048
    assert 0 <= row["default"] <= 5 and 0 <= row["realistic"] <= 5
    assert 0 < row["wheel_speed"] <= 1.02 and 0 <= row["contact"] <= 1
    # E5's critic rollouts (40,960 steps, 1,280 a robot) end episodes: the clone finishes its
    # goals in fewer periods than that
    assert isinstance(row["train_return"], float)
    start = json.loads(rows[0])
    assert start["steps"] == 0 and isinstance(start["train_return"], float)
    assert start["seed"] == row["seed"] == 0
    assert len(row["hits"]["default"]) == len(row["hits"]["realistic"]) == 2
    assert row["gain"]["default"][0] == row["default"] - start["default"]
    assert len(row["policy_std"]) == 2 and all(s > 0 for s in row["policy_std"])


def test_pooling_pairs_each_seed_with_its_own_start(tmp_path, capsys):
    import json

    def rows(seed, start, end):
        base = {"experiment": "E9", "seed": seed}
        return [
            {**base, "steps": 0, "hits": {"default": start, "realistic": start}},
            {**base, "steps": 300, "hits": {"default": [0, 0], "realistic": [0, 0]}},
            {**base, "steps": 600, "hits": {"default": end, "realistic": start}},
        ]

    path = tmp_path / "E9.jsonl"
    lines = [json.dumps(r) for r in rows(0, [5, 3], [5, 5]) + rows(1, [1, 1], [2, 3])]
    path.write_text("not a row\n" + "\n".join(lines) + "\n")
    ne.main(["--pool", str(path)])
    (out,) = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    # the last evaluation against each seed's own step 0: +0, +2 (seed 0), +1, +2 (seed 1)
    assert out["seeds"] == [0, 1] and out["steps"] == [600] and out["episodes"] == 4
    assert out["default"][0] == 1.25 and out["default"][1] <= 1.25 <= out["default"][2]
    assert out["realistic"] == [0.0, 0.0, 0.0]


def test_pooling_refuses_what_is_not_a_row(tmp_path, capsys):
    broken = tmp_path / "broken.jsonl"
    broken.write_text('{"experiment": "E9", "seed": 0, "steps": 0, "hits": {"def\n')
    older = tmp_path / "older.jsonl"
    older.write_text('{"experiment": "E9", "steps": 0}\n')  # before rows carried a seed
    twice = tmp_path / "twice.jsonl"
    twice.write_text('{"experiment": "E9", "seed": 0, "steps": 0}\n' * 2)  # a rerun appended
    cases = ((broken, 1), (older, 1), (twice, 2), (tmp_path / "missing.jsonl", None))
    for path, line in cases:
        with pytest.raises(SystemExit) as exit_:
            ne.main(["--pool", str(path)])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert str(path) in err and (line is None or f"line {line}" in err)


def test_reward_terms_show_why_the_initial_policy_learns_to_crawl():
    """GoToGoal earns its progress and hits; PPO's initial Gaussian policy makes no progress
    and pays for contacts: the guide's table, from the command."""
    drive = ne.reward_terms("gotogoal", "clutter", range(900_000, 900_002))
    jitter = ne.reward_terms("initial", "clutter", range(900_000, 900_002))
    assert drive["goals_hit"] == 5 and drive["progress"][0] > 0.1
    assert jitter["goals_hit"] == 0 and abs(jitter["progress"][0]) < 0.01
    assert jitter["collision"][0] < drive["collision"][0] - 0.005


def test_gamma_reaches_ppo_and_the_reward_normaliser():
    pytest.importorskip("stable_baselines3")
    model, venv = ne.build(ne.EXPERIMENTS["E16"], 0)
    assert model.gamma == venv.gamma == 0.995


def test_target_kl_reaches_ppo():
    pytest.importorskip("stable_baselines3")
    model, _ = ne.build(replace(ne.EXPERIMENTS["E1"], target_kl=0.01), 0)
    assert model.target_kl == 0.01
    assert ne.build(ne.EXPERIMENTS["E1"], 0)[0].target_kl is None

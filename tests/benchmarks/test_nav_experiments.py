"""The nav experiments script: its experiments are the changes the guide names, and it runs."""

from dataclasses import replace

import pytest

from benchmarks import nav_experiments as ne


def test_the_experiments_are_the_guides_changes_one_at_a_time():
    e = ne.EXPERIMENTS
    assert e["E1"] == ne.Experiment() and e["E2"] == ne.Experiment(normalize="both")
    assert not e["E1"].clone and all(e[k].clone for k in ("E3", "E4", "E5", "E6"))
    from baselines.train import WARM_START_LOG_STD
    from baselines.train_common import WARM_START_DAGGER_ROUNDS

    assert e["E5"].log_std == WARM_START_LOG_STD and e["E3"].log_std == -1.5
    assert e["E5"].learning_rate == 5e-5 and e["E5"].critic_rollouts == 20
    assert e["E5"].normalize == "reward"
    # E7: E5 from the clone refitted by DAgger (the clone diffdrive-train --task nav starts from)
    assert e["E7"] == replace(e["E5"], dagger_rounds=WARM_START_DAGGER_ROUNDS)
    assert all(e[k].dagger_rounds == 0 for k in ("E3", "E4", "E5", "E6"))
    # every experiment of the guide's tables keeps the minibatch it was measured with
    # (version 0.3's 256), whatever PPOConfig's default becomes
    assert all(e[f"E{k}"].batch_size == 256 for k in (1, 2, 3, 4, 5, 6, 7, 8, 10))
    assert e["E7"].n_epochs == 10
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
    # E17 and E18: E13 with DAPG's demonstration term
    assert e["E17"] == replace(e["E13"], bc_weight=1.0, bc_decay=0.95)
    assert e["E18"] == replace(e["E17"], bc_weight=10.0) and e["E13"].bc_weight == 0.0
    # E19 to E21: E13 on a geodesic progress term, with a drift term, looking further ahead
    assert e["E19"] == replace(e["E13"], reward=(("progress_distance", "geodesic"),))
    assert e["E20"] == replace(e["E13"], reward=(("drift_penalty", 20.0),))
    assert e["E21"] == replace(e["E13"], gamma=0.999)
    # E22, E23: the RL stage on default robots only; E24: E19 with E20's drift term
    assert e["E22"] == replace(e["E19"], rl_presets=("default",))
    assert e["E23"] == replace(e["E13"], rl_presets=("default",))
    assert e["E24"] == replace(e["E19"], reward=e["E19"].reward + e["E20"].reward)


def test_e24_is_the_trainers_nav_recipe():
    """diffdrive-train --task nav runs E24: the same clone, exploration, rollouts, updates,
    step size, critic warm-up, reward normalisation and training reward, on the same 32
    robots with one torch thread (the experiments' own)."""
    from baselines import train
    from baselines.train_common import WARM_START_DAGGER_ROUNDS

    e24 = ne.EXPERIMENTS["E24"]
    cfg = train.nav_config(train.PPOConfig())
    assert e24.clone and e24.dagger_rounds == WARM_START_DAGGER_ROUNDS
    assert e24.log_std == train.WARM_START_LOG_STD and e24.target_kl is cfg.target_kl is None
    assert (e24.rollout, e24.batch_size) == (cfg.rollout, cfg.batch_size)
    assert e24.n_epochs == cfg.n_epochs
    assert (e24.learning_rate, e24.gamma) == (cfg.learning_rate, cfg.gamma)
    assert e24.critic_rollouts == cfg.critic_warmup_rollouts and cfg.normalize_reward
    assert e24.normalize == "reward" and e24.reward == cfg.training_reward
    assert e24.rl_presets == ("default", "realistic") and cfg.num_envs == ne.NUM_ENVS
    assert cfg.torch_threads == 1 and e24.bc_weight == 0.0


def test_the_gain_is_paired_per_episode_with_a_bootstrap_interval():
    start = {"default": [5, 5, 3, 2], "realistic": [1, 2, 3, 4]}
    now = {"default": [5, 4, 5, 5], "realistic": [1, 2, 3, 4]}
    gain = ne.paired_gain(start, now)
    # episode by episode: 0, -1, +2, +3 (clutter's two, then paper's two)
    assert gain["default"][0] == 1.0 and gain["default"][1] < 1.0 < gain["default"][2]
    # a policy that changed nothing gains nothing, with no spread
    assert gain["realistic"] == [0.0, 0.0, 0.0]
    # paired: one more goal on every episode is +1 exactly, with no spread (unpaired, the
    # episodes' own spread would widen the interval)
    assert ne.paired_gain(start, {**now, "realistic": [2, 3, 4, 5]})["realistic"] == [1.0] * 3
    # stratified by scene: resamples keep two clutter and two paper episodes, so a gain on
    # clutter only is +0.5 in every resample
    assert ne.paired_gain(start, {**now, "realistic": [2, 3, 3, 4]})["realistic"] == [0.5] * 3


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
    start = json.loads(rows[0])  # the clone's training return: its critic's rollouts
    assert start["steps"] == 0 and isinstance(start["train_return"], float)


def _run_rows(experiment, seed, start, end, steps=600):
    base = {"experiment": experiment, "seed": seed}
    return [
        {**base, "steps": 0, "hits": {"default": start, "realistic": start}},
        {**base, "steps": steps // 2, "hits": {"default": [0, 0], "realistic": [0, 0]}},
        {**base, "steps": steps, "hits": {"default": end, "realistic": start}},
    ]


def _write(path, rows, prefix=""):
    import json

    path.write_text(prefix + "".join(json.dumps(r) + "\n" for r in rows))
    return str(path)


def test_pooling_pairs_each_seed_with_its_own_start(tmp_path, capsys):
    import json

    e9 = _run_rows("E9", 0, [5, 3], [5, 5]) + _run_rows("E9", 1, [1, 1], [2, 3])
    e12 = _run_rows("E12", 0, [1, 1], [1, 1])
    ne.main(["--pool", _write(tmp_path / "a.jsonl", e12 + e9, "not a row\n")])
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [r["experiment"] for r in out] == ["E9", "E12"]  # by number, not as text
    # the last evaluation against each seed's own step 0: +0, +2 (seed 0), +1, +2 (seed 1)
    assert out[0]["seeds"] == [0, 1] and out[0]["steps"] == 600 and out[0]["episodes"] == 4
    assert out[0]["default"][0] == 1.25 and out[0]["default"][1] <= 1.25 <= out[0]["default"][2]
    assert out[0]["realistic"] == [0.0, 0.0, 0.0]
    # strata are seed and scene: seed 0's clutter episode never gains, seed 1's always do
    mixed = _run_rows("E9", 0, [0, 0], [0, 2]) + _run_rows("E9", 1, [0, 0], [2, 2])
    ne.main(["--pool", _write(tmp_path / "b.jsonl", mixed)])
    (row,) = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert row["default"] == [1.5, 1.5, 1.5]


def test_pooling_refuses_what_is_not_a_row(tmp_path, capsys):
    step0 = '{"experiment": "E9", "seed": 0, "steps": 0, "hits": {"default": [1, 2], '
    step0 += '"realistic": [1, 2]}}\n'
    cases = {
        "broken": ('{"experiment": "E9", "seed": 0, "steps": 0, "hits": {"def\n', "line 1"),
        "older": ('{"experiment": "E9", "steps": 0, "hits": {}}\n', "line 1"),  # no seed
        "twice": (step0 * 2, "a second run of E9 with seed 0"),  # a rerun appended
        "odd": (step0.replace("[1, 2]}", "[1, 2, 3]}"), "same, even number"),
        "headless": (step0.replace('"steps": 0', '"steps": 300'), "without its step 0"),
        "unfinished": (step0, "end at steps [0]"),
        # an empty file printed nothing and exited 0; a binary one was the codec's message
        "empty": ("", "empty.jsonl: no experiment rows"),
        "notes": ("training logs\n", "notes.jsonl: no experiment rows"),
    }
    paths = {}
    for name, (text, _) in cases.items():
        paths[name] = tmp_path / f"{name}.jsonl"
        paths[name].write_text(text)
    # runs of one experiment that end at different steps (one still running)
    mixed = _run_rows("E9", 0, [1, 1], [1, 1]) + _run_rows("E9", 1, [1, 1], [1, 1], steps=1200)
    paths["mixed"] = _write(tmp_path / "mixed.jsonl", mixed)
    cases["mixed"] = ("", "end at steps [600, 1200]")
    paths["missing"], cases["missing"] = tmp_path / "missing.jsonl", ("", "No such file")
    paths["binary"] = tmp_path / "binary.jsonl"
    paths["binary"].write_bytes(b"{\xff\xfe")
    cases["binary"] = ("", "binary.jsonl: not a text file")
    for name, (_, says) in cases.items():
        with pytest.raises(SystemExit) as exit_:
            ne.main(["--pool", str(paths[name])])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert says in err, (name, err)
    with pytest.raises(SystemExit):  # pooling reads rows: it trains nothing
        ne.main(["E9", "--pool", str(paths["mixed"])])
    assert "name no experiments" in capsys.readouterr().err


def test_a_run_reports_its_seed_its_gain_and_its_std(capsys):
    """The rows the guide's tables come from: a tiny run (no clone, one rollout)."""
    pytest.importorskip("stable_baselines3")
    import json

    exp = replace(ne.EXPERIMENTS["E1"], rollout=1024, batch_size=512, n_epochs=1)
    ne.EXPERIMENTS["T1"] = exp
    try:
        history = ne.run("T1", 1024, 1024, 1, 3)
    finally:
        del ne.EXPERIMENTS["T1"]
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.startswith("{")]
    assert rows == [json.loads(json.dumps(r)) for r in history]
    start, last = rows
    assert start["seed"] == last["seed"] == 3 and (start["steps"], last["steps"]) == (0, 1024)
    assert start["train_return"] is None  # no critic rollouts, no episode before training
    assert start["policy_std"] == [1.0, 1.0] and len(last["policy_std"]) == 2
    assert len(last["hits"]["default"]) == len(last["hits"]["realistic"]) == 2
    assert last["gain"] == ne.paired_gain(start["hits"], last["hits"])
    assert last["gain"]["default"][0] == last["default"] - start["default"]


def test_reward_terms_show_why_the_initial_policy_learns_to_crawl():
    """GoToGoal earns its progress and hits; PPO's initial Gaussian policy makes no progress
    and pays for contacts: the guide's table, from the command."""
    drive = ne.reward_terms("gotogoal", "clutter", range(900_000, 900_002))
    jitter = ne.reward_terms("initial", "clutter", range(900_000, 900_002))
    assert drive["goals_hit"] == 5 and drive["progress"][0] > 0.1
    assert jitter["goals_hit"] == 0 and abs(jitter["progress"][0]) < 0.01
    assert jitter["collision"][0] < drive["collision"][0] - 0.005


def test_faster_driving_drifts_more():
    rows = {k: ne.speed_drift(k, seeds=range(20_000_000, 20_000_002)) for k in (0.7, 1.4)}
    for preset in ne.PRESETS:
        slow, fast = rows[0.7][preset], rows[1.4][preset]
        assert fast["drift_m"] > slow["drift_m"]
        assert 0 <= fast["goals_hit"] <= fast["arrivals"] <= 5


def test_gamma_reaches_ppo_and_the_reward_normaliser():
    pytest.importorskip("stable_baselines3")
    model, venv = ne.build(ne.EXPERIMENTS["E16"], 0)
    assert model.gamma == venv.gamma == 0.995


def test_the_demonstration_term_pulls_the_actor_to_the_labels_and_decays():
    pytest.importorskip("stable_baselines3")
    import numpy as np
    import torch

    model, _ = ne.build(ne.EXPERIMENTS["E1"], 0)
    policy = model.policy
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (2048, policy.observation_space.shape[0])).astype(np.float32)
    y = np.full((2048, 2), 0.5, np.float32)  # far from the untrained actor's means (about 0)

    def error():
        with torch.no_grad():
            mean = policy.get_distribution(torch.as_tensor(x)).distribution.mean
        return float(((mean - torch.as_tensor(y)) ** 2).mean())

    ne.add_bc_term(model, x, y, weight=1.0, decay=0.5, seed=0)
    steps = model.n_epochs * model.n_steps * model.n_envs // model.batch_size  # a rollout's
    before, grads = error(), []
    for _ in range(2 * steps):  # PPO's own gradients left out: the term's alone
        policy.optimizer.zero_grad()
        policy.optimizer.step()
        grads.append(float(policy.action_net.bias.grad.norm()))
    assert error() < 0.5 * before
    # the second rollout's weight is half the first's: so, at the same error, its gradient
    assert grads[steps] < 0.75 * grads[steps - 1]
    # a frozen actor (the critic's rollouts) gets nothing
    for p in policy.action_net.parameters():
        p.requires_grad_(False)
    policy.optimizer.zero_grad()
    frozen = error()
    policy.optimizer.step()
    assert error() == frozen


def test_a_demonstration_term_without_a_clone_is_refused():
    with pytest.raises(ValueError, match="needs the clone's samples"):
        ne.build(replace(ne.EXPERIMENTS["E1"], bc_weight=1.0), 0)


def test_target_kl_reaches_ppo():
    pytest.importorskip("stable_baselines3")
    model, _ = ne.build(replace(ne.EXPERIMENTS["E1"], target_kl=0.01), 0)
    assert model.target_kl == 0.01
    assert ne.build(ne.EXPERIMENTS["E1"], 0)[0].target_kl is None


def test_an_experiment_runs_on_the_physics_asked_and_pools_one_physics_only(tmp_path, capsys):
    """--traction-model reaches the training envs and is in every row; pooling refuses runs of
    one experiment on two traction models (rows without one ran on the pivot model)."""
    pytest.importorskip("stable_baselines3")
    import json

    for physics in ("pivot", "split"):
        _, venv = ne.build(ne.EXPERIMENTS["E1"], 0, physics)
        assert {c.sim.traction_model for c in venv.get_attr("config")} == {physics}
        venv.close()
    pivot = _run_rows("E9", 0, [1, 1], [1, 1])  # no traction_model: an older row, pivot
    split = [{**r, "traction_model": "split"} for r in _run_rows("E9", 1, [1, 1], [1, 1])]
    with pytest.raises(SystemExit):
        ne.main(["--pool", _write(tmp_path / "mixed.jsonl", pivot + split)])
    assert "ran on traction models ['pivot', 'split']" in capsys.readouterr().err
    ne.main(["--pool", _write(tmp_path / "one.jsonl", split)])
    (row,) = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert row["traction_model"] == "split"

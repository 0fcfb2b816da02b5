"""diffdrive-train: argument errors, the missing extra, --help, and a training smoke test."""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from baselines import train
from baselines.ppo import NumpyPolicy

NEEDS_TRAIN = (
    "needs stable-baselines3 and torch: install the train extra: pip install -e '.[train]'"
)
MODELS = Path(train.__file__).parent / "models"


@pytest.mark.parametrize("timesteps", ["0", "-5", "2047", "ten"])
def test_too_few_timesteps_is_an_argparse_error(timesteps, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--timesteps", timesteps, "--out", "/nonexistent/never-created"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--timesteps" in err
    assert ("at least 2048" in err) or ("at least 1," in err) or ("not an integer" in err)
    assert not Path("/nonexistent/never-created").exists()


def test_final_scores_use_seeds_no_training_run_draws(monkeypatch):
    """Every seed a run can draw (training envs, SB3's evaluation and the warm start, RLlib's
    env runners, at the largest --seed and env counts the commands accept) lies below
    EVAL_SEED_BASE; the final scores use FINAL_SCORE_SEEDS, above it and apart from the
    benchmark's dev seeds; both tasks' final scores go through them."""
    from baselines import train_common
    from baselines.train_eval import MAX_EVAL_EPISODES

    final = set(train_common.FINAL_SCORE_SEEDS)
    assert len(final) == 5 and min(final) >= train_common.EVAL_SEED_BASE
    dev = {train_common.EVAL_SEED_BASE + k for k in range(100_000)}
    assert not final & dev
    highest = 0
    for seed in (0, 1, train_common.MAX_SEED):
        for envs in (4, 16, 256, 512, 1024, 2048):  # SB3 --num-envs
            try:
                train_common.check_training_seeds(seed, envs, "--num-envs")
            except ValueError:
                top = train_common.training_seed(seed, envs - 1)
                assert envs > train_common.EVAL_OFFSET or top >= train_common.EVAL_SEED_BASE
                continue
            last_eval = train_common.EVAL_OFFSET + MAX_EVAL_EPISODES - 1
            fixed = [last_eval, train_common.WARM_START_OFFSET + train_common.WARM_START_SEEDS - 1]
            highest = max(highest, *(train_common.training_seed(seed, o) for o in fixed))
            highest = max(highest, train_common.training_seed(seed, envs - 1))
        for runners, per_runner in ((0, 1), (2, 2), (15, 4), (63, 16)):
            envs = (runners + 1) * per_runner
            try:
                train_common.check_training_seeds(seed, envs, "--env-runners")
            except ValueError:
                continue
            # env i of runner w: RLlib's seed + w + i, plus _SeedOffset's w x (n - 1)
            for w in range(runners + 1):
                offset = w * (per_runner - 1)
                for i in range(per_runner):
                    highest = max(highest, train_common.training_seed(seed) + w + i + offset)
    assert highest < train_common.EVAL_SEED_BASE <= min(final)
    # one run's draws never meet: training envs 0..499, evaluation 500.., the warm start 700..
    c = train_common
    assert c.EVAL_OFFSET + MAX_EVAL_EPISODES <= c.WARM_START_OFFSET
    assert c.WARM_START_OFFSET + c.WARM_START_SEEDS <= c.TRAIN_SEED_STRIDE
    with pytest.raises(ValueError, match="at most 500 training envs"):
        c.check_training_seeds(0, 512, "--num-envs 512")
    # the SB3 trainer at the largest --seed refuses env counts whose seeds would reach it
    with pytest.raises(SystemExit):
        train.main(["--seed", str(train_common.MAX_SEED), "--num-envs", "2048", "--out", "/x"])
    assert not Path("/x").exists()
    seen = []
    monkeypatch.setattr(
        train_common, "nav_scores", lambda actor, seeds, traction_model: seen.append(seeds) or {}
    )
    import baselines.benchmark as bench

    def fake(actor, scene, seeds, steps, name, traction_model):
        seen.append(seeds)
        return {}

    monkeypatch.setattr(bench, "evaluate_controller", fake)
    train_common.final_scores(None, "nav")
    train_common.final_scores(None, "roam")
    assert [set(s) for s in seen] == [final] * 3  # nav; roam's paper and clutter


def test_rllib_timesteps_are_not_held_to_sb3s_rollout(monkeypatch, capsys, tmp_path):
    """--backend rllib rounds up to its train batch: 1000 steps are not refused with SB3's
    rollout (the missing extra is what stops this run here)."""
    monkeypatch.setitem(sys.modules, "ray.rllib", None)
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--backend", "rllib", "--timesteps", "1000", "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "needs" in err and "rollout" not in err and "2048" not in err
    with pytest.raises(SystemExit):
        train.main(["--timesteps", "1000", "--out", str(tmp_path / "r")])
    assert "at least 2048 with --backend sb3" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train.main(["--task", "nav", "--timesteps", "4096", "--out", str(tmp_path / "r")])
    assert "at least 16384 with --backend sb3 for nav" in capsys.readouterr().err


def test_help_speaks_of_each_backend_in_its_own_terms(capsys):
    with pytest.raises(SystemExit):
        train.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--backend rllib the rllib extra" in text
    text = text.split("options:", 1)[1]
    seed = text.split("--seed SEED", 1)[1].split("--task", 1)[0]
    assert "rllib: env i of env runner w with 1000 x SEED + w x n + i" in seed
    timesteps = text.split("--timesteps TIMESTEPS", 1)[1].split("--seed", 1)[0]
    assert "rllib: rounded up to a multiple of --train-batch" in timesteps


def test_nav_trains_on_the_batched_nav_env_with_both_robots_in_every_scene():
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    from dataclasses import replace

    from diffdrive_env.vector import DiffDriveNavVectorEnv

    cfg = replace(train.PPOConfig(), num_envs=16, n_steps=128)
    venv = train.training_envs(cfg, "nav", 16, "native", 0)
    assert venv.num_envs == 16
    assert all(isinstance(e, DiffDriveNavVectorEnv) for e in venv.venv.vector_envs)
    pairs = list(zip(venv.get_attr("scene_name"), venv.get_attr("preset")))
    counts = {pair: pairs.count(pair) for pair in set(pairs)}
    assert counts == {
        ("clutter", "default"): 6,
        ("clutter", "realistic"): 6,
        ("paper", "default"): 2,
        ("paper", "realistic"): 2,
    }
    venv = train.training_envs(cfg, "nav", 16, "native", 0, nav_presets=("default",))
    pairs = list(zip(venv.get_attr("scene_name"), venv.get_attr("preset")))
    assert sorted(set(pairs)) == [("clutter", "default"), ("paper", "default")]
    assert pairs.count(("clutter", "default")) == 12


def test_batch_size_sets_the_minibatch_and_must_divide_the_rollout(capsys):
    parser = train.build_parser()
    cfg, _ = train._sb3_config(parser.parse_args(["--num-envs", "64", "--batch-size", "512"]), "t")
    assert (cfg.num_envs, cfg.n_steps, cfg.batch_size) == (64, 32, 512)
    cfg, _ = train._sb3_config(parser.parse_args([]), "t")
    assert cfg.batch_size == train.PPOConfig().batch_size
    for bad in ("1", "x"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--batch-size", bad])
        err = capsys.readouterr().err
        assert "--batch-size" in err and ("at least 2" in err or "not a whole" in err)
    # each task's own rollout: 2048 transitions for roam, 16,384 for nav
    for task, bad in (("roam", "300"), ("roam", "4096"), ("nav", "3000"), ("nav", "32768")):
        with pytest.raises(SystemExit) as exit_info:
            train._sb3_config(parser.parse_args(["--task", task, "--batch-size", bad]), "t")
        assert exit_info.value.code == 2
        rollout = {"roam": 2048, "nav": 16384}[task]
        assert f"--batch-size {bad}: the minibatch must divide the rollout of {rollout}" in (
            capsys.readouterr().err
        )
    nav, _ = train._sb3_config(parser.parse_args(["--task", "nav", "--batch-size", "8192"]), "t")
    assert nav.batch_size == 8192 and nav.rollout == 16384


def test_each_task_has_its_own_default_update_and_torch_threads_can_be_set(capsys):
    """Roam: 64 robots, minibatches of 1,024 for 5 epochs, evaluations every 100,000 steps;
    nav keeps its RL stage's update (rollouts of 512 steps of 32 robots, 4,096 x 4 epochs,
    every 50,000 steps, one torch thread) unless --batch-size says otherwise; --torch-threads
    overrides the 2 threads, refusing 0."""
    parser = train.build_parser()
    roam, _ = train._sb3_config(parser.parse_args([]), "t")
    assert (roam.num_envs, roam.n_steps, roam.batch_size, roam.n_epochs) == (64, 32, 1024, 5)
    assert (roam.eval_freq, roam.torch_threads) == (100_000, 2)
    nav, _ = train._sb3_config(parser.parse_args(["--task", "nav"]), "t")
    assert (nav.num_envs, nav.n_steps, nav.batch_size, nav.n_epochs) == (32, 512, 4096, 4)
    assert nav.critic_warmup_rollouts == 3 and nav.learning_rate == 1e-4
    assert dict(nav.training_reward) == {"progress_distance": "geodesic", "drift_penalty": 20.0}
    dummy, _ = train._sb3_config(parser.parse_args(["--task", "nav", "--vec-env", "dummy"]), "t")
    assert (dummy.num_envs, dummy.n_steps, dummy.rollout) == (4, 4096, 16384)
    # --timesteps defaults to each task's length: nav's is its RL stage's, 98 whole rollouts
    for argv, steps in (([], 1_000_000), (["--task", "nav"], 1_600_000)):
        args = parser.parse_args(argv)
        cfg, _ = train._sb3_config(args, "t")
        assert args.timesteps == steps
    assert cfg.planned_timesteps(args.timesteps) == 98 * 16_384
    assert nav.eval_freq == 50_000 and nav.eval_episodes == 40 and nav.torch_threads == 1
    nav, _ = train._sb3_config(parser.parse_args(["--task", "nav", "--batch-size", "512"]), "t")
    assert nav.batch_size == 512
    one, _ = train._sb3_config(parser.parse_args(["--torch-threads", "1"]), "t")
    assert one.torch_threads == 1 and one.batch_size == 1024
    with pytest.raises(SystemExit):
        parser.parse_args(["--torch-threads", "0"])
    assert "--torch-threads" in capsys.readouterr().err
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="torch_threads"):
            train.PPOConfig(torch_threads=bad)
    for bad in (0, 201, 2.0):
        with pytest.raises(ValueError, match="eval_episodes"):
            train.PPOConfig(eval_episodes=bad)


def test_timesteps_round_up_to_whole_rollouts():
    cfg = train.PPOConfig()
    assert cfg.rollout == 2048
    assert cfg.planned_timesteps(2048) == 2048
    assert cfg.planned_timesteps(20_000) == 20_480
    assert cfg.planned_timesteps(1_000_000) == 1_001_472


def test_missing_train_extra_is_one_clear_line(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import fails as if absent
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--timesteps", "4096", "--out", str(tmp_path / "run")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert 'pip install -e ".[train]"' in err and "stable_baselines3" in err
    assert not (tmp_path / "run").exists()


def test_help_describes_every_option_with_its_default(capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--help"], prog="python -m baselines.train")
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: python -m baselines.train")
    assert "``" not in text
    options = text.split("options:")[1]
    for option in ("--timesteps", "--seed", "--out", "--ship"):
        block = options.split(option, 1)[1].split("\n  -", 1)[0]
        assert "(default:" in block, option


def test_module_is_runnable_and_names_itself():
    out = subprocess.run(
        [sys.executable, "-m", "baselines.train", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.startswith("usage: python -m baselines.train")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_training_smoke(tmp_path, capsys):
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    pytest.importorskip("torch", reason=NEEDS_TRAIN)
    shipped = {p.name: _digest(p) for p in MODELS.iterdir() if p.is_file()}
    out = tmp_path / "missing" / "run"
    train.main(["--timesteps", "3000", "--seed", "1", "--out", str(out)])
    captured = capsys.readouterr()

    # 3000 steps run as two whole rollouts, said up front, and the bar ends at its total
    assert "training for 4,096 steps" in captured.out
    assert "4096/4096" in captured.err and "/3000" not in captured.err
    # the model before training and the final one were evaluated, the better exported, and
    # the record says so
    record = json.loads((out / "policy.json").read_text())
    assert record["timesteps"] == 4096 and record["timesteps_requested"] == 3000
    assert record["task"] == "roam"
    assert record["exported"]["model"] == "best_model.zip"
    evaluations = record["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [0, 4096]
    best = max(evaluations, key=lambda e: e["mean_return"])  # the first best
    assert record["exported"]["timesteps"] == best["timesteps"]
    assert record["exported"]["final_model"] is (best["timesteps"] == 4096)
    assert set(record["final_scores"]) == {"paper", "clutter"}
    for name in ("policy.npz", "best_model.zip", "final_model.zip", "eval/evaluations.npz"):
        assert (out / name).is_file(), name
    exported = "the final model" if best["timesteps"] == 4096 else "the model of step 0"
    assert f"exported {exported}" in captured.out

    policy = NumpyPolicy.load(path=out / "policy.npz")
    action, _ = policy.predict(np.full(34, 0.5, dtype=np.float32))
    assert action.shape == (2,) and np.abs(action).max() <= 1.0
    assert policy.predict(np.zeros((5, 34)))[0].shape == (5, 2)

    # the printed benchmark command loads this policy; nothing shipped was touched without --ship
    spec = f"baselines.ppo:NumpyPolicy.load(path={(out / 'policy.npz').as_posix()!r})"
    assert f'diffdrive-bench --track roam --controller "{spec}"' in captured.out
    _run_the_printed_benchmark_command(captured.out, tmp_path / "bench", "roam")
    from baselines.benchmark import load_controller

    loaded = load_controller(spec)
    np.testing.assert_array_equal(loaded.weights[0], policy.weights[0])
    assert {p.name: _digest(p) for p in MODELS.iterdir() if p.is_file()} == shipped


def test_a_warm_start_keeps_its_samples_only_when_asked(monkeypatch):
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    from benchmarks import nav_experiments as ne

    monkeypatch.setattr(train, "WARM_START_STEPS", 200)
    monkeypatch.setattr(train, "WARM_START_DAGGER_STEPS", 100)
    monkeypatch.setattr(train, "WARM_START_EPOCHS", 2)
    model, _ = ne.build(ne.EXPERIMENTS["E1"], 0)
    envs = (("clutter", "default"),)
    kept = train.warm_start(model, 5, rounds=1, envs=envs, keep_samples=True)
    assert kept["samples"] == 300 == len(kept["observations"]) == len(kept["labels"])
    assert kept["observations"].shape[1] == model.observation_space.shape[0]
    assert kept["labels"].shape == (300, 2) and np.abs(kept["labels"]).max() <= 1.0
    plain = train.warm_start(model, 5, rounds=1, envs=envs)
    assert "observations" not in plain and json.dumps(plain)  # the record stays JSON


@pytest.mark.slow
def test_navigation_training_smoke_starts_from_the_cloned_navigator(tmp_path, capsys):
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    before = hashlib.sha256((MODELS / "ppo_nav.npz").read_bytes()).hexdigest()
    # 4 rollouts: 3 of the critic alone, then one update of the actor
    train.main(["--task", "nav", "--timesteps", "65536", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "warm start: behaviour cloning of GoToGoal" in out
    record = json.loads((tmp_path / "policy.json").read_text())
    rounds = record["warm_start"]["dagger_rounds"]
    assert rounds == train.WARM_START_DAGGER_ROUNDS > 0
    assert record["warm_start"]["samples"] == (
        train.WARM_START_STEPS + rounds * train.WARM_START_DAGGER_STEPS
    )
    assert (tmp_path / "checkpoints" / "ppo_0_steps.zip").exists()  # the clone, for the curves
    assert record["warm_start"]["envs"] == [list(pair) for pair in train.WARM_START_ENVS]
    assert {tuple(p) for p in record["warm_start"]["envs"]} == {
        (scene, preset) for scene in ("clutter", "paper") for preset in ("default", "realistic")
    }
    assert record["warm_start"]["rms_error"] < 0.2
    assert record["exported"]["selected_by"] == "goals"  # 40 episodes, both robot types
    assert record["config"]["training_reward"] == [["progress_distance", "geodesic"],
                                                   ["drift_penalty", 20.0]]  # fmt: skip
    import torch
    from stable_baselines3 import PPO

    clone = PPO.load(tmp_path / "checkpoints" / "ppo_0_steps.zip", device="cpu").policy
    final = PPO.load(tmp_path / "final_model.zip", device="cpu").policy
    assert not torch.equal(clone.action_net.weight, final.action_net.weight)  # the actor moved
    assert all(0 <= e["goals_hit"] <= 5 for e in record["evaluations"])
    assert record["exported"]["eval_goals_hit"] == max(
        e["goals_hit"] for e in record["evaluations"]
    )
    hits = [v["goals_hit_mean"] for v in record["final_scores"].values()]
    assert sum(hits) / len(hits) > 1.0  # the clone already reaches goals
    policy = NumpyPolicy.load(path=tmp_path / "policy.npz")
    action, _ = policy.predict(np.zeros(36, dtype=np.float32))
    assert action.shape == (2,)
    assert hashlib.sha256((MODELS / "ppo_nav.npz").read_bytes()).hexdigest() == before
    _run_the_printed_benchmark_command(out, tmp_path / "bench", "nav")


def _run_the_printed_benchmark_command(printed: str, out: Path, track: str) -> None:
    """The 'benchmark it:' command, as printed (with --quick, --no-builtins and an --out of
    the test's): every episode of the trained policy runs, on its own track only."""
    import shlex

    from baselines.benchmark import main as bench

    line = next(x for x in printed.splitlines() if x.startswith("benchmark it: "))
    argv = shlex.split(line.removeprefix("benchmark it: "))
    assert argv[0] == "diffdrive-bench"
    assert bench([*argv[1:], "--quick", "--no-builtins", "--no-progress", "--out", str(out)]) == 0
    board = json.loads((out / "leaderboard.json").read_text())
    assert {t.split("/")[0] for t in board["tables"]} == {track}
    episodes = [e for c in board["controllers"].values() for e in c["episodes"]]
    assert episodes and all(e["status"] == "ok" for e in episodes), episodes[:1]


@pytest.mark.parametrize(
    "field, value",
    [
        ("normalize_reward", 1),
        ("critic_warmup_rollouts", -1),
        ("critic_warmup_rollouts", 2.0),
        ("target_kl", 0.0),
        ("target_kl", -0.01),
        ("target_kl", float("nan")),
        ("target_kl", True),
        ("target_kl", "0.01"),
    ],
)
def test_ppo_config_refuses_bad_training_side_settings(field, value):
    from dataclasses import replace

    with pytest.raises(ValueError, match=field):
        replace(train.PPOConfig(), **{field: value})


def _tiny_nav_config():
    from dataclasses import replace

    cfg = train.nav_config(train.PPOConfig())
    return replace(cfg, num_envs=4, n_steps=16, batch_size=32, n_epochs=1)


def test_nav_normalises_the_training_reward_only():
    """The nav set-up scales the reward the critic learns (VecNormalize, reward only): the
    policy reads the env's raw observation, so its numpy export needs no normalisation; the
    periodic evaluation drives the raw envs (returns in the env's own reward)."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = _tiny_nav_config()
    assert cfg.normalize_reward and cfg.critic_warmup_rollouts == train.NAV_CRITIC_WARMUP
    venv = train.training_envs(cfg, "nav", 4, "native", 0)
    assert isinstance(venv, VecNormalize) and not venv.norm_obs and venv.norm_reward
    obs = venv.reset()
    raw = gym.make("DiffDriveNav-v0", scene="clutter", preset="default")
    np.testing.assert_array_equal(obs[0], raw.reset(seed=0)[0])  # env 0: clutter, default
    _, reward, _, _ = venv.step(np.zeros((4, 2), dtype=np.float32))
    assert np.isfinite(reward).all()
    # the training envs' reward is the env's own with the recipe's training options
    options = dict(cfg.training_reward)
    assert options == {"progress_distance": "geodesic", "drift_penalty": 20.0}
    shaped = gym.make("DiffDriveNav-v0", scene="clutter", preset="default", **options)
    plain = gym.make("DiffDriveNav-v0", scene="clutter", preset="default")
    venv = train.training_envs(cfg, "nav", 4, "native", 0)
    venv.reset()  # env 0's first episode again: seed 0
    shaped.reset(seed=0), plain.reset(seed=0)
    differs = False
    for k in range(40):
        action = np.array([0.6, 0.2 + 0.02 * k], dtype=np.float32)
        venv.step(np.tile(action, (4, 1)))
        _, r_shaped, *_ = shaped.step(action)
        _, r_plain, *_ = plain.step(action)
        assert venv.get_original_reward()[0] == np.float32(r_shaped)
        differs |= r_shaped != r_plain
    assert differs
    dummy = train.training_envs(cfg, "nav", 4, "dummy", 0)  # SB3's DummyVecEnv too
    for env in dummy.venv.envs:
        assert env.unwrapped.task.options.progress_distance == "geodesic"
        assert env.unwrapped.task.options.drift_penalty == 20.0
    plain_dummy = train.training_envs(train.PPOConfig(), "nav", 4, "dummy", 0)
    assert plain_dummy.envs[0].unwrapped.task.options.progress_distance == "euclidean"
    episodes = train.evaluation_envs(cfg, "DiffDriveNav-v0", 0)
    assert episodes.num_episodes == cfg.eval_episodes
    assert [(g.scene, g.preset) for g in episodes.groups] == [
        (scene, preset) for preset in ("default", "realistic") for scene in ("clutter", "paper")
    ]


def test_critic_warmup_keeps_the_actor_fixed_while_the_critic_learns():
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = _tiny_nav_config()
    model = train.make_ppo(cfg, train.training_envs(cfg, "nav", 4, "native", 0), seed=0)
    policy = model.policy

    def actor():
        return torch.cat([p.detach().flatten().clone() for p in (
            policy.log_std, *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters())])  # fmt: skip

    def critic():
        return torch.cat([p.detach().flatten().clone() for p in policy.value_net.parameters()])

    seen = []

    class Snapshot(BaseCallback):  # before each update: the parameters the updates so far left
        def _on_rollout_end(self) -> None:
            seen.append((actor(), critic()))

        def _on_step(self) -> bool:
            return True

    start = (actor(), critic())
    model.learn(3 * cfg.rollout, callback=[train.critic_warmup(2), Snapshot()])
    assert len(seen) == 3
    for before_update in seen[1:]:  # after updates 1 and 2: the actor as it started
        assert torch.equal(before_update[0], start[0])
    assert not torch.equal(seen[1][1], start[1])  # the critic learned in update 1
    assert not torch.equal(actor(), start[0])  # update 3 moved the actor
    assert all(p.requires_grad for p in policy.parameters())


def test_nav_exports_the_evaluated_model_with_the_most_goals_not_the_best_return(
    tmp_path, monkeypatch
):
    """Model selection for navigation: each evaluation counts the goals hit per episode, and
    best_model.zip (and so the export) is the model of the most goals per episode, ties going
    to the higher return, whatever its return; the model before training (step 0: the clone)
    is among the candidates; roam selects by return."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from baselines.ppo import NumpyPolicy
    from baselines.train_eval import EvalResult, FixedEpisodes

    cfg = _tiny_nav_config()
    assert cfg.select_by == "goals" and cfg.eval_presets == ("default", "realistic")
    assert train.PPOConfig().select_by == "return"
    cfg = train.replace(cfg, eval_freq=cfg.num_envs, eval_episodes=4)  # evaluate every call
    # (mean return, goals hit by each of the 4 episodes) of the step-0 and four evaluations
    planned = [
        (50.0, [1, 1, 1, 1]),
        (100.0, [2, 2, 2, 2]),
        (150.0, [1, 1, 1, 1]),
        (90.0, [3, 1, 2, 2]),
        (80.0, [3, 3, 3, 3]),
    ]

    done = []  # the evaluations of the current run_evaluations()

    def fake_run(self, predict):
        mean, goals = planned[len(done)]
        done.append(mean)
        return EvalResult(np.full(4, mean), np.full(4, 1500), np.array(goals))

    monkeypatch.setattr(FixedEpisodes, "run", fake_run)
    model = train.make_ppo(cfg, train.training_envs(cfg, "nav", 4, "native", 0), seed=0)
    eval_env = train.evaluation_envs(cfg, "DiffDriveNav-v0", 0)
    assert eval_env.num_episodes == 4  # clutter and paper on each robot type

    def run_evaluations(last_update: bool = False):
        done.clear()
        evaluation, _ = train._callbacks(cfg, tmp_path, eval_env, 4 * cfg.rollout)
        model.set_logger(configure(None, []))  # what learn() would set up
        evaluation.init_callback(model)
        model.num_timesteps = 0
        evaluation.on_training_start(locals(), globals())  # step 0: the model as it starts
        for k in range(4):
            model.num_timesteps = 1000 * (k + 1)
            with torch.no_grad():
                model.policy.log_std.fill_(-float(k + 1))  # marks the model of evaluation k
            evaluation.on_step()
        if last_update:  # the rollout ends after the evaluation at step 4000, and PPO updates
            evaluation.on_rollout_end()
            with torch.no_grad():
                model.policy.log_std.fill_(-5.0)
        evaluation.on_training_end()  # evaluates only a model updated since the last evaluation
        return evaluation

    evaluation = run_evaluations()
    assert evaluation.evaluations_timesteps == [0, 1000, 2000, 3000, 4000]
    assert evaluation.evaluations_goals == [1.0, 2.0, 1.0, 2.0, 3.0]
    saved = np.load(tmp_path / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(saved["goals"][-1], [3, 3, 3, 3])
    np.testing.assert_array_equal(saved["timesteps"], [0, 1000, 2000, 3000, 4000])
    actor, exported, what = train._export_best(evaluation, tmp_path, cfg)
    assert exported["timesteps"] == 4000 and exported["final_model"]
    assert exported["eval_goals_hit"] == 3.0 and exported["selected_by"] == "goals"
    assert "3.00 goals hit per episode" in what
    saved = NumpyPolicy.load(path=tmp_path / train.POLICY)
    np.testing.assert_array_equal(saved.weights[0], actor.weights[0])
    best = PPO.load(tmp_path / "best_model.zip", device="cpu")
    assert float(best.policy.log_std.detach()[0]) == -4.0  # the last evaluation's model

    planned[4] = (80.0, [2, 2, 2, 2])  # now the first evaluation wins the tie on return
    evaluation = run_evaluations()
    _, exported, _ = train._export_best(evaluation, tmp_path, cfg)
    assert exported["timesteps"] == 1000 and not exported["final_model"]
    best = PPO.load(tmp_path / "best_model.zip", device="cpu")
    assert float(best.policy.log_std.detach()[0]) == -1.0

    # an update after the last periodic evaluation (one at the final step count, run before
    # that update): the final model is evaluated too, at the same step count
    planned.append((70.0, [4, 4, 4, 4]))
    evaluation = run_evaluations(last_update=True)
    assert evaluation.evaluations_timesteps == [0, 1000, 2000, 3000, 4000, 4000]
    _, exported, _ = train._export_best(evaluation, tmp_path, cfg)
    assert exported["eval_goals_hit"] == 4.0 and exported["final_model"]
    best = PPO.load(tmp_path / "best_model.zip", device="cpu")
    assert float(best.policy.log_std.detach()[0]) == -5.0  # the updated final model
    planned.pop()

    planned[1:] = [(40.0, [0, 0, 0, 0])] * 4  # the RL stage never beats the clone: it stays
    evaluation = run_evaluations()
    _, exported, _ = train._export_best(evaluation, tmp_path, cfg)
    assert exported["timesteps"] == 0 and exported["eval_goals_hit"] == 1.0


def test_dagger_rollouts_let_the_clone_drive_and_label_each_state_with_gotogoal():
    """DAgger's data: the clone's mean action drives, and each label is what GoToGoal, fed the
    same observations in order from its own reset, commands there; the states differ from the
    ones GoToGoal drives into itself."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    from baselines.scripted import GoToGoal

    cfg = _tiny_nav_config()
    model = train.make_ppo(cfg, train.training_envs(cfg, "nav", 4, "native", 0), seed=0)
    envs = (("clutter", "default"), ("paper", "realistic"))
    rng = np.random.default_rng(0)
    obs, labels = train._navigator_rollouts(model.policy, envs, 7, 120, 0.0, rng)
    assert len(obs) == len(labels) == 120
    for k, (scene, preset) in enumerate(envs):  # env k: seeded 7 + k, its 60 steps in order
        expert = GoToGoal()
        first, _ = gym.make("DiffDriveNav-v0", scene=scene, preset=preset).reset(seed=7 + k)
        np.testing.assert_array_equal(obs[60 * k], first)
        for o, label in zip(obs[60 * k : 60 * (k + 1)], labels[60 * k : 60 * (k + 1)]):
            np.testing.assert_array_equal(expert.predict(o)[0], label)
    driven, _ = train._navigator_rollouts(None, envs, 7, 120, 0.0, rng)
    assert not np.array_equal(np.array(driven[1:60]), np.array(obs[1:60]))


def test_the_shipped_nav_policy_was_trained_with_the_trainers_nav_recipe():
    """baselines/models/ppo_nav.json's configuration is nav_config's as the command runs it
    with --traction-model pivot."""
    from dataclasses import asdict, replace

    record = json.loads((MODELS / "ppo_nav.json").read_text())
    # trained on the pivot model, then the only one (its record names no traction model)
    recipe = replace(train.nav_config(train.PPOConfig()), traction_model="pivot")
    recipe = json.loads(json.dumps(asdict(recipe)))
    assert {**record["config"], "traction_model": "pivot"} == recipe
    assert record["vec_env"] == "native"
    assert record["task"] == "nav" and record["timesteps"] == 98 * 16_384


def test_traction_model_reaches_every_env_of_a_run(monkeypatch, tmp_path):
    """--traction-model sets the physics of the training envs (batched and DummyVecEnv), the
    periodic evaluation, the warm start's demonstrations and the final scores; the default is
    the env's own (split)."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    from dataclasses import replace

    def models(venv):
        return {config.sim.traction_model for config in venv.get_attr("config")}

    assert train.PPOConfig().traction_model == "split"
    assert train.build_parser().parse_args([]).traction_model == "split"
    for physics in ("pivot", "split"):
        cfg = replace(train.PPOConfig(), num_envs=8, n_steps=256, traction_model=physics)
        assert models(train.training_envs(cfg, "roam", 8, "native", 0)) == {physics}
        assert models(train.training_envs(cfg, "roam", 4, "dummy", 0)) == {physics}
        episodes = train.evaluation_envs(cfg, "DiffDrive-v0", 0)
        assert {e.unwrapped.config.sim.traction_model for e in episodes.envs} == {physics}
        made = []
        real_make = gym.make

        def spy(*args, made=made, real_make=real_make, **kwargs):
            made.append(kwargs.get("traction_model"))
            return real_make(*args, **kwargs)

        monkeypatch.setattr(train.gym, "make", spy)
        train._navigator_rollouts(None, (("clutter", "default"),), 7, 4, 0.0,
                                  np.random.default_rng(0), physics)  # fmt: skip
        monkeypatch.undo()
        assert made == [physics]
    args = train.build_parser().parse_args(["--traction-model", "pivot", "--out", str(tmp_path)])
    cfg, _ = train._sb3_config(args, "diffdrive-train")
    assert cfg.traction_model == "pivot"


def test_a_bad_traction_model_is_refused(capsys):
    with pytest.raises(SystemExit) as e:
        train.build_parser().parse_args(["--traction-model", "grip"])
    assert e.value.code == 2
    assert "invalid choice: 'grip'" in capsys.readouterr().err
    from dataclasses import replace

    with pytest.raises(ValueError, match="traction_model must be one of"):
        replace(train.PPOConfig(), traction_model="grip")


def test_final_scores_run_on_the_runs_physics(monkeypatch, tmp_path):
    """A run's final scores are measured on the physics it trained on: ``finish_run`` passes the
    run's traction model to ``final_scores``, which passes it to the roam episodes and the nav
    envs; the same controller's roam episode differs on the two models, and without a traction
    model ``evaluate_controller`` keeps protocol v0's own (pivot)."""
    from argparse import Namespace

    from baselines import train_common
    from baselines.benchmark import evaluate_controller
    from baselines.scripted import ScriptedAvoider

    scores = {
        physics: evaluate_controller(ScriptedAvoider(), "clutter", [3], 200, traction_model=physics)
        for physics in ("pivot", "split", None)
    }
    assert scores["pivot"] != scores["split"] and scores[None] == scores["pivot"]

    class Seen(Exception):
        pass

    def spy(*args, **kwargs):
        raise Seen(kwargs.get("traction_model"))

    monkeypatch.setattr(train_common.gym, "make", spy)
    with pytest.raises(Seen, match="pivot"):
        train_common.final_scores(None, "nav", "pivot")
    import baselines.benchmark as bench

    monkeypatch.setattr(bench, "evaluate_controller", spy)
    with pytest.raises(Seen, match="pivot"):
        train_common.final_scores(None, "roam", "pivot")
    args = Namespace(task="nav", out=tmp_path, ship=False, traction_model="pivot")
    with pytest.raises(Seen, match="pivot"):
        train_common.finish_run(args, [], "diffdrive-train", None, {}, "", [])


def test_the_warm_start_runs_its_demonstrations_on_the_runs_physics(monkeypatch, tmp_path):
    """``diffdrive-train --task nav --traction-model pivot`` hands the physics to the warm
    start, and the warm start to every round of its demonstrations."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    seen = []

    class Stop(Exception):
        pass

    def warm(model, seed, traction_model):
        seen.append(traction_model)
        raise Stop

    monkeypatch.setattr(train, "warm_start", warm)
    with pytest.raises(Stop):
        train.main(["--task", "nav", "--traction-model", "pivot", "--out", str(tmp_path)])
    assert seen == ["pivot"]
    monkeypatch.undo()

    def rollouts(policy, envs, seed, steps, noise, rng, traction_model):
        seen.append(traction_model)
        return [np.zeros(6, np.float32)], [np.zeros(2, np.float32)]

    monkeypatch.setattr(train, "_navigator_rollouts", rollouts)
    monkeypatch.setattr(train, "_fit_actor", lambda *args: 0.0)
    cfg = _tiny_nav_config()
    model = train.make_ppo(cfg, train.training_envs(cfg, "nav", 4, "native", 0), seed=0)
    train.warm_start(model, 7, rounds=2, traction_model="pivot")
    assert seen == ["pivot"] * 4  # the command's, then the first round and two DAgger rounds


def test_rllib_env_runners_build_the_runs_physics():
    """RLlib's env creator (a plain dict stands in for its EnvContext) builds single and batched
    envs on ``env_config["traction_model"]``, split where it names none; RLlibConfig refuses
    an unknown one."""
    from baselines import rllib_train

    ctx = {"env_id": "DiffDrive-v0", "scenes": ["clutter"], "presets": ["default"],
           "envs_per_runner": 1}  # fmt: skip
    for physics, extra in (("pivot", {"traction_model": "pivot"}), ("split", {})):
        env = rllib_train.make_env({**ctx, **extra})
        assert env.unwrapped.config.sim.traction_model == physics
        env.close()
        venv = rllib_train.make_env({**ctx, **extra, "num_envs": 2})
        assert venv.unwrapped.config.sim.traction_model == physics
        venv.close()
    from dataclasses import replace

    with pytest.raises(ValueError, match="traction_model must be one of"):
        replace(rllib_train.RLlibConfig(), traction_model="grip")


def test_ctrl_c_keeps_the_model_trained_so_far_and_says_where(tmp_path, monkeypatch, capsys):
    """Ctrl-C was a KeyboardInterrupt traceback, and what had been trained was lost."""
    sb3 = pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    pytest.importorskip("torch", reason=NEEDS_TRAIN)

    def interrupted(self, *args, **kwargs):
        self.num_timesteps = 2048
        raise KeyboardInterrupt

    monkeypatch.setattr(sb3.PPO, "learn", interrupted)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--timesteps", "2048", "--num-envs", "4", "--out", str(out)])
    assert exit_info.value.code == 130
    err = capsys.readouterr().err
    assert "interrupted at 2,048 steps" in err and "interrupted_model.zip" in err
    model = sb3.PPO.load(out / "interrupted_model.zip", device="cpu")
    assert model.num_timesteps == 2048

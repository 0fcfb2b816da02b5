"""The training curves: the figure plots the records' returns and the checkpoints' table scores,
computed as the leaderboard computes a table's score."""

import json
import shutil

import numpy as np
import pytest

from benchmarks import training_curves as tc

NEEDS_TRAIN = 'needs the train extra: pip install -e ".[train]"'


def _fake_run(path, seed, returns, traction_model=None):
    """A run folder as diffdrive-train writes it: a record and two untrained models (a record
    without ``traction_model`` is one from before the option: the pivot model)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", gym.make("DiffDrive-v0"), n_steps=64, seed=seed, device="cpu")
    (path / "checkpoints").mkdir(parents=True)
    model.save(path / "checkpoints" / "ppo_2048_steps.zip")
    other = PPO("MlpPolicy", gym.make("DiffDrive-v0"), n_steps=64, seed=seed + 10, device="cpu")
    other.save(path / "final_model.zip")
    record = {
        "command": f"diffdrive-train --seed {seed}",  # no task key: an older record, roam
        "timesteps": 4096,
        "seed": seed,
        "evaluations": [{"timesteps": t, "mean_return": r} for t, r in zip((2048, 4096), returns)],
    }
    if traction_model is not None:
        record["config"] = {"traction_model": traction_model}
    (path / "policy.json").write_text(json.dumps(record))
    return path


def _score_by_hand(model_path, version="v2"):
    """The roam/default table's statistic for one model, restated from the protocol."""
    from stable_baselines3 import PPO

    from baselines.benchmark.episode import run_episode
    from baselines.benchmark.protocol import PROTOCOLS, episode_tasks, protocol_tracks
    from baselines.metrics import roam_score_v2
    from baselines.ppo import export_actor

    actor = export_actor(PPO.load(model_path, device="cpu"), model_path.with_suffix(".npz"))
    full = PROTOCOLS[version][0]
    protocol = protocol_tracks(full, "roam")
    ref = full.reference("roam/default")
    scores = []
    for task in episode_tasks(["x"], protocol):
        if task.preset == "default" and task.episode == 0:
            task = type(task)(**{**task.__dict__, "seed": 20_000_000})
            raw = roam_score_v2(run_episode(task, actor).to_json()["metrics"])
            normalised = 100 * (raw - ref["random"]) / (ref["scripted"] - ref["random"])
            scores.append(max(-100.0, normalised))
    assert len(scores) == 2  # paper and clutter
    return float(np.mean(scores))


def test_curves_plot_the_records_numbers(tmp_path):
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    returns = {0: (10.0, 30.0), 1: (20.0, 10.0), 2: (60.0, 50.0)}
    runs = [_fake_run(tmp_path / f"s{s}", s, r) for s, r in returns.items()]
    out = tmp_path / "curves.png"
    tc.main(
        [*map(str, runs), "--out", str(out), "--episodes", "1", "--json", str(tmp_path / "c.json")]
    )
    assert out.stat().st_size > 20_000
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["task"] == "roam" and data["table"] == "roam/default"
    assert data["return"] == {
        "timesteps": [2048, 4096],
        "mean": [30.0, 30.0],
        "min": [10.0, 10.0],
        "max": [60.0, 50.0],
    }
    assert [r["score"]["timesteps"] for r in data["runs"]] == [[2048, 4096]] * 3
    # the score of run 1's final model, recomputed from the episodes' metrics
    assert data["runs"][1]["score"]["values"][1] == pytest.approx(
        _score_by_hand(runs[1] / "final_model.zip"), abs=1e-9
    )
    values = np.array([r["score"]["values"] for r in data["runs"]])
    assert data["score"]["mean"] == pytest.approx(values.mean(axis=0).tolist())
    assert data["score"]["max"] == pytest.approx(values.max(axis=0).tolist())
    # what the figure draws is those numbers: the mean lines of both panels
    fig = tc.plot(data, tmp_path / "again.png")
    left, right = fig.axes
    np.testing.assert_allclose(left.lines[0].get_ydata(), [30.0, 30.0])
    np.testing.assert_allclose(left.lines[0].get_xdata(), [0.002048, 0.004096])
    np.testing.assert_allclose(right.lines[0].get_ydata(), data["score"]["mean"])


def test_runs_of_different_steps_or_tasks_are_refused(tmp_path):
    runs = [
        {"run": "a", "return": {"timesteps": [1, 2], "values": [0.0, 1.0]}},
        {"run": "b", "return": {"timesteps": [1, 3], "values": [0.0, 1.0]}},
    ]
    with pytest.raises(ValueError, match="b has return at other steps than a"):
        tc.spread(runs, "return")
    assert tc.run_task({"command": "diffdrive-train --task nav --seed 1"}) == "nav"
    assert tc.run_task({"command": "diffdrive-train --task=nav"}) == "nav"
    assert tc.run_task({"task": "roam", "command": "--task nav"}) == "roam"
    with pytest.raises(ValueError, match="'walk' is not one of roam, nav"):
        tc.run_task({"task": "walk"})
    with pytest.raises(ValueError, match="no checkpoints"):
        tc.checkpoints(tmp_path, {"timesteps": 1})


def test_nav_checkpoints_are_scored_in_the_odometry_frame():
    tasks = tc.score_tasks("nav", "realistic", 2)
    assert {(t.track, t.preset, t.goal_frame) for t in tasks} == {("nav", "realistic", "odometry")}
    assert sorted({t.seed for t in tasks}) == [20_000_000, 20_000_001]
    assert len(tasks) == 4  # 2 scenes x 2 episodes
    with pytest.raises(ValueError, match="episodes must be 1 to 5"):
        tc.score_tasks("roam", "default", 6)


def test_a_copied_run_draws_one_curve(tmp_path):
    """Identical runs have no spread: min = mean = max."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    run = _fake_run(tmp_path / "s0", 0, (5.0, 7.0))
    (run / "final_model.zip").unlink()
    shutil.copytree(run, tmp_path / "s0b")
    data = tc.curves([run, tmp_path / "s0b"], episodes=1)
    assert data["score"]["min"] == data["score"]["mean"] == data["score"]["max"]
    assert data["score"]["timesteps"] == [2048]


def test_a_run_is_scored_by_the_protocol_of_the_physics_it_trained_on(tmp_path):
    """A split-model run (the trainer's default) is scored on protocol v3's episodes and
    references, a pivot-model run (or a record from before the option) on v2's; runs of both
    are refused together."""
    pytest.importorskip("stable_baselines3", reason=NEEDS_TRAIN)
    assert tc.run_protocol({}).name == "v2"
    assert tc.run_protocol({"config": {"traction_model": "pivot"}}).name == "v2"
    assert tc.run_protocol({"config": {"traction_model": "split"}}).name == "v3"
    with pytest.raises(ValueError, match="'grip' is not one of split, pivot"):
        tc.run_protocol({"config": {"traction_model": "grip"}})
    split = _fake_run(tmp_path / "split", 0, (1.0, 2.0), traction_model="split")
    (split / "checkpoints" / "ppo_2048_steps.zip").unlink()
    data = tc.curves([split], episodes=1)
    assert data["protocol"] == "v3" and data["runs"][0]["protocol"] == "v3"
    assert data["runs"][0]["score"]["values"] == [
        pytest.approx(_score_by_hand(split / "final_model.zip", "v3"), abs=1e-9)
    ]
    pivot = _fake_run(tmp_path / "pivot", 1, (1.0, 2.0))
    for path in (pivot / "checkpoints").iterdir():
        path.unlink()
    with pytest.raises(ValueError, match="different physics"):
        tc.curves([split, pivot], episodes=1)


def test_bad_run_folders_and_outputs_are_refused_before_any_checkpoint_is_scored(
    tmp_path, monkeypatch, capsys
):
    """A folder without a record (an interrupted run), a record of the wrong shape, or an
    output the end could not write: each was found only after every checkpoint was scored, or
    as a traceback (FileNotFoundError, AttributeError, KeyError: 'seed')."""
    scored = []
    monkeypatch.setattr(tc, "table_score", lambda *a, **k: scored.append(a) or 0.0)
    good = tmp_path / "good"
    (good / "checkpoints").mkdir(parents=True)
    (good / "checkpoints" / "ppo_2048_steps.zip").write_bytes(b"")
    record = {"seed": 0, "timesteps": 2048, "evaluations": [{"timesteps": 2048, "mean_return": 1}]}
    (good / "policy.json").write_text(json.dumps(record))
    cases = {
        "unfinished": (None, "no policy.json"),
        "listed": ("[]", "not a training record (a JSON object)"),
        "broken": ("{'seed': 0}", "policy.json: not a training record (Expecting property"),
        "noseed": (json.dumps({k: v for k, v in record.items() if k != "seed"}), "missing seed"),
    }
    for name, (content, match) in cases.items():
        (tmp_path / name).mkdir()
        if content is not None:
            (tmp_path / name / "policy.json").write_text(content)
        with pytest.raises(SystemExit):
            tc.main([str(good), str(tmp_path / name), "--out", str(tmp_path / "c.png")])
        assert match in capsys.readouterr().err, name
    for argv, match in [
        (["--out", "/proc/no/c.png"], "cannot create it"),
        (["--out", str(tmp_path / "c.png"), "--json", "/proc/no/c.json"], "cannot create it"),
        (["--out", str(tmp_path / "c.xyz")], "a picture's name ends in one of"),
    ]:
        with pytest.raises(SystemExit):
            tc.main([str(good), *argv])
        assert match in capsys.readouterr().err
    assert scored == []  # nothing was scored for any of them

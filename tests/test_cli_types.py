"""Every command refuses a non-positive count the same way (one shared argparse type)."""

import pytest

from baselines.benchmark.cli import main as bench
from benchmarks.deduction_bench import main as wrapper_bench
from benchmarks.deduction_demo import main as deduction_demo
from benchmarks.env_bench import main as env_bench
from diffdrive_env.demo import main as env_demo


@pytest.mark.parametrize(
    "main, argv",
    [
        (bench, ["--workers", "0"]),
        (bench, ["paper", "--steps", "0"]),
        (env_bench, ["--rounds", "0"]),
        (wrapper_bench, ["--steps", "0"]),
        (env_demo, ["--steps", "0"]),
        (deduction_demo, ["--steps", "0"]),
    ],
)
def test_non_positive_counts_are_refused_with_one_message(main, argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "must be at least 1, got 0" in capsys.readouterr().err


def _train(argv):
    from baselines.train import main

    return main(argv)


@pytest.mark.parametrize(
    "main, argv, message",
    [
        # a run replaces --out whole: the current folder was a traceback (an empty name)
        (bench, ["--out", "."], "is the current folder or one of its parents"),
        (bench, ["--out", ""], "the output folder's name is empty"),
        (bench, ["paper", "--out", ".."], "is the current folder or one of its parents"),
        (bench, ["--out", "{file}/sub"], "cannot be created: '{file}' is a file"),
        (bench, ["--episode-timeout", "inf"], "must be at most 1e+06 s"),
        (bench, ["--episode-timeout", "nan"], "must be > 0, got nan"),
        (bench, ["paper", "--seed", "-1"], "must be at least 0, got -1"),
        (env_demo, ["--seed", "-1"], "must be at least 0, got -1"),
        (deduction_demo, ["--seed", "-1"], "must be at least 0, got -1"),
        (env_demo, ["--out", "/proc/diffdrive"], "cannot create it"),
        (_train, ["--out", "{file}"], "is a file, not a folder"),
    ],
)
def test_bad_output_folders_seeds_and_timeouts_are_refused_before_any_work(
    main, argv, message, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    file = tmp_path / "afile"
    file.write_text("")
    with pytest.raises(SystemExit) as exit_info:
        main([a.format(file=file) for a in argv])
    assert exit_info.value.code == 2
    assert message.format(file=file) in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing was written


def test_a_folder_that_cannot_be_created_is_a_clear_error_of_the_benchmark(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench(["--quick", "--no-progress", "--no-builtins", "--controller", "random",
               "--track", "roam", "--out", "/proc/diffdrive/out"])  # fmt: skip
    assert exit_info.value.code == 2
    assert "cannot create '/proc/diffdrive/out.partial'" in capsys.readouterr().err


def test_training_refuses_a_folder_it_cannot_create_before_it_trains(capsys):
    pytest.importorskip("stable_baselines3")  # the train extra's check comes first
    with pytest.raises(SystemExit) as exit_info:
        _train(["--out", "/proc/diffdrive", "--timesteps", "2048"])
    assert exit_info.value.code == 2
    assert "--out '/proc/diffdrive': cannot create it" in capsys.readouterr().err

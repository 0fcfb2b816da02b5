"""The speed benchmark runs and reports the ratio to CartPole and the step's parts."""

from diffdrive_env.bench import main


def test_bench_reports_ratio_and_breakdown(capsys):
    main(["--steps", "30", "--rounds", "1", "--breakdown"])
    out = capsys.readouterr().out
    assert "ratio to CartPole-v1" in out
    for part in ("physics (world.step", "batched ray cast", "one pymunk query each", "env.step"):
        assert part in out, part

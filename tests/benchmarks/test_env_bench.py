"""The speed benchmark runs and reports the ratio to CartPole and the step's parts."""

from benchmarks.env_bench import main


def test_bench_reports_ratio_and_breakdown(capsys):
    main(["--steps", "30", "--rounds", "1", "--breakdown"])
    out = capsys.readouterr().out
    assert "ratio to CartPole-v1" in out
    parts = ("physics (world.step", "Chipmunk's solve", "batched ray cast", "one pymunk query")
    for part in (*parts, "env.step"):
        assert part in out, part


def test_vector_bench_reports_every_configuration_and_draws(tmp_path):
    from benchmarks import vector_bench as bench

    rates = bench.run("empty", robot_steps=40, rounds=1, sizes=(1, 2))
    assert set(rates) == {
        "CartPole-v1",
        "DiffDrive-v0",
        f"SyncVectorEnv x{bench.SYNC_SIZE}",
        "native x1",
        "native x1 + DeadReckoningVector",
        "native x2",
        "native x2 + DeadReckoningVector",
    }
    assert all(len(v) == 1 and v[0] > 0 for v in rates.values())
    text = bench.report(rates, floor_us=12.5)
    assert "x DiffDrive-v0" in text and "DeadReckoningVector on native x2" in text
    assert "12.5 us/robot-step" in text
    bench.plot(rates, str(tmp_path / "scaling.png"), floor_us=12.5)
    assert (tmp_path / "scaling.png").stat().st_size > 10_000


def test_vector_option_needs_no_plot_and_plot_needs_vector(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["--plot", "x.png"])
    assert "--plot goes with --vector" in capsys.readouterr().err


def test_bench_ends_with_this_processs_rss(capsys):
    import re
    import resource
    import sys

    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("reads /proc/self/statm")
    main(["--steps", "30", "--rounds", "1", "--scene", "empty"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    match = re.fullmatch(r"RSS at the end ([\d.]+) MB \(peak ([\d.]+) MB\)", last)
    assert match, last
    now, peak = float(match[1]), float(match[2])
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    import os

    assert abs(now - pages * os.sysconf("SC_PAGE_SIZE") / 1e6) < 20  # the same process
    assert now <= peak + 0.1
    assert abs(peak - resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e6) < 20


def test_vector_numbers_round_trip_through_json_and_replot_draws_them(tmp_path, capsys):
    import json
    import statistics

    import pytest

    from benchmarks import vector_bench as bench

    rates = bench.run("empty", robot_steps=40, rounds=2, sizes=(1, 2))
    bench.save_json(rates, str(tmp_path / "n.json"), 12.5, "empty")
    assert bench.load_json(str(tmp_path / "n.json")) == (rates, 12.5, "empty")
    main(["--replot", str(tmp_path / "n.json"), "--plot", str(tmp_path / "re.png")])
    assert "plot: " in capsys.readouterr().out and (tmp_path / "re.png").stat().st_size > 10_000
    fig = bench.plot(rates, str(tmp_path / "p.png"), 12.5, "empty")
    (ax,) = fig.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    native = lines["native batched env (DiffDrive-v0 batched)"]
    assert list(native.get_xdata()) == [1, 2]
    expected = [1e6 / statistics.median(rates[f"native x{n}"]) for n in (1, 2)]
    assert list(native.get_ydata()) == pytest.approx(expected)
    assert "empty scene" in ax.get_title()
    # the legend is outside the axes: it covers no line
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # the closed figure, drawn again with its saved layout
    canvas.draw()
    renderer = canvas.get_renderer()
    legend_box = fig.legends[0].get_window_extent(renderer)
    assert not legend_box.overlaps(ax.get_window_extent(renderer))
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "2"]
    # a file that is not such a record is an argparse error naming what is wrong
    for content, match in [
        ("{", "is not JSON"),
        ("[]", "holds no 'rates'"),
        (json.dumps({"rates": {"CartPole-v1": [1.0]}}), "lacks"),
        (json.dumps({"rates": {**rates, "native x1": [0]}}), "positive numbers"),
        (json.dumps({"rates": rates, "floor_us": -1}), "floor_us"),
        # records the plot could not draw (an IndexError, a KeyError, int('foo') before)
        (json.dumps({"rates": {k: v for k, v in rates.items() if "native" not in k}}), "xN"),
        (json.dumps({"rates": {**rates, "native xfoo": [1.0]}}), "'native xfoo'"),
        (json.dumps({"rates": {**rates, "native x8": [1.0]}}), "x8 + DeadReckoningVector"),
    ]:
        (tmp_path / "bad.json").write_text(content)
        with pytest.raises(SystemExit):
            main(["--replot", str(tmp_path / "bad.json"), "--plot", str(tmp_path / "x.png")])
        assert match in capsys.readouterr().err
    for argv in (["--json", "x.json"], ["--replot", "n.json"], ["--vector", "--replot", "n.json"]):
        with pytest.raises(SystemExit):
            main(argv)
    assert not (tmp_path / "x.png").exists()
    (tmp_path / "bad.json").write_bytes(b"\x80\x81")
    with pytest.raises(SystemExit):
        main(["--replot", str(tmp_path / "bad.json"), "--plot", str(tmp_path / "x.png")])
    assert "bad.json is not a text file" in capsys.readouterr().err
    # output paths are refused before a benchmark whose numbers they would lose
    for argv, match in [
        (["--vector", "--plot", str(tmp_path / "x.xyz")], "a picture's name ends in one of"),
        (["--vector", "--json", "/proc/no/x.json"], "cannot create it"),
        (["--vector", "--json", str(tmp_path)], "is a folder"),
    ]:
        with pytest.raises(SystemExit):
            main(argv)
        assert match in capsys.readouterr().err


def test_speed_table_prints_every_row(capsys):
    from benchmarks import speed_table

    speed_table.main(["--robot-steps", "200", "--rounds", "1", "--sizes", "1", "2", "--pairs", "2"])
    out = capsys.readouterr().out
    # the batched-over-single lines of both tasks, from interleaved pairs
    for name in ("DiffDrive-v0 (paper)", "DiffDriveNav-v0 (clutter)"):
        line = next(x for x in out.splitlines() if x.startswith(f"{name} batched x64 over"))
        median = float(line.split("median ")[1].split(" ")[0])
        assert median > 0 and line.endswith("2 pairs)")
    rows = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    names = [row.split(" | ")[0].lstrip("| ") for row in rows[1:]]
    assert names[0] == "CartPole-v1" and "DiffDriveNav-v0 batched x64" in names
    assert "DiffDrive-v0 batched x2 + DeadReckoningVector" in names
    assert rows[1].endswith("| 1.000 (1.000-1.000) |")  # CartPole against itself
    assert "load average (1 min):" in out

"""The instruction count: its child steps every env, and callgrind's counts order the wrappers."""

import shutil
import subprocess

import pytest

from benchmarks import instruction_count as ic


@pytest.mark.parametrize("name", list(ic.MAKERS))
def test_the_child_steps_every_env_through_an_episode_end(name, monkeypatch):
    steps, resets = [], []
    real = ic.MAKERS[name]

    def counting():
        env = real()
        step, reset = env.step, env.reset

        def counted(action):
            steps.append(action)
            return step(action)

        def counted_reset(**kwargs):
            resets.append(kwargs)
            return reset(**kwargs)

        env.step, env.reset = counted, counted_reset
        return env

    monkeypatch.setitem(ic.MAKERS, name, counting)
    ic.run_steps(name, 1200)
    assert len(steps) == ic.WARM_UP + 1200
    assert len(resets) > 2  # the two seeded ones, and at least one where an episode ended


def test_the_report_charges_each_wrapper_over_the_bare_step():
    out = ic.report({"CartPole-v1": 60e3, "DiffDrive-v0": 250e3, "pass-through wrapper": 250.5e3})
    assert "+500  (+0.2 % of DiffDrive-v0)" in out
    assert "CartPole-v1" in out.splitlines()[0] and "%" not in out.splitlines()[0]


def test_the_toggled_function_is_counted_over_callgrinds_compressed_names(tmp_path):
    out = tmp_path / "callgrind.out"
    out.write_text(
        "fn=(1) main\ncfn=(2) math_fsum\ncalls=1 10\n* 500\n"
        "fn=(3) import_something\ncfn=(2)\ncalls=2 7\n* 40\ncfn=(4) other\ncalls=5 1\n* 9\n"
    )
    assert ic.calls_of("math_fsum", str(out)) == 3
    assert ic.calls_of("other", str(out)) == 5
    assert ic.calls_of("main", str(out)) == 0  # defined, never called


def _fake_callgrind(monkeypatch, out: str) -> None:
    """``subprocess.run`` as ``count`` uses it, with callgrind writing ``out`` and reporting
    1,000 instructions."""

    def fake_run(command, **kwargs):
        if "--tool=callgrind" in command:
            path = next(a for a in command if a.startswith("--callgrind-out-file="))
            with open(path.partition("=")[2], "w") as f:
                f.write(out)
        return subprocess.CompletedProcess(command, 0, "", "==1== I   refs:      1,000\n")

    monkeypatch.setattr(ic.subprocess, "run", fake_run)


def test_a_count_whose_toggle_was_called_once_is_returned(monkeypatch):
    _fake_callgrind(monkeypatch, "fn=(1) a\ncfn=(2) math_fsum\ncalls=1 1\n* 1000\n")
    assert ic.count("DiffDrive-v0", 10, "valgrind") == 1_000


def test_a_count_whose_toggle_was_called_elsewhere_too_is_refused(monkeypatch):
    """Callgrind counts inside every call of the toggled function: a second caller (an import
    calling it) would be counted as steps, so the count is refused rather than returned."""
    _fake_callgrind(
        monkeypatch, "fn=(1) a\ncfn=(2) math_fsum\ncalls=1 1\nfn=(3) b\ncfn=(2)\ncalls=1 1\n"
    )
    with pytest.raises(RuntimeError, match="math_fsum was called 2 times"):
        ic.count("DiffDrive-v0", 10, "valgrind")


def test_a_count_that_never_saw_the_toggle_says_the_python_lacks_its_symbol(monkeypatch):
    _fake_callgrind(monkeypatch, "fn=(1) a\ncfn=(2) other\ncalls=1 1\n")
    with pytest.raises(RuntimeError, match="no call of math_fsum.*no symbol"):
        ic.count("DiffDrive-v0", 10, "valgrind")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_callgrind_counts_what_dead_reckoning_adds_to_a_step():
    """Two counts (two to three minutes: valgrind's start-up and the imports under it are
    most of it): the wrapper adds instructions, and fewer than a step of the env it wraps has."""
    valgrind = shutil.which("valgrind")
    bare = ic.count("DiffDrive-v0", 100, valgrind)
    wrapped = ic.count("DeadReckoning(DiffDrive-v0)", 100, valgrind)
    assert 1_000 < (wrapped - bare) / 100 < bare / 100 / 4  # instructions per step

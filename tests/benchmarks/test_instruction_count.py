"""The instruction count: its child steps every env, and callgrind's counts order the wrappers."""

import shutil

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


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_callgrind_counts_what_dead_reckoning_adds_to_a_step():
    """Two counts (about a minute: valgrind's start-up is most of it): the wrapper adds
    instructions, and fewer than a step of the env it wraps has."""
    valgrind = shutil.which("valgrind")
    bare = ic.count("DiffDrive-v0", 100, valgrind)
    wrapped = ic.count("DeadReckoning(DiffDrive-v0)", 100, valgrind)
    assert 1_000 < (wrapped - bare) / 100 < bare / 100 / 4  # instructions per step

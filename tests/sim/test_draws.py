"""The compiled draws of many generators are numpy's, to the bit, with the same states after."""

import copy
import pickle
import platform
import sys

import numpy as np
import pytest

from diffdrive_env.config import RangeSensorConfig
from diffdrive_env.sim import draws
from diffdrive_env.sim.sensors import draw_range_noise


def _numpy_draws(rngs, n, m):
    normals, uniforms = np.empty((len(rngs), n)), np.empty((len(rngs), m))
    for b, rng in enumerate(rngs):
        rng.standard_normal(out=normals[b])
        rng.random(out=uniforms[b])
    return normals, uniforms


def _same_states(ours, theirs) -> bool:
    return all(
        np.array_equal(a.bit_generator.random_raw(4), b.bit_generator.random_raw(4))
        for a, b in zip(ours, theirs)
    )


def test_the_compiled_draws_run_here():
    """Linux and macOS on x86-64 and 64-bit ARM use the compiled draws (no silent fallback)."""
    if sys.platform not in ("linux", "darwin") or platform.machine() not in (
        "x86_64", "aarch64", "arm64"
    ):  # fmt: skip
        pytest.skip("the compiled draws are checked on Linux and macOS, x86-64 and ARM64")
    assert draws.matches_numpy()


@pytest.mark.parametrize("n, m", [(32, 0), (0, 16), (7, 7), (1, 300)])
def test_a_table_draws_numpys_bits_step_after_step(n, m):
    kinds = draws.BIT_GENERATORS  # numpy's five, mixed in one list

    def generators():
        return [np.random.Generator(kinds[s % len(kinds)](s)) for s in range(12)]

    ours, theirs = generators(), generators()
    table = draws.GeneratorDraws()
    for _ in range(400):  # about 400 x 12 x n normals: many off the ziggurat's fast path
        normals, uniforms = np.empty((12, n)), np.empty((12, m))
        assert table.fill(ours, normals, uniforms)
        want = _numpy_draws(theirs, n, m)
        assert normals.tobytes() == want[0].tobytes() and uniforms.tobytes() == want[1].tobytes()
    assert _same_states(ours, theirs)
    # a sub-list (some robots resetting) and a list of other generators: looked up again
    normals = np.empty((3, n))
    assert table.fill(ours[2:5], normals, np.empty((3, 0)))
    assert normals.tobytes() == _numpy_draws(theirs[2:5], n, 0)[0].tobytes()
    fresh = [np.random.default_rng(99), np.random.default_rng(98)]
    normals = np.empty((2, n))
    assert table.fill(fresh, normals, np.empty((2, 0)))
    want = _numpy_draws([np.random.default_rng(99), np.random.default_rng(98)], n, 0)[0]
    assert normals.tobytes() == want.tobytes()


def test_a_bit_generator_that_is_not_numpys_is_left_to_numpy():
    class Mine(np.random.PCG64):
        pass

    rngs = [np.random.default_rng(1), np.random.Generator(Mine(2))]
    before = [r.bit_generator.state for r in rngs]
    assert not draws.GeneratorDraws().fill(rngs, np.empty((2, 4)), np.empty((2, 4)))
    assert not draws.fill(rngs, np.empty((2, 4)), np.empty((2, 4)))
    assert [r.bit_generator.state for r in rngs] == before  # nothing drawn
    cfg = RangeSensorConfig(range_noise_std=0.05, dropout=0.1)
    twins = [np.random.default_rng(1), np.random.Generator(Mine(2))]
    got = draw_range_noise(cfg, rngs, 8, draws.GeneratorDraws())
    want = draw_range_noise(cfg, twins, 8)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(got, want))


def test_the_sensor_draws_are_the_same_with_and_without_the_table():
    cfg = RangeSensorConfig(range_noise_std=0.05, dropout=0.1)
    ours = [np.random.default_rng(s) for s in range(64)]
    theirs = [np.random.default_rng(s) for s in range(64)]
    table = draws.GeneratorDraws()
    for _ in range(50):
        got = draw_range_noise(cfg, ours, 32, table)
        want = draw_range_noise(cfg, theirs, 32)
        assert got[0].shape == (64, 32) and got[1].shape == (64, 32)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, want))
    assert _same_states(ours, theirs)


def test_a_copied_table_starts_empty():
    """Addresses belong to one process's objects: a copied or unpickled table looks its
    generators up again, and draws from the copies' generators, not the original's."""
    table = draws.GeneratorDraws()
    rngs = [np.random.default_rng(s) for s in range(3)]
    assert table.fill(rngs, np.empty((3, 4)), np.empty((3, 0)))
    for clone, copies in (
        copy.deepcopy((table, rngs)),
        pickle.loads(pickle.dumps((table, rngs))),
    ):
        assert clone._rngs == [] and clone._addresses is None
        before = [r.bit_generator.state for r in rngs]
        normals = np.empty((3, 4))
        assert clone.fill(copies, normals, np.empty((3, 0)))
        assert [r.bit_generator.state for r in rngs] == before  # the original's are untouched
        twins = [np.random.default_rng(s) for s in range(3)]
        _numpy_draws(twins, 4, 0)  # the draws the original made
        assert normals.tobytes() == _numpy_draws(twins, 4, 0)[0].tobytes()

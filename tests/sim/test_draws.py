"""The compiled draws of many generators are numpy's, to the bit, with the same states after."""

import copy
import pickle
import platform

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
    """x86-64 uses the compiled draws (no silent fallback); elsewhere numpy's calls run."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        assert not draws.matches_numpy()
        pytest.skip("the compiled draws run on x86-64 only")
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
    copies_of = [copy.deepcopy((table, rngs))]
    copies_of += [pickle.loads(pickle.dumps((table, rngs), protocol=p)) for p in range(6)]
    for clone, copies in copies_of:
        assert clone._bits == [] and clone._addresses is None
        before = [r.bit_generator.state for r in rngs]
        normals = np.empty((3, 4))
        assert clone.fill(copies, normals, np.empty((3, 0)))
        assert [r.bit_generator.state for r in rngs] == before  # the original's are untouched
        twins = [np.random.default_rng(s) for s in range(3)]
        _numpy_draws(twins, 4, 0)  # the draws the original made
        assert normals.tobytes() == _numpy_draws(twins, 4, 0)[0].tobytes()


def test_a_generator_given_a_new_bit_generator_is_looked_up_again():
    """The table keys on the bit generators, not the Generator objects: re-initialising a
    generator in place draws from its new bit generator, and the old one is left alone."""
    rngs = [np.random.default_rng(1), np.random.default_rng(2)]
    table = draws.GeneratorDraws()
    assert table.fill(rngs, np.empty((2, 8)), np.empty((2, 0)))
    old = rngs[1].bit_generator
    before = old.state
    rngs[1].__init__(np.random.PCG64(5))
    normals = np.empty((2, 8))
    assert table.fill(rngs, normals, np.empty((2, 0)))
    assert old.state == before
    assert normals[1].tobytes() == np.random.default_rng(5).standard_normal(8).tobytes()


def test_arrays_the_kernel_cannot_write_safely_and_generator_subclasses_are_refused():
    class Drawing(np.random.Generator):
        def standard_normal(self, *args, **kwargs):
            raise AssertionError("overridden")

    rngs = [np.random.default_rng(s) for s in range(4)]
    states = [r.bit_generator.state for r in rngs]
    big = np.zeros((8, 5))
    for normals, uniforms in (
        (big[:1], np.empty((4, 0))),  # fewer rows than generators
        (np.empty((4, 5), dtype=np.float32), np.empty((4, 0))),
        (big[::2], np.empty((4, 0))),  # not contiguous
        (np.empty((4, 5)), np.empty((3, 2))),
        (np.empty(4), np.empty((4, 0))),
    ):
        assert not draws.fill(rngs, normals, uniforms)
        assert not draws.GeneratorDraws().fill(rngs, normals, uniforms)
    read_only = np.empty((4, 5))
    read_only.flags.writeable = False
    assert not draws.fill(rngs, read_only, np.empty((4, 0)))
    assert not big.any() and [r.bit_generator.state for r in rngs] == states
    mixed = [*rngs[:3], Drawing(np.random.PCG64(3))]
    assert not draws.fill(mixed, np.empty((4, 5)), np.empty((4, 0)))


def test_a_sub_list_does_not_replace_the_kept_addresses():
    """Robots resetting draw from a few of the generators: looked up on the spot, while the
    whole list's addresses stay kept for the next step."""
    rngs = [np.random.default_rng(s) for s in range(6)]
    table = draws.GeneratorDraws()
    assert table.fill(rngs, np.empty((6, 3)), np.empty((6, 0)))
    kept = table._addresses
    assert table.fill(rngs[1:3], np.empty((2, 3)), np.empty((2, 0)))
    assert table._addresses is kept and len(table._bits) == 6

"""deduction.pyhypot: CPython's math.hypot, compiled, to the bit."""

import math
import sys

import numpy as np
import pytest

from deduction import pyhypot

pytestmark = pytest.mark.skipif(
    sys.version_info < (3, 11), reason="Python 3.10 writes hypot's algorithm another way"
)


def test_equals_math_hypot_where_the_c_library_does_not():
    rng = np.random.default_rng(7)
    n = 100_000
    metres = rng.uniform(-8.0, 8.0, (2, n))
    wide = rng.standard_normal((2, n)) * 10.0 ** rng.uniform(-250, 250, (2, n))
    xs, ys = np.concatenate([metres, wide], axis=1).tolist()
    ours = np.array([pyhypot.hypot(x, y) for x, y in zip(xs, ys)])
    python = np.array([math.hypot(x, y) for x, y in zip(xs, ys)])
    assert ours.tobytes() == python.tobytes()
    # the C library's hypot, off by an ulp for about 0.6 % of these differences of positions
    # (the figure the docs quote), so the comparison above can tell the two apart
    libm = np.hypot(xs[:n], ys[:n])
    assert 0.003 < np.mean(libm != python[:n]) < 0.012


def test_equals_math_hypot_on_subnormals():
    """Below 2**-1024 CPython neither scales by a power of two nor agrees between versions (3.11
    divides by the larger, 3.12 rescales both first): a robot creeping from the origin moves by
    such distances (a command of 1e-310 is inside the action space)."""
    rng = np.random.default_rng(8)
    n = 100_000
    tiny = rng.standard_normal((2, n)) * 10.0 ** rng.uniform(-323, -305, (2, n))
    tiny[1, : n // 10] = 0.0
    xs, ys = tiny.tolist()
    ours = np.array([pyhypot.hypot(x, y) for x, y in zip(xs, ys)])
    python = np.array([math.hypot(x, y) for x, y in zip(xs, ys)])
    assert np.isfinite(ours).all()
    assert ours.tobytes() == python.tobytes()


@pytest.mark.parametrize(
    "x, y",
    [(0.0, 0.0), (-0.0, 3.0), (3.0, -4.0), (1e308, 1e308), (1e-300, 3e-300), (7.0, 0.0),
     (5e-324, 0.0), (5e-324, 5e-324), (1e-310, -1e-310), (2.0**-1024, 1e-320)],
)  # fmt: skip
def test_the_edges(x, y):
    assert pyhypot.hypot(x, y) == math.hypot(x, y)


def test_inf_and_nan_as_python():
    assert pyhypot.hypot(math.inf, math.nan) == math.inf
    assert math.isnan(pyhypot.hypot(math.nan, 1.0))


def test_the_self_check_passes_here():
    assert pyhypot.matches_python()

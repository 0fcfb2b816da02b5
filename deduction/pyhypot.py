"""CPython's ``math.hypot`` of two numbers, compiled: the same bits inside numba kernels.

CPython (3.11 and later) does not call the C library's ``hypot``: it scales by a power of two,
squares and sums without loss, takes the square root and corrects it once (``vector_norm`` in
``Modules/mathmodule.c``), which is correctly rounded in nearly every case. The C library's
``hypot`` (numpy's, numba's ``math.hypot``) differs from it in the last bit for about 0.6 % of
differences of arena positions (``tests/deduction/test_pyhypot.py``), so a kernel that must
reproduce the Python floats of the env's published numbers calls ``hypot`` here.
``matches_python()`` checks it against ``math.hypot`` on a fixed sample at first use (Python
3.10 writes the algorithm another way, which may round differently); callers keep their Python
path where it fails.

Subnormal arguments are in it too: a robot that creeps from the origin moves by subnormal
distances, where CPython 3.11 (and 3.10) divide by the larger argument and 3.12 and later
rescale both to normal numbers first; ``hypot`` does what the running interpreter does.
"""

from __future__ import annotations

import math
import sys
from functools import lru_cache

import numpy as np

_SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two halves
DBL_MIN = sys.float_info.min  # the smallest normal double, 2**-1022
# frexp's exponent of x is below -1023 exactly when x < 2**-1024: there CPython does not scale
_SMALLEST_SCALED = 2.0**-1024
_RESCALES_SUBNORMALS = sys.version_info >= (3, 12)


def _exact_square(x: float) -> tuple[float, float]:
    """x * x as hi + lo exactly (Dekker's product; CPython's fma gives the same two numbers)."""
    t = x * _SPLIT
    hi = t - (t - x)
    lo = x - hi
    z = x * x
    return z, (((hi * hi - z) + hi * lo) + lo * hi) + lo * lo


def _scaled_hypot(x: float, y: float, top: float) -> float:
    """``hypot`` of x, y >= 0 whose larger, ``top``, is normal or nearly: CPython's scaling by a
    power of two, lossless squares and sums, the square root and its correction."""
    _, exponent = math.frexp(top)
    scale = math.ldexp(1.0, -exponent)
    total, low, carry = 1.0, 0.0, 0.0  # 1 + the sum of squares, and its two error terms
    for v in (x * scale, y * scale):  # lossless scaling
        hi, lo = _exact_square(v)
        s = total + hi  # lossless addition (|total| >= |hi|)
        carry += (total - s) + hi
        total = s
        low += lo
    h = math.sqrt(total - 1.0 + (low + carry))
    hi, lo = _exact_square(h)
    s = total - hi
    carry += (total - s) - hi
    total = s
    low -= lo
    h += (total - 1.0 + (low + carry)) / (2.0 * h)  # the differential correction
    return h / scale


def hypot(x: float, y: float) -> float:
    """sqrt(x*x + y*y) as CPython's ``math.hypot(x, y)`` computes it, to the bit."""
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    top = x if x > y else y
    if top == 0.0:
        return top
    if top >= _SMALLEST_SCALED:
        return _scaled_hypot(x, y, top)
    # Below, the power of two that would scale ``top`` up overflows. CPython 3.12 and later
    # rescale both to normal numbers first; 3.11 divides them by the larger instead.
    if _RESCALES_SUBNORMALS:
        return DBL_MIN * _scaled_hypot(x / DBL_MIN, y / DBL_MIN, top / DBL_MIN)
    total, carry = 1.0, 0.0
    for v in (x / top, y / top):
        v = v * v
        s = total + v
        carry += (total - s) + v
        total = s
    return top * math.sqrt(total - 1.0 + carry)


try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the Python runs the same math
    numba = None

if numba is not None:
    _exact_square = numba.njit(cache=True, nogil=True, inline="always")(_exact_square)
    _scaled_hypot = numba.njit(cache=True, nogil=True, inline="always")(_scaled_hypot)
    hypot = numba.njit(cache=True, nogil=True)(hypot)


def _sample() -> tuple[np.ndarray, np.ndarray]:
    """Fixed pairs over the magnitudes that occur and far beyond, with the special values."""
    rng = np.random.default_rng(20260101)
    n = 20_000
    scale = 10.0 ** rng.uniform(-300, 300, (2, n))
    wide = rng.standard_normal((2, n)) * scale
    metres = rng.uniform(-8.0, 8.0, (2, n))
    # subnormal and nearly subnormal pairs, where CPython's versions differ (hypot's last branch)
    tiny = rng.standard_normal((2, n)) * 10.0 ** rng.uniform(-323, -305, (2, n))
    special = np.array(
        [[0.0, -0.0, 3.0, 1e308, math.inf, math.nan, 1.0, 5e-300],
         [0.0, 4.0, -0.0, 1e308, 1.0, -math.inf, math.nan, 7e-300]]
    )  # fmt: skip
    pairs = np.concatenate([wide, metres, tiny, special], axis=1)
    return pairs[0].copy(), pairs[1].copy()


def _bits(values: list[float]) -> bytes:
    return np.array(values, dtype=np.float64).tobytes()


@lru_cache(maxsize=1)
def matches_python() -> bool:
    """Whether ``hypot`` equals this interpreter's ``math.hypot`` on a fixed sample of pairs
    (computed once per process)."""
    xs, ys = _sample()
    ours = [hypot(x, y) for x, y in zip(xs.tolist(), ys.tolist())]
    python = [math.hypot(x, y) for x, y in zip(xs.tolist(), ys.tolist())]
    return _bits(ours) == _bits(python)

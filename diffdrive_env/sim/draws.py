"""Standard normal and uniform draws of many numpy generators in one compiled pass.

The batched env draws every robot's range noise from that robot's own generator (env i's
results are those of ``gym.make`` with its seed), one numpy call per generator and step, most
of whose cost is the call itself. ``fill`` makes the same draws in one numba kernel
that calls each generator's bit generator through its C interface (``BitGenerator.ctypes``:
the state and the ``next_uint64`` and ``next_double`` functions numpy's own distributions call)
and runs numpy's algorithms: ``random_standard_normal`` (the ziggurat of
numpy/random/src/distributions/distributions.c, with numpy's tables as numba carries them for
its own ``Generator`` support) and ``next_double`` for ``random``. The draws and the generators'
states after them are numpy's to the bit: ``matches_numpy()`` checks that at first use, for
each of numpy's bit generators, and where it fails (or numba is missing) ``fill`` returns False
and the caller draws with numpy. Only on x86-64: where the C compiler may fuse numpy's
``(a - b) * u + c`` into one multiply-add (64-bit ARM's compilers do by default, numba does
not), a rare draw on the ziggurat's edge could differ, too rarely for that check to see. The
kernel does not take a generator's lock (numpy's calls do): a generator must not be drawn from
by another thread meanwhile, as the envs never do.
"""

from __future__ import annotations

import ctypes
import operator
import platform
from functools import lru_cache

import numpy as np

try:
    import numba
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic
    from numba.np.random._constants import (
        fi_double,
        ki_double,
        wi_double,
        ziggurat_nor_inv_r,
        ziggurat_nor_r,
    )
except ImportError:  # pragma: no cover - numba is a dependency; numpy draws instead
    numba = None

# numpy's own bit generators: their C functions are the same for every instance of a class
BIT_GENERATORS = (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox,
                  np.random.SFC64)  # fmt: skip
_FUNCTIONS: dict[type, tuple[int, int]] = {}

if numba is not None:
    _u64 = ir.IntType(64)

    def _call(builder, address, result, state):
        fnty = ir.FunctionType(result, [_u64])
        return builder.call(builder.inttoptr(address, fnty.as_pointer()), [state])

    @intrinsic
    def _next_uint64(typingctx, fn, state):
        """``uint64_t next_uint64(void *state)`` at address ``fn``."""

        def codegen(context, builder, sig, args):
            return _call(builder, args[0], _u64, args[1])

        return types.uint64(types.uint64, types.uint64), codegen

    @intrinsic
    def _next_double(typingctx, fn, state):
        """``double next_double(void *state)`` at address ``fn``."""

        def codegen(context, builder, sig, args):
            return _call(builder, args[0], ir.DoubleType(), args[1])

        return types.float64(types.uint64, types.uint64), codegen

    @numba.njit(cache=True)
    def _standard_normal(u64, dbl, state):  # pragma: no cover - compiled
        """numpy's ``random_standard_normal`` (the ziggurat), line for line."""
        while True:
            r = _next_uint64(u64, state)
            idx = r & 0xFF
            r >>= 8
            sign = r & 0x1
            rabs = (r >> 1) & 0x000FFFFFFFFFFFFF
            x = rabs * wi_double[idx]
            if sign & 0x1:
                x = -x
            if rabs < ki_double[idx]:
                return x  # 99.3 % of the draws
            if idx == 0:
                while True:
                    xx = -ziggurat_nor_inv_r * np.log1p(-_next_double(dbl, state))
                    yy = -np.log1p(-_next_double(dbl, state))
                    if yy + yy > xx * xx:
                        if (rabs >> 8) & 0x1:
                            return -(ziggurat_nor_r + xx)
                        return ziggurat_nor_r + xx
            elif (fi_double[idx - 1] - fi_double[idx]) * _next_double(
                dbl, state
            ) + fi_double[idx] < np.exp(-0.5 * x * x):
                return x

    @numba.njit(cache=True)  # holding the GIL: numpy's calls hold the generator's lock
    def _fill(functions, states, normals, uniforms):  # pragma: no cover - compiled
        for b in range(states.shape[0]):
            u64, dbl, state = functions[b, 0], functions[b, 1], states[b]
            for k in range(normals.shape[1]):
                normals[b, k] = _standard_normal(u64, dbl, state)
            for k in range(uniforms.shape[1]):
                uniforms[b, k] = _next_double(dbl, state)


def _functions(kind: type, interface) -> tuple[int, int]:
    if kind not in _FUNCTIONS:
        address = ctypes.cast(interface.next_uint64, ctypes.c_void_p).value
        _FUNCTIONS[kind] = (address, ctypes.cast(interface.next_double, ctypes.c_void_p).value)
    return _FUNCTIONS[kind]


def _addresses(bits: list) -> tuple[np.ndarray, np.ndarray]:
    """The functions (B, 2) and state (B,) addresses of bit generators of numpy's own kinds."""
    interfaces = [b.ctypes for b in bits]
    states = np.array([i.state_address for i in interfaces], dtype=np.uint64)
    pairs = [_functions(type(b), i) for b, i in zip(bits, interfaces)]
    return np.array(pairs, dtype=np.uint64).reshape(len(bits), 2), states


def _outputs_fit(rngs, normals: np.ndarray, uniforms: np.ndarray) -> bool:
    """Whether the kernel may write ``normals`` and ``uniforms``: one row per generator, float64,
    C-contiguous and writeable (numba checks no bounds)."""
    return all(
        type(a) is np.ndarray
        and a.ndim == 2
        and len(a) == len(rngs)
        and a.dtype == np.float64
        and a.flags.c_contiguous
        and a.flags.writeable
        for a in (normals, uniforms)
    )


class GeneratorDraws:
    """``fill`` for a caller that draws from the same generators step after step (the batched
    env's robots): the C addresses of their bit generators are looked up once and kept while
    the same bit generators are passed (the table keeps them alive, so an address never
    outlives its bit generator; a generator given a new bit generator is looked up again).
    Another list (a few robots resetting) is looked up without replacing a longer kept one. A
    copied or unpickled table starts empty: addresses belong to one process's objects."""

    def __init__(self) -> None:
        self._bits: list = []
        self._addresses: tuple[np.ndarray, np.ndarray] | None = None

    def fill(self, rngs: list, normals: np.ndarray, uniforms: np.ndarray) -> bool:
        """As the module's ``fill``."""
        if numba is None or not _outputs_fit(rngs, normals, uniforms) or not matches_numpy():
            return False
        if not all(type(rng) is np.random.Generator for rng in rngs):
            return False  # a subclass may draw otherwise
        bits = [rng.bit_generator for rng in rngs]
        if len(bits) == len(self._bits) and all(map(operator.is_, bits, self._bits)):
            addresses = self._addresses
        elif all(type(b) in BIT_GENERATORS for b in bits):
            addresses = _addresses(bits)
            if len(bits) >= len(self._bits):
                self._bits, self._addresses = bits, addresses
        else:
            return False
        _fill(*addresses, normals, uniforms)
        return True

    def __reduce__(self):
        return (GeneratorDraws, ())


def fill(rngs, normals: np.ndarray, uniforms: np.ndarray) -> bool:
    """Row b of ``normals`` (B, n) float64 then row b of ``uniforms`` (B, m) float64 drawn from
    ``rngs[b]`` in place, as ``standard_normal(out=normals[b])`` then ``random(out=uniforms[b])``
    would draw them, in one compiled pass; False (nothing drawn) where that is not available: no
    numba, arrays of another shape or kind, a generator that is not a plain
    ``np.random.Generator`` on one of numpy's bit generators, or compiled draws that differ from
    numpy's here (``matches_numpy``)."""
    return GeneratorDraws().fill(rngs, normals, uniforms)


@lru_cache(maxsize=1)
def matches_numpy() -> bool:
    """Whether the compiled draws equal numpy's, bit for bit, with the same generator states
    after them (the next raw outputs equal): 16 generators of each of numpy's bit generators,
    4,000 normals (about 30 drawn off the ziggurat's fast path) and 500 uniforms each."""
    if numba is None or platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    for kind in BIT_GENERATORS:
        ours = [np.random.Generator(kind(seed)) for seed in range(16)]
        theirs = [np.random.Generator(kind(seed)) for seed in range(16)]
        normals, uniforms = np.empty((16, 4000)), np.empty((16, 500))
        _fill(*_addresses([g.bit_generator for g in ours]), normals, uniforms)
        for b, rng in enumerate(theirs):
            same = normals[b].tobytes() == rng.standard_normal(4000).tobytes()
            same = same and uniforms[b].tobytes() == rng.random(500).tobytes()
            after = ours[b].bit_generator.random_raw(8), rng.bit_generator.random_raw(8)
            if not same or not np.array_equal(*after):  # the same state after the draws
                return False
    return True

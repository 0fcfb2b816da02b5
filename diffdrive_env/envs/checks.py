"""Checks of what a user hands an env at every step: actions must be real numbers.

``np.asarray(action, dtype=float)`` alone lets through what is not a number a controller
meant: a complex action loses its imaginary part (with only a ``ComplexWarning``), ``"0.5"``
parses as 0.5, ``True`` becomes 1.0, and an object array of anything ``float()`` accepts
passes. Both envs and the batched env call ``check_actions`` first, before anything changes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# numpy dtype kinds of real numbers: signed and unsigned integers, floats.
REAL_KINDS = "iuf"
_KIND_NAMES = {
    "b": "bool",
    "c": "complex",
    "U": "string",
    "S": "bytes",
    "O": "object",
    "V": "structured",
    "M": "datetime",
    "m": "timedelta",
}


class InputTypeError(TypeError, ValueError):
    """A value of the wrong type: a ``TypeError`` as Gymnasium raises for one, and a
    ``ValueError`` as the DiffDrive contract promises for bad input (either ``except`` catches
    it; numpy's ``AxisError`` is a ``ValueError`` and an ``IndexError`` the same way)."""


def _has_bool(value: Any) -> bool:
    """Whether a (nested) list or tuple holds a bool: numpy turns ``[True, 0.5]`` into floats."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


def shown(value: Any) -> str:
    """A one-line, bounded repr of what was given, for an error message."""
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 120 else text[:117] + "..."


def check_actions(action: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``action`` as a float64 array of ``shape``, or an error that says what was given.

    Refused with ``InputTypeError`` (a ``ValueError`` and a ``TypeError``): bool, complex,
    string, bytes and object arrays (and lists holding any of them), and a scalar where an
    array is wanted (Gymnasium's vector envs cannot iterate over one: ``TypeError``). A wrong
    shape or a non-finite value is left to the caller (``ValueError``). ``what`` names the
    argument and its layout in messages, e.g. ``"action (left, right)"``. A Python int too
    large for a float64 is a ``ValueError``.
    """
    allowed = f"allowed: real numbers (int or float) of shape {shape}"
    arr = action if isinstance(action, np.ndarray) else None
    if arr is None:
        if _has_bool(action):
            raise InputTypeError(f"{what} must not hold bools, got {shown(action)}; {allowed}")
        try:
            arr = np.asarray(action)
        except (TypeError, ValueError) as e:  # ragged lists
            raise InputTypeError(
                f"{what} is not an array of numbers, got {shown(action)} ({e}); {allowed}"
            ) from None
        if arr.dtype == object and all(type(v) in (int, float) for v in arr.flat):
            try:  # Python ints beyond int64 (and floats beside them)
                arr = arr.astype(np.float64)
            except OverflowError:  # and beyond float64's range
                raise ValueError(
                    f"{what} must be finite numbers, got {shown(action)}: an int beyond "
                    f"float64's range (about 1.8e308 in size); {allowed}"
                ) from None
    kind = arr.dtype.kind
    if kind not in REAL_KINDS:
        name = _KIND_NAMES.get(kind, str(arr.dtype))
        raise InputTypeError(
            f"{what} must be real numbers, got {name} values (dtype {arr.dtype}): "
            f"{shown(action)}; {allowed}"
        )
    if arr.ndim == 0 and shape:
        raise InputTypeError(
            f"{what} must be an array of shape {shape}, got the scalar {shown(action)} "
            f"(shape ()); {allowed}"
        )
    return arr.astype(np.float64, copy=False)

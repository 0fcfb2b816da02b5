"""The one check of numeric parameters, shared by every package of the project.

Python and numpy scalars are accepted alike (``0.5``, ``np.float32(0.5)``, ``np.int64(3)``);
bools (Python's and numpy's) are refused although Python counts ``True`` as the integer 1: a
flag passed where a number belongs is a mistake, never a value. Strings, ``None``, arrays
(also 0-d ones) and complex numbers are refused too. Every message names the parameter, says
what it got (value and type) and what is allowed. ``diffdrive_env.config``, ``calibrate``,
``umbmark``, the kinematics and the envs' own arguments call these.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np


def _got(value: Any) -> str:
    text = repr(value)
    text = text if len(text) <= 80 else text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def real_number(value: Any, name: str, *, allow_inf: bool = False, unit: str = "") -> float:
    """``value`` as a Python float, or a ``ValueError`` naming ``name``.

    NaN is refused; so are infinities unless ``allow_inf`` (then both signs pass: the caller
    checks the range). ``unit`` (e.g. ``"rad/s"``) goes into the message.

    >>> real_number(np.float32(0.5), "min_speed")
    0.5
    >>> real_number(True, "min_speed")
    Traceback (most recent call last):
    ...
    ValueError: min_speed must be a number, got True (bool); a bool is not a number here
    """
    units = f" [{unit}]" if unit else ""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(
            f"{name} must be a number{units}, got {_got(value)}; a bool is not a number here"
        )
    if not isinstance(value, numbers.Real):
        raise ValueError(
            f"{name} must be a number{units}, got {_got(value)}; allowed: int, float or a "
            "numpy integer or floating scalar"
        )
    try:
        number = float(value)
    except OverflowError:  # an int beyond float64's range
        raise ValueError(
            f"{name} must be a finite number{units}, got an int of {int(value).bit_length()} "
            "bits (float64 holds up to 1024)"
        ) from None
    if math.isnan(number):
        raise ValueError(f"{name} must be a number{units}, got NaN ({value!r})")
    if math.isinf(number) and not allow_inf:
        raise ValueError(f"{name} must be a finite number{units}, got {value!r}")
    return number


def integer(value: Any, name: str, low: int | None = None, high: int | None = None) -> int:
    """``value`` as a Python int within [low, high] (either bound optional), or a
    ``ValueError`` naming ``name``. Integral floats (``3.0``) are refused: say ``3``.

    >>> integer(np.int64(3), "runs", 1)
    3
    """
    span = (
        f" in [{low}, {high}]"
        if low is not None and high is not None
        else f" >= {low}"
        if low is not None
        else f" <= {high}"
        if high is not None
        else ""
    )
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an int{span}, got {_got(value)}")
    number = int(value)
    if (low is not None and number < low) or (high is not None and number > high):
        raise ValueError(f"{name} must be an int{span}, got {number!r}")
    return number

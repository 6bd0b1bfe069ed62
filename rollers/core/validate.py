"""Argument checks with messages that say what was expected (in the spirit of scipy)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


class InputError(ValueError):
    """Bad user input: a wrong parameter, a malformed table or an unreadable file.

    The CLI turns it into a one-line message and a non-zero exit, without a traceback.
    """


def _as_float(name: str, value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if math.isnan(number):
        raise InputError(f"{name} must be a number, got NaN")
    return number


def check_positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float after checking it is > 0 (or >= 0 with ``allow_zero``)."""
    number = _as_float(name, value)
    if allow_zero and number < 0:
        raise InputError(f"{name} must be >= 0, got {number:g}")
    if not allow_zero and number <= 0:
        raise InputError(f"{name} must be > 0, got {number:g}")
    if math.isinf(number):
        raise InputError(f"{name} must be finite, got {number:g}")
    return number


def check_in_range(
    name: str, value: object, low: float, high: float, *, inclusive: bool = True
) -> float:
    """Return ``value`` as a float after checking ``low <= value <= high``."""
    number = _as_float(name, value)
    ok = low <= number <= high if inclusive else low < number < high
    if not ok:
        brackets = "[]" if inclusive else "()"
        raise InputError(
            f"{name} must be in {brackets[0]}{low:g}, {high:g}{brackets[1]}, got {number:g}"
        )
    return number


def check_probability(name: str, value: object) -> float:
    """Return ``value`` as a float in [0, 1]."""
    return check_in_range(name, value, 0.0, 1.0)


def check_finite(name: str, array: np.ndarray) -> np.ndarray:
    """Raise if ``array`` holds NaN or infinity, saying how many and where the first is."""
    import numpy as np  # here: the command line imports this module to build its menu

    array = np.asarray(array)
    bad = ~np.isfinite(array)
    if bad.any():
        first = np.unravel_index(np.argmax(bad), array.shape)
        raise InputError(
            f"{name} holds {int(bad.sum())} non-finite value(s), first at index "
            f"{tuple(int(i) for i in first)}"
        )
    return array

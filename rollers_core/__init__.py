"""Shared plumbing of the roller toolkit: atomic file writes and argument checks.

Every other package may import this one; it imports none of them. It holds no physics.
"""

from rollers_core.files import atomic_output
from rollers_core.validate import (
    InputError,
    check_finite,
    check_in_range,
    check_positive,
    check_probability,
)

__version__ = "0.1.0"

__all__ = [
    "InputError",
    "__version__",
    "atomic_output",
    "check_finite",
    "check_in_range",
    "check_positive",
    "check_probability",
]

"""Shared plumbing of the roller toolkit: atomic file writes and argument checks.

Every other package may import this one; it imports none of them. It holds no physics.
"""

from rollers import __version__
from rollers.core.files import (
    atomic_folder,
    atomic_output,
    atomic_outputs,
    check_output_path,
    folder_lock,
)
from rollers.core.resources import data_path
from rollers.core.validate import (
    InputError,
    check_finite,
    check_in_range,
    check_positive,
    check_probability,
)

__all__ = [
    "InputError",
    "__version__",
    "atomic_folder",
    "atomic_output",
    "atomic_outputs",
    "check_finite",
    "check_in_range",
    "check_output_path",
    "check_positive",
    "check_probability",
    "data_path",
    "folder_lock",
]

"""Shared plumbing of the roller toolkit: atomic file writes and argument checks.

Every other package may import this one; it imports none of them. It holds no physics.
Imported on their own (``from rollers.core.jsonio import write_json``):
:mod:`rollers.core.jsonio` (strict JSON: NaN becomes null),
:mod:`rollers.core.parquet` (a DataFrame with JSON metadata), :mod:`rollers.core.reference`
(the reference experiment's numbers), :mod:`rollers.core.lazy` (lazy re-exports).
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

"""JSON out of the toolkit: one rule for every file and every printed line.

JSON has no NaN or infinity; Python's :mod:`json` writes the non-standard tokens ``NaN``
and ``Infinity`` by default, which strict parsers (browsers, ``jq``, other languages)
refuse. Everything the toolkit writes goes through :func:`to_jsonable`: a value that is not
a finite number (NaN, +-inf: "not measured") becomes ``null``; numpy scalars and arrays
become Python numbers and lists; paths become strings; dataclasses become objects. Any
other type is an error, never silently ``str()``-ed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

from rollers.core.files import atomic_output


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON types, with every non-finite float replaced by None.

    Parameters
    ----------
    value : object
        Nested mappings, sequences, numbers, strings, None, booleans, numpy scalars and
        arrays, paths or dataclass instances.

    Returns
    -------
    object
        Made of dict (string keys), list, str, int, float (finite), bool and None only.

    Raises
    ------
    TypeError
        For a value of any other type, naming it.
    """
    if value is None or isinstance(value, str | bool):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        items = sorted(value, key=repr) if isinstance(value, set | frozenset) else value
        return [to_jsonable(v) for v in items]
    if isinstance(value, PurePath):
        return os.fspath(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if type(value).__module__ == "numpy":  # scalars (.item) and arrays (.tolist)
        return to_jsonable(
            value.tolist() if hasattr(value, "shape") and value.shape else value.item()
        )
    raise TypeError(f"cannot write a {type(value).__name__} as JSON: {value!r:.80}")


def dumps_json(value: Any, *, indent: int | None = None) -> str:
    """Strict JSON text of ``value`` (:func:`to_jsonable` first; ``NaN`` never written)."""
    return json.dumps(to_jsonable(value), indent=indent, allow_nan=False)


def write_json(path: str | os.PathLike[str], value: Any, *, indent: int | None = 1) -> None:
    """Write ``value`` as strict JSON to ``path``, atomically (all or nothing)."""
    text = dumps_json(value, indent=indent) + "\n"
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def loads_json_strict(text: str) -> Any:
    """Parse JSON refusing the non-standard ``NaN``/``Infinity`` tokens (as browsers do)."""

    def refuse(token: str) -> Any:
        raise ValueError(f"non-standard JSON token {token!r}")

    return json.loads(text, parse_constant=refuse)

"""Parquet files carrying their metadata as JSON: the one reader and writer.

Trajectory tables, lattices, sweep results and reference curves are all a DataFrame plus a
JSON document (units, parameters, provenance) stored under one key of the Parquet schema
metadata. The writer is atomic and the JSON strict (:mod:`rollers.core.jsonio`); the
reader turns every failure (missing, not Parquet, damaged, key absent) into a one-line
:class:`rollers.core.InputError` naming the file and what kind of file was expected.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from rollers.core.files import atomic_output
from rollers.core.jsonio import dumps_json
from rollers.core.validate import InputError

if TYPE_CHECKING:
    import pandas as pd


def write_parquet(
    frame: pd.DataFrame,
    path: str | os.PathLike[str],
    key: bytes,
    meta: Mapping[str, Any],
    *,
    compression: str = "snappy",
) -> None:
    """Write ``frame`` (index dropped) with ``meta`` as JSON under schema key ``key``.

    Atomic: on any error the destination is left as it was.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pandas(frame, preserve_index=False)
    schema_meta = dict(arrow.schema.metadata or {})
    schema_meta[key] = dumps_json(meta).encode()
    arrow = arrow.replace_schema_metadata(schema_meta)
    with atomic_output(path) as tmp:
        pq.write_table(arrow, tmp, compression=compression)


def read_parquet(
    path: str | os.PathLike[str], key: bytes, what: str, *, hint: str = ""
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a file written by :func:`write_parquet`: ``(frame, meta)``.

    Parameters
    ----------
    path : path-like
        The file.
    key : bytes
        The schema-metadata key holding the JSON.
    what : str
        What the file should be ("trajectory-table", "lattice"...), for the messages.
    hint : str
        Appended to the message when the metadata is missing (what to do instead).

    Raises
    ------
    InputError
        If the file is missing, not readable Parquet, or lacks (or has damaged) metadata.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    name = os.fspath(path)
    try:
        arrow = pq.read_table(name)
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (pa.ArrowInvalid, OSError) as error:
        raise InputError(f"{name}: not a readable Parquet file ({error})") from None
    meta = _meta(arrow.schema, name, key, what, hint)
    return arrow.to_pandas(), meta


def read_parquet_meta(
    path: str | os.PathLike[str], key: bytes, what: str, *, hint: str = ""
) -> dict[str, Any]:
    """Only the metadata of a file written by :func:`write_parquet` (reads the footer)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    name = os.fspath(path)
    try:
        schema = pq.read_schema(name)
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (pa.ArrowInvalid, OSError) as error:
        raise InputError(f"{name}: not a readable Parquet file ({error})") from None
    return _meta(schema, name, key, what, hint)


def _meta(schema: Any, name: str, key: bytes, what: str, hint: str) -> dict[str, Any]:
    raw = (schema.metadata or {}).get(key)
    if raw is None:
        raise InputError(
            f"{name}: Parquet file has no {what} metadata" + (f" {hint}" if hint else "")
        )
    try:
        meta = json.loads(raw.decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"{name}: damaged {what} metadata ({error})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{name}: damaged {what} metadata (not a JSON object)")
    return meta

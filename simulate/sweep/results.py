"""One Parquet file per finished sweep task: curves, summary and parameters.

A result file ``<task_id>.parquet`` holds the task's curves (a table with a ``t`` column,
e.g. the MSD and alpha(t) of paper Figs. 3-5) and, in its Parquet metadata, the task id,
its parameters, the task function, a summary and the wall time. It is written atomically
(:func:`rollers.core.atomic_output`), so a file with its final name is always complete: an
interrupted sweep never leaves a half-written result that a later run would trust.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from rollers.core import InputError, __version__
from rollers.core.parquet import read_parquet, read_parquet_meta, write_parquet

RESULT_SUFFIX = ".parquet"
_META_KEY = b"rollers_sweep"


def result_path(out_dir: str | os.PathLike[str], task_id: str) -> Path:
    """Where the result of task ``task_id`` lives in the sweep folder ``out_dir``."""
    return Path(out_dir) / f"{task_id}{RESULT_SUFFIX}"


def write_result(
    path: str | os.PathLike[str],
    *,
    task_id: str,
    task: str,
    params: Mapping[str, Any],
    curves: pd.DataFrame,
    summary: Mapping[str, Any],
    wall_time_s: float,
) -> None:
    """Write one task's result atomically.

    Parameters
    ----------
    path : path-like
        Destination, normally :func:`result_path`.
    task_id, task : str
        The task's id and the dotted path of its function.
    params : mapping
        The task's parameters (JSON-serialisable).
    curves : DataFrame
        Numeric columns, one of them ``t``.
    summary : mapping
        Scalars describing the result (JSON-serialisable).
    wall_time_s : float
        Time the task took on its worker.
    """
    _check_curves(curves, str(path))
    meta = {
        "task_id": task_id,
        "task": task,
        "params": params,
        "summary": summary,
        "wall_time_s": float(wall_time_s),
        "version": __version__,
    }
    write_parquet(curves, path, _META_KEY, meta)


def read_result(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a result file; its metadata comes back in ``attrs``.

    Returns
    -------
    DataFrame
        The curves, with ``attrs`` holding ``task_id``, ``task``, ``params``, ``summary``,
        ``wall_time_s`` and ``version``.

    Raises
    ------
    InputError
        Naming the file if it is missing, not Parquet, or not a sweep result.
    """
    curves, curves.attrs = read_parquet(path, _META_KEY, "sweep-result")
    return curves


def read_result_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read only the metadata of a result file (cheap: the footer, not the data)."""
    return read_parquet_meta(path, _META_KEY, "sweep-result")


def is_finished(path: str | os.PathLike[str], task_id: str) -> bool:
    """Whether ``path`` is a complete, readable result of task ``task_id``.

    Reads the whole file, so that a result damaged after it was written (e.g. truncated
    by a full disk or a careless copy) counts as unfinished and is recomputed.
    """
    if not Path(path).is_file():
        return False
    try:
        curves = read_result(path)
    except InputError:
        return False
    return curves.attrs.get("task_id") == task_id and "t" in curves


def collect_results(
    out_dir: str | os.PathLike[str], task_ids: list[str] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Gather a sweep folder into a long curve table and a one-row-per-task summary table.

    Parameters
    ----------
    out_dir : path-like
        The sweep's output folder.
    task_ids : list of str, optional
        Only these tasks (e.g. those of one config); all result files by default.

    Returns
    -------
    curves : DataFrame
        Every task's curves with a ``task_id`` column and one column per scalar parameter.
    summaries : DataFrame
        One row per task: ``task_id``, scalar parameters, ``summary.*`` and ``wall_time_s``.
    """
    folder = Path(out_dir)
    if task_ids is None:
        paths = sorted(p for p in folder.glob(f"*{RESULT_SUFFIX}") if not p.name.startswith("."))
    else:
        paths = [result_path(folder, i) for i in task_ids]
    curve_parts, rows = [], []
    for path in paths:
        curves = read_result(path)
        meta = curves.attrs
        scalars = _scalar_params(meta["params"])
        part = curves.copy()
        part.attrs = {}
        part.insert(0, "task_id", meta["task_id"])
        for key, value in scalars.items():
            part[key] = value
        curve_parts.append(part)
        summary = {f"summary.{k}": v for k, v in meta["summary"].items() if _is_scalar(v)}
        rows.append(
            {"task_id": meta["task_id"], **scalars, **summary, "wall_time_s": meta["wall_time_s"]}
        )
    if not rows:
        raise InputError(f"{folder}: no sweep result files")
    return pd.concat(curve_parts, ignore_index=True), pd.DataFrame(rows)


def _scalar_params(params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in params.items() if _is_scalar(v)}


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _check_curves(curves: Any, where: str) -> None:
    if not isinstance(curves, pd.DataFrame):
        raise InputError(f"{where}: task curves must be a DataFrame, got {type(curves).__name__}")
    if "t" not in curves:
        raise InputError(f"{where}: task curves need a 't' column, got {list(curves.columns)}")
    for column in curves.columns:
        if not pd.api.types.is_numeric_dtype(curves[column]):
            raise InputError(f"{where}: task curve column {column!r} must be numeric")

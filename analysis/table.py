"""The trajectory table: the one contract that tracking, simulation and analysis speak.

A trajectory table is a :class:`pandas.DataFrame` with one row per particle per frame,
sorted by ``(particle, frame)``:

========== ======= ==========================================================
column     dtype   meaning
========== ======= ==========================================================
particle   int64   trajectory label, unique within the table
frame      int64   sampling index; uniform sampling, gaps allowed
x, y       float64 position in ``attrs["length_unit"]`` (unwrapped)
t          float64 optional: time in ``attrs["time_unit"]`` (required when the
                   frames are not uniformly spaced in time, e.g. log sampling)
theta      float64 optional: heading (simulations)
realization int64  optional: disorder realisation of a simulation
========== ======= ==========================================================

plus any detection columns (``mass``, ``size``, ``ecc``, ``signal``, ``ep``). Table-level
metadata lives in ``df.attrs`` (see :data:`META_KEYS`) and survives a Parquet round trip
(:func:`write_table`; :func:`analysis.formats.read_table` reads it and other tools' tables).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from rollers.core import InputError, __version__
from rollers.core.parquet import read_parquet, write_parquet

REQUIRED_COLUMNS = ("particle", "frame", "x", "y")
LENGTH_UNITS = ("um", "px", "l")
TIME_UNITS = ("s", "frame", "l/v0")
META_KEYS = (
    "length_unit",
    "time_unit",
    "dt",
    "uniform",
    "pixel_size",
    "fps",
    "window",
    "source",
    "params",
    "version",
)
_PARQUET_META_KEY = b"rollers"


def make_table(
    data: pd.DataFrame,
    *,
    length_unit: str,
    time_unit: str,
    dt: float,
    uniform: bool = True,
    pixel_size: float | None = None,
    fps: float | None = None,
    window: tuple[float, float, float, float] | None = None,
    source: str | None = None,
    params: Mapping[str, Any] | None = None,
    copy: bool = True,
) -> pd.DataFrame:
    """Build a validated trajectory table from any DataFrame (trackpy's output included).

    The input is copied (unless ``copy=False``), its key columns cast to the contract's
    dtypes, sorted by ``(particle, frame)`` (skipped when already sorted) and checked by
    :func:`validate_table`.

    Parameters
    ----------
    data : DataFrame
        Must hold ``particle``, ``frame``, ``x``, ``y``; other columns are kept.
    length_unit : {"um", "px", "l"}
        Unit of ``x`` and ``y`` (``"l"`` is the interaction range of the model).
    time_unit : {"s", "frame", "l/v0"}
        Unit of ``t`` and of ``dt``.
    dt : float
        Time between consecutive frames, in ``time_unit``. For log-sampled tables
        (``uniform=False``) it is the integration output step and ``t`` is authoritative.
    uniform : bool
        Whether frame ``k`` is at time ``k * dt``. False for log-spaced simulation output,
        which then needs a ``t`` column.
    pixel_size, fps : float, optional
        Camera calibration (um per px, frames per s) when the table came from a movie.
    window : (xmin, xmax, ymin, ymax), optional
        Observation region in ``length_unit``.
    source : str, optional
        Where the table came from (movie path, "simulate", ...).
    params : mapping, optional
        Everything needed to make the table again; must be JSON-serialisable.
    copy : bool
        False lets a caller that owns ``data`` (e.g. a tracker building a long table)
        avoid a second copy: ``data`` is then modified in place and returned.

    Returns
    -------
    DataFrame
        The trajectory table with ``attrs`` filled.
    """
    if not isinstance(data, pd.DataFrame):
        raise InputError(
            f"a trajectory table must be a pandas DataFrame, got {type(data).__name__}"
        )
    _check_columns(data)
    table = data.copy() if copy else data
    table["particle"] = _as_int64(table["particle"], "particle")
    table["frame"] = _as_int64(table["frame"], "frame")
    for column in ("x", "y", "t", "theta"):
        if column in table:
            table[column] = table[column].astype(np.float64)
    if "realization" in table:
        table["realization"] = _as_int64(table["realization"], "realization")
    if not _is_sorted(table["particle"].to_numpy(), table["frame"].to_numpy()):
        table = table.sort_values(["particle", "frame"], kind="stable")
    if not isinstance(table.index, pd.RangeIndex) or table.index.start != 0:
        table = table.reset_index(drop=True)
    table.attrs = {
        "length_unit": length_unit,
        "time_unit": time_unit,
        "dt": float(dt),
        "uniform": bool(uniform),
        "pixel_size": None if pixel_size is None else float(pixel_size),
        "fps": None if fps is None else float(fps),
        "window": None if window is None else [float(v) for v in window],
        "source": source,
        "params": dict(params) if params is not None else {},
        "version": __version__,
    }
    return validate_table(table)


def from_trackpy(
    data: pd.DataFrame,
    *,
    pixel_size: float | None = None,
    fps: float | None = None,
    source: str | None = None,
    params: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """A trajectory table from a trackpy DataFrame, in whatever state trackpy left it.

    trackpy's convention is kept: ``x``, ``y`` in px and ``frame``, with the calibration
    in the metadata, so that :mod:`analysis` reports in um and s and trackpy's own
    functions keep working on the result. Accepted as they come out of trackpy:
    ``particle`` or ``frame`` as an index level, a column or both (after
    ``trackpy.filter_stubs`` or ``trackpy.subtract_drift``), rows in any order, gaps.

    Parameters
    ----------
    data : DataFrame
        Output of ``trackpy.link`` (or ``filter_stubs``, ``subtract_drift``...): columns or
        index levels ``particle``, ``frame``, ``x``, ``y`` (px); other columns are kept.
    pixel_size : float, optional
        um per px (trackpy's ``mpp``). Without it, statistics are reported in px.
    fps : float, optional
        Frames per second. Without it, statistics are reported per frame.
    source, params
        Recorded in the metadata.

    Returns
    -------
    DataFrame
        The trajectory table (``length_unit="px"``, ``time_unit="frame"``, ``dt=1``).

    Examples
    --------
    >>> tracks = trackpy.link(features, 5, memory=3)                  # doctest: +SKIP
    >>> table = from_trackpy(tracks, pixel_size=0.35, fps=24)         # doctest: +SKIP
    >>> summarize(table)["alpha"]                                     # doctest: +SKIP
    """
    if not isinstance(data, pd.DataFrame):
        raise InputError(f"from_trackpy needs a pandas DataFrame, got {type(data).__name__}")
    frame = _flatten_index(data)
    if "particle" not in frame and {"x", "y", "frame"} <= set(frame.columns):
        raise InputError(
            "the DataFrame has no 'particle' column: these are features, not trajectories; "
            "link them first (trackpy.link)"
        )
    for name in ("pixel_size", "fps"):
        value = {"pixel_size": pixel_size, "fps": fps}[name]
        if value is not None and not (isinstance(value, int | float) and value > 0):
            raise InputError(f"{name} must be a positive number, got {value!r}")
    return make_table(
        frame,
        length_unit="px",
        time_unit="frame",
        dt=1.0,
        pixel_size=pixel_size,
        fps=fps,
        source=source,
        params=params,
        copy=False,
    )


def _flatten_index(data: pd.DataFrame) -> pd.DataFrame:
    """``data`` with its named index levels turned into columns (unless already columns)."""
    names = [n for n in data.index.names if n is not None]
    duplicate = [n for n in names if n in data.columns]
    levels = [n for n in names if n not in data.columns]
    frame = data.reset_index(level=levels) if levels else data.copy()
    if duplicate or not isinstance(frame.index, pd.RangeIndex):
        frame = frame.reset_index(drop=True)
    return frame


def validate_table(table: pd.DataFrame) -> pd.DataFrame:
    """Check that ``table`` honours the contract; return it unchanged if it does.

    Raises
    ------
    InputError
        Naming the first column and problem found: a missing column, a non-integer
        ``particle``/``frame``, NaN or infinite positions, duplicate ``(particle, frame)``,
        frames not increasing within a particle, unknown units, a non-positive ``dt``,
        a non-uniform table without ``t``, or a uniform table whose ``t`` is not
        ``frame * dt`` (e.g. ``t`` in ms with ``dt`` in s).
    """
    if not isinstance(table, pd.DataFrame):
        raise InputError(
            f"a trajectory table must be a pandas DataFrame, got {type(table).__name__}"
        )
    _check_columns(table)
    _check_meta(table.attrs)
    for column in ("particle", "frame"):
        if not pd.api.types.is_integer_dtype(table[column]):
            raise InputError(f"column '{column}' must be integer, got dtype {table[column].dtype}")
    for column in ("x", "y", "t"):
        if column in table:
            values = table[column].to_numpy(dtype=np.float64)
            bad = ~np.isfinite(values)
            if bad.any():
                row = int(np.argmax(bad))
                raise InputError(
                    f"column '{column}' holds {int(bad.sum())} NaN/infinite value(s), first at "
                    f"row {row} (particle {table['particle'].iat[row]}, "
                    f"frame {table['frame'].iat[row]})"
                )
    _check_order(table)
    if not table.attrs["uniform"] and "t" not in table:
        raise InputError("a table whose frames are not uniform in time needs a 't' column")
    if table.attrs["uniform"] and "t" in table:
        _check_uniform_times(table)
    return table


def table_meta(table: pd.DataFrame) -> dict[str, Any]:
    """Return the validated metadata of ``table`` (a copy of ``table.attrs``)."""
    _check_meta(table.attrs)
    return dict(table.attrs)


def frame_times(table: pd.DataFrame) -> np.ndarray:
    """Time of each row in the table's time unit: ``t`` if present, else ``frame * dt``."""
    if "t" in table:
        return table["t"].to_numpy(dtype=np.float64)
    return table["frame"].to_numpy(dtype=np.float64) * float(table.attrs["dt"])


def physical_units(table: pd.DataFrame) -> pd.DataFrame:
    """The table in um and s where its calibration allows; every statistic works on this.

    Tables from movies keep trackpy's convention (``x``, ``y`` in px, time in frames, the
    calibration ``pixel_size`` in um/px and ``fps`` in the metadata, DESIGN.md), so that a
    trackpy user's habits give the right answer and tracks overlay the movie's pixels.
    The statistics of :mod:`analysis` call this first, so they report in um and s:

    - ``length_unit == "px"`` with ``pixel_size``: ``x``, ``y`` and ``window`` are scaled to um;
    - ``time_unit == "frame"`` with ``fps``: ``dt`` becomes ``dt / fps`` s and ``t`` too.

    A table already in physical units, or without the calibration to convert it, is
    returned as it is (the same object); the converted table is a new DataFrame sharing
    the other columns' data, and the input is not modified.
    """
    attrs = table.attrs
    pixel_size = attrs.get("pixel_size")
    fps = attrs.get("fps")
    to_um = attrs.get("length_unit") == "px" and pixel_size is not None
    to_s = attrs.get("time_unit") == "frame" and fps is not None
    if not (to_um or to_s):
        return table
    columns: dict[str, Any] = {}
    meta = dict(attrs)
    if to_um:
        scale = float(pixel_size)
        columns["x"] = table["x"].to_numpy(dtype=np.float64) * scale
        columns["y"] = table["y"].to_numpy(dtype=np.float64) * scale
        meta["length_unit"] = "um"
        if meta.get("window") is not None:
            meta["window"] = [float(v) * scale for v in meta["window"]]
    if to_s:
        meta["time_unit"] = "s"
        meta["dt"] = float(attrs["dt"]) / float(fps)
        if "t" in table:
            columns["t"] = table["t"].to_numpy(dtype=np.float64) / float(fps)
    out = table.copy(deep=False)
    for name, values in columns.items():
        out[name] = values
    out.attrs = meta
    return out


def write_table(table: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write ``table`` to Parquet with its metadata; atomic (no half-written file on error)."""
    validate_table(table)
    write_parquet(table, path, _PARQUET_META_KEY, table.attrs)


def _read_rollers_parquet(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A table written by :func:`write_table` (metadata restored, validated)."""
    table, table.attrs = read_parquet(path, _PARQUET_META_KEY, "trajectory-table")
    try:
        return validate_table(table)
    except InputError as error:
        raise InputError(f"{os.fspath(path)}: {error}") from None


def concat_tables(tables: Iterable[pd.DataFrame], *, key: str = "realization") -> pd.DataFrame:
    """Concatenate tables (e.g. disorder realisations) into one, relabelling particles.

    Particles are renumbered so that labels stay unique, and a ``key`` column records
    which input each row came from unless the inputs already carry it. Units, ``dt`` and
    the sampling flag must agree; the ``params`` of the inputs are kept as a list.
    """
    tables = list(tables)
    if not tables:
        raise InputError("concat_tables needs at least one table")
    first = table_meta(tables[0])
    parts = []
    offset = 0
    for index, table in enumerate(tables):
        meta = table_meta(table)
        for name in ("length_unit", "time_unit", "uniform"):
            if meta[name] != first[name]:
                raise InputError(
                    f"table {index} has {name}={meta[name]!r}, table 0 has {first[name]!r}"
                )
        if not np.isclose(meta["dt"], first["dt"], rtol=1e-12):
            raise InputError(f"table {index} has dt={meta['dt']!r}, table 0 has {first['dt']!r}")
        part = table.copy()
        part.attrs = {}
        codes, _ = pd.factorize(part["particle"], sort=True)
        part["particle"] = codes.astype(np.int64) + offset
        offset += int(codes.max()) + 1 if len(codes) else 0
        if key not in part:
            part[key] = np.int64(index)
        parts.append(part)
    joined = pd.concat(parts, ignore_index=True)
    joined.attrs = dict(first)
    joined.attrs["params"] = {"concatenated": [t.attrs.get("params", {}) for t in tables]}
    return validate_table(joined)


def cut_window(
    table: pd.DataFrame,
    *,
    frames: tuple[int, int] | None = None,
    x: tuple[float, float] | None = None,
    y: tuple[float, float] | None = None,
) -> pd.DataFrame:
    """Keep the rows with ``frames[0] <= frame < frames[1]`` and position inside ``x``, ``y``.

    Positions leaving a spatial window leave gaps in their trajectory; the statistics of
    this package are gap-aware. The table's ``window`` metadata is narrowed accordingly.
    """
    validate_table(table)
    keep = np.ones(len(table), dtype=bool)
    if frames is not None:
        keep &= (table["frame"] >= frames[0]).to_numpy() & (table["frame"] < frames[1]).to_numpy()
    for column, bounds in (("x", x), ("y", y)):
        if bounds is not None:
            if bounds[1] <= bounds[0]:
                raise InputError(
                    f"{column} window must be (low, high) with low < high, got {bounds}"
                )
            values = table[column].to_numpy()
            keep &= (values >= bounds[0]) & (values < bounds[1])
    cut = table.loc[keep].reset_index(drop=True)
    cut.attrs = dict(table.attrs)
    if x is not None or y is not None:
        old = table.attrs.get("window") or [-np.inf, np.inf, -np.inf, np.inf]
        xb = x if x is not None else (old[0], old[1])
        yb = y if y is not None else (old[2], old[3])
        cut.attrs["window"] = [
            float(max(old[0], xb[0])),
            float(min(old[1], xb[1])),
            float(max(old[2], yb[0])),
            float(min(old[3], yb[1])),
        ]
    return cut


def _check_columns(table: pd.DataFrame) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in table.columns]
    if missing:
        raise InputError(
            f"trajectory table is missing column(s) {missing}; it needs {list(REQUIRED_COLUMNS)}"
        )


def _check_meta(attrs: Mapping[str, Any]) -> None:
    for name in ("length_unit", "time_unit", "dt", "uniform"):
        if name not in attrs:
            raise InputError(
                f"trajectory table has no '{name}' metadata; build it with analysis.make_table"
            )
    if attrs["length_unit"] not in LENGTH_UNITS:
        raise InputError(
            f"unknown length_unit {attrs['length_unit']!r}; expected one of {list(LENGTH_UNITS)}"
        )
    if attrs["time_unit"] not in TIME_UNITS:
        raise InputError(
            f"unknown time_unit {attrs['time_unit']!r}; expected one of {list(TIME_UNITS)}"
        )
    dt = attrs["dt"]
    if not isinstance(dt, int | float) or not np.isfinite(dt) or dt <= 0:
        raise InputError(f"dt must be a positive number, got {dt!r}")
    for name in ("pixel_size", "fps"):
        value = attrs.get(name)
        if value is not None and (not np.isfinite(value) or value <= 0):
            raise InputError(f"{name} must be a positive number, got {value!r}")


def _is_sorted(particle: np.ndarray, frame: np.ndarray) -> bool:
    """Whether rows are ordered by particle, then strictly by frame (no duplicate pairs)."""
    if len(particle) < 2:
        return True
    dp = np.diff(particle)
    return bool((dp >= 0).all() and (np.diff(frame)[dp == 0] > 0).all())


def _check_order(table: pd.DataFrame) -> None:
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    if len(particle) < 2:
        return
    dp = np.diff(particle)
    if (dp < 0).any():
        row = int(np.argmax(dp < 0)) + 1
        raise InputError(f"column 'particle' is not sorted (row {row}); use analysis.make_table")
    same = dp == 0
    df = np.diff(frame)
    if (same & (df == 0)).any():
        row = int(np.argmax(same & (df == 0))) + 1
        raise InputError(
            f"duplicate (particle, frame) = ({particle[row]}, {frame[row]}) at row {row}"
        )
    if (same & (df < 0)).any():
        row = int(np.argmax(same & (df < 0))) + 1
        raise InputError(
            f"column 'frame' is not increasing within particle {particle[row]} (row {row})"
        )
    if "t" in table:
        dt = np.diff(table["t"].to_numpy())
        if (same & (dt <= 0)).any():
            row = int(np.argmax(same & (dt <= 0))) + 1
            raise InputError(
                f"column 't' is not increasing with frame within particle {particle[row]} "
                f"(row {row})"
            )


def _check_uniform_times(table: pd.DataFrame) -> None:
    """Refuse a uniform table whose ``t`` is not ``frame * dt``.

    Some statistics read ``t`` and others ``frame * dt``; if the two disagree (``t`` in ms
    while ``dt`` is in s, a shifted clock) the results are silently inconsistent. Rounding
    is allowed: a thousandth of a frame interval, or one part in a million of the time
    (``t`` stored as float32).
    """
    dt = float(table.attrs["dt"])
    t = table["t"].to_numpy(dtype=np.float64)
    expected = table["frame"].to_numpy(dtype=np.float64) * dt
    tolerance = np.maximum(1e-3 * dt, 1e-6 * np.abs(expected))
    bad = np.abs(t - expected) > tolerance
    if bad.any():
        row = int(np.argmax(bad))
        unit = table.attrs["time_unit"]
        raise InputError(
            f"column 't' disagrees with frame * dt at {int(bad.sum())} row(s), first at row "
            f"{row}: t = {t[row]:.6g} but frame {int(table['frame'].iat[row])} * dt "
            f"{dt:.6g} {unit} = {expected[row]:.6g}; give t in {unit} with dt = time between "
            "frames, or make the table with uniform=False"
        )


def _as_int64(series: pd.Series, name: str) -> pd.Series:
    values = series.to_numpy()
    if pd.api.types.is_integer_dtype(values):
        return series.astype(np.int64)
    as_float = np.asarray(values, dtype=np.float64)
    if not np.isfinite(as_float).all():
        raise InputError(f"column '{name}' holds NaN; labels and frames must be integers")
    if not np.array_equal(as_float, np.round(as_float)):
        raise InputError(f"column '{name}' holds non-integer values; expected integers")
    return pd.Series(as_float.astype(np.int64), index=series.index, name=name)

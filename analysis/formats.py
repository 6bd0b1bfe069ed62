"""Trajectory tables from other tools: CSV, plain Parquet, trackpy's HDF5 stores, TrackMate.

:func:`read_table` (``analysis.read_table``) turns our own Parquet files and what trackpy,
TrackMate or a hand-made script wrote into the trajectory table of :mod:`analysis.table`.
Units are never guessed: they come from the file where it carries them (our metadata, a
TrackMate model's ``spatialunits``/``timeunits`` and pixel size and frame interval, the
units row of a TrackMate CSV), otherwise from the calibration the caller states
(``pixel_size``, ``fps``, or explicit ``length_unit``/``time_unit``); a table with neither
is a one-line error naming the flags to give.

=============================  ================================================================
file                           read as
=============================  ================================================================
``.parquet`` (ours)            :func:`analysis.table.write_table`'s file, metadata restored
``.parquet`` (pandas)          ``DataFrame.to_parquet`` of one of our tables (``attrs`` kept by
                               pandas): the metadata is taken from them; rows re-sorted
``.parquet``, ``.csv``         columns ``particle``, ``frame``, ``x``, ``y`` (trackpy's names;
                               an unnamed index column is dropped), units from the caller
``.h5``, ``.hdf5``             a pandas HDF5 store (PyTables, extra ``rollers[hdf5]``): one
                               table, or trackpy's ``PandasHDFStore`` (one node per frame)
``.xml``                       a TrackMate model file (``AllSpots``, ``AllTracks``, the
                               filtered tracks), units and calibration from the file
``.csv`` (TrackMate)           a TrackMate spots table (``TRACK_ID``, ``POSITION_X``...); the
                               units row of TrackMate 7 is read when present
=============================  ================================================================
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rollers.core import InputError

#: TrackMate's names of length and time units, in ours (scale to um or s).
_TRACKMATE_LENGTH = {
    "pixel": ("px", 1.0),
    "pixels": ("px", 1.0),
    "micron": ("um", 1.0),
    "microns": ("um", 1.0),
    "um": ("um", 1.0),
    "µm": ("um", 1.0),
    "nm": ("um", 1e-3),
    "mm": ("um", 1e3),
}
_TRACKMATE_TIME = {
    "frame": ("frame", 1.0),
    "frames": ("frame", 1.0),
    "sec": ("s", 1.0),
    "s": ("s", 1.0),
    "ms": ("s", 1e-3),
    "min": ("s", 60.0),
}
_FLAGS = (
    "give --pixel-size UM (positions in px, as trackpy writes them) and --fps HZ, or "
    "--length-unit um|px and --time-unit s|frame (pixel_size=, fps=, length_unit=, "
    "time_unit= from Python)"
)


class Calibration:
    """What the caller states about a table's units (all optional)."""

    def __init__(
        self,
        pixel_size: float | None = None,
        fps: float | None = None,
        length_unit: str | None = None,
        time_unit: str | None = None,
    ) -> None:
        for name, value in (("pixel_size", pixel_size), ("fps", fps)):
            if value is not None and not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise InputError(f"{name} must be a positive number, got {value!r}")
        if length_unit not in (None, "um", "px"):
            raise InputError(f"length_unit must be 'um' or 'px', got {length_unit!r}")
        if time_unit not in (None, "s", "frame"):
            raise InputError(f"time_unit must be 's' or 'frame', got {time_unit!r}")
        if length_unit == "um" and pixel_size is not None:
            pass  # positions in um; the pixel size is kept as information
        self.pixel_size = None if pixel_size is None else float(pixel_size)
        self.fps = None if fps is None else float(fps)
        self.length_unit = length_unit
        self.time_unit = time_unit

    @property
    def empty(self) -> bool:
        return all(v is None for v in vars(self).values())


def read_table(
    path: str | os.PathLike[str],
    *,
    pixel_size: float | None = None,
    fps: float | None = None,
    length_unit: str | None = None,
    time_unit: str | None = None,
) -> pd.DataFrame:
    """Read a trajectory table: ours, trackpy's, TrackMate's, any CSV/Parquet/HDF5 table.

    Our Parquet files (:func:`write_table`) carry their units; so do our tables filtered
    with pandas and saved with ``DataFrame.to_parquet`` (pandas keeps ``attrs``) and
    TrackMate's exports (XML model file, spots CSV). Anything else -- trackpy's CSV,
    Parquet or HDF5 store (PyTables, ``pip install 'rollers[hdf5]'``), a hand-made table
    with ``particle, frame, x, y`` -- needs its calibration stated: units are never
    guessed. See :mod:`analysis.formats` for the formats.

    Parameters
    ----------
    path : path-like
        The file (``.parquet``, ``.csv``, ``.h5``, ``.xml``).
    pixel_size : float, optional
        um per px; positions without a unit are then px (trackpy's convention).
    fps : float, optional
        Frames per second.
    length_unit : {"um", "px"}, optional
        Unit of ``x``, ``y`` when the file does not say.
    time_unit : {"s", "frame"}, optional
        ``"frame"`` for statistics per frame when no frame rate is known.

    Returns
    -------
    DataFrame
        The trajectory table, validated.

    Raises
    ------
    InputError
        Unknown format, missing columns, a table without units and without calibration
        (naming the flags), calibration that contradicts the file's, an optional reader
        not installed (naming the extra).
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file")
    if os.path.isdir(name):
        raise InputError(f"{name}: is a folder; expected a trajectory table file")
    calibration = Calibration(pixel_size, fps, length_unit, time_unit)
    suffix = Path(name).suffix.lower()
    try:
        if suffix == ".parquet":
            return _read_parquet(name, calibration)
        if suffix in (".csv", ".tsv", ".txt"):
            return _read_csv(name, calibration)
        if suffix in (".h5", ".hdf5", ".hdf"):
            return _read_hdf(name, calibration)
        if suffix == ".xml":
            return _read_trackmate_xml(name, calibration)
    except InputError as error:
        message = str(error)
        raise InputError(message if message.startswith(name) else f"{name}: {message}") from None
    raise InputError(
        f"{name}: unknown table format {suffix!r}; expected .parquet, .csv, .h5 (trackpy) or "
        ".xml (TrackMate)"
    )


# --------------------------------------------------------------------------- Parquet


def _read_parquet(name: str, calibration: Calibration) -> pd.DataFrame:
    import pyarrow as pa
    import pyarrow.parquet as pq
    from rollers.analysis.table import _PARQUET_META_KEY, META_KEYS, _read_rollers_parquet

    try:
        schema = pq.read_schema(name)
    except (pa.ArrowInvalid, OSError) as error:
        raise InputError(f"not a readable Parquet file ({error})") from None
    meta = schema.metadata or {}
    if _PARQUET_META_KEY in meta:
        table = _read_rollers_parquet(name)
        return _apply_to_calibrated(table, calibration)
    frame = pd.read_parquet(name)
    attrs = dict(frame.attrs)
    if not attrs and b"PANDAS_ATTRS" in meta:
        attrs = json.loads(meta[b"PANDAS_ATTRS"].decode())
    if {"length_unit", "time_unit", "dt"} <= set(attrs):
        # One of our tables, filtered with pandas and saved with to_parquet: pandas kept
        # its attrs; re-sort and re-validate it under them.
        kept = {k: attrs[k] for k in META_KEYS if k in attrs}
        table = _with_meta(frame, kept)
        return _apply_to_calibrated(table, calibration)
    return _from_columns(frame, calibration, source=name)


def _with_meta(frame: pd.DataFrame, attrs: dict[str, Any]) -> pd.DataFrame:
    from rollers.analysis.table import _flatten_index, make_table

    frame = _flatten_index(frame)
    frame.attrs = {}
    return make_table(
        frame,
        length_unit=attrs["length_unit"],
        time_unit=attrs["time_unit"],
        dt=attrs["dt"],
        uniform=attrs.get("uniform", True),
        pixel_size=attrs.get("pixel_size"),
        fps=attrs.get("fps"),
        window=attrs.get("window"),
        source=attrs.get("source"),
        params=attrs.get("params") or {},
        copy=False,
    )


def _apply_to_calibrated(table: pd.DataFrame, calibration: Calibration) -> pd.DataFrame:
    """A table that carries its units: the flags may fill in a missing calibration but
    never contradict the file."""
    attrs = table.attrs
    for name, given in (("pixel_size", calibration.pixel_size), ("fps", calibration.fps)):
        stored = attrs.get(name)
        if given is None:
            continue
        if stored is not None and not math.isclose(stored, given, rel_tol=1e-6):
            flag = "--pixel-size" if name == "pixel_size" else "--fps"
            raise InputError(
                f"the table says {name} = {stored:g}, {flag} says {given:g}; drop the flag "
                "or fix the table"
            )
        attrs[name] = given
    for name, given in (
        ("length_unit", calibration.length_unit),
        ("time_unit", calibration.time_unit),
    ):
        if given is not None and given != attrs[name]:
            raise InputError(
                f"the table is in {attrs[name]!r}, --{name.replace('_', '-')} says {given!r}"
            )
    return table


# --------------------------------------------------------------------------- CSV, HDF5


def _read_csv(name: str, calibration: Calibration) -> pd.DataFrame:
    separator = "\t" if name.lower().endswith(".tsv") else ","
    try:
        frame = pd.read_csv(name, sep=separator, low_memory=False)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as error:
        raise InputError(f"not a readable CSV table ({error})") from None
    if {"TRACK_ID", "POSITION_X", "POSITION_Y", "FRAME"} <= set(frame.columns):
        return _trackmate_spots(frame, calibration, name)
    return _from_columns(frame, calibration, source=name)


def _read_hdf(name: str, calibration: Calibration) -> pd.DataFrame:
    try:
        import tables  # noqa: F401  (pandas' HDF5 backend)
    except ImportError:
        raise InputError(
            "reading HDF5 stores (trackpy's PandasHDFStore) needs PyTables: "
            "pip install 'rollers[hdf5]'"
        ) from None
    try:
        with pd.HDFStore(name, mode="r") as store:
            keys = store.keys()
            if not keys:
                raise InputError("the HDF5 store holds no table")
            frames = [k for k in keys if k.lstrip("/").lower().startswith("frame_")]
            if frames and len(frames) == len(keys):  # trackpy.PandasHDFStore: a node a frame
                frame = pd.concat([store[k] for k in frames], ignore_index=True)
            elif len(keys) == 1:
                frame = store[keys[0]]
            else:
                raise InputError(
                    f"the HDF5 store holds several tables {keys[:5]}; keep one per file"
                )
    except InputError:
        raise
    except (OSError, ValueError, TypeError, KeyError) as error:
        raise InputError(f"not a readable pandas HDF5 store ({error})") from None
    return _from_columns(frame, calibration, source=name)


def _from_columns(frame: pd.DataFrame, calibration: Calibration, *, source: str) -> pd.DataFrame:
    """A bare table (trackpy's columns, no units of its own) under the caller's calibration."""
    from rollers.analysis.table import REQUIRED_COLUMNS, _flatten_index, make_table

    frame = _flatten_index(frame)
    unnamed = [c for c in frame.columns if str(c).startswith("Unnamed: ")]
    frame = frame.drop(columns=unnamed)  # the index column of DataFrame.to_csv
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        hint = ""
        if "particle" in missing and {"x", "y", "frame"} <= set(frame.columns):
            hint = " (features, not trajectories: link them first, trackpy.link)"
        raise InputError(
            f"table lacks column(s) {missing}{hint}; it needs {list(REQUIRED_COLUMNS)} "
            f"(has {[str(c) for c in frame.columns[:8]]})"
        )
    length_unit, time_unit, dt = _units_from_flags(calibration)
    return make_table(
        frame,
        length_unit=length_unit,
        time_unit=time_unit,
        dt=dt,
        pixel_size=calibration.pixel_size,
        fps=calibration.fps,
        source=source,
        copy=False,
    )


def _units_from_flags(calibration: Calibration) -> tuple[str, str, float]:
    if calibration.empty:
        raise InputError(f"the table does not say its units; {_FLAGS}")
    length_unit = calibration.length_unit or ("px" if calibration.pixel_size else None)
    if length_unit is None:
        raise InputError(
            "the positions' unit is unknown: give --pixel-size UM (positions in px) or "
            "--length-unit um|px"
        )
    if calibration.fps is not None:
        return length_unit, "s", 1.0 / calibration.fps
    if calibration.time_unit == "frame":
        return length_unit, "frame", 1.0
    raise InputError(
        "the time between frames is unknown: give --fps HZ, or --time-unit frame for "
        "statistics per frame"
    )


# --------------------------------------------------------------------------- TrackMate


def _trackmate_spots(frame: pd.DataFrame, calibration: Calibration, name: str) -> pd.DataFrame:
    """TrackMate's spots table; TrackMate 7 adds three header rows (names, short names,
    units such as ``(micron)``, ``(sec)``) before the data."""
    units: dict[str, str] = {}
    numeric = pd.to_numeric(frame["POSITION_X"], errors="coerce")
    header_rows = 0
    while header_rows < min(len(frame), 3) and np.isnan(numeric.iat[header_rows]):
        header_rows += 1
    for row in range(header_rows):
        for column in ("POSITION_X", "POSITION_T"):
            text = str(frame[column].iat[row]).strip()
            if text.startswith("(") and text.endswith(")"):
                units[column] = text[1:-1].strip()
    frame = frame.iloc[header_rows:]
    frame = frame.loc[pd.to_numeric(frame["TRACK_ID"], errors="coerce").notna()]  # untracked
    spots = pd.DataFrame(
        {
            "particle": pd.to_numeric(frame["TRACK_ID"]).to_numpy(),
            "frame": pd.to_numeric(frame["FRAME"]).to_numpy(),
            "x": pd.to_numeric(frame["POSITION_X"]).to_numpy(dtype=np.float64),
            "y": pd.to_numeric(frame["POSITION_Y"]).to_numpy(dtype=np.float64),
        }
    )
    if "POSITION_T" in frame:
        spots["t_file"] = pd.to_numeric(frame["POSITION_T"]).to_numpy(dtype=np.float64)
    if "QUALITY" in frame:
        spots["quality"] = pd.to_numeric(frame["QUALITY"], errors="coerce").to_numpy()
    return _trackmate_table(
        spots,
        units.get("POSITION_X"),
        units.get("POSITION_T"),
        None,
        None,
        calibration,
        name,
    )


def _read_trackmate_xml(name: str, calibration: Calibration) -> pd.DataFrame:
    """A TrackMate model file: spots, the edges of the filtered tracks, the calibration."""
    import xml.etree.ElementTree as ElementTree

    spots: dict[int, tuple[int, float, float, float]] = {}
    spot_track: dict[int, int] = {}
    filtered: set[int] | None = None
    model: dict[str, str] = {}
    image: dict[str, str] = {}
    track_id = None
    try:
        for event, element in ElementTree.iterparse(name, events=("start", "end")):
            tag = element.tag
            if event == "start":
                if tag == "Model":
                    model = dict(element.attrib)
                elif tag == "Track":
                    track_id = int(element.get("TRACK_ID"))
                elif tag == "FilteredTracks":
                    filtered = set()
                continue
            if tag == "Spot":
                spots[int(element.get("ID"))] = (
                    int(float(element.get("FRAME"))),
                    float(element.get("POSITION_X")),
                    float(element.get("POSITION_Y")),
                    float(element.get("POSITION_T", "nan")),
                )
                element.clear()
            elif tag == "Edge" and track_id is not None:
                for key in ("SPOT_SOURCE_ID", "SPOT_TARGET_ID"):
                    spot_track[int(element.get(key))] = track_id
                element.clear()
            elif tag == "Track":
                track_id = None
            elif tag == "TrackID" and filtered is not None:
                filtered.add(int(element.get("TRACK_ID")))
            elif tag == "ImageData":
                image = dict(element.attrib)
    except ElementTree.ParseError as error:
        raise InputError(f"not a readable XML file ({error})") from None
    except (TypeError, ValueError) as error:
        raise InputError(f"not a TrackMate model file ({error})") from None
    if not model:
        raise InputError("no <Model> element: not a TrackMate model file")
    keep = {s: t for s, t in spot_track.items() if filtered is None or t in filtered}
    if not keep:
        raise InputError("the TrackMate model holds no track (only unlinked spots?)")
    ids = np.fromiter(keep, dtype=np.int64, count=len(keep))
    values = np.array([spots[i] for i in ids], dtype=np.float64).reshape(-1, 4)
    table = pd.DataFrame(
        {
            "particle": np.fromiter(keep.values(), dtype=np.int64, count=len(keep)),
            "frame": values[:, 0].astype(np.int64),
            "x": values[:, 1],
            "y": values[:, 2],
            "t_file": values[:, 3],
            "spot_id": ids,
        }
    )
    pixel = _float_or_none(image.get("pixelwidth"))
    interval = _float_or_none(image.get("timeinterval"))
    return _trackmate_table(
        table,
        model.get("spatialunits"),
        model.get("timeunits"),
        pixel,
        interval,
        calibration,
        name,
    )


def _float_or_none(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) and value > 0 else None


def _trackmate_table(
    spots: pd.DataFrame,
    length_name: str | None,
    time_name: str | None,
    pixel_size: float | None,
    interval: float | None,
    calibration: Calibration,
    name: str,
) -> pd.DataFrame:
    from rollers.analysis.table import make_table

    duplicated = spots.duplicated(["particle", "frame"])
    if duplicated.any():
        row = spots.loc[duplicated].iloc[0]
        raise InputError(
            f"TrackMate track {int(row['particle'])} has two spots in frame "
            f"{int(row['frame'])} (a split or a merge); the trajectory table needs linear "
            "tracks: export with splitting and merging off"
        )
    length = _TRACKMATE_LENGTH.get((length_name or "").strip().lower())
    time = _TRACKMATE_TIME.get((time_name or "").strip().lower())
    if length is None:
        length_unit, scale = _units_from_flags_length(calibration, length_name)
    else:
        length_unit, scale = length
    spots["x"] *= scale
    spots["y"] *= scale
    if length_unit == "um" and pixel_size is not None:
        pixel_size *= scale  # pixelwidth is in the spatial unit
    elif length_unit == "px":
        pixel_size = None  # TrackMate writes 1.0 for uncalibrated images
    pixel_size = _agree("pixel size", pixel_size, calibration.pixel_size, "--pixel-size")
    fps = None
    if time is not None and time[0] == "s":
        if interval is None and "t_file" in spots and spots["frame"].nunique() > 1:
            interval = _interval_from_times(spots)
        if interval is not None:
            fps = 1.0 / (interval * time[1])
    fps = _agree("frame rate", fps, calibration.fps, "--fps")
    spots = spots.drop(columns=[c for c in ("t_file",) if c in spots])
    if fps is not None:
        time_unit, dt = "s", 1.0 / fps
    elif calibration.time_unit == "frame" or (time is not None and time[0] == "frame"):
        time_unit, dt = "frame", 1.0
    else:
        raise InputError(
            "the TrackMate file gives no frame interval: give --fps HZ, or --time-unit frame"
        )
    return make_table(
        spots,
        length_unit=length_unit,
        time_unit=time_unit,
        dt=dt,
        pixel_size=pixel_size,
        fps=fps,
        source=name,
        params={"format": "trackmate", "spatialunits": length_name, "timeunits": time_name},
        copy=False,
    )


def _units_from_flags_length(calibration: Calibration, unit_name: str | None):
    if calibration.length_unit is not None:
        return calibration.length_unit, 1.0
    if calibration.pixel_size is not None:
        return "px", 1.0
    said = f" ({unit_name!r})" if unit_name else ""
    raise InputError(f"the positions' unit is unknown{said}; give --length-unit um|px")


def _interval_from_times(spots: pd.DataFrame) -> float | None:
    frame = spots["frame"].to_numpy(dtype=np.float64)
    t = spots["t_file"].to_numpy(dtype=np.float64)
    ok = np.isfinite(t)
    if ok.sum() < 2 or np.ptp(frame[ok]) == 0:
        return None
    slope = np.polyfit(frame[ok], t[ok], 1)[0]
    return float(slope) if slope > 0 else None


def _agree(what: str, stored: float | None, given: float | None, flag: str) -> float | None:
    if stored is not None and given is not None and not math.isclose(stored, given, rel_tol=1e-3):
        raise InputError(f"the file says {what} {stored:g}, {flag} says {given:g}")
    return given if given is not None else stored

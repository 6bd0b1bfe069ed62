"""Linking features into trajectories (trackpy.link) and conversion to physical units.

The search range follows from the expected displacement per frame, ``v0 / fps`` in pixels
(about 1.1 px for the reference experiment, docs/design.md section 2); ``memory`` bridges brief
losses (a roller crossing a bright post edge, a dim frame); a velocity predictor
(trackpy.predict.NearestVelocityPredict) keeps fast rollers at low frame rates linked with a
small search range. Stubs are removed with :func:`trackpy.filter_stubs`; the result is the
trajectory table of :mod:`analysis.table` in trackpy's convention: ``x``, ``y`` in px,
``frame``, the calibration (``pixel_size`` um/px, ``fps``) in the metadata, so that
``trackpy.emsd(tracks, mpp=pixel_size, fps=fps)`` and the statistics of :mod:`analysis`
(which convert to um and s, :func:`analysis.table.physical_units`) give the same numbers.

Two routes give the same table: :func:`link_features` links a DataFrame of features in
memory; :func:`link_feature_file` links features streamed to a Parquet file
(:class:`FeatureFile`, one row group per detection chunk) frame by frame with trackpy's
iterator API, so the features of a whole movie (~100 bytes each, ~1 GB for 56,400 frames
of 200 rollers) are never in memory at once and peak memory does not grow with the movie
length -- only the result, the trajectory table, does.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rollers.analysis.table import make_table

from rollers.core import InputError, check_positive

PREDICTORS = (None, "nearest_velocity")
#: Column dtypes of the feature file: positions and frame exact, the rest compact.
FEATURE_DTYPES: dict[str, Any] = {
    "frame": np.int64,
    "x": np.float64,
    "y": np.float64,
    "mass": np.float32,
    "size": np.float32,
    "ecc": np.float32,
    "signal": np.float32,
    "raw_mass": np.float32,
    "ep": np.float32,
}


def expected_step_px(v0_um_s: float, fps: float, pixel_size_um: float) -> float:
    """Expected displacement of a roller between frames, in px: ``v0 / fps / pixel``."""
    return (
        check_positive("v0_um_s", v0_um_s)
        / check_positive("fps", fps)
        / check_positive("pixel_size_um", pixel_size_um)
    )


def default_search_range(step_px: float, memory: int, predict: str | None) -> float:
    """Search range in px: room for the step over a gap of ``memory`` frames, plus noise.

    Without a predictor a roller lost for ``m`` frames reappears ``(m + 1) step`` away, so
    the range is ``(memory + 1) * step + 1 px`` capped to ``3 step + 1 px`` (beyond that
    brief losses are left to the predictor); with the predictor the prediction error is
    what matters, at worst a full reversal of the heading at a post (``2 step``), so the
    range is ``2 step + 1 px``.
    """
    if predict is None:
        return float(min(memory + 1, 3) * step_px + 1.0)
    return float(2.0 * step_px + 1.0)


def link_features(
    features: pd.DataFrame,
    *,
    pixel_size_um: float,
    fps: float,
    v0_um_s: float = 240.0,
    search_range_px: float | None = None,
    memory: int = 3,
    predict: str | None = None,
    min_length: int = 1,
    adaptive_stop: float | None = None,
    shape: tuple[int, int] | None = None,
    source: str | None = None,
    params: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """Link located features into trajectories; return the trajectory table (px, frames).

    Parameters
    ----------
    features : DataFrame
        trackpy-style features: ``x``, ``y`` (px), ``frame`` and detection columns.
    pixel_size_um, fps : float
        Calibration: um per px, frames per s.
    v0_um_s : float
        Expected roller speed, for the default search range (225-250 um/s in the
        reference experiment).
    search_range_px : float, optional
        trackpy's ``search_range`` in px; default :func:`default_search_range`.
    memory : int
        Frames a roller may vanish and still keep its label (trackpy's ``memory``).
    predict : {None, "nearest_velocity"}
        Velocity predictor (trackpy.predict.NearestVelocityPredict).
    min_length : int
        Trajectories with fewer frames are dropped (trackpy.filter_stubs); 1 (default,
        as trackpy.link) keeps all.
    adaptive_stop : float, optional
        trackpy's ``adaptive_stop`` (px) for dense subnetworks.
    shape : (height, width), optional
        Frame shape: sets the table's ``window`` (the field of view, in px).
    source : str, optional
        Movie path, recorded in the metadata.
    params : dict, optional
        Detection parameters, recorded in the metadata beside the linking ones.

    Returns
    -------
    DataFrame
        Trajectory table in trackpy's convention (``length_unit="px"``,
        ``time_unit="frame"``, ``dt = 1``, with ``pixel_size`` in um/px and ``fps``):
        ``particle``, ``frame``, ``x``, ``y`` in px and trackpy's detection columns;
        ``params`` holds every detection and linking parameter. The statistics of
        :mod:`analysis` report it in um and s.
    """
    import trackpy

    for column in ("x", "y", "frame"):
        if column not in features:
            raise InputError(f"features need column '{column}' (trackpy's output)")
    link_params = _link_params(
        pixel_size_um, fps, v0_um_s, search_range_px, memory, predict, min_length, adaptive_stop
    )
    if len(features) == 0:
        warnings.warn(
            "no features to link: the trajectory table is empty", UserWarning, stacklevel=2
        )
        linked = features.assign(particle=pd.Series(dtype=np.int64))
    else:
        linked = _link(
            features.reset_index(drop=True),
            link_params["search_range_px"],
            link_params["memory"],
            predict,
            adaptive_stop,
        )
        if int(min_length) > 1:
            linked = trackpy.filter_stubs(linked, int(min_length)).reset_index(drop=True)
    table = _trackpy_order(linked)
    return _finish(table, pixel_size_um, fps, shape, source, params, link_params)


def _link_params(
    pixel_size_um, fps, v0_um_s, search_range_px, memory, predict, min_length, adaptive_stop
) -> dict[str, Any]:
    """Check the linking parameters; return them with the defaults filled in."""
    if predict not in PREDICTORS:
        raise InputError(f"predict must be one of {list(PREDICTORS)}, got {predict!r}")
    memory = int(memory)
    if memory < 0 or int(min_length) < 1:
        raise InputError(f"memory must be >= 0 and min_length >= 1, got {memory}, {min_length}")
    step_px = expected_step_px(v0_um_s, fps, pixel_size_um)
    if search_range_px is None:
        search_range_px = default_search_range(step_px, memory, predict)
    return {
        "v0_um_s": float(v0_um_s),
        "expected_step_px": step_px,
        "search_range_px": check_positive("search_range_px", search_range_px),
        "memory": memory,
        "predict": predict,
        "min_length": int(min_length),
        "adaptive_stop": adaptive_stop,
    }


def _finish(table, pixel_size_um, fps, shape, source, params, link_params) -> pd.DataFrame:
    """The trajectory table with its metadata (field of view from the frame shape)."""
    window = None
    if shape is not None:
        window = (-0.5, shape[1] - 0.5, -0.5, shape[0] - 0.5)  # pixel edges, px
    all_params = {"detection": dict(params or {}), "linking": link_params}
    return make_table(
        table,
        length_unit="px",
        time_unit="frame",
        dt=1.0,
        pixel_size=pixel_size_um,
        fps=fps,
        window=window,
        source=source,
        params=all_params,
        copy=False,  # the table was built here: no second copy of a long movie's tracks
    )


def _link_options(memory: int, adaptive_stop: float | None) -> dict[str, Any]:
    import trackpy

    trackpy.quiet()
    options: dict[str, Any] = {"memory": memory, "pos_columns": ["x", "y"]}
    if adaptive_stop is not None:
        options["adaptive_stop"] = float(adaptive_stop)
    return options


def _oversize(error: Exception) -> InputError:
    return InputError(
        f"linking failed: too many candidate links ({error}); lower the search range "
        "(--search-range PX, search_range_px=) or set --adaptive-stop PX "
        "(adaptive_stop=, e.g. 0.5)"
    )


def _link(features, search_range, memory, predict, adaptive_stop) -> pd.DataFrame:
    import trackpy

    options = _link_options(memory, adaptive_stop)
    try:
        if predict == "nearest_velocity":
            predictor = trackpy.predict.NearestVelocityPredict()
            return predictor.link_df(features, search_range, **options)
        return trackpy.link(features, search_range, **options)
    except trackpy.SubnetOversizeException as error:
        raise _oversize(error) from None


def _trackpy_order(linked: pd.DataFrame) -> pd.DataFrame:
    first = ["particle", "frame", "x", "y"]
    return linked[first + [c for c in linked.columns if c not in first]]


# --------------------------------------------------------------------------- streaming


class FeatureFile:
    """Features streamed to a Parquet file, one row group per appended chunk.

    Columns and dtypes are :data:`FEATURE_DTYPES`: ``frame`` int64 and ``x``, ``y``
    float64 exactly as detected, the characterisation columns float32 (56 bytes a feature
    instead of 80). Chunks must come in frame order and hold whole frames, as
    :func:`tracking.detect.iter_locate_frames` yields them. Use as a context manager.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        import pyarrow as pa

        self.path = Path(path)
        self.n_rows = 0
        self.schema = pa.schema(
            [(name, pa.from_numpy_dtype(dtype)) for name, dtype in FEATURE_DTYPES.items()]
        )
        self._writer = None
        self._last_frame: int | None = None

    def append(self, features: pd.DataFrame) -> None:
        """Write one chunk of features (trackpy's columns) as one row group."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if len(features) == 0:
            return
        frame = features["frame"].to_numpy(dtype=np.int64)
        previous = -np.inf if self._last_frame is None else self._last_frame
        if frame[0] <= previous or np.any(np.diff(frame) < 0):
            raise InputError(
                f"{self.path}: feature chunks must come in frame order with whole frames "
                f"(frame {int(frame[0])} after {previous})"
            )
        arrays = [
            pa.array(features[name].to_numpy(dtype=dtype)) for name, dtype in FEATURE_DTYPES.items()
        ]
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, self.schema)
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))
        self.n_rows += len(frame)
        self._last_frame = int(frame[-1])

    def close(self) -> None:
        """Finish the file (an empty one when no feature was appended)."""
        import pyarrow.parquet as pq

        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, self.schema)
        self._writer.close()

    def __enter__(self) -> FeatureFile:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def link_feature_file(
    path: str | os.PathLike[str],
    *,
    pixel_size_um: float,
    fps: float,
    v0_um_s: float = 240.0,
    search_range_px: float | None = None,
    memory: int = 3,
    predict: str | None = None,
    min_length: int = 1,
    adaptive_stop: float | None = None,
    shape: tuple[int, int] | None = None,
    source: str | None = None,
    params: dict[str, Any] | None = None,
    progress: bool = False,
) -> pd.DataFrame:
    """:func:`link_features` on a :class:`FeatureFile`, frame by frame, in bounded memory.

    Two passes over the file's row groups. The first links frame by frame with trackpy's
    iterator API (:func:`trackpy.link_iter`, or the predictor's ``link_df_iter``; the same
    frames, empty ones included, as :func:`trackpy.link` and the predictor's ``link_df``
    see), writes the particle labels to a temporary file and counts the track lengths.
    The second keeps the positions of tracks of at least ``min_length`` frames
    (trackpy.filter_stubs' rule) and builds the trajectory table from them alone. The
    result equals :func:`link_features` on the same features, the float32 columns of
    :data:`FEATURE_DTYPES` aside (rounded to float32, and kept so in the table).

    Parameters
    ----------
    path : path-like
        The Parquet file written by :class:`FeatureFile`.
    progress : bool
        Progress bar over the frames linked.
    pixel_size_um, fps, v0_um_s, search_range_px, memory, predict, min_length, adaptive_stop,
    shape, source, params
        As for :func:`link_features`.

    Returns
    -------
    DataFrame
        The trajectory table of :func:`link_features`.
    """
    import pyarrow.parquet as pq

    link_params = _link_params(
        pixel_size_um, fps, v0_um_s, search_range_px, memory, predict, min_length, adaptive_stop
    )
    features = pq.ParquetFile(path)
    if features.metadata.num_rows == 0:
        warnings.warn(
            "no features to link: the trajectory table is empty", UserWarning, stacklevel=2
        )
        counts = np.zeros(0, np.int64)
    with tempfile.TemporaryFile(dir=Path(path).parent, prefix="labels_") as labels:
        if features.metadata.num_rows:
            counts = _link_streamed(features, labels, link_params, progress)
        labels.seek(0)
        table = _surviving_tracks(features, labels, counts, int(min_length))
    return _finish(table, pixel_size_um, fps, shape, source, params, link_params)


def _frame_coords(features) -> Iterator[tuple[int, np.ndarray]]:
    """``(frame, (n, 2) array of x, y)`` for each frame with features, in order."""
    for group in range(features.num_row_groups):
        part = features.read_row_group(group, columns=["frame", "x", "y"])
        frame = part.column("frame").to_numpy()
        coords = np.column_stack([part.column("x").to_numpy(), part.column("y").to_numpy()])
        starts = np.flatnonzero(np.diff(frame)) + 1
        for start, block in zip(np.r_[0, starts], np.split(coords, starts), strict=True):
            yield int(frame[start]), block


def _with_empty_frames(frames: Iterator[tuple[int, np.ndarray]]):
    """Insert the frames without features, as trackpy.link does (they age its memory)."""
    previous = None
    for t, coords in frames:
        if previous is not None:
            for gap in range(previous + 1, t):
                yield gap, np.empty((0, 2))
        yield t, coords
        previous = t


def _frame_labels(features, link_params) -> Iterator[np.ndarray]:
    """Particle labels of each frame's features, frame by frame (trackpy's iterators)."""
    import trackpy

    options = _link_options(link_params["memory"], link_params["adaptive_stop"])
    search_range = link_params["search_range_px"]
    if link_params["predict"] == "nearest_velocity":
        predictor = trackpy.predict.NearestVelocityPredict()
        frames = (
            pd.DataFrame({"frame": np.full(len(c), t, np.int64), "x": c[:, 0], "y": c[:, 1]})
            for t, c in _frame_coords(features)
        )
        for linked in predictor.link_df_iter(frames, search_range, **options):
            yield linked["particle"].to_numpy(dtype=np.int64)
        return
    del options["pos_columns"]  # the coordinates are already (x, y), trackpy.link's order
    coords = _with_empty_frames(_frame_coords(features))
    for _, ids in trackpy.link_iter(coords, search_range, **options):
        yield np.asarray(ids, dtype=np.int64)


def _link_streamed(features, labels, link_params, progress: bool) -> np.ndarray:
    """Link, write the labels (int64, row order) to ``labels``; return the track lengths."""
    import trackpy
    from tqdm.auto import tqdm

    counts = np.zeros(0, np.int64)
    pending: list[np.ndarray] = []
    n_pending = 0

    def flush() -> np.ndarray:
        ids = np.concatenate(pending)
        labels.write(ids.tobytes())
        grown = np.zeros(max(len(counts), int(ids.max()) + 1), np.int64)
        grown[: len(counts)] = counts
        pending.clear()
        return grown + np.bincount(ids, minlength=len(grown))

    bar = tqdm(
        total=features.metadata.num_rows,
        desc="link",
        unit="feature",
        disable=None if progress is None else not progress,  # None: on a terminal only
    )
    try:
        with bar:
            for ids in _frame_labels(features, link_params):
                if len(ids):
                    pending.append(ids)
                    n_pending += len(ids)
                    bar.update(len(ids))
                if n_pending >= 1 << 16:
                    counts, n_pending = flush(), 0
    except trackpy.SubnetOversizeException as error:
        raise _oversize(error) from None
    return flush() if pending else counts


def _surviving_tracks(features, labels, counts, min_length) -> pd.DataFrame:
    """Rows of tracks >= ``min_length`` frames (px), sorted by particle, frame.

    The track lengths are known from the first pass, so every kept row has a known place
    in the sorted table (its particle's first row plus the rows of that particle already
    seen, frames coming in order): the columns are allocated once at their final size and
    filled row group by row group, without lists, concatenation or sorting.
    """
    surviving = counts >= min_length
    sizes = np.where(surviving, counts, 0)
    next_row = np.cumsum(sizes) - sizes  # where each particle's next row goes
    n_rows = int(sizes.sum())
    names = list(FEATURE_DTYPES)
    columns = {"particle": np.empty(n_rows, np.int64)}
    columns.update({name: np.empty(n_rows, FEATURE_DTYPES[name]) for name in names})
    for group in range(features.num_row_groups):
        part = features.read_row_group(group)
        ids = np.frombuffer(labels.read(8 * part.num_rows), dtype=np.int64)
        keep = surviving[ids]
        kept_ids = ids[keep]
        destination = _destinations(kept_ids, next_row)
        columns["particle"][destination] = kept_ids
        for name in names:
            columns[name][destination] = part.column(name).to_numpy()[keep]
    table = {
        "particle": columns.pop("particle"),
        "frame": columns.pop("frame"),
        "x": columns.pop("x"),
        "y": columns.pop("y"),
        **columns,
    }
    return pd.DataFrame(table, copy=False)


def _destinations(ids: np.ndarray, next_row: np.ndarray) -> np.ndarray:
    """Rows in the sorted table of features labelled ``ids`` (in frame order); advances
    ``next_row`` past them."""
    order = np.argsort(ids, kind="stable")  # stable: each particle's rows stay in frame order
    sorted_ids = ids[order]
    position = np.arange(len(ids))
    first = np.r_[True, sorted_ids[1:] != sorted_ids[:-1]] if len(ids) else np.empty(0, bool)
    rank = position - np.maximum.accumulate(np.where(first, position, 0))
    destination = np.empty(len(ids), np.int64)
    destination[order] = next_row[sorted_ids] + rank
    next_row += np.bincount(ids, minlength=len(next_row))
    return destination

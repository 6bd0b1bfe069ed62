"""The whole chain, movie to trajectory table, and an annotated frame for tuning."""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rollers.tracking.detect import (
    detection_params,
    iter_locate_frames,
    locate,
)
from rollers.tracking.io import Movie, open_movie
from rollers.tracking.link import FeatureFile, link_feature_file

from rollers.core import InputError, atomic_output, check_positive


def track_movie(
    path: str | os.PathLike[str] | np.ndarray,
    pixel_size_um: float | None = None,
    fps: float | None = None,
    *,
    channel: int | None = None,
    z: int | None = None,
    roller_diameter_um: float | None = None,
    diameter: int | None = None,
    minmass: float | str | None = "auto",
    engine: str = "fast",
    refine: str | None = None,
    processes: int | str = "auto",
    chunk_size: int = 32,
    precision: str = "float64",
    scheduler: str | None = None,
    chunk_cache: str | os.PathLike[str] | None = None,
    frames: Sequence[int] | range | None = None,
    v0_um_s: float | None = None,
    search_range_px: float | None = None,
    memory: int = 3,
    predict: str | None = None,
    min_length: int = 1,
    adaptive_stop: float | None = None,
    progress: bool | None = None,
    **detect_options: Any,
) -> pd.DataFrame:
    """Track the rollers of a movie: detection on every frame, linking, units.

    Detection chunks are written as they come to a temporary Parquet file
    (:class:`tracking.link.FeatureFile`) and linked back from it frame by frame
    (:func:`tracking.link.link_feature_file`): the features are never all in memory, so
    peak memory does not grow with the movie length, apart from the returned table itself.
    The temporary folder is made by :mod:`tempfile` (``TMPDIR``) and removed afterwards.

    Parameters
    ----------
    path : path-like or ndarray
        Movie (see :func:`tracking.io.open_movie`).
    pixel_size_um, fps : float, optional
        Calibration (about 1.15 um/px and 188 frames/s in the reference experiment).
        Default: what the file records (OME-TIFF, ImageJ, camera metadata); a warning
        says so when both are given and disagree (the argument wins), an error when
        neither is.
    channel, z : int, optional
        Channel and focal plane of a multi-channel or multi-plane movie (see
        :func:`tracking.io.open_movie`).
    roller_diameter_um : float, optional
        Roller diameter ``2a`` (4.8 um in the reference experiment). When given, it is
        checked against the spots seen (a pixel size typed in nm is caught before any
        work) and sets the default ``separation`` (rollers cannot be closer).
    diameter : int, optional
        Feature diameter in px (odd). Default: measured in the movie
        (:func:`tracking.defaults.feature_sigma` on three frames, the smallest odd
        number >= 4 sigma; 7 px for the reference rollers), with ``separation`` then
        defaulting to 2.5 sigma (the roller diameter if larger) instead of trackpy's
        ``diameter + 1``, which merges rollers that touch. A given ``diameter`` keeps
        trackpy's defaults.
    minmass : float, "auto" or None
        trackpy's ``minmass``; "auto" picks it on five frames spread over the movie with
        :func:`tracking.defaults.robust_minmass` (5 noise widths above the noise maxima,
        never above the features; an error naming ``--minmass`` when nothing stands out).
    engine : {"fast", "trackpy"}
        Detection engine (same features, the fast one several times faster).
    refine : {None, "disc"}
        Optional sub-pixel refinement after trackpy's centroid (see
        :func:`tracking.detect.locate`); None keeps trackpy's positions.
    processes : int or "auto"
        Worker processes for detection ("auto": one process for short movies, where
        starting workers costs more than it saves; else one per core, see
        :func:`tracking.detect.worker_count`).
    chunk_size : int
        Frames per task.
    precision : {"float64", "float32"}
        Arithmetic of the fast engine's band-pass: float64 gives trackpy's features bit
        for bit; float32 is ~10 % faster and differs in ~0.1 % of 8-bit features.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``): the chunks of frames
        are detected on its workers (:func:`tracking.cluster.iter_locate_cluster`; the
        workers must see the movie at the same path), linking stays here, in frame
        order, so the tracks are those of a local run. ``processes`` is then unused.
    chunk_cache : path-like, optional
        With ``scheduler``: the folder keeping every finished chunk's features, so that a
        killed run, restarted with the same folder, computes only the missing chunks
        (default: a temporary folder, removed afterwards).
    frames : (start, stop) tuple, range, slice or list of int, optional
        Frames to track (default all). A tuple ``(start, stop)`` means
        ``start <= k < stop``, as ``--frames START:STOP`` on the command line and
        ``frames = [start, stop]`` in an experiment TOML; a list (or array) names the
        frames one by one (e.g. to skip a damaged stretch).
    v0_um_s : float, optional
        Expected speed (um/s): the search range is then the roller rule of
        :func:`tracking.link.default_search_range`. Default: the search range comes from
        the displacements measured between consecutive frames
        (:func:`tracking.defaults.measured_step`), or an error naming
        ``--search-range`` when they are ambiguous.
    search_range_px, memory, predict, min_length, adaptive_stop
        Linking (see :func:`tracking.link.link_features`); ``min_length`` 1 (default)
        keeps every track, as trackpy.link.
    progress : bool or None
        Progress bars; None (default): only when stderr is a terminal.
    **detect_options
        Any other parameter of :func:`trackpy.locate` (separation, percentile, invert, ...).

    Returns
    -------
    DataFrame
        Trajectory table in trackpy's convention (``x``, ``y`` in px, ``frame``; the
        calibration ``pixel_size`` and ``fps`` in ``attrs``, every parameter in
        ``attrs["params"]``): ``trackpy.emsd(tracks, mpp=pixel_size, fps=fps)`` works on
        it as on trackpy's own, and :mod:`analysis` reports its statistics in um and s.
    """
    _check_movie_argument(path)
    frames = frame_range(frames)
    if pixel_size_um is not None:
        pixel_size_um = check_positive("pixel_size_um", pixel_size_um)
    if fps is not None:
        fps = check_positive("fps", fps)
    if roller_diameter_um is not None:
        check_positive("roller_diameter_um", roller_diameter_um)
    if v0_um_s is not None:
        check_positive("v0_um_s", v0_um_s)
    if search_range_px is not None:
        check_positive("search_range_px", search_range_px)
    if processes != "auto":
        _check_int("processes", processes, 1)
    for name, value, low in (
        ("chunk_size", chunk_size, 1),
        ("memory", memory, 0),
        ("min_length", min_length, 1),
    ):
        _check_int(name, value, low)
    # Features go to a Parquet file chunk by chunk and are linked back from it frame by
    # frame: peak memory does not grow with the movie length (only the result does).
    with tempfile.TemporaryDirectory(prefix="rollers_track_") as workdir:
        feature_path = Path(workdir) / "features.parquet"
        with open_movie(path, channel=channel, z=z) as movie, FeatureFile(feature_path) as features:
            pixel_size_um, fps = calibration(movie, pixel_size_um, fps)
            positions = _positions(movie, frames)
            params = _resolve_params(
                movie, pixel_size_um, roller_diameter_um, diameter, minmass, engine, detect_options
            )
            measured = params.pop("_measured", {})
            if search_range_px is None and v0_um_s is None:
                search_range_px, step = _measured_search_range(movie, params, engine, memory)
                measured.update(step)
            _check_search_range(movie, search_range_px, v0_um_s or 240.0, pixel_size_um, fps)
            if scheduler is None:
                chunks = iter_locate_frames(
                    movie,
                    frames=positions,
                    engine=engine,
                    processes=processes,
                    chunk_size=chunk_size,
                    progress=progress,
                    refine=refine,
                    precision=precision,
                    **params,
                )
            else:
                chunks = _cluster_chunks(
                    movie,
                    positions,
                    scheduler,
                    Path(chunk_cache) if chunk_cache is not None else Path(workdir) / "chunks",
                    engine,
                    chunk_size,
                    progress,
                    {**params, "refine": refine, "precision": precision},
                )
            for chunk in chunks:
                if movie.frame_numbers is not None:  # numbered files: their numbers
                    chunk["frame"] = movie.frame_numbers[chunk["frame"].to_numpy()]
                features.append(chunk)
            shape = movie.shape
            source = movie.path
            n_frames = len(positions) if positions is not None else movie.n_frames
        recorded = {
            **params,
            "engine": engine,
            "refine": refine,
            "precision": precision,
            "roller_diameter_um": roller_diameter_um,
            "minmass_requested": minmass,
            "measured": measured,
        }
        if features.n_rows == 0:
            raise InputError(
                f"{source}: no features found in {n_frames} frame(s) (diameter "
                f"{params['diameter']} px, minmass {params['minmass']}); check --minmass, "
                "--diameter and --invert with --preview FRAME"
            )
        table = link_feature_file(
            feature_path,
            pixel_size_um=pixel_size_um,
            fps=fps,
            v0_um_s=240.0 if v0_um_s is None else v0_um_s,
            search_range_px=search_range_px,
            memory=memory,
            predict=predict,
            min_length=min_length,
            adaptive_stop=adaptive_stop,
            shape=shape,
            source=source,
            params=recorded,
            progress=progress,
        )
    if v0_um_s is None and "step_px_p95" in measured:
        # The search range came from the movie, not from a roller speed: say so.
        linking = table.attrs["params"]["linking"]
        linking.update(v0_um_s=None, expected_step_px=None, search_range_from="measured")
    if len(table) == 0:
        raise InputError(
            f"{source}: every track is shorter than --min-length {min_length} frames; "
            "lower it (default 1 keeps every track)"
        )
    return table


def _cluster_chunks(
    movie: Movie,
    frames,
    scheduler: str,
    cache_dir: Path,
    engine: str,
    chunk_size: int,
    progress: bool,
    params: dict[str, Any],
):
    """The chunks of :func:`tracking.cluster.iter_locate_cluster`, with a progress bar."""
    from rollers.tracking.cluster import iter_locate_cluster
    from rollers.tracking.detect import _frame_list
    from tqdm.auto import tqdm

    if not movie.reopenable:
        raise InputError("scheduler: an in-memory movie cannot be sent to a cluster; save it")
    frame_list = _frame_list(frames, movie.n_frames)
    options = dict(params)
    diameter = options.pop("diameter")
    disable = None if progress is None else not progress  # None: on a terminal only
    with tqdm(total=len(frame_list), desc="locate", unit="frame", disable=disable) as bar:
        yield from iter_locate_cluster(
            movie.path,
            movie.spec,
            frame_list,
            scheduler=scheduler,
            cache_dir=cache_dir,
            diameter=diameter,
            engine=engine,
            chunk_size=chunk_size,
            progress_update=bar.update,
            **options,
        )


#: A pixel size at or above this (um/px) is taken for a unit mistake (nm typed for um).
MAX_PIXEL_SIZE_UM = 100.0


def calibration(
    movie: Movie, pixel_size_um: float | None, fps: float | None
) -> tuple[float, float]:
    """The pixel size (um/px) and frame rate (1/s): given, else from the file.

    When both the argument and the file's metadata are there and disagree (by more than
    0.1%), a warning names both and the argument is used.
    """
    stored_fps = None if movie.frame_interval_s is None else 1.0 / movie.frame_interval_s
    values = []
    for name, flag, given, stored in (
        ("pixel size", "--pixel-size", pixel_size_um, movie.pixel_size_um),
        ("frame rate", "--fps", fps, stored_fps),
    ):
        if given is None and stored is None:
            raise InputError(
                f"{movie.path}: the movie does not record its {name}; give {flag} "
                f"({'um per px' if flag == '--pixel-size' else 'frames per second'})"
            )
        if given is not None and stored is not None and abs(given / stored - 1) > 1e-3:
            warnings.warn(
                f"{movie.path}: {flag} {given:g} disagrees with the file's {name} "
                f"{stored:.6g}; using {given:g}",
                UserWarning,
                stacklevel=3,
            )
        values.append(float(given if given is not None else stored))
    if values[0] >= MAX_PIXEL_SIZE_UM:
        raise InputError(
            f"pixel size {values[0]:g} um/px is no microscope's (>= {MAX_PIXEL_SIZE_UM:g}): "
            f"in nm? give --pixel-size in um per px ({values[0] / 1000:g} for {values[0]:g} nm)"
        )
    return values[0], values[1]


def _positions(movie: Movie, frames: range | list[int] | None) -> list[int] | None:
    """Movie positions of the frame numbers asked (numbered files may have gaps)."""
    if frames is not None and len(frames) == 0:
        raise InputError(f"frames: the selection {frames!r} is empty")
    if frames is None or movie.frame_numbers is None:
        return None if frames is None else list(frames)
    wanted = np.asarray(list(frames), dtype=np.int64)
    numbers = movie.frame_numbers
    positions = np.flatnonzero(np.isin(numbers, wanted))
    if len(positions) == 0:
        raise InputError(
            f"{movie.path}: none of the frames asked ({wanted.min()}..{wanted.max()}) is in "
            f"the movie (frames {numbers.min()}..{numbers.max()})"
        )
    return [int(p) for p in positions]


def _resolve_params(
    movie: Movie, pixel_size_um, roller_diameter_um, diameter, minmass, engine, detect_options
) -> dict[str, Any]:
    """Detection parameters, the defaults measured in the movie (see track_movie)."""
    from rollers.tracking import defaults

    if isinstance(minmass, str) and minmass != "auto":
        raise InputError(f"minmass must be a number or 'auto', got {minmass!r}")
    _check_percentile(detect_options.get("percentile"))
    measured: dict[str, Any] = {}
    options = dict(detect_options)
    if diameter is None:
        sample = [movie[k] for k in defaults.sample_positions(movie.n_frames, 3)]
        sigma = defaults.feature_sigma(sample, invert=bool(options.get("invert")))
        roller_px = None
        if roller_diameter_um is not None and pixel_size_um is not None:
            defaults.check_roller_size(roller_diameter_um, pixel_size_um, sigma, movie.shape)
            roller_px = roller_diameter_um / pixel_size_um
        diameter = defaults.measured_diameter(sigma)
        if options.get("separation") is None:
            options["separation"] = defaults.default_separation(sigma, roller_px)
        measured["feature_sigma_px"] = sigma
    params = detection_params(diameter=diameter, **options)
    _check_against_frame(movie, params, "feature_sigma_px" in measured)
    if isinstance(minmass, str):
        params["minmass"] = auto_minmass(movie, engine=engine, **params)
    else:
        params["minmass"] = minmass
    params["_measured"] = measured
    return params


def _check_percentile(value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < 100:
        raise InputError(f"percentile must be a number in [0, 100), got {value!r}")


def _measured_search_range(movie: Movie, params, engine, memory) -> tuple[float, dict]:
    """Search range from displacements between consecutive frames across the movie."""
    from rollers.tracking import defaults

    options = dict(params)
    diameter = options.pop("diameter")
    parts: list[pd.DataFrame] = []
    # Pairs of consecutive frames spread over the movie, until some 50 features are seen.
    for start in defaults.sample_positions(max(movie.n_frames - 1, 1), 8):
        for k in (start, start + 1):
            if k < movie.n_frames:
                parts.append(_sample_locate(movie[k], diameter, engine, k, options))
        if sum(len(p) for p in parts) >= 100:
            break
    found = pd.concat(parts, ignore_index=True)
    if len(found) == 0:
        raise InputError(
            f"{movie.path}: no features found in {len(parts)} sample frames (diameter "
            f"{diameter} px, minmass {options.get('minmass')}); check --minmass, --diameter "
            "and --invert with --preview FRAME"
        )
    step, spacing = defaults.measured_step(found)
    search_range = defaults.search_range_from_step(step, memory)
    return search_range, {
        "step_px_p95": step,
        "spacing_px": spacing if np.isfinite(spacing) else None,
    }


def _check_movie_argument(path: object) -> None:
    sequence = hasattr(path, "__len__") and hasattr(path, "__getitem__")
    if not (isinstance(path, str | os.PathLike | np.ndarray | Movie) or sequence):
        raise InputError(
            "path must be a movie file, folder or glob pattern (str or path-like), an array "
            f"(n_frames, height, width) or a sequence of frames, got {type(path).__name__}"
        )


def frame_range(
    frames: tuple[int, int] | range | slice | Sequence[int] | None,
) -> range | list[int] | None:
    """The frames to track: a tuple ``(start, stop)`` is ``range(start, stop)``, as on the
    command line (``--frames 0:12`` and ``frames=(0, 12)`` both mean twelve frames); a
    list or array names frames one by one."""
    if isinstance(frames, slice):
        if frames.stop is None:
            raise InputError("frames: a slice needs a stop, e.g. slice(0, 100)")
        frames = range(frames.start or 0, frames.stop, frames.step or 1)
    if frames is None:
        return None
    if isinstance(frames, range):
        if len(frames) == 0 or frames.start < 0:
            raise InputError(
                f"frames {frames.start}:{frames.stop} selects no frame; need 0 <= start < stop"
            )
        return frames
    if isinstance(frames, str | bytes) or not isinstance(frames, Sequence | np.ndarray):
        raise InputError(
            f"frames must be (start, stop), a range, a slice or a list of frame numbers, "
            f"got {type(frames).__name__} {frames!r}"
        )
    values = list(frames)
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        raise InputError(f"frames must hold integers, got {frames!r}")
    if isinstance(frames, tuple):
        if len(values) != 2:
            raise InputError(
                f"frames as a tuple is (start, stop), got {len(values)} values; give a list "
                "to name frames one by one"
            )
        start, stop = (int(v) for v in values)
        if not 0 <= start < stop:
            raise InputError(f"frames ({start}, {stop}): need 0 <= start < stop")
        return range(start, stop)
    if not values:
        raise InputError("frames is an empty list: nothing to track")
    if min(values) < 0:
        raise InputError(f"frames must be >= 0, got {min(values)}")
    return [int(v) for v in values]


def _check_int(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    if value < low:
        raise InputError(f"{name} must be an integer >= {low}, got {value}")
    return int(value)


def _check_against_frame(movie: Movie, params: dict[str, Any], derived: bool) -> None:
    """Sizes in px must fit in a frame: a 99999 px feature would run for minutes first."""
    height, width = movie.shape[:2]
    side = min(height, width)
    diameter = params["diameter"]
    if diameter >= side:
        origin = " (from the roller diameter and the pixel size)" if derived else ""
        raise InputError(
            f"feature diameter {diameter} px{origin} does not fit in the frames "
            f"({width} x {height} px); a roller is a few px across (7 px for 4.8 um at "
            "1.15 um/px)"
        )
    for name in ("separation", "smoothing_size", "noise_size", "maxsize"):
        value = params.get(name)
        if value is None:
            continue
        values = np.atleast_1d(np.asarray(value, dtype=np.float64))
        if not np.isfinite(values).all() or (values < 0).any():
            raise InputError(f"{name} must be a finite number >= 0 (px), got {value!r}")
        if (values >= side).any():
            raise InputError(
                f"{name} = {value!r} px does not fit in the frames ({width} x {height} px)"
            )


def _check_search_range(movie: Movie, search_range_px, v0_um_s, pixel_size_um, fps) -> None:
    height, width = movie.shape[:2]
    side = min(height, width)
    given = search_range_px is not None
    step_px = search_range_px if given else v0_um_s / fps / pixel_size_um
    if step_px >= side:
        what = "search_range_px" if given else "the search range from v0_um_s / fps"
        raise InputError(
            f"{what} = {step_px:.4g} px is as large as the frames ({width} x {height} px); "
            "linking would compare every roller with every other"
        )


def _sample_locate(frame, diameter, engine, frame_no, options) -> pd.DataFrame:
    """locate on a sample frame; blank frames are normal here (the caller decides)."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="(Image contains no|Image is completely|All local maxima)"
        )
        return locate(frame, diameter, engine=engine, frame_no=frame_no, **options)


def auto_minmass(movie: Movie, *, n_sample: int = 5, engine: str = "fast", **params: Any) -> float:
    """minmass from ``n_sample`` frames spread over the movie (see
    :func:`tracking.defaults.robust_minmass`)."""
    from rollers.tracking.defaults import robust_minmass

    sample = np.unique(np.linspace(0, movie.n_frames - 1, n_sample).round().astype(int))
    options = {**params, "minmass": 0}
    diameter = options.pop("diameter")
    found = pd.concat(
        [_sample_locate(movie[int(k)], diameter, engine, int(k), options) for k in sample],
        ignore_index=True,
    )
    return robust_minmass(found["mass"].to_numpy())[0]


def annotate_frame(
    movie: Movie | str | os.PathLike[str] | np.ndarray,
    frame: int,
    path: str | os.PathLike[str] | None = None,
    *,
    pixel_size_um: float | None = None,
    channel: int | None = None,
    z: int | None = None,
    roller_diameter_um: float | None = None,
    diameter: int | None = None,
    minmass: float | str | None = "auto",
    engine: str = "fast",
    refine: str | None = None,
    **detect_options: Any,
) -> tuple[pd.DataFrame, np.ndarray]:
    """Detect the rollers in one frame and draw them: the picture for tuning parameters.

    The frame is contrast-stretched (0.5 and 99.9 percentiles) to 8-bit grey; each
    feature gets a circle of the feature diameter (green; red when its mass is within
    20% of ``minmass``), and the header line gives the frame, the feature count and the
    parameters. Written to ``path`` as PNG when given (atomically). ``refine`` is
    :func:`tracking.locate`'s optional disc fit.

    Returns
    -------
    features : DataFrame
        The features found (trackpy's columns).
    image : ndarray, shape (height, width, 3)
        The annotated picture (BGR, uint8).
    """
    import cv2

    own = not isinstance(movie, Movie)
    handle = open_movie(movie, channel=channel, z=z) if own else movie
    try:
        if not 0 <= int(frame) < handle.n_frames:
            raise InputError(f"{handle.path}: frame {frame} outside [0, {handle.n_frames})")
        params = _resolve_params(
            handle,
            pixel_size_um,
            roller_diameter_um,
            diameter,
            minmass,
            engine,
            detect_options,
        )
        params.pop("_measured", None)
        raw = handle[int(frame)]
    finally:
        if own:
            handle.close()
    options = dict(params)
    feature_diameter = options.pop("diameter")
    features = locate(
        raw, feature_diameter, engine=engine, frame_no=int(frame), refine=refine, **options
    )
    image = _stretch(raw)
    picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    minmass_value = float(params.get("minmass") or 0.0)
    for row in features.itertuples():
        faint = row.mass < 1.2 * minmass_value
        colour = (0, 0, 255) if faint else (0, 255, 0)
        centre = (round(row.x * 4), round(row.y * 4))
        cv2.circle(picture, centre, int(feature_diameter * 2), colour, 1, cv2.LINE_AA, shift=2)
    header = (
        f"frame {int(frame)}: {len(features)} features  diameter={feature_diameter} "
        f"minmass={minmass_value:.4g} engine={engine}"
    )
    cv2.putText(
        picture, header, (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 255), 1, cv2.LINE_AA
    )
    if path is not None:
        if not os.fspath(path).lower().endswith(".png"):
            raise InputError(f"{os.fspath(path)}: the annotated frame is written as .png")
        with atomic_output(path) as tmp:
            if not cv2.imwrite(str(tmp), picture):
                raise InputError(f"{os.fspath(path)}: cannot write the PNG")
    features.attrs["params"] = params
    return features, picture


def _stretch(raw: np.ndarray) -> np.ndarray:
    low, high = np.percentile(raw, [0.5, 99.9])
    if high <= low:
        high = low + 1
    scaled = (raw.astype(np.float64) - low) / (high - low)
    return (np.clip(scaled, 0, 1) * 255).astype(np.uint8)

"""Crocker-Grier feature detection with trackpy's meaning of every parameter.

Two engines behind :func:`locate`:

- ``engine="trackpy"`` calls :func:`trackpy.locate` itself;
- ``engine="fast"`` (default) computes trackpy.locate's features, the same ones. On 8- and
  16-bit frames (the cameras' formats) it runs the fused numba kernels of
  :mod:`tracking._kernels`: the band-pass (Gaussian low-pass minus boxcar, thresholded)
  one row at a time in float64 with scipy's operations in scipy's order, the conversion to
  integers with the histogram that gives the percentile threshold, the local-maximum test
  on OpenCV's grey dilation, and trackpy's centre-of-mass refinement with the
  minmass cut applied before the characterisation; trackpy's own ``where_close`` and
  static-error formula finish. The candidates, positions, mass, size, ecc, signal and
  raw_mass are then trackpy's bit for bit (``ep`` to ~1e-13 relative: the background
  variance is summed exactly). ``precision="float32"`` runs the low-pass in single
  precision, ~10 % faster, and moves a few band-pass pixels across an integer rounding:
  about 0.1 % of features differ on 8-bit frames. Other pixel types (float, 32-bit) take
  OpenCV filters with the same borders and rounding (features equal to ~1e-9 px).

Both return trackpy's columns ``y, x, mass, size, ecc, signal, raw_mass, ep, frame``.
:func:`locate_frames` runs either engine over a whole movie in chunks on several processes,
streaming, with bounded memory.
"""

from __future__ import annotations

import functools
import itertools
import math
import multiprocessing
import os
import threading
import warnings
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numba
import numpy as np
import pandas as pd
from rollers.tracking import _kernels
from rollers.tracking._worker import init_worker
from rollers.tracking.io import Movie, open_movie
from rollers.tracking.refine import REFINEMENTS, refine_disc
from tqdm.auto import tqdm

from rollers.core import InputError, check_positive

COLUMNS = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass", "ep", "frame"]
ENGINES = ("fast", "trackpy")
#: Arithmetic of the fast engine's band-pass: "float64" gives trackpy's features bit for
#: bit; "float32" is ~10 % faster and moves a few band-pass pixels across an integer
#: rounding (about 0.1 % of the features on 8-bit frames, < 0.01 px on 16-bit ones).
PRECISIONS = ("float64", "float32")
#: Parameters of :func:`trackpy.locate` that :func:`locate` passes on, with trackpy's defaults.
TRACKPY_DEFAULTS: dict[str, Any] = {
    "minmass": None,
    "maxsize": None,
    "separation": None,
    "noise_size": 1,
    "smoothing_size": None,
    "threshold": None,
    "invert": False,
    "percentile": 64,
    "topn": None,
    "preprocess": True,
    "max_iterations": 10,
    "characterize": True,
}


def default_diameter(roller_diameter_um: float, pixel_size_um: float) -> int:
    """Feature diameter for trackpy: the smallest odd number of pixels >= roller + 2 px.

    trackpy advises erring on the large side: the mask must hold the whole blurred disc
    (its edge blur adds about a pixel on each side), otherwise the centroid is pulled
    towards pixel centres. For the reference experiment (4.8 um at 1.15 um/px, 4.2 px)
    this gives 7.
    """
    size_px = check_positive("roller_diameter_um", roller_diameter_um) / check_positive(
        "pixel_size_um", pixel_size_um
    )
    diameter = math.ceil(size_px + 2.0)
    return diameter if diameter % 2 else diameter + 1


def detection_params(
    *,
    diameter: int | None = None,
    roller_diameter_um: float = 4.8,
    pixel_size_um: float | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Every parameter of :func:`locate`, with the defaults filled in.

    ``diameter`` (px, odd) wins; otherwise it is derived from the roller diameter and the
    pixel size by :func:`default_diameter`. Other keys are trackpy's (see
    :data:`TRACKPY_DEFAULTS`); unknown keys are an error.
    """
    unknown = sorted(set(overrides) - set(TRACKPY_DEFAULTS))
    if unknown:
        raise InputError(
            f"unknown detection parameter(s) {unknown}; expected {sorted(TRACKPY_DEFAULTS)}"
        )
    if diameter is None:
        if pixel_size_um is None:
            raise InputError("give the feature diameter in px, or pixel_size_um to derive it")
        diameter = default_diameter(roller_diameter_um, pixel_size_um)
    params = {"diameter": _odd_diameter(diameter), **TRACKPY_DEFAULTS}
    params.update({k: v for k, v in overrides.items() if v is not None or k in ("minmass",)})
    return params


def locate(
    frame: np.ndarray,
    diameter: int,
    *,
    engine: str = "fast",
    frame_no: int = 0,
    precision: str = "float64",
    refine: str | None = None,
    **params: Any,
) -> pd.DataFrame:
    """Locate the rollers in one frame (Crocker-Grier, trackpy's parameters and columns).

    Parameters
    ----------
    frame : ndarray, shape (height, width)
        Grey image, integer or float (see :func:`trackpy.locate`).
    diameter : int
        Odd feature diameter in px.
    engine : {"fast", "trackpy"}
        ``"trackpy"`` calls :func:`trackpy.locate`; ``"fast"`` gives the same features
        (bit for bit on 8/16-bit frames) more than ten times faster.
    frame_no : int
        Written to the ``frame`` column.
    precision : {"float64", "float32"}
        Arithmetic of the fast engine's band-pass. "float64" (default) gives trackpy's
        features bit for bit; "float32" is ~10 % faster and differs in ~0.1 % of the
        features of 8-bit frames (a few band-pass pixels round to the other integer).
    refine : {None, "disc"}
        Optional sub-pixel refinement after trackpy's: None keeps trackpy's centroid (the
        features of trackpy.locate); "disc" fits a blurred disc to the raw frame around
        each feature (:func:`tracking.refine.refine_disc`), closer to the Cramer-Rao
        bound at low SNR.
    **params
        trackpy's ``minmass, maxsize, separation, noise_size, smoothing_size, threshold,
        invert, percentile, topn, preprocess, max_iterations, characterize``.

    Returns
    -------
    DataFrame
        Columns ``y, x, mass, size, ecc, signal, raw_mass, ep, frame`` (px, frame).
    """
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if refine not in REFINEMENTS:
        raise InputError(f"refine must be one of {list(REFINEMENTS)}, got {refine!r}")
    frame = np.asarray(frame)
    if frame.ndim != 2:
        raise InputError(f"frame {frame_no}: expected a 2-D grey image, got shape {frame.shape}")
    if frame.dtype.kind not in "uif":
        raise InputError(f"frame {frame_no}: pixel type {frame.dtype} is not a number type")
    full = {**TRACKPY_DEFAULTS, **params}
    diameter = _odd_diameter(diameter)
    if engine == "fast" and precision not in PRECISIONS:
        raise InputError(f"precision must be one of {list(PRECISIONS)}, got {precision!r}")
    if engine == "fast" and refine is None and _fused(frame, full):
        # The common case, without pandas round trips: trackpy's columns straight away.
        columns = _locate_fast(frame, diameter, precision=precision, as_arrays=True, **full)
        n = len(columns["y"])
        columns["frame"] = np.full(n, frame_no, np.int64)
        for column in COLUMNS[:-1]:
            columns.setdefault(column, np.full(n, np.nan))
        return pd.DataFrame({c: columns[c] for c in COLUMNS})
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="I am interpreting the image")
        warnings.filterwarnings("ignore", category=PendingDeprecationWarning)
        if engine == "trackpy":
            import trackpy

            found = trackpy.locate(frame, diameter, engine="auto", **full)
        else:
            found = _locate_fast(frame, diameter, precision=precision, **full)
    found = found.reset_index(drop=True)
    if refine == "disc" and len(found):
        from trackpy.preprocessing import invert_image

        found = refine_disc(invert_image(frame) if full["invert"] else frame, found, diameter)
    found["frame"] = np.int64(frame_no)
    for column in COLUMNS:
        if column not in found:
            found[column] = np.nan
    return found[COLUMNS].astype({c: np.float64 for c in COLUMNS[:-1]})


def locate_frames(
    movie: Movie | str | os.PathLike[str] | np.ndarray,
    *,
    diameter: int,
    frames: Sequence[int] | range | None = None,
    engine: str = "fast",
    processes: int | str = 1,
    chunk_size: int = 32,
    progress: bool = True,
    **params: Any,
) -> pd.DataFrame:
    """Locate features in many frames: chunks of frames on ``processes`` worker processes.

    Workers reopen the movie file themselves, so frames never travel between processes;
    at most ``2 * processes`` chunks are in flight, so memory stays bounded whatever the
    movie length (the features themselves, a few hundred bytes each, are collected).
    Every worker uses one OpenCV thread: ``processes`` is the number of cores used.

    Parameters
    ----------
    movie : Movie, path or ndarray
        What :func:`tracking.io.open_movie` opens. In-memory arrays run in this process.
    diameter : int
        Odd feature diameter in px.
    frames : sequence of int, optional
        Frames to process (default all), in increasing order.
    engine : {"fast", "trackpy"}
        See :func:`locate`.
    processes : int or "auto"
        Worker processes (1: everything in this process; "auto": see
        :func:`worker_count`). Workers die with this process, whatever ends it.
    chunk_size : int
        Frames per task.
    progress : bool
        Show a progress bar.
    **params
        trackpy's detection parameters and ``refine`` (see :func:`locate`).

    Returns
    -------
    DataFrame
        All features, trackpy's columns, sorted by frame. A frame without features
        contributes nothing; a movie without any features gives an empty table and a
        warning.
    """
    own = not isinstance(movie, Movie)
    movie = open_movie(movie) if own else movie
    try:
        n_frames = len(_frame_list(frames, movie.n_frames))
        parts = list(
            iter_locate_frames(
                movie,
                diameter=diameter,
                frames=frames,
                engine=engine,
                processes=processes,
                chunk_size=chunk_size,
                progress=progress,
                **params,
            )
        )
    finally:
        if own:
            movie.close()
    features = pd.concat(parts, ignore_index=True) if parts else _empty()
    if features.empty:
        warn_no_features(movie.path, n_frames)
    return features


def iter_locate_frames(
    movie: Movie | str | os.PathLike[str] | np.ndarray,
    *,
    diameter: int,
    frames: Sequence[int] | range | None = None,
    engine: str = "fast",
    processes: int | str = 1,
    chunk_size: int = 32,
    progress: bool = True,
    **params: Any,
) -> Iterator[pd.DataFrame]:
    """The features of :func:`locate_frames` chunk by chunk, in frame order, as they come.

    Same parameters as :func:`locate_frames`. Each chunk of ``chunk_size`` frames yields
    one DataFrame (trackpy's columns, possibly empty), so a caller that writes them away
    (:class:`tracking.link.FeatureFile`) holds one chunk at a time: memory independent of
    the movie length, features included.
    """
    own = not isinstance(movie, Movie)
    movie = open_movie(movie) if own else movie
    try:
        frame_list = _frame_list(frames, movie.n_frames)
        chunks = [frame_list[i : i + chunk_size] for i in range(0, len(frame_list), chunk_size)]
        processes = worker_count(processes, len(frame_list), movie.shape)
        if processes > 1 and not movie.reopenable:  # in memory: no worker can reopen it
            processes = 1
        bar = tqdm(
            total=len(frame_list),
            desc="locate",
            unit="frame",
            disable=None if progress is None else not progress,  # None: on a terminal only
        )
        with bar:
            for part in _run_chunks(movie, chunks, diameter, engine, params, processes):
                bar.update(int(part.attrs.get("n_frames", 0)))
                yield part
    finally:
        if own:
            movie.close()


#: Below this many pixels x frames (about 120 frames of 2048^2, 1900 of 512^2: ~6 s of
#: detection on one core) one process finishes before worker processes would have
#: started and paid back their start-up (~3 s: a fresh interpreter importing numpy,
#: pandas, OpenCV, trackpy and the compiled kernels), so ``processes="auto"`` uses one.
#: On trackpy's walkthrough size (300 frames of 640 x 480, benchmarks/bench_short_movie.py)
#: the whole ``rollers track`` takes 1.5x longer with ``--processes 2`` than with one.
PARALLEL_MIN_PIXEL_FRAMES = 5e8


def worker_count(processes: int | str, n_frames: int, frame_shape: tuple[int, ...] | None) -> int:
    """Detection processes for a movie: ``processes`` as given when it is a number;
    ``"auto"``: one for short movies (see :data:`PARALLEL_MIN_PIXEL_FRAMES`), else the
    cores this process may use (at most 8: reading the frames becomes the limit)."""
    if processes == "auto":
        pixels = float(np.prod(frame_shape[-2:])) if frame_shape else 0.0
        if n_frames * pixels < PARALLEL_MIN_PIXEL_FRAMES:
            return 1
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            cores = os.cpu_count() or 1
        return max(1, min(cores, 8))
    if isinstance(processes, bool) or not isinstance(processes, (int, np.integer)):
        raise InputError(f"processes must be a positive integer or 'auto', got {processes!r}")
    if processes < 1:
        raise InputError(f"processes must be >= 1 (or 'auto'), got {processes}")
    return int(processes)


def warn_no_features(path: str, n_frames: int) -> None:
    """The warning for a movie in which no frame has any feature."""
    warnings.warn(
        f"{path}: no features found in {n_frames} frame(s); check minmass, "
        "diameter and invert (try the preview)",
        UserWarning,
        stacklevel=3,
    )


def suggest_minmass(features: pd.DataFrame, noise_sigmas: float = 5.0) -> float:
    """A minmass above the noise maxima: ``median + noise_sigmas * sigma`` of their mass.

    With ``minmass=0`` the band-passed noise gives thousands of faint local maxima per
    frame, far more than there are rollers; their masses form a bell whose median and
    width (``sigma = (q84 - q16) / 2``) barely feel the few bright rollers. Pure noise
    would need about 3.4 sigma (the largest of 20,000 noise maxima in a 2048^2 frame), but
    the band-passed edges of the posts add maxima just above it: at 4 sigma they make 3-5%
    of the features in movies with the reference experiment's roller density (~100
    rollers in a 2.4 mm field, posts at rho pi b^2 = 0.45), at 5 sigma (default) < 0.2%, while
    rollers down to SNR 4 stay above the cut (recall >= 99.8% on the synthetic movies of
    tests/test_tracking_accuracy.py). Otsu's threshold, tried first, fails here: the
    classes are too unequal in size.

    Parameters
    ----------
    features : DataFrame
        Features found with ``minmass=0`` on a few frames (``mass`` column).
    noise_sigmas : float
        How many noise widths above the median the cut sits.
    """
    mass = features["mass"].to_numpy()
    mass = mass[np.isfinite(mass)]
    if len(mass) < 10:
        return 0.0
    q16, q50, q84 = np.percentile(mass, [16, 50, 84])
    return float(q50 + noise_sigmas * (q84 - q16) / 2)


# --------------------------------------------------------------------------- fast engine


def _locate_fast(
    raw_image: np.ndarray,
    diameter: int,
    *,
    minmass,
    maxsize,
    separation,
    noise_size,
    smoothing_size,
    threshold,
    invert,
    percentile,
    topn,
    preprocess,
    max_iterations,
    characterize,
    precision="float64",
    as_arrays=False,
) -> pd.DataFrame | dict[str, np.ndarray]:
    """trackpy.locate's pipeline: the fused kernels of tracking._kernels for 8/16-bit
    frames, OpenCV for the full-frame steps otherwise (see the module doc). With
    ``as_arrays`` (fused path only) the columns come as a dict of arrays."""
    from trackpy.find import where_close
    from trackpy.preprocessing import invert_image
    from trackpy.refine import refine_com

    radius = (diameter // 2, diameter // 2)
    separation = _pair(separation, (diameter + 1, diameter + 1))
    smoothing_size = _pair(smoothing_size, (diameter, diameter))
    noise_size = _pair(noise_size, None)
    is_float = not np.issubdtype(raw_image.dtype, np.integer)
    if threshold is None:
        threshold = 1 / 255.0 if is_float else 1
    if invert:
        raw_image = invert_image(raw_image)
    if _fused(raw_image, {"preprocess": preprocess, "threshold": threshold}):
        columns = _locate_uint(
            raw_image,
            radius,
            separation,
            noise_size,
            smoothing_size,
            float(threshold),
            percentile,
            minmass,
            maxsize,
            topn,
            max_iterations,
            characterize,
            precision,
        )
        return columns if as_arrays else pd.DataFrame(columns)
    image = (
        _bandpass_cv(raw_image, noise_size, smoothing_size, threshold, precision)
        if preprocess
        else raw_image
    )
    scale_factor, image, histogram = _convert_to_int(
        image, np.uint8 if is_float else raw_image.dtype, threshold if preprocess else -1.0
    )
    margin = tuple(
        max(r, s // 2 - 1, m // 2)
        for r, s, m in zip(radius, separation, smoothing_size, strict=True)
    )
    coords = _local_maxima_cv(image, separation, percentile, margin, histogram)
    columns = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass"]
    if len(coords) == 0:
        return pd.DataFrame(columns=columns)
    refined = refine_com(
        raw_image,
        image,
        radius,
        coords,
        max_iterations=max_iterations,
        engine="auto",
        characterize=characterize,
    )
    # A candidate at or below minmass never removes a brighter one in where_close (the
    # dimmer of each close pair goes), so dropping it first changes nothing but the cost.
    refined = refined.loc[refined["mass"].to_numpy() / scale_factor > (minmass or 0)]
    refined = refined.reset_index(drop=True)
    if separation[0] > 0 and separation[1] > 0:
        to_drop = where_close(refined[["y", "x"]], separation, refined["mass"])
        refined = refined.drop(to_drop, axis=0).reset_index(drop=True)
    refined["mass"] /= scale_factor
    if "signal" in refined:
        refined["signal"] /= scale_factor
    keep = refined["mass"] > (0 if minmass is None else minmass)
    if maxsize is not None:
        keep &= refined["size"] < maxsize
    refined = refined.loc[keep].copy()
    if topn is not None and len(refined) > topn:
        refined = refined.iloc[np.argsort(refined["mass"].to_numpy())[-topn:]]
    if characterize and len(refined):
        refined["ep"] = _static_error_cv(image, raw_image, radius, noise_size, refined)
    return refined


def _fused(frame: np.ndarray, params: dict[str, Any]) -> bool:
    """Whether :func:`_locate_uint` takes this frame: 8/16-bit, band-passed, threshold
    >= 0, and box sums that fit int32."""
    if frame.dtype not in (np.uint8, np.uint16) or not params.get("preprocess", True):
        return False
    threshold = params.get("threshold")
    if threshold is not None and threshold < 0:
        return False
    return (frame.shape[1] + 64) * np.iinfo(frame.dtype).max < 2**31


_WORKSPACE = threading.local()


def _buffer(name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
    """A per-thread scratch array reused from frame to frame (no page faults per frame)."""
    store = _WORKSPACE.__dict__.setdefault("arrays", {})
    key = (name, shape, np.dtype(dtype))
    array = store.get(key)
    if array is None:
        store.clear() if len(store) > 8 else None
        array = store[key] = np.empty(shape, dtype)
    return array


@functools.lru_cache(maxsize=8)
def _masks(radius: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """trackpy's refinement masks, as the flat lists its numba loop walks (row-major)."""
    from trackpy.masks import binary_mask, cosmask, r_squared_mask, sinmask

    mask = binary_mask(radius, 2)
    mask_y, mask_x = (np.asarray(c, np.int64) for c in mask.nonzero())
    structure = mask.astype(np.uint8)
    return (
        mask_y,
        mask_x,
        np.ascontiguousarray(r_squared_mask(radius, 2)[mask]),
        np.ascontiguousarray(cosmask(radius)[mask], np.float64),
        np.ascontiguousarray(sinmask(radius)[mask], np.float64),
        structure,
    )


@functools.lru_cache(maxsize=8)
def _gaussian_kernels(noise_size: tuple, precision: str) -> tuple[np.ndarray, np.ndarray]:
    from trackpy.masks import gaussian_kernel

    dtype = np.float64 if precision == "float64" else np.float32
    return tuple(  # type: ignore[return-value]
        np.ascontiguousarray(gaussian_kernel(s, 4) if s > 0 else np.ones(1), dtype)
        for s in noise_size
    )


def _locate_uint(
    raw_image: np.ndarray,
    radius,
    separation,
    noise_size,
    smoothing_size,
    threshold: float,
    percentile,
    minmass,
    maxsize,
    topn,
    max_iterations,
    characterize,
    precision,
) -> dict[str, np.ndarray]:
    """trackpy.locate on an 8/16-bit frame with the fused kernels of tracking._kernels.

    Every step is trackpy's arithmetic (see that module): with ``precision="float64"`` the
    candidates, positions, mass, size, ecc, signal and raw_mass are trackpy's bit for bit;
    ``ep`` uses the exact background variance where numpy sums in floating point (~1e-13
    relative).
    """
    import cv2
    from trackpy.find import where_close
    from trackpy.masks import N_binary_mask
    from trackpy.uncertainty import _static_error

    for size in smoothing_size:
        if int(size) != size or size % 2 == 0:
            raise InputError(f"smoothing_size must be odd, got {smoothing_size}")
    if any(n >= s for n, s in zip(noise_size, smoothing_size, strict=True)):
        raise InputError("noise_size must be smaller than smoothing_size")
    raw_image = np.ascontiguousarray(raw_image)
    shape = raw_image.shape
    kernel_y, kernel_x = _gaussian_kernels(tuple(float(n) for n in noise_size), precision)
    bandpassed = _buffer("bandpass", shape, kernel_y.dtype)
    peak = _kernels.bandpass_uint(
        raw_image,
        kernel_y,
        kernel_x,
        int(smoothing_size[0]),
        int(smoothing_size[1]),
        threshold,
        bandpassed,
    )
    dtype = raw_image.dtype
    max_value = np.iinfo(dtype).max
    # trackpy.preprocessing.convert_to_int: max_value / image.max() (a numpy scalar).
    peak = bandpassed.dtype.type(peak)
    scale_factor = 1.0 if peak == 0 else max_value / peak
    image = _buffer("image", shape, dtype)
    histogram = np.zeros(max_value + 1 + 8, np.int64)
    _kernels.scale_to_int(bandpassed, bandpassed.dtype.type(scale_factor), image, histogram)
    columns = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass"]
    if not characterize:
        columns = columns[:3]
    margin = tuple(
        max(r, s // 2 - 1, m // 2)
        for r, s, m in zip(radius, separation, smoothing_size, strict=True)
    )
    level = _percentile_nonzero(image, percentile, histogram[: max_value + 1])
    if np.isnan(level):
        warnings.warn("Image is completely black.", UserWarning, stacklevel=4)
        return {c: np.empty(0) for c in columns}
    size = [int(2 * s / np.sqrt(2)) for s in separation]
    # scipy's grey_dilation puts an even box's extra pixel after the centre: OpenCV's
    # anchor (size - 1) // 2 does the same.
    anchor = ((size[1] - 1) // 2, (size[0] - 1) // 2)
    dilation = _buffer("dilation", shape, dtype)
    cv2.dilate(
        image,
        np.ones(size, np.uint8),
        dst=dilation,
        anchor=anchor,
        borderType=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    # For integer pixels, value > level is value > floor(level).
    coords = _kernels.maxima_of_dilation(
        image, dilation, dtype.type(math.floor(level)), int(margin[0]), int(margin[1])
    )
    if len(coords) == 0:
        warnings.warn("Image contains no local maxima.", UserWarning, stacklevel=4)
        return {c: np.empty(0) for c in columns}
    mask_y, mask_x, r2_mask, cos_mask, sin_mask, structure = _masks(tuple(radius))
    results, _ = _kernels.refine_centroids(
        raw_image,
        image,
        int(radius[0]),
        int(radius[1]),
        coords,
        max(int(max_iterations), 1),
        0.6,
        mask_y,
        mask_x,
        r2_mask,
        cos_mask,
        sin_mask,
        float(scale_factor),
        float(minmass or 0),
        bool(characterize),
    )
    results = results[:, : len(columns)]
    if separation[0] > 0 and separation[1] > 0 and len(results):
        to_drop = where_close(results[:, :2], separation, results[:, 2])
        if len(to_drop):
            results = np.delete(results, to_drop, axis=0)
    results[:, 2] /= scale_factor
    if characterize:
        results[:, 5] /= scale_factor
    keep = results[:, 2] > (0 if minmass is None else minmass)
    if maxsize is not None and characterize:
        keep &= results[:, 3] < maxsize
    results = results[keep]
    if topn is not None and len(results) > topn:
        order = np.argsort(results[:, 2])
        results = results[[order[-1]] if topn == 1 else order[-topn:]]
    refined = {c: np.ascontiguousarray(results[:, k]) for k, c in enumerate(columns)}
    if len(results) == 0:
        warnings.warn(
            "No maxima survived mass- and size-based filtering.", UserWarning, stacklevel=4
        )
    if characterize and len(results):
        covered = _disc_dilation(image, structure, shape)
        count, total, squares = _kernels.background_sums(raw_image, covered)
        if count == 0:
            black_level, noise = np.nan, np.nan
        else:
            black_level = total / count
            # Exact integer variance, correctly rounded (numpy's float sums agree to ~1e-13).
            variance = (count * squares - total * total) / count**2
            noise = np.nan if count == 1 else math.sqrt(variance)
        mass = refined["raw_mass"] - N_binary_mask(tuple(radius), 2) * black_level
        refined["ep"] = np.asarray(_static_error(mass, noise, tuple(radius), tuple(noise_size)))
    return refined


def _disc_dilation(image: np.ndarray, structure: np.ndarray, shape) -> np.ndarray:
    """``binary_dilation(image > 0, structure)`` (uint8 0/1), the disc as a union of
    centred rectangles: OpenCV dilates by a rectangle in two fast 1-D passes, by a disc
    in one slow 2-D pass, and the dilation by a union is the union of the dilations."""
    import cv2

    nonzero = _buffer("nonzero", shape, np.uint8)
    np.greater(image, 0, out=nonzero.view(bool))
    covered = _buffer("covered", shape, np.uint8)
    part = _buffer("part", shape, np.uint8)
    rectangles = _disc_rectangles(structure.tobytes(), structure.shape)
    for k, (height, width) in enumerate(rectangles):
        kernel = np.ones((height, width), np.uint8) if k or len(rectangles) > 1 else structure
        cv2.dilate(
            nonzero,
            kernel,
            dst=covered if k == 0 else part,
            borderType=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        if k:
            cv2.bitwise_or(covered, part, dst=covered)
    return covered


@functools.lru_cache(maxsize=8)
def _disc_rectangles(mask_bytes: bytes, shape: tuple[int, int]) -> tuple[tuple[int, int], ...]:
    """Centred rectangles (height, width) whose union is the symmetric mask."""
    mask = np.frombuffer(mask_bytes, np.uint8).reshape(shape).astype(bool)
    centre_y, centre_x = shape[0] // 2, shape[1] // 2
    half_widths = {}
    for dy in range(shape[0]):
        columns = np.flatnonzero(mask[dy])
        if len(columns):
            half_widths[abs(dy - centre_y)] = centre_x - columns[0]
    rectangles = []
    for width in sorted(set(half_widths.values())):
        reach = max(dy for dy, w in half_widths.items() if w >= width)
        rectangles.append((int(2 * reach + 1), int(2 * width + 1)))
    union = np.zeros(shape, bool)
    for height, width in rectangles:
        top, left = centre_y - height // 2, centre_x - width // 2
        union[top : top + height, left : left + width] = True
    if not np.array_equal(union, mask):  # not a disc-like mask: no shortcut
        return (shape,)
    return tuple(rectangles)


def _bandpass_cv(
    image: np.ndarray, noise_size, smoothing_size, threshold, precision: str = "float64"
) -> np.ndarray:
    """trackpy.preprocessing.bandpass with OpenCV filters (same borders, same rounding).

    Low-pass: separable Gaussian (trackpy's kernel) with zero padding, in ``precision``
    (float64 reproduces scipy to ~1e-13; float32 is faster and differs by ~1e-7 relative).
    Background: boxcar with edge replication, axis 0 then axis 1; for integer images each
    pass is truncated to an integer, as scipy does when filtering an integer array in place
    (box sums of integers are exact in float32, so the truncation is exact too).
    """
    import cv2
    from trackpy.masks import gaussian_kernel

    for size in smoothing_size:
        if size % 2 == 0:
            raise InputError(f"smoothing_size must be odd, got {smoothing_size}")
    if any(n >= s for n, s in zip(noise_size, smoothing_size, strict=True)):
        raise InputError("noise_size must be smaller than smoothing_size")
    integer = np.issubdtype(image.dtype, np.integer)
    depth = cv2.CV_64F if precision == "float64" or not integer else cv2.CV_32F
    # OpenCV filters float input much faster than it converts 16-bit input on the fly. In
    # float32 the darkest level is taken out first (and its low-pass, a known border
    # profile, added back below) so that a large camera offset costs no precision.
    exact_box = image.dtype in (np.uint8, np.uint16)
    offset = float(image.min()) if exact_box and depth == cv2.CV_32F else 0.0
    source = image.astype(np.float64 if depth == cv2.CV_64F else np.float32)
    if offset:
        source -= np.float32(offset)
    kernels = [gaussian_kernel(s, 4) if s > 0 else np.ones(1) for s in noise_size]
    if depth == cv2.CV_32F:
        kernels = [k.astype(np.float32) for k in kernels]
    lowpass = cv2.sepFilter2D(source, depth, kernels[1], kernels[0], borderType=cv2.BORDER_CONSTANT)
    if exact_box:
        # Exact integer box sums and floor division (numba): scipy's in-place integer
        # filtering truncates each pass, which these reproduce bit for bit.
        profiles = [_zero_padded_profile(n, k) for n, k in zip(image.shape, kernels, strict=True)]
        _subtract_boxcar(
            lowpass,
            image,
            int(smoothing_size[0]),
            int(smoothing_size[1]),
            float(threshold),
            offset,
            profiles[0],
            profiles[1],
        )
        return lowpass
    box_depth = cv2.CV_32F if integer else cv2.CV_64F
    background = source
    for axis, size in enumerate(smoothing_size):
        if size > 1:
            ksize = (1, size) if axis == 0 else (size, 1)  # OpenCV sizes are (width, height)
            background = cv2.boxFilter(
                background, box_depth, ksize, borderType=cv2.BORDER_REPLICATE
            )
            if integer:
                np.floor(background, out=background)
    if background is source:
        background = source.astype(lowpass.dtype)
    _subtract_threshold(lowpass, background, float(threshold))
    return lowpass


@numba.njit(cache=True, nogil=True)
def _floor_div(total, size, inverse):  # pragma: no cover - numba
    """``total // size`` for 0 <= total < 2**52 without an integer division."""
    q = np.int64(total * inverse)
    q += (q + 1) * size <= total
    q -= q * size > total
    return q


def _zero_padded_profile(length: int, kernel: np.ndarray) -> np.ndarray:
    """Low-pass of a row of ones with zero padding: 1 inside, less within a kernel of the
    edges (float64)."""
    return np.convolve(np.ones(length), np.asarray(kernel, np.float64), mode="same")


@numba.njit(cache=True, nogil=True)
def _subtract_boxcar(
    lowpass, image, size_y, size_x, threshold, offset, profile_y, profile_x
):  # pragma: no cover - numba
    """``lowpass += offset * low-pass of ones; lowpass -= boxcar(image)``, then zero below
    ``threshold``, in place, row by row.

    The boxcar is trackpy's: a running mean over ``size_y`` rows, truncated to an integer,
    then over ``size_x`` columns, truncated again, edges repeated (scipy's "nearest").
    Integer running sums make both truncations exact; the column sums are carried from row
    to row, so each row is touched once and the intermediate image is never stored.
    """
    height, width = image.shape
    half_y = size_y // 2
    half_x = size_x // 2
    inverse_y = 1.0 / size_y
    inverse_x = 1.0 / size_x
    column = np.zeros(width, np.int64)
    for d in range(-half_y, half_y + 1):
        row = min(max(d, 0), height - 1)
        for j in range(width):
            column[j] += image[row, j]
    mean_y = np.empty(width, np.int64)
    prefix = np.zeros(width + 2 * half_x + 1, np.int64)
    for i in range(height):
        for j in range(width):
            mean_y[j] = _floor_div(column[j], size_y, inverse_y)
        total = 0
        for k in range(half_x):
            total += mean_y[0]
            prefix[k + 1] = total
        for k in range(width):
            total += mean_y[k]
            prefix[half_x + k + 1] = total
        for k in range(half_x):
            total += mean_y[width - 1]
            prefix[half_x + width + k + 1] = total
        out = lowpass[i]
        row_offset = offset * profile_y[i]
        for j in range(width):
            box = _floor_div(prefix[j + size_x] - prefix[j], size_x, inverse_x)
            value = out[j] + row_offset * profile_x[j] - box
            out[j] = value if value >= threshold else 0.0
        add = min(i + half_y + 1, height - 1)
        sub = max(i - half_y, 0)
        for j in range(width):
            column[j] += np.int64(image[add, j]) - np.int64(image[sub, j])


@numba.njit(cache=True, nogil=True)
def _subtract_threshold(lowpass, background, threshold):  # pragma: no cover - numba
    """``lowpass -= background``, then zero below ``threshold``: one pass (np.where's rule)."""
    height, width = lowpass.shape
    for i in range(height):
        for j in range(width):
            value = lowpass[i, j] - background[i, j]
            lowpass[i, j] = value if value >= threshold else 0.0


@numba.njit(cache=True, nogil=True)
def _scale_to_int(image, scale, out, histogram):  # pragma: no cover - numba
    """``out = (scale * image).astype(out.dtype)`` for image >= 0 (truncation, as numpy),
    counting the values into ``histogram`` on the way (for the percentile threshold)."""
    height, width = image.shape
    for i in range(height):
        for j in range(width):
            out[i, j] = scale * image[i, j]
            histogram[out[i, j]] += 1


def _convert_to_int(image: np.ndarray, dtype: np.dtype, threshold_floor: float = -1.0):
    """trackpy.preprocessing.convert_to_int, in one pass for a non-negative band-pass.

    Returns ``(scale_factor, image, histogram)``; the histogram of the 8/16-bit result
    comes free with the conversion (None when another route was taken).
    ``threshold_floor`` is a known lower bound of ``image`` (the band-pass threshold).
    """
    if np.issubdtype(image.dtype, np.integer):
        return 1.0, image, None
    image_max = float(image.max())
    # The band-pass is >= 0 whenever its threshold is; check the minimum only otherwise.
    negative = threshold_floor < 0 and float(image.min()) < 0
    if negative or np.dtype(dtype) not in (np.uint8, np.uint16):
        from trackpy.preprocessing import convert_to_int

        return (*convert_to_int(image, dtype), None)
    scale = 1.0 if image_max == 0 else np.iinfo(dtype).max / image_max
    out = np.empty(image.shape, dtype)
    histogram = np.zeros(np.iinfo(dtype).max + 1, np.int64)
    # numpy multiplies a float32 array by a Python float in float32: do the same.
    _scale_to_int(image, image.dtype.type(scale), out, histogram)
    return scale, out, histogram


def _local_maxima_cv(
    image: np.ndarray, separation, percentile, margin, histogram: np.ndarray | None = None
) -> np.ndarray:
    """trackpy.find.grey_dilation(precise=False) with cv2.dilate and a histogram percentile."""
    import cv2

    threshold = _percentile_nonzero(image, percentile, histogram)
    if np.isnan(threshold):
        warnings.warn("Image is completely black.", UserWarning, stacklevel=3)
        return np.empty((0, 2))
    size = [int(2 * s / np.sqrt(2)) for s in separation]
    kernel = np.ones(size, np.uint8)
    # scipy centres even footprints one pixel earlier than OpenCV's default anchor.
    anchor = ((size[1] - 1) // 2, (size[0] - 1) // 2)
    if image.dtype in (np.uint8, np.uint16, np.int16, np.float32, np.float64):
        dilation = cv2.dilate(
            image, kernel, anchor=anchor, borderType=cv2.BORDER_CONSTANT, borderValue=0
        )
    else:
        from scipy import ndimage

        dilation = ndimage.grey_dilation(image, size, mode="constant")
    pos = _maxima_positions(image, dilation, threshold, margin)
    if len(pos) == 0:
        warnings.warn("Image contains no local maxima.", UserWarning, stacklevel=3)
    return pos


def _maxima_positions(image, dilation, threshold, margin) -> np.ndarray:
    """(row, col) of pixels equal to their dilation and above ``threshold``, row-major,
    outside the margins -- ``np.argwhere`` order, as trackpy."""
    import cv2

    my, mx = int(margin[0]), int(margin[1])
    height, width = image.shape
    if height - 2 * my <= 0 or width - 2 * mx <= 0:
        return np.empty((0, 2), np.int64)
    inner = image[my : height - my, mx : width - mx]
    inner_dilation = dilation[my : height - my, mx : width - mx]
    if image.dtype in (np.uint8, np.uint16, np.int16):
        # For integer pixels, value > t is value > floor(t): an exact integer comparison.
        equal = cv2.compare(inner, inner_dilation, cv2.CMP_EQ)
        above = cv2.compare(inner, float(math.floor(threshold)), cv2.CMP_GT)
        cv2.bitwise_and(equal, above, dst=equal)
        points = cv2.findNonZero(equal)
        if points is None:
            return np.empty((0, 2), np.int64)
        points = points.reshape(-1, 2)[:, ::-1].astype(np.int64)
    else:
        points = np.argwhere((inner == inner_dilation) & (inner > threshold))
    points += np.array([my, mx])
    return points


def _percentile_nonzero(
    image: np.ndarray, percentile: float, histogram: np.ndarray | None = None
) -> float:
    """np.percentile of the non-zero pixels (linear interpolation), from a histogram.

    Exact for 8- and 16-bit images: the two order statistics around the virtual index
    ``q (n - 1)`` are read off the cumulative histogram and interpolated as numpy does.
    """
    if image.dtype not in (np.uint8, np.uint16):
        not_black = image[np.nonzero(image)]
        return np.nan if len(not_black) == 0 else float(np.percentile(not_black, percentile))
    if histogram is None:
        import cv2

        bins = 256 if image.dtype == np.uint8 else 65536
        histogram = cv2.calcHist([image], [0], None, [bins], [0, bins]).ravel()
    counts = histogram.astype(np.int64)
    counts[0] = 0
    n = int(counts.sum())
    if n == 0:
        return np.nan
    virtual = (percentile / 100) * (n - 1)
    below = math.floor(virtual)
    cumulative = np.cumsum(counts)
    low = float(np.searchsorted(cumulative, below + 1))
    high = float(np.searchsorted(cumulative, min(below + 2, n)))
    t = virtual - below
    return low + t * (high - low) if t < 0.5 else high - (high - low) * (1 - t)


def _static_error_cv(image, raw_image, radius, noise_size, refined) -> np.ndarray:
    """trackpy's ``ep``: background mean/std outside the dilated features (cv2), then
    trackpy.uncertainty's static-error formula on the background-corrected mass."""
    import cv2
    from trackpy.masks import N_binary_mask, binary_mask
    from trackpy.uncertainty import _static_error

    structure = binary_mask(radius, 2).astype(np.uint8)
    covered = cv2.dilate(
        (image > 0).view(np.uint8), structure, borderType=cv2.BORDER_CONSTANT, borderValue=0
    )
    background = (covered == 0).view(np.uint8)
    n_background = int(cv2.countNonZero(background))
    if n_background == 0:
        black_level, noise = np.nan, np.nan
    else:
        if raw_image.dtype in (np.uint8, np.uint16, np.int16, np.int32, np.float32, np.float64):
            mean, std = cv2.meanStdDev(raw_image, mask=background)
            black_level, noise = float(mean[0, 0]), float(std[0, 0])
        else:
            values = raw_image[background.view(bool)]
            black_level, noise = float(values.mean()), float(values.std())
        if n_background == 1:
            noise = np.nan
    mass = refined["raw_mass"].to_numpy() - N_binary_mask(radius, 2) * black_level
    return np.asarray(_static_error(mass, noise, radius, noise_size))


# --------------------------------------------------------------------------- helpers


def _odd_diameter(diameter: Any) -> int:
    try:
        value = int(diameter)
    except (TypeError, ValueError):
        raise InputError(
            f"diameter must be an odd integer number of pixels, got {diameter!r}"
        ) from None
    if value != diameter or value < 3 or value % 2 == 0:
        raise InputError(f"diameter must be an odd integer >= 3 (px), got {diameter!r}; round up")
    return value


def _pair(value: Any, default: tuple | None) -> tuple:
    if value is None:
        return default  # type: ignore[return-value]
    if np.ndim(value) == 0:
        return (value, value)
    return tuple(value)[:2]


def _empty() -> pd.DataFrame:
    return pd.DataFrame(
        {c: pd.Series(dtype=np.int64 if c == "frame" else np.float64) for c in COLUMNS}
    )


def _frame_list(frames: Iterable[int] | None, n_frames: int) -> list[int]:
    if frames is None:
        return list(range(n_frames))
    frame_list = [int(f) for f in frames]
    bad = [f for f in frame_list if not 0 <= f < n_frames]
    if bad:
        raise InputError(f"frame {bad[0]} is outside the movie (0 <= frame < {n_frames})")
    if any(b <= a for a, b in itertools.pairwise(frame_list)):
        raise InputError("frames must be strictly increasing")
    return frame_list


def _locate_chunk(
    movie: Movie, chunk: list[int], diameter: int, engine: str, params: dict[str, Any]
) -> pd.DataFrame:
    parts = []
    for k in chunk:
        frame = movie[k]
        with warnings.catch_warnings():
            # Frames without maxima are normal (empty field); the caller warns once.
            warnings.filterwarnings(
                "ignore",
                message="(Image contains no|Image is completely"
                "|All local maxima|No maxima survived)",
            )
            found = locate(frame, diameter, engine=engine, frame_no=k, **params)
        if len(found):
            parts.append(found)
    result = pd.concat(parts, ignore_index=True) if parts else _empty()
    result.attrs["n_frames"] = len(chunk)
    return result


_WORKER_MOVIE: dict[str, Movie] = {}


def _worker_chunk(
    spec: dict[str, Any], chunk: list[int], diameter: int, engine: str, params: dict[str, Any]
) -> pd.DataFrame:
    """Run in a worker: open the movie once per process, locate a chunk of frames."""
    key = repr(sorted(spec.items()))  # path, channel, z plane
    movie = _WORKER_MOVIE.get(key)
    if movie is None:
        movie = open_movie(spec["path"], **{k: v for k, v in spec.items() if k != "path"})
        _WORKER_MOVIE[key] = movie
    return _locate_chunk(movie, chunk, diameter, engine, params)


def _run_chunks(
    movie: Movie,
    chunks: list[list[int]],
    diameter: int,
    engine: str,
    params: dict[str, Any],
    processes: int,
) -> Iterator[pd.DataFrame]:
    """Yield the features of each chunk, in order; bounded number of chunks in flight."""
    import cv2

    if processes == 1:
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            for chunk in chunks:
                yield _locate_chunk(movie, chunk, diameter, engine, params)
        finally:
            cv2.setNumThreads(threads)
        return
    # Not fork: a forked child of a process whose OpenCV thread pool is running hangs in
    # its first parallel call. The forkserver starts clean, compiles once
    # (tracking._forkserver) and forks the workers from there; both die with their parent
    # (tracking._worker). As with any multiprocessing, scripts need the
    # ``if __name__ == "__main__":`` guard.
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if "forkserver" in methods:
        context.set_forkserver_preload(["rollers.tracking._forkserver"])
    spec = movie.spec
    in_flight: list[Future] = []
    pool = ProcessPoolExecutor(max_workers=processes, mp_context=context, initializer=init_worker)
    finished = False
    try:
        for chunk in chunks:
            in_flight.append(pool.submit(_worker_chunk, spec, chunk, diameter, engine, params))
            if len(in_flight) >= 2 * processes:
                yield in_flight.pop(0).result()
        while in_flight:
            yield in_flight.pop(0).result()
        finished = True
    except BrokenProcessPool:
        raise InputError(
            f"{movie.path}: a detection worker died (out of memory, or a script "
            "without the if __name__ == '__main__': guard); try processes=1"
        ) from None
    finally:
        _close_pool(pool, wait=finished)


def _close_pool(pool: ProcessPoolExecutor, *, wait: bool) -> None:
    """Shut the pool down; when interrupted (Ctrl-C, SIGTERM, an error, the consumer gone)
    kill its workers at once instead of waiting for their chunks."""
    if wait:
        pool.shutdown(wait=True)
        return
    workers = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        if worker.is_alive():
            worker.kill()
    for worker in workers:
        worker.join(timeout=5)

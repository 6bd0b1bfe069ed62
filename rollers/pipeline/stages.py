"""Stage adapters: thin calls into tracking, lattice, analysis and simulate.

Each ``*_acquisition`` function reads its inputs, calls the owning package's public
function and writes its outputs into the (private, temporary) folder the cache gives it.
No physics lives here: this module only composes the four packages, converts nothing
but file formats, and records what it did.

Files per stage folder:

- track: ``tracks.parquet`` (trajectory table in px and frames, trackpy's convention, with
  the calibration in its metadata; the analysis reports it in um and s)
- segment: ``lattice.parquet`` (posts in um) and ``background.npy`` (image segmented)
- analyze: ``summary.json`` (numbers with errors and units) and ``curves.npz``
- compare: ``compare.json`` (model parameters) and ``curves.npz`` (model, experiment units)
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import logging
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rollers.core import InputError
from rollers.core.jsonio import write_json

#: Versions of the stage outputs; bump one to invalidate its cached outputs.
VERSIONS = {"track": "2", "segment": "1", "analyze": "2", "compare": "3"}
#: Packages whose code each stage runs: a change to their source invalidates the stage.
STAGE_PACKAGES = {
    "track": ("tracking",),
    "segment": ("lattice",),
    "analyze": ("analysis", "lattice"),
    "compare": ("analysis", "simulate"),
}


def stage_versions() -> dict[str, str]:
    """Each stage's version: its format number plus a hash of the code it runs.

    The hash covers the ``.py`` files of the packages the stage calls and the adapter
    module that calls them, so that upgrading (or editing) the toolkit recomputes exactly
    the stages whose code changed, while a plain rerun reuses everything.
    """
    here = Path(__file__).resolve().parent
    adapters = {
        "track": (here / "stages.py",),
        "segment": (here / "stages.py",),
        "analyze": (here / "analysis_adapter.py",),
        "compare": (here / "compare_stage.py",),
    }
    versions = {}
    for stage, number in VERSIONS.items():
        own = hashlib.sha256(b"".join(p.read_bytes() for p in adapters[stage])).hexdigest()
        versions[stage] = f"{number}+{_source_hash(STAGE_PACKAGES[stage])}+{own[:12]}"
    return versions


def _source_hash(packages: tuple[str, ...]) -> str:
    import importlib

    digest = hashlib.sha256()
    for name in packages:
        root = Path(importlib.import_module(f"rollers.{name}").__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


# --------------------------------------------------------------------------- probing


def read_post_image(
    path: str | os.PathLike[str],
    *,
    background: str = "median",
    max_frames: int = 51,
    frames: tuple[int, int] | None = None,
) -> np.ndarray:
    """The picture of the posts, as ``rollers lattice`` and ``rollers run`` both read it.

    A still picture (PNG, JPEG, BMP, a one-frame TIFF) is decoded by
    :func:`rollers.tracking.picture.read_picture`; a movie (TIFF stack, video, folder of
    frames) gives its still background, the temporal median or minimum of up to
    ``max_frames`` frames (:func:`rollers.lattice.segmentation.background_from_frames`), which
    removes the moving rollers. ``frames=(start, stop)`` restricts the movie's frames.
    Returns a 2-D float64 array.
    """
    from rollers.lattice.segmentation import background_from_frames
    from rollers.tracking.io import open_movie
    from rollers.tracking.picture import is_still_picture, read_picture

    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: no such file or folder")
    if os.path.isfile(name) and os.path.getsize(name) == 0:
        raise InputError(f"{name}: empty file")
    try:
        with _quiet_tifffile():
            if is_still_picture(name):
                return read_picture(name, what="post image")
            movie = open_movie(name)
            try:
                return background_from_frames(_FrameRange(movie, frames), background, max_frames)
            finally:
                movie.close()
    except InputError:
        raise
    except (OSError, ValueError, IndexError, KeyError) as error:
        # tifffile and OpenCV raise these on truncated or damaged files
        raise InputError(f"{name}: truncated or damaged file ({error})") from None


@contextlib.contextmanager
def _quiet_tifffile() -> Iterator[None]:
    """Hold back tifffile's log lines on a damaged file: the error says it in one line."""
    logger = logging.getLogger("tifffile")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def call_with_supported(function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Call ``function`` with the keyword arguments it accepts (drop the others).

    Lets the pipeline pass optional extras (``progress``, ``frames``) to functions that
    may or may not take them; user overrides are validated earlier, so nothing the user
    wrote is dropped silently.
    """
    try:
        parameters = inspect.signature(function).parameters
    except (TypeError, ValueError):
        return function(*args, **kwargs)
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return function(*args, **kwargs)
    return function(*args, **{k: v for k, v in kwargs.items() if k in parameters})


# --------------------------------------------------------------------------- stages


def track_acquisition(
    acquisition: Any,
    folder: Path,
    *,
    progress: bool = True,
    scheduler: str | None = None,
    chunk_cache: Path | None = None,
) -> dict[str, Any]:
    """Track the movie (tracking.track_movie) and write ``tracks.parquet`` (px, frames).

    With ``scheduler`` the frames are detected on that Dask cluster, every finished chunk
    kept in ``chunk_cache`` (a killed run resumes from it)."""
    from rollers.analysis.table import write_table
    from rollers.tracking import track_movie

    extras: dict[str, Any] = {
        "progress": progress,
        "roller_diameter_um": 2.0 * acquisition.roller_radius_um,
    }
    if acquisition.frames is not None:
        extras["frames"] = range(*acquisition.frames)
    _check_not_blank(acquisition.movie)
    if scheduler is not None:
        extras.update(scheduler=scheduler, chunk_cache=chunk_cache)
    options = {**extras, **acquisition.detection}
    table = call_with_supported(
        track_movie,
        acquisition.movie,
        pixel_size_um=acquisition.pixel_size_um,
        fps=acquisition.fps,
        **options,
    )
    if len(table) == 0:
        raise InputError(
            f"{acquisition.movie}: no trajectory tracked; look at a frame with "
            "'rollers track --preview' and set [detection] (diameter, minmass)"
        )
    write_table(table, folder / "tracks.parquet")
    return {
        "n_rows": len(table),
        "n_particles": int(table["particle"].nunique()),
        "n_frames": int(table["frame"].nunique()) if len(table) else 0,
    }


def segment_acquisition(acquisition: Any, folder: Path, *, progress: bool = True) -> dict[str, Any]:
    """Segment the posts (lattice.segmentation.segment_posts) from the picture or the movie.

    Without a post picture, the movie's still background (temporal median, which removes
    the moving rollers) is segmented instead. Writes ``lattice.parquet`` (posts in um),
    ``segmentation.json`` (both density estimates, fit diagnostics) and ``background.npy``
    (the image segmented, for the report's trajectory figures).
    """
    from rollers.lattice.core import save_lattice
    from rollers.lattice.segmentation import segment_posts

    if acquisition.posts is not None:
        image = read_post_image(acquisition.posts)
    else:
        image = read_post_image(acquisition.movie, frames=acquisition.frames)
    np.save(folder / "background.npy", np.asarray(image, dtype=np.float32))
    segmentation = call_with_supported(
        segment_posts,
        image,
        acquisition.pixel_size_um,
        acquisition.post_radius_um,
        interaction_range_um=acquisition.interaction_range_um,
        **acquisition.segmentation,
    )
    save_lattice(segmentation.lattice, folder / "lattice.parquet")
    summary = {**segmentation.summary(), "info": segmentation.info}
    write_json(folder / "segmentation.json", summary)
    return {"n_posts": segmentation.lattice.n, "rho_pi_b2": _finite(segmentation.rho_pi_b2)}


def _check_not_blank(path: Path, n_sample: int = 5) -> None:
    """Refuse a movie whose sampled frames are uniform (all black): nothing to track."""
    from rollers.tracking.io import open_movie

    with open_movie(path) as movie:
        picks = np.unique(np.linspace(0, movie.n_frames - 1, n_sample).round().astype(int))
        levels = set()
        for k in picks:
            frame = np.asarray(movie[int(k)])
            if frame.max() != frame.min():
                return
            levels.add(float(frame.flat[0]))
    shown = ", ".join(f"{v:g}" for v in sorted(levels))
    raise InputError(
        f"{path}: frames {', '.join(str(int(k)) for k in picks)} are uniform (every pixel "
        f"{shown}): nothing to track; is it the right movie?"
    )


class _FrameRange:
    """Frames ``start <= k < stop`` of a movie, indexable (for the background median)."""

    def __init__(self, movie: Any, frames: tuple[int, int] | None):
        start, stop = frames if frames is not None else (0, len(movie))
        self.movie = movie
        self.start = int(start)
        self.stop = min(int(stop), len(movie))

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def __getitem__(self, index: int) -> np.ndarray:
        if not 0 <= index < len(self):
            raise IndexError(index)
        return self.movie[self.start + index]

    def __iter__(self):
        return (self[i] for i in range(len(self)))


def analyze_acquisition(
    acquisition: Any,
    track_folder: Path,
    segment_folder: Path,
    folder: Path,
    *,
    settings: Mapping[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """Compute every statistic of the paper (analysis.summarize + the curves)."""
    from rollers.pipeline import analysis_adapter

    return analysis_adapter.analyze_to_folder(
        acquisition, track_folder, segment_folder, folder, settings=settings, progress=progress
    )


def compare_acquisition(
    acquisition: Any,
    analyze_folder: Path,
    folder: Path,
    *,
    settings: Mapping[str, Any],
    progress: bool = True,
) -> dict[str, Any]:
    """The matched model (rollers.pipeline.compare_stage) beside the experiment's curves."""
    from rollers.pipeline.compare_stage import compare_to_folder

    return compare_to_folder(analyze_folder, folder, settings=settings, progress=progress)


def build_report(
    experiment: Any,
    per_movie: Mapping[str, Mapping[str, Any]],
    out: Path,
    *,
    records: list[Any],
    command: str = "",
    progress: bool = True,
) -> tuple[Path, Path]:
    """Gather every stage output into ``report.html`` and ``summary.json``."""
    from rollers.pipeline.assemble import assemble_report

    return assemble_report(experiment, per_movie, out, records=records, command=command)


def read_json(path: Path) -> dict[str, Any]:
    """Read a JSON file written by a stage."""
    return json.loads(Path(path).read_text())


def _finite(value: float) -> float | None:
    return float(value) if value is not None and np.isfinite(value) else None

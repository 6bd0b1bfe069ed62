"""``rollers run``: every acquisition through track -> segment -> analyse -> compare -> report.

Each stage's output is cached in ``OUT/cache`` under a key made of its inputs' identities,
its parameters and its version (:mod:`rollers.pipeline.cache`), so a rerun after a change
recomputes only what depends on it, and a killed run restarts where it stopped.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rollers.core import InputError, check_output_path, folder_lock
from rollers.experiment import Acquisition, Experiment
from rollers.pipeline import stages as stage_functions
from rollers.pipeline.cache import StageCache, StageResult, StageSpec, fingerprint

#: Lock file of an output folder while a run (or compare) writes into it.
LOCK_NAME = ".run.lock"


@dataclass(frozen=True)
class Stages:
    """The stage implementations and their versions; tests swap in light ones.

    Each ``compute`` callable writes its files into the folder it is given and returns
    JSON-ready facts for the manifest. Bump a version when the stage's output changes.
    """

    track: Callable[..., dict[str, Any]] = stage_functions.track_acquisition
    segment: Callable[..., dict[str, Any]] = stage_functions.segment_acquisition
    analyze: Callable[..., dict[str, Any]] = stage_functions.analyze_acquisition
    compare: Callable[..., dict[str, Any]] = stage_functions.compare_acquisition
    report: Callable[..., tuple[Path, Path]] = stage_functions.build_report
    versions: dict[str, str] = field(default_factory=stage_functions.stage_versions)


@dataclass(frozen=True)
class RunResult:
    """What a run produced: the report, its JSON twin and every stage's record."""

    report: Path
    summary: Path
    stages: list[StageResult]

    @property
    def computed(self) -> list[StageResult]:
        """Stages computed by this run (not taken from the cache)."""
        return [s for s in self.stages if not s.cached]


def run_experiment(
    experiment: Experiment,
    out_dir: str | os.PathLike[str],
    *,
    compare_source: str | None = None,
    skip_compare: bool = False,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    stages: Stages | None = None,
    command: str = "",
    scheduler: str | None = None,
) -> RunResult:
    """Run (or resume) the whole pipeline on ``experiment`` and write the report in ``out_dir``.

    Parameters
    ----------
    experiment : Experiment
        A checked description (:func:`rollers.experiment.load_experiment`).
    out_dir : path-like
        Output folder: ``cache/`` (stage outputs), ``report.html``, ``summary.json``,
        ``run.log``.
    compare_source : {"reference", "simulate"}, optional
        Overrides ``[compare] source`` of the experiment.
    skip_compare : bool
        Do not compare with the model.
    progress : bool
        Show progress bars.
    log : callable, optional
        Receives one line per stage event (also appended to ``out_dir/run.log``).
    stages : Stages, optional
        Stage implementations (default: the toolkit's).
    command : str
        The command line, recorded in the report.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``; default the experiment's
        ``[dask] scheduler``): each movie's frames are detected in chunks on its workers
        (linking stays here, in frame order: the tracks of a local run).

    Returns
    -------
    RunResult

    Raises
    ------
    InputError
        If ``out_dir`` cannot be written, or another run (or compare) holds its lock
        (``out_dir/.run.lock``, taken over when its process is gone).
    """
    out = check_out_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stages = _on_cluster(stages or Stages(), scheduler or experiment.dask.get("scheduler"), out)
    # Two runs on one folder would both compute everything and the last writer would win.
    with folder_lock(out, what="rollers run", name=LOCK_NAME):
        return _run_locked(
            experiment, out, compare_source, skip_compare, progress, log, stages, command
        )


def _on_cluster(stages: Stages, scheduler: str | None, out: Path) -> Stages:
    """With a Dask scheduler, the track stage detects each movie's chunks of frames on its
    workers, every finished chunk kept in ``out/cache/chunks`` (a killed run resumes)."""
    if not scheduler:
        return stages
    track = functools.partial(
        stages.track, scheduler=scheduler, chunk_cache=out / "cache" / "chunks"
    )
    return dataclasses.replace(stages, track=track)


def _run_locked(
    experiment: Experiment,
    out: Path,
    compare_source: str | None,
    skip_compare: bool,
    progress: bool,
    log: Callable[[str], None] | None,
    stages: Stages | None,
    command: str,
) -> RunResult:
    stages = stages or Stages()
    logger = _Logger(out / "run.log", log)
    logger(f"run of {experiment.name} ({len(experiment.acquisitions)} movie(s)) in {out}")
    compare_settings = dict(experiment.compare)
    if compare_source is not None:
        compare_settings["source"] = compare_source
    cache = StageCache(out / "cache", logger)
    cache.remove_partial()
    records: list[StageResult] = []
    per_movie: dict[str, dict[str, StageResult]] = {}
    for acquisition in experiment.acquisitions:
        per_movie[acquisition.name] = _run_acquisition(
            cache,
            stages,
            acquisition,
            experiment,
            compare_settings,
            skip_compare,
            progress,
            records,
        )
    start = time.perf_counter()
    report, summary = stages.report(
        experiment, per_movie, out, records=records, command=command, progress=progress
    )
    logger(f"report written in {time.perf_counter() - start:.1f} s: {report}")
    return RunResult(report=report, summary=summary, stages=records)


def _run_acquisition(
    cache: StageCache,
    stages: Stages,
    acquisition: Acquisition,
    experiment: Experiment,
    compare_settings: dict[str, Any],
    skip_compare: bool,
    progress: bool,
    records: list[StageResult],
) -> dict[str, StageResult]:
    """Track, segment, analyse and compare one movie; each step cached."""
    done: dict[str, StageResult] = {}
    cache = _NamingCache(cache, acquisition.name)
    movie_id = fingerprint(acquisition.movie)
    track_spec = StageSpec(
        "track",
        acquisition.name,
        inputs={"movie": movie_id},
        params={
            "pixel_size_um": acquisition.pixel_size_um,
            "fps": acquisition.fps,
            "roller_radius_um": acquisition.roller_radius_um,
            "frames": acquisition.frames,
            "detection": acquisition.detection,
        },
        version=stages.versions["track"],
    )
    done["track"] = cache.run(
        track_spec, lambda folder: stages.track(acquisition, folder, progress=progress)
    )
    posts_id = fingerprint(acquisition.posts) if acquisition.posts is not None else movie_id
    segment_spec = StageSpec(
        "segment",
        acquisition.name,
        inputs={"posts": posts_id, "from_movie": acquisition.posts is None},
        params={
            "pixel_size_um": acquisition.pixel_size_um,
            "post_radius_um": acquisition.post_radius_um,
            "interaction_range_um": acquisition.interaction_range_um,
            "frames": acquisition.frames if acquisition.posts is None else None,
            "segmentation": acquisition.segmentation,
        },
        version=stages.versions["segment"],
    )
    done["segment"] = cache.run(
        segment_spec, lambda folder: stages.segment(acquisition, folder, progress=progress)
    )
    analyze_spec = StageSpec(
        "analyze",
        acquisition.name,
        inputs={"track": done["track"].key, "segment": done["segment"].key},
        params={
            "analysis": experiment.analysis,
            "roller_radius_um": acquisition.roller_radius_um,
            "post_radius_um": acquisition.post_radius_um,
            "interaction_range_um": acquisition.interaction_range_um,
        },
        version=stages.versions["analyze"],
    )
    done["analyze"] = cache.run(
        analyze_spec,
        lambda folder: stages.analyze(
            acquisition,
            done["track"].path,
            done["segment"].path,
            folder,
            settings=experiment.analysis,
            progress=progress,
        ),
    )
    if not skip_compare:
        compare_spec = StageSpec(
            "compare",
            acquisition.name,
            inputs={"analyze": done["analyze"].key},
            params={"compare": compare_settings},
            version=stages.versions["compare"],
        )
        done["compare"] = cache.run(
            compare_spec,
            lambda folder: stages.compare(
                acquisition,
                done["analyze"].path,
                folder,
                settings=compare_settings,
                progress=progress,
            ),
        )
    records.extend(done.values())
    return done


class _NamingCache:
    """A StageCache whose errors name the movie and the stage they come from."""

    def __init__(self, cache: StageCache, movie: str):
        self.cache = cache
        self.movie = movie

    def run(self, spec: StageSpec, compute: Callable[[Path], Any]) -> StageResult:
        try:
            return self.cache.run(spec, compute)
        except InputError as error:  # the same kind (ReferenceUnavailable...), named
            raise type(error)(f"movie '{self.movie}', {spec.stage}: {error}") from None


class _Logger:
    """Print stage events and append them to ``run.log`` (kept across reruns)."""

    def __init__(self, path: Path, echo: Callable[[str], None] | None):
        self.path = path
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))

    def __call__(self, line: str) -> None:
        stamped = f"{time.strftime('%H:%M:%S')} [{os.getpid()}] {line}"
        with open(self.path, "a") as handle:
            handle.write(stamped + "\n")
        self.echo(line)


def check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """Check that ``out_dir`` can be used as an output folder (a writable folder, not a file)."""
    return check_output_path(out_dir, folder=True, what="--out")

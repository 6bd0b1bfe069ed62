"""``rollers track``: movie -> trajectory table (Parquet), or an annotated preview frame."""

from __future__ import annotations

import argparse
import shutil

from rollers.core import InputError, check_output_path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``track`` subcommand."""
    parser = subparsers.add_parser(
        "track",
        help="track rollers in a movie (TIFF stack, folder of frames, AVI/MP4)",
        description=(
            "Detect rollers in every frame (Crocker-Grier, trackpy's parameters; fast OpenCV "
            "engine by default), link them (trackpy) and write the trajectory table in "
            "trackpy's convention: x, y in px, frame, the calibration (pixel size, fps) in "
            "its metadata; rollers analyze reports it in um and s. With --preview FRAME, "
            "write an annotated PNG of that frame instead, to "
            "tune the detection parameters."
        ),
    )
    parser.add_argument("movie", help="TIFF stack, folder of PNG/TIFF frames, or AVI/MP4")
    parser.add_argument(
        "--pixel-size",
        type=float,
        required=True,
        metavar="UM",
        help="pixel size in um (about 1.15 in the reference set-up)",
    )
    parser.add_argument("--fps", type=float, required=True, help="frames per second")
    parser.add_argument(
        "-o", "--output", required=True, help="trajectory table (.parquet), or the preview (.png)"
    )
    detect = parser.add_argument_group("detection (trackpy's meaning)")
    detect.add_argument(
        "--roller-diameter",
        type=float,
        default=4.8,
        metavar="UM",
        help="roller diameter in um, for the default feature diameter (4.8)",
    )
    detect.add_argument("--diameter", type=int, help="feature diameter in px (odd)")
    detect.add_argument(
        "--minmass", default="auto", help="minimum integrated brightness, or 'auto' (default)"
    )
    detect.add_argument("--separation", type=float, help="minimum separation in px")
    detect.add_argument("--percentile", type=float, default=64, help="default 64")
    detect.add_argument("--noise-size", type=float, default=1, help="Gaussian sigma, px")
    detect.add_argument("--smoothing-size", type=int, help="boxcar size in px (odd)")
    detect.add_argument("--maxsize", type=float, help="maximum radius of gyration, px")
    detect.add_argument("--invert", action="store_true", help="dark rollers on light")
    detect.add_argument("--engine", choices=("fast", "trackpy"), default="fast")
    detect.add_argument(
        "--refine",
        choices=("disc",),
        help="after trackpy's centroid, fit a blurred disc to each feature (closer to the "
        "Cramer-Rao bound; slower)",
    )
    detect.add_argument(
        "--processes",
        default="auto",
        help="detection processes, or 'auto' (default: one for short movies, else one per core)",
    )
    detect.add_argument(
        "--precision",
        choices=("float64", "float32"),
        default="float64",
        help="band-pass arithmetic: float64 gives trackpy's features exactly (default); "
        "float32 is ~10%% faster, ~0.1%% of 8-bit features differ",
    )
    detect.add_argument(
        "--frames",
        metavar="START:STOP",
        help="track only frames START <= k < STOP (frames=(START, STOP) in Python, "
        "frames = [START, STOP] in an experiment TOML)",
    )
    detect.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="detect chunks of frames on the workers of this running Dask scheduler (they "
        "must see the movie at the same path); linking stays here: the same tracks",
    )
    detect.add_argument(
        "--chunk-cache",
        metavar="DIR",
        help="with --scheduler: keep finished chunks here so a killed run resumes "
        "(default OUTPUT.chunks, removed once the table is written)",
    )
    link = parser.add_argument_group("linking")
    link.add_argument(
        "--v0",
        type=float,
        default=240.0,
        metavar="UM_S",
        help="expected speed, for the default search range (240 um/s)",
    )
    link.add_argument("--search-range", type=float, metavar="PX", help="trackpy search_range")
    link.add_argument("--memory", type=int, default=3, help="frames a roller may vanish (3)")
    link.add_argument("--predict", choices=("nearest_velocity",), help="velocity predictor")
    link.add_argument(
        "--min-length",
        type=int,
        default=1,
        metavar="FRAMES",
        help="drop tracks shorter than this many frames (default 1: keep all, as trackpy)",
    )
    parser.add_argument(
        "--preview",
        type=int,
        metavar="FRAME",
        help="write an annotated PNG of FRAME with its features, no tracking",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    parser.set_defaults(func=run)


def _minmass(value: str) -> float | str:
    if value == "auto":
        return value
    try:
        return float(value)
    except ValueError:
        raise InputError(f"--minmass must be a number or 'auto', got {value!r}") from None


def _chunk_cache(args: argparse.Namespace) -> str | None:
    if args.scheduler is None:
        return None
    return args.chunk_cache or f"{args.output}.chunks"


def _processes(value: str) -> int | str:
    if value == "auto":
        return value
    try:
        return int(value)
    except ValueError:
        raise InputError(f"--processes must be a whole number or 'auto', got {value!r}") from None


def _frames(value: str | None) -> range | None:
    if value is None:
        return None
    try:
        start, stop = (int(v) for v in value.split(":"))
    except ValueError:
        raise InputError(f"--frames must be START:STOP, got {value!r}") from None
    return range(start, stop)


def run(args: argparse.Namespace) -> int:
    """Run ``rollers track``."""
    from rollers.analysis import write_table
    from rollers.tracking import annotate_frame, track_movie

    options = {
        "separation": args.separation,
        "percentile": args.percentile,
        "noise_size": args.noise_size,
        "smoothing_size": args.smoothing_size,
        "maxsize": args.maxsize,
        "invert": args.invert,
        "refine": args.refine,
    }
    options = {k: v for k, v in options.items() if v is not None}
    suffix = ".png" if args.preview is not None else ".parquet"
    if not args.output.lower().endswith(suffix):
        what = "the annotated frame" if args.preview is not None else "the trajectory table"
        raise InputError(f"{args.output}: {what} is written as {suffix}")
    check_output_path(args.output, what="-o")  # before the work, not after an hour of it
    if args.preview is not None:
        features, _ = annotate_frame(
            args.movie,
            args.preview,
            args.output,
            pixel_size_um=args.pixel_size,
            roller_diameter_um=args.roller_diameter,
            diameter=args.diameter,
            minmass=_minmass(args.minmass),
            engine=args.engine,
            **options,
        )
        params = features.attrs["params"]
        print(
            f"frame {args.preview}: {len(features)} features (diameter {params['diameter']}, "
            f"minmass {params['minmass']:.4g}) -> {args.output}"
        )
        return 0
    if not args.output.lower().endswith(".parquet"):
        raise InputError(f"{args.output}: the trajectory table is written as .parquet")
    table = track_movie(
        args.movie,
        args.pixel_size,
        args.fps,
        roller_diameter_um=args.roller_diameter,
        diameter=args.diameter,
        minmass=_minmass(args.minmass),
        engine=args.engine,
        processes=_processes(args.processes),
        precision=args.precision,
        scheduler=args.scheduler,
        chunk_cache=_chunk_cache(args),
        frames=_frames(args.frames),
        v0_um_s=args.v0,
        search_range_px=args.search_range,
        memory=args.memory,
        predict=args.predict,
        min_length=args.min_length,
        progress=not args.no_progress,
        **options,
    )
    write_table(table, args.output)
    if args.scheduler is not None and args.chunk_cache is None:
        shutil.rmtree(_chunk_cache(args), ignore_errors=True)
    print(f"{table['particle'].nunique()} trajectories, {len(table)} positions -> {args.output}")
    return 0

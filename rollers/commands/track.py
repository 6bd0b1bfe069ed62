"""``rollers track``: movie -> trajectory table (Parquet), or an annotated preview frame."""

from __future__ import annotations

import argparse
import shutil
import sys
import warnings

from rollers.commands._options import add_quiet_flag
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
    parser.add_argument(
        "movie",
        help="TIFF stack (also OME-TIFF, ImageJ hyperstack), folder or glob of PNG/TIFF/BMP/"
        "JPEG frames, AVI/MP4, or a camera file (.cine, .seq, .nd2, .czi with their extras)",
    )
    parser.add_argument(
        "--pixel-size",
        type=float,
        metavar="UM",
        help="pixel size in um/px (about 1.15 in the reference set-up); default: from the "
        "file (OME-TIFF, ImageJ, camera metadata)",
    )
    parser.add_argument(
        "--fps",
        type=float,
        metavar="HZ",
        help="frames per second; default: from the file's frame interval",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE",
        help="trajectory table (.parquet), or the preview (.png)",
    )
    movie = parser.add_argument_group("movie axes")
    movie.add_argument(
        "--channel",
        type=int,
        metavar="C",
        help="channel to track in a multi-channel or RGB movie (0-based; default: the only "
        "channel; RGB frames are converted to luma when not given)",
    )
    movie.add_argument(
        "--z",
        type=int,
        metavar="PLANE",
        help="focal plane of a movie with a Z axis (0-based; required when it has several)",
    )
    detect = parser.add_argument_group("detection (trackpy's meaning; sizes in px)")
    detect.add_argument(
        "--roller-diameter",
        type=float,
        metavar="UM",
        help="roller diameter in um (4.8 in the reference experiment): checks the pixel "
        "size against the spots seen and sets the default separation",
    )
    detect.add_argument(
        "--diameter",
        type=int,
        metavar="PX",
        help="feature diameter in px (odd); default: measured in the movie (smallest odd "
        ">= 4 sigma of the spots)",
    )
    detect.add_argument(
        "--minmass",
        default="auto",
        metavar="MASS",
        help="minimum integrated brightness (grey levels x px), or 'auto' (default: 5 noise "
        "widths above the noise maxima, never above the features)",
    )
    detect.add_argument(
        "--separation",
        type=float,
        metavar="PX",
        help="minimum separation of features in px (default: 2.5 sigma of the spots, or the "
        "roller diameter; trackpy's diameter + 1 when --diameter is given)",
    )
    detect.add_argument(
        "--percentile",
        type=float,
        default=64,
        metavar="P",
        help="features must be brighter than this percentile of the frame, 0-100 (64)",
    )
    detect.add_argument(
        "--noise-size",
        type=float,
        default=1,
        metavar="PX",
        help="Gaussian low-pass sigma in px (1)",
    )
    detect.add_argument(
        "--smoothing-size",
        type=int,
        metavar="PX",
        help="boxcar background size in px (odd; default: the diameter)",
    )
    detect.add_argument(
        "--maxsize", type=float, metavar="PX", help="maximum radius of gyration in px"
    )
    detect.add_argument("--invert", action="store_true", help="dark features on a light background")
    detect.add_argument(
        "--engine",
        choices=("fast", "trackpy"),
        default="fast",
        help="detection engine: fast (OpenCV, default) or trackpy.locate itself",
    )
    detect.add_argument(
        "--refine",
        choices=("disc",),
        help="after trackpy's centroid, fit a blurred disc to each feature (closer to the "
        "Cramer-Rao bound; slower)",
    )
    detect.add_argument(
        "--processes",
        default="auto",
        metavar="N",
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
        help="track only frames START <= k < STOP (frame numbers, as in the table; "
        "frames=(START, STOP) in Python, "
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
    link = parser.add_argument_group("linking (trackpy's meaning)")
    link.add_argument(
        "--v0",
        type=float,
        metavar="UM_S",
        help="expected roller speed in um/s: search range from it (reference: 240); "
        "default: from the displacements measured between frames",
    )
    link.add_argument(
        "--search-range",
        type=float,
        metavar="PX",
        help="trackpy's search_range in px (default: measured, see --v0)",
    )
    link.add_argument(
        "--memory",
        type=int,
        default=3,
        metavar="FRAMES",
        help="frames a feature may vanish and keep its label (3)",
    )
    link.add_argument(
        "--predict",
        choices=("nearest_velocity",),
        help="velocity predictor (trackpy.predict.NearestVelocityPredict)",
    )
    link.add_argument(
        "--adaptive-stop",
        type=float,
        metavar="PX",
        help="trackpy's adaptive_stop in px: shrink the search range in dense regions "
        "down to this instead of failing with too many candidate links",
    )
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
    add_quiet_flag(parser)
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
    return range(start, stop)  # an empty or negative range is refused by track_movie


def _progress(args: argparse.Namespace) -> bool | None:
    """Progress bars on a terminal only (tqdm's ``disable=None``), never with --quiet."""
    return False if args.quiet else None


def run(args: argparse.Namespace) -> int:
    """Run ``rollers track``."""
    from rollers.analysis import write_table
    from rollers.tracking import annotate_frame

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
            channel=args.channel,
            z=args.z,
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
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        table = _track(args, options)
    for warning in caught:
        print(f"rollers track: warning: {warning.message}", file=sys.stderr)
    write_table(table, args.output)
    if args.scheduler is not None and args.chunk_cache is None:
        shutil.rmtree(_chunk_cache(args), ignore_errors=True)
    print(f"{table['particle'].nunique()} trajectories, {len(table)} positions -> {args.output}")
    return 0


def _track(args: argparse.Namespace, options: dict):
    from rollers.tracking import track_movie

    return track_movie(
        args.movie,
        args.pixel_size,
        args.fps,
        channel=args.channel,
        z=args.z,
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
        adaptive_stop=args.adaptive_stop,
        progress=_progress(args),
        **options,
    )

"""``rollers synth``: render a synthetic fluorescence movie with its truth table."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from rollers.commands._options import add_quiet_flag
from rollers.core import (
    InputError,
    atomic_outputs,
    check_in_range,
    check_output_path,
    check_positive,
)
from rollers.core import reference as ref

# Bytes per pixel held while a frame is rendered (signal, expected counts, noise, ADU).
_RENDER_BYTES_PER_PX = 40


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth`` subcommand."""
    parser = subparsers.add_parser(
        "synth",
        help="render a synthetic movie of rollers among posts, with the truth",
        description=(
            "Render trajectories (a trajectory table in um and s, or rollers simulated on "
            "the spot: constant speed, rotational diffusion, reflection from posts) and a "
            "post lattice into the movie a fluorescence camera would record. Writes the "
            "movie (.tif/.tiff, .avi, .mp4) and the truth table in px and frames."
        ),
    )
    parser.add_argument("-o", "--output", required=True, help="movie: .tif, .tiff, .avi, .mp4")
    parser.add_argument("--truth", help="truth table (.parquet); default OUTPUT.truth.parquet")
    parser.add_argument("--table", help="trajectory table (.parquet, um and s) to render")
    parser.add_argument("--lattice", help="post lattice file (.parquet/.json, um)")
    parser.add_argument(
        "--pixel-size",
        type=float,
        default=ref.PIXEL_SIZE_UM,
        metavar="UM",
        help=f"pixel size, um/px ({ref.PIXEL_SIZE_UM:g})",
    )
    parser.add_argument(
        "--fps", type=float, default=ref.FPS, metavar="HZ", help=f"frames per second ({ref.FPS:g})"
    )
    parser.add_argument(
        "--shape",
        type=int,
        nargs=2,
        default=(512, 512),
        metavar=("HEIGHT", "WIDTH"),
        help="frame size in px (512 512)",
    )
    parser.add_argument("--frames", type=int, default=200, help="frames to simulate (200)")
    parser.add_argument("--rollers", type=int, default=30, help="rollers to simulate (30)")
    parser.add_argument(
        "--v0",
        type=float,
        default=ref.SPEED_UM_S,
        metavar="UM_S",
        help=f"roller speed, um/s ({ref.SPEED_UM_S:g})",
    )
    parser.add_argument(
        "--D",
        type=float,
        default=ref.ROTATIONAL_DIFFUSIVITY_1_S,
        dest="D_rot",
        metavar="PER_S",
        help=f"rotational diffusivity, 1/s ({ref.ROTATIONAL_DIFFUSIVITY_1_S:g})",
    )
    parser.add_argument(
        "--rho-pi-b2",
        type=float,
        default=0.45,
        help="post density when no --lattice (0.45; 0 for none)",
    )
    parser.add_argument(
        "--post-radius",
        type=float,
        default=ref.POST_RADIUS_UM,
        metavar="UM",
        help=f"post radius b, um ({ref.POST_RADIUS_UM:g})",
    )
    parser.add_argument(
        "--roller-radius",
        type=float,
        default=ref.ROLLER_RADIUS_UM,
        metavar="UM",
        help=f"roller radius a, um ({ref.ROLLER_RADIUS_UM:g})",
    )
    parser.add_argument(
        "--bit-depth",
        type=int,
        choices=(8, 12, 16),
        default=16,
        help="bits per pixel of the camera (16)",
    )
    parser.add_argument(
        "--snr", type=float, default=10.0, help="peak roller signal / background noise std (10)"
    )
    parser.add_argument(
        "--exposure",
        type=float,
        default=0.5,
        help="exposure / frame interval, for motion blur (0.5)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (0)")
    add_quiet_flag(parser, dest="no_progress")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``rollers synth``."""
    from rollers.analysis import read_table, write_table
    from rollers.lattice import load_lattice
    from rollers.simulate.movie import render_movie
    from rollers.simulate.roller_motion import movie_lattice, roller_motion

    _check_sizes(args)
    height, width = args.shape
    field = (width * args.pixel_size, height * args.pixel_size)
    if args.lattice:
        posts = load_lattice(args.lattice)
    elif args.rho_pi_b2 > 0:
        posts = movie_lattice(
            field, rho_pi_b2=args.rho_pi_b2, b_um=args.post_radius, seed=args.seed
        )
    else:
        posts = None
    if args.table:
        table = read_table(args.table)
    else:
        if args.frames < 2 or args.rollers < 1:
            raise InputError("--frames must be >= 2 and --rollers >= 1")
        table = roller_motion(
            args.rollers,
            args.frames,
            fps=args.fps,
            field_um=field,
            v0_um_s=args.v0,
            D_rot=args.D_rot,
            roller_radius_um=args.roller_radius,
            lattice=posts,
            seed=args.seed,
        )
    truth_path = args.truth or str(Path(args.output).with_suffix("")) + ".truth.parquet"
    # The movie and its truth appear together or not at all.
    with atomic_outputs(args.output, truth_path) as (movie_tmp, truth_tmp):
        truth = render_movie(
            table,
            posts,
            movie_tmp,
            pixel_size_um=args.pixel_size,
            fps=args.fps,
            shape=(height, width),
            bit_depth=args.bit_depth,
            roller_radius_um=args.roller_radius,
            snr=args.snr,
            exposure=args.exposure,
            seed=args.seed + 1,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
        truth.attrs["source"] = str(args.output)
        write_table(truth, truth_tmp)
    n_frames = truth.attrs["params"]["n_frames"]
    print(f"{n_frames} frames {height}x{width} -> {args.output}; truth -> {truth_path}")
    return 0


def _check_sizes(args: argparse.Namespace) -> None:
    """Check every number against the frame and the machine before rendering anything."""
    pixel_size = check_positive("--pixel-size", args.pixel_size)
    check_positive("--fps", args.fps)
    check_positive("--v0", args.v0, allow_zero=True)
    check_positive("--D", args.D_rot, allow_zero=True)
    check_positive("--rho-pi-b2", args.rho_pi_b2, allow_zero=True)
    check_positive("--snr", args.snr)
    check_in_range("--exposure", args.exposure, 0.0, 1.0)
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    height, width = args.shape
    if height < 8 or width < 8:
        raise InputError(f"--shape must be at least 8 x 8 px, got {height} x {width}")
    side_um = min(height, width) * pixel_size
    for flag, radius in (
        ("--roller-radius", args.roller_radius),
        ("--post-radius", args.post_radius),
    ):
        check_positive(flag, radius)
        if 2 * radius > side_um:
            raise InputError(
                f"{flag} {radius:g} um: a disc {2 * radius:g} um across does not fit in the "
                f"frames ({width} x {height} px of {pixel_size:g} um = {side_um:g} um)"
            )
    memory = _physical_memory()
    needed = _RENDER_BYTES_PER_PX * height * width
    if memory and needed > memory / 2:
        raise InputError(
            f"--shape {height} {width}: rendering one frame needs ~{needed / 2**30:.3g} GiB, "
            f"more than half of this machine's {memory / 2**30:.3g} GiB"
        )
    if not args.table:
        field_um2 = height * width * pixel_size**2
        fits = int(field_um2 / (3.14159 * args.roller_radius**2))
        if args.rollers > max(fits // 2, 1):
            raise InputError(
                f"--rollers {args.rollers}: the field ({field_um2:.4g} um^2) holds at most "
                f"~{fits // 2} rollers of radius {args.roller_radius:g} um"
            )
    from rollers.simulate.camera import MOVIE_SUFFIXES

    if Path(args.output).suffix.lower() not in MOVIE_SUFFIXES:
        raise InputError(f"-o {args.output}: the movie must end in one of {list(MOVIE_SUFFIXES)}")
    if args.truth and not args.truth.lower().endswith(".parquet"):
        raise InputError(f"--truth {args.truth}: the truth table is written as .parquet")
    check_output_path(args.output, what="-o")
    if args.truth:
        check_output_path(args.truth, what="--truth")
    frames = args.frames if not args.table else 0
    bytes_out = frames * height * width * (1 if args.bit_depth == 8 else 2)
    folder = Path(args.output).resolve().parent
    while not folder.exists():
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if bytes_out > free:
        raise InputError(
            f"--frames {frames} of {height} x {width} px: the movie needs "
            f"{bytes_out / 2**30:.3g} GiB, {folder} has {free / 2**30:.3g} GiB free"
        )


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None

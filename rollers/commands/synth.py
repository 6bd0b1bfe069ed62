"""``rollers synth``: render a synthetic fluorescence movie with its truth table."""

from __future__ import annotations

import argparse
from pathlib import Path

from rollers.core import InputError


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
    parser.add_argument("--pixel-size", type=float, default=1.15, metavar="UM")
    parser.add_argument("--fps", type=float, default=188.0)
    parser.add_argument(
        "--shape", type=int, nargs=2, default=(512, 512), metavar=("HEIGHT", "WIDTH")
    )
    parser.add_argument("--frames", type=int, default=200, help="frames to simulate (200)")
    parser.add_argument("--rollers", type=int, default=30, help="rollers to simulate (30)")
    parser.add_argument("--v0", type=float, default=240.0, metavar="UM_S")
    parser.add_argument("--D", type=float, default=1.5, dest="D_rot", help="1/s")
    parser.add_argument(
        "--rho-pi-b2",
        type=float,
        default=0.45,
        help="post density when no --lattice (0.45; 0 for none)",
    )
    parser.add_argument("--post-radius", type=float, default=10.0, metavar="UM")
    parser.add_argument("--roller-radius", type=float, default=2.4, metavar="UM")
    parser.add_argument("--bit-depth", type=int, choices=(8, 12, 16), default=16)
    parser.add_argument(
        "--snr", type=float, default=10.0, help="peak roller signal / background noise std (10)"
    )
    parser.add_argument(
        "--exposure",
        type=float,
        default=0.5,
        help="exposure / frame interval, for motion blur (0.5)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``rollers synth``."""
    from rollers.analysis import read_table, write_table
    from rollers.lattice import load_lattice
    from rollers.simulate.movie import movie_lattice, render_movie, roller_motion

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
    truth = render_movie(
        table,
        posts,
        args.output,
        pixel_size_um=args.pixel_size,
        fps=args.fps,
        shape=(height, width),
        bit_depth=args.bit_depth,
        roller_radius_um=args.roller_radius,
        snr=args.snr,
        exposure=args.exposure,
        seed=args.seed + 1,
        progress=not args.no_progress,
    )
    truth_path = args.truth or str(Path(args.output).with_suffix("")) + ".truth.parquet"
    write_table(truth, truth_path)
    n_frames = truth.attrs["params"]["n_frames"]
    print(f"{n_frames} frames {height}x{width} -> {args.output}; truth -> {truth_path}")
    return 0

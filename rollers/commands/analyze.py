"""``rollers analyze``: the paper's statistics and figures for one trajectory table."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from rollers.core import InputError, atomic_folder, check_output_path, check_positive
from rollers.core.jsonio import dumps_json

HELP = "statistics and figures of one trajectory table (speed, VACF, D, MSD, alpha, l_c/L)"

DESCRIPTION = """\
Compute the statistics of Morin et al. on one trajectory table and write
DIR/summary.json and the figures as PNG (Figs. 1a-e, 2a-d, 3b of the paper):

  v0          peak of the speed PDF (Fig. 2a), in length_unit/time_unit
  D_half      1/t_half, where the heading autocorrelation VACF first falls to 1/2
              (the paper's D, Fig. 2b), in 1/time_unit; D_fit from an exponential fit
              of the initial decay; both with 1-sd bootstrap errors over trajectories
  MSD, alpha  MSD over all time origins (Fig. 2c); alpha = mean of power-law fits in
              7 windows of width 50 in v0 t/(2b) from 10 (Fig. 2d), +- their sd;
              narrower windows when the table is too short (listed under "assumed")
  l_c/L       largest dimension of the clusters swept by discs of radius a along the
              trajectories, over the window width L (Fig. 1b-e)
  radial      with --obstacles: density around isolated posts and its range l (Fig. 1a)

Tables: ours (.parquet, also filtered with pandas and saved with to_parquet), trackpy's
(.csv, .parquet, .h5 store; HDF5 needs pip install 'rollers[hdf5]'), TrackMate's (model
.xml, spots .csv). Units are read from the file (our metadata, TrackMate's units and
calibration), never guessed: a table that does not carry them needs --pixel-size and
--fps (trackpy's convention: positions in px), or --length-unit and --time-unit. A table
in px with its pixel size is reported in um and s.

  drift       the ensemble drift (trackpy.compute_drift) is always measured and
              reported (summary.json "drift"), with a warning when it makes more than
              10% of the MSD; --subtract-drift removes it before every statistic (a
              choice: rollers can move collectively).

Units are read from the table's metadata (length um, px or l; time s, frame or l/v0),
never guessed. Defaults from the reference experiment (a = 2.4 um, b = 10 um, converted
to the table's unit) apply when the table's params or the lattice do not say; every such
default is listed in summary.json under "assumed". Nothing is written unless everything
succeeded; bad input gives a one-line error and exit status 2.

DIR is written whole: the outputs go to a temporary folder renamed onto DIR at the end,
so DIR holds the files of exactly one run. An existing DIR is replaced if it is empty or
holds only an earlier analysis (summary.json and fig*.png); any other folder is refused.
"""


def register(subparsers) -> None:
    """Add the ``analyze`` subcommand."""
    parser = subparsers.add_parser(
        "analyze",
        help=HELP,
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "table",
        help="trajectory table: .parquet (rollers, trackpy, pandas), .csv (trackpy, "
        "TrackMate spots), .h5 (trackpy store), .xml (TrackMate model)",
    )
    units = parser.add_argument_group("calibration (for tables that do not carry it)")
    units.add_argument(
        "--pixel-size",
        type=float,
        metavar="UM",
        help="um per px; positions are then px (trackpy's convention)",
    )
    units.add_argument("--fps", type=float, metavar="HZ", help="frames per second")
    units.add_argument(
        "--length-unit",
        choices=("um", "px"),
        help="unit of x, y when the file does not say (without a pixel size, px "
        "gives statistics in px)",
    )
    units.add_argument(
        "--time-unit",
        choices=("s", "frame"),
        help="'frame': statistics per frame when no frame rate is known",
    )
    parser.add_argument(
        "--subtract-drift",
        action="store_true",
        help="remove the ensemble drift (measured and reported either way) before every statistic",
    )
    parser.add_argument(
        "--obstacles",
        metavar="FILE",
        help="post lattice (.parquet or .json from rollers lattice) in the table's length "
        "unit: enables the radial density and rho pi b^2",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: out/<table name>); created if missing",
    )
    parser.add_argument(
        "--radius",
        type=float,
        metavar="A",
        help="roller radius a for the cluster extent, in the statistics' length unit (um for a "
        "calibrated table) "
        "(default: params['a'], else 2.4 um)",
    )
    parser.add_argument(
        "--post-radius",
        type=float,
        metavar="B",
        help="post radius b for the reduced time v0 t/(2b), in the statistics' length unit "
        "(default: the lattice's b, params['b'], else 10 um)",
    )
    parser.add_argument(
        "--bootstrap",
        type=int,
        default=200,
        metavar="N",
        help="bootstrap replicates over trajectories for the errors of D (default 200)",
    )
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    parser.add_argument(
        "--lag-frames",
        type=int,
        default=1,
        metavar="K",
        help="frames over which velocities are taken (default 1)",
    )
    parser.add_argument(
        "--keep-localization-error",
        action="store_true",
        help="do not remove the static tracking error (estimated from the table and "
        "reported either way) from the MSD and D",
    )
    parser.add_argument("--no-figures", action="store_true", help="write summary.json only")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Analyse ``args.table``; write the summary and figures atomically."""
    from rollers.analysis import physical_units, read_table
    from rollers.analysis.summary import analyze_table

    _check_numbers(args)
    out = Path(args.out) if args.out else Path("out") / Path(args.table).stem
    check_output_path(out, folder=True, what="--out")
    here = Path.cwd()
    if out.resolve() in (here, *here.parents):
        raise InputError(f"--out {out}: the folder is replaced whole; give a subfolder")
    if out.is_dir() and not _replaceable(out):
        raise InputError(
            f"--out {out}: folder holds files that rollers analyze did not write; give a "
            "new folder, an empty one, or the folder of an earlier analysis (replaced whole)"
        )
    table = read_table(
        args.table,
        pixel_size=args.pixel_size,
        fps=args.fps,
        length_unit=args.length_unit,
        time_unit=args.time_unit,
    )
    obstacles = None
    if args.obstacles:
        from rollers.lattice import load_lattice

        try:
            obstacles = load_lattice(args.obstacles)
        except InputError:
            raise
        except (KeyError, ValueError, TypeError) as error:
            raise InputError(f"{args.obstacles}: not a lattice file ({error})") from None
        if obstacles.n == 0:
            raise InputError(
                f"{args.obstacles}: the lattice holds no posts; segment a picture where "
                "posts are found, or leave out --obstacles"
            )
        unit = physical_units(table).attrs["length_unit"]  # what the statistics use
        if obstacles.length_unit != unit:
            raise InputError(
                f"{args.obstacles}: lattice is in {obstacles.length_unit!r}, the table in {unit!r}"
            )
    progress = True if len(table) > 200_000 and sys.stderr.isatty() else None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            result = analyze_table(
                table,
                obstacles,
                radius=args.radius,
                b=args.post_radius,
                n_bootstrap=args.bootstrap,
                seed=args.seed,
                lag_frames=args.lag_frames,
                correct_localization_error=not args.keep_localization_error,
                subtract_drift=args.subtract_drift,
                progress=progress,
            )
    except InputError as error:
        raise InputError(f"{args.table}: {error}") from None
    for warning in caught:
        print(f"rollers analyze: warning: {warning.message}", file=sys.stderr)
    summary = dict(result.summary)
    summary["table"] = os.fspath(args.table)
    if args.obstacles:
        summary["obstacles_file"] = os.fspath(args.obstacles)
    # Render everything in memory first: nothing is written unless all of it succeeded.
    files: dict[str, bytes] = {"summary.json": (dumps_json(summary, indent=2) + "\n").encode()}
    if not args.no_figures:
        from rollers.analysis.plots import analysis_figures, png_bytes

        for name, fig in analysis_figures(result).items():
            files[f"{name}.png"] = png_bytes(fig)
    # One folder swapped in whole: no figure of an earlier run survives beside the new
    # summary, and a failure leaves the earlier folder as it was.
    with atomic_folder(out, replace=_replaceable) as tmp:
        for name, payload in files.items():
            (tmp / name).write_bytes(payload)
    print(_report(summary, out, sorted(files)))
    return 0


def _check_numbers(args: argparse.Namespace) -> None:
    for flag, value, low in (
        ("--bootstrap", args.bootstrap, 0),
        ("--seed", args.seed, 0),
        ("--lag-frames", args.lag_frames, 1),
    ):
        if value < low:
            raise InputError(f"{flag} must be >= {low}, got {value}")
    for flag, value in (("--radius", args.radius), ("--post-radius", args.post_radius)):
        if value is not None:
            check_positive(flag, value)


def _replaceable(folder: Path) -> bool:
    """An empty folder, or one holding only what an earlier ``rollers analyze`` wrote."""
    names = [p.name for p in folder.iterdir()]
    if not names:
        return True
    ours = all(n == "summary.json" or (n.endswith(".png") and n.startswith("fig")) for n in names)
    return ours and "summary.json" in names


def _drift_line(drift: dict, units: dict) -> str:
    if drift.get("speed") is None:
        return "drift   = n/a"
    state = "subtracted" if drift.get("subtracted") else "not subtracted"
    return (
        f"drift   = {drift['speed']:.4g} {units['speed']} ({drift['total_displacement']:.3g} "
        f"{units['length']} in all, {drift['fraction_of_msd']:.0%} of the MSD; {state})"
    )


def _report(summary: dict, out: Path, names: list[str]) -> str:
    units = summary["units"]

    def fmt(value, sd=None):
        if value is None:
            return "n/a"
        text = f"{value:.4g}"
        return f"{text} +- {sd:.2g}" if sd is not None else text

    lines = [
        f"v0      = {fmt(summary['v0'])} {units['speed']}",
        f"D_half  = {fmt(summary['D_half'], summary['D_half_sd'])} {units['D']}",
        f"D_fit   = {fmt(summary['D_fit'], summary['D_fit_sd'])} {units['D']}",
        f"alpha   = {fmt(summary['alpha'], summary['alpha_sd'])}",
        f"l_c/L   = {fmt(summary['l_c_over_L'])}",
        _drift_line(summary.get("drift") or {}, units),
        f"wrote {', '.join(names)} to {out}/",
    ]
    return "\n".join(lines)

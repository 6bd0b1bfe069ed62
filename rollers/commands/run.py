"""``rollers run EXPERIMENT.toml --out DIR``: movies to the paper's figures and a report."""

from __future__ import annotations

import argparse
import shlex
import sys

from rollers.commands._options import add_quiet_flag
from rollers.core import InputError
from rollers.experiment import COMPARE_SOURCES, load_experiment


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help="track, segment, analyse and compare an experiment; write an HTML report",
        description=(
            "Run the whole pipeline on an experiment description (a TOML file or a folder "
            "of them): tracking -> post segmentation -> analysis -> comparison with the "
            "model -> report. Each stage is cached in DIR/cache; a rerun recomputes only "
            "what a change affects, and an interrupted run resumes where it stopped. "
            "Ends by printing the path of the report. One run at a time per DIR: a "
            "second one on the same DIR stops at once (DIR/.run.lock names the holder)."
        ),
    )
    parser.add_argument("experiment", help="experiment TOML file, or a folder of TOML files")
    parser.add_argument("--out", required=True, help="output folder (cache, report, summary)")
    parser.add_argument(
        "--compare",
        choices=COMPARE_SOURCES,
        default=None,
        help="model curves from the bundled reference ('reference') or simulated on the "
        "spot ('simulate'); default: the experiment's [compare] source",
    )
    parser.add_argument(
        "--fallback-simulate",
        action="store_true",
        help="simulate the model on the spot where the bundled reference curves are "
        "missing (default: that is an error)",
    )
    parser.add_argument(
        "--no-compare", action="store_true", help="skip the comparison with the model"
    )
    add_quiet_flag(parser)
    parser.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="detect the movies' frames on this running Dask scheduler's workers "
        "(default: [dask] scheduler of the experiment, else locally)",
    )
    parser.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    """Check everything, run the pipeline and print the report's path."""
    from rollers.pipeline.compare_stage import compare_warnings, with_fallback
    from rollers.pipeline.runner import check_out_dir, run_experiment
    from rollers.simulate.matching import ReferenceUnavailable

    out = check_out_dir(args.out)
    experiment = with_fallback(load_experiment(args.experiment), args.fallback_simulate)
    try:
        result = run_experiment(
            experiment,
            out,
            compare_source=args.compare,
            skip_compare=args.no_compare,
            progress=not args.quiet and sys.stderr.isatty(),  # bars on a terminal only
            command="rollers " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
            scheduler=args.scheduler,
        )
    except ReferenceUnavailable as error:
        raise InputError(
            f"{error}; use --compare simulate for the model simulated on the spot, "
            "--fallback-simulate to simulate where the bundled curves are missing, or "
            "--no-compare"
        ) from None
    for movie, text in compare_warnings(result.stages):
        print(
            f"rollers run: warning: movie '{movie}': {text} (--compare simulate)", file=sys.stderr
        )
    computed = len(result.computed)
    print(
        f"{computed} stage(s) computed, {len(result.stages) - computed} from cache; "
        f"summary: {result.summary}",
        file=sys.stderr,
    )
    print(result.report.resolve())
    return 0

"""``rollers compare EXPERIMENT.toml --out DIR``: each movie beside the model at its parameters."""

from __future__ import annotations

import argparse
import json
import shlex
import sys

from rollers.commands._options import add_quiet_flag
from rollers.core import InputError
from rollers.experiment import COMPARE_SOURCES, load_experiment


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand."""
    parser = subparsers.add_parser(
        "compare",
        help="measured v0, D, rho, b, l of each movie and the matching model's curves",
        description=(
            "For each movie of the experiment, take the measured v0, D, rho pi b^2, post "
            "radius b and interaction range l (radial-density plateau), and lay the matching "
            "model (B l/v0 = 5 plus a hard core of radius b, as in the paper) over the "
            "experiment: MSD, alpha(t), VACF and speed PDF in the experiment's units. The "
            "model curves come from the bundled reference curves, or are simulated on the "
            "spot with --source simulate; when the requested source cannot serve, the "
            "command fails (exit 2) unless --fallback-simulate is given. Tracking and "
            "analysis are cached as for 'rollers run' (same DIR). Prints the comparison "
            "table, then the report's path."
        ),
    )
    parser.add_argument("experiment", help="experiment TOML file, or a folder of TOML files")
    parser.add_argument("--out", required=True, help="output folder (shared with 'rollers run')")
    parser.add_argument(
        "--source",
        choices=COMPARE_SOURCES,
        default=None,
        help="bundled reference curves or a simulation on the spot "
        "(default: the experiment's [compare] source)",
    )
    parser.add_argument(
        "--fallback-simulate",
        action="store_true",
        help="simulate the model on the spot where the bundled reference curves are "
        "missing (default: that is an error)",
    )
    add_quiet_flag(parser)
    parser.set_defaults(func=compare_command)


def compare_command(args: argparse.Namespace) -> int:
    """Run the pipeline up to the comparison (cached) and print measured vs model."""
    from rollers.pipeline.compare_stage import compare_warnings, with_fallback
    from rollers.pipeline.runner import check_out_dir, run_experiment
    from rollers.simulate.matching import ReferenceUnavailable

    out = check_out_dir(args.out)
    experiment = with_fallback(load_experiment(args.experiment), args.fallback_simulate)
    try:
        result = run_experiment(
            experiment,
            out,
            compare_source=args.source,
            progress=not args.quiet and sys.stderr.isatty(),  # bars on a terminal only
            command="rollers " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        )
    except ReferenceUnavailable as error:
        raise InputError(
            f"{error}; use --source simulate for the model simulated on the spot, or "
            "--fallback-simulate to simulate where the bundled curves are missing"
        ) from None
    for movie, text in compare_warnings(result.stages):
        print(
            f"rollers compare: warning: movie '{movie}': {text} (--source simulate)",
            file=sys.stderr,
        )
    print(comparison_table(result.stages))
    print(result.report.resolve())
    return 0


def comparison_table(stages: list) -> str:
    """Plain-text table: the measured parameters and alpha beside the model's alpha."""
    header = (
        f"{'movie':<14} {'rho pi b^2':>10} {'v0 um/s':>8} {'D 1/s':>7} {'b um':>6} "
        f"{'l um':>6} {'alpha':>6} {'model':>6}  source"
    )
    lines = [header, "-" * len(header)]
    for record in stages:
        if record.spec.stage != "compare":
            continue
        compare = json.loads((record.path / "compare.json").read_text())
        match, alpha = compare["match"], compare["alpha_model"]
        analysis = next(
            s for s in stages if s.spec.stage == "analyze" and s.spec.label == record.spec.label
        )
        summary = json.loads((analysis.path / "summary.json").read_text())
        lines.append(
            f"{record.spec.label:<14} {_f(match['rho_pi_b2']):>10} {_f(match['v0']):>8} "
            f"{_f(match['D']):>7} {_f(match['b']):>6} {_f(match['l']):>6} "
            f"{_f(summary.get('alpha')):>6} {_f(alpha.get('alpha')):>6}  "
            f"{compare['model']['source']}"
        )
    return "\n".join(lines)


def _f(value: object) -> str:
    try:
        return f"{float(value):.3g}"  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "-"

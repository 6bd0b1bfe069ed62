"""Shared steps of the reproduction scripts (paper Figs. 3-5): run a sweep, pool it, plot.

Imported by ``scripts/reproduce_fig*.py``; not a script itself.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
from rollers.simulate.reference_curves import write_reference
from rollers.simulate.sweep import collect_results, expand_tasks, load_config, run_sweep
from rollers.simulate.sweep.studies import ESTIMATOR, combine_estimators, select_estimator

from rollers.core import InputError, atomic_output

REPO = Path(__file__).resolve().parents[1]


def parse_args(study: str, doc: str) -> argparse.Namespace:
    """Command line shared by the scripts: config, output folder, scheduler, reference."""
    parser = argparse.ArgumentParser(description=doc)
    parser.add_argument(
        "--config", type=Path, default=REPO / "configs" / f"{study}.toml", help="sweep config"
    )
    parser.add_argument("--out", type=Path, default=None, help="default runs/<sweep name>")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address")
    parser.add_argument("--workers", type=int, default=2, help="local-cluster processes")
    parser.add_argument(
        "--write-reference",
        action="store_true",
        help="also pool the sweep into data/reference/<sweep name>.parquet",
    )
    parser.add_argument(
        "--bootstrap", type=int, default=100, help="resamples of the seeds (Fig. 3 errors)"
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args()


def estimators(curves: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    """(curves analysed, curves plotted, name of the estimator).

    With the engine's time-origin average (sweeps run with ``msd_dt``) the fixed points
    and late exponents use it; the plotted curves take the MSD from the origin below
    ``msd_dt`` (the ballistic flight) and the time average above. Older sweeps have only
    the MSD from the origin.
    """
    if ESTIMATOR in curves:
        return select_estimator(curves), combine_estimators(curves), "time-origin average"
    return curves, curves, "MSD from the origin"


def run_and_collect(args: argparse.Namespace) -> tuple[Any, pd.DataFrame, pd.DataFrame, Path]:
    """Run (or resume) the sweep, then return (config, curves, summaries, out folder)."""
    config = load_config(args.config)
    out = args.out or REPO / "runs" / config.name
    report = run_sweep(
        config,
        out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not args.no_progress,
    )
    print(
        f"sweep {report.name}: {len(report.task_ids)} tasks ({report.n_skipped} done before, "
        f"{report.n_run} run, {len(report.failed)} failed) in {report.wall_time_s:.0f} s"
    )
    if not report.complete:
        for identifier, message in report.failed.items():
            print(f"failed {identifier}: {message}", file=sys.stderr)
        raise SystemExit(1)
    curves, summaries = collect_results(out, [t.task_id for t in expand_tasks(config)])
    if args.write_reference:
        print(f"reference curves -> {write_reference(config, out)}")
    return config, curves, summaries, out


def cost_line(summaries: pd.DataFrame) -> str:
    """Task-time statistics: what a full run costs on this machine."""
    total = summaries["wall_time_s"].sum()
    return (
        f"task time: {len(summaries)} tasks, {total:.0f} s in all, "
        f"{summaries['wall_time_s'].mean():.1f} s mean, {summaries['wall_time_s'].max():.1f} s max"
    )


def save_numbers(out: Path, name: str, numbers: dict[str, Any]) -> Path:
    """Write the measured numbers as JSON beside the results (atomic)."""
    path = out / f"{name}_numbers.json"
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(numbers, indent=1, default=float))
    return path


def save_figure(fig: plt.Figure, out: Path, name: str) -> Path:
    """Save a figure as PNG beside the results (atomic)."""
    path = out / f"{name}.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def require(condition: bool, message: str) -> None:
    """Stop with a one-line message when the sweep cannot give the figure."""
    if not condition:
        raise InputError(message)

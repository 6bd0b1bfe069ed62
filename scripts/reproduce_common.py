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
import numpy as np
import pandas as pd
from rollers.simulate.reference_curves import write_reference
from rollers.simulate.sweep import collect_results, expand_tasks, load_config, run_sweep
from rollers.simulate.sweep.studies import (
    ESTIMATOR,
    alpha_at,
    combine_estimators,
    pool_curves,
    select_estimator,
)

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
    parser.add_argument(
        "--from-origin",
        action="store_true",
        help="analyse the MSD from the origin even where the time average exists "
        "(writes <name>_origin_numbers.json and <name>_origin.png)",
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args()


def output_name(study: str, args: argparse.Namespace) -> str:
    """Name of the numbers and figure files: ``study``, ``study_origin`` with --from-origin."""
    return f"{study}_origin" if args.from_origin else study


def estimators(
    curves: pd.DataFrame, from_origin: bool = False
) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    """(curves analysed, curves plotted, name of the estimator).

    With the engine's time-origin average (sweeps run with ``msd_dt``) the fixed points
    and late exponents use it; the plotted curves take the MSD from the origin below
    ``msd_dt`` (the ballistic flight) and the time average above. Older sweeps have only
    the MSD from the origin. ``from_origin`` analyses and plots the MSD from the origin
    of every sweep (the comparison of the two estimators on the same runs).
    """
    if ESTIMATOR in curves and from_origin:
        origin = select_estimator(curves, time_averaged=False)
        return origin, origin, "MSD from the origin"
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
    line = (
        f"task time: {len(summaries)} tasks, {total:.0f} s in all, "
        f"{summaries['wall_time_s'].mean():.1f} s mean, {summaries['wall_time_s'].max():.1f} s max"
    )
    cpu_column = "summary.simulation_cpu_s"
    if cpu_column in summaries:
        # Wall time counts the waits of a shared machine; CPU time is what the run costs.
        cpu = summaries[cpu_column].dropna()
        line += (
            f"; simulation CPU time {cpu.sum():.0f} s over {len(cpu)} tasks that record it "
            f"({cpu.mean():.1f} s mean)"
        )
    return line


def alpha_table(
    curves: pd.DataFrame, control: str, times: list[float], by: list[str] | None = None
) -> pd.DataFrame:
    """alpha(control, t) of the pooled MSD at ``times`` with leave-one-seed-out errors.

    The numbers the fixed point is located from (half-decade fits, as in
    ``studies.alpha_crossing``), one row per control value: columns ``alpha@t`` and
    ``err@t``.
    """
    value = alpha_at(pool_curves(curves, by), control, times)
    seeds = sorted(curves["seed"].unique())
    loo = np.stack(
        [
            alpha_at(pool_curves(curves[curves["seed"] != s], by), control, times)
            .reindex(value.index)
            .to_numpy()
            for s in seeds
        ]
    )
    n = len(seeds)
    err = np.sqrt((n - 1) / n * ((loo - loo.mean(axis=0)) ** 2).sum(axis=0))
    table = pd.DataFrame(index=value.index)
    for j, t in enumerate(times):
        table[f"alpha@{t:.4g}"] = value[t]
        table[f"err@{t:.4g}"] = err[:, j]
    return table


def print_alpha_table(table: pd.DataFrame, control: str) -> None:
    """Print :func:`alpha_table` as 'control: alpha +- err' per time."""
    times = [c.split("@")[1] for c in table.columns if c.startswith("alpha@")]
    print(f"  alpha({control}, t), half-decade fits (jackknife over seeds), t = {times}")
    for index, row in table.iterrows():
        cells = "  ".join(f"{row[f'alpha@{t}']:.3f} +- {row[f'err@{t}']:.3f}" for t in times)
        print(f"    {control} = {index:.4g}: {cells}")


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

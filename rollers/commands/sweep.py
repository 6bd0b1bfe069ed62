"""``rollers sweep CONFIG.toml --out DIR [--scheduler ADDRESS]``: run or resume a sweep."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rollers.commands._options import add_quiet_flag


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    parser = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep of the simulation on Dask (resumable)",
        description=(
            "Run every unfinished task of a sweep config (TOML grid of simulation "
            "parameters, see configs/) and write one Parquet result per task into --out. "
            "Rerunning the same command resumes an interrupted sweep; finished tasks are "
            "never recomputed."
        ),
    )
    parser.add_argument("config", type=Path, help="sweep config (TOML)")
    parser.add_argument("--out", type=Path, required=True, help="folder of the result files")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
        "(default: a local cluster on this machine)",
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="processes of the local cluster (default 2)"
    )
    parser.add_argument(
        "--list", action="store_true", help="list the tasks and whether they are done; run none"
    )
    add_quiet_flag(parser, dest="no_progress")
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from rollers.simulate.sweep import run_sweep

    if args.list:
        return _list(args)
    report = run_sweep(
        args.config,
        args.out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    print(
        f"sweep {report.name}: {len(report.task_ids)} tasks, {report.n_skipped} already done, "
        f"{report.n_run} run, {len(report.failed)} failed in {report.wall_time_s:.1f} s "
        f"-> {report.out_dir}"
    )
    for identifier, message in report.failed.items():
        print(f"  failed {identifier}: {message}", file=sys.stderr)
    return 1 if report.failed else 0


def _list(args: argparse.Namespace) -> int:
    from rollers.simulate.sweep import expand_tasks, is_finished, load_config, result_path

    config = load_config(args.config)
    for task in expand_tasks(config):
        done = is_finished(result_path(args.out, task.task_id), task.task_id)
        shown = ", ".join(f"{k}={v}" for k, v in task.params.items() if not isinstance(v, dict))
        print(f"{task.task_id} {'done' if done else 'todo'} {shown}")
    return 0

"""Estimate the wall time of a full reproduction sweep from a finished reduced one.

    .venv/bin/python scripts/reproduce_estimate.py configs/fig3_reduced.toml runs/fig3_reduced \
        configs/fig3.toml --control rho_pi_l2 [--workers 2]

The cost of a task of the fast engine grows as (rollers x duration): each reduced task's
measured time per roller per unit time, averaged over its point's seeds, is applied to
every full task at the nearest value of the control parameter. The time is the worker's
CPU time of the simulation when the results record it (``simulation_cpu_s``; on a
shared machine the wall time also counts waiting for a core), else the task's wall time.
Prints the total task time and the wall time on ``--workers`` dedicated cores.
"""

from __future__ import annotations

import argparse

import numpy as np
from rollers.simulate.sweep import collect_results, expand_tasks, load_config


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reduced_config")
    parser.add_argument("reduced_out")
    parser.add_argument("full_config")
    parser.add_argument("--control", required=True, help="swept column, e.g. rho_pi_l2 or b")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    reduced = load_config(args.reduced_config)
    _, summaries = collect_results(args.reduced_out, [t.task_id for t in expand_tasks(reduced)])
    cpu = "summary.simulation_cpu_s"
    measured = summaries[cpu] if cpu in summaries else summaries["wall_time_s"]
    print(f"task cost from {'CPU' if cpu in summaries else 'wall'} times")
    summaries["unit_cost"] = measured / (
        summaries["n_particles"] * summaries["n_realizations"] * summaries["t_max"]
    )
    unit = summaries.groupby(args.control)["unit_cost"].mean()
    total = 0.0
    for task in expand_tasks(load_config(args.full_config)):
        p = task.params
        nearest = unit.index[np.argmin(np.abs(unit.index - p[args.control]))]
        total += unit[nearest] * p["n_particles"] * p.get("n_realizations", 1) * p["t_max"]
    per_point = ", ".join(f"{k:g}: {v * 1e6:.0f}" for k, v in unit.items())
    print(f"measured cost (us per roller per l/v0) by {args.control}: {per_point}")
    print(
        f"{args.full_config}: {total / 3600:.2f} h of task time, "
        f"{total / 3600 / args.workers:.2f} h wall on {args.workers} workers"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Pool finished Fig. 4 sweeps of different lengths at the densest point (paper Fig. 4b).

    .venv/bin/python scripts/reproduce_fig4_pooled.py [--rho 7.8] \
        [--sweep configs/fig4_long.toml runs/fig4_long] \
        [--sweep configs/fig4_longest.toml runs/fig4_longest] [--finished]

The time-origin-averaged MSD of every task (the engine's multiple-tau lags are the same
for every run with the same ``msd_dt``) is cut at the shortest run's last lag, the tasks
are pooled (each seed a disorder realisation), and alpha(t) is the half-decade fit of the
pooled MSD with a leave-one-seed-out jackknife error. ``--finished`` pools the tasks that
have a result so far (a sweep still running, or stopped), and says how many of each
config's tasks that is; without it every task must be finished.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from rollers.simulate.sweep import collect_results, expand_tasks, load_config, result_path
from rollers.simulate.sweep.studies import alpha_at, pool_curves, select_estimator

DEFAULT_SWEEPS = [
    ("configs/fig4_long.toml", "runs/fig4_long"),
    ("configs/fig4_longest.toml", "runs/fig4_longest"),
]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rho", type=float, default=7.8, help="rho pi l^2 to pool")
    parser.add_argument("--sweep", nargs=2, action="append", metavar=("CONFIG", "OUT"))
    parser.add_argument(
        "--finished", action="store_true", help="pool only the tasks that have a result so far"
    )
    args = parser.parse_args()
    parts = []
    for config, out in args.sweep or DEFAULT_SWEEPS:
        ids = [t.task_id for t in expand_tasks(load_config(config))]
        if args.finished:
            done = [i for i in ids if result_path(out, i).is_file()]
            print(f"{config}: {len(done)} of {len(ids)} tasks finished")
            if not done:
                raise SystemExit(f"{config}: no finished task in {out}")
            ids = done
        curves, _ = collect_results(out, ids)
        curves = select_estimator(curves)
        parts.append(curves[np.isclose(curves["rho_pi_l2"], args.rho)])
    last = min(part["t"].max() for part in parts)
    keep = ["task_id", "seed", "rho_pi_l2", "t", "msd", "msd_sem", "alpha", "alpha_sem", "n"]
    curves = pd.concat([p[p["t"] <= last][keep] for p in parts], ignore_index=True)
    if curves["seed"].duplicated().any() and curves.groupby("seed")["task_id"].nunique().max() > 1:
        raise SystemExit("the pooled sweeps share seeds: their realisations are not independent")
    by = ["rho_pi_l2"]
    # centres whose half-decade window lies inside the common lags
    centres = 10.0 ** np.arange(1.0, np.log10(last) + 1e-9, 0.25)
    times = [float(t) for t in centres if t <= last / 10**0.25]
    alpha = alpha_at(pool_curves(curves, by), "rho_pi_l2", times).iloc[0].to_numpy()
    seeds = sorted(curves["seed"].unique())
    loo = np.array(
        [
            alpha_at(pool_curves(curves[curves["seed"] != s], by), "rho_pi_l2", times)
            .iloc[0]
            .to_numpy()
            for s in seeds
        ]
    )
    n = len(seeds)
    errors = np.sqrt((n - 1) / n * ((loo - loo.mean(0)) ** 2).sum(0))
    rollers = curves.groupby("task_id")["n"].max().sum()
    print(
        f"rho pi l^2 = {args.rho:g}: {n} realisations, {rollers:.0f} rollers, lags up to "
        f"{last:.3g}; half-decade alpha(t), jackknife over realisations:"
    )
    for t, a, e in zip(times, alpha, errors, strict=True):
        print(f"  t = {t:8.3g}: alpha = {a:.3f} +- {e:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

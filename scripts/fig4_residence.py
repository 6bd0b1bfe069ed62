"""Fig. 4b's slow approach to alpha = 1: residence times of rollers in cages.

Simulates rollers at B l/v0 = 5 (default rho pi l^2 = 7.8, as the paper's densest point)
with uniform output, cuts each trajectory into residences within a radius R of a point
(:func:`rollers.analysis.exit_times`) and prints the tail exponent mu of
P(tau > t) ~ t^-mu above several t_min (:func:`rollers.analysis.tail_exponent`, a Hill
scan with bootstrap errors over rollers). mu > 1 at the largest t_min means a finite mean
residence: the walk of exit points becomes diffusive and 1 - alpha(t) decays like
t^(1 - mu); mu < 1 would mean subdiffusion for ever (docs/reproduction.md, Fig. 4).

    python scripts/fig4_residence.py --seeds 202 203 204 --rollers 64 --t-max 1e5
    python scripts/fig4_residence.py --tables runs/residence/*.parquet
    python scripts/fig4_residence.py --seeds 101 --t-max 1000 --radius 2 --engine reference
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd
from rollers.analysis import concat_tables, exit_times, tail_exponent, write_table
from rollers.analysis.formats import read_table
from rollers.simulate import SimParams, simulate

T_MINS = (10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0)


def simulate_tables(args: argparse.Namespace) -> list[pd.DataFrame]:
    tables = []
    for seed in args.seeds:
        params = SimParams(
            B=args.B,
            D=0.0,
            box=args.box,
            n_particles=args.rollers,
            n_realizations=1,
            t_max=args.t_max,
            dt_out=args.dt_out,
            points_per_decade=None,
            placement="anywhere",
            rho_pi_l2=args.rho,
            seed=seed,
            tol=args.tol,
        )
        start = time.process_time()
        table = simulate(params, engine=args.engine, progress=False, threads=1)
        cpu = time.process_time() - start
        per_roller = 1e6 * cpu / (args.rollers * args.t_max)
        print(f"seed {seed}: {cpu:.0f} s CPU ({per_roller:.0f} us per roller per l/v0)")
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            write_table(table, Path(args.save) / f"residence_seed{seed}.parquet")
        tables.append(table)
    return tables


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rho", type=float, default=7.8, help="rho pi l^2")
    parser.add_argument("--B", type=float, default=5.0, help="B l/v0")
    parser.add_argument("--seeds", type=int, nargs="+", default=[202])
    parser.add_argument("--rollers", type=int, default=64, help="rollers per seed")
    parser.add_argument("--t-max", type=float, default=1e5)
    parser.add_argument("--dt-out", type=float, default=1.0)
    parser.add_argument("--tol", type=float, default=1e-6)
    parser.add_argument("--box", type=float, default=200.0)
    parser.add_argument(
        "--engine",
        choices=("fast", "reference"),
        default="fast",
        help="reference: the paper's Euler scheme",
    )
    parser.add_argument("--radius", type=float, nargs="+", default=[3.0, 5.0])
    parser.add_argument("--save", help="folder to keep the simulated tables in")
    parser.add_argument("--tables", nargs="+", help="read these tables instead of simulating")
    args = parser.parse_args()
    tables = [read_table(p) for p in args.tables] if args.tables else simulate_tables(args)
    table = concat_tables(tables) if len(tables) > 1 else tables[0]
    n_rollers = table["particle"].nunique()
    print(f"{n_rollers} rollers, t up to {table['t'].max():.3g} l/v0")
    for radius in args.radius:
        exits = exit_times(table, radius)
        done = exits[~exits["censored"]]
        print(
            f"R = {radius:g} l: {len(done)} exits, {int(exits['censored'].sum())} censored, "
            f"mean residence {done['duration'].mean():.1f}, median {done['duration'].median():.1f}"
        )
        for t_min in T_MINS:
            if ((exits["duration"] > t_min) & ~exits["censored"]).sum() < 10:
                break
            fit = tail_exponent(exits, t_min, n_boot=200, seed=0)
            print(
                f"  t_min {t_min:>7g}: mu = {fit.mu:.3f} +- {fit.error:.3f} "
                f"({fit.n_exits} exits, {fit.n_censored} censored above)"
            )


if __name__ == "__main__":
    main()

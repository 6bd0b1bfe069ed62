"""Reproduce paper Fig. 4 (B l/v0 = 5): no localisation from rho pi l^2 = 0.95 to 7.8.

    .venv/bin/python scripts/reproduce_fig4.py [--config configs/fig4.toml] [--out DIR]
        [--scheduler tcp://127.0.0.1:8786] [--write-reference]

Runs (or resumes) the sweep, prints alpha averaged over the last decade of each density
(jackknife errors over seeds; paper: alpha -> 1 at long times for every density) and the
minimum of alpha(t) (the transient subdiffusion), and writes fig4.png and
fig4_numbers.json into the output folder.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from reproduce_common import (
    cost_line,
    estimators,
    output_name,
    parse_args,
    run_and_collect,
    save_figure,
    save_numbers,
)
from rollers.analysis import local_exponent
from rollers.simulate.sweep.studies import alpha_at, late_alpha, pool_curves

CONTROL = "rho_pi_l2"


def main() -> int:
    args = parse_args("fig4", __doc__)
    _config, raw, summaries, out = run_and_collect(args)
    curves, plotted, estimator = estimators(raw, args.from_origin)
    pooled = pool_curves(plotted)
    t_max = float(curves["t"].max())
    late = late_alpha(curves, t_max / 10)
    dips = pooled[pooled["t"] >= 1.0].groupby(CONTROL)["alpha"].min()
    numbers = {"estimator": estimator, "late_window": [t_max / 10, t_max], "points": []}
    print(
        f"Fig. 4 (B l/v0 = 5, {estimator}): alpha over t in [{t_max / 10:g}, {t_max:g}] "
        "(paper: -> 1)"
    )
    for row in late.to_dict("records"):
        rho = row[CONTROL]
        print(
            f"  rho pi l^2 = {rho:5.2f}: alpha_late = {row['alpha_late']:.3f} +- "
            f"{row['alpha_late_err']:.3f}, min alpha(t) = {dips[rho]:.3f}"
        )
        numbers["points"].append(
            {
                CONTROL: rho,
                "alpha_late": row["alpha_late"],
                "alpha_late_err": row["alpha_late_err"],
                "alpha_min": float(dips[rho]),
            }
        )
    numbers["alpha_t"] = _alpha_by_time(curves, t_max)
    print(cost_line(summaries))
    numbers["n_tasks"] = len(summaries)
    numbers["task_time_s"] = float(summaries["wall_time_s"].sum())
    save_numbers(out, output_name("fig4", args), numbers)
    print(f"figure -> {save_figure(_figure(pooled), out, output_name('fig4', args))}")
    return 0


def _alpha_by_time(curves, t_max):
    """Half-decade alpha(t) fits of the seed-pooled MSD with jackknife errors over seeds."""
    # centres whose half-decade window lies inside the data (no extrapolation)
    times = [
        float(t)
        for t in 10.0 ** np.arange(1.0, np.log10(t_max) + 1e-9, 0.5)
        if t <= t_max / 10**0.25
    ]
    by = [c for c in curves.columns if c == CONTROL]
    rows = []
    print("  alpha(t), half-decade fits (jackknife over seeds):")
    for rho, group in curves.groupby(CONTROL):
        values = alpha_at(pool_curves(group, by), CONTROL, times).iloc[0].to_numpy()
        seeds = sorted(group["seed"].unique())
        loo = np.array(
            [
                alpha_at(pool_curves(group[group["seed"] != s], by), CONTROL, times)
                .iloc[0]
                .to_numpy()
                for s in seeds
            ]
        )
        n = len(seeds)
        errors = np.sqrt((n - 1) / n * ((loo - loo.mean(0)) ** 2).sum(0))
        text = ", ".join(
            f"{t:.0e}: {a:.2f}+-{e:.2f}" for t, a, e in zip(times, values, errors, strict=True)
        )
        print(f"    rho pi l^2 = {rho:g}: {text}")
        rows.append(
            {CONTROL: rho, "t": times, "alpha": values.tolist(), "alpha_err": errors.tolist()}
        )
    return rows


def _figure(pooled):
    fig, (ax_msd, ax_alpha) = plt.subplots(1, 2, figsize=(10, 4.2))
    colors = plt.cm.viridis(np.linspace(0, 1, pooled[CONTROL].nunique()))
    for color, (rho, group) in zip(colors, pooled.groupby(CONTROL), strict=True):
        ax_msd.loglog(group["t"], group["msd"], color=color, label=f"{rho:g}")
        # Half-decade fits: the 0.2-decade alpha column is too noisy to read by eye.
        smooth = local_exponent(group["t"].to_numpy(), group["msd"].to_numpy(), window=0.5)
        ax_alpha.semilogx(group["t"], smooth, color=color)
    ax_msd.set(xlabel="t v0/l", ylabel="MSD / l^2", title="(a) B l/v0 = 5")
    ax_msd.legend(title="rho pi l^2", fontsize=7)
    ax_alpha.axhline(1.0, ls="--", color="k")
    ax_alpha.set(xlabel="t v0/l", ylabel="alpha(t)", title="(b) local exponent", ylim=(0, 2.1))
    return fig


if __name__ == "__main__":
    raise SystemExit(main())

"""Reproduce paper Fig. 5 (B l/v0 = 5 plus a hard core b, rho = 2.05/(pi l^2), varying b).

    .venv/bin/python scripts/reproduce_fig5.py [--config configs/fig5.toml] [--out DIR]
        [--scheduler tcp://127.0.0.1:8786] [--write-reference]

Runs (or resumes) the sweep; the control is the hard-core fraction phi = rho pi b^2.
Prints alpha over the last decade for each phi (paper: -> 1 below phi_L, -> 0 above,
alpha = 0.5 +- 0.02 near phi_L; the ideal Lorentz gas has phi_L = 1.128), and the fixed
point of alpha(phi, t) as an estimate of phi_L with its alpha. Writes fig5.png and
fig5_numbers.json into the output folder.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from reproduce_common import (
    alpha_table,
    cost_line,
    estimators,
    output_name,
    parse_args,
    print_alpha_table,
    run_and_collect,
    save_figure,
    save_numbers,
)
from rollers.analysis import local_exponent
from rollers.lattice.percolation import MERTENS_MOORE_PHI_C
from rollers.simulate.sweep.studies import alpha_crossing, late_alpha, point_columns, pool_curves

CONTROL = "phi"


def main() -> int:
    args = parse_args("fig5", __doc__)
    _config, raw, summaries, out = run_and_collect(args)
    curves, plotted, estimator = estimators(raw, args.from_origin)
    for table in (curves, plotted):
        table[CONTROL] = table["rho_pi_l2"] * table["b"] ** 2
    by = point_columns(curves)
    pooled = pool_curves(plotted, by)
    t_max = float(curves["t"].max())
    late = late_alpha(curves, t_max / 10, by)
    # Half-decade times from 100 l/v0 (past the ballistic and first-cage transient, as
    # for Fig. 3) up to t_max / 2.
    times = [float(t) for t in 10.0 ** np.arange(2.0, np.log10(t_max / 2) + 1e-9, 0.5)]
    crossing = alpha_crossing(curves, CONTROL, times, by)
    print(
        f"Fig. 5 ({estimator}): alpha over t in [{t_max / 10:g}, {t_max:g}] against "
        "phi = rho pi b^2"
    )
    numbers = {"estimator": estimator, "late_window": [t_max / 10, t_max], "points": []}
    for row in late.sort_values(CONTROL).to_dict("records"):
        side = "below" if row[CONTROL] < MERTENS_MOORE_PHI_C else "above"
        print(
            f"  b = {row['b']:.3f} l, phi = {row[CONTROL]:.3f} ({side} phi_L): alpha_late = "
            f"{row['alpha_late']:.3f} +- {row['alpha_late_err']:.3f}"
        )
        numbers["points"].append(
            {
                "b": row["b"],
                CONTROL: row[CONTROL],
                "alpha_late": row["alpha_late"],
                "alpha_late_err": row["alpha_late_err"],
            }
        )
    print(
        f"alpha(phi, t) fixed point: phi = {crossing.control_c:.3f} +- "
        f"{crossing.control_c_err:.3f} (Lorentz phi_L = {MERTENS_MOORE_PHI_C:.3f}), alpha = "
        f"{crossing.alpha_c:.3f} +- {crossing.alpha_c_err:.3f} (paper 0.5 +- 0.02)"
    )
    table = alpha_table(curves, CONTROL, times, by)
    print_alpha_table(table, CONTROL)
    print(cost_line(summaries))
    numbers["alpha_table"] = table.reset_index(names=CONTROL).to_dict(orient="records")
    numbers.update(
        {
            "phi_crossing": crossing.control_c,
            "phi_crossing_err": crossing.control_c_err,
            "alpha_crossing": crossing.alpha_c,
            "alpha_crossing_err": crossing.alpha_c_err,
            "n_tasks": len(summaries),
            "task_time_s": float(summaries["wall_time_s"].sum()),
        }
    )
    save_numbers(out, output_name("fig5", args), numbers)
    print(f"figure -> {save_figure(_figure(pooled), out, output_name('fig5', args))}")
    return 0


def _figure(pooled):
    fig, (ax_msd, ax_alpha) = plt.subplots(1, 2, figsize=(10, 4.2))
    colors = plt.cm.plasma(np.linspace(0, 0.9, pooled[CONTROL].nunique()))
    for color, (phi, group) in zip(colors, pooled.groupby(CONTROL), strict=True):
        ax_msd.loglog(group["t"], group["msd"], color=color, label=f"{phi:.2f}")
        # Half-decade fits: the 0.2-decade alpha column is too noisy to read by eye.
        smooth = local_exponent(group["t"].to_numpy(), group["msd"].to_numpy(), window=0.5)
        ax_alpha.semilogx(group["t"], smooth, color=color)
    ax_msd.set(xlabel="t v0/l", ylabel="MSD / l^2", title="(a) B l/v0 = 5, hard core b")
    ax_msd.legend(title="rho pi b^2", fontsize=7)
    ax_alpha.axhline(0.5, ls="--", color="k")
    ax_alpha.set(xlabel="t v0/l", ylabel="alpha(t)", title="(b) local exponent", ylim=(0, 2.1))
    return fig


if __name__ == "__main__":
    raise SystemExit(main())

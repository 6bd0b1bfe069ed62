"""Reproduce paper Fig. 3 (B l/v0 = 100): MSDs around rho_c, alpha(rho, t) crossing, collapse.

    .venv/bin/python scripts/reproduce_fig3.py [--config configs/fig3.toml] [--out DIR]
        [--scheduler tcp://127.0.0.1:8786] [--write-reference]

Runs (or resumes) the sweep, then prints rho_c pi l^2 and alpha_c (fixed point of the
alpha(rho, t) curves at increasing t, jackknife errors over seeds; paper: 1.17 and
0.60 +- 0.02) and the best MSD-collapse exponent 2(nu - beta/2)/alpha_c (paper: 4.5,
theory 4.2), and writes fig3.png and fig3_numbers.json into the output folder.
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
    require,
    run_and_collect,
    save_figure,
    save_numbers,
)
from rollers.simulate.sweep.studies import (
    BETA,
    NU,
    alpha_at,
    alpha_crossing,
    collapse_bootstrap,
    pool_curves,
    scaled_msd,
)

CONTROL = "rho_pi_l2"


def crossing_times(t_max: float) -> list[float]:
    """Half-decade times from 100 l/v0 up to t_max / 2.

    Below ~100 l/v0 alpha(t) still carries the ballistic flight and the rattling in the
    first cages (a dip near t ~ 30), which are not the long-time fixed point sought.
    """
    times = 10.0 ** np.arange(2.0, np.log10(t_max / 2) + 1e-9, 0.5)
    return [float(t) for t in times]


def main() -> int:
    args = parse_args("fig3", __doc__)
    config, raw, summaries, out = run_and_collect(args)
    curves, plotted, estimator = estimators(raw, args.from_origin)
    require(curves[CONTROL].nunique() >= 3, f"{config.name}: Fig. 3 needs >= 3 densities")
    pooled = pool_curves(plotted)
    times = crossing_times(float(curves["t"].max()))
    crossing = alpha_crossing(curves, CONTROL, times)
    exponent_theory = 2 * (NU - BETA / 2) / crossing.alpha_c
    exponent_theory_err = exponent_theory * crossing.alpha_c_err / crossing.alpha_c
    boot = collapse_bootstrap(curves, CONTROL, times, 10.0, n_resamples=args.bootstrap)
    exponent = boot.exponent
    numbers = {
        "estimator": estimator,
        "rho_c_pi_l2": crossing.control_c,
        "rho_c_pi_l2_err": crossing.control_c_err,
        "alpha_c": crossing.alpha_c,
        "alpha_c_err": crossing.alpha_c_err,
        "rho_c_pi_l2_err_bootstrap": boot.control_c_err,
        "alpha_c_err_bootstrap": boot.alpha_c_err,
        "collapse_exponent_best": exponent,
        "collapse_exponent_best_err": boot.exponent_err,
        "collapse_exponent_hyperscaling": exponent_theory,
        "collapse_exponent_hyperscaling_err": exponent_theory_err,
        "bootstrap_resamples": len(boot.samples),
        "bootstrap_undefined": boot.n_undefined,
        "crossing_times": times,
        "pairs": crossing.pairs.to_dict(orient="records"),
        "n_tasks": len(summaries),
        "task_time_s": float(summaries["wall_time_s"].sum()),
    }
    print(f"Fig. 3 ({estimator}), errors: jackknife over seeds [bootstrap]")
    print(
        f"  rho_c pi l^2 = {crossing.control_c:.3f} +- {crossing.control_c_err:.3f} "
        f"[{boot.control_c_err:.3f}] (paper 1.17), alpha_c = {crossing.alpha_c:.3f} +- "
        f"{crossing.alpha_c_err:.3f} [{boot.alpha_c_err:.3f}] (paper 0.60 +- 0.02)"
    )
    print(
        f"  collapse exponent: best {exponent:.2f} +- {boot.exponent_err:.2f} (bootstrap, "
        f"{len(boot.samples)} resamples, {boot.n_undefined} undefined left out; paper 4.5), "
        "hyperscaling 2(nu - beta/2)/alpha_c = "
        f"{exponent_theory:.2f} +- {exponent_theory_err:.2f} (theory 4.2 with alpha_c = 0.6)"
    )
    table = alpha_table(curves, CONTROL, times)
    print_alpha_table(table, CONTROL)
    numbers["alpha_table"] = table.reset_index(names=CONTROL).to_dict(orient="records")
    print(cost_line(summaries))
    save_numbers(out, output_name("fig3", args), numbers)
    figure = _figure(pooled, times, crossing, exponent)
    print(f"figure -> {save_figure(figure, out, output_name('fig3', args))}")
    return 0


def _figure(pooled, times, crossing, exponent):
    fig, (ax_msd, ax_alpha, ax_scaled) = plt.subplots(1, 3, figsize=(15, 4.2))
    colors = plt.cm.viridis(np.linspace(0, 1, pooled[CONTROL].nunique()))
    for color, (rho, group) in zip(colors, pooled.groupby(CONTROL), strict=True):
        ax_msd.loglog(group["t"], group["msd"], color=color, label=f"{rho:g}")
    ax_msd.set(xlabel="t v0/l", ylabel="MSD / l^2", title="(a) B l/v0 = 100")
    ax_msd.legend(title="rho pi l^2", fontsize=7)
    alphas = alpha_at(pooled, CONTROL, times)
    for t in times:
        ax_alpha.plot(alphas.index, alphas[t], "o-", ms=3, label=f"t = {t:g}")
    ax_alpha.axvline(crossing.control_c, ls="--", color="k")
    ax_alpha.axhline(crossing.alpha_c, ls="--", color="k")
    ax_alpha.set(xlabel="rho pi l^2", ylabel="alpha(rho, t)", title="(b) crossing")
    ax_alpha.legend(fontsize=7)
    scaled = scaled_msd(
        pooled[pooled["t"] >= 10.0], CONTROL, crossing.control_c, crossing.alpha_c, exponent
    )
    for color, (_, group) in zip(colors, scaled.groupby(CONTROL), strict=False):
        ax_scaled.loglog(group["x"], group["y"], color=color)
    ax_scaled.set(
        xlabel=f"t |eps|^{exponent:.2f}", ylabel="MSD / t^alpha_c", title="(c) scaled MSD"
    )
    return fig


if __name__ == "__main__":
    raise SystemExit(main())

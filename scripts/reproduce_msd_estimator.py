"""Validate the engine's time-origin-averaged MSD and measure its statistical gain.

    .venv/bin/python scripts/reproduce_msd_estimator.py [--runs 16] [--out DIR]

1. Exactness: a constant-speed walker with rotational diffusion (no obstacles), whose
   exact MSD is known (DESIGN.md section 3; the engine kicks the heading every
   ``noise_dt``, so the exact curve is the discrete walk's, within 3e-5 of the
   continuous ``2 v0^2/D^2 (D t - 1 + exp(-D t))`` here): the time-averaged MSD and
   alpha(t) against the exact ones, in standard errors.
2. Statistical gain: ``--runs`` independent runs (own seeds) of the same model, each
   giving alpha(t) from the MSD from the origin (:func:`analysis.msd_from_origin` on the
   log-sampled table) and from the time average of the same run. The spread of alpha
   across runs is the error of one run; the ratio of variances is the gain at fixed cost
   (both estimators come from the same simulations). Measured for the free walker and
   for the paper's Fig. 4 model (B l/v0 = 5, rho pi l^2 = 5.5).

Writes ``msd_estimator.json`` into ``--out`` (default runs/msd_estimator).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from rollers.analysis import local_exponent, msd_from_origin
from rollers.analysis.theory import abp_alpha, abp_msd, discrete_msd
from rollers.simulate import SimParams, simulate_ensemble

REPO = Path(__file__).resolve().parents[1]
TIMES = (3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)


def _alpha_at(t, msd, times):
    alpha = local_exponent(np.asarray(t, float), np.asarray(msd, float), window=0.2)
    ok = np.isfinite(alpha)
    return np.interp(np.log(times), np.log(np.asarray(t, float)[ok]), alpha[ok])


def _run(params: SimParams):
    ensemble = simulate_ensemble(params, progress=False, threads=1)
    origin = msd_from_origin(ensemble.table)
    origin = origin[origin["t"] > 0]
    averaged = ensemble.msd.to_frame()
    return origin, averaged, ensemble


def exactness(D: float, t_max: float) -> dict:
    params = SimParams(
        B=5.0,
        rho_pi_l2=0.0,
        D=D,
        box=100.0,
        n_particles=64,
        n_realizations=4,
        t_max=t_max,
        dt_out=None,
        points_per_decade=20,
        placement="anywhere",
        msd_dt=0.1,
        seed=100,
    )
    _, averaged, ensemble = _run(params)
    t = averaged["t"].to_numpy()
    exact = discrete_msd(t / params.noise_dt, params.noise_dt, D, params.noise_dt)
    per = ensemble.msd.per_particle()
    sem = per.std(axis=0, ddof=1) / np.sqrt(per.shape[0])
    z = (averaged["msd"].to_numpy() - exact) / sem
    alpha = local_exponent(t, averaged["msd"].to_numpy(), window=0.2)
    alpha_exact = local_exponent(t, exact, window=0.2)
    ok = np.isfinite(alpha) & np.isfinite(alpha_exact)
    early = ok & (t <= t_max / 10)  # lags with at least ~10 independent origins per roller
    continuous = np.abs(abp_msd(t, 1.0, D) / exact - 1).max()
    alpha_continuous = np.abs(abp_alpha(D * t[ok]) - alpha_exact[ok]).max()
    result = {
        "D": D,
        "t_max": t_max,
        "rollers": int(per.shape[0]),
        "lags": len(t),
        "max_abs_z": float(np.abs(z).max()),
        "rms_z": float(np.sqrt(np.mean(z**2))),
        "max_alpha_deviation": float(np.abs(alpha[ok] - alpha_exact[ok]).max()),
        "max_alpha_deviation_to_t_max_over_10": float(
            np.abs(alpha[early] - alpha_exact[early]).max()
        ),
        "discrete_vs_continuous_msd": float(continuous),
        "discrete_vs_continuous_alpha": float(alpha_continuous),
    }
    print(
        f"exactness (free walker, D l/v0 = {D:g}, {per.shape[0]} rollers to t = {t_max:g}): "
        f"{len(t)} lags, max |MSD - exact| = {result['max_abs_z']:.2f} standard errors "
        f"(rms {result['rms_z']:.2f}), max |alpha - exact| = "
        f"{result['max_alpha_deviation_to_t_max_over_10']:.3f} up to t_max / 10, "
        f"{result['max_alpha_deviation']:.3f} over all lags; discrete vs continuous formula: "
        f"{continuous:.1e} (MSD), {alpha_continuous:.1e} (alpha)"
    )
    return result


def gain(name: str, base: dict, runs: int, times) -> dict:
    alphas = {"origin": [], "time_average": []}
    started = time.process_time()
    for run in range(runs):
        origin, averaged, _ = _run(SimParams(**base, seed=1000 + run))
        alphas["origin"].append(_alpha_at(origin["t"], origin["msd"], times))
        alphas["time_average"].append(_alpha_at(averaged["t"], averaged["msd"], times))
    cpu = time.process_time() - started
    sd = {k: np.std(v, axis=0, ddof=1) for k, v in alphas.items()}
    ratio = (sd["origin"] / sd["time_average"]) ** 2
    print(
        f"\n{name}: {runs} runs x {base['n_particles']} rollers to t = {base['t_max']:g} "
        f"({cpu:.0f} s CPU for both estimators together)"
    )
    print("      t   sd(alpha) origin   sd(alpha) time average   variance ratio (gain)")
    for t, a, b, g in zip(times, sd["origin"], sd["time_average"], ratio, strict=True):
        print(f"  {t:6g}   {a:16.3f}   {b:22.3f}   {g:10.1f}")
    return {
        "name": name,
        "runs": runs,
        "params": base,
        "times": list(times),
        "sd_alpha_origin": sd["origin"].tolist(),
        "sd_alpha_time_average": sd["time_average"].tolist(),
        "mean_alpha_origin": np.mean(alphas["origin"], axis=0).tolist(),
        "mean_alpha_time_average": np.mean(alphas["time_average"], axis=0).tolist(),
        "variance_gain": ratio.tolist(),
        "cpu_s": cpu,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "msd_estimator")
    args = parser.parse_args()
    numbers = {"exactness": exactness(D=0.1, t_max=2000.0)}
    common = {"box": 100.0, "dt_out": None, "points_per_decade": 20, "msd_dt": 1.0}
    free = {"B": 5.0, "rho_pi_l2": 0.0, "D": 0.1, "n_particles": 8, "t_max": 3000.0}
    dense = {"B": 5.0, "rho_pi_l2": 5.5, "D": 0.0, "n_particles": 8, "t_max": 3000.0}
    numbers["gain"] = [
        gain(
            "free walker, D l/v0 = 0.1",
            {**common, **free, "placement": "anywhere"},
            args.runs,
            TIMES,
        ),
        gain(
            "Fig. 4 model, B l/v0 = 5, rho pi l^2 = 5.5",
            {**common, **dense, "placement": "anywhere", "tol": 1e-6},
            args.runs,
            TIMES,
        ),
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "msd_estimator.json").write_text(json.dumps(numbers, indent=1))
    print(f"\nnumbers -> {args.out / 'msd_estimator.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

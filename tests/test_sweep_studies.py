"""Study analysis on synthetic sweeps with known answers: pooling, the fixed point of
alpha(rho, t) (paper Fig. 3b), the scaled-MSD collapse exponent (Fig. 3c), late alpha."""

import numpy as np
import pandas as pd
import pytest
from rollers.simulate.sweep.studies import (
    alpha_crossing,
    best_collapse_exponent,
    late_alpha,
    pool_curves,
)

from rollers.core import InputError

T = np.logspace(-1, 4, 101)
RHO_C, ALPHA_C, EXPONENT = 1.17, 0.6, 4.5


def _lorentz_like_msd(rho: float) -> np.ndarray:
    """MSD = t^alpha_c F(t |eps|^s): diffusive (x t) below rho_c, flat above, critical at it.

    With x = t |eps|^s, F = (1 + x)^(1 - alpha_c) for eps < 0 and (1 + x)^(-alpha_c) for
    eps > 0, so alpha(t) -> 1 or 0 and every curve passes through alpha_c as x -> 0.
    """
    eps = (rho - RHO_C) / RHO_C
    x = T * abs(eps) ** EXPONENT
    power = 1 - ALPHA_C if eps < 0 else -ALPHA_C
    return T**ALPHA_C * (1 + x) ** power


def _curves(noise: float = 0.0, seeds=(0, 1, 2, 3)) -> pd.DataFrame:
    rng = np.random.default_rng(7)
    parts = []
    for rho in (0.9, 1.0, 1.1, 1.25, 1.35, 1.45):
        for seed in seeds:
            msd = _lorentz_like_msd(rho) * np.exp(noise * rng.normal(size=T.size))
            parts.append(
                pd.DataFrame(
                    {
                        "task_id": f"{rho}-{seed}",
                        "t": T,
                        "msd": msd,
                        "B": 100.0,
                        "rho_pi_l2": rho,
                        "seed": seed,
                    }
                )
            )
    return pd.concat(parts, ignore_index=True)


def test_pooling_averages_seeds_and_keeps_parameter_types():
    curves = _curves(noise=0.05)
    pooled = pool_curves(curves)
    assert sorted(pooled.columns[:2]) == ["B", "rho_pi_l2"]
    assert pooled["rho_pi_l2"].dtype == np.float64 and set(pooled["n_tasks"]) == {4}
    one = pooled[pooled["rho_pi_l2"] == 1.0]
    expected = curves[curves["rho_pi_l2"] == 1.0].groupby("t")["msd"].mean().to_numpy()
    np.testing.assert_allclose(one["msd"], expected, rtol=1e-12)
    by_seed = curves[curves["rho_pi_l2"] == 1.0].pivot(index="t", columns="seed", values="msd")
    np.testing.assert_allclose(one["msd_sem"], by_seed.std(axis=1, ddof=1) / 2, rtol=1e-12)


def test_fixed_point_of_alpha_lines_is_found_without_noise():
    crossing = alpha_crossing(_curves(), "rho_pi_l2", [10.0, 31.6, 100.0, 316.0, 1000.0])
    # Exactly alpha_c at rho_c at every t; the straight-line fits over the grid are an
    # approximation of the sigmoid alpha(rho) curves, good to a few per cent.
    assert crossing.control_c == pytest.approx(RHO_C, abs=0.03)
    assert crossing.alpha_c == pytest.approx(ALPHA_C, abs=0.03)
    assert crossing.control_c_err < 0.005  # seeds are identical without noise


def test_fixed_point_errors_cover_the_truth_with_noise():
    crossing = alpha_crossing(
        _curves(noise=0.03, seeds=range(8)), "rho_pi_l2", [10.0, 31.6, 100.0, 316.0, 1000.0]
    )
    assert 0 < crossing.control_c_err < 0.05
    assert abs(crossing.control_c - RHO_C) < 0.03 + 3 * crossing.control_c_err
    assert abs(crossing.alpha_c - ALPHA_C) < 0.03 + 3 * crossing.alpha_c_err


def test_collapse_exponent_is_recovered():
    pooled = pool_curves(_curves())
    best, scan = best_collapse_exponent(pooled, "rho_pi_l2", RHO_C, ALPHA_C, t_min=1.0)
    assert best == pytest.approx(EXPONENT, abs=0.1)
    assert scan[best] < 0.01 * scan.max()


def _exact_alpha(rho: float) -> np.ndarray:
    eps = (rho - RHO_C) / RHO_C
    x = T * abs(eps) ** EXPONENT
    return ALPHA_C + (1 - ALPHA_C if eps < 0 else -ALPHA_C) * x / (1 + x)


def test_late_alpha_heads_to_one_below_and_zero_above():
    late = late_alpha(_curves(noise=0.01), t_from=1e3).set_index("rho_pi_l2")
    window = T >= 1e3
    for rho in (0.9, 1.0, 1.45):
        expected = _exact_alpha(rho)[window].mean()
        assert late.loc[rho, "alpha_late"] == pytest.approx(expected, abs=0.02)
    assert late.loc[0.9, "alpha_late"] > 0.85 and late.loc[1.45, "alpha_late"] < 0.15
    assert (late["alpha_late_err"] > 0).all()


def test_collapse_without_a_shared_range_is_an_error_not_a_nan():
    # A crossing a hair above 1.1 scales that curve far from 1.0, the other one below,
    # at every exponent, and 1.25 is alone above: no spread is defined, and the scan
    # says so instead of returning an arbitrary exponent.
    pooled = pool_curves(_curves())
    pooled = pooled[pooled["rho_pi_l2"].isin([1.0, 1.1, 1.25])]
    with pytest.raises(InputError, match=r"no collapse at rho_pi_l2 = 1\.1"):
        best_collapse_exponent(pooled, "rho_pi_l2", 1.1001, ALPHA_C, t_min=1.0)

"""D versus obstacle density with its linear fit (Fig. 2b)."""

import math

import numpy as np
import pandas as pd
import pytest
from rollers.analysis import AngularDiffusivity, diffusivity_vs_density, linear_fit, make_table
from rollers.analysis.theory import walkers

from rollers.core import InputError


def test_linear_fit_recovers_a_line_with_errors():
    x = np.array([0.0, 0.2, 0.45, 0.9])
    fit = linear_fit(x, 1.5 + 4.0 * x, sd=np.full(4, 0.1))
    assert fit.weighted
    assert fit.slope == pytest.approx(4.0) and fit.intercept == pytest.approx(1.5)
    assert fit.slope_sd > 0 and fit(1.0) == pytest.approx(5.5)
    unweighted = linear_fit(x, 1.5 + 4.0 * x + np.array([0.01, -0.01, 0.02, -0.02]))
    assert not unweighted.weighted and unweighted.slope_sd > 0
    with pytest.raises(InputError):
        linear_fit([1.0, 1.0], [2.0, 3.0])


def test_diffusivity_vs_density_from_mixed_inputs():
    fps = 100.0
    x, y, _ = walkers(40, 1500, step=1.0, D=2.0, dt=1 / fps, seed=8)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(40), 1501),
            "frame": np.tile(np.arange(1501), 40),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=1 / fps)
    known = AngularDiffusivity(5.0, 0.2, 3.6, 0.2, math.log(2) / 3.6, 1.0, 10, 100, "s")
    frame, fit = diffusivity_vs_density(
        [(0.45, known), (0.0, table), (0.9, (8.0, 0.3))], n_bootstrap=50
    )
    assert frame["rho_pi_b2"].tolist() == [0.0, 0.45, 0.9]
    assert frame["D"].iat[0] == pytest.approx(2.0 / math.log(2), rel=0.15)
    assert frame["D_sd"].notna().all() and fit.weighted
    assert fit.slope > 0

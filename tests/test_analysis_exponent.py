"""Local and windowed MSD exponents against the exact curve of a persistent walker."""

import math

import numpy as np
import pytest
from rollers.analysis import local_exponent, windowed_exponent
from rollers.analysis.theory import abp_alpha, abp_msd

from rollers.core import InputError


def test_alpha_formula_limits():
    assert abp_alpha(1.0) == pytest.approx(math.e - 1, rel=1e-12)
    assert abp_alpha(1e-6) == pytest.approx(2.0, abs=1e-5)
    assert abp_alpha(1e6) == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("grid", ["log", "linear"])
def test_local_exponent_matches_the_analytic_curve(grid):
    """alpha(t) within 0.02 of x(1-e^-x)/(x-1+e^-x) over 0.1 <= D t <= 100."""
    D, v0 = 1.5, 240.0
    if grid == "log":
        t = np.geomspace(1e-3, 1e4, 1400) / D
    else:  # the lags of a uniformly sampled MSD, as analysis.msd returns them
        t = np.arange(0, 200_001) * (1e-3 / D)
    alpha = local_exponent(t, abp_msd(t, v0, D))
    x = D * t
    sel = (x >= 0.1) & (x <= 100)
    assert np.all(np.isfinite(alpha[sel]))
    assert np.max(np.abs(alpha[sel] - abp_alpha(x[sel]))) < 0.02
    assert math.isnan(alpha[0]) if grid == "linear" else True  # t = 0 is ignored


def test_local_exponent_of_a_power_law_is_exact_and_handles_bad_samples():
    t = np.geomspace(1, 1e3, 200)
    m = 3 * t**0.66
    m[50] = -1.0  # ignored
    alpha = local_exponent(t, m)
    assert math.isnan(alpha[50])
    np.testing.assert_allclose(np.delete(alpha, 50), 0.66, atol=1e-10)
    with pytest.raises(InputError):
        local_exponent(t, m[:-1])


def test_windowed_exponent_reduced_time_and_windows():
    v0, b = 250.0, 10.0
    t = np.arange(1, 30_000) / 188.0  # 160 s at 188 fps
    m = 5.0 * t**0.7
    res = windowed_exponent(t, m, v0, b)
    assert res.alpha == pytest.approx(0.7, abs=1e-9)
    alpha, sd, windows = res  # the (alpha, sd, per-window) form
    assert alpha == res.alpha and sd == res.alpha_sd and windows is res.windows
    assert res.alpha_sd == pytest.approx(0.0, abs=1e-9)
    assert len(res.windows) == 7 and res.start == 10.0 and res.width == 50.0
    np.testing.assert_allclose(res.windows["tau_start"], 10.0 + 50.0 * np.arange(7))
    # Each window holds the samples of 50 reduced-time units: 50 * 2b / v0 * fps of them.
    assert abs(res.windows["n_points"].iat[0] - 50 * 2 * b / v0 * 188) <= 2
    # A crossover from alpha = 1 to 0.5 gives a spread; windows past the data are dropped.
    m2 = np.where(t < 10, t, np.sqrt(10 * t))
    res2 = windowed_exponent(t, m2, v0, b, n_windows=7, width=40, start=60)
    assert 0.5 <= res2.alpha <= 1.0 and res2.alpha_sd > 0
    short = windowed_exponent(t[:2000], m[:2000], v0, b)
    assert short.windows["alpha"].notna().sum() == 2  # tau reaches 133: windows 10-60, 60-110
    with pytest.raises(InputError):
        windowed_exponent(t, m, -1.0, b)

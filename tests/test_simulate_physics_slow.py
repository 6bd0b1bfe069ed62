"""Slow smoke test of the strong-repulsion behaviour (paper Fig. 3b, B l/v0 = 100).

Below the localisation density rho_c pi l^2 = 1.17 the late-time MSD exponent alpha(t)
rises towards 1; well above it the rollers are caged and alpha(t) falls towards 0.
"""

import numpy as np
import pytest
from rollers.analysis import msd_from_origin
from rollers.simulate import SimParams, simulate


def _late_alpha(rho_pi_l2: float) -> float:
    params = SimParams(
        B=100.0,
        rho_pi_l2=rho_pi_l2,
        box=100.0,
        n_particles=300,
        t_max=1000.0,
        dt_out=None,
        points_per_decade=10,
        log_t_min=0.1,
        seed=7,
    )
    curve = msd_from_origin(simulate(params, progress=False))
    late = curve[(curve.t >= 100.0) & (curve.t <= 1000.0)]
    return float(np.polyfit(np.log(late.t), np.log(late.msd), 1)[0])


@pytest.mark.slow
def test_alpha_trend_at_b100():
    dilute, dense = _late_alpha(0.7), _late_alpha(1.8)
    assert dilute > 0.75, dilute
    assert dense < 0.35, dense

"""The engine's multiple-tau MSD correlator: exact sums on known paths, and the MSD of a
constant-speed walker with rotational diffusion (DESIGN.md section 3) from the engine."""

import numba
import numpy as np
import pytest
from rollers.analysis import msd_from_origin
from rollers.analysis.theory import discrete_msd
from rollers.simulate import SimParams, simulate_ensemble
from rollers.simulate.multitau import TimeAveragedMSD, new_correlator, push


@numba.njit(cache=False)
def _feed(corr, xy):
    for n in range(xy.shape[0]):
        push(corr, 0, xy[n, 0], xy[n, 1])


def _brute_force(xy, lag_samples, stride):
    """Sum over origins on the grid of ``stride`` samples of |r(t0 + lag) - r(t0)|^2."""
    grid = xy[::stride]
    step = lag_samples // stride
    d = grid[step:] - grid[:-step]
    return (d**2).sum(), len(d)


def test_correlator_sums_are_exact_on_every_level():
    rng = np.random.default_rng(4)
    xy = np.cumsum(rng.normal(size=(1000, 2)), axis=0)
    corr = new_correlator(1, 0.5, t_max=999 * 0.5, points=8)
    _feed(corr, xy)
    result = TimeAveragedMSD.from_correlator(corr)
    for lag, total, count in zip(result.lag, result.sums[0], result.counts[0], strict=True):
        lag_samples = round(lag / 0.5)
        stride = 1
        while lag_samples // stride > 7:  # level k holds lags i 2**k with i <= points - 1
            stride *= 2
        expected, n = _brute_force(xy, lag_samples, stride)
        assert count == n
        assert total == pytest.approx(expected, rel=1e-12)
    assert result.lag.max() >= 999 * 0.5 / 2  # the top level reaches the run's length


def test_lags_cover_the_run_with_log_spacing():
    corr = new_correlator(1, 1.0, t_max=1e6, points=16)
    assert corr.buffer.shape[1] <= 18  # memory grows with log2(duration / dt)
    lags = TimeAveragedMSD.from_correlator(corr).lag  # no sample: no lag is used
    assert len(lags) == 0


def test_engine_msd_matches_the_exact_walk_and_the_origin_estimator():
    D = 0.2
    params = SimParams(
        B=5.0,
        rho_pi_l2=0.0,
        D=D,
        box=50.0,
        n_particles=32,
        n_realizations=2,
        t_max=200.0,
        dt_out=None,
        points_per_decade=10,
        placement="anywhere",
        msd_dt=0.1,
        seed=5,
    )
    ensemble = simulate_ensemble(params, progress=False, threads=1)
    frame = ensemble.msd.to_frame()
    per_particle = ensemble.msd.per_particle()
    sem = per_particle.std(axis=0, ddof=1) / np.sqrt(per_particle.shape[0])
    # the fast engine kicks the heading every noise_dt and flies straight in between
    exact = discrete_msd(frame["t"] / params.noise_dt, params.noise_dt, D, params.noise_dt)
    assert np.all(np.abs(frame["msd"] - exact) < 4 * sem)
    origin = msd_from_origin(ensemble.table)
    late = origin[origin["t"] >= 100]
    exact_late = discrete_msd(late["t"] / params.noise_dt, params.noise_dt, D, params.noise_dt)
    # one displacement per roller: ~sqrt(2 / n) relative scatter at long times
    assert np.all(np.abs(late["msd"] / exact_late - 1) < 4 * np.sqrt(2 / 64))

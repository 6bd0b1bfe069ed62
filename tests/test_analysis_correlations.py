"""MSD, VACF and angular diffusivity: exact formulas, brute force, trackpy, gaps."""

import math

import numpy as np
import pandas as pd
import pytest
import rollers.analysis._lagsums as lagsums
from rollers.analysis import (
    angular_diffusivity,
    make_table,
    msd,
    msd_from_origin,
    msd_per_particle,
    msd_vacf,
    vacf,
    vacf_per_particle,
)
from rollers.analysis.theory import discrete_msd, discrete_vacf, walkers

from rollers import analysis
from rollers.core import InputError

STEP, D, DT = 1.0, 2.0, 0.01  # c = exp(-D dt) = 0.980: persistence ~50 steps
N_WALKERS, N_STEPS = 400, 1000
LAGS = np.array([1, 2, 5, 10, 20, 50, 100, 200, 400])


def _walker_table(n_walkers=N_WALKERS, n_steps=N_STEPS, seed=1, start_box=500.0):
    x, y, _ = walkers(n_walkers, n_steps, step=STEP, D=D, dt=DT, seed=seed, start_box=start_box)
    n = n_steps + 1
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n_walkers), n),
            "frame": np.tile(np.arange(n), n_walkers),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    return make_table(raw, length_unit="um", time_unit="s", dt=DT)


@pytest.fixture(scope="module")
def walker_table():
    return _walker_table()


def _drop(table, fraction, seed):
    rng = np.random.default_rng(seed)
    cut = table[rng.random(len(table)) >= fraction].reset_index(drop=True)
    cut.attrs = dict(table.attrs)
    return cut


def _per_walker_standard_error(per: analysis.PerParticle, lags):
    """Standard error of the ensemble mean from the spread over independent walkers.

    A floor of 1e-10 relative covers rounding: MSD(1) = STEP^2 for every walker exactly,
    so its spread is rounding noise alone.
    """
    values = per.value[:, lags]
    n = np.isfinite(values).sum(axis=0)
    spread = np.nanstd(values, axis=0, ddof=1) / np.sqrt(n)
    return np.maximum(spread, 1e-10 * np.abs(np.nanmean(values, axis=0)))


def _brute(table, kind, lag_frames=1, max_lag=None):
    """Direct double loop over every pair of samples: the definition."""
    num, cnt = {}, {}
    for _, g in table.groupby("particle"):
        pos = {int(f): (x, y) for f, x, y in zip(g.frame, g.x, g.y, strict=True)}
        if kind == "vacf":
            heads = {}
            for f, (x, y) in pos.items():
                if f + lag_frames in pos:
                    dx, dy = pos[f + lag_frames][0] - x, pos[f + lag_frames][1] - y
                    s = math.hypot(dx, dy)
                    if s > 0:
                        heads[f] = (dx / s, dy / s)
            pos = heads
        for f, a in pos.items():
            for f2, b in pos.items():
                n = f2 - f
                if n < 0 or (max_lag is not None and n > max_lag):
                    continue
                if kind == "msd":
                    v = (b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2
                else:
                    v = a[0] * b[0] + a[1] * b[1]
                num[n] = num.get(n, 0.0) + v
                cnt[n] = cnt.get(n, 0) + 1
    lags = np.array(sorted(num))
    return lags, np.array([num[k] / cnt[k] for k in lags]), np.array([cnt[k] for k in lags])


def _small_gappy_table(seed=3):
    rng = np.random.default_rng(seed)
    parts = []
    for p in range(6):
        n = int(rng.integers(8, 50))
        frames = np.arange(n) + int(rng.integers(0, 20))
        keep = rng.random(n) > (0.25 if p % 2 else 0.0)
        theta = np.cumsum(rng.normal(0, 0.4, n))
        x = 300 + np.cumsum(np.cos(theta))
        y = -40 + np.cumsum(np.sin(theta))
        if p == 2:
            x[4], y[4] = x[3], y[3]  # a zero-speed step: no heading there
        parts.append(
            pd.DataFrame({"particle": p, "frame": frames[keep], "x": x[keep], "y": y[keep]})
        )
    return make_table(pd.concat(parts), length_unit="px", time_unit="frame", dt=1.0)


@pytest.mark.parametrize("batch", [None, 64, 1200])
@pytest.mark.parametrize("lag_frames", [1, 3])
def test_fft_sums_equal_the_double_loop_with_gaps(lag_frames, batch, monkeypatch):
    if batch is not None:  # many small FFT batches: reused buffers, mixed lengths
        monkeypatch.setattr(lagsums, "_BATCH_ELEMENTS", batch)
    table = _small_gappy_table()
    m, v = msd_vacf(table, lag_frames=lag_frames)
    for frame, kind in ((m, "msd"), (v, "vacf")):
        lags, values, counts = _brute(table, kind, lag_frames)
        assert np.array_equal(frame["lag_frames"].to_numpy(), lags)
        np.testing.assert_array_equal(frame["n_pairs"].to_numpy(), counts)
        np.testing.assert_allclose(frame[kind].to_numpy(), values, rtol=1e-9, atol=1e-12)
    # The single-statistic entry points agree with the combined pass.
    pd.testing.assert_frame_equal(msd(table), m)
    pd.testing.assert_frame_equal(vacf(table, lag_frames=lag_frames), v)


def test_single_precision_vacf_is_close():
    table = _small_gappy_table()
    double = vacf(table)
    single = vacf(table, precision="single")
    np.testing.assert_array_equal(single["n_pairs"], double["n_pairs"])
    np.testing.assert_allclose(single["vacf"], double["vacf"], atol=2e-5)


def test_msd_and_vacf_match_the_exact_discrete_walk(walker_table):
    """>= 400 walkers: every tested lag within 3 standard errors of the exact formula."""
    kmax = int(LAGS.max())
    per_m = msd_per_particle(walker_table, kmax)
    per_v = vacf_per_particle(walker_table, kmax)
    m = msd(walker_table, lags=LAGS).set_index("lag_frames")["msd"].to_numpy()
    v = vacf(walker_table, max_lag_frames=kmax).set_index("lag_frames").loc[LAGS, "vacf"]
    # The ensemble of the per-walker curves is the pair-weighted mean.
    np.testing.assert_allclose(per_m.ensemble()[LAGS], m, rtol=1e-9)
    assert m[0] == pytest.approx(STEP**2, rel=1e-9)  # every step has length STEP
    se_m = _per_walker_standard_error(per_m, LAGS)
    se_v = _per_walker_standard_error(per_v, LAGS)
    exact_m = discrete_msd(LAGS, STEP, D, DT)
    exact_v = discrete_vacf(LAGS, D, DT)
    assert np.all(np.abs(m - exact_m) < 3 * se_m), (m - exact_m) / se_m
    assert np.all(np.abs(v.to_numpy() - exact_v) < 3 * se_v), (v.to_numpy() - exact_v) / se_v
    # The error bars are honest, not huge: a few percent at most.
    assert np.all(se_m / exact_m < 0.05)


def test_deleting_ten_percent_of_frames_stays_within_errors(walker_table):
    gappy = _drop(walker_table, 0.10, seed=7)
    kmax = int(LAGS.max())
    full = msd(walker_table, lags=LAGS)["msd"].to_numpy()
    per = msd_per_particle(gappy, kmax)
    cut = msd(gappy, lags=LAGS)
    se = _per_walker_standard_error(per, LAGS)
    assert np.all(np.abs(cut["msd"].to_numpy() - full) < 3 * se)
    assert np.all(np.abs(cut["msd"].to_numpy() - discrete_msd(LAGS, STEP, D, DT)) < 3 * se)
    # About 0.9^2 of the pairs survive.
    full_pairs = msd(walker_table, lags=LAGS)["n_pairs"].to_numpy()
    np.testing.assert_allclose(cut["n_pairs"] / full_pairs, 0.81, rtol=0.03)
    v_full = vacf(walker_table, max_lag_frames=kmax).loc[LAGS, "vacf"].to_numpy()
    v_cut = vacf(gappy, max_lag_frames=kmax).set_index("lag_frames").loc[LAGS, "vacf"]
    se_v = _per_walker_standard_error(vacf_per_particle(gappy, kmax), LAGS)
    assert np.all(np.abs(v_cut.to_numpy() - v_full) < 3 * se_v)


def test_agrees_with_trackpy_emsd_on_gap_free_tracks():
    trackpy = pytest.importorskip("trackpy")
    fps = 188.0
    x, y, _ = walkers(20, 1499, step=1.3, D=1.5, dt=1 / fps, seed=11, start_box=2000.0)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(20), 1500),
            "frame": np.tile(np.arange(1500), 20),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    table = make_table(raw, length_unit="um", time_unit="s", dt=1 / fps, fps=fps)
    # trackpy: positions in px times mpp, lag times lag / fps; here mpp = 1 (um already).
    theirs = trackpy.emsd(raw, mpp=1.0, fps=fps, max_lagtime=300)
    ours = msd(table, max_lag_frames=300).set_index("lag_frames")
    common = np.arange(1, 301)
    np.testing.assert_allclose(
        ours.loc[common, "t"].to_numpy(), theirs.index.to_numpy(), rtol=1e-12
    )
    np.testing.assert_allclose(ours.loc[common, "msd"].to_numpy(), theirs.to_numpy(), rtol=1e-9)


def test_per_particle_msd_with_gaps_agrees_with_trackpy_imsd():
    """trackpy's gap path (a NaN-aware loop over lags) is an independent check of ours."""
    trackpy = pytest.importorskip("trackpy")
    x, y, _ = walkers(8, 799, step=1.3, D=1.5, dt=1 / 188, seed=12, start_box=300.0)
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(8), 800),
            "frame": np.tile(np.arange(800), 8),
            "x": x.ravel(),
            "y": y.ravel(),
        }
    )
    raw = raw[np.random.default_rng(2).random(len(raw)) >= 0.1].reset_index(drop=True)
    table = make_table(raw, length_unit="um", time_unit="s", dt=1 / 188)
    theirs = trackpy.imsd(raw, mpp=1.0, fps=188.0, max_lagtime=100)
    ours = msd_per_particle(table, 100)
    np.testing.assert_allclose(ours.value[:, 1:].T, theirs.to_numpy(), rtol=1e-9)


def test_lag_selection_and_units(walker_table):
    every = msd(walker_table, max_lag_frames=50)
    assert every["lag_frames"].tolist() == list(range(51))
    assert every["msd"].iat[0] == 0.0 and every["n_pairs"].iat[0] == len(walker_table)
    np.testing.assert_allclose(every["t"], every["lag_frames"] * DT)
    assert every.attrs["length_unit"] == "um" and every.attrs["time_unit"] == "s"
    log = msd(walker_table, lags="log", points_per_decade=10)
    assert log["lag_frames"].iat[0] == 1 and log["lag_frames"].iat[-1] == N_STEPS
    assert np.all(np.diff(log["lag_frames"]) > 0) and len(log) <= 31
    picked = msd(walker_table, lags=[3, 7, 50])
    np.testing.assert_allclose(picked["msd"], every.set_index("lag_frames").loc[[3, 7, 50], "msd"])
    with pytest.raises(InputError, match="lags"):
        msd(walker_table, lags="sometimes")
    with pytest.raises(InputError, match="max_lag_frames"):
        msd(walker_table, max_lag_frames=-1)


def test_msd_from_origin_on_a_log_sampled_table():
    x, y, _ = walkers(600, 2000, step=STEP, D=D, dt=DT, seed=5)
    frames = np.unique(np.rint(np.geomspace(1, 2000, 25)).astype(int))
    frames = np.r_[0, frames]
    raw = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(600), len(frames)),
            "frame": np.tile(frames, 600),
            "x": x[:, frames].ravel(),
            "y": y[:, frames].ravel(),
            "t": np.tile(frames * DT, 600),
        }
    )
    table = make_table(raw, length_unit="l", time_unit="l/v0", dt=DT, uniform=False)
    with pytest.raises(InputError, match="msd_from_origin"):
        msd(table)
    out = msd_from_origin(table)
    assert len(out) == len(frames) - 1 and (out["n"] == 600).all()
    exact = discrete_msd(np.rint(out["t"] / DT), STEP, D, DT)
    sq = (x[:, frames[1:]] - x[:, :1]) ** 2 + (y[:, frames[1:]] - y[:, :1]) ** 2
    se = sq.std(axis=0, ddof=1) / np.sqrt(600)
    assert np.all(np.abs(out["msd"].to_numpy() - exact) < 3 * se)


def test_d_half_of_an_exact_exponential_is_d_over_ln2():
    t = np.arange(0, 400) * 0.01
    for rate in (0.3, 1.5, 7.0):
        frame = pd.DataFrame({"t": t, "vacf": np.exp(-rate * t)})
        result = angular_diffusivity(frame)
        assert result.D_half == pytest.approx(rate / math.log(2), rel=1e-9)
        assert result.D_fit == pytest.approx(rate, rel=1e-9)
        assert result.t_half == pytest.approx(math.log(2) / rate, rel=1e-9)
    # Arrays work too; a curve that never reaches 1/2 gives NaN.
    assert math.isnan(angular_diffusivity((t, 0.9 + 0.0 * t)).D_half)


def test_angular_diffusivity_of_walkers_with_bootstrap(walker_table):
    result = angular_diffusivity(walker_table, n_bootstrap=100, seed=3)
    assert result.n_trajectories == N_WALKERS and result.n_bootstrap == 100
    assert result.time_unit == "s"
    assert 0 < result.D_half_sd < 0.1 * result.D_half
    assert 0 < result.D_fit_sd < 0.1 * result.D_fit
    assert abs(result.D_fit - D) < 3 * result.D_fit_sd
    assert abs(result.D_half - D / math.log(2)) < 3 * result.D_half_sd
    again = angular_diffusivity(walker_table, n_bootstrap=100, seed=3)
    assert again == result  # seeded


def test_statistics_reject_bad_input(walker_table):
    with pytest.raises(InputError, match="empty"):
        msd(walker_table.iloc[:0])
    with pytest.raises(InputError, match="lag_frames"):
        vacf(walker_table, lag_frames=0)
    with pytest.raises(InputError, match="precision"):
        vacf(walker_table, precision="half")
    one = walker_table[walker_table.frame == 0].reset_index(drop=True)
    one.attrs = dict(walker_table.attrs)
    with pytest.raises(InputError, match="velocity"):
        vacf(one)

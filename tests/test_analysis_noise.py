"""Static localisation error: estimated from the tracks alone, then removed from the MSD."""

import numpy as np
import pandas as pd
import pytest

from rollers import analysis
from rollers.core import InputError

DT = 1 / 188.0
V0 = 240.0  # um/s: 1.28 um per frame, as in the reference experiment
D_ROT = 1.5


def _rollers(n_rollers=40, n_frames=400, seed=0, substeps=16):
    """Constant-speed rollers whose heading diffuses (paper eq. 1 without posts).

    Heading kicks every frame would make a polygon whose MSD has a linear term
    ``(v0 dt)^2 D dt n / 3`` (an apparent sigma of 0.03 um); ``substeps`` kicks per frame
    shrink it by ``substeps^2``, towards the continuous path the camera samples.
    """
    rng = np.random.default_rng(seed)
    h = DT / substeps
    kicks = rng.normal(0, np.sqrt(2 * D_ROT * h), (n_rollers, n_frames * substeps))
    theta = rng.uniform(0, 2 * np.pi, (n_rollers, 1)) + np.cumsum(kicks, axis=1)
    x = np.cumsum(V0 * h * np.cos(theta), axis=1)[:, ::substeps]
    y = np.cumsum(V0 * h * np.sin(theta), axis=1)[:, ::substeps]
    return x, y


def _turning_rollers(n_rollers=40, n_frames=400, seed=0, substeps=16):
    """Rollers that also turn at 40 rad/s in episodes of ~16 frames (passing posts at
    B l / v0 = 5): the turning rate switches on and off abruptly, as at ``r = l``."""
    rng = np.random.default_rng(seed)
    h = DT / substeps
    n_steps = n_frames * substeps
    switches = rng.random((n_rollers, n_steps)) < h / 0.085  # l / v0 = 0.083 s
    episode = np.cumsum(switches, axis=1)
    sign = rng.choice([-1.0, 0.0, 1.0], size=(n_rollers, episode.max() + 1))
    omega = 40.0 * np.take_along_axis(sign, episode, axis=1)
    kicks = rng.normal(0, np.sqrt(2 * D_ROT * h), (n_rollers, n_steps)) + omega * h
    theta = rng.uniform(0, 2 * np.pi, (n_rollers, 1)) + np.cumsum(kicks, axis=1)
    x = np.cumsum(V0 * h * np.cos(theta), axis=1)[:, ::substeps]
    y = np.cumsum(V0 * h * np.sin(theta), axis=1)[:, ::substeps]
    return x, y


def _brownian(n_particles=40, n_frames=400, D_um2_s=0.5, seed=0):
    rng = np.random.default_rng(seed)
    steps = rng.normal(0, np.sqrt(2 * D_um2_s * DT), (2, n_particles, n_frames))
    return np.cumsum(steps[0], axis=1), np.cumsum(steps[1], axis=1)


def _table(x, y, sigma=0.0, seed=1):
    rng = np.random.default_rng(seed)
    n_p, n_t = x.shape
    frame = pd.DataFrame(
        {
            "particle": np.repeat(np.arange(n_p), n_t),
            "frame": np.tile(np.arange(n_t), n_p),
            "x": (x + rng.normal(0, sigma, x.shape)).ravel() if sigma else x.ravel(),
            "y": (y + rng.normal(0, sigma, y.shape)).ravel() if sigma else y.ravel(),
        }
    )
    return analysis.make_table(frame, length_unit="um", time_unit="s", dt=DT)


@pytest.mark.parametrize("sigma", [0.1, 0.23, 0.4])
@pytest.mark.parametrize("paths", [_rollers, _turning_rollers])
def test_rollers_sigma_recovered_and_msd_corrected(paths, sigma):
    x, y = paths(seed=3)
    noisy, clean = _table(x, y, sigma, seed=4), _table(x, y)
    estimate = analysis.localization_error(noisy)
    assert estimate == pytest.approx(sigma, rel=0.03)
    truth = analysis.msd(clean, max_lag_frames=40)["msd"].to_numpy()[1:]
    raw = analysis.msd(noisy, max_lag_frames=40)["msd"].to_numpy()[1:]
    corrected_frame = analysis.msd(noisy, max_lag_frames=40, localization_error=estimate)
    corrected = corrected_frame["msd"].to_numpy()[1:]
    # Uncorrected, lag 1 is off by 4 sigma^2 / (v0 dt)^2: 2.5 % at 0.1 um, 39 % at 0.4 um.
    assert raw[0] / truth[0] - 1 == pytest.approx(4 * sigma**2 / (V0 * DT) ** 2, rel=0.1)
    np.testing.assert_allclose(corrected, truth, rtol=0.01)
    assert corrected_frame.attrs["localization_error"] == estimate
    assert corrected_frame["msd"].iloc[0] == 0.0  # lag 0 carries no noise term


def test_msd_vacf_applies_the_corrections_of_msd_and_vacf():
    x, y = _turning_rollers(n_rollers=10, n_frames=200, seed=5)
    noisy = _table(x, y, 0.2, seed=6)
    sigma = analysis.localization_error(noisy)
    msd_alone = analysis.msd(noisy, max_lag_frames=20, localization_error=sigma)
    vacf_alone = analysis.vacf(noisy, max_lag_frames=20, localization_error=sigma)
    msd_together, vacf_together = analysis.msd_vacf(
        noisy, max_lag_frames=20, localization_error=sigma
    )
    np.testing.assert_allclose(msd_together["msd"], msd_alone["msd"], rtol=1e-12)
    np.testing.assert_allclose(vacf_together["vacf"], vacf_alone["vacf"], rtol=1e-12)


def test_brownian_sigma_with_the_diffusive_expansion():
    x, y = _brownian(seed=7)
    noisy = _table(x, y, 0.05, seed=8)
    # 2 D dt = 5.3e-3 um^2 per step against 4 sigma^2 = 1e-2 um^2.
    assert analysis.localization_error(noisy, motion="diffusive", max_lag_frames=8) == (
        pytest.approx(0.05, rel=0.1)
    )


@pytest.mark.parametrize("paths", [_rollers, _turning_rollers])
def test_noise_free_rollers_read_no_more_than_rotational_diffusion(paths):
    # Each velocity component diffuses (variance v0^2 D per unit time), so the 4th
    # difference of the path has variance (8/3) v0^2 D dt^3 against 70 sigma^2.
    floor_um = V0 * np.sqrt(8 / 3 * D_ROT * DT**3 / 70)  # 0.022 um = 0.02 px
    x, y = paths(seed=9)
    assert analysis.localization_error(_table(x, y)) < floor_um


def test_order_trades_motion_for_noise():
    x, y = _turning_rollers(seed=11)
    clean = _table(x, y)
    floors = [analysis.localization_error(clean, order=k) for k in (2, 3, 4)]
    assert floors[0] > floors[1] > floors[2]


def test_gaps_and_particle_ends_never_enter_a_difference():
    x, y = _rollers(n_rollers=20, seed=12)
    table = _table(x, y, 0.2, seed=13)
    thinned = table.drop(index=table.index[::7]).reset_index(drop=True)
    thinned = analysis.make_table(thinned, length_unit="um", time_unit="s", dt=DT)
    # Differences across a gap would see displacements of ~1.3 um and read far above 0.2.
    assert analysis.localization_error(thinned) == pytest.approx(0.2, rel=0.05)


def test_negative_intercept_warns_and_returns_zero():
    # Circling at constant speed: MSD = 2 R^2 (1 - cos(w n)) is concave in n^2, so the
    # diffusive fit a + c1 n + c2 n^2 over 12 lags extrapolates to -2.3 / w^2 R^2 w^2.
    omega = 0.1  # rad per frame
    angle = np.arange(100) * omega + np.arange(3)[:, None]
    x, y = 20 * np.cos(angle), 20 * np.sin(angle)
    with pytest.warns(UserWarning, match="no measurable static localisation error"):
        sigma = analysis.localization_error(_table(x, y), motion="diffusive", max_lag_frames=12)
    assert sigma == 0.0


def test_bad_arguments_are_one_line_errors():
    x, y = _rollers(n_rollers=2, n_frames=20, seed=1)
    table = _table(x, y, 0.1)
    with pytest.raises(InputError, match="motion must be 'smooth' or 'diffusive'"):
        analysis.localization_error(table, motion="brownian")
    with pytest.raises(InputError, match="max_lag_frames must be an integer >= 3"):
        analysis.localization_error(table, motion="diffusive", max_lag_frames=2)
    with pytest.raises(InputError, match="order must be an integer >= 2"):
        analysis.localization_error(table, order=1.5)
    with pytest.raises(InputError, match="localization_error must be a finite number >= 0"):
        analysis.msd(table, localization_error=-0.1)
    with pytest.raises(InputError, match="localization_error must be a finite number >= 0"):
        analysis.msd(table, localization_error=float("nan"))
    short = _table(x[:, :3], y[:, :3], 0.1)
    with pytest.raises(InputError, match="needs trajectories with 5 consecutive frames"):
        analysis.localization_error(short)
    with pytest.raises(InputError, match="needs pairs at 3 lags"):
        analysis.localization_error(short, motion="diffusive")


@pytest.mark.parametrize("paths", [_rollers, _turning_rollers])
def test_heading_noise_divided_out_of_d_half(paths):
    x, y = paths(n_rollers=60, n_frames=600, seed=3)
    clean, noisy = _table(x, y), _table(x, y, 0.3, seed=5)
    sigma = analysis.localization_error(noisy)
    d_clean = analysis.angular_diffusivity(clean, n_bootstrap=0).D_half
    d_raw = analysis.angular_diffusivity(noisy, n_bootstrap=0).D_half
    corrected = analysis.angular_diffusivity(noisy, n_bootstrap=20, localization_error=sigma)
    # 1-frame headings: an error of variance 2 sigma^2 / (v0 dt)^2 = 0.11 rad^2 per heading.
    assert d_raw / d_clean - 1 > 0.08
    assert corrected.D_half == pytest.approx(d_clean, rel=0.01)
    assert np.isfinite(corrected.D_half_sd)


@pytest.mark.parametrize("lag_frames", [1, 4])
def test_vacf_corrected_lag_by_lag(lag_frames):
    x, y = _turning_rollers(n_rollers=60, n_frames=600, seed=3)
    clean, noisy = _table(x, y), _table(x, y, 0.3, seed=5)
    sigma = analysis.localization_error(noisy)
    truth = analysis.vacf(clean, max_lag_frames=20, lag_frames=lag_frames)["vacf"].to_numpy()
    raw = analysis.vacf(noisy, max_lag_frames=20, lag_frames=lag_frames)["vacf"].to_numpy()
    frame = analysis.vacf(noisy, max_lag_frames=20, lag_frames=lag_frames, localization_error=sigma)
    corrected = frame["vacf"].to_numpy()
    assert corrected[0] == 1.0
    raw_error = np.max(np.abs(raw[1:] - truth[1:]))  # 0.16 at 1 frame, 0.0075 at 4
    corrected_error = np.max(np.abs(corrected[1:] - truth[1:]))  # 0.005, 0.0008
    # lag_frames = 4 has the deeper drop at lag 4, where two displacements share a position
    assert corrected_error < min(0.01, raw_error / 5)
    assert frame.attrs["localization_error"] == sigma


def test_error_as_large_as_the_displacement_is_refused():
    x, y = _rollers(n_rollers=4, n_frames=50, seed=1)
    with pytest.raises(InputError, match="as large as the typical displacement"):
        analysis.vacf(_table(x, y), localization_error=1.0)


def test_analyze_table_reports_and_corrects_the_error():
    x, y = _rollers(n_rollers=60, n_frames=600, seed=3)
    clean, noisy = _table(x, y), _table(x, y, 0.3, seed=5)
    truth = analysis.analyze_table(clean, n_bootstrap=0).summary
    corrected = analysis.analyze_table(noisy, n_bootstrap=0)
    raw = analysis.analyze_table(noisy, n_bootstrap=0, correct_localization_error=False)
    assert corrected.summary["localization_error"] == pytest.approx(0.3, rel=0.03)
    assert corrected.summary["localization_error_corrected"] is True
    assert raw.summary["localization_error_corrected"] is False
    assert raw.summary["D_half"] / truth["D_half"] - 1 > 0.15
    assert corrected.summary["D_half"] == pytest.approx(truth["D_half"], rel=0.01)
    ratio = (
        corrected.msd["msd"].to_numpy()[1:50]
        / analysis.msd(clean, max_lag_frames=49)["msd"].to_numpy()[1:]
    )
    np.testing.assert_allclose(ratio, 1, atol=0.01)

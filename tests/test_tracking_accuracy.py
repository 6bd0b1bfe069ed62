"""Tracking checked on synthetic movies whose truth is known (issue 4, "What it must show").

Movies rendered from the project simulator (:func:`simulate.movie.simulated_motion`: paper
eqs. 1-2 with B l/v0 = 5, l = 2b, hard core b, D = 1.5 /s) at the reference experiment's
scale (1.15 um/px, a = 2.4 um, 188 fps, v0 = 240 um/s, posts b = 10 um at rho pi b^2 =
0.45), its periodic box folded into the field, cropped to 320 x 320 px and 240 frames for
the default suite (24 rollers: ten times the experiment's roller density, for statistics);
the slow tests use the experiment's roller density, 640 x 640 px and 1500 frames.

The model's rollers are points that do not interact, so two of them may overlap, which
real rollers never do and no detector can resolve, and trackpy reports one feature for
two closer than its ``separation`` (8 px here, touching rollers included): detection and
trajectory scores count the rollers resolvable at that distance (``resolvable_px``); the
statistics use every roller of both tables.
"""

import numpy as np
import pytest
from rollers.simulate.movie import render_movie, simulated_motion
from rollers.tracking import link_features, locate_frames, track_movie
from rollers.tracking.evaluate import detection_score, trajectory_recovery

from rollers import analysis

PIXEL_UM = 1.15
FPS = 188.0
MARGIN_PX = 4.0  # trackpy cannot see within max(radius, separation/2 - 1, smoothing/2) px
SEPARATION_PX = 8.0  # trackpy's default separation for diameter 7: diameter + 1


def _movie(tmp_path_factory, size_px, n_frames, n_rollers, snr, seed):
    motion = simulated_motion(
        n_rollers,
        n_frames,
        fps=FPS,
        field_um=size_px * PIXEL_UM,
        rho_pi_b2=0.45,
        v0_um_s=240.0,
        D_rot=1.5,
        pixel_size_um=PIXEL_UM,
        seed=seed,
    )
    path = tmp_path_factory.mktemp(f"movie_snr{snr}") / "movie.tif"
    truth = render_movie(
        motion.table,
        motion.posts,
        path,
        pixel_size_um=PIXEL_UM,
        fps=FPS,
        shape=(size_px, size_px),
        snr=snr,
        seed=seed + 2,
        progress=False,
    )
    return path, truth


def _tracked(path):
    return track_movie(path, PIXEL_UM, FPS, processes=2, progress=False)


@pytest.fixture(scope="module")
def snr10(tmp_path_factory):
    path, truth = _movie(tmp_path_factory, 320, 240, 24, 10.0, seed=10)
    return path, truth, _tracked(path)


@pytest.fixture(scope="module")
def snr4(tmp_path_factory):
    path, truth = _movie(tmp_path_factory, 320, 240, 24, 4.0, seed=40)
    return path, truth, _tracked(path)


def _as_um(truth):
    scaled = truth.assign(x=truth["x"] * PIXEL_UM, y=truth["y"] * PIXEL_UM)
    return analysis.make_table(
        scaled[["particle", "frame", "x", "y"]], length_unit="um", time_unit="s", dt=1 / FPS
    )


def _scores(path, truth, minmass, refine=None):
    """(ours, trackpy's) detection scores on every 4th frame, resolvable rollers only."""
    frames = range(0, 240, 4)
    found = locate_frames(
        path, diameter=7, minmass=minmass, frames=frames, refine=refine, progress=False
    )
    reference = locate_frames(
        path, diameter=7, minmass=minmass, frames=frames, engine="trackpy", progress=False
    )
    sub = truth.loc[truth["frame"] % 4 == 0]
    options = {"margin_px": MARGIN_PX, "resolvable_px": SEPARATION_PX}
    return (
        detection_score(found, sub, (320, 320), **options),
        detection_score(reference, sub, (320, 320), **options),
    )


def test_detection_recall_precision_and_error_at_snr10(snr10):
    path, truth, tracks = snr10
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    ours, theirs = _scores(path, truth, minmass)
    assert ours.n_truth >= 1000
    assert ours.recall >= 0.99 and ours.precision >= 0.99, ours
    # Per coordinate; the 2-D RMS is sqrt(2) larger (0.115 px here), above the 0.1 px goal:
    # the Cramer-Rao bound of this disc at SNR 10 is 0.068 px per coordinate, 0.097 px 2-D.
    assert ours.rms_error_px <= 0.1, ours
    # Same features; the float32 low-pass moves positions by ~1e-7 px, hence the 1e-6 px.
    assert ours.rms_error_px <= theirs.rms_error_px + 1e-6, (ours, theirs)


def test_disc_fit_refinement_beats_the_centroid_at_snr10(snr10):
    path, truth, tracks = snr10
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    fitted, centroid = _scores(path, truth, minmass, refine="disc")
    assert fitted.recall >= 0.99 and fitted.precision >= 0.99, fitted
    # 0.0997 px against the centroid's 0.115 px (2-D); how close to the best possible is
    # the statement of the next test, over several movies.
    assert fitted.rms_distance_px <= 0.92 * centroid.rms_distance_px, (fitted, centroid)


CRB_SEEDS = (101, 102, 103, 104)


def test_disc_fit_is_within_12_percent_of_the_cramer_rao_bound_over_seeds(tmp_path_factory):
    """The disc fit's error per coordinate against the Cramer-Rao bound, on 4 movies.

    The bound. A roller at rest images as ``mu_k = B + S erfc((r_k - R) / (sqrt(2) s)) / 2``
    photo-electrons in pixel ``k`` (``r_k`` its distance to the centre ``(x0, y0)``, ``R``
    the radius, ``s`` the edge blur), recorded with Poisson shot noise and Gaussian read
    noise ``sigma_r``: each count has variance ``mu_k + sigma_r^2``. In the Gaussian
    approximation of that noise the Fisher information of ``theta = (x0, y0, S, B, R, s)``
    is ``I_ij = sum_k (d mu_k / d theta_i)(d mu_k / d theta_j) / (mu_k + sigma_r^2)``, and
    no unbiased estimator of ``x0`` has a variance below ``(I^-1)_00`` (the four nuisance
    parameters are fitted too). Averaged over the sub-pixel phase of the centre and over
    the rollers' log-normal brightness, this is
    :func:`rollers.tracking.evaluate.disc_localization_bound`: 0.068 px per coordinate at
    SNR 10 for the reference experiment's rollers (2.09 px radius, 0.6 px edge).

    The statement. The disc fit (``refine="disc"``) is a least-squares fit of that model,
    asymptotically efficient; on movies with motion blur (exposure half a frame, ~0.5 px
    of travel) the model is slightly wrong, so the fit sits a few per cent above the
    bound (measured 1.04-1.09 per movie). Pooled over 4 movies of ~12 rollers x 48
    frames (~1800 matched positions, so the RMS is known to ~1.2%), its RMS error per
    coordinate must be within 12% of the bound, and no movie may beat the bound by more
    than 3 standard errors of its RMS (that would mean the truth or the metric is wrong).
    """
    from rollers.tracking import suggest_minmass
    from rollers.tracking.evaluate import disc_localization_bound

    size, n_frames = 160, 48
    bound = disc_localization_bound(10.0)
    squared_sum, count, ratios = 0.0, 0, []
    for seed in CRB_SEEDS:
        motion = simulated_motion(
            12,
            n_frames,
            fps=FPS,
            field_um=size * PIXEL_UM,
            rho_pi_b2=0.45,
            pixel_size_um=PIXEL_UM,
            seed=seed,
        )
        path = tmp_path_factory.mktemp(f"crb{seed}") / "movie.tif"
        truth = render_movie(
            motion.table,
            motion.posts,
            path,
            pixel_size_um=PIXEL_UM,
            fps=FPS,
            shape=(size, size),
            snr=10.0,
            seed=seed + 50,
            progress=False,
        )
        probe = locate_frames(
            path, diameter=7, minmass=0, frames=range(0, n_frames, 8), progress=False
        )
        found = locate_frames(
            path, diameter=7, minmass=suggest_minmass(probe), refine="disc", progress=False
        )
        score = detection_score(
            found, truth, (size, size), margin_px=MARGIN_PX, resolvable_px=SEPARATION_PX
        )
        assert score.recall >= 0.98 and score.n_matched >= 300, score
        ratio = score.rms_error_px / bound
        assert ratio >= 1 - 3 / np.sqrt(4 * score.n_matched), (seed, ratio, score)
        ratios.append(ratio)
        squared_sum += 2 * score.n_matched * score.rms_error_px**2
        count += 2 * score.n_matched
    pooled = np.sqrt(squared_sum / count) / bound
    assert pooled <= 1.12, (pooled, ratios)


def test_detection_recall_precision_at_snr4(snr4):
    path, truth, tracks = snr4
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    ours, theirs = _scores(path, truth, minmass)
    assert ours.recall >= 0.95 and ours.precision >= 0.95, ours
    # Same features; the float32 low-pass moves positions by ~1e-7 px, hence the 1e-6 px.
    assert ours.rms_error_px <= theirs.rms_error_px + 1e-6, (ours, theirs)


@pytest.mark.parametrize("fixture", ["snr10", "snr4"])
def test_trajectories_recovered_as_one_track(fixture, request):
    _, truth, tracks = request.getfixturevalue(fixture)
    score = trajectory_recovery(
        tracks, truth, (320, 320), margin_px=MARGIN_PX, resolvable_px=SEPARATION_PX
    )
    assert score["n_trajectories"] >= 20
    assert score["fraction"] >= 0.95, score


def test_table_units_and_metadata(snr10):
    _, _, tracks = snr10
    # trackpy's convention: px and frames, the calibration in the metadata.
    assert tracks.attrs["length_unit"] == "px" and tracks.attrs["time_unit"] == "frame"
    assert tracks.attrs["dt"] == 1.0
    assert tracks.attrs["pixel_size"] == PIXEL_UM and tracks.attrs["fps"] == FPS
    params = tracks.attrs["params"]
    assert {"diameter", "minmass", "separation", "percentile", "engine"} <= set(params["detection"])
    assert {"search_range_px", "memory", "predict", "min_length"} <= set(params["linking"])
    assert "t" not in tracks and "x_px" not in tracks
    physical = analysis.physical_units(tracks)
    np.testing.assert_allclose(physical["x"], tracks["x"] * PIXEL_UM)
    assert physical.attrs["length_unit"] == "um" and physical.attrs["dt"] == 1 / FPS


def _compare_statistics(truth, tracks, n_frames, subtract_noise=False):
    """Assert v0 within 2%, D_half within 5% and the MSD within 5% at every lag up to a
    tenth of the movie; return the MSD ratios (tracked / true) at lags 1..n_frames // 10.

    With ``subtract_noise`` the tracked MSD has ``4 sigma^2`` taken off, ``sigma`` the
    static localisation error estimated from the tracked table alone
    (:func:`analysis.localization_error`).
    """
    true_um, tracked = _as_um(truth), tracks  # px: the statistics convert to um and s
    # Velocities over 4 frames (4.4 px): the localisation error (< 0.1 px) then biases
    # speeds by < 0.1%; over one frame (1.1 px) it adds ~1% and the PDF peak gets noisy.
    v_true = analysis.typical_speed(true_um, lag_frames=4)
    v_tracked = analysis.typical_speed(tracked, lag_frames=4)
    assert v_tracked == pytest.approx(v_true, rel=0.02)
    d_true = analysis.angular_diffusivity(true_um, n_bootstrap=0, lag_frames=4).D_half
    d_tracked = analysis.angular_diffusivity(tracked, n_bootstrap=0, lag_frames=4).D_half
    assert d_tracked == pytest.approx(d_true, rel=0.05)
    max_lag = n_frames // 10
    sigma = analysis.localization_error(tracked) if subtract_noise else None
    msd_true = analysis.msd(true_um, max_lag_frames=max_lag).set_index("lag_frames")["msd"]
    msd_tracked = analysis.msd(tracked, max_lag_frames=max_lag, localization_error=sigma)
    msd_tracked = msd_tracked.set_index("lag_frames")["msd"]
    lags = np.arange(1, max_lag + 1)
    ratio = msd_tracked.loc[lags].to_numpy() / msd_true.loc[lags].to_numpy()
    assert np.all(np.abs(ratio - 1) <= 0.05), ratio
    return ratio


def test_statistics_of_tracked_table_match_truth(snr10):
    _, truth, tracks = snr10
    _compare_statistics(truth, tracks, 240)


def test_statistics_at_snr4_with_the_localisation_error_subtracted(snr4):
    _, truth, tracks = snr4
    # Raw, the MSD at lag 1 exceeds the truth's by the static error, 4 sigma^2 in 2-D
    # (+11% here); v0 and D_half, from 4-frame velocities, hardly feel it.
    tracked = tracks
    raw = analysis.msd(tracked, max_lag_frames=1).set_index("lag_frames")["msd"].loc[1]
    true = analysis.msd(_as_um(truth), max_lag_frames=1).set_index("lag_frames")["msd"].loc[1]
    assert raw / true - 1 > 0.05
    _compare_statistics(truth, tracks, 240, subtract_noise=True)


def test_linking_with_velocity_predictor(snr10):
    path, truth, tracks = snr10
    features = locate_frames(
        path, diameter=7, minmass=tracks.attrs["params"]["detection"]["minmass"], progress=False
    )
    predicted = link_features(features, pixel_size_um=PIXEL_UM, fps=FPS, predict="nearest_velocity")
    score = trajectory_recovery(
        predicted, truth, (320, 320), margin_px=MARGIN_PX, resolvable_px=SEPARATION_PX
    )
    assert score["fraction"] >= 0.95, score
    assert predicted.attrs["params"]["linking"]["predict"] == "nearest_velocity"


@pytest.mark.slow
@pytest.mark.parametrize("snr", [10.0, 4.0])
def test_reference_density_movie(tmp_path_factory, snr):
    # The reference experiment's roller density (~100 rollers in the 2.4 mm field): 10
    # rollers in 640 x 640 px (736 um), 1500 frames (8 s). Overlaps are ten times rarer
    # than in the default movies, whose 24 rollers in 320 x 320 px are ten times denser.
    size, n_frames = 640, 1500
    path, truth = _movie(tmp_path_factory, size, n_frames, 10, snr, seed=7 if snr == 10 else 8)
    tracks = _tracked(path)
    options = {"margin_px": MARGIN_PX, "resolvable_px": SEPARATION_PX}
    score = trajectory_recovery(tracks, truth, (size, size), **options)
    assert score["n_trajectories"] >= 10 and score["fraction"] >= 0.95, score
    sub = truth.loc[truth["frame"] % 4 == 0]
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    frames = range(0, n_frames, 4)
    found = locate_frames(path, diameter=7, minmass=minmass, frames=frames, progress=False)
    reference = locate_frames(
        path, diameter=7, minmass=minmass, frames=frames, engine="trackpy", progress=False
    )
    ours = detection_score(found, sub, (size, size), **options)
    theirs = detection_score(reference, sub, (size, size), **options)
    least = 0.99 if snr == 10 else 0.95
    assert ours.recall >= least and ours.precision >= least, ours
    assert ours.rms_error_px <= theirs.rms_error_px + 1e-6, (ours, theirs)
    if snr == 10:
        assert ours.rms_error_px <= 0.1, ours
    _compare_statistics(truth, tracks, n_frames, subtract_noise=snr < 10)


@pytest.mark.parametrize("fixture", ["snr10", "snr4"])
def test_one_frame_d_half_with_the_heading_noise_divided_out(fixture, request):
    """``rollers analyze`` takes velocities over 1 frame (1.1 px): at SNR 4 the heading
    noise then shortens t_half visibly; dividing it out restores D_half."""
    _, truth, tracks = request.getfixturevalue(fixture)
    tracked = tracks
    sigma = analysis.localization_error(tracked)
    d_true = analysis.angular_diffusivity(_as_um(truth), n_bootstrap=0).D_half
    d_raw = analysis.angular_diffusivity(tracked, n_bootstrap=0).D_half
    d_corrected = analysis.angular_diffusivity(
        tracked, n_bootstrap=0, localization_error=sigma
    ).D_half
    print(
        f"{fixture}: sigma {sigma:.4f} um, D_half raw {d_raw / d_true - 1:+.1%}, "
        f"corrected {d_corrected / d_true - 1:+.1%}"
    )
    assert d_corrected == pytest.approx(d_true, rel=0.05)
    assert abs(d_corrected / d_true - 1) < abs(d_raw / d_true - 1)

"""Tracking checked on synthetic movies whose truth is known (issue 4, "What it must show").

Movies at the reference experiment's scale (1.15 um/px, a = 2.4 um, 188 fps, v0 = 240 um/s,
D = 1.5 /s, posts b = 10 um at rho pi b^2 = 0.45), cropped to 320 x 320 px and 240 frames
for the default suite; the slow test uses 512 x 512 px and 1000 frames.
"""

import numpy as np
import pandas as pd
import pytest

import analysis
from simulate.movie import movie_lattice, render_movie, roller_motion
from tracking import link_features, locate_frames, track_movie
from tracking.evaluate import detection_score, trajectory_recovery

PIXEL_UM = 1.15
FPS = 188.0
MARGIN_PX = 4.0  # trackpy cannot see within max(radius, separation/2 - 1, smoothing/2) px


def _movie(tmp_path_factory, size_px, n_frames, n_rollers, snr, seed):
    field = (size_px * PIXEL_UM, size_px * PIXEL_UM)
    posts = movie_lattice(field, rho_pi_b2=0.45, seed=seed)
    motion = roller_motion(
        n_rollers,
        n_frames,
        fps=FPS,
        field_um=field,
        lattice=posts,
        v0_um_s=240.0,
        D_rot=1.5,
        seed=seed + 1,
    )
    path = tmp_path_factory.mktemp(f"movie_snr{snr}") / "movie.tif"
    truth = render_movie(
        motion,
        posts,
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


def test_detection_recall_precision_and_error_at_snr10(snr10):
    path, truth, tracks = snr10
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    frames = range(0, 240, 4)
    found = locate_frames(path, diameter=7, minmass=minmass, frames=frames, progress=False)
    reference = locate_frames(
        path, diameter=7, minmass=minmass, frames=frames, engine="trackpy", progress=False
    )
    sub = truth.loc[truth["frame"] % 4 == 0]
    ours = detection_score(found, sub, (320, 320), margin_px=MARGIN_PX)
    theirs = detection_score(reference, sub, (320, 320), margin_px=MARGIN_PX)
    assert ours.recall >= 0.99 and ours.precision >= 0.99, ours
    assert ours.rms_error_px <= 0.1, ours
    # Same features; the float32 low-pass moves positions by ~1e-7 px, hence the 1e-6 px.
    assert ours.rms_error_px <= theirs.rms_error_px + 1e-6, (ours, theirs)


def test_detection_recall_precision_at_snr4(snr4):
    path, truth, tracks = snr4
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    frames = range(0, 240, 4)
    found = locate_frames(path, diameter=7, minmass=minmass, frames=frames, progress=False)
    reference = locate_frames(
        path, diameter=7, minmass=minmass, frames=frames, engine="trackpy", progress=False
    )
    sub = truth.loc[truth["frame"] % 4 == 0]
    ours = detection_score(found, sub, (320, 320), margin_px=MARGIN_PX)
    theirs = detection_score(reference, sub, (320, 320), margin_px=MARGIN_PX)
    assert ours.recall >= 0.95 and ours.precision >= 0.95, ours
    # Same features; the float32 low-pass moves positions by ~1e-7 px, hence the 1e-6 px.
    assert ours.rms_error_px <= theirs.rms_error_px + 1e-6, (ours, theirs)


@pytest.mark.parametrize("fixture", ["snr10", "snr4"])
def test_trajectories_recovered_as_one_track(fixture, request):
    _, truth, tracks = request.getfixturevalue(fixture)
    score = trajectory_recovery(tracks, truth, (320, 320), margin_px=MARGIN_PX)
    assert score["n_trajectories"] >= 20
    assert score["fraction"] >= 0.95, score


def test_table_units_and_metadata(snr10):
    _, _, tracks = snr10
    assert tracks.attrs["length_unit"] == "um" and tracks.attrs["time_unit"] == "s"
    assert tracks.attrs["dt"] == pytest.approx(1 / FPS)
    assert tracks.attrs["pixel_size"] == PIXEL_UM and tracks.attrs["fps"] == FPS
    params = tracks.attrs["params"]
    assert {"diameter", "minmass", "separation", "percentile", "engine"} <= set(params["detection"])
    assert {"search_range_px", "memory", "predict", "min_length"} <= set(params["linking"])
    np.testing.assert_allclose(tracks["x"], tracks["x_px"] * PIXEL_UM)


def _compare_statistics(truth, tracks, n_frames):
    true_um, tracked = _as_um(truth), tracks[["particle", "frame", "x", "y"]]
    tracked = analysis.make_table(tracked, length_unit="um", time_unit="s", dt=1 / FPS)
    # Velocities over 4 frames (4.4 px): the localisation error (< 0.1 px) then biases
    # speeds by < 0.1%; over one frame (1.1 px) it adds ~1% and the PDF peak gets noisy.
    v_true = analysis.typical_speed(true_um, lag_frames=4)
    v_tracked = analysis.typical_speed(tracked, lag_frames=4)
    assert v_tracked == pytest.approx(v_true, rel=0.02)
    d_true = analysis.angular_diffusivity(true_um, n_bootstrap=0, lag_frames=4).D_half
    d_tracked = analysis.angular_diffusivity(tracked, n_bootstrap=0, lag_frames=4).D_half
    assert d_tracked == pytest.approx(d_true, rel=0.05)
    max_lag = n_frames // 10
    msd_true = analysis.msd(true_um, max_lag_frames=max_lag).set_index("lag_frames")["msd"]
    msd_tracked = analysis.msd(tracked, max_lag_frames=max_lag).set_index("lag_frames")["msd"]
    lags = np.arange(1, max_lag + 1)
    ratio = msd_tracked.loc[lags].to_numpy() / msd_true.loc[lags].to_numpy()
    assert np.all(np.abs(ratio - 1) <= 0.05), ratio


def test_statistics_of_tracked_table_match_truth(snr10):
    _, truth, tracks = snr10
    _compare_statistics(truth, tracks, 240)


def test_linking_with_velocity_predictor(snr10):
    path, truth, tracks = snr10
    features = locate_frames(
        path, diameter=7, minmass=tracks.attrs["params"]["detection"]["minmass"], progress=False
    )
    predicted = link_features(features, pixel_size_um=PIXEL_UM, fps=FPS, predict="nearest_velocity")
    score = trajectory_recovery(predicted, truth, (320, 320), margin_px=MARGIN_PX)
    assert score["fraction"] >= 0.95, score
    assert predicted.attrs["params"]["linking"]["predict"] == "nearest_velocity"


@pytest.mark.slow
def test_long_movie_statistics_and_recovery(tmp_path_factory):
    path, truth = _movie(tmp_path_factory, 512, 1000, 60, 10.0, seed=7)
    tracks = _tracked(path)
    score = trajectory_recovery(tracks, truth, (512, 512), margin_px=MARGIN_PX)
    assert score["fraction"] >= 0.95, score
    sub = truth.loc[truth["frame"] % 10 == 0]
    minmass = tracks.attrs["params"]["detection"]["minmass"]
    found = locate_frames(
        path, diameter=7, minmass=minmass, frames=range(0, 1000, 10), progress=False
    )
    ours = detection_score(found, sub, (512, 512), margin_px=MARGIN_PX)
    assert ours.recall >= 0.99 and ours.precision >= 0.99 and ours.rms_error_px <= 0.1, ours
    _compare_statistics(truth, tracks, 1000)
    assert isinstance(tracks, pd.DataFrame)

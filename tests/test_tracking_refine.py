"""Optional sub-pixel refinement (tracking.refine): blurred-disc fit after trackpy's centroid."""

import math

import numpy as np
import pandas as pd
import pytest
from rollers.tracking import locate
from rollers.tracking.evaluate import disc_localization_bound
from rollers.tracking.refine import refine_disc
from scipy.special import erfc

from rollers.core import InputError


def _disc_image(centres, *, radius=2.09, edge=0.6, peak=200.0, background=100.0, size=48):
    """Blurred discs (the image of uniformly fluorescent spheres) on a flat background."""
    rows, cols = np.mgrid[0:size, 0:size]
    image = np.full((size, size), background)
    for x, y in centres:
        r = np.hypot(cols - x, rows - y)
        image += peak * 0.5 * erfc((r - radius) / (math.sqrt(2) * edge))
    return image


def test_noise_free_disc_fit_is_exact_where_the_centroid_is_biased():
    rng = np.random.default_rng(3)
    centres = [
        (10 + 12 * i + rng.random(), 10 + 12 * j + rng.random()) for i in range(3) for j in range(3)
    ]
    image = _disc_image(centres)
    found = locate(image, 7, minmass=100)
    fitted = refine_disc(image, found, 7)
    truth = np.array(centres)

    def error(features):
        xy = features[["x", "y"]].to_numpy()
        nearest = np.argmin(np.hypot(*(xy[:, None, :] - truth[None]).transpose(2, 0, 1)), axis=1)
        return np.abs(xy - truth[nearest]).max()

    assert len(found) == 9
    assert error(fitted) < 1e-4 < error(found)


def test_locate_refine_option_keeps_columns_and_the_default_is_trackpys():
    image = _disc_image([(20.3, 24.7)]) + np.random.default_rng(1).normal(0, 5, (48, 48))
    plain = locate(image, 7, minmass=100)
    refined = locate(image, 7, minmass=100, refine="disc")
    assert list(refined.columns) == list(plain.columns)
    pd.testing.assert_frame_equal(plain.drop(columns=["x", "y"]), refined.drop(columns=["x", "y"]))
    assert np.hypot(refined.x[0] - 20.3, refined.y[0] - 24.7) < 0.2
    with pytest.raises(InputError, match="refine"):
        locate(image, 7, refine="gauss")


def test_features_at_the_border_keep_the_centroid():
    image = _disc_image([(2.0, 20.0)])
    features = pd.DataFrame({"x": [2.2], "y": [20.1], "frame": [0]})
    out = refine_disc(image, features, 7)
    assert out.x[0] == 2.2 and out.y[0] == 20.1
    assert refine_disc(image, features.iloc[:0], 7).empty


def test_disc_fit_reaches_the_cramer_rao_bound_on_isolated_discs():
    # 576 discs at random sub-pixel phases, 12 px apart, SNR 10 as render_movie defines it
    # (peak / sqrt(background + read noise^2)), Poisson shot noise plus Gaussian read noise.
    rng = np.random.default_rng(11)
    background, read_noise, snr = 100.0, 5.0, 10.0
    peak = snr * math.sqrt(background + read_noise**2)
    grid = [(12.0 * i + 10, 12.0 * j + 10) for i in range(12) for j in range(12)]
    errors = []
    for _ in range(4):
        centres = np.array(grid) + rng.random((len(grid), 2))
        expected = _disc_image(centres, peak=peak, background=background, size=156)
        image = rng.poisson(expected) + rng.normal(0.0, read_noise, expected.shape)
        found = refine_disc(image, locate(image, 7, minmass=100), 7)
        xy = found[["x", "y"]].to_numpy()
        distance = np.hypot(*(xy[:, None, :] - centres[None]).transpose(2, 0, 1))
        nearest = distance.argmin(axis=1)
        assert len(found) == len(grid) and len(set(nearest)) == len(grid)
        errors.append(xy - centres[nearest])
    rms = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    bound = disc_localization_bound(snr, brightness_spread=0.0)
    # Efficient within sampling (576 x 4 coordinates: ~1.5% on the RMS): 0.0677 px here
    # (0.0667 px without the slope test, whose 5% false alarms cost ~1%). The bound frees
    # R and s; fixing them, as refine_disc does, moves it by < 0.1% (they are even in x).
    assert 0.95 * bound <= rms <= 1.08 * bound, (rms, bound)


def test_background_slope_removes_most_of_the_pull_of_a_post_edge():
    # Rollers touching the hard core of a faint post (render_movie's: radius 8.7 px, edge
    # blur 1 px, 10% of the roller peak), its centre 10.8 px to their left: the post's
    # edge is 2.1 px from the roller centre, under the roller's own edge. SNR 10 as above.
    rng = np.random.default_rng(5)
    background, read_noise, snr = 100.0, 5.0, 10.0
    peak = snr * math.sqrt(background + read_noise**2)
    rollers = np.array([(28.0 + 26 * i, 12.0 + 14 * j) for i in range(5) for j in range(10)])
    bias = {}
    for name, options in (("slope test", {}), ("no slope", {"slope_test": None})):
        errors = []
        for _ in range(4):
            centres = rollers + rng.random(rollers.shape)
            expected = _disc_image(centres, peak=peak, background=background, size=150)
            posts = centres - [10.8, 0.0]
            expected += _disc_image(
                posts, radius=8.7, edge=1.0, peak=0.1 * peak, background=0.0, size=150
            )
            image = rng.poisson(expected) + rng.normal(0.0, read_noise, expected.shape)
            found = locate(image, 7, minmass=100)
            xy = refine_disc(image, found, 7, **options)[["x", "y"]].to_numpy()
            distance = np.hypot(*(xy[:, None, :] - centres[None]).transpose(2, 0, 1))
            near = distance.min(axis=1) < 1.0
            errors.append(xy[near] - centres[distance[near].argmin(axis=1)])
        errors = np.concatenate(errors)
        assert len(errors) >= 190
        bias[name] = errors.mean(axis=0)
    # Pulled towards the post (-x) by 0.057 px without the slope, 0.024 px with it (the
    # plane follows the curved, blurred edge only in part; +-0.005 px of sampling each).
    assert bias["no slope"][0] < -0.04, bias
    assert abs(bias["slope test"][0]) <= 0.5 * abs(bias["no slope"][0]), bias
    assert abs(bias["slope test"][1]) < 0.015, bias


def test_refine_disc_options_are_checked():
    image = _disc_image([(20.3, 24.7)])
    features = locate(image, 7, minmass=100)
    with pytest.raises(InputError, match="shape"):
        refine_disc(image, features, 7, shape="round")
    with pytest.raises(InputError, match="gain_adu_per_e"):
        refine_disc(image, features, 7, gain_adu_per_e=-1.0)
    for options in ({"shape": "free"}, {"weighted": False}, {"slope_test": None}):
        out = refine_disc(image, features, 7, **options)
        assert np.hypot(out.x[0] - 20.3, out.y[0] - 24.7) < 1e-4, options

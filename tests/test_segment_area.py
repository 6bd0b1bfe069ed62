"""The covered fraction's level and blur correction (``rollers.lattice.segmentation.area``)
on pictures with a known union: a convolution fills the corners where posts overlap, a
distance-drawn edge does not; the estimator must tell them apart on the true discs, on
discs with centre errors, and on the discs that ``segment_posts`` fits."""

import dataclasses
import math

import independent_posts as ip
import numpy as np
import pytest
from rollers.lattice.segmentation import segment_posts
from rollers.lattice.segmentation.area import (
    measured_edge_level,
    noise_crossing_bias,
    threshold_bias,
)
from rollers.simulate.post_image import poisson_post_picture
from scipy import ndimage

RADIUS, SIGMA, SIZE, FINE = 8.0, 1.2, 256, 4


def _poisson(rho_pi_b2: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    margin = 2 * RADIUS
    side = SIZE + 2 * margin
    n = rng.poisson(rho_pi_b2 * side**2 / (math.pi * RADIUS**2))
    return rng.uniform(-margin, SIZE + margin, size=(n, 2))


def _fine_distance(centres: np.ndarray) -> np.ndarray:
    """Distance (px) of every fine sample to the nearest centre, on a FINE x FINE grid."""
    from scipy.spatial import cKDTree

    axis = (np.arange(SIZE * FINE) + 0.5) / FINE - 0.5
    xx, yy = np.meshgrid(axis, axis)
    nearest, _ = cKDTree(centres).query(np.column_stack([xx.ravel(), yy.ravel()]))
    return nearest.reshape(xx.shape)


def _pixels(fine: np.ndarray) -> np.ndarray:
    return fine.reshape(SIZE, FINE, SIZE, FINE).mean(axis=(1, 3))


def _convolved(nearest: np.ndarray) -> np.ndarray:
    union = (nearest < RADIUS).astype(float)
    return _pixels(ndimage.gaussian_filter(union, SIGMA * FINE, mode="nearest"))


def _isolated_profile() -> tuple[np.ndarray, np.ndarray]:
    """Radial profile of one disc blurred on the fine grid: value against distance (px)."""
    half = int(RADIUS + 5 * SIGMA) * FINE
    axis = (np.arange(-half, half + 1)) / FINE
    distance = np.hypot(*np.meshgrid(axis, axis))
    one = ndimage.gaussian_filter((distance < RADIUS).astype(float), SIGMA * FINE)
    return axis[half:], one[half, half:]


def _distance_drawn(nearest: np.ndarray) -> np.ndarray:
    # every pixel shows the isolated post's profile at its distance to the nearest post:
    # the same edge on an isolated post, nothing filled where posts overlap
    distances, values = _isolated_profile()
    return _pixels(np.interp(nearest, distances, values))


def _level() -> float:
    distances, values = _isolated_profile()
    return float(np.interp(RADIUS, distances, values))


@pytest.mark.parametrize("rho_pi_b2", [0.75, 1.1])
def test_convolved_picture_is_corrected_to_its_union(rho_pi_b2):
    centres = _poisson(rho_pi_b2, seed=11)
    nearest = _fine_distance(centres)
    picture = _convolved(nearest)
    union = float(np.mean(nearest < RADIUS))
    level = _level()
    bias, fraction = threshold_bias(picture, centres, RADIUS, SIGMA, None, level)
    thresholded = float(np.mean(picture > level))
    assert fraction > 0.9
    # the threshold's own excess is a few 1e-3; the corrected fraction within 1e-3
    assert thresholded - union > 3e-3
    assert abs(thresholded - bias - union) < 1e-3


@pytest.mark.parametrize("rho_pi_b2", [0.75, 1.1])
def test_distance_drawn_picture_is_left_alone(rho_pi_b2):
    centres = _poisson(rho_pi_b2, seed=12)
    nearest = _fine_distance(centres)
    picture = _distance_drawn(nearest)
    bias, fraction = threshold_bias(picture, centres, RADIUS, SIGMA, None, _level())
    assert fraction < 0.2
    assert abs(bias) < 1e-3


def test_too_few_posts_give_no_correction():
    picture = np.zeros((64, 64))
    bias, fraction = threshold_bias(picture, np.array([[30.0, 30.0]]), RADIUS, SIGMA, None, 0.5)
    assert bias == 0.0 and math.isnan(fraction)


@pytest.mark.parametrize("kind", ["convolved", "distance-drawn"])
def test_measured_level_is_free_of_centre_errors(kind):
    # centre errors of 0.3 px (the fitted discs' RMS at rho pi b^2 = 1.1) move the
    # picture's value at distance R from them to first order on arcs; the level must not
    centres = _poisson(1.1, seed=13)
    nearest = _fine_distance(centres)
    picture = _convolved(nearest) if kind == "convolved" else _distance_drawn(nearest)
    exact, _ = measured_edge_level(picture, centres, RADIUS, SIGMA)
    shifted = centres + np.random.default_rng(14).normal(0.0, 0.3, centres.shape)
    level, n_pixels = measured_edge_level(picture, shifted, RADIUS, SIGMA)
    assert n_pixels > 1000
    assert abs(level - exact) < 2e-3
    if kind == "distance-drawn":  # drawn from a profile: its value at R is known
        assert abs(exact - _level()) < 2e-3


def test_measured_level_needs_pixels():
    picture = np.zeros((64, 64))
    level, n_pixels = measured_edge_level(picture, np.array([[30.0, 30.0]]), RADIUS, SIGMA)
    assert math.isnan(level) and n_pixels == 0


def _fitted(kind: str, seed: int):
    """A 320^2 picture at rho pi b^2 = 1.1, its true union, and what segment_posts found."""
    if kind == "convolved":  # our renderer: a Gaussian PSF
        picture = poisson_post_picture(1.1, 320, seed=seed)
        result = segment_posts(picture.image, 1.15, 10.0, progress=False)
        return picture.covered_fraction, result
    truth = ip.render("gaussian-blur", 1.1, 320, seed)  # edge drawn from the distance
    return truth.covered_fraction, segment_posts(truth.image, ip.PIXEL_UM, ip.B_UM, progress=False)


@pytest.mark.parametrize(("kind", "seed"), [("convolved", 41), ("distance-drawn", 41)])
def test_fitted_discs_give_the_union(kind, seed):
    """On the discs segment_posts fits (centre RMS ~0.5 px for posts with a neighbour),
    f stays near 1 on a convolved picture and near 0 on a distance-drawn one (the first
    estimator gave 0.65-0.74 there), and the area estimate is within 1 % of the union."""
    union, result = _fitted(kind, seed)
    fraction = result.info["convolved_fraction"]
    if kind == "convolved":
        assert fraction > 0.8
    else:
        assert fraction < 0.4
    assert result.rho_pi_b2_covered == pytest.approx(-math.log1p(-union), rel=0.01)


# The before/after table (docs/segmentation_robustness.md): our renderer (a convolution)
# and the independent renderer's appearances at the robustness grid's seeds; "before" is
# the first estimator (46d3bd6: the model's level, f by the plain regression) recomputed
# from the same segmentation (info: edge_level_model, convolved_fraction_unfreed).
APPEARANCES = ("gaussian-blur", "erf-wide", "two-blur-rim", "domed")
APPEARANCES += ("fluorescence-rim-halo-dome", "defocus")
OURS = [(rho, size, seed) for rho in (0.45, 0.75, 1.1) for size, seed in ((512, 1), (512, 2))]
OURS += [(rho, 1024, 3) for rho in (0.45, 0.75, 1.1)]
# cases short of the 1 % target at rho pi b^2 = 1.1, kept as strict xfails: erf-wide 1.1
# was (-1.01 %, 2026-12-17) until session 7 (-0.9 % on 0707b30, a fresh install, after
# the fast rounds' stop of 5992ae0), and is again since the profile's edge bins borrow
# pixels (6f0fe1b: -1.03 %, within the 2 %; posts of R = 5 px lost their splits)
AREA_SHORT: dict[tuple[str, float], str] = {
    ("erf-wide", 1.1): "area -1.03 % vs the true union (1 % asked here, 2 % by the issue)",
}


def _table_cases():
    from test_segment_robustness import GRID_APPEARANCES, GRID_DENSITIES

    cases = [pytest.param("our renderer", *case, marks=pytest.mark.slow) for case in OURS]
    for rho in (0.75, 1.1):
        for name in APPEARANCES:
            seed = 1000 + 10 * GRID_APPEARANCES.index(name) + GRID_DENSITIES.index(rho)
            marks = [pytest.mark.slow]
            if (name, rho) in AREA_SHORT:
                marks.append(pytest.mark.xfail(strict=True, reason=AREA_SHORT[name, rho]))
            cases.append(pytest.param(name, rho, 512, seed, marks=marks))
    return cases


@pytest.mark.parametrize(("kind", "rho_pi_b2", "size", "seed"), _table_cases())
def test_area_table(kind, rho_pi_b2, size, seed):
    if kind == "our renderer":
        picture = poisson_post_picture(rho_pi_b2, size, seed=seed)
        result = segment_posts(picture.image, 1.15, 10.0, progress=False)
        union, radius = picture.covered_fraction, picture.radius_px
        rho_count = float(picture.inside.sum()) / size**2 * math.pi * radius**2
    else:
        truth = ip.render(kind, rho_pi_b2, size, seed)
        result = segment_posts(truth.image, ip.PIXEL_UM, ip.B_UM, progress=False)
        union, rho_count = truth.covered_fraction, truth.rho_pi_b2_true
    info = result.info
    unfreed = info["convolved_fraction_unfreed"]
    first = float(np.mean(result.coverage > info["edge_level_model"]))
    first -= (0.0 if math.isnan(unfreed) else unfreed) * info["covered_blur_excess"]
    before, after = -math.log1p(-first), result.rho_pi_b2_covered
    truth_union = -math.log1p(-union)
    print(
        f"\n| {kind} | {rho_pi_b2} | {seed} | {size}^2 | {unfreed:.2f} -> "
        f"{info['convolved_fraction']:.2f} | {100 * (before / truth_union - 1):+.1f} -> "
        f"{100 * (after / truth_union - 1):+.1f} % | {100 * (before / rho_count - 1):+.1f} -> "
        f"{100 * (after / rho_count - 1):+.1f} % |"
    )
    if rho_pi_b2 == 1.1:
        assert after == pytest.approx(truth_union, rel=0.01)


def test_noise_crossing_bias_is_the_expected_excess():
    """Free pixels at 0, posts at 1, noise of 0.2 on the free and 0.25 on the posts: the
    excess is Phi(-0.5 / 0.2) (1 - c) - Phi(-0.5 / 0.25) c, and what the picture shows."""
    model = np.zeros((256, 256))
    model[:64, :128] = 1.0  # covered fraction c = 1/8
    rng = np.random.default_rng(5)
    noise = np.where(model > 0.5, 0.25, 0.2) * rng.standard_normal(model.shape)
    picture = model + noise
    c = 0.125
    expected = (
        0.5 * math.erfc(2.5 / math.sqrt(2)) * (1 - c) - 0.5 * math.erfc(2.0 / math.sqrt(2)) * c
    )
    measured = noise_crossing_bias(picture, model, 0.5)
    assert measured == pytest.approx(expected, abs=5e-4)
    shown = np.mean(picture > 0.5) - np.mean(model > 0.5)
    assert measured == pytest.approx(shown, abs=1.5e-3)  # 3 binomial sigmas of 65536 pixels
    assert noise_crossing_bias(model, model, 0.5) == 0.0  # no noise, no excess


@pytest.mark.parametrize("kind", ["gaussian-blur", "halo"])
def test_noisy_sparse_picture_gives_the_union(kind):
    """A post step of 5 noise sigmas at rho pi b^2 = 0.1: without the noise term the area
    estimate was +6.6 to +9.9 % on these pictures (seeds 41, 42; the noise term ~0.007)."""
    appearance = dataclasses.replace(ip.APPEARANCES[kind], snr=5.0)
    truth = ip.render(appearance, 0.1, 384, seed=41)
    result = segment_posts(truth.image, ip.PIXEL_UM, ip.B_UM, progress=False)
    union = -math.log1p(-truth.covered_fraction)
    assert result.info["covered_noise_bias"] > 0.004
    assert result.rho_pi_b2_covered == pytest.approx(union, rel=0.02)

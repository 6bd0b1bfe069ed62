"""The exact picture model of the last segmentation rounds (lattice.segmentation.exact_model)."""

import math

import numpy as np
import pytest
from rollers.lattice.segmentation import exact_model as exact
from rollers.lattice.segmentation import exact_stage, segment_posts
from rollers.lattice.segmentation.evaluate import match_posts as match
from rollers.lattice.segmentation.exact_stage import ExactRules
from rollers.simulate.post_image import disc_union_coverage, render_post_image
from scipy import ndimage
from scipy.spatial import cKDTree

from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM

R_PX = B_UM / PIXEL_UM


def test_stamped_and_cell_list_renderings_agree():
    centres = np.random.default_rng(0).uniform(-5, 65, (30, 2))
    by_cells = exact.area_map(centres, R_PX, 60, 70, 3.0, 2.0)
    stamped = exact.stamp_area(centres, R_PX, 60, 70, 3.0, 2.0)[0]
    np.testing.assert_allclose(stamped, by_cells, atol=1e-12)


def _plain_delta(centres, which, values, step, height, width, x0, y0, start=None):
    """profile.py's nearest-disc distance and Delta maps as plain loops over ``array[i, j]``
    (the kernels' arithmetic before they ran on row views), from ``start`` if given."""
    from rollers.lattice.segmentation.fast_kernels import _norm

    if start is None:
        distance = np.full((height, width), np.inf)
        nearest = np.full((height, width), -1, dtype=np.int64)
    else:
        distance, nearest = start[0].copy(), start[1].copy()
    reach = step * (len(values) - 1)
    for k in which:
        cx, cy = centres[k, 0] - x0, centres[k, 1] - y0
        for i in range(max(0, math.floor(cy - reach)), min(height - 1, math.ceil(cy + reach)) + 1):
            for j in range(
                max(0, math.floor(cx - reach)), min(width - 1, math.ceil(cx + reach)) + 1
            ):
                d = _norm(j - cx, i - cy)
                if d < distance[i, j]:
                    distance[i, j], nearest[i, j] = d, k
    held = (distance.copy(), nearest.copy())
    out, slope = np.zeros((height, width)), np.zeros((height, width))
    for i, j in zip(*np.nonzero(nearest >= 0), strict=True):
        b = int(distance[i, j] / step)
        if b >= len(values) - 1:
            nearest[i, j] = -1
            continue
        fraction = distance[i, j] / step - b
        out[i, j] = values[b] + fraction * (values[b + 1] - values[b])
        slope[i, j] = (values[b + 1] - values[b]) / step
    return held, (out, nearest, slope)


def test_profile_term_kernels_equal_plain_loops_to_the_last_bit():
    """profile.py's compiled Delta kernels (row views, for the exact stage's speed), and the
    exact stage's use of them, against the plain loops they replaced."""
    from rollers.lattice.segmentation import profile as P

    rng = np.random.default_rng(5)
    centres = rng.uniform(-8, 70, (25, 2))
    centres[3] = centres[2] + 0.5  # near-ties of the nearest disc
    values, step = rng.normal(0, 0.05, 30), 0.5
    held, moving = np.arange(0, 25, 2), np.arange(1, 25, 2)
    for x0, y0 in ((0.0, 0.0), (-3.0, 5.0)):
        _, whole = _plain_delta(centres, range(25), values, step, 60, 70, x0, y0)
        ours_map = P.delta_map(centres, values, step, 60, 70, x0, y0)
        for ours, plain in zip(ours_map, whole, strict=True):
            assert np.array_equal(ours, plain)
        fixed, _ = _plain_delta(centres, held, values, step, 60, 70, x0, y0)
        distance, nearest = P.nearest_fixed(centres, held, values, step, 60, 70, x0, y0)
        assert np.array_equal(distance, fixed[0]) and np.array_equal(nearest, fixed[1])
        _, onto = _plain_delta(centres, moving, values, step, 60, 70, x0, y0, start=fixed)
        term = exact._profile_term(centres, moving, values, step, distance, nearest, 60, 70, x0, y0)
        for ours, plain in zip(term, onto, strict=True):
            assert np.array_equal(ours, plain)


@pytest.mark.parametrize("separation", [0.0, 0.3, 1.0, 1.8])
def test_model_is_the_blurred_area_coverage_of_the_union(separation):
    # the renderer's picture (exact area coverage, Gaussian PSF): the fast product model
    # misfits close pairs by hundreds of noise variances, this one by a fraction of one
    centres = np.array([[40.3, 40.2], [40.3 + separation * R_PX, 40.2]])
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (80, 100)), 1.0)
    model = exact.picture_model(centres, R_PX, 1.0, (80, 100))
    noise_variance = (1 / 20) ** 2  # SNR 20
    assert np.sum((truth - model) ** 2) < 0.5 * noise_variance


def test_fast_product_model_misfits_close_pairs():
    """Why the exact stage exists: blurring each disc before the union is exact for
    crossing edges and wrong for parallel ones (posts 0.3 b apart: > 300 noise variances)."""
    from rollers.lattice.segmentation import fast_kernels as model

    centres = np.array([[40.3, 40.2], [40.3 + 0.3 * R_PX, 40.2]])
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (80, 100)), 1.0)
    product = 1.0 - np.exp(model.log_free_map(centres, np.ones(2, bool), R_PX, 1.04, 80, 100))
    assert np.sum((truth - product) ** 2) > 300 * (1 / 20) ** 2


def test_psf_width_is_recovered():
    centres = np.random.default_rng(1).uniform(0, 120, (25, 2))
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (120, 120)), 1.3)
    assert exact.fit_psf_sigma(truth, centres, R_PX) == pytest.approx(1.3, abs=0.02)


def test_radius_is_recovered_from_a_biased_start():
    centres = np.random.default_rng(2).uniform(0, 150, (40, 2))
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (150, 150)), 1.0)
    picture = truth + np.random.default_rng(3).normal(0, 1 / 20, truth.shape)
    fitted = exact.fit_radius(picture, centres, 0.97 * R_PX, 1.0)
    assert fitted == pytest.approx(R_PX, rel=0.002)


def test_refit_brings_displaced_discs_back():
    centres = np.array([[30.0, 30.0], [36.0, 31.0], [28.0, 39.5]])
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (70, 70)), 1.0)
    start = centres + np.array([[0.8, -0.5], [-0.6, 0.7], [0.4, 0.4]])
    crop = exact.Crop(truth, start, cKDTree(start), start, R_PX, 1.0)
    moved = crop.centres.copy()
    before = crop.misfit(moved)
    after = crop.refit(moved, np.arange(len(moved)), iterations=20)
    assert after < 1e-3 * before
    order = crop.members
    np.testing.assert_allclose(moved, centres[order], atol=0.02)


def test_refits_that_share_the_held_discs_equal_fresh_ones_to_the_last_bit():
    """A Crop keeps the held discs' buffers for its next refit holding the same discs
    (a refit unstamps what it stamped): the refits then equal refits on buffers made afresh."""
    from rollers.lattice.segmentation.profile import Profile

    rng = np.random.default_rng(3)
    centres = np.array([[40.0, 40.0], [47.0, 43.0], [33.0, 49.0], [52.0, 30.0], [30.0, 28.0]])
    profile = Profile(rng.normal(0.0, 0.03, 50), 0.3, 5, np.zeros(50))
    picture = exact.picture_model(centres, R_PX, 1.0, (90, 90), profile=profile)
    picture = picture + rng.normal(0.0, 0.05, picture.shape)
    crop = exact.Crop(picture, centres, cKDTree(centres), centres[:2], R_PX, 1.0, profile)
    movable = np.array([int(np.flatnonzero(crop.members == k)[0]) for k in (0, 1)])
    for shift in (0.0, 0.6, -0.4):  # the second and third refits reuse the buffers
        start = crop.centres.copy()
        start[movable] += shift
        ours, fresh = start.copy(), start.copy()
        cost = crop.refit(ours, movable)
        args = (crop._kernel, crop._values, crop._step, float(crop.j0), float(crop.i0))
        height, width = crop._data.shape
        held = exact.held_buffers(
            fresh, movable, R_PX, crop._values, crop._step, height, width, *args[3:]
        )
        expected = exact.refit_held(
            held, crop._data, fresh, movable, R_PX, 1.0, *args, crop._pad, crop._initial_band, 5
        )
        assert cost == expected and np.array_equal(ours, fresh)


def test_close_pairs_beside_a_third_post_are_resolved():
    # pairs 0.2-0.35 b apart, each touching a third post (a regression test: the fast
    # model's rounds resolve these isolated groups too; the exact stage must keep them)
    rng = np.random.default_rng(4)
    centres = []
    for k in range(12):
        middle = np.array([30.0 + 45.0 * (k % 4), 30.0 + 45.0 * (k // 4)])
        angle = rng.uniform(0, np.pi)
        axis = np.array([np.cos(angle), np.sin(angle)])
        half = (0.2 + 0.05 * (k % 4)) * R_PX / 2
        third = middle + 1.3 * R_PX * np.array([-axis[1], axis[0]])
        centres += [middle - half * axis, middle + half * axis, third]
    centres_um = np.array(centres) * PIXEL_UM
    picture = render_post_image(centres_um, (160, 190), PIXEL_UM, radius_um=B_UM, seed=9)
    result = segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    pairs = match(picture.centers_px, result.centers_px, 0.5 * R_PX)
    assert len(pairs) >= 0.97 * len(picture.centers_px)
    assert len(result.centers_px) <= len(picture.centers_px) + 1


def test_residual_structure_is_a_noise_z_score_that_flags_a_buried_post():
    noise = 1 / 20
    rng = np.random.default_rng(6)
    grid = np.stack(np.meshgrid(np.arange(20, 400, 38.0), np.arange(20, 400, 38.0)), -1)
    centres = grid.reshape(-1, 2)
    z_noise = exact_stage.residual_structure(
        rng.normal(0, noise, (420, 420)), centres, R_PX, noise**2
    )
    assert abs(z_noise.mean()) < 0.3
    assert 0.8 < z_noise.std() < 1.2
    # a post almost wholly under three others (its sliver is worth ~46 noise variances),
    # left out of the model: the discs around it are flagged; with it, none is
    posts = np.array([[40.0, 40.0], [52.0, 41.0], [45.0, 50.0], [47.3, 45.3]])
    truth = ndimage.gaussian_filter(disc_union_coverage(posts, R_PX, (90, 90)), 1.0)
    picture = truth + rng.normal(0, noise, truth.shape)
    sliver = truth - exact.picture_model(posts[:3], R_PX, 1.0, truth.shape)
    assert np.sum(sliver**2) / noise**2 == pytest.approx(46, abs=3)
    without = picture - exact.picture_model(posts[:3], R_PX, 1.0, truth.shape)
    assert exact_stage.residual_structure(without, posts[:3], R_PX, noise**2).max() > 2.0
    with_it = picture - exact.picture_model(posts, R_PX, 1.0, truth.shape)
    assert exact_stage.residual_structure(with_it, posts, R_PX, noise**2).max() < 2.0


def test_disc_sums_equal_the_convolution_with_a_zero_border():
    rng = np.random.default_rng(5)
    values = rng.normal(size=(60, 80))
    centres = np.array([[0.2, 0.4], [40.6, 30.4], [79.0, 59.7], [3.5, 57.2], [-2.0, 70.0]])
    reach = R_PX + 2.0
    half = math.ceil(reach)
    offsets = np.arange(-half, half + 1)
    kernel = (np.hypot(*np.meshgrid(offsets, offsets)) <= reach).astype(float)
    summed = ndimage.convolve(values, kernel, mode="constant", cval=0.0)
    rows = np.clip(np.round(centres[:, 1]).astype(int), 0, 59)
    cols = np.clip(np.round(centres[:, 0]).astype(int), 0, 79)
    direct = exact_stage._disc_sums(values, centres, reach)
    np.testing.assert_allclose(direct, summed[rows, cols], rtol=0, atol=1e-10)


@pytest.mark.parametrize("rows, cols", [((30, 64), (40, 70)), ((0, 20), (90, 120))])
def test_addition_gain_on_a_window_equals_the_whole_pictures(rows, cols):
    rng = np.random.default_rng(6)
    coverage = rng.random((100, 120))
    model = np.clip(coverage + rng.normal(0.0, 0.1, coverage.shape), 0.0, 1.0)
    whole = exact_stage._addition_gain(coverage, model, R_PX, 1.0)
    window = exact_stage._addition_gain_window(coverage, model, R_PX, 1.0, None, rows, cols)
    np.testing.assert_allclose(window, whole[slice(*rows), slice(*cols)], rtol=0, atol=1e-12)


def test_a_post_half_under_a_fitted_disc_is_found_by_the_far_partner():
    # post B 0.68 b from post A and under two more; the discs fitted without B: A's
    # symmetric split trials (0.25 R each way) do not reach B, a partner 0.7 R away does
    noise = 1 / 40
    a = np.array([44.6, 45.5])
    b = a + 0.68 * R_PX * np.array([np.cos(4.69), np.sin(4.69)])
    others = np.array([[49.0, 32.1], [48.2, 31.7]])
    truth = disc_union_coverage(np.vstack([a, b, others]), R_PX, (90, 90))
    truth = ndimage.gaussian_filter(truth, 1.0)
    far = ExactRules().far_partner_step
    kept = {0.0: 0, far: 0}
    for seed in range(10):
        picture = truth + np.random.default_rng(seed).normal(0, noise, truth.shape)
        start = np.vstack([a, others])
        crop = exact.Crop(picture, start, cKDTree(start), start, R_PX, 1.0)
        fitted = crop.centres.copy()
        crop.refit(fitted, np.arange(len(fitted)), iterations=20)
        discs = np.empty_like(start)
        discs[crop.members] = fitted
        tree = cKDTree(discs)
        for far_step in kept:
            accept = 20 * noise**2
            rules = ExactRules(min_pair_separation=0.05, far_partner_step=far_step)
            pair = exact_stage._try_split(
                picture, discs, tree, 0, [1, 2], R_PX, 1.0, accept, 3, rules
            )
            if pair is not None and pair[0] > accept:
                kept[far_step] += int(np.hypot(*(pair[1] - b).T).min() < 0.2 * R_PX)
    # the symmetric trials alone rarely reach it (0 of 10 before the deep interior of the
    # union stopped voting, 1 of 10 since); the far partner does
    assert kept[far] >= 7
    assert kept[far] >= kept[0.0] + 5


def test_a_missing_disc_mostly_under_others_is_added_back():
    # a post with a quarter of its area exposed, left out of the discs: the exact
    # model's gain map proposes it and the 30-variance rule keeps it; with every disc
    # present nothing is added
    centres = np.array([[40.0, 40.0], [52.0, 41.0], [45.0, 50.0], [46.0, 36.0]])
    rng = np.random.default_rng(5)
    noise = 1 / 20
    truth = ndimage.gaussian_filter(disc_union_coverage(centres, R_PX, (90, 90)), 1.0)
    picture = truth + rng.normal(0, noise, truth.shape)
    touched = np.zeros(3, bool)
    rules = ExactRules(add_chi2=4.0, split_chi2=30.0)
    kept, added = exact_stage._try_additions(
        picture, centres[:3].copy(), touched, R_PX, 1.0, noise**2, rules, None
    )
    assert len(added) == 1
    assert np.hypot(*(added[0] - centres[3])) < 0.1 * R_PX
    assert np.abs(kept - centres[:3]).max() < 0.1 * R_PX
    _, none_added = exact_stage._try_additions(
        picture, centres.copy(), np.zeros(4, bool), R_PX, 1.0, noise**2, rules, None
    )
    assert none_added == []


def test_progress_bar_is_shown_only_when_asked(capsys):
    from rollers.simulate.post_image import poisson_post_picture as post_picture

    picture = post_picture(0.3, 96, seed=3)
    segment_posts(picture.image, PIXEL_UM, B_UM, progress=True)
    assert "segment posts" in capsys.readouterr().err
    segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    assert "segment posts" not in capsys.readouterr().err


def _nearly_coincident_pairs(seed: int):
    rng = np.random.default_rng(seed)
    centres = []
    for k in range(12):
        middle = np.array([30.0 + 45.0 * (k % 4), 30.0 + 45.0 * (k // 4)])
        angle = rng.uniform(0, np.pi)
        half = (0.06 + 0.01 * (k % 4)) * R_PX / 2
        centres += [middle - half * np.array([np.cos(angle), np.sin(angle)])]
        centres += [middle + half * np.array([np.cos(angle), np.sin(angle)])]
    centres_um = np.array(centres) * PIXEL_UM
    return render_post_image(centres_um, (160, 190), PIXEL_UM, radius_um=B_UM, seed=seed)


def test_nearly_coincident_pairs_are_split_when_the_radius_is_known():
    # posts 0.06-0.09 b apart (their union is 0.5-0.8 px longer than one post): with b
    # given, the exact model keeps both (pairs down to 0.05 b); both must be found
    picture = _nearly_coincident_pairs(seed=12)
    result = segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    pairs = match(picture.centers_px, result.centers_px, 0.5 * R_PX)
    assert len(pairs) >= 22  # of 24
    assert len(result.centers_px) <= 25


@pytest.mark.parametrize(("name", "most_rms"), [("gaussian-blur", 0.45), ("erf-wide", 1.0)])
def test_exact_refit_places_overlapping_discs_better_than_the_fast_model(name, most_rms):
    # posts drawn by the independent renderer at rho pi b^2 = 1.1, fitted by the fast model
    # from their true centres: its placement of overlapping discs is off (0.65 / 1.13 px RMS
    # on the posts showing > 10 % of their edge), the exact model's sweep moves them back
    # (0.36 / 0.95 px) and lowers the exact misfit
    import independent_posts as ip
    from rollers.lattice.segmentation.fast_fit import refine
    from rollers.lattice.segmentation.flatten import flatten_illumination

    truth = ip.render(name, 1.1, 192, seed=7301)
    coverage, _, noise = flatten_illumination(truth.image, truth.radius_px, "auto", 3)
    true_centres, radius = truth.centers_px, truth.radius_px
    fast = refine(coverage, true_centres.copy(), radius, 1.0, False, None)[0]
    sigma = exact.fit_psf_sigma(coverage, fast, radius)
    placed, largest = exact_stage.exact_refit(coverage, fast, radius, sigma)
    assert largest == pytest.approx(np.abs(placed - fast).max())
    shown = ip._interior(true_centres, radius, coverage.shape)
    shown &= ip.visible_edge(true_centres, radius) > 0.1

    def rms(centres):
        return math.sqrt(np.mean(np.sum((centres - true_centres)[shown] ** 2, axis=1)))

    def misfit(centres):
        model = exact.picture_model(centres, radius, sigma, coverage.shape)
        return np.sum((coverage - model) ** 2) / noise**2

    assert rms(placed) < min(most_rms, 0.9 * rms(fast))
    assert misfit(placed) < misfit(fast) - 1000.0

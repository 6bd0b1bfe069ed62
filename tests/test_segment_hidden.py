"""The count correction for posts no picture shows (lattice.segmentation.hidden)."""

import math

import numpy as np
import pytest
from rollers.lattice.segmentation import segment_posts
from rollers.lattice.segmentation.hidden import (
    COUNT_VISIBLE_EDGE,
    MIN_VISIBLE_EDGE,
    TABLE_FRAME,
    TABLE_HIDDEN,
    TABLE_RHO_PI_B2,
    corrected_rho_pi_b2,
    frame_hidden,
    frame_hidden_monte_carlo,
    frame_ratio,
    hidden_fraction,
    hidden_fraction_monte_carlo,
    visible_edge_fractions,
)
from rollers.simulate.post_image import poisson_post_picture as post_picture
from scipy.spatial import cKDTree

from rollers.core.reference import PIXEL_SIZE_UM as PIXEL_UM
from rollers.core.reference import POST_RADIUS_UM as B_UM


def test_visible_edge_of_a_pair_is_the_exposed_arc():
    # a neighbour at distance d hides the arc within acos(d / 2R) of its direction
    for distance in (0.3, 1.0, 1.7):
        visible = visible_edge_fractions(np.array([[0.0, 0.0], [distance, 0.0]]), 1.0)
        expected = 1.0 - math.acos(distance / 2.0) / math.pi
        assert visible == pytest.approx([expected, expected], abs=2.0 / 1024)
    apart = visible_edge_fractions(np.array([[0.0, 0.0], [2.5, 0.0]]), 1.0)
    assert apart.tolist() == [1.0, 1.0]


def test_visible_edge_wraps_around_a_periodic_box():
    centres = np.array([[0.2, 5.0], [9.2, 5.0]])  # 1.0 apart across the boundary of [0, 10)
    visible = visible_edge_fractions(centres, 1.0, box=10.0)
    assert visible == pytest.approx([2.0 / 3.0] * 2, abs=2.0 / 1024)


def test_buried_post_is_hidden():
    ring = [[1.2 * math.cos(a), 1.2 * math.sin(a)] for a in np.arange(6) * math.pi / 3]
    visible = visible_edge_fractions(np.array([[0.0, 0.0], *ring]), 1.0)
    assert visible[0] == 0.0 and (visible[1:] > 0.3).all()


@pytest.mark.parametrize("rho_pi_b2", [0.45, 1.1])
def test_table_is_reproduced_by_an_independent_monte_carlo(rho_pi_b2):
    measured = hidden_fraction_monte_carlo(
        rho_pi_b2, MIN_VISIBLE_EDGE, n_posts=30_000, seed=7, count_visible=COUNT_VISIBLE_EDGE
    )
    tabulated = hidden_fraction(rho_pi_b2)
    sigma = math.sqrt(tabulated * (1 - tabulated) / 30_000)
    assert abs(measured - tabulated) < 4 * sigma + 1e-4


def test_table_is_increasing_from_zero():
    assert TABLE_HIDDEN[0] == 0.0 and (np.diff(TABLE_HIDDEN) >= 0).all()
    assert len(TABLE_HIDDEN) == len(TABLE_RHO_PI_B2)


def test_correction_inverts_the_hidden_fraction():
    for phi in (0.1, 0.45, 0.89, 1.1, 1.37):
        counted = phi * (1.0 - hidden_fraction(phi))
        corrected, hidden = corrected_rho_pi_b2(counted)
        assert corrected == pytest.approx(phi, rel=1e-8)
        assert hidden == pytest.approx(hidden_fraction(phi))
    assert corrected_rho_pi_b2(0.0) == (0.0, 0.0)


def test_segmentation_reports_raw_and_corrected_count_side_by_side():
    picture = post_picture(0.89, 192, seed=31)
    result = segment_posts(picture.image, PIXEL_UM, B_UM, progress=False)
    summary = result.summary()
    frame = frame_ratio(picture.image.shape, result.b_um / PIXEL_UM)
    assert result.lattice.meta["frame_ratio"] == pytest.approx(frame)
    # the count: the discs inside that show COUNT_VISIBLE_EDGE among all the discs kept
    radius = result.b_um / PIXEL_UM
    shown = visible_edge_fractions(result.centers_px, radius)
    showing = result.inside & (shown >= COUNT_VISIBLE_EDGE)
    assert result.lattice.meta["n_showing"] == showing.sum() < result.inside.sum()
    showing_density = result.rho_pi_b2 * showing.sum() / result.inside.sum()
    assert result.lattice.meta["rho_pi_b2_count_showing"] == pytest.approx(showing_density)
    expected, hidden = corrected_rho_pi_b2(showing_density, frame)
    assert result.rho_pi_b2_corrected == pytest.approx(expected)
    assert result.rho_pi_b2_corrected > result.rho_pi_b2 and 0.02 < hidden < 0.1
    assert summary["rho_pi_b2_count"] == result.rho_pi_b2
    assert summary["rho_pi_b2_count_corrected"] == result.rho_pi_b2_corrected
    assert result.lattice.meta["rho_pi_b2_count_corrected"] == result.rho_pi_b2_corrected
    empty = segment_posts(post_picture(0.0, 96, seed=2).image, PIXEL_UM, B_UM, progress=False)
    assert empty.rho_pi_b2_corrected == 0.0 and empty.hidden_fraction == 0.0


@pytest.mark.parametrize("rho_pi_b2", [0.45, 1.1])
def test_frame_table_is_reproduced_by_an_independent_monte_carlo(rho_pi_b2):
    measured = frame_hidden_monte_carlo(
        rho_pi_b2, MIN_VISIBLE_EDGE, n_posts=30_000, seed=7, count_visible=COUNT_VISIBLE_EDGE
    )
    tabulated = frame_hidden(rho_pi_b2)
    lost = tabulated * 2.0 * 30_000 / 3.0  # posts counted by the Monte Carlo (its docstring)
    assert abs(measured - tabulated) < 4 * tabulated / math.sqrt(lost) + 1e-4
    assert TABLE_FRAME[0] == 0.0 and len(TABLE_FRAME) == len(TABLE_RHO_PI_B2)


def _shown_in_window(centres, radius, low, high, n_angles=360):
    """Fraction of each disc's circle outside the other discs, and of it inside the square
    window [low, high)^2 (written here with ring points, not the module's arc marks)."""
    angles = np.linspace(0.0, 2 * math.pi, n_angles, endpoint=False)
    ring = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    tree = cKDTree(centres)
    bulk, framed = np.ones(len(centres)), np.ones(len(centres))
    for k, centre in enumerate(centres):
        points = centre + ring
        free = np.ones(n_angles, bool)
        others = [j for j in tree.query_ball_point(centre, 2 * radius) if j != k]
        if others:
            gaps = points[:, None, :] - centres[others][None, :, :]
            free = (np.hypot(gaps[..., 0], gaps[..., 1]) >= radius).all(axis=1)
        window = ((points >= low) & (points < high)).all(axis=1)
        bulk[k], framed[k] = free.mean(), (free & window).mean()
    return bulk, framed


def test_a_pictures_border_hides_what_the_frame_table_says():
    # Poisson posts over a larger area, counted in 16 square windows of side 40 R: the posts
    # centred inside whose exposed edge lies beyond the window's border
    rng = np.random.default_rng(11)
    phi, radius, side = 1.1, 1.0, 40.0
    lost = total = 0
    for _ in range(16):
        span = side + 6.0
        n = rng.poisson(phi / math.pi * span**2)
        centres = rng.uniform(-3.0, side + 3.0, (n, 2))
        inside = ((centres >= 0.0) & (centres < side)).all(axis=1)
        # kept: what shows MIN_VISIBLE_EDGE among all; counted: COUNT_VISIBLE_EDGE among
        # the kept, in the bulk; lost: counted in the bulk, not inside the window
        kept = _shown_in_window(centres, radius, 0.0, side)[0] >= MIN_VISIBLE_EDGE
        bulk, framed = _shown_in_window(centres[kept], radius, 0.0, side)
        counted = bulk >= COUNT_VISIBLE_EDGE
        lost += int(np.sum(inside[kept] & counted & (framed < COUNT_VISIBLE_EDGE)))
        total += int(inside.sum())
    expected = frame_hidden(phi) * frame_ratio((side, side), radius) * total
    assert abs(lost - expected) < 4 * math.sqrt(expected), (lost, expected)


def test_counting_from_the_keeping_limit_is_the_one_step_fraction():
    """Two steps with the same limit count what one does (a disc shows at least as much
    of its edge among fewer discs); a higher counting limit leaves more out."""
    one = hidden_fraction_monte_carlo(1.1, MIN_VISIBLE_EDGE, n_posts=20_000, seed=3)
    same = hidden_fraction_monte_carlo(
        1.1, MIN_VISIBLE_EDGE, n_posts=20_000, seed=3, count_visible=MIN_VISIBLE_EDGE
    )
    assert same == pytest.approx(one, abs=1e-12)
    higher = hidden_fraction_monte_carlo(
        1.1, MIN_VISIBLE_EDGE, n_posts=20_000, seed=3, count_visible=COUNT_VISIBLE_EDGE
    )
    assert higher > one + 0.01


def test_dense_picture_of_another_renderer_is_counted_within_3_percent():
    """rho pi b^2 = 1.1, halo posts drawn by tests/independent_posts.py (the magnification
    sweep's picture at 8.7 px): the raw count is 11.6 % low; corrected counting from 3 % of
    the edge it was -4.4 % (597c547), counting from 6 % -2.2 %."""
    import independent_posts as ip

    truth = ip.render("halo", 1.1, 512, seed=7190, radius=8.7)
    result = segment_posts(truth.image, ip.PIXEL_UM, 8.7 * ip.PIXEL_UM, progress=False)
    true_density = truth.rho_pi_b2_true
    assert result.rho_pi_b2 < 0.92 * true_density  # the correction has work to do
    assert result.rho_pi_b2_corrected == pytest.approx(true_density, rel=0.03)

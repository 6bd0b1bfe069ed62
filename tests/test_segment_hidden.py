"""The count correction for posts no picture shows (lattice.segmentation.hidden)."""

import math

import numpy as np
import pytest
from rollers.lattice.segmentation import segment_posts
from rollers.lattice.segmentation.hidden import (
    MIN_VISIBLE_EDGE,
    TABLE_HIDDEN,
    TABLE_RHO_PI_B2,
    corrected_rho_pi_b2,
    hidden_fraction,
    hidden_fraction_monte_carlo,
    visible_edge_fractions,
)
from rollers.simulate.post_image import poisson_post_picture as post_picture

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
    measured = hidden_fraction_monte_carlo(rho_pi_b2, MIN_VISIBLE_EDGE, n_posts=30_000, seed=7)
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
    expected, hidden = corrected_rho_pi_b2(result.rho_pi_b2)
    assert result.rho_pi_b2_corrected == pytest.approx(expected)
    assert result.rho_pi_b2_corrected > result.rho_pi_b2 and 0.02 < hidden < 0.1
    assert summary["rho_pi_b2_count"] == result.rho_pi_b2
    assert summary["rho_pi_b2_count_corrected"] == result.rho_pi_b2_corrected
    assert result.lattice.meta["rho_pi_b2_count_corrected"] == result.rho_pi_b2_corrected
    empty = segment_posts(post_picture(0.0, 96, seed=2).image, PIXEL_UM, B_UM, progress=False)
    assert empty.rho_pi_b2_corrected == 0.0 and empty.hidden_fraction == 0.0

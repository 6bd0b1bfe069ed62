"""Synthetic post pictures: exact sub-pixel coverage of the disc union, modes, noise, errors."""

import math

import numpy as np
import pytest
from rollers.lattice.core import Lattice
from rollers.simulate.post_image import disc_union_coverage, image_window_um, render_post_image

from rollers.core import InputError


def test_one_disc_covers_pi_r_squared_with_its_centroid_in_place():
    coverage = disc_union_coverage(np.array([[40.37, 31.81]]), 8.7, (80, 80))
    # 16 x 16 sub-samples along the edge: area to ~1e-3, centroid (what segmentation
    # accuracy is measured against) to a few thousandths of a pixel
    assert coverage.sum() == pytest.approx(math.pi * 8.7**2, rel=1e-3)
    rows, cols = np.mgrid[0:80, 0:80]
    centroid = (np.sum(cols * coverage) / coverage.sum(), np.sum(rows * coverage) / coverage.sum())
    assert centroid == pytest.approx((40.37, 31.81), abs=3e-3)
    assert coverage.min() == 0.0 and coverage.max() == 1.0


def test_overlapping_discs_cover_their_union_once():
    radius, distance = 8.7, 5.0
    coverage = disc_union_coverage(np.array([[30.2, 30.6], [35.2, 30.6]]), radius, (64, 64))
    half = distance / 2
    lens = 2 * radius**2 * math.acos(half / radius) - 2 * half * math.sqrt(radius**2 - half**2)
    assert coverage.sum() == pytest.approx(2 * math.pi * radius**2 - lens, rel=1e-3)


def test_disc_cut_by_the_border_keeps_its_visible_half():
    # centre on the left edge of the picture (x = -0.5 px): exactly half is inside
    coverage = disc_union_coverage(np.array([[-0.5, 30.0]]), 8.7, (64, 64))
    assert coverage.sum() == pytest.approx(0.5 * math.pi * 8.7**2, rel=5e-4)


def test_posts_dark_in_bright_field_bright_in_fluorescence():
    centres = np.array([[30.0, 30.0]]) * 1.15
    kwargs = {"radius_um": 10.0, "snr": None, "illumination_gradient": 0, "vignetting": 0}
    bright_field = render_post_image(centres, (64, 64), 1.15, **kwargs)
    fluorescence = render_post_image(centres, (64, 64), 1.15, mode="fluorescence", **kwargs)
    assert bright_field.image[30, 30] == pytest.approx(500.0)
    assert fluorescence.image[30, 30] == pytest.approx(1500.0)
    assert bright_field.image[2, 2] == pytest.approx(1000.0)


def test_noise_follows_snr_and_seed():
    kwargs = {"radius_um": 10.0, "illumination_gradient": 0, "vignetting": 0, "snr": 10.0}
    first = render_post_image(np.zeros((0, 2)), (128, 128), 1.15, seed=3, **kwargs)
    again = render_post_image(np.zeros((0, 2)), (128, 128), 1.15, seed=3, **kwargs)
    np.testing.assert_array_equal(first.image, again.image)
    assert first.image.std() == pytest.approx(1000 * 0.5 / 10.0, rel=0.03)


def test_truth_flags_posts_inside_and_window():
    lattice = Lattice(
        np.array([[5.0, 5.0], [-3.0, 20.0]]),
        l=20.0,
        b=10.0,
        window=(0, 100, 0, 100),
        length_unit="um",
    )
    picture = render_post_image(lattice, (50, 50), 1.0)
    assert picture.inside.tolist() == [True, False]
    assert picture.window_um == image_window_um((50, 50), 1.0) == (-0.5, 49.5, -0.5, 49.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "phase"}, "mode"),
        ({"contrast": 0.0}, "contrast"),
        ({"supersample": 5}, "supersample"),
    ],
)
def test_bad_parameters_are_input_errors(kwargs, message):
    with pytest.raises(InputError, match=message):
        render_post_image(np.zeros((1, 2)), (16, 16), 1.0, radius_um=2.0, **kwargs)


def test_lattice_in_other_units_is_refused():
    lattice = Lattice(np.zeros((1, 2)), l=1.0, b=0.5, box=(10, 10), length_unit="l")
    with pytest.raises(InputError, match="in um"):
        render_post_image(lattice, (16, 16), 1.0)

"""The segmentation's compiled replacements of library calls give the library's answers
bit for bit (issue 16 item 4: faster, same results), on random inputs with ties."""

from __future__ import annotations

import numpy as np
import pytest
from rollers.lattice.segmentation import area, flatten, seeds
from rollers.lattice.segmentation.profile import two_nearest_discs
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.feature import peak_local_max


def _random_masks(rng, count):
    for index in range(count):
        height, width = rng.integers(3, 70, 2)
        field = ndimage.gaussian_filter(rng.random((height, width)), rng.uniform(0.5, 4))
        yield field > np.quantile(field, rng.uniform(0.05, 0.95)) if index % 7 else field > 2


def test_local_peaks_is_peak_local_max_with_ties():
    rng = np.random.default_rng(11)
    for index in range(200):
        height, width = rng.integers(1, 50, 2)
        image = ndimage.gaussian_filter(rng.random((height, width)), rng.uniform(0, 3))
        if index % 2:
            image = np.round(image * rng.integers(2, 30)) / 30.0  # plateaus and ties
        if index % 13 == 0:
            image[:] = 0.25
        threshold = float(np.quantile(image, rng.uniform(0, 1)))
        expected = peak_local_max(
            image, min_distance=2, threshold_abs=threshold, exclude_border=False
        )
        found = seeds.sparse_peak_local_max(image, 2, threshold)
        assert found.shape == expected.shape and np.array_equal(found, expected)


def test_splat_is_one_bincount_per_corner():
    rng = np.random.default_rng(12)
    height, width = 40, 50
    x = rng.uniform(-2, width + 1, 3000)
    y = rng.uniform(-2, height + 1, 3000)
    x[:500] = np.round(x[:500])  # voters on pixel centres and shared targets
    y[:500] = y[500:1000]
    weight = rng.uniform(0.05, 2.0, 3000)
    expected = np.zeros((height, width))
    j0, i0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - j0, y - i0
    for di, dj, w in (
        (0, 0, (1 - fx) * (1 - fy)),
        (0, 1, fx * (1 - fy)),
        (1, 0, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        i, j = i0 + di, j0 + dj
        ok = (i >= 0) & (i < height) & (j >= 0) & (j < width)
        flat = np.bincount(i[ok] * width + j[ok], weight[ok] * w[ok], minlength=height * width)
        expected += flat.reshape(height, width)
    grid = np.zeros((height, width))
    seeds._splat(grid, x, y, weight)
    assert np.array_equal(grid, expected)


def test_flatten_erosion_and_distance_are_ndimage():
    rng = np.random.default_rng(13)
    for mask in _random_masks(rng, 120):
        for iterations in (1, 2, 3):
            expected = ndimage.binary_erosion(mask, iterations=iterations, border_value=1)
            assert np.array_equal(flatten._binary_erosion(mask, iterations), expected)
        assert np.array_equal(
            flatten._distance_transform(mask), ndimage.distance_transform_edt(mask)
        )
    full = np.ones((20, 30), bool)
    assert np.array_equal(flatten._distance_transform(full), ndimage.distance_transform_edt(full))


@pytest.mark.parametrize("reach", [3.0, 7.5, 40.0])
def test_two_nearest_discs_is_ckdtree_within_reach(reach):
    rng = np.random.default_rng(14)
    height, width = 60, 80
    centres = np.column_stack([rng.uniform(-5, width + 5, 90), rng.uniform(-5, height + 5, 90)])
    rows, cols = np.nonzero(rng.random((height, width)) < 0.6)
    distance, index = two_nearest_discs(centres, rows, cols, reach, height, width)
    tree_distance, tree_index = cKDTree(centres).query(
        np.column_stack([cols, rows]).astype(float), k=2
    )
    within = tree_distance <= reach
    assert np.array_equal(distance[within], tree_distance[within])
    assert np.array_equal(index[within], tree_index[within])
    assert np.all(np.isinf(distance[~within])) and np.all(index[~within] == -1)


def _bincount_disc_errors(columns, owner, values, n_discs):
    """58cfad2's ``_without_disc_errors``: one ``np.bincount`` per normal-equation entry."""
    n_columns = columns.shape[1]
    normal = np.zeros((n_discs, n_columns, n_columns))
    right = np.zeros((n_discs, n_columns, values.shape[1]))
    for a in range(n_columns):
        for b in range(a, n_columns):
            normal[:, a, b] = np.bincount(owner, columns[:, a] * columns[:, b], minlength=n_discs)
            normal[:, b, a] = normal[:, a, b]
        for j in range(values.shape[1]):
            right[:, a, j] = np.bincount(owner, columns[:, a] * values[:, j], minlength=n_discs)
    ridge = 1e-6 * np.trace(normal, axis1=1, axis2=2) / n_columns + 1e-12
    normal += ridge[:, None, None] * np.eye(n_columns)
    weights = np.linalg.solve(normal, right)
    freed = values.copy()
    for j in range(values.shape[1]):
        for a in range(n_columns):
            freed[:, j] -= columns[:, a] * weights[owner, a, j]
    return freed


def test_disc_errors_are_the_bincount_normal_equations():
    rng = np.random.default_rng(15)
    n_pixels, n_discs = 5000, 60
    columns = rng.normal(size=(n_pixels, 9))
    owner = rng.integers(0, n_discs, n_pixels)
    values = rng.normal(size=(n_pixels, 2))
    expected = _bincount_disc_errors(columns, owner, values, n_discs)
    assert np.array_equal(area._without_disc_errors(columns, owner, values, n_discs), expected)
    single = _bincount_disc_errors(columns, owner, values[:, :1], n_discs)[:, 0]
    assert np.array_equal(area._without_disc_errors(columns, owner, values[:, 0], n_discs), single)


@pytest.mark.parametrize("mode", ["reflect", "nearest"])
def test_gaussian_blur_is_ndimage_gaussian_filter(mode):
    rng = np.random.default_rng(16)
    for index in range(40):
        height, width = rng.integers(3, 300, 2)
        image = rng.normal(size=(height, width)) * 10.0 ** rng.uniform(-3, 3)
        if index % 2:
            image[rng.random((height, width)) < 0.98] = 0.0  # sparse, as a Hough accumulator
        for sigma in (0.7, 1.0, float(rng.uniform(0.3, 2.5))):
            expected = ndimage.gaussian_filter(image, sigma, mode=mode)
            assert np.array_equal(flatten.gaussian_blur(image, sigma, mode), expected)
            assert np.array_equal(
                flatten.gaussian_blur(image, sigma, mode, skip_zero=True), expected
            )

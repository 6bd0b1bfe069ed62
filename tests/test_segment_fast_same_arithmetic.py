"""The fast model's and exact stage's compiled shortcuts give the answers of the code they
replace bit for bit (issue 16 item 4: faster, same results), on random inputs with ties."""

from __future__ import annotations

import numpy as np
from rollers.lattice.segmentation import exact_model, fast_fit, seeds
from scipy import fft, ndimage
from skimage.feature import peak_local_max


def test_sparse_peak_local_max_is_peak_local_max():
    rng = np.random.default_rng(5)
    for index in range(120):
        height, width = rng.integers(2, 90, 2)
        image = ndimage.gaussian_filter(rng.normal(size=(height, width)), rng.uniform(0.3, 3))
        if index % 3 == 0:
            image = np.round(image * 20) / 20  # plateaus and ties
        if index % 17 == 0:
            image[:] = 0.5  # constant: no peak
        min_distance = int(rng.integers(1, 5))
        threshold = float(np.quantile(image, rng.uniform(0.0, 0.99)) - 0.1 * (index % 2))
        expected = peak_local_max(
            image, min_distance=min_distance, threshold_abs=threshold, exclude_border=False
        )
        found = seeds.sparse_peak_local_max(image, min_distance, threshold)
        assert found.dtype == expected.dtype
        np.testing.assert_array_equal(found, expected)


def test_gain_convolution_is_the_padded_fft_product():
    rng = np.random.default_rng(6)
    for _ in range(8):
        height, width = rng.integers(20, 160, 2)
        side = 2 * int(rng.integers(2, 12)) + 1
        pad = int(rng.integers(0, 10))
        first, second = rng.random((height, width)), rng.random((height, width))
        kernel = rng.random((side, side))
        padded = [np.pad(first, pad), np.pad(second, pad)]
        half = side // 2
        shape = [fft.next_fast_len(n + 2 * half, real=True) for n in padded[0].shape]
        spectrum = fft.rfft2(padded[0], shape) * fft.rfft2(2.0 * kernel, shape)
        spectrum -= fft.rfft2(padded[1], shape) * fft.rfft2(kernel**2, shape)
        full = fft.irfft2(spectrum, shape)
        expected = full[half : half + padded[0].shape[0], half : half + padded[0].shape[1]]
        found = fast_fit.gain_convolution(first, second, kernel, pad)
        np.testing.assert_array_equal(found, expected)


def test_blur_window_is_the_whole_blur_inside_the_window():
    rng = np.random.default_rng(7)
    for index in range(40):
        height, width = rng.integers(3, 50, 2)
        image = np.clip(rng.normal(size=(height, width)), 0.0, None)
        if index % 4 == 0:
            image[: height // 2] = 0.0  # zero rows and zero row ends are skipped
        kernel = exact_model.gaussian_kernel(float(rng.uniform(0.5, 2.0)))
        i0, i1 = sorted(rng.integers(0, height + 1, 2))
        j0, j1 = sorted(rng.integers(0, width + 1, 2))
        whole = exact_model._blur(image, kernel)
        window = exact_model._blur_window(image, kernel, i0, i1, j0, j1)
        np.testing.assert_array_equal(window[i0:i1, j0:j1], whole[i0:i1, j0:j1])

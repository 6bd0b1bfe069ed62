"""Seeds of the post centres: a gradient-directed circle Hough transform at one radius."""

from __future__ import annotations

import math

import numba
import numpy as np
from rollers.lattice.segmentation import fast_kernels
from rollers.lattice.segmentation.flatten import gaussian_blur
from scipy.special import erfc


def hough_seeds(coverage: np.ndarray, radius_px: float, min_votes: float = 0.05) -> np.ndarray:
    """Candidate post centres: a circle Hough transform at one radius, gradient-directed.

    Each pixel votes, with the strength of the edge it sits on, for the point ``R`` pixels
    inward along the coverage gradient, so that a post keeps its votes from every exposed
    arc even when others hide most of it. Peaks holding at least ``min_votes`` of a full
    circle's vote are kept.

    Returns
    -------
    ndarray (n, 2)
        ``(x, y)`` in pixels; centres may lie up to ``R`` outside the picture.
    """
    accumulator, pad = _hough_accumulator(coverage, radius_px)
    reference = _reference_peak(radius_px)
    peaks = sparse_peak_local_max(accumulator, 2, min_votes * reference)
    if len(peaks) == 0:
        return np.zeros((0, 2))
    centres = peaks[:, ::-1].astype(np.float64) - pad
    height, width = coverage.shape
    keep = (
        (centres[:, 0] > -radius_px)
        & (centres[:, 0] < width - 1 + radius_px)
        & (centres[:, 1] > -radius_px)
        & (centres[:, 1] < height - 1 + radius_px)
    )
    return centres[keep]


def _hough_accumulator(coverage: np.ndarray, radius_px: float) -> tuple[np.ndarray, int]:
    smooth = gaussian_blur(coverage, 1.0)
    grad_y, grad_x = np.gradient(smooth)
    strength = np.hypot(grad_x, grad_y)
    voters = strength > 0.05
    rows, cols = np.nonzero(voters)
    weight = strength[voters]
    target_x = cols + radius_px * grad_x[voters] / weight
    target_y = rows + radius_px * grad_y[voters] / weight
    pad = math.ceil(radius_px) + 3
    height, width = coverage.shape
    accumulator = np.zeros((height + 2 * pad, width + 2 * pad))
    _splat(accumulator, target_x + pad, target_y + pad, weight)
    return gaussian_blur(accumulator, 0.7, skip_zero=True), pad


def sparse_peak_local_max(image: np.ndarray, min_distance: int, threshold: float) -> np.ndarray:
    """``peak_local_max(image, min_distance, threshold_abs=threshold, exclude_border=False)``
    (the same peaks in the same order) for a map above ``threshold`` on few pixels: the
    Hough accumulators here (``min_distance = 2``) and the fast rounds' gain maps.

    The peak mask comes from :func:`~.fast_kernels.local_maxima` (no maximum filter over
    the whole picture); the peaks are ordered as skimage orders them (highest first, ties
    in raster order) and spaced by :func:`~.fast_kernels.spaced_peaks` (skimage's
    ``ensure_spacing`` calls ``cdist`` once per kept peak from Python).
    """
    mask = fast_kernels.local_maxima(image, int(min_distance), float(threshold))
    if mask.any() and image.max() == image.min():
        mask[:] = False  # skimage: no peak in a constant picture
    rows, cols = np.nonzero(mask)
    order = np.argsort(-image[rows, cols], kind="stable")
    peaks = np.column_stack([rows[order], cols[order]])
    if min_distance > 1 and len(peaks):
        keep = fast_kernels.spaced_peaks(
            peaks[:, 0].astype(np.int64),
            peaks[:, 1].astype(np.int64),
            int(min_distance),
            *image.shape,
        )
        peaks = peaks[keep]
    return peaks


def _splat(grid: np.ndarray, x: np.ndarray, y: np.ndarray, weight: np.ndarray) -> None:
    """Bilinear deposit of ``weight`` at sub-pixel positions ``(x, y)`` into a ``grid`` of
    zeros: each corner's deposits summed on their own in voter order, then added to
    ``grid`` corner by corner (the arithmetic of one ``np.bincount`` per corner), touching
    only the voters' pixels (the fast rounds' residual Hough has few)."""
    corner = np.zeros(grid.shape)  # its pages stay unmapped where no voter lands
    _splat_corners(grid, corner, np.ascontiguousarray(x), np.ascontiguousarray(y), weight)


@numba.njit(cache=True)
def _splat_corners(grid, corner, x, y, weight):  # pragma: no cover - numba
    height, width = grid.shape
    n = x.shape[0]
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    for di, dj in ((0, 0), (0, 1), (1, 0), (1, 1)):
        for p in range(n):
            j0 = math.floor(x[p])
            i0 = math.floor(y[p])
            i, j = i0 + di, j0 + dj
            rows[p], cols[p] = i, j
            if i < 0 or i >= height or j < 0 or j >= width:
                rows[p] = -1
                continue
            fx = x[p] - j0
            fy = y[p] - i0
            wx = fx if dj == 1 else 1 - fx
            wy = fy if di == 1 else 1 - fy
            corner[i, j] += weight[p] * (wx * wy)
        # the corner's sums into grid once per pixel (then 0: adding 0 leaves grid as it is)
        for p in range(n):
            i, j = rows[p], cols[p]
            if i < 0:
                continue
            grid[i, j] += corner[i, j]
            corner[i, j] = 0.0


def _reference_peak(radius_px: float) -> float:
    """Peak of the accumulator for one isolated, fully visible post."""
    size = int(2 * radius_px + 16)
    centre = size / 2 + 0.3
    yy, xx = np.mgrid[0:size, 0:size]
    disc = 0.5 * erfc((np.hypot(xx - centre, yy - centre) - radius_px) / (1.0 * math.sqrt(2)))
    accumulator, _ = _hough_accumulator(disc, radius_px)
    return float(accumulator.max())

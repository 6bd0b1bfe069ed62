"""Seeds of the post centres: a gradient-directed circle Hough transform at one radius."""

from __future__ import annotations

import math

import numba
import numpy as np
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
    peaks = local_peaks(accumulator, min_votes * reference)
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


def local_peaks(image: np.ndarray, threshold: float) -> np.ndarray:
    """``skimage.feature.peak_local_max(image, min_distance=2, threshold_abs=threshold,
    exclude_border=False)``, the same peaks in the same order (highest first, ties in
    raster order), without its maximum filter over the whole picture or its spacing
    pass's per-peak Python loop (1.8 s of 2.8 s at 2048^2).

    A peak is a pixel above ``threshold`` that no pixel of its 5 x 5 neighbourhood exceeds
    (edges repeated: the neighbourhood clipped to the picture); none in a constant picture
    (where skimage finds every pixel a maximum and returns none). Taken highest first, a
    peak is dropped when an accepted one lies within Chebyshev distance 1 (the spacing
    pass of ``peak_local_max``: distance below ``min_distance``, the points it rejects
    rejecting none).
    """
    if image.size == 0 or image.max() == image.min():
        return np.zeros((0, 2), dtype=np.intp)
    coord = np.nonzero(_peak_mask(np.ascontiguousarray(image), float(threshold), 2))
    order = np.argsort(-image[coord], kind="stable")
    coord = np.transpose(coord)[order]
    return coord[_spaced(coord, *image.shape)]


@numba.njit(cache=True)
def _peak_mask(image, threshold, half):  # pragma: no cover - numba
    """Pixels above ``threshold`` that no pixel of their ``(2 half + 1)^2`` square (clipped
    to the picture) exceeds: ``image == maximum_filter(image, mode="nearest")`` there."""
    height, width = image.shape
    out = np.zeros((height, width), dtype=np.bool_)
    for i in range(height):
        for j in range(width):
            value = image[i, j]
            if not value > threshold:
                continue
            peak = True
            for a in range(max(i - half, 0), min(i + half, height - 1) + 1):
                for b in range(max(j - half, 0), min(j + half, width - 1) + 1):
                    if image[a, b] > value:
                        peak = False
            out[i, j] = peak
    return out


@numba.njit(cache=True)
def _spaced(coord, height, width):  # pragma: no cover - numba
    """Greedy in the given order: keep a point unless a kept one is among its 8 neighbours."""
    taken = np.zeros((height, width), dtype=np.bool_)
    keep = np.zeros(coord.shape[0], dtype=np.bool_)
    for p in range(coord.shape[0]):
        i, j = coord[p, 0], coord[p, 1]
        free = True
        for a in range(max(i - 1, 0), min(i + 2, height)):
            for b in range(max(j - 1, 0), min(j + 2, width)):
                if taken[a, b]:
                    free = False
        if free:
            taken[i, j] = True
            keep[p] = True
    return keep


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

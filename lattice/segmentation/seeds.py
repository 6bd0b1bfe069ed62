"""Seeds of the post centres: a gradient-directed circle Hough transform at one radius."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.special import erfc
from skimage.feature import peak_local_max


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
    peaks = peak_local_max(
        accumulator,
        min_distance=2,
        threshold_abs=min_votes * reference,
        exclude_border=False,
    )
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
    smooth = ndimage.gaussian_filter(coverage, 1.0)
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
    return ndimage.gaussian_filter(accumulator, 0.7), pad


def _splat(grid: np.ndarray, x: np.ndarray, y: np.ndarray, weight: np.ndarray) -> None:
    """Bilinear deposit of ``weight`` at sub-pixel positions ``(x, y)``."""
    j0 = np.floor(x).astype(int)
    i0 = np.floor(y).astype(int)
    fx, fy = x - j0, y - i0
    height, width = grid.shape
    for di, dj, w in (
        (0, 0, (1 - fx) * (1 - fy)),
        (0, 1, fx * (1 - fy)),
        (1, 0, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        i, j = i0 + di, j0 + dj
        ok = (i >= 0) & (i < height) & (j >= 0) & (j < width)
        # np.bincount: the unbuffered sum of np.add.at, ~10x faster
        flat = np.bincount(i[ok] * width + j[ok], weight[ok] * w[ok], minlength=height * width)
        grid += flat.reshape(height, width)


def _reference_peak(radius_px: float) -> float:
    """Peak of the accumulator for one isolated, fully visible post."""
    size = int(2 * radius_px + 16)
    centre = size / 2 + 0.3
    yy, xx = np.mgrid[0:size, 0:size]
    disc = 0.5 * erfc((np.hypot(xx - centre, yy - centre) - radius_px) / (1.0 * math.sqrt(2)))
    accumulator, _ = _hough_accumulator(disc, radius_px)
    return float(accumulator.max())

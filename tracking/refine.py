"""Optional sub-pixel refinement after trackpy's: a least-squares fit of a blurred disc.

trackpy's centroid (Crocker & Grier 1996) is what :func:`tracking.detect.locate` returns by
default. At low signal-to-noise it is not an efficient estimator: the centroid weights
every pixel's noise by its distance from the centre, while the position of a uniformly
fluorescent sphere is carried by the edge of its image only. :func:`refine_disc` fits, on
the raw frame around each feature, the image of such a sphere,

    I(r) = background + amplitude * erfc((|r - r0| - R) / (sqrt(2) s)) / 2,

(a disc of radius ``R`` whose edge is blurred by a Gaussian of width ``s``), with all six
parameters free, by Levenberg-Marquardt. On the synthetic movies at SNR 10 it brings the
error of isolated rollers from 0.084 to 0.075 px per coordinate, against a Cramer-Rao
bound of 0.068 px (tests/test_tracking_accuracy.py). Hand-written with numba because
neither trackpy (``refine_leastsq`` has no blurred-disc model and fails on ~30 % of these
features) nor scipy (``least_squares``, ~10 ms a feature from Python) fits thousands of
small patches a frame fast enough; here a feature costs ~20 us.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pandas as pd

from rollers_core import InputError

#: Sub-pixel refinements :func:`tracking.detect.locate` offers after trackpy's centroid.
REFINEMENTS = (None, "disc")
#: A fit whose centre moves farther than this from trackpy's centroid (px) is rejected.
MAX_SHIFT_PX = 1.0


def refine_disc(
    image: np.ndarray, features: pd.DataFrame, diameter: int, *, max_iterations: int = 30
) -> pd.DataFrame:
    """Refine feature positions by fitting a blurred disc to the raw frame around each.

    Parameters
    ----------
    image : ndarray, shape (height, width)
        The raw frame (not band-passed), integer or float.
    features : DataFrame
        trackpy's features of this frame (``x``, ``y`` in px: the start of each fit).
    diameter : int
        trackpy's feature diameter (odd, px): the fitted patch is ``diameter + 2`` px
        square, the start radius ``diameter / 2 - 1`` (the roller radius of
        :func:`tracking.detect.default_diameter`).
    max_iterations : int
        Levenberg-Marquardt iterations per feature.

    Returns
    -------
    DataFrame
        ``features`` with ``x``, ``y`` replaced by the fitted centre wherever the fit
        converged inside the patch within :data:`MAX_SHIFT_PX` of the centroid (trackpy's
        centroid is kept elsewhere: features at the border, overlapping rollers).
    """
    if np.ndim(image) != 2:
        raise InputError(f"image must be 2-D, got shape {np.shape(image)}")
    if len(features) == 0:
        return features
    half = int(diameter) // 2 + 1
    x = features["x"].to_numpy(np.float64).copy()
    y = features["y"].to_numpy(np.float64).copy()
    _fit_discs(
        np.ascontiguousarray(image, dtype=np.float64),
        x,
        y,
        half,
        max(0.5, int(diameter) / 2 - 1.0),
        int(max_iterations),
        MAX_SHIFT_PX,
    )
    return features.assign(x=x, y=y)


@numba.njit(cache=True, nogil=True)
def _disc_model(dx, dy, p, jac):  # pragma: no cover - numba
    """Model value at offset (dx, dy) from the patch centre, and its six derivatives."""
    ex = dx - p[0]
    ey = dy - p[1]
    r = math.sqrt(ex * ex + ey * ey) + 1e-12
    s = p[5]
    u = (r - p[4]) / (math.sqrt(2.0) * s)
    profile = 0.5 * math.erfc(u)
    # d profile / d r = -exp(-u^2) / (sqrt(2 pi) s)
    slope = -math.exp(-u * u) / (math.sqrt(2.0 * math.pi) * s)
    amplitude = p[2]
    jac[0] = -amplitude * slope * ex / r
    jac[1] = -amplitude * slope * ey / r
    jac[2] = profile
    jac[3] = 1.0
    jac[4] = -amplitude * slope
    jac[5] = -amplitude * slope * (r - p[4]) / s
    return p[3] + amplitude * profile


@numba.njit(cache=True, nogil=True)
def _cost_and_normal(patch, half, p, jtj, jtr):  # pragma: no cover - numba
    """Sum of squared residuals; the normal equations ``J^T J`` and ``J^T r``."""
    jac = np.empty(6)
    jtj[:, :] = 0.0
    jtr[:] = 0.0
    cost = 0.0
    size = 2 * half + 1
    for i in range(size):
        for j in range(size):
            residual = patch[i, j] - _disc_model(j - half, i - half, p, jac)
            cost += residual * residual
            for a in range(6):
                jtr[a] += jac[a] * residual
                for b in range(a + 1):
                    jtj[a, b] += jac[a] * jac[b]
    for a in range(6):
        for b in range(a):
            jtj[b, a] = jtj[a, b]
    return cost


@numba.njit(cache=True, nogil=True)
def _fit_one(patch, half, p, max_iterations):  # pragma: no cover - numba
    """Levenberg-Marquardt on one patch, in place on ``p``; True if it converged."""
    jtj = np.empty((6, 6))
    jtr = np.empty(6)
    trial = np.empty(6)
    damping = 1e-3
    cost = _cost_and_normal(patch, half, p, jtj, jtr)
    for _ in range(max_iterations):
        system = jtj.copy()
        for a in range(6):
            system[a, a] += damping * (jtj[a, a] + 1e-12)
        step = np.linalg.solve(system, jtr)
        for a in range(6):
            trial[a] = p[a] + step[a]
        if trial[5] <= 0.05 or trial[4] <= 0.0:
            damping *= 10.0
            continue
        trial_jtj = np.empty((6, 6))
        trial_jtr = np.empty(6)
        trial_cost = _cost_and_normal(patch, half, trial, trial_jtj, trial_jtr)
        if trial_cost < cost:
            small = abs(step[0]) < 1e-5 and abs(step[1]) < 1e-5
            p[:] = trial
            cost = trial_cost
            jtj[:, :] = trial_jtj
            jtr[:] = trial_jtr
            damping = max(damping / 10.0, 1e-9)
            if small:
                return True
        else:
            damping *= 10.0
            if damping > 1e8:
                return True  # no descent left: at the minimum to rounding
    return True


@numba.njit(cache=True, nogil=True)
def _fit_discs(image, x, y, half, radius0, max_iterations, max_shift):  # pragma: no cover
    """Fit every feature of one frame; overwrite ``x``, ``y`` where the fit is accepted."""
    height, width = image.shape
    size = 2 * half + 1
    p = np.empty(6)
    for n in range(x.shape[0]):
        ci = int(y[n] + 0.5)  # round half up (y >= -0.5 here, else rejected below)
        cj = int(x[n] + 0.5)
        if ci - half < 0 or cj - half < 0 or ci + half >= height or cj + half >= width:
            continue
        patch = image[ci - half : ci + half + 1, cj - half : cj + half + 1]
        # Start: the centroid, the patch's darkest fifth as background, the peak above it.
        values = np.sort(patch.ravel())
        background = values[size * size // 5]
        p[0] = x[n] - cj
        p[1] = y[n] - ci
        p[2] = max(values[-1] - background, 1e-6)
        p[3] = background
        p[4] = radius0
        p[5] = 0.7
        if not _fit_one(patch, half, p, max_iterations):
            continue
        shift = math.hypot(p[0] + cj - x[n], p[1] + ci - y[n])
        inside = abs(p[0]) <= half and abs(p[1]) <= half
        if inside and shift <= max_shift and p[2] > 0 and p[4] < half:
            x[n] = p[0] + cj
            y[n] = p[1] + ci

"""Optional sub-pixel refinement after trackpy's: a least-squares fit of a blurred disc.

trackpy's centroid (Crocker & Grier 1996) is what :func:`tracking.detect.locate` returns by
default. At low signal-to-noise it is not an efficient estimator: the centroid weights
every pixel's noise by its distance from the centre, while the position of a uniformly
fluorescent sphere is carried by the edge of its image only. :func:`refine_disc` fits, on
the raw frame around each feature, the image of such a sphere,

    I(r) = background + amplitude * erfc((|r - r0| - R) / (sqrt(2) s)) / 2,

(a disc of radius ``R`` whose edge is blurred by a Gaussian of width ``s``) by
Levenberg-Marquardt, in three steps (each measured on the SNR-10 test movie,
tests/test_tracking_accuracy.py, 2-D RMS error of resolvable rollers; trackpy's centroid
0.115 px):

1. all six parameters free, unweighted least squares (0.104 px): gives the frame's disc
   shape, the medians of ``R`` and ``s`` over its features (all rollers are alike), and
   the variance of the background pixels from the residuals;
2. from there, ``R`` and ``s`` fixed to those medians, the squares weighted by the pixel
   noise variance, the background's plus the disc's own shot noise ``gain x amplitude x
   profile`` (near maximum likelihood for Poisson photo-electrons plus Gaussian read
   noise): 0.102 px;
3. the same fit with a local background plane (illumination gradient, the edge of a
   faint post under the roller), kept only where it lowers the chi-square by more than a
   likelihood-ratio test at 5 % with two degrees of freedom asks (5.99): 0.0997 px.
   Within 2 px of a post edge the plain fit is pulled towards the post by up to 0.12 px;
   a plane on every feature would cost the isolated rollers more (0.104 px) than it
   gains there.

The Cramer-Rao bound of this disc at SNR 10 is 0.096 px 2-D (rollers farther than 6 px
from a post edge get 0.0955 px, those within 3 px 0.113 px); a weighted fit of step 1 on
the same movie with the posts and the gradient subtracted exactly got 0.099 px, so what
is left is mostly the posts' pull. On isolated discs the fit is efficient
(tests/test_tracking_refine.py). Cost: ~3 times step 1 alone (~170 against ~55 us a
feature here). Hand-written with numba because neither trackpy
(``refine_leastsq`` has no blurred-disc model and fails on ~30 % of these features) nor
scipy (``least_squares``, ~10 ms a feature from Python) fits thousands of small patches a
frame fast enough.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pandas as pd

from rollers.core import InputError

#: Sub-pixel refinements :func:`tracking.detect.locate` offers after trackpy's centroid.
REFINEMENTS = (None, "disc")
#: A fit whose centre moves farther than this from trackpy's centroid (px) is rejected.
MAX_SHIFT_PX = 1.0
#: Chi-square drop that keeps the background slope: 95 % quantile of chi-square, 2 dof.
SLOPE_TEST_CHI2 = 5.99
#: Parameters of the model: x0, y0, amplitude, background, R, s, slope_x, slope_y.
_N_PARAMS = 8
_START_EDGE_PX = 0.7


def refine_disc(
    image: np.ndarray,
    features: pd.DataFrame,
    diameter: int,
    *,
    max_iterations: int = 30,
    shape: str = "frame",
    weighted: bool = True,
    gain_adu_per_e: float = 1.0,
    slope_test: float | None = SLOPE_TEST_CHI2,
) -> pd.DataFrame:
    """Refine feature positions by fitting a blurred disc to the raw frame around each.

    Parameters
    ----------
    image : ndarray, shape (height, width)
        The raw frame (not band-passed, not background-subtracted), integer or float.
    features : DataFrame
        trackpy's features of this frame (``x``, ``y`` in px: the start of each fit).
    diameter : int
        trackpy's feature diameter (odd, px): the fitted patch is ``diameter + 2`` px
        square, the start radius ``diameter / 2 - 1`` (the roller radius of
        :func:`tracking.detect.default_diameter`).
    max_iterations : int
        Levenberg-Marquardt iterations per fit.
    shape : {"frame", "free"}
        "frame": the disc radius and edge width are fixed, in the final fit, to their
        medians over the frame's features fitted with them free (all rollers are alike);
        "free": they stay free for each feature (the fit of step 1 in the module text,
        then weighted and with the slope test).
    weighted : bool
        Weight the squares by the pixel noise variance, ``var_bg + gain x disc`` (the
        background variance, estimated from the residuals of the free fits, plus the
        disc's shot noise); False: unweighted least squares.
    gain_adu_per_e : float
        Camera gain (ADU per photo-electron) in the shot-noise term of the weights.
    slope_test : float or None
        Keep a fitted background plane where it lowers the chi-square by more than this
        (default: the 5 % likelihood-ratio test, 2 dof); None: never fit the plane,
        0: always.

    Returns
    -------
    DataFrame
        ``features`` with ``x``, ``y`` replaced by the fitted centre wherever the fit
        converged inside the patch within :data:`MAX_SHIFT_PX` of the centroid (trackpy's
        centroid is kept elsewhere: features at the border, overlapping rollers).
    """
    if np.ndim(image) != 2:
        raise InputError(f"image must be 2-D, got shape {np.shape(image)}")
    if shape not in ("frame", "free"):
        raise InputError(f"shape must be 'frame' or 'free', got {shape!r}")
    if not gain_adu_per_e >= 0:
        raise InputError(f"gain_adu_per_e must be >= 0, got {gain_adu_per_e}")
    if len(features) == 0:
        return features
    half = int(diameter) // 2 + 1
    radius0 = max(0.5, int(diameter) / 2 - 1.0)
    pixels = np.ascontiguousarray(image, dtype=np.float64)
    x0 = features["x"].to_numpy(np.float64)
    y0 = features["y"].to_numpy(np.float64)
    gain = float(gain_adu_per_e)
    iterations = int(max_iterations)
    start = np.zeros((len(x0), _N_PARAMS))
    start[:, 4:6] = radius0, _START_EDGE_PX
    # Step 1: free and unweighted; its residuals give the background variance.
    free_fit = _fit_discs(
        pixels, x0, y0, start, half, True, 0.0, 0.0, -1.0, iterations, MAX_SHIFT_PX
    )
    accepted = free_fit[:, 2] > 0
    if not accepted.any():
        return features
    # Steps 2-3 start from step 1 where it was accepted (from the centroid elsewhere).
    start = np.where(accepted[:, None], free_fit[:, 5:], start)
    if shape == "frame":
        start[:, 4:6] = np.median(free_fit[accepted, 9:11], axis=0)
    residual_var = float(np.median(free_fit[accepted, 3]))
    noise_var = residual_var - gain * float(np.median(free_fit[accepted, 4]))
    if not weighted or noise_var < 0.25 * residual_var:
        # Uniform weights 1 / var (the slope test keeps its scale); also where the shot
        # noise implied by gain_adu_per_e would leave the background (almost) none.
        gain, noise_var = 0.0, residual_var
    # Floored for noise-free images, where the weights would be infinite.
    scale = max(1.0, float(np.median(np.abs(free_fit[accepted, 8]))))
    noise_var = max(noise_var, 1e-12 * scale**2)
    threshold = -1.0 if slope_test is None else float(slope_test)
    final = _fit_discs(
        pixels,
        x0,
        y0,
        start,
        half,
        shape == "free",
        noise_var,
        gain,
        threshold,
        iterations,
        MAX_SHIFT_PX,
    )
    keep = final[:, 2] > 0
    x = np.where(keep, final[:, 0], x0)
    y = np.where(keep, final[:, 1], y0)
    return features.assign(x=x, y=y)


@numba.njit(cache=True, nogil=True)
def _disc_model(dx, dy, p, jac):  # pragma: no cover - numba
    """Model value at offset (dx, dy) from the patch centre, its eight derivatives, and
    the disc's share ``amplitude x profile`` (its shot noise)."""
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
    jac[6] = dx
    jac[7] = dy
    disc = amplitude * profile
    return p[3] + p[6] * dx + p[7] * dy + disc, disc


@numba.njit(cache=True, nogil=True)
def _pixel_variance(disc, noise_var, gain):  # pragma: no cover - numba
    """Background variance plus the disc's shot noise (Poisson photo-electrons x gain)."""
    return max(noise_var + gain * max(disc, 0.0), 1e-12)


@numba.njit(cache=True, nogil=True)
def _weights(half, p, noise_var, gain, weights):  # pragma: no cover - numba
    """Inverse pixel variances of the model ``p``, in place on ``weights``."""
    spare = np.empty(_N_PARAMS)
    size = 2 * half + 1
    for i in range(size):
        for j in range(size):
            _, disc = _disc_model(j - half, i - half, p, spare)
            weights[i, j] = 1.0 / _pixel_variance(disc, noise_var, gain)


@numba.njit(cache=True, nogil=True)
def _cost_and_normal(patch, half, p, weights, free, jtj, jtr):  # pragma: no cover - numba
    """Weighted sum of squared residuals and the normal equations ``J^T W J``, ``J^T W r``.

    Only the parameters listed in ``free`` enter; the others get a zero column and a unit
    diagonal, so their step is zero.
    """
    jac = np.empty(_N_PARAMS)
    jtj[:, :] = 0.0
    jtr[:] = 0.0
    cost = 0.0
    size = 2 * half + 1
    for i in range(size):
        for j in range(size):
            value, _ = _disc_model(j - half, i - half, p, jac)
            weight = weights[i, j]
            residual = patch[i, j] - value
            cost += weight * residual * residual
            for ka in range(free.shape[0]):
                a = free[ka]
                jtr[a] += weight * jac[a] * residual
                for kb in range(ka + 1):
                    jtj[a, free[kb]] += weight * jac[a] * jac[free[kb]]
    for a in range(_N_PARAMS):
        for b in range(a):
            jtj[b, a] = jtj[a, b] = jtj[a, b] + jtj[b, a]
        if jtj[a, a] == 0.0:
            jtj[a, a] = 1.0  # a fixed parameter
    return cost


@numba.njit(cache=True, nogil=True)
def _levenberg_marquardt(patch, half, p, weights, free, max_iterations):  # pragma: no cover
    """Minimise the weighted squares over the free parameters, in place on ``p``."""
    jtj = np.empty((_N_PARAMS, _N_PARAMS))
    jtr = np.empty(_N_PARAMS)
    trial = np.empty(_N_PARAMS)
    trial_jtj = np.empty((_N_PARAMS, _N_PARAMS))
    trial_jtr = np.empty(_N_PARAMS)
    damping = 1e-3
    cost = _cost_and_normal(patch, half, p, weights, free, jtj, jtr)
    for _ in range(max_iterations):
        system = jtj.copy()
        for a in range(_N_PARAMS):
            system[a, a] += damping * (jtj[a, a] + 1e-12)
        step = np.linalg.solve(system, jtr)
        for a in range(_N_PARAMS):
            trial[a] = p[a] + step[a]
        if trial[5] <= 0.05 or trial[4] <= 0.0:
            damping *= 10.0
            continue
        trial_cost = _cost_and_normal(patch, half, trial, weights, free, trial_jtj, trial_jtr)
        if trial_cost < cost:
            small = abs(step[0]) < 1e-5 and abs(step[1]) < 1e-5
            p[:] = trial
            cost = trial_cost
            jtj[:, :] = trial_jtj
            jtr[:] = trial_jtr
            damping = max(damping / 10.0, 1e-9)
            if small:
                return cost
        else:
            damping *= 10.0
            if damping > 1e8:
                return cost  # no descent left: at the minimum to rounding
    return cost


@numba.njit(cache=True, nogil=True)
def _fit_discs(
    image, x, y, start, half, fit_shape, noise_var, gain, slope_test, max_iterations, max_shift
):  # pragma: no cover - numba
    """Fit every feature of one frame.

    ``start`` holds, a row a feature, the start parameters (offsets from the patch
    centre; a row with a non-positive amplitude: start from the centroid, the patch's
    darkest fifth as background and its peak above that, ``R`` and ``s`` of the row).
    ``noise_var`` 0 makes the fit unweighted, its cost the plain sum of squares; with
    ``slope_test >= 0`` a second fit adds the background plane and is kept where the
    chi-square drops by more than ``slope_test``. Returns an ``(n, 13)`` array: fitted x,
    y, accepted (1) or not (0); for an unweighted fit the residual variance (sum of
    squares / dof) and the disc's mean, ``sum(disc) / dof`` (the background variance is
    the first less ``gain`` times the second); the eight fitted parameters.
    """
    height, width = image.shape
    size = 2 * half + 1
    out = np.zeros((x.shape[0], 5 + _N_PARAMS))
    p = np.empty(_N_PARAMS)
    sloped = np.empty(_N_PARAMS)
    spare = np.empty(_N_PARAMS)
    weights = np.empty((size, size))
    jtj = np.empty((_N_PARAMS, _N_PARAMS))
    jtr = np.empty(_N_PARAMS)
    # Indices of the free parameters, without and with the background plane.
    free = np.array([0, 1, 2, 3, 4, 5]) if fit_shape else np.array([0, 1, 2, 3])
    free_slope = np.concatenate((free, np.array([6, 7])))
    unweighted = noise_var == 0.0
    fit_var = 1.0 if unweighted else noise_var
    fit_gain = 0.0 if unweighted else gain
    for n in range(x.shape[0]):
        out[n, 0] = x[n]
        out[n, 1] = y[n]
        ci = int(y[n] + 0.5)  # round half up (y >= -0.5 here, else rejected below)
        cj = int(x[n] + 0.5)
        if ci - half < 0 or cj - half < 0 or ci + half >= height or cj + half >= width:
            continue
        patch = image[ci - half : ci + half + 1, cj - half : cj + half + 1]
        p[:] = start[n]
        if p[2] <= 0.0:
            values = np.sort(patch.ravel())
            background = values[size * size // 5]
            p[0] = x[n] - cj
            p[1] = y[n] - ci
            p[2] = max(values[-1] - background, 1e-6)
            p[3] = background
            p[6] = 0.0
            p[7] = 0.0
        # Weights of the start (a converged fit in steps 2-3); then, for the slope test,
        # both models' chi-squares under the weights of the plain fit's result.
        _weights(half, p, fit_var, fit_gain, weights)
        chi2 = _levenberg_marquardt(patch, half, p, weights, free, max_iterations)
        if slope_test >= 0.0:
            if fit_gain != 0.0:
                _weights(half, p, fit_var, fit_gain, weights)
                chi2 = _cost_and_normal(patch, half, p, weights, free, jtj, jtr)
            sloped[:] = p
            chi2_sloped = _levenberg_marquardt(
                patch, half, sloped, weights, free_slope, max_iterations
            )
            if chi2 - chi2_sloped > slope_test:
                p[:] = sloped
        shift = math.hypot(p[0] + cj - x[n], p[1] + ci - y[n])
        inside = abs(p[0]) <= half and abs(p[1]) <= half
        if inside and shift <= max_shift and p[2] > 0 and p[4] < half:
            out[n, 0] = p[0] + cj
            out[n, 1] = p[1] + ci
            out[n, 2] = 1.0
            disc_sum = 0.0
            for i in range(size):
                for j in range(size):
                    _, disc = _disc_model(j - half, i - half, p, spare)
                    disc_sum += disc
            dof = size * size - free.shape[0]
            if unweighted:
                out[n, 3] = chi2 / dof
                out[n, 4] = disc_sum / dof
            out[n, 5:] = p
    return out

"""How a static localisation error enters the MSD and the heading autocorrelation.

A tracked position is the true one plus an independent error of variance ``sigma**2`` per
coordinate. :func:`noise_offset` is what it adds to the MSD at every lag >= 1 and
:func:`heading_noise_factors` the factor by which it lowers the VACF, lag by lag; the
estimate of ``sigma`` from a table is :func:`rollers.analysis.noise.localization_error`
(whose docstring gives the references). :mod:`rollers.analysis.correlations` corrects its
statistics with these; this module imports nothing else of the analysis but the lag-sum
engine, so neither imports the other in a cycle.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from rollers.analysis._lagsums import heading_rows

from rollers.core import InputError

#: Coordinates of a position (the MSD offset is 2 d sigma^2).
N_COORDINATES = 2


def noise_offset(sigma: float) -> float:
    """The constant ``2 d sigma**2`` that static error adds to the MSD at every lag >= 1."""
    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma >= 0):
        raise InputError(f"localization_error must be a finite number >= 0, got {sigma!r}")
    return 2 * N_COORDINATES * sigma**2


def heading_noise_factors(
    table: pd.DataFrame, sigma: float, lag_frames: int, n_lags: int
) -> np.ndarray:
    """Factor by which static error lowers the heading autocorrelation at each lag.

    A displacement ``d`` over ``lag_frames`` has its heading turned by an error of
    variance ``2 s`` with ``s = sigma^2 / |d_true|^2`` (first order in the error). Two
    headings with independent errors then have ``<cos(dtheta_1 - dtheta_2)>`` lowered by
    ``exp(-2 s)``; at lag ``k = lag_frames`` the two displacements share a position, their
    errors anticorrelate, and the factor is ``exp(-3 s)``; at lag 0 it is 1.
    ``|d_true|^2`` is the median measured ``|d|^2`` minus ``4 sigma^2``: per-displacement
    values would let the error in ``|d|`` itself (Jensen) overcorrect. Valid while ``s``
    is small (``2 sigma`` well below a typical displacement): a first-order correction,
    not a deconvolution.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames.
    sigma : float
        Static localisation error per coordinate (length unit).
    lag_frames : int
        Frames over which the velocities are taken.
    n_lags : int
        Number of lags (0 .. n_lags - 1) to return.

    Returns
    -------
    ndarray
        ``g[n]`` such that ``VACF_measured(n) = g[n] VACF_true(n)``.
    """
    offset = noise_offset(sigma)
    factors = np.ones(n_lags)
    if offset == 0 or n_lags < 2:
        return factors
    dx, dy, valid = heading_rows(table, int(lag_frames))
    squared = (dx**2 + dy**2)[valid]
    if len(squared) == 0:
        return factors
    true_squared = float(np.median(squared)) - offset
    if true_squared <= 0:
        raise InputError(
            f"localization_error {sigma:g} is as large as the typical displacement over "
            f"{lag_frames} frame(s): take velocities over more frames"
        )
    half_var = sigma**2 / true_squared
    factors[1:] = math.exp(-2 * half_var)
    if lag_frames < n_lags:
        factors[lag_frames] = math.exp(-3 * half_var)
    return factors

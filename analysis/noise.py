"""Static localisation error of tracked positions, and the MSD corrected for it.

A tracked position is the true one plus an error of variance ``sigma**2`` per coordinate,
independent from frame to frame. Every displacement then carries it twice, so the
measured MSD at every lag ``n >= 1`` exceeds the true one by the same constant
(Michalet, Phys. Rev. E 82, 041914, 2010; Savin & Doyle, Biophys. J. 88, 623, 2005):

    MSD_measured(n) = MSD_true(n) + 2 d sigma**2      (d = 2 coordinates)

At the first lags this offset dominates the MSD of slow particles and, for rollers moving
about one pixel per frame, makes the ~10 % excess at lag 1 seen on SNR-4 movies. Two
estimates of ``sigma`` from the tracked table alone, chosen by the kind of motion:

* ``"smooth"`` (self-propelled rollers, the default): the ``k``-th finite difference of the
  positions along a trajectory. A path that is smooth on the scale of a few frames
  contributes ``O(dt^k)`` to it, the white error ``sigma^2 C(2k, k)`` to its variance
  (the difference-based variance estimators of nonparametric regression: Gasser, Sroka &
  Jennen-Steinmetz, Biometrika 73, 625, 1986). Its scale is taken from the median absolute
  value, so that the rare large differences of collisions, hard-core hits or linking
  swaps do not count. Rotational diffusion alone reads ``v0 (8 D dt^3 / 210)^(1/2)``
  (rms; 0.022 um at 188 fps for k = 4). On simulated rollers at 188 fps (B l / v0 = 5,
  l = 20 um, posts at rho pi b^2 = 0.45-1.1) the 4th difference reads 0.02-0.03 um on
  noise-free tracks and ``sigma`` to within 3-7 % for ``sigma`` = 0.1-0.23 um. At 100 fps
  the turns near posts (rates up to B v0 / l = 60 /s) already read 0.07-0.10 um: the
  estimate is only as good as the frame rate resolves the turns.
* ``"diffusive"`` (Brownian particles): the intercept at lag 0 of a least-squares fit
  ``a + c1 n + c2 n^2`` of the measured MSD over the first lags (Michalet 2010); the true
  MSD has no constant term. Motion blur lowers this intercept by ``2 d D t_E / 3``
  (exposure ``t_E``), which the estimate then contains.

:func:`analysis.msd` subtracts ``2 d sigma^2`` when given ``localization_error=``.

The same error turns the heading of every measured displacement ``d`` (over ``k``
frames) by a random angle of variance ``2 sigma^2 / |d|^2``, so the heading
autocorrelation of :func:`analysis.vacf` drops by a constant factor at every lag >= 1
(a deeper one at lag ``k``, where two displacements share a position), and ``t_half``
shortens: +12 % in ``D_half`` on SNR-4 movies with 1-frame velocities.
:func:`rollers.analysis.static_error.heading_noise_factors` gives that factor lag by lag;
:func:`analysis.vacf` and :func:`analysis.angular_diffusivity` divide it out when given
``localization_error=``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from rollers.analysis.correlations import msd
from rollers.analysis.static_error import N_COORDINATES
from rollers.analysis.table import physical_units, validate_table

from rollers.core import InputError

_GAUSSIAN_MAD = 0.6744897501960817  # median |z| of a standard normal
_MOTIONS = ("smooth", "diffusive")


def localization_error(
    table: pd.DataFrame,
    *,
    motion: str = "smooth",
    order: int = 4,
    max_lag_frames: int = 4,
) -> float:
    """Static localisation error ``sigma`` per coordinate, from the tracked table itself.

    See the module docstring for both estimates, their assumptions and references.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames (tracked positions).
    motion : {"smooth", "diffusive"}
        ``"smooth"``: paths smooth over ``order`` frames (self-propelled rollers);
        ``"diffusive"``: Brownian particles.
    order : int
        Order ``k >= 2`` of the finite differences (``"smooth"`` only). Higher orders
        suppress the motion further but use ``k + 1`` consecutive frames.
    max_lag_frames : int
        Last lag of the MSD fit (``"diffusive"`` only), at least 3.

    Returns
    -------
    float
        ``sigma`` in the table's length unit; 0 (with a warning) when the diffusive fit's
        intercept is negative, i.e. the table shows no measurable static error.

    Examples
    --------
    >>> sigma = localization_error(tracks)                      # doctest: +SKIP
    >>> corrected = msd(tracks, localization_error=sigma)       # doctest: +SKIP
    """
    if motion not in _MOTIONS:
        raise InputError(f"motion must be 'smooth' or 'diffusive', got {motion!r}")
    table = physical_units(validate_table(table))
    if motion == "smooth":
        return _from_differences(table, _integer_at_least(order, 2, "order"))
    return _from_msd_intercept(table, _integer_at_least(max_lag_frames, 3, "max_lag_frames"))


def _from_differences(table: pd.DataFrame, order: int) -> float:
    validate_table(table)
    particle, frame = table["particle"].to_numpy(), table["frame"].to_numpy()
    consecutive = (particle[order:] == particle[:-order]) & (
        frame[order:] - frame[:-order] == order
    )
    if not consecutive.any():
        raise InputError(
            f"localization_error needs trajectories with {order + 1} consecutive frames; "
            "the table has none"
        )
    differences = np.concatenate(
        [np.diff(table[c].to_numpy(np.float64), n=order)[consecutive] for c in ("x", "y")]
    )
    spread = np.median(np.abs(differences)) / _GAUSSIAN_MAD
    return float(spread / math.sqrt(math.comb(2 * order, order)))


def _from_msd_intercept(table: pd.DataFrame, max_lag: int) -> float:
    curve = msd(table, max_lag_frames=max_lag)
    curve = curve.loc[curve["lag_frames"] >= 1]
    if len(curve) < 3:
        raise InputError(
            f"localization_error needs pairs at 3 lags up to {max_lag} frames; "
            f"the table has them at {len(curve)}"
        )
    lags = curve["lag_frames"].to_numpy(np.float64)
    design = np.column_stack([np.ones_like(lags), lags, lags**2])
    offset = float(np.linalg.lstsq(design, curve["msd"].to_numpy(), rcond=None)[0][0])
    if offset < 0:
        warnings.warn(
            f"the MSD extrapolates to {offset:.3g} {table.attrs['length_unit']}^2 at lag 0: "
            "no measurable static localisation error, returning 0",
            stacklevel=3,
        )
        return 0.0
    return math.sqrt(offset / (2 * N_COORDINATES))


def _integer_at_least(value, minimum: int, name: str) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)

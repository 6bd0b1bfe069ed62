"""Statistics across tables at several obstacle densities: D versus rho (Fig. 2b)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from rollers.analysis.correlations import AngularDiffusivity, angular_diffusivity

from rollers.core import InputError


@dataclass(frozen=True)
class LinearFit:
    """``y = intercept + slope x``, with 1-sd errors of both parameters.

    ``weighted`` tells whether the points were weighted by ``1 / sd^2`` (their error bars
    taken as known); otherwise the errors come from the scatter of the residuals.
    """

    slope: float
    intercept: float
    slope_sd: float
    intercept_sd: float
    weighted: bool

    def __call__(self, x):
        return self.intercept + self.slope * np.asarray(x, dtype=np.float64)


def linear_fit(x, y, sd=None) -> LinearFit:
    """Least-squares straight line; weighted by ``1/sd^2`` when every ``sd`` is finite and > 0."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    weighted = False
    w = np.ones_like(x)
    if sd is not None:
        s = np.asarray(sd, dtype=np.float64)[ok]
        if len(s) and np.all(np.isfinite(s) & (s > 0)):
            w, weighted = 1.0 / s**2, True
    if len(x) < 2 or np.ptp(x) == 0:
        raise InputError("a linear fit needs at least two distinct x values")
    design = np.stack((np.ones_like(x), x), axis=1)
    normal = design.T @ (w[:, None] * design)
    coef = np.linalg.solve(normal, design.T @ (w * y))
    cov = np.linalg.inv(normal)
    if not weighted:
        dof = len(x) - 2
        resid = y - design @ coef
        cov = cov * (resid @ resid / dof) if dof > 0 else cov * math.nan
    return LinearFit(
        slope=float(coef[1]),
        intercept=float(coef[0]),
        slope_sd=float(math.sqrt(cov[1, 1])) if np.isfinite(cov[1, 1]) else math.nan,
        intercept_sd=float(math.sqrt(cov[0, 0])) if np.isfinite(cov[0, 0]) else math.nan,
        weighted=weighted,
    )


def diffusivity_vs_density(
    items: Iterable[tuple[float, object]],
    *,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> tuple[pd.DataFrame, LinearFit]:
    """Angular diffusivity versus reduced obstacle density, with a linear fit (Fig. 2b).

    Parameters
    ----------
    items : iterable of (rho_pi_b2, data)
        ``data`` is a trajectory table (its D is measured, with a bootstrap over
        trajectories), an :class:`AngularDiffusivity`, a number ``D`` or a pair
        ``(D, D_sd)``.
    n_bootstrap, seed
        For the tables.

    Returns
    -------
    frame : DataFrame
        ``rho_pi_b2``, ``D`` (= ``D_half``, the paper's), ``D_sd``, ``D_fit``, ``D_fit_sd``,
        sorted by density.
    fit : LinearFit
        ``D = intercept + slope * rho_pi_b2``, weighted by the error bars when all are known.
    """
    rows = []
    for rho, data in items:
        if isinstance(data, pd.DataFrame):
            data = angular_diffusivity(data, n_bootstrap=n_bootstrap, seed=seed)
        if isinstance(data, AngularDiffusivity):
            rows.append((rho, data.D_half, data.D_half_sd, data.D_fit, data.D_fit_sd))
        elif isinstance(data, tuple | list) and len(data) == 2:
            rows.append((rho, float(data[0]), float(data[1]), math.nan, math.nan))
        else:
            rows.append((rho, float(data), math.nan, math.nan, math.nan))
    if not rows:
        raise InputError("diffusivity_vs_density needs at least one (density, data) pair")
    frame = pd.DataFrame(rows, columns=["rho_pi_b2", "D", "D_sd", "D_fit", "D_fit_sd"])
    frame = frame.sort_values("rho_pi_b2", kind="stable").reset_index(drop=True)
    fit = linear_fit(frame["rho_pi_b2"], frame["D"], frame["D_sd"])
    return frame, fit

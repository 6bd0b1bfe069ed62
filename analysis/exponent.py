"""The MSD exponent: local slope alpha(t) (Fig. 3b) and the paper's windowed fits (Fig. 2d)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rollers.core import InputError, check_positive


def local_exponent(t, msd, window: float = 0.2, min_points: int = 3) -> np.ndarray:
    """Local exponent ``alpha(t) = d log MSD / d log t`` from sliding log-log fits (Fig. 3b).

    At each ``t_i`` a straight line is fitted (least squares) to ``log MSD`` versus
    ``log t`` over the samples with ``|log10 t - log10 t_i| <= window / 2``; alpha is its
    slope. Works on linear (all lags) and log-spaced grids alike, in O(n).

    Parameters
    ----------
    t, msd : array
        Times and MSD; samples with ``t <= 0`` or ``msd <= 0`` are ignored.
    window : float
        Full width of the fitting window in decades of ``t``.
    min_points : int
        Fewer samples in a window give NaN.

    Returns
    -------
    ndarray
        alpha at each input sample (NaN where it cannot be estimated).
    """
    t = np.asarray(t, dtype=np.float64)
    m = np.asarray(msd, dtype=np.float64)
    if t.shape != m.shape or t.ndim != 1:
        raise InputError("t and msd must be 1-d arrays of the same length")
    check_positive("window", window)
    alpha = np.full(t.shape, np.nan)
    ok = np.flatnonzero((t > 0) & (m > 0) & np.isfinite(t) & np.isfinite(m))
    if len(ok) < min_points:
        return alpha
    order = ok[np.argsort(t[ok], kind="stable")]
    lx = np.log10(t[order])
    ly = np.log(m[order]) / math.log(10.0)
    lo = np.searchsorted(lx, lx - window / 2 * (1 + 1e-12), side="left")
    hi = np.searchsorted(lx, lx + window / 2 * (1 + 1e-12), side="right")
    lx = lx - lx.mean()  # centred: better conditioned cumulative sums
    ly = ly - ly.mean()
    cx = np.concatenate(([0.0], np.cumsum(lx)))
    cy = np.concatenate(([0.0], np.cumsum(ly)))
    cxx = np.concatenate(([0.0], np.cumsum(lx * lx)))
    cxy = np.concatenate(([0.0], np.cumsum(lx * ly)))
    n = (hi - lo).astype(np.float64)
    sx = cx[hi] - cx[lo]
    sy = cy[hi] - cy[lo]
    sxx = cxx[hi] - cxx[lo]
    sxy = cxy[hi] - cxy[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        var = sxx - sx * sx / n
        slope = (sxy - sx * sy / n) / var
    slope[(n < min_points) | ~(var > 1e-12 * np.maximum(sxx, 1.0))] = np.nan
    alpha[order] = slope
    return alpha


@dataclass(frozen=True)
class WindowedExponent:
    """The paper's alpha (Fig. 2d): mean and sd of power-law fits in consecutive windows.

    ``windows`` has one row per window: ``tau_start``, ``tau_end`` (reduced time
    ``v0 t / (2 b)``), ``alpha`` and ``n_points``. Unpacks as
    ``alpha, alpha_sd, windows = windowed_exponent(...)``.
    """

    alpha: float
    alpha_sd: float
    windows: pd.DataFrame
    width: float
    start: float

    def __iter__(self):
        return iter((self.alpha, self.alpha_sd, self.windows))


def windowed_exponent(
    t,
    msd,
    v0: float,
    b: float,
    n_windows: int = 7,
    width: float = 50.0,
    start: float | None = None,
    min_points: int = 3,
) -> WindowedExponent:
    """alpha as in Fig. 2d: independent power-law fits in ``n_windows`` consecutive windows.

    The paper fits ``Delta r^2 ~ t^alpha`` in 7 intervals of width ``v0 t / (2 b) = 50``
    and reports the mean of the exponents, with 1 sd (here the sample sd, ddof = 1) as
    the error bar.

    Parameters
    ----------
    t, msd : array
        MSD curve (e.g. from :func:`analysis.msd`); ``t`` in the unit of ``b / v0``.
    v0 : float
        Typical speed (peak of the speed PDF).
    b : float
        Post radius, in the length unit of the MSD.
    n_windows : int
        Number of consecutive windows.
    width : float
        Width of each window in reduced time ``v0 t / (2 b)``.
    start : float, optional
        Reduced time where the first window begins. The paper shows its range only as a
        shaded band; the default, 10 (about 5 crossings of a post at ``v0``), is an
        assumption past the ballistic regime.
    min_points : int
        Windows with fewer MSD samples are left out (and so are windows past the data).

    Returns
    -------
    WindowedExponent
        NaN alpha when no window can be fitted; NaN sd with a single window.
    """
    v0 = check_positive("v0", v0)
    b = check_positive("b", b)
    width = check_positive("width", width)
    if int(n_windows) != n_windows or n_windows < 1:
        raise InputError(f"n_windows must be a positive integer, got {n_windows!r}")
    start = 10.0 if start is None else float(start)
    t = np.asarray(t, dtype=np.float64)
    m = np.asarray(msd, dtype=np.float64)
    ok = (t > 0) & (m > 0) & np.isfinite(m)
    tau = v0 * t[ok] / (2 * b)
    lm = np.log(m[ok])
    rows = []
    for k in range(int(n_windows)):
        lo, hi = start + k * width, start + (k + 1) * width
        sel = (tau >= lo) & (tau <= hi)
        n = int(sel.sum())
        if n < min_points or tau.max(initial=0.0) < hi:
            rows.append((lo, hi, math.nan, n))
            continue
        slope = np.polyfit(np.log(tau[sel]), lm[sel], 1)[0]
        rows.append((lo, hi, float(slope), n))
    windows = pd.DataFrame(rows, columns=["tau_start", "tau_end", "alpha", "n_points"])
    fitted = windows["alpha"].dropna().to_numpy()
    alpha = float(fitted.mean()) if len(fitted) else math.nan
    sd = float(fitted.std(ddof=1)) if len(fitted) > 1 else math.nan
    return WindowedExponent(alpha, sd, windows, width, start)

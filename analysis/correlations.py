"""Time-averaged MSD and heading autocorrelation, and the angular diffusivity (Figs. 2b-c).

Every average here runs over all time origins of all trajectories and weights each pair
of samples equally (the ensemble average of trackpy's ``emsd`` for equal-length,
gap-free trajectories). Missing frames are masked, never interpolated: a pair exists only
when both of its frames are present. The sums are FFT correlations, O(S log S) for a
trajectory spanning S frames (see :mod:`analysis._lagsums`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from rollers.analysis._lagsums import LagSums, lag_sums
from rollers.analysis.static_error import heading_noise_factors, noise_offset
from rollers.analysis.table import frame_times, physical_units, validate_table

from rollers.core import InputError

_PRECISIONS = {"double": np.float64, "single": np.float32}


def msd(
    table: pd.DataFrame,
    lags: str | np.ndarray = "all",
    max_lag_frames: int | None = None,
    *,
    points_per_decade: int = 20,
    localization_error: float | None = None,
    progress: bool | None = False,
) -> pd.DataFrame:
    """Mean squared displacement over all time origins and trajectories (Fig. 2c).

    ``MSD(n) = sum |r_{i+n} - r_i|^2 / n_pairs(n)`` over every pair of present frames
    ``n`` apart in every trajectory; FFT-based, O(S log S) per trajectory, gap-aware.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames (for log-sampled simulation output use
        :func:`msd_from_origin`).
    lags : "all", "log" or array of int
        Every lag ``0 .. max_lag_frames``, about ``points_per_decade`` log-spaced lags per
        decade from 1, or the given lags (in frames).
    max_lag_frames : int, optional
        Largest lag (default: the longest trajectory's span - 1).
    points_per_decade : int
        Density of the ``"log"`` lags.
    localization_error : float, optional
        Static localisation error ``sigma`` per coordinate (length unit), e.g. from
        :func:`analysis.localization_error`: ``2 d sigma**2`` is subtracted at every lag
        >= 1 (:mod:`analysis.noise`), and ``sigma`` recorded in ``attrs``.
    progress : bool or None
        tqdm bar over FFT batches (None: only on a terminal).

    Returns
    -------
    DataFrame
        ``lag_frames``, ``t`` (``time_unit``), ``msd`` (``length_unit**2``) and ``n_pairs``;
        lags without a pair are dropped. ``attrs`` carry the units.
    """
    table = _check_uniform(table, "msd")
    offset = None if localization_error is None else noise_offset(localization_error)
    sums = lag_sums(table, ("msd",), max_lag=_max_lag(max_lag_frames), progress=progress)
    out = _frame(sums["msd"], table, "msd", _select_lags(lags, sums["msd"], points_per_decade))
    return out if offset is None else _subtract_noise(out, offset, localization_error)


def vacf(
    table: pd.DataFrame,
    max_lag_frames: int | None = None,
    lag_frames: int = 1,
    *,
    precision: str = "double",
    localization_error: float | None = None,
    progress: bool | None = False,
) -> pd.DataFrame:
    """Heading autocorrelation ``VACF(t) = <v^(t0) . v^(t0 + t)>`` (Fig. 2b inset).

    ``v^`` is the unit vector of the displacement over ``lag_frames``; the average runs
    over all origins ``t0`` and all trajectories, with pairs only where both velocities
    exist (gap-aware) and the speed is non-zero.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames.
    max_lag_frames : int, optional
        Largest lag (default: all lags).
    lag_frames : int
        Frames over which each velocity is taken.
    precision : {"double", "single"}
        Precision of the transforms; "single" halves their cost, with absolute errors
        below ~1e-6 (the headings are unit vectors).
    localization_error : float, optional
        Static localisation error ``sigma`` per coordinate: the drop it causes at every
        lag >= 1 (:func:`analysis.static_error.heading_noise_factors`) is divided out.
    progress : bool or None
        tqdm bar over FFT batches.

    Returns
    -------
    DataFrame
        ``lag_frames``, ``t`` (``time_unit``), ``vacf`` (1 at lag 0) and ``n_pairs``.
    """
    table = _check_uniform(table, "vacf")
    if localization_error is not None:
        noise_offset(localization_error)  # validates before the transforms
    sums = lag_sums(
        table,
        ("vacf",),
        max_lag=_max_lag(max_lag_frames),
        lag_frames=lag_frames,
        vacf_dtype=_dtype(precision),
        progress=progress,
    )
    out = _frame(sums["vacf"], table, "vacf", None)
    if localization_error is None:
        return out
    return _divide_heading_noise(out, table, localization_error, lag_frames)


def msd_vacf(
    table: pd.DataFrame,
    max_lag_frames: int | None = None,
    lag_frames: int = 1,
    *,
    lags: str | np.ndarray = "all",
    points_per_decade: int = 20,
    precision: str = "double",
    localization_error: float | None = None,
    progress: bool | None = False,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`msd` and :func:`vacf` in one pass over the table (shared dense grids).

    ``localization_error`` corrects both, as in :func:`msd` and :func:`vacf`.
    """
    table = _check_uniform(table, "msd")
    offset = None if localization_error is None else noise_offset(localization_error)
    sums = lag_sums(
        table,
        ("msd", "vacf"),
        max_lag=_max_lag(max_lag_frames),
        lag_frames=lag_frames,
        vacf_dtype=_dtype(precision),
        progress=progress,
    )
    chosen = _select_lags(lags, sums["msd"], points_per_decade)
    msd_frame = _frame(sums["msd"], table, "msd", chosen)
    vacf_frame = _frame(sums["vacf"], table, "vacf", None)
    if offset is not None:
        msd_frame = _subtract_noise(msd_frame, offset, localization_error)
        vacf_frame = _divide_heading_noise(vacf_frame, table, localization_error, lag_frames)
    return msd_frame, vacf_frame


@dataclass(frozen=True)
class PerParticle:
    """A lag statistic of each trajectory (time average over its own origins).

    ``value[p, n]`` is the statistic of trajectory ``particle[p]`` at lag
    ``lag_frames[n]`` (NaN without a pair), from ``n_pairs[p, n]`` pairs.
    """

    particle: np.ndarray
    lag_frames: np.ndarray
    t: np.ndarray
    value: np.ndarray
    n_pairs: np.ndarray

    def ensemble(self) -> np.ndarray:
        """Pair-weighted average over trajectories (what :func:`msd`/:func:`vacf` return)."""
        total = np.nansum(self.value * self.n_pairs, axis=0)
        count = self.n_pairs.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def msd_per_particle(table: pd.DataFrame, max_lag_frames: int) -> PerParticle:
    """Time-averaged MSD of each trajectory for lags ``0 .. max_lag_frames``.

    For error bars from the spread over independent trajectories, and bootstraps.
    """
    table = _check_uniform(table, "msd")
    sums = lag_sums(table, ("msd",), max_lag=max_lag_frames, keep=int(max_lag_frames) + 1)
    return _per_particle(sums["msd"], table)


def vacf_per_particle(table: pd.DataFrame, max_lag_frames: int, lag_frames: int = 1) -> PerParticle:
    """Time-averaged heading autocorrelation of each trajectory (see :func:`vacf`)."""
    table = _check_uniform(table, "vacf")
    sums = lag_sums(
        table,
        ("vacf",),
        max_lag=max_lag_frames,
        lag_frames=lag_frames,
        keep=int(max_lag_frames) + 1,
    )
    return _per_particle(sums["vacf"], table)


def emsd(table: pd.DataFrame, max_lag_frames: int = 100) -> pd.DataFrame:
    """trackpy's ensemble MSD: trajectories weighted by their independent measurements.

    :func:`trackpy.emsd` averages the time-averaged MSD of each trajectory with the weight
    of its effective number of statistically independent measurements (Qian, Sheetz &
    Elson, Biophys. J. 60, 910 (1991), eq. B4; corrected for gaps as trackpy does), where
    :func:`msd` weights every displacement pair equally. Both estimate the same MSD; they
    differ by the statistics of the sample (about 1-2% on 30 trajectories of 80 frames).
    This function reproduces ``trackpy.emsd(tracks, mpp=pixel_size, fps=fps)`` to rounding.

    Parameters
    ----------
    table : DataFrame
        Trajectory table with uniform frames.
    max_lag_frames : int
        Largest lag (trackpy's ``max_lagtime``, default 100).

    Returns
    -------
    DataFrame
        ``lag_frames`` (>= 1), ``t`` (``time_unit``), ``msd`` (``length_unit**2``) and
        ``n_independent`` (the summed weights).
    """
    table = _check_uniform(table, "emsd")
    max_lag = int(max_lag_frames)
    if max_lag < 1:
        raise InputError(f"max_lag_frames must be >= 1, got {max_lag_frames!r}")
    per = msd_per_particle(table, max_lag)
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    starts = np.r_[0, np.flatnonzero(np.diff(particle)) + 1]
    stops = np.r_[starts[1:], len(particle)]
    span = (frame[stops - 1] - frame[starts] + 1).astype(np.float64)
    rows = (stops - starts).astype(np.float64)
    lags = np.arange(1, max_lag + 1, dtype=np.float64)
    value = per.value[:, 1 : max_lag + 1]
    weight = _independent_measurements(span[:, None], lags[None, :]) * (rows / span)[:, None]
    exists = lags[None, :] <= np.minimum(max_lag, span - 1)[:, None]  # trackpy's rows
    weight = np.where(exists, weight, 0.0)
    wanted = weight.sum(axis=1, keepdims=True)
    weight = np.where(np.isfinite(value), weight, 0.0)
    got = weight.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(got > 0, weight * wanted / np.where(got > 0, got, 1), 0.0)
        total = np.nansum(np.where(np.isfinite(value), value, 0.0) * weight, axis=0)
        norm = weight.sum(axis=0)
        result = np.where(norm > 0, total / norm, np.nan)
    present = exists.any(axis=0)
    out = pd.DataFrame(
        {
            "lag_frames": lags[present].astype(np.int64),
            "t": lags[present] * float(table.attrs["dt"]),
            "msd": result[present],
            "n_independent": norm[present],
        }
    )
    out.attrs = _units(table, "msd")
    return out


def _independent_measurements(n: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Qian et al. (1991) eq. B4: independent measurements of the MSD at ``lag`` from ``n``
    positions (trackpy.motion._msd_N)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        long = 1 / (
            1 + ((n - lag) ** 3 + 5 * lag - 4 * (n - lag) ** 2 * lag - n) / (6 * (n - lag) * lag**2)
        )
        short = 6 * (n - lag) ** 2 * lag / (2 * n - lag + 4 * n * lag**2 - 5 * lag**3)
    return np.where(lag > n / 2, long, short)


def msd_from_origin(table: pd.DataFrame) -> pd.DataFrame:
    """MSD from each trajectory's first sample only, for log-sampled simulation tables.

    ``MSD(t) = < |r(t0 + t) - r(t0)|^2 >`` with ``t0`` each particle's first time, averaged
    over the particles sampled at the same ``t`` (column ``t``, or ``frame * dt`` for a
    uniform table). Use it where :func:`msd` cannot: tables with ``attrs["uniform"]`` False.

    Returns
    -------
    DataFrame
        ``t`` (> 0, ``time_unit``), ``msd`` (``length_unit**2``) and ``n`` (particles).
    """
    table = physical_units(validate_table(table))
    particle = table["particle"].to_numpy()
    times = frame_times(table)
    first = np.r_[0, np.flatnonzero(np.diff(particle)) + 1]
    counts = np.diff(np.r_[first, len(particle)])
    origin = np.repeat(first, counts)
    x = table["x"].to_numpy(dtype=np.float64)
    y = table["y"].to_numpy(dtype=np.float64)
    elapsed = times - times[origin]
    sq = (x - x[origin]) ** 2 + (y - y[origin]) ** 2
    keep = elapsed > 0
    if not keep.any():
        raise InputError("no particle has a sample after its first one")
    # Equal times up to rounding (float times from log-spaced output): 12 significant digits.
    distinct, index = np.unique(elapsed[keep], return_inverse=True)
    rounded = np.array([float(f"{v:.12g}") for v in distinct])
    groups, merged = np.unique(rounded, return_inverse=True)
    inverse = merged[index]
    n = np.bincount(inverse)
    total = np.bincount(inverse, weights=sq[keep])
    out = pd.DataFrame({"t": groups, "msd": total / n, "n": n.astype(np.int64)})
    out.attrs = _units(table, "msd_from_origin")
    return out


@dataclass(frozen=True)
class AngularDiffusivity:
    """Angular diffusivity from the heading autocorrelation (Fig. 2b).

    Attributes
    ----------
    D_half : float
        ``1 / t_half``, with ``t_half`` where the VACF first falls to 1/2 (the paper's
        definition). For ``VACF = exp(-D t)``, ``D_half = D / ln 2``.
    D_fit : float
        Decay rate of an exponential fitted to the initial decay of the VACF (equals
        ``D`` for ``exp(-D t)``).
    D_half_sd, D_fit_sd : float
        1 sd over a bootstrap of the trajectories (NaN without bootstrap).
    t_half : float
        First half-decorrelation time (``time_unit``).
    fit_t_max : float
        End of the fitted range.
    n_trajectories, n_bootstrap : int
    time_unit : str
        ``D`` is in 1 / ``time_unit``.
    """

    D_half: float
    D_half_sd: float
    D_fit: float
    D_fit_sd: float
    t_half: float
    fit_t_max: float
    n_trajectories: int
    n_bootstrap: int
    time_unit: str

    @property
    def D(self) -> float:
        """The paper's D: ``D_half``."""
        return self.D_half

    def as_dict(self) -> dict:
        return asdict(self)


def angular_diffusivity(
    data: pd.DataFrame | tuple[np.ndarray, np.ndarray],
    *,
    n_bootstrap: int = 200,
    seed: int | np.random.Generator | None = 0,
    lag_frames: int = 1,
    fit_until: float = math.exp(-1.0),
    precision: str = "double",
    localization_error: float | None = None,
) -> AngularDiffusivity:
    """Angular diffusivity ``D`` from where the heading autocorrelation decays (Fig. 2b).

    Parameters
    ----------
    data : DataFrame or (t, vacf)
        A trajectory table (its VACF is computed, and errors bootstrapped over
        trajectories), a DataFrame with columns ``t`` and ``vacf`` (e.g. from :func:`vacf`;
        no error bars) or a pair of arrays.
    n_bootstrap : int
        Bootstrap replicates over trajectories (table input only; 0 for none).
    seed : int or Generator
        Seed of the bootstrap.
    lag_frames : int
        Frames over which the velocities are taken (table input).
    fit_until : float
        ``D_fit`` is the least-squares decay rate of ``ln VACF`` over lags from 1 to the
        last lag before the VACF first falls below ``fit_until`` (default ``1/e``). The
        intercept is free, so a drop at the first lag (localisation noise) does not bias it.
    precision : {"double", "single"}
        Precision of the VACF transforms (table input).
    localization_error : float, optional
        Static localisation error per coordinate (table input): the VACF is corrected
        for the heading noise it causes before ``t_half`` is read (see :func:`vacf`).

    Returns
    -------
    AngularDiffusivity
    """
    if not 0 < fit_until < 1:
        raise InputError(f"fit_until must be in (0, 1), got {fit_until}")
    if isinstance(data, pd.DataFrame) and "x" in data:
        if localization_error is not None:
            noise_offset(localization_error)
        return _diffusivity_of_table(
            physical_units(data),
            n_bootstrap,
            seed,
            lag_frames,
            fit_until,
            _dtype(precision),
            localization_error,
        )
    if isinstance(data, pd.DataFrame):
        if not {"t", "vacf"} <= set(data.columns):
            raise InputError("a VACF frame needs columns 't' and 'vacf'")
        t = data["t"].to_numpy(dtype=np.float64)
        c = data["vacf"].to_numpy(dtype=np.float64)
        unit = data.attrs.get("time_unit", "")
    else:
        t, c = (np.asarray(a, dtype=np.float64) for a in data)
        unit = ""
    if t.shape != c.shape or t.ndim != 1 or len(t) < 2:
        raise InputError("t and vacf must be 1-d arrays of equal length >= 2")
    t_half = half_time(t, c)
    d_fit, t_fit = _fit_rate(t, c, fit_until)
    return AngularDiffusivity(
        D_half=1.0 / t_half if t_half > 0 else math.nan,
        D_half_sd=math.nan,
        D_fit=d_fit,
        D_fit_sd=math.nan,
        t_half=t_half,
        fit_t_max=t_fit,
        n_trajectories=0,
        n_bootstrap=0,
        time_unit=unit,
    )


def half_time(t: np.ndarray, vacf_values: np.ndarray, level: float = 0.5) -> float:
    """First time the curve falls to ``level``, interpolated (NaN if it never does).

    Interpolation is linear in ``ln VACF`` between the two samples around the crossing
    (exact for an exponential), linear in VACF if one of them is not positive.
    """
    t = np.asarray(t, dtype=np.float64)
    c = np.asarray(vacf_values, dtype=np.float64)
    order = np.argsort(t)
    t, c = t[order], c[order]
    ok = np.isfinite(c)
    t, c = t[ok], c[ok]
    below = np.flatnonzero(c <= level)
    if len(below) == 0:
        return math.nan
    k = int(below[0])
    if k == 0 or c[k] == level:
        return float(t[k])
    c0, c1 = c[k - 1], c[k]
    if c1 > 0:
        frac = (math.log(level) - math.log(c0)) / (math.log(c1) - math.log(c0))
    else:
        frac = (level - c0) / (c1 - c0)
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def _fit_rate(t: np.ndarray, c: np.ndarray, fit_until: float) -> tuple[float, float]:
    pos = t > 0
    t, c = t[pos], c[pos]
    if len(t) == 0:
        return math.nan, math.nan
    below = np.flatnonzero(~(c >= fit_until))
    end = int(below[0]) if len(below) else len(t)
    end = max(end, 2)  # at least two points
    tt, cc = t[:end], c[:end]
    good = cc > 0
    if good.sum() < 2:
        return math.nan, math.nan
    slope = np.polyfit(tt[good], np.log(cc[good]), 1)[0]
    return float(-slope), float(tt[good][-1])


def _diffusivity_of_table(table, n_bootstrap, seed, lag_frames, fit_until, dtype, sigma=None):
    table = _check_uniform(table, "vacf")
    dt = float(table.attrs["dt"])
    keep = 512
    while True:
        sums = lag_sums(table, ("vacf",), lag_frames=lag_frames, keep=keep, vacf_dtype=dtype)
        v = sums["vacf"]
        factors = _heading_factors(table, sigma, lag_frames, len(v.ratio()))
        curve = v.ratio() / factors
        t = np.arange(len(curve)) * dt
        t_half = half_time(t, curve)
        d_fit, t_fit = _fit_rate(t, curve, fit_until)
        needed = max(
            (t_half if np.isfinite(t_half) else 0.0) / dt,
            (t_fit if np.isfinite(t_fit) else 0.0) / dt,
        )
        # Keep room for bootstrap replicates that cross later than the full sample.
        if 3 * needed + 8 <= keep or keep >= len(curve):
            break
        keep = int(min(len(curve), 4 * needed + 16))
    d_half_sd = d_fit_sd = math.nan
    n_traj = len(v.particle)
    if n_bootstrap and n_traj > 1:
        rng = np.random.default_rng(seed)
        k = v.per_particle.shape[1]
        weights = rng.multinomial(n_traj, np.full(n_traj, 1.0 / n_traj), size=n_bootstrap)
        num = weights @ v.per_particle
        cnt = weights @ v.per_pairs
        with np.errstate(invalid="ignore", divide="ignore"):
            curves = np.where(cnt > 0, num / np.maximum(cnt, 1), np.nan) / factors[:k]
        tk = np.arange(k) * dt
        halves = np.array([half_time(tk, cb) for cb in curves])
        fits = np.array([_fit_rate(tk, cb, fit_until)[0] for cb in curves])
        with np.errstate(divide="ignore"):
            d_halves = 1.0 / halves
        d_half_sd = _nanstd(d_halves)
        d_fit_sd = _nanstd(fits)
    return AngularDiffusivity(
        D_half=1.0 / t_half if t_half > 0 else math.nan,
        D_half_sd=d_half_sd,
        D_fit=d_fit,
        D_fit_sd=d_fit_sd,
        t_half=t_half,
        fit_t_max=t_fit,
        n_trajectories=n_traj,
        n_bootstrap=int(n_bootstrap) if n_traj > 1 else 0,
        time_unit=str(table.attrs["time_unit"]),
    )


def _heading_factors(table, sigma, lag_frames, n_lags) -> np.ndarray:
    if sigma is None:
        return np.ones(n_lags)
    return heading_noise_factors(table, sigma, lag_frames, n_lags)


def _nanstd(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


def _check_uniform(table: pd.DataFrame, what: str) -> pd.DataFrame:
    table = physical_units(validate_table(table))
    if not table.attrs["uniform"]:
        raise InputError(
            f"{what} needs uniformly spaced frames; this table is log-sampled "
            "(attrs['uniform'] is False): use analysis.msd_from_origin"
        )
    return table


def _dtype(precision: str):
    if precision not in _PRECISIONS:
        raise InputError(f"precision must be 'double' or 'single', got {precision!r}")
    return _PRECISIONS[precision]


def _max_lag(max_lag_frames):
    if max_lag_frames is None:
        return None
    if int(max_lag_frames) != max_lag_frames or max_lag_frames < 0:
        raise InputError(f"max_lag_frames must be an integer >= 0, got {max_lag_frames!r}")
    return int(max_lag_frames)


def _select_lags(lags, sums: LagSums, points_per_decade: int) -> np.ndarray | None:
    kmax = len(sums.total) - 1
    if isinstance(lags, str):
        if lags == "all":
            return None
        if lags == "log":
            if kmax < 1:
                return np.array([0])
            n = max(2, math.ceil(points_per_decade * math.log10(kmax)) + 1)
            return np.unique(np.rint(np.geomspace(1, kmax, n)).astype(np.int64))
        raise InputError(f"lags must be 'all', 'log' or an array of lags, got {lags!r}")
    chosen = np.unique(np.asarray(lags))
    if chosen.size == 0 or not np.issubdtype(chosen.dtype, np.number):
        raise InputError("lags must be a non-empty array of integers")
    if np.any(chosen != np.rint(chosen)) or chosen.min() < 0:
        raise InputError("lags must be integers >= 0 (frames)")
    chosen = chosen.astype(np.int64)
    return chosen[chosen <= kmax]


def _frame(sums: LagSums, table: pd.DataFrame, name: str, chosen) -> pd.DataFrame:
    lags = np.arange(len(sums.total)) if chosen is None else chosen
    pairs = sums.pairs[lags]
    values = sums.ratio()[lags]
    present = pairs > 0
    lags = lags[present]
    out = pd.DataFrame(
        {
            "lag_frames": lags.astype(np.int64),
            "t": lags * float(table.attrs["dt"]),
            name: values[present],
            "n_pairs": pairs[present].astype(np.int64),
        }
    )
    out.attrs = _units(table, name)
    return out


def _per_particle(sums: LagSums, table: pd.DataFrame) -> PerParticle:
    lags = np.arange(sums.per_particle.shape[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(
            sums.per_pairs > 0, sums.per_particle / np.maximum(sums.per_pairs, 1), np.nan
        )
    return PerParticle(
        particle=sums.particle,
        lag_frames=lags,
        t=lags * float(table.attrs["dt"]),
        value=value,
        n_pairs=sums.per_pairs.astype(np.int64),
    )


def _subtract_noise(frame: pd.DataFrame, offset: float, sigma: float) -> pd.DataFrame:
    moved = frame["lag_frames"].to_numpy() >= 1
    frame.loc[moved, "msd"] = frame.loc[moved, "msd"] - offset
    frame.attrs["localization_error"] = float(sigma)
    return frame


def _divide_heading_noise(frame, table, sigma: float, lag_frames: int) -> pd.DataFrame:
    lags = frame["lag_frames"].to_numpy()
    factors = heading_noise_factors(table, sigma, lag_frames, int(lags.max()) + 1)
    frame["vacf"] = frame["vacf"] / factors[lags]
    frame.attrs["localization_error"] = float(sigma)
    return frame


def _units(table: pd.DataFrame, quantity: str) -> dict:
    return {
        "quantity": quantity,
        "length_unit": table.attrs["length_unit"],
        "time_unit": table.attrs["time_unit"],
        "dt": table.attrs["dt"],
    }

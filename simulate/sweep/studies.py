"""Study-level analysis of sweep results: pooled curves, the alpha(rho, t) crossing
(paper Fig. 3b), the scaled-MSD collapse (Fig. 3c) and late-time exponents (Figs. 4b, 5b).

Statistical errors come from independent tasks: tasks that differ only by ``seed`` are
independent disorder realisations of one parameter point, and seeds are the jackknife
blocks (leaving one seed out of every point at once keeps the blocks independent).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rollers.core import InputError

SEED = "seed"
CURVE_COLUMNS = ("t", "msd", "msd_sem", "alpha", "alpha_sem", "n")
#: Column of task curves telling the MSD estimators apart (see simulate.sweep.tasks).
ESTIMATOR = "time_averaged"
# Percolation exponents of 2D continuum percolation (paper Fig. 3c).
NU = 4.0 / 3.0
BETA = 5.0 / 36.0


def point_columns(curves: pd.DataFrame) -> list[str]:
    """Parameter columns that define a parameter point (every scalar parameter but seed)."""
    skip = {*CURVE_COLUMNS, "task_id", SEED}
    return [c for c in curves.columns if c not in skip]


def select_estimator(curves: pd.DataFrame, time_averaged: bool = True) -> pd.DataFrame:
    """The task curves of one MSD estimator, without the estimator column.

    Tasks run with ``msd_dt`` carry two curves: the MSD from the origin (0) and the MSD
    averaged over time origins by the engine's correlator (1, :mod:`simulate.multitau`).
    Curves without the column are from-origin curves.
    """
    if ESTIMATOR not in curves:
        if time_averaged:
            raise InputError(
                "these sweep results have no time-averaged MSD (run the sweep with msd_dt)"
            )
        return curves
    chosen = curves[curves[ESTIMATOR] == int(time_averaged)]
    return chosen.drop(columns=ESTIMATOR).reset_index(drop=True)


def combine_estimators(curves: pd.DataFrame, t_switch: float | None = None) -> pd.DataFrame:
    """One curve per task: the MSD from the origin below ``t_switch``, the time-origin
    average from there on (default: from the first time-averaged lag, ``msd_dt``).

    The time average is the better estimator wherever it exists (many origins per
    roller); below its first lag only the log-sampled output from the origin resolves
    the ballistic flight. Curves without a time average are returned unchanged.
    """
    if ESTIMATOR not in curves:
        return curves
    averaged = select_estimator(curves, True)
    origin = select_estimator(curves, False)
    if t_switch is None:
        t_switch = float(averaged["t"].min())
    parts = [origin[origin["t"] < t_switch], averaged[averaged["t"] >= t_switch]]
    combined = pd.concat(parts, ignore_index=True)
    return combined.sort_values(["task_id", "t"], kind="stable").reset_index(drop=True)


def pool_curves(curves: pd.DataFrame, by: Sequence[str] | None = None) -> pd.DataFrame:
    """Pool the tasks (seeds) of each parameter point into one MSD and alpha(t) curve.

    The MSD is the mean over tasks; alpha(t) is :func:`analysis.local_exponent` of it. With
    three or more tasks the errors are their spread (standard error of the mean, and a
    leave-one-task-out jackknife for alpha); with fewer, the tasks' own (within-task)
    errors are combined as ``sqrt(sum sem_i^2) / k``.

    Parameters
    ----------
    curves : DataFrame
        Long table of :func:`simulate.sweep.collect_results`.
    by : list of str, optional
        Columns defining a point; default :func:`point_columns`.

    Returns
    -------
    DataFrame
        ``by`` columns, ``t``, ``msd``, ``msd_sem``, ``alpha``, ``alpha_sem``,
        ``n_tasks``.
    """
    from rollers.analysis import local_exponent

    by = list(point_columns(curves) if by is None else by)
    parts = []
    for key, group in curves.groupby(by, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)  # values keep their own types
        wide = group.pivot_table(index="t", columns="task_id", values="msd")
        if wide.isna().any().any():
            raise InputError(
                f"sweep tasks of point {dict(zip(by, key, strict=True))} "
                "are sampled at different times"
            )
        times = wide.index.to_numpy(dtype=float)
        msd_tasks = wide.to_numpy(dtype=float).T  # (task, time)
        msd, msd_sem, alpha, alpha_sem = _pool(
            times, msd_tasks, group, wide.columns, local_exponent
        )
        part = pd.DataFrame(
            {
                "t": times,
                "msd": msd,
                "msd_sem": msd_sem,
                "alpha": alpha,
                "alpha_sem": alpha_sem,
                "n_tasks": len(msd_tasks),
            }
        )
        for column, value in zip(by, key, strict=True):
            part.insert(0, column, value)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def _pool(times, msd_tasks, group, task_ids, local_exponent):
    k = len(msd_tasks)
    msd = msd_tasks.mean(axis=0)
    alpha = np.asarray(local_exponent(times, msd), dtype=float)
    if k >= 3:
        msd_sem = msd_tasks.std(axis=0, ddof=1) / np.sqrt(k)
        loo = (msd_tasks.sum(axis=0) - msd_tasks) / (k - 1)
        alpha_loo = np.array([local_exponent(times, m) for m in loo], dtype=float)
        alpha_sem = np.sqrt((k - 1) / k * ((alpha_loo - alpha_loo.mean(0)) ** 2).sum(0))
        return msd, msd_sem, alpha, alpha_sem
    within = {}
    for column in ("msd_sem", "alpha_sem"):
        if column in group:
            wide = group.pivot_table(index="t", columns="task_id", values=column, dropna=False)
            within[column] = np.sqrt((wide[task_ids].to_numpy(float) ** 2).sum(axis=1)) / k
        else:
            within[column] = np.full(len(times), np.nan)
    return msd, within["msd_sem"], alpha, within["alpha_sem"]


def alpha_at(
    pooled: pd.DataFrame, control: str, times: Sequence[float], window: float = 0.5
) -> pd.DataFrame:
    """alpha(control, t) at the given times (paper Fig. 3b).

    alpha is the slope of log MSD against log t fitted over ``window`` decades centred on
    each time (:func:`analysis.local_exponent` of the pooled MSD), interpolated linearly
    in log t. A half-decade window averages out most of the noise of the MSD's local
    slope at long times, where few rollers have moved far, while staying narrow next to
    the two decades over which the crossing is followed.

    Returns
    -------
    DataFrame
        Index: control values; columns: the times.
    """
    from rollers.analysis import local_exponent

    rows = {}
    for value, group in pooled.groupby(control, sort=True):
        t = group["t"].to_numpy(float)
        alpha = np.asarray(local_exponent(t, group["msd"].to_numpy(float), window=window))
        ok = np.isfinite(alpha)
        rows[value] = np.interp(np.log(times), np.log(t[ok]), alpha[ok])
    return pd.DataFrame.from_dict(rows, orient="index", columns=list(times)).sort_index()


@dataclass(frozen=True)
class Crossing:
    """Fixed point of the alpha(control, t) curves (paper Fig. 3b).

    Attributes
    ----------
    control_c, alpha_c : float
        Least-squares common point of the alpha(c, t) lines.
    control_c_err, alpha_c_err : float
        Jackknife (over seeds) standard errors; NaN with fewer than two seeds.
    pairs : DataFrame
        Crossing of the lines of each pair of times: ``t1``, ``t2``, ``control``,
        ``alpha`` (a diagnostic of how well the lines share one point).
    """

    control_c: float
    alpha_c: float
    control_c_err: float
    alpha_c_err: float
    pairs: pd.DataFrame


def alpha_crossing(
    curves: pd.DataFrame,
    control: str,
    times: Sequence[float],
    by: Sequence[str] | None = None,
    window: float = 0.5,
    n_near: int | None = 4,
) -> Crossing:
    """Locate where alpha(control, t) stops depending on t: the localisation transition.

    At each time alpha(c, t) is fitted by a straight line in the control c (alpha rises
    towards 1 on the diffusive side and falls towards 0 on the localised side, ever more
    steeply as t grows); the transition is the point closest, in least squares, to all
    the lines at once, refined once on the ``n_near`` control values nearest to it
    (paper: rho_c pi l^2 = 1.17, alpha_c = 0.60 +- 0.02 at B l/v0 = 100). Fitting lines
    over several densities, rather than locating sign changes between neighbouring
    densities, keeps the estimate stable against the noise of alpha at single points.

    Parameters
    ----------
    curves : DataFrame
        Long table of :func:`simulate.sweep.collect_results` (tasks, not pooled).
    control : str
        The swept column, e.g. ``"rho_pi_l2"`` or ``"phi"``.
    times : sequence of float
        Increasing times at which alpha is compared (in l/v0).
    by : list of str, optional
        Point columns (default: :func:`point_columns`).
    window : float
        Fitting window of alpha in decades of t (see :func:`alpha_at`).
    n_near : int or None
        After a first estimate from every control value, refit the lines on the
        ``n_near`` values nearest to it (None: no refinement).
    """
    times = sorted(float(t) for t in times)
    if len(times) < 2:
        raise InputError("alpha_crossing needs at least two times")
    estimate = _crossing_estimate(curves, control, times, by, window, n_near)
    seeds = sorted(curves[SEED].unique()) if SEED in curves else []
    errors = (np.nan, np.nan)
    if len(seeds) >= 2:
        loo = [
            _crossing_estimate(curves[curves[SEED] != s], control, times, by, window, n_near)
            for s in seeds
        ]
        values = np.array([[e[0], e[1]] for e in loo])
        n = len(seeds)
        errors = tuple(np.sqrt((n - 1) / n * ((values - values.mean(0)) ** 2).sum(0)))
    return Crossing(estimate[0], estimate[1], float(errors[0]), float(errors[1]), estimate[2])


def _crossing_estimate(curves, control, times, by, window, n_near):
    pooled = pool_curves(curves, by)
    alphas = alpha_at(pooled, control, times, window)
    control_c, alpha_c, pairs = _common_point(alphas, times)
    if n_near and np.isfinite(control_c) and len(alphas) > n_near:
        # alpha(c) is sigmoidal over a wide range: refit lines on the points nearest it.
        grid = alphas.index.to_numpy(float)
        near = np.argsort(np.abs(grid - control_c), kind="stable")[:n_near]
        control_c, alpha_c, pairs = _common_point(alphas.iloc[np.sort(near)], times)
    return control_c, alpha_c, pairs


def _common_point(alphas: pd.DataFrame, times: Sequence[float]):
    grid = alphas.index.to_numpy(float)
    centre = grid.mean()
    # alpha(c, t) ~ a_t + s_t (c - centre) near the transition, one line per time.
    fits = np.array([np.polyfit(grid - centre, alphas[t].to_numpy(), 1) for t in times])
    slopes, offsets = fits[:, 0], fits[:, 1]
    rows = []
    for i, j in itertools.combinations(range(len(times)), 2):
        if slopes[i] == slopes[j]:
            continue
        x = (offsets[j] - offsets[i]) / (slopes[i] - slopes[j])
        alpha = offsets[i] + slopes[i] * x
        rows.append({"t1": times[i], "t2": times[j], "control": centre + x, "alpha": alpha})
    pairs = pd.DataFrame(rows, columns=["t1", "t2", "control", "alpha"])
    var_s = np.var(slopes)
    if not var_s > 0:
        return np.nan, np.nan, pairs
    # The common point of the lines: minimise sum_t (a_t + s_t x - alpha)^2 over x, alpha.
    x = -np.cov(offsets, slopes, bias=True)[0, 1] / var_s
    return float(centre + x), float(np.mean(offsets + slopes * x)), pairs


def scaled_msd(
    pooled: pd.DataFrame, control: str, control_c: float, alpha_c: float, exponent: float
) -> pd.DataFrame:
    """Scaled MSDs of paper Fig. 3c: ``y = MSD / t^alpha_c`` against ``x = t |eps|^exponent``.

    ``eps = (c - c_c) / c_c``; the hyperscaling of the Lorentz gas gives
    ``exponent = 2 (nu - beta / 2) / alpha_c`` (4.2 with alpha_c = 0.6; the paper's best
    collapse is 4.5). Points at ``eps = 0`` are dropped.
    """
    table = pooled.copy()
    table["eps"] = (table[control] - control_c) / control_c
    table = table[table["eps"] != 0].copy()
    table["x"] = table["t"] * np.abs(table["eps"]) ** exponent
    table["y"] = table["msd"] / table["t"] ** alpha_c
    return table


def collapse_spread(
    pooled: pd.DataFrame,
    control: str,
    control_c: float,
    alpha_c: float,
    exponent: float,
    t_min: float,
) -> float:
    """Mean variance of log y between curves of one side of the transition (lower is better).

    Each curve (t >= ``t_min``, past the ballistic regime) is interpolated in log x onto
    the range it shares with the others of its side (eps < 0 or eps > 0); the variance of
    log y across curves, averaged over that range and both sides, measures the collapse.
    """
    table = scaled_msd(pooled[pooled["t"] >= t_min], control, control_c, alpha_c, exponent)
    spreads = []
    for side in (table["eps"] < 0, table["eps"] > 0):
        groups = [g for _, g in table[side].groupby(control) if len(g) >= 2]
        if len(groups) < 2:
            continue
        lo = max(np.log(g["x"]).min() for g in groups)
        hi = min(np.log(g["x"]).max() for g in groups)
        if hi <= lo:
            continue
        grid = np.linspace(lo, hi, 30)
        logs = [np.interp(grid, np.log(g["x"]), np.log(g["y"])) for g in groups]
        spreads.append(float(np.var(logs, axis=0).mean()))
    return float(np.mean(spreads)) if spreads else np.nan


def best_collapse_exponent(
    pooled: pd.DataFrame,
    control: str,
    control_c: float,
    alpha_c: float,
    t_min: float,
    exponents: Sequence[float] = tuple(np.arange(2.0, 7.01, 0.1)),
) -> tuple[float, pd.Series]:
    """Exponent of ``|eps|`` giving the best collapse (paper Fig. 3c: 4.5), and the scan.

    Raises
    ------
    InputError
        If no exponent of the scan gives two curves of one side a shared range of
        ``t |eps|^s`` (e.g. a crossing so close to one control value that its curve is
        scaled far from all the others).
    """
    spread = pd.Series(
        {s: collapse_spread(pooled, control, control_c, alpha_c, s, t_min) for s in exponents}
    )
    if not np.isfinite(spread.to_numpy(float)).any():
        raise InputError(
            f"no collapse at {control} = {control_c:.4g}: for every exponent from "
            f"{min(exponents):g} to {max(exponents):g}, no two curves of one side of the "
            "transition share a range of t |eps|^s"
        )
    return float(spread.idxmin()), spread


@dataclass(frozen=True)
class CollapseBootstrap:
    """The Fig. 3 numbers with errors from a bootstrap over disorder realisations.

    Attributes
    ----------
    exponent : float
        Best collapse exponent of the full data (:func:`best_collapse_exponent` at the
        full data's crossing).
    exponent_err : float
        Standard deviation of the best exponent over bootstrap resamples (each resample
        redraws, point by point, the seeds with replacement, then locates the crossing and
        the best exponent again).
    control_c_err, alpha_c_err : float
        Bootstrap standard deviations of the crossing.
    samples : DataFrame
        ``control_c``, ``alpha_c``, ``exponent`` of every resample.
    n_undefined : int
        Resamples left out because their crossing or their collapse is undefined (no
        fixed point; or, see :func:`best_collapse_exponent`, no shared range of the
        scaled curves). Non-zero values mean the errors come from the other resamples only.
    """

    exponent: float
    exponent_err: float
    control_c_err: float
    alpha_c_err: float
    samples: pd.DataFrame
    n_undefined: int = 0


def collapse_bootstrap(
    curves: pd.DataFrame,
    control: str,
    times: Sequence[float],
    t_min: float,
    n_resamples: int = 100,
    seed: int = 0,
    by: Sequence[str] | None = None,
    window: float = 0.5,
    n_near: int | None = 4,
) -> CollapseBootstrap:
    """Bootstrap over seeds of the crossing and the best collapse exponent (Fig. 3b, c).

    The collapse exponent comes from a minimum of a spread over an exponent scan; a
    leave-one-out jackknife is not reliable for such a non-smooth statistic, so the
    seeds of each parameter point are resampled with replacement instead.
    """
    by = list(point_columns(curves) if by is None else by)
    rng = np.random.default_rng(seed)
    pooled = pool_curves(curves, by)
    full = _crossing_estimate(curves, control, sorted(times), by, window, n_near)
    exponent, _ = best_collapse_exponent(pooled, control, full[0], full[1], t_min)
    tasks = curves[["task_id", *by]].drop_duplicates()
    groups = [g["task_id"].to_numpy() for _, g in tasks.groupby(by, sort=True, dropna=False)]
    indexed = curves.set_index("task_id")
    rows = []
    n_undefined = 0
    for replicate in range(int(n_resamples)):
        chosen = [rng.choice(ids, size=len(ids), replace=True) for ids in groups]
        parts = []
        for ids in chosen:
            for copy, task in enumerate(ids):
                part = indexed.loc[[task]].reset_index()
                part["task_id"] = f"{task}-{replicate}-{copy}"
                parts.append(part)
        sample = pd.concat(parts, ignore_index=True)
        c_c, a_c, _ = _crossing_estimate(sample, control, sorted(times), by, window, n_near)
        if not (np.isfinite(c_c) and np.isfinite(a_c)):
            n_undefined += 1
            continue
        try:
            best, _ = best_collapse_exponent(pool_curves(sample, by), control, c_c, a_c, t_min)
        except InputError:
            n_undefined += 1
            continue
        rows.append({"control_c": c_c, "alpha_c": a_c, "exponent": best})
    samples = pd.DataFrame(rows, columns=["control_c", "alpha_c", "exponent"])
    sd = samples.std(ddof=1)
    return CollapseBootstrap(
        float(exponent),
        float(sd["exponent"]),
        float(sd["control_c"]),
        float(sd["alpha_c"]),
        samples,
        n_undefined,
    )


def late_alpha(
    curves: pd.DataFrame, t_from: float, by: Sequence[str] | None = None
) -> pd.DataFrame:
    """alpha averaged over ``t >= t_from`` for each point, with a jackknife error over seeds.

    Used for paper Fig. 4b (alpha -> 1 at B l/v0 = 5) and Fig. 5b (alpha -> 0 above phi_L).
    """
    by = list(point_columns(curves) if by is None else by)

    def estimate(subset: pd.DataFrame) -> pd.Series:
        pooled = pool_curves(subset, by)
        late = pooled[pooled["t"] >= t_from]
        return late.groupby(by)["alpha"].mean()

    return _with_seed_jackknife(curves, estimate, "alpha_late")


def _with_seed_jackknife(
    curves: pd.DataFrame, estimate: Callable[[pd.DataFrame], pd.Series], name: str
) -> pd.DataFrame:
    value = estimate(curves)
    seeds = sorted(curves[SEED].unique()) if SEED in curves else []
    err = pd.Series(np.nan, index=value.index)
    if len(seeds) >= 2:
        loo = pd.concat([estimate(curves[curves[SEED] != s]) for s in seeds], axis=1)
        n = len(seeds)
        err = np.sqrt((n - 1) / n * ((loo.sub(loo.mean(axis=1), axis=0)) ** 2).sum(axis=1))
    return pd.DataFrame({name: value, f"{name}_err": err}).reset_index()

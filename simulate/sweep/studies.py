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

from rollers_core import InputError

SEED = "seed"
CURVE_COLUMNS = ("t", "msd", "msd_sem", "alpha", "alpha_sem", "n")
# Percolation exponents of 2D continuum percolation (paper Fig. 3c).
NU = 4.0 / 3.0
BETA = 5.0 / 36.0


def point_columns(curves: pd.DataFrame) -> list[str]:
    """Parameter columns that define a parameter point (every scalar parameter but seed)."""
    skip = {*CURVE_COLUMNS, "task_id", SEED}
    return [c for c in curves.columns if c not in skip]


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
    from analysis import local_exponent

    by = list(point_columns(curves) if by is None else by)
    parts = []
    for key, group in curves.groupby(by, sort=True, dropna=False):
        wide = group.pivot_table(index="t", columns="task_id", values="msd")
        if wide.isna().any().any():
            raise InputError(
                f"sweep tasks of point {dict(zip(by, np.atleast_1d(key), strict=False))} "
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
        for column, value in zip(by, np.atleast_1d(key), strict=True):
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


def alpha_at(pooled: pd.DataFrame, control: str, times: Sequence[float]) -> pd.DataFrame:
    """alpha(control, t) at the given times, interpolated linearly in log t (Fig. 3b).

    Returns
    -------
    DataFrame
        Index: control values; columns: the times.
    """
    rows = {}
    for value, group in pooled.groupby(control, sort=True):
        log_t = np.log(group["t"].to_numpy(float))
        rows[value] = np.interp(np.log(times), log_t, group["alpha"].to_numpy(float))
    return pd.DataFrame.from_dict(rows, orient="index", columns=list(times)).sort_index()


@dataclass(frozen=True)
class Crossing:
    """Fixed point of the alpha(control, t) curves (paper Fig. 3b).

    Attributes
    ----------
    control_c, alpha_c : float
        Mean crossing point over consecutive pairs of times.
    control_c_err, alpha_c_err : float
        Jackknife (over seeds) standard errors; NaN with fewer than two seeds.
    pairs : DataFrame
        Crossing of each pair of consecutive times: ``t1``, ``t2``, ``control``, ``alpha``.
    """

    control_c: float
    alpha_c: float
    control_c_err: float
    alpha_c_err: float
    pairs: pd.DataFrame


def alpha_crossing(
    curves: pd.DataFrame, control: str, times: Sequence[float], by: Sequence[str] | None = None
) -> Crossing:
    """Locate where alpha(control, t) stops depending on t: the localisation transition.

    For each pair of consecutive ``times`` the difference alpha(c, t2) - alpha(c, t1) is
    positive on the diffusive side (alpha rising to 1) and negative on the localised side
    (alpha falling to 0); its zero, interpolated linearly between grid values of the
    control, is a crossing. The transition is the mean crossing (paper: rho_c pi l^2 =
    1.17, alpha_c = 0.60 +- 0.02 at B l/v0 = 100).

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
    """
    times = sorted(float(t) for t in times)
    if len(times) < 2:
        raise InputError("alpha_crossing needs at least two times")
    estimate = _crossing_estimate(curves, control, times, by)
    seeds = sorted(curves[SEED].unique()) if SEED in curves else []
    errors = (np.nan, np.nan)
    if len(seeds) >= 2:
        loo = [_crossing_estimate(curves[curves[SEED] != s], control, times, by) for s in seeds]
        values = np.array([[e[0], e[1]] for e in loo])
        n = len(seeds)
        errors = tuple(np.sqrt((n - 1) / n * ((values - values.mean(0)) ** 2).sum(0)))
    return Crossing(estimate[0], estimate[1], float(errors[0]), float(errors[1]), estimate[2])


def _crossing_estimate(curves, control, times, by):
    pooled = pool_curves(curves, by)
    alphas = alpha_at(pooled, control, times)
    grid = alphas.index.to_numpy(float)
    rows = []
    for t1, t2 in itertools.pairwise(times):
        diff = alphas[t2].to_numpy() - alphas[t1].to_numpy()
        crossing = _first_sign_change(grid, diff)
        if crossing is None:
            continue
        alpha = np.interp(crossing, grid, 0.5 * (alphas[t1].to_numpy() + alphas[t2].to_numpy()))
        rows.append({"t1": t1, "t2": t2, "control": crossing, "alpha": float(alpha)})
    pairs = pd.DataFrame(rows, columns=["t1", "t2", "control", "alpha"])
    if pairs.empty:
        return np.nan, np.nan, pairs
    return float(pairs["control"].mean()), float(pairs["alpha"].mean()), pairs


def _first_sign_change(grid: np.ndarray, diff: np.ndarray) -> float | None:
    for i in range(len(grid) - 1):
        if diff[i] > 0 >= diff[i + 1]:
            return float(grid[i] + (grid[i + 1] - grid[i]) * diff[i] / (diff[i] - diff[i + 1]))
    return None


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
    """Exponent of ``|eps|`` giving the best collapse (paper Fig. 3c: 4.5), and the scan."""
    spread = pd.Series(
        {s: collapse_spread(pooled, control, control_c, alpha_c, s, t_min) for s in exponents}
    )
    return float(spread.idxmin()), spread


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

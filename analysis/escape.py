"""Residence times: how long a roller stays within a distance R before it gets out.

The slow approach of alpha(t) to 1 at B l/v0 = 5 and rho pi l^2 = 7.8 (Fig. 4b) comes with
rollers held for long times in cages a few l across (the paper's inset: "the formation of
traps with diverging escape times" is what subdiffusion needs). Whether the subdiffusion
is transient is a property of the residence times: renewed at every exit, the walk of
exit points is a continuous-time random walk (Bouchaud & Georges 1990, the paper's
ref. Georges1990) whose steps all have length R. If ``P(tau > t) ~ t^-mu`` with
``mu < 1`` the mean residence diverges and ``MSD ~ t^mu`` for ever; with ``mu > 1`` it is
finite, the MSD becomes linear and the deficit ``1 - alpha(t)`` decays like
``t^(1 - mu)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from rollers.analysis.table import frame_times, validate_table

from rollers.core import InputError, check_positive

_FIRST_WINDOW = 64  # samples searched for an exit before the window doubles


def exit_times(table: pd.DataFrame, radius: float) -> pd.DataFrame:
    """Residence times within ``radius`` of a point, renewed at every exit, per particle.

    For each trajectory, start at its first sample; the first later sample farther than
    ``radius`` from the start is an exit, the time between them a residence, and the exit
    the next start. The stretch from the last start to the end of the trajectory is a
    censored residence (a lower bound).

    Parameters
    ----------
    table : DataFrame
        Trajectory table (``particle``, ``frame``, ``x``, ``y`` and ``t`` or ``dt``), unwrapped
        positions; any units.
    radius : float
        Escape distance R, in the table's length unit (> 0).

    Returns
    -------
    DataFrame
        One row per residence: ``particle``, ``start`` (time of the start), ``duration``
        (time unit of the table) and ``censored`` (bool). Exits are seen at the sampled
        times only: a residence is known to one sampling step.
    """
    validate_table(table)
    radius = check_positive("radius", radius)
    times = frame_times(table)
    particle = table["particle"].to_numpy()
    x = table["x"].to_numpy(dtype=np.float64)
    y = table["y"].to_numpy(dtype=np.float64)
    bounds = np.flatnonzero(np.diff(particle)) + 1
    rows = []
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(particle)], strict=True):
        starts = _exit_indices(x[lo:hi], y[lo:hi], radius)
        t = times[lo:hi]
        ends = starts[1:]  # the last start opens the censored residence
        rows.append(
            pd.DataFrame(
                {
                    "particle": particle[lo],
                    "start": t[starts],
                    "duration": np.r_[t[ends], t[-1]] - t[starts],
                    "censored": np.r_[np.zeros(len(ends), bool), True],
                }
            )
        )
    if not rows:
        raise InputError("the table holds no trajectory")
    return pd.concat(rows, ignore_index=True)


def _exit_indices(x: np.ndarray, y: np.ndarray, radius: float) -> np.ndarray:
    """Sample indices of the successive starts (the first is 0; each later one an exit).

    The search from each start reads a window that doubles until it holds an exit, so a
    trajectory of S samples costs O(S) whatever its residences."""
    r2 = radius * radius
    n = len(x)
    starts = [0]
    i = 0
    while i < n - 1:
        width = _FIRST_WINDOW
        while True:
            end = min(n, i + 1 + width)
            d2 = (x[i + 1 : end] - x[i]) ** 2 + (y[i + 1 : end] - y[i]) ** 2
            out = np.flatnonzero(d2 > r2)
            if out.size:
                i = i + 1 + int(out[0])
                starts.append(i)
                break
            if end == n:
                return np.asarray(starts)
            width *= 2
    return np.asarray(starts)


@dataclass(frozen=True)
class TailExponent:
    """Exponent ``mu`` of ``P(tau > t) ~ t^-mu`` above ``t_min``, with its error.

    ``error`` is the bootstrap standard deviation over particles (their residences are not
    independent); ``n_exits``/``n_censored`` count the residences above ``t_min``."""

    mu: float
    error: float
    t_min: float
    n_exits: int
    n_censored: int


def tail_exponent(
    exits: pd.DataFrame, t_min: float, n_boot: int = 200, seed: int = 0
) -> TailExponent:
    """Maximum-likelihood power-law tail of residence times, right-censoring included.

    For a Pareto tail ``P(tau > t | tau > t_min) = (t / t_min)^-mu`` the likelihood of the
    exits above ``t_min`` (densities) and of the censored residences above it (survivals)
    is maximal at ``mu = n_exits / sum(log(tau / t_min))``, the sum over both kinds (the
    Hill estimator with censoring). A scan over ``t_min`` (a Hill plot) shows where the
    tail is a power law.

    Parameters
    ----------
    exits : DataFrame
        Output of :func:`exit_times`.
    t_min : float
        Lower end of the tail (> 0), in the table's time unit.
    n_boot : int
        Bootstrap resamples of the particles for the error (>= 2).
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    TailExponent
    """
    t_min = check_positive("t_min", t_min)
    if n_boot < 2:
        raise InputError(f"n_boot must be >= 2, got {n_boot}")
    missing = {"particle", "duration", "censored"} - set(exits.columns)
    if missing:
        raise InputError(f"exits lacks column(s) {sorted(missing)}: pass exit_times' output")
    duration = exits["duration"].to_numpy(dtype=np.float64)
    censored = exits["censored"].to_numpy(dtype=bool)
    above = duration > t_min
    n_exits = int((above & ~censored).sum())
    if n_exits < 2:
        raise InputError(
            f"{n_exits} uncensored residence(s) longer than t_min = {t_min:g}: lower t_min"
        )
    logs = np.log(duration[above] / t_min)
    codes, labels = pd.factorize(exits["particle"])
    per_particle_log = np.bincount(codes[above], weights=logs, minlength=len(labels))
    per_particle_exits = np.bincount(
        codes[above], weights=(~censored[above]).astype(float), minlength=len(labels)
    )
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(labels), size=(n_boot, len(labels)))
    boot_log = per_particle_log[picks].sum(axis=1)
    boot_exits = per_particle_exits[picks].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = boot_exits / boot_log
    return TailExponent(
        mu=n_exits / float(logs.sum()),
        error=float(np.nanstd(boot[np.isfinite(boot)], ddof=1)),
        t_min=t_min,
        n_exits=n_exits,
        n_censored=int((above & censored).sum()),
    )

"""Ensemble drift: measured always, reported, subtracted only when the user asks.

A stage or a flow that moves the whole field adds ``V t`` to every trajectory, and the MSD
picks up ``|V|^2 t^2``: Brownian beads then look superdiffusive (trackpy's walkthrough
movie drifts 6.6 um over 300 frames; its alpha is 1.48 as tracked, 1.05 after removing the
drift). Rollers may also move collectively, which is physics, not an artefact: so the
drift is measured and reported for every table, a warning says when it is a noticeable
part of the motion, and it is subtracted only on request (``rollers analyze
--subtract-drift``, ``[analysis] subtract_drift = true``).

The drift is :func:`trackpy.compute_drift`'s: the mean displacement between consecutive
frames of the particles present in both, summed over frames (same numbers, see
``tests/test_trackpy_interop.py``); :func:`subtract_drift` is
:func:`trackpy.subtract_drift`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from rollers.analysis.table import physical_units, validate_table
from scipy.stats import t as student_t

from rollers.core import InputError

#: Above this fraction of the MSD at the longest well-sampled lag, the drift is "noticeable".
NOTICEABLE_FRACTION = 0.1


def compute_drift(table: pd.DataFrame, smoothing: int = 0) -> pd.DataFrame:
    """Cumulative ensemble drift ``(x, y)`` per frame, in the table's physical units.

    Parameters
    ----------
    table : DataFrame
        Trajectory table (a px table is converted to um first).
    smoothing : int
        Forward rolling mean of the frame-to-frame drift over this many frames
        (trackpy's ``smoothing``); 0 for none.

    Returns
    -------
    DataFrame
        Index ``frame`` (frames with at least one consecutive pair), columns ``x``, ``y``:
        the drift accumulated since the first such frame, in ``length_unit``.
    """
    table = physical_units(validate_table(table))
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    same = (particle[1:] == particle[:-1]) & (frame[1:] - frame[:-1] == 1)
    steps = pd.DataFrame(
        {
            "frame": frame[1:][same],
            "x": np.diff(table["x"].to_numpy(np.float64))[same],
            "y": np.diff(table["y"].to_numpy(np.float64))[same],
        }
    )
    mean = steps.groupby("frame")[["x", "y"]].mean()
    if int(smoothing) > 0:
        mean = mean.rolling(int(smoothing), min_periods=0).mean()
    drift = mean.cumsum()
    drift.attrs = {k: table.attrs[k] for k in ("length_unit", "time_unit", "dt")}
    return drift


def subtract_drift(table: pd.DataFrame, drift: pd.DataFrame | None = None) -> pd.DataFrame:
    """The table with the ensemble drift removed from every position.

    ``drift`` (from :func:`compute_drift`, default: computed here) is interpolated to
    missing frames as trackpy does (forward fill, 0 before the first). The result keeps the
    table's units (a px table stays px) and records ``params["drift_subtracted"]``.
    """
    validate_table(table)
    if drift is None:
        drift = compute_drift(table)
    physical = physical_units(table)
    scale = 1.0
    if physical is not table and table.attrs["length_unit"] == "px":
        scale = 1.0 / float(table.attrs["pixel_size"])  # the drift is in um
    frames = table["frame"].to_numpy()
    full = drift.reindex(np.arange(frames.min(), frames.max() + 1)).ffill().fillna(0.0)
    offset = full.loc[frames]
    out = table.copy()
    out["x"] = table["x"].to_numpy(np.float64) - offset["x"].to_numpy() * scale
    out["y"] = table["y"].to_numpy(np.float64) - offset["y"].to_numpy() * scale
    out.attrs = dict(table.attrs)
    out.attrs["params"] = {**(table.attrs.get("params") or {}), "drift_subtracted": True}
    return validate_table(out)


@dataclass(frozen=True)
class DriftReport:
    """The ensemble drift of a table, in its physical units (see :func:`drift_summary`)."""

    velocity: tuple[float, float]
    speed: float
    speed_sd: float
    total: float
    duration: float
    fraction_of_msd: float
    lag: float
    noticeable: bool
    subtracted: bool

    def as_dict(self) -> dict:
        return {
            "velocity": list(self.velocity),
            "speed": self.speed,
            "speed_sd": self.speed_sd,
            "total_displacement": self.total,
            "duration": self.duration,
            "fraction_of_msd": self.fraction_of_msd,
            "at_lag": self.lag,
            "noticeable": self.noticeable,
            "subtracted": self.subtracted,
        }


def drift_summary(
    table: pd.DataFrame,
    msd_frame: pd.DataFrame | None = None,
    *,
    subtracted: bool = False,
    n_bootstrap: int = 100,
    seed: int = 0,
) -> DriftReport:
    """How large the ensemble drift is next to the motion of the particles.

    The drift velocity ``V`` is the least-squares slope of :func:`compute_drift` against
    time. Its share of the MSD is ``|V|^2 t^2 / MSD(t)`` at ``t`` the largest lag with
    good statistics (half the longest trajectory), where a straight drift weighs most.
    The drift is called noticeable when that share exceeds :data:`NOTICEABLE_FRACTION`
    and ``|V|`` is significant against its bootstrap spread over particles
    (``speed_sd``; three sigma, in Student's t for the number of particles):
    the mean velocity of a few independent particles is never exactly zero (about
    ``v0 / sqrt(N)`` for ``N`` self-propelled ones), and that is no drift.

    Parameters
    ----------
    table : DataFrame
        The trajectory table as tracked (before any subtraction).
    msd_frame : DataFrame, optional
        Its MSD (from :func:`analysis.msd`), to avoid computing it again.
    subtracted : bool
        Recorded in the report: whether the analysis removed the drift.
    n_bootstrap, seed
        Resamplings of the particles for ``speed_sd``.
    """
    table = physical_units(validate_table(table))
    drift = compute_drift(table)
    dt = float(table.attrs["dt"])
    if len(drift) < 2:
        nan = math.nan
        return DriftReport((nan, nan), nan, nan, nan, nan, nan, nan, False, subtracted)
    t = drift.index.to_numpy(np.float64) * dt
    vx = float(np.polyfit(t, drift["x"].to_numpy(), 1)[0])
    vy = float(np.polyfit(t, drift["y"].to_numpy(), 1)[0])
    speed = math.hypot(vx, vy)
    speed_sd = _velocity_spread(table, n_bootstrap, seed)
    end = drift.iloc[-1].to_numpy()
    total = float(math.hypot(*end))
    if msd_frame is None:
        from rollers.analysis.correlations import msd

        msd_frame = msd(table, lags="log")
    lags = msd_frame["lag_frames"].to_numpy()
    good = lags[(lags >= 1) & (lags <= max(1, lags.max() // 2))]
    if len(good) == 0:
        raise InputError("drift_summary needs an MSD with lags >= 1")
    lag = int(good.max())
    row = msd_frame.loc[msd_frame["lag_frames"] == lag]
    msd_value = float(row["msd"].iloc[0])
    lag_t = lag * dt
    fraction = (speed * lag_t) ** 2 / msd_value if msd_value > 0 else math.inf
    # Three sigma, with Student's t for the few particles a bootstrap then sees.
    n_particles = int(table["particle"].nunique())
    level = float(student_t.ppf(0.99865, max(n_particles - 1, 1)))
    significant = not math.isfinite(speed_sd) or speed > level * speed_sd
    return DriftReport(
        velocity=(vx, vy),
        speed=speed,
        speed_sd=speed_sd,
        total=total,
        duration=float(t[-1] - t[0]),
        fraction_of_msd=float(fraction),
        lag=float(lag_t),
        noticeable=bool(fraction > NOTICEABLE_FRACTION and significant),
        subtracted=subtracted,
    )


def _velocity_spread(table: pd.DataFrame, n_bootstrap: int, seed: int) -> float:
    """Bootstrap spread (over particles) of the drift speed: the noise of the ensemble mean."""
    if n_bootstrap < 2:
        return math.nan
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    same = (particle[1:] == particle[:-1]) & (frame[1:] - frame[:-1] == 1)
    owner = np.unique(particle[1:][same], return_inverse=True)[1]
    if owner.size == 0 or owner.max() < 1:
        return math.nan
    frames, where = np.unique(frame[1:][same], return_inverse=True)
    t = frames.astype(np.float64) * float(table.attrs["dt"])
    dx = np.diff(table["x"].to_numpy(np.float64))[same]
    dy = np.diff(table["y"].to_numpy(np.float64))[same]
    rng = np.random.default_rng(seed)
    n_particles = int(owner.max()) + 1
    speeds = np.empty(n_bootstrap)
    for k in range(n_bootstrap):
        weight = rng.multinomial(n_particles, np.full(n_particles, 1 / n_particles))[owner]
        count = np.bincount(where, weight, minlength=len(frames))
        ok = count > 0
        if ok.sum() < 2:
            return math.nan
        mean_x = np.bincount(where, weight * dx, minlength=len(frames))[ok] / count[ok]
        mean_y = np.bincount(where, weight * dy, minlength=len(frames))[ok] / count[ok]
        vx = np.polyfit(t[ok], np.cumsum(mean_x), 1)[0]
        vy = np.polyfit(t[ok], np.cumsum(mean_y), 1)[0]
        speeds[k] = math.hypot(vx, vy)
    return float(np.std(speeds, ddof=1))

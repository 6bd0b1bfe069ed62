"""Velocities, speed distribution and typical speed (Morin et al., Fig. 2a)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from rollers.analysis._lagsums import heading_rows
from rollers.analysis.table import frame_times, physical_units, validate_table

from rollers.core import InputError


def velocities(table: pd.DataFrame, lag_frames: int = 1) -> pd.DataFrame:
    """Finite-difference velocities over ``lag_frames``, never across a missing frame.

    The velocity at frame ``f`` is ``(r(f + lag) - r(f)) / (t(f + lag) - t(f))``; it exists
    only where the same particle is present at both frames (a gap inside the interval is
    fine, a missing end point is not).

    Parameters
    ----------
    table : DataFrame
        Trajectory table (see :mod:`analysis.table`).
    lag_frames : int
        Frames between the two positions (default 1: consecutive frames).

    Returns
    -------
    DataFrame
        Columns ``particle``, ``frame`` (the first frame of the interval), ``vx``, ``vy``,
        ``speed`` (in ``length_unit / time_unit``) and ``heading`` (radians, in
        ``(-pi, pi]``). ``attrs`` are the table's.
    """
    table = physical_units(validate_table(table))
    lag = _check_lag(lag_frames)
    dx, dy, valid = heading_rows(table, lag)
    times = frame_times(table)
    idx = np.flatnonzero(valid)
    # The partner row of row i is the first row with the same particle and frame f + lag.
    partner_t = _partner_times(table, idx, lag, times)
    duration = partner_t - times[idx]
    vx = dx[idx] / duration
    vy = dy[idx] / duration
    out = pd.DataFrame(
        {
            "particle": table["particle"].to_numpy()[idx],
            "frame": table["frame"].to_numpy()[idx],
            "vx": vx,
            "vy": vy,
            "speed": np.hypot(vx, vy),
            "heading": np.arctan2(vy, vx),
        }
    )
    out.attrs = dict(table.attrs)
    return out


def speed_pdf(
    table: pd.DataFrame,
    bins: int | np.ndarray = 80,
    lag_frames: int = 1,
    v_max: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Density-normalised histogram of the instantaneous speed (Fig. 2a).

    Parameters
    ----------
    table : DataFrame
        Trajectory table, or the output of :func:`velocities` (a ``speed`` column).
    bins : int or array
        Number of equal bins on ``[0, v_max]``, or the bin edges.
    lag_frames : int
        Frames over which the velocities are taken.
    v_max : float, optional
        Upper end of the bins (default: 1.2 x the 99.9th percentile of the speeds).

    Returns
    -------
    centers, density : ndarray
        Bin centres (``length_unit / time_unit``) and the PDF (integrates to 1).
    """
    speed = _speeds(table, lag_frames)
    if np.ndim(bins) == 0:
        n_bins = int(bins)
        if n_bins < 3:
            raise InputError(f"bins must be >= 3, got {bins}")
        top = float(v_max) if v_max is not None else 1.2 * float(np.quantile(speed, 0.999))
        if not top > 0:
            raise InputError("every speed is zero: no speed distribution")
        edges = np.linspace(0.0, top, n_bins + 1)
    else:
        edges = np.asarray(bins, dtype=np.float64)
        if edges.ndim != 1 or len(edges) < 4 or np.any(np.diff(edges) <= 0):
            raise InputError("bins must be an increasing array of at least 4 edges")
    counts, edges = np.histogram(speed, bins=edges)
    widths = np.diff(edges)
    total = counts.sum()
    if total == 0:
        raise InputError("no speed falls inside the bins")
    return 0.5 * (edges[1:] + edges[:-1]), counts / (total * widths)


def typical_speed(
    table: pd.DataFrame | tuple[np.ndarray, np.ndarray],
    bins: int | np.ndarray = 80,
    lag_frames: int = 1,
) -> float:
    """The typical speed ``v0``: the peak of the speed PDF (Fig. 2a).

    The peak bin is refined by a parabola through it and its two neighbours, so that
    ``v0`` is not quantised to the bin width.

    Parameters
    ----------
    table : DataFrame or (centers, density)
        A trajectory table (or :func:`velocities` output), or a PDF from :func:`speed_pdf`.
    bins, lag_frames
        As in :func:`speed_pdf`.

    Returns
    -------
    float
        ``v0`` in ``length_unit / time_unit``.
    """
    if isinstance(table, tuple):
        centers, density = (np.asarray(a, dtype=np.float64) for a in table)
    else:
        centers, density = speed_pdf(table, bins=bins, lag_frames=lag_frames)
    k = int(np.argmax(density))
    if 0 < k < len(density) - 1:
        y0, y1, y2 = density[k - 1 : k + 2]
        curvature = y0 - 2 * y1 + y2
        if curvature < 0:
            step = centers[k + 1] - centers[k]
            return float(centers[k] + 0.5 * (y0 - y2) / curvature * step)
    return float(centers[k])


def _speeds(table: pd.DataFrame, lag_frames: int) -> np.ndarray:
    if "speed" in table and "x" not in table:
        speed = table["speed"].to_numpy(dtype=np.float64)
    else:
        speed = velocities(table, lag_frames)["speed"].to_numpy()
    if len(speed) == 0:
        raise InputError(f"no velocity: no particle is present at two frames {lag_frames} apart")
    return speed


def _check_lag(lag_frames: int) -> int:
    if isinstance(lag_frames, bool) or int(lag_frames) != lag_frames or lag_frames < 1:
        raise InputError(f"lag_frames must be a positive integer, got {lag_frames!r}")
    return int(lag_frames)


def _partner_times(table: pd.DataFrame, idx: np.ndarray, lag: int, times: np.ndarray):
    if "t" not in table and table.attrs.get("uniform", True):
        return times[idx] + lag * float(table.attrs["dt"])
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    span = int(frame.max() - frame.min()) + lag + 1
    key = (particle - particle.min()) * span + (frame - frame.min())
    pos = np.searchsorted(key, key[idx] + lag)
    return times[pos]

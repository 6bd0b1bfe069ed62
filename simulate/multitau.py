"""Time-origin-averaged MSD accumulated inside the engine (multiple-tau correlator).

Log-sampled output allows only the MSD from the origin, one displacement per roller and
lag. The correlator here averages ``|r(t0 + tau) - r(t0)|^2`` over every time origin
``t0`` of a hierarchy of uniform grids while the roller moves, in memory that grows only
with the logarithm of the duration (Frenkel & Smit, *Understanding Molecular Simulation*,
2nd ed., section 4.4.2, "order-n" algorithm; Ramirez, Sega, Ferrario & Tildesley,
J. Chem. Phys. 133, 154103 (2010)).

Level ``k`` holds the last ``points`` positions sampled every ``2**k dt`` (sampled, not
block-averaged: a displacement needs no averaging, so every lag is exact). A new sample
at level ``k`` is paired with each position in the level's buffer: lags ``i 2**k dt`` for
``i = 1 .. points - 1`` at level 0 and ``i = points / 2 .. points - 1`` above (the smaller
lags are already covered, with more origins, one level down). Every second sample of a
level is passed up. With ``points = 16`` the lags are ~26 per decade and the origins of lag
``tau`` are spaced ``tau / 8`` to ``tau / 15`` apart: all but independent ones are used.

The kernels (:func:`push`) run inside the engine's particle loop; :class:`TimeAveragedMSD`
is the Python face of the sums they leave.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
import pandas as pd

from rollers.core import InputError

DEFAULT_POINTS = 16


class Correlator(NamedTuple):
    """Per-particle buffers of the multiple-tau correlator (engine side).

    ``dt`` is the level-0 sampling step (``inf``: no sampling); ``buffer[p, k, j]`` the
    ring of positions of level ``k``, ``pushes[p, k]`` how many samples it received,
    ``sums[p, k, i]`` and ``counts[p, k, i]`` the squared displacements at lag
    ``i 2**k dt`` and their number.
    """

    dt: float
    buffer: np.ndarray
    pushes: np.ndarray
    sums: np.ndarray
    counts: np.ndarray


def n_levels(t_max: float, dt: float, points: int) -> int:
    """Levels needed for lags up to ``t_max``: the top one reaches ``(points - 1) 2**k dt``."""
    top = max(1.0, t_max / (dt * (points - 1)))
    return math.ceil(math.log2(top)) + 1


def new_correlator(
    n_particles: int, dt: float | None, t_max: float, points: int = DEFAULT_POINTS
) -> Correlator:
    """Empty buffers for ``n_particles`` (a 1-level dummy that never samples if ``dt`` is None)."""
    if dt is None:
        levels, points, step = 1, 2, math.inf
    else:
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"msd_dt must be a positive number, got {dt!r}")
        if points < 4 or points % 2:
            raise InputError(f"msd_points must be an even integer >= 4, got {points!r}")
        levels, step = n_levels(t_max, dt, points), float(dt)
    return Correlator(
        step,
        np.zeros((n_particles, levels, points, 2)),
        np.zeros((n_particles, levels), dtype=np.int64),
        np.zeros((n_particles, levels, points)),
        np.zeros((n_particles, levels, points), dtype=np.int64),
    )


@numba.njit(cache=True, nogil=True)
def push(corr, p, x, y):
    """Feed particle ``p``'s position at the next sampling time ``n dt`` to the correlator."""
    buffer, pushes, sums, counts = corr.buffer[p], corr.pushes[p], corr.sums[p], corr.counts[p]
    levels, points = buffer.shape[0], buffer.shape[1]
    for k in range(levels):
        n = pushes[k]
        slot = n % points
        buffer[k, slot, 0] = x
        buffer[k, slot, 1] = y
        pushes[k] = n + 1
        first = 1 if k == 0 else points // 2
        for i in range(first, min(n, points - 1) + 1):
            j = (n - i) % points
            dx = x - buffer[k, j, 0]
            dy = y - buffer[k, j, 1]
            sums[k, i] += dx * dx + dy * dy
            counts[k, i] += 1
        if n % 2 != 0:
            break  # only every second sample of a level goes up


@dataclass(frozen=True)
class TimeAveragedMSD:
    """Per-particle time-origin-averaged squared displacements at multiple-tau lags.

    Attributes
    ----------
    lag : ndarray, shape (n_lags,)
        Lags ``tau`` (time unit of the run), increasing.
    sums : ndarray, shape (n_particles, n_lags)
        Sum over time origins of ``|r(t0 + tau) - r(t0)|^2`` (length unit squared).
    counts : ndarray, shape (n_particles, n_lags)
        Number of origins behind each sum.
    groups : ndarray, shape (n_particles,)
        Independent block of each particle (the disorder realisation), for errors.
    dt : float
        Level-0 sampling step.
    """

    lag: np.ndarray
    sums: np.ndarray
    counts: np.ndarray
    groups: np.ndarray
    dt: float

    @classmethod
    def from_correlator(
        cls, corr: Correlator, scale: float = 1.0, groups: np.ndarray | None = None
    ) -> TimeAveragedMSD:
        """Flatten the levels of an engine correlator; lengths multiplied by ``scale``."""
        n_p, levels, points = corr.sums.shape
        lags, columns = [], []
        for k in range(levels):
            first = 1 if k == 0 else points // 2
            for i in range(first, points):
                lags.append(i * 2**k * corr.dt)
                columns.append((k, i))
        k_idx = np.array([c[0] for c in columns], dtype=np.int64)
        i_idx = np.array([c[1] for c in columns], dtype=np.int64)
        sums = corr.sums[:, k_idx, i_idx] * scale**2
        counts = corr.counts[:, k_idx, i_idx]
        used = counts.sum(axis=0) > 0
        group = np.zeros(n_p, dtype=np.int64) if groups is None else np.asarray(groups)
        return cls(np.asarray(lags)[used], sums[:, used], counts[:, used], group, corr.dt)

    @staticmethod
    def concat(parts: list[TimeAveragedMSD]) -> TimeAveragedMSD:
        """Particles of several runs with the same lags (e.g. the realisations)."""
        if not parts:
            raise InputError("no time-averaged MSD to concatenate")
        lag = parts[0].lag
        n = min(len(p.lag) for p in parts)
        for part in parts:
            if not np.allclose(part.lag[:n], lag[:n], rtol=1e-12):
                raise InputError("time-averaged MSDs with different lags cannot be pooled")
        return TimeAveragedMSD(
            lag[:n].copy(),
            np.concatenate([p.sums[:, :n] for p in parts]),
            np.concatenate([p.counts[:, :n] for p in parts]),
            np.concatenate([p.groups for p in parts]),
            parts[0].dt,
        )

    def per_particle(self) -> np.ndarray:
        """Each particle's time-averaged MSD, shape (n_particles, n_lags)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sums / self.counts

    def to_frame(self) -> pd.DataFrame:
        """Ensemble mean of the particles' time averages: ``t``, ``msd``, ``n`` (particles).

        Each particle weighs the same (its time average over all its origins), so a
        particle's many correlated origins do not count as independent samples.
        """
        msd = np.nanmean(self.per_particle(), axis=0)
        return pd.DataFrame({"t": self.lag, "msd": msd, "n": self.sums.shape[0]})

"""Radial density of rollers around isolated obstacles and its plateau range (Fig. 1a).

``g(r)`` is the number of roller positions at distance ``r`` from an obstacle centre,
divided by the number expected for a uniform density over the same area: the annulus
area *inside the observation window* (exact circle-rectangle intersection), so that
centres near an edge are not under-counted. It is then normalised to 1 far from the
obstacle (or left relative to the mean density of the window).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from rollers.analysis.table import physical_units, validate_table
from scipy.spatial import cKDTree

from rollers.core import InputError, check_positive


def radial_density(
    table: pd.DataFrame,
    centers,
    r_max: float,
    bins: int = 40,
    window: tuple[float, float, float, float] | None = None,
    far: tuple[float, float] | str | None = "outer",
) -> pd.DataFrame:
    """Radial density of the table's positions around obstacle centres (Fig. 1a, bottom).

    Parameters
    ----------
    table : DataFrame
        Trajectory table (every row counts: a time-averaged density).
    centers : array (n, 2) or Lattice
        Obstacle centres in the table's length unit (a :class:`lattice.Lattice` gives its
        centres, and its window when none is given).
    r_max : float
        Largest distance.
    bins : int
        Equal-width bins on ``[0, r_max]``.
    window : (xmin, xmax, ymin, ymax), optional
        Observation window (default: the table's, then the lattice's, then the bounding box
        of the positions). Positions outside it are ignored.
    far : (r1, r2), "outer" or None
        Normalise ``g`` to 1 on ``r1 <= r <= r2`` ("outer": the outer quarter of the bins);
        None keeps ``g`` relative to the mean density of the window.

    Returns
    -------
    DataFrame
        ``r`` (bin centre), ``r_lo``, ``r_hi``, ``g``, ``g_err`` (Poisson), ``count`` and
        ``expected`` (uniform count before the far normalisation).
    """
    table = physical_units(validate_table(table))
    r_max = check_positive("r_max", r_max)
    if int(bins) != bins or bins < 2:
        raise InputError(f"bins must be an integer >= 2, got {bins!r}")
    lattice_window = getattr(centers, "window", None)
    centers = np.asarray(getattr(centers, "centers", centers), dtype=np.float64).reshape(-1, 2)
    if len(centers) == 0:
        raise InputError("radial_density needs at least one obstacle centre")
    points = table[["x", "y"]].to_numpy(dtype=np.float64)
    if len(points) == 0:
        raise InputError("radial_density: the trajectory table is empty")
    win = window or table.attrs.get("window") or lattice_window
    if win is None:
        win = (points[:, 0].min(), points[:, 0].max(), points[:, 1].min(), points[:, 1].max())
    xmin, xmax, ymin, ymax = (float(v) for v in win)
    if not (xmax > xmin and ymax > ymin):
        raise InputError(f"window must have max > min, got {win}")
    inside = (
        (points[:, 0] >= xmin)
        & (points[:, 0] <= xmax)
        & (points[:, 1] >= ymin)
        & (points[:, 1] <= ymax)
    )
    points = points[inside]
    if len(points) == 0:
        raise InputError("no position lies inside the window")
    edges = np.linspace(0.0, r_max, int(bins) + 1)
    count = _pair_histogram(points, centers, edges)
    density = len(points) / ((xmax - xmin) * (ymax - ymin))
    areas = disc_rectangle_area(centers, edges, (xmin, xmax, ymin, ymax))  # (n, n_edges)
    expected = density * np.diff(areas, axis=1).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = count / expected
        g_err = np.sqrt(count) / expected
    r = 0.5 * (edges[1:] + edges[:-1])
    if far is not None:
        lo, hi = (0.75 * r_max, r_max) if far == "outer" else (float(far[0]), float(far[1]))
        sel = (r >= lo) & (r <= hi) & (expected > 0)
        if not sel.any() or count[sel].sum() == 0:
            raise InputError(f"no position in the far range {lo:g}..{hi:g} to normalise g")
        level = count[sel].sum() / expected[sel].sum()
        g, g_err = g / level, g_err / level
    out = pd.DataFrame(
        {
            "r": r,
            "r_lo": edges[:-1],
            "r_hi": edges[1:],
            "g": g,
            "g_err": g_err,
            "count": count.astype(np.int64),
            "expected": expected,
        }
    )
    out.attrs = {"length_unit": table.attrs.get("length_unit"), "n_centers": len(centers)}
    return out


def plateau_range(r, g=None, tol: float = 0.1, plateau: float | None = None) -> float:
    """The distance ``l`` beyond which the radial density stays on its plateau (Fig. 1a).

    ``l`` is the smallest bin centre ``r_i`` such that ``|g_j - plateau| <= tol * plateau``
    for every ``j >= i`` (the paper reads it with the bin size as error bar).

    Parameters
    ----------
    r : array or DataFrame
        Bin centres, or the output of :func:`radial_density` (then ``g`` is omitted).
    g : array, optional
        Radial density.
    tol : float
        Relative tolerance around the plateau.
    plateau : float, optional
        Plateau level (default: the mean of ``g`` over the outer third of the bins).

    Returns
    -------
    float
        ``l``, NaN if the last bin itself is off the plateau.
    """
    if isinstance(r, pd.DataFrame):
        r, g = r["r"].to_numpy(), r["g"].to_numpy()
    r = np.asarray(r, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    if r.shape != g.shape or r.ndim != 1 or len(r) < 3:
        raise InputError("r and g must be 1-d arrays of equal length >= 3")
    check_positive("tol", tol)
    if plateau is None:
        outer = g[-max(1, len(g) // 3) :]
        plateau = float(np.nanmean(outer))
    off = ~(np.abs(g - plateau) <= tol * abs(plateau))
    if off[-1]:
        return math.nan
    last_off = np.flatnonzero(off)
    return float(r[last_off[-1] + 1]) if len(last_off) else float(r[0])


def isolated_obstacles(centers, min_distance: float) -> np.ndarray:
    """Mask of the centres whose nearest other centre is farther than ``min_distance``."""
    centers = np.asarray(getattr(centers, "centers", centers), dtype=np.float64).reshape(-1, 2)
    if len(centers) < 2:
        return np.ones(len(centers), dtype=bool)
    dist, _ = cKDTree(centers).query(centers, k=2)
    return dist[:, 1] > min_distance


def disc_rectangle_area(centers, radii, window) -> np.ndarray:
    """Exact area of disc(centre, r) intersected with the rectangle ``window``.

    Returns an array (n_centers, n_radii). The rectangle is split at the centre into four
    quadrant rectangles; each is a signed combination of the corner integral
    ``A(X, Y, r) = area of the disc in [0, X] x [0, Y]``.
    """
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(radii, dtype=np.float64)[None, :]
    return _signed_rectangle(c, r, window)


def _signed_rectangle(c, r, window):
    # [x1, x2] x [y1, y2] about the centre is A(x2, y2) - A(x1, y2) - A(x2, y1) + A(x1, y1)
    # with the signed corner area A(X, Y) = sgn X sgn Y A(|X|, |Y|).
    xmin, xmax, ymin, ymax = window
    x1, x2 = xmin - c[:, 0:1], xmax - c[:, 0:1]
    y1, y2 = ymin - c[:, 1:2], ymax - c[:, 1:2]

    def signed(X, Y):
        return np.sign(X) * np.sign(Y) * _corner_area(np.abs(X), np.abs(Y), r)

    return signed(x2, y2) - signed(x1, y2) - signed(x2, y1) + signed(x1, y1)


def _corner_area(X, Y, r):
    """Area of ``{x^2 + y^2 <= r^2, 0 <= x <= X, 0 <= y <= Y}`` for X, Y >= 0."""
    with np.errstate(invalid="ignore"):
        xr = np.minimum(X, r)
        xc = np.sqrt(np.maximum(r * r - Y * Y, 0.0))  # where the arc meets y = Y
        xc = np.minimum(xc, xr)

        def primitive(u):  # integral_0^u sqrt(r^2 - x^2) dx
            ratio = np.where(r > 0, np.clip(u / np.where(r > 0, r, 1.0), -1.0, 1.0), 0.0)
            return 0.5 * (u * np.sqrt(np.maximum(r * r - u * u, 0.0)) + r * r * np.arcsin(ratio))

        return Y * xc + primitive(xr) - primitive(xc)


def _pair_histogram(points, centers, edges) -> np.ndarray:
    """Histogram of all point-centre distances below ``edges[-1]``."""
    r_max = float(edges[-1])
    tree_c = cKDTree(centers)
    counts = np.zeros(len(edges) - 1)
    # Chunks of points bound the memory of the pair lists.
    chunk = 1 << 20
    for s in range(0, len(points), chunk):
        block = points[s : s + chunk]
        tree_p = cKDTree(block, balanced_tree=False, compact_nodes=False)
        pairs = tree_p.sparse_distance_matrix(tree_c, r_max, output_type="ndarray")
        counts += np.histogram(pairs["v"], bins=edges)[0]
    return counts

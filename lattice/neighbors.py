"""Neighbour queries on a periodic obstacle set by cell lists.

The simulator asks, millions of times, "which obstacles lie within ``r`` of this point,
periodic images included?". A KD-tree answers one query in O(log n) with Python overhead;
a cell list (bin the centres in square cells at least as large as the query range, look in
the 3 x 3 block around the point) answers it in O(1) inside numba-compiled loops, which is
why it is written by hand here. :class:`CellList` is the Python face; the ``*_kernel``
functions are the numba-compiled cores that ``simulate`` calls from its own kernels.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from rollers.lattice.core import Lattice

from rollers.core import InputError

__all__ = ["CellList", "build_cells", "neighbors_within"]


class CellList:
    """Periodic cell list of a lattice's obstacle centres.

    Parameters
    ----------
    lattice : Lattice
        Must have a periodic ``box``.
    cell_size : float, optional
        Minimum cell side; default the interaction range ``l``. Queries of radius up to
        ``cell_size`` look at the 3 x 3 block of cells around the point; larger radii
        look at a larger block.

    Attributes
    ----------
    box : (Lx, Ly)
    n_cells : (nx, ny)
        Cells per side; the actual cell sides are ``Lx / nx`` and ``Ly / ny``.
    cell_start : ndarray of int64, shape (nx * ny + 1,)
        Obstacles of cell ``c = ix * ny + iy`` are
        ``cell_obstacles[cell_start[c]:cell_start[c + 1]]``.
    cell_obstacles : ndarray of int64
        Obstacle indices sorted by cell.
    centers : ndarray, shape (n, 2)
        The centres, folded into the box.
    """

    def __init__(self, lattice: Lattice, cell_size: float | None = None) -> None:
        if lattice.box is None:
            raise InputError("a cell list needs a periodic lattice (box), not a window")
        size = lattice.l if cell_size is None else float(cell_size)
        if not size > 0:
            raise InputError(f"cell_size must be > 0, got {size!r}")
        self.box = (float(lattice.box[0]), float(lattice.box[1]))
        self.centers = np.mod(lattice.centers, np.asarray(self.box))
        nx, ny, start, items = build_cells(self.centers, self.box[0], self.box[1], size)
        self.n_cells = (int(nx), int(ny))
        self.cell_start = start
        self.cell_obstacles = items

    def query(self, point: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Obstacles within ``radius`` of ``point``, with periodic images.

        Parameters
        ----------
        point : (x, y)
            Any position (unwrapped positions are folded into the box).
        radius : float
            Search radius, at most half the smaller box side (so that each obstacle
            appears at most once).

        Returns
        -------
        indices : ndarray of int64
            Obstacle indices.
        displacements : ndarray, shape (k, 2)
            ``center_image - point`` for the nearest image of each obstacle found.
        """
        if not 0 < radius <= 0.5 * min(self.box):
            raise InputError(f"query radius must be in (0, {0.5 * min(self.box):g}], got {radius}")
        x, y = float(point[0]), float(point[1])
        out_idx = np.empty(self.centers.shape[0], dtype=np.int64)
        out_disp = np.empty((self.centers.shape[0], 2))
        count = neighbors_within(
            x,
            y,
            radius,
            self.centers,
            self.box[0],
            self.box[1],
            self.n_cells[0],
            self.n_cells[1],
            self.cell_start,
            self.cell_obstacles,
            out_idx,
            out_disp,
        )
        return out_idx[:count].copy(), out_disp[:count].copy()


def build_cells(
    centers: np.ndarray, lx: float, ly: float, cell_size: float
) -> tuple[int, int, np.ndarray, np.ndarray]:
    """Bin folded centres into ``nx x ny`` cells of side >= ``cell_size`` (CSR layout).

    Returns ``nx, ny, cell_start, cell_obstacles`` (see :class:`CellList`). At least one
    cell per side; cells are never smaller than ``cell_size``.
    """
    nx = max(1, math.floor(lx / cell_size))
    ny = max(1, math.floor(ly / cell_size))
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    ix = np.minimum((centers[:, 0] / (lx / nx)).astype(np.int64), nx - 1)
    iy = np.minimum((centers[:, 1] / (ly / ny)).astype(np.int64), ny - 1)
    cell = ix * ny + iy
    order = np.argsort(cell, kind="stable").astype(np.int64)
    counts = np.bincount(cell, minlength=nx * ny)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    return nx, ny, start, order


@numba.njit(cache=True, nogil=True)
def neighbors_within(
    x: float,
    y: float,
    radius: float,
    centers: np.ndarray,
    lx: float,
    ly: float,
    nx: int,
    ny: int,
    cell_start: np.ndarray,
    cell_obstacles: np.ndarray,
    out_idx: np.ndarray,
    out_disp: np.ndarray,
) -> int:
    """numba core of :meth:`CellList.query`: fill ``out_idx``/``out_disp``, return the count.

    ``(x, y)`` may be unwrapped: displacements are to the image nearest the point.
    Each cell of the block around the point is visited once, even when the block wraps
    around a small box, so each obstacle is reported at most once per image.
    """
    hx = lx / nx
    hy = ly / ny
    xw = x - lx * math.floor(x / lx)
    yw = y - ly * math.floor(y / ly)
    ix0 = math.floor((xw - radius) / hx)
    ix1 = math.floor((xw + radius) / hx)
    iy0 = math.floor((yw - radius) / hy)
    iy1 = math.floor((yw + radius) / hy)
    if ix1 - ix0 + 1 > nx:
        ix1 = ix0 + nx - 1
    if iy1 - iy0 + 1 > ny:
        iy1 = iy0 + ny - 1
    r2 = radius * radius
    count = 0
    for cx in range(ix0, ix1 + 1):
        kx = cx % nx
        for cy in range(iy0, iy1 + 1):
            ky = cy % ny
            c = kx * ny + ky
            for m in range(cell_start[c], cell_start[c + 1]):
                j = cell_obstacles[m]
                dx = centers[j, 0] - xw
                dy = centers[j, 1] - yw
                dx -= lx * math.floor(dx / lx + 0.5)
                dy -= ly * math.floor(dy / ly + 0.5)
                if dx * dx + dy * dy < r2:
                    out_idx[count] = j
                    out_disp[count, 0] = dx
                    out_disp[count, 1] = dy
                    count += 1
    return count

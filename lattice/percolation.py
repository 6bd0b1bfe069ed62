"""Void percolation: does the free space between hard discs let a point (or a roller) through?

A tracer of radius ``a`` among posts of radius ``b`` moves in the free space of discs of
radius ``r = b + a`` (``r = b`` for point tracers). Its long-time motion is bounded when
that free space does not percolate: the overlapping Lorentz gas, localised above
``phi_c = rho_c pi r^2 = 1.12808737`` (Mertens & Moore 2012; docs/design.md section 3). The paper
puts the localisation of the rollers beside this threshold (``rho_c pi (b + a)^2 = phi_L``
gives ``rho_c pi b^2 = 0.73``).

Exact method (Kerstein 1983): a path through the free space can always be pushed onto the
Voronoi network of the obstacle centres, where it stays as far from the obstacles as
possible. Along a Voronoi edge between centres ``p`` and ``q`` the clearance (distance to the
nearest centre) is smallest at the midpoint of ``pq`` when that lies on the edge, else at an
end. The free space of discs of radius ``r`` percolates iff the Voronoi edges of clearance
``> r`` percolate. Adding edges in decreasing order of clearance to a union-find that tracks
the displacement of every vertex to its root (Newman & Ziff 2001 for wrapping) gives, for
one lattice, the exact radius ``r_c`` at which the free space first wraps around the
periodic box, hence one exact sample ``phi_c(L) = rho pi r_c^2`` per realisation.

The fraction of the free space that belongs to the largest free cluster is measured on a
pixel grid (scipy.ndimage labels, merged across periodic sides).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd
from rollers.lattice.core import Lattice
from scipy import ndimage
from scipy.spatial import Voronoi
from tqdm.auto import tqdm

from rollers.core import InputError, check_positive

#: Percolation threshold phi_c = rho_c pi r^2 of overlapping discs (and of their void) in
#: 2-D, the Lorentz-gas threshold phi_L of the paper (Mertens & Moore 2012).
MERTENS_MOORE_PHI_C = 1.12808737


def critical_density(roller_radius: float, post_radius: float) -> float:
    """Localisation density rho_c pi b^2 of rollers of radius ``a`` among posts of radius ``b``.

    A roller's centre cannot come closer than ``b + a`` to a post centre, so it moves in
    the void of overlapping discs of radius ``b + a``; that void stops percolating at
    ``rho_c pi (b + a)^2 = phi_L`` (paper, last section; :data:`MERTENS_MOORE_PHI_C`), i.e.
    ``rho_c pi b^2 = phi_L (b / (b + a))^2`` (0.73 for a = 2.4 um, b = 10 um).

    Parameters
    ----------
    roller_radius, post_radius : float
        ``a >= 0`` and ``b > 0``, in one length unit.
    """
    a = check_positive("roller radius a", roller_radius, allow_zero=True)
    b = check_positive("post radius b", post_radius)
    return MERTENS_MOORE_PHI_C * (b / (b + a)) ** 2


@dataclass(frozen=True)
class VoronoiNetwork:
    """Voronoi vertices and edges of obstacle centres with their clearances.

    Attributes
    ----------
    vertices : ndarray (m, 2)
        Vertex positions (in the central box for periodic lattices, or in the window).
    edges : ndarray (k, 2) of int
        Vertex indices of each edge.
    clearance : ndarray (k,)
        Smallest distance from the edge to any obstacle centre.
    shift : ndarray (k, 2) of int
        Periodic images crossed going from ``edges[:, 0]`` to ``edges[:, 1]`` (box units);
        zeros for a window.
    box : (Lx, Ly) or None
    """

    vertices: np.ndarray
    edges: np.ndarray
    clearance: np.ndarray
    shift: np.ndarray
    box: tuple[float, float] | None


def voronoi_network(lattice: Lattice) -> VoronoiNetwork:
    """The Voronoi network of the centres with the clearance of every edge.

    Periodic lattices are tiled with their 8 neighbouring images (scipy.spatial.Voronoi has
    no periodic mode); edges are kept once, with the image shift they cross. For a window,
    the centres are mirrored across the four sides, which makes the sides themselves
    Voronoi edges at the right clearance (the free space is open at the border).
    """
    centres = lattice.centers
    if lattice.box is not None:
        return _periodic_network(centres, lattice.box)
    return _window_network(centres, lattice.window)  # type: ignore[arg-type]


def _edge_clearance(points_a, points_b, vert_a, vert_b) -> np.ndarray:
    """Minimum over a Voronoi edge of the distance to its two generating centres."""
    mid = 0.5 * (points_a + points_b)
    direction = vert_b - vert_a
    length2 = np.einsum("ij,ij->i", direction, direction)
    t = np.einsum("ij,ij->i", mid - vert_a, direction) / np.where(length2 > 0, length2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = vert_a + t[:, None] * direction
    return np.hypot(*(closest - points_a).T)


def _periodic_network(centres: np.ndarray, box: tuple[float, float]) -> VoronoiNetwork:
    n = len(centres)
    if n < 3:
        raise InputError(f"void percolation needs at least 3 obstacles, got {n}")
    size = np.asarray(box, dtype=np.float64)
    # images within a margin of a few mean spacings make the diagram exact in the box
    # (checked below by the torus topology: 2n vertices and 3n edges); else all 8 images
    spacing = math.sqrt(size[0] * size[1] / n)
    for margin in (6.0 * spacing, np.inf):
        network = _periodic_network_with_margin(centres, size, margin)
        if len(network.edges) == 3 * n and len(network.vertices) == 2 * n:
            return network
    return network


def _periodic_network_with_margin(centres, size, margin) -> VoronoiNetwork:
    offsets = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)])
    images = centres[None, :, :] + offsets[:, None, :] * size
    near = (
        (images[..., 0] > -margin)
        & (images[..., 0] < size[0] + margin)
        & (images[..., 1] > -margin)
        & (images[..., 1] < size[1] + margin)
    )
    tiled = images[near]
    diagram = Voronoi(tiled)
    ridges = np.asarray(diagram.ridge_vertices)
    pairs = np.asarray(diagram.ridge_points)
    finite = (ridges >= 0).all(axis=1)
    ridges, pairs = ridges[finite], pairs[finite]
    vertices = diagram.vertices
    # each periodic edge once: the copy whose midpoint lies in the central box (the
    # Voronoi diagram of the 3 x 3 tiling is exact there)
    midpoints = 0.5 * (vertices[ridges[:, 0]] + vertices[ridges[:, 1]])
    keep = (np.floor(midpoints / size) == 0).all(axis=1)
    ridges, pairs = ridges[keep], pairs[keep]
    clearance = _edge_clearance(
        tiled[pairs[:, 0]], tiled[pairs[:, 1]], vertices[ridges[:, 0]], vertices[ridges[:, 1]]
    )
    used, inverse = np.unique(ridges, return_inverse=True)
    cell = np.floor(vertices[used] / size).astype(np.int64)
    folded = np.mod(vertices[used] - cell * size, size)
    folded = np.where(folded >= size, 0.0, folded)
    # the same vertex seen from two tiles: equal up to rounding, merge them
    canonical = _merge_close(folded, size)
    edges = canonical[inverse.reshape(-1, 2)]
    local = inverse.reshape(-1, 2)
    shift = cell[local[:, 1]] - cell[local[:, 0]]
    n_vertices = int(canonical.max()) + 1
    folded_vertices = np.zeros((n_vertices, 2))
    folded_vertices[canonical] = folded
    return VoronoiNetwork(
        folded_vertices, edges, clearance, shift, (float(size[0]), float(size[1]))
    )


def _merge_close(points: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Label points closer than 1e-7 of the box (periodic) as one vertex."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points, boxsize=size)
    pairs = tree.query_pairs(1e-7 * float(size.max()), output_type="ndarray")
    return _components(len(points), pairs)


def _window_network(centres: np.ndarray, window: tuple[float, ...]) -> VoronoiNetwork:
    xmin, xmax, ymin, ymax = window
    points = [centres]
    points.append(np.c_[2 * xmin - centres[:, 0], centres[:, 1]])
    points.append(np.c_[2 * xmax - centres[:, 0], centres[:, 1]])
    points.append(np.c_[centres[:, 0], 2 * ymin - centres[:, 1]])
    points.append(np.c_[centres[:, 0], 2 * ymax - centres[:, 1]])
    for x_side in (xmin, xmax):  # corner images keep the sides exact near the corners
        for y_side in (ymin, ymax):
            points.append(np.c_[2 * x_side - centres[:, 0], 2 * y_side - centres[:, 1]])
    mirrored = np.vstack(points)
    if len(centres) < 1:
        raise InputError("void percolation needs at least 1 obstacle in the window")
    # far corners keep qhull from degenerate input with one or two centres
    span = max(xmax - xmin, ymax - ymin)
    far = np.array(
        [
            [xmin - 3 * span, ymin - 3 * span],
            [xmax + 3 * span, ymin - 3 * span],
            [xmin - 3 * span, ymax + 3 * span],
            [xmax + 3 * span, ymax + 3 * span],
        ]
    )
    diagram = Voronoi(np.vstack([mirrored, far]))
    ridges = np.asarray(diagram.ridge_vertices)
    pairs = np.asarray(diagram.ridge_points)
    finite = (ridges >= 0).all(axis=1)
    ridges, pairs = ridges[finite], pairs[finite]
    vertices = diagram.vertices
    tol = 1e-9 * span
    inside = (
        (vertices[:, 0] >= xmin - tol)
        & (vertices[:, 0] <= xmax + tol)
        & (vertices[:, 1] >= ymin - tol)
        & (vertices[:, 1] <= ymax + tol)
    )
    keep = inside[ridges].all(axis=1)
    ridges, pairs = ridges[keep], pairs[keep]
    allpoints = np.vstack([mirrored, far])
    clearance = _edge_clearance(
        allpoints[pairs[:, 0]],
        allpoints[pairs[:, 1]],
        vertices[ridges[:, 0]],
        vertices[ridges[:, 1]],
    )
    used, inverse = np.unique(ridges, return_inverse=True)
    edges = inverse.reshape(-1, 2)
    return VoronoiNetwork(vertices[used], edges, clearance, np.zeros_like(edges), None)


@numba.njit(cache=True)
def _first_wrap(edges, shift, order, axis, n_vertices):  # pragma: no cover - numba
    """Index (in ``order``) of the edge that first closes a winding loop, or -1.

    Union-find whose nodes carry their periodic image offset relative to their root
    (Newman & Ziff 2001): joining two nodes already in one cluster at different offsets
    closes a loop around the torus. ``axis`` 0 / 1 asks for a winding along x / y, -1 for
    either.
    """
    parent = np.arange(n_vertices)
    offset = np.zeros((n_vertices, 2), dtype=np.int64)
    path = np.empty(n_vertices, dtype=np.int64)
    for position in range(order.shape[0]):
        k = order[position]
        roots = np.empty(2, dtype=np.int64)
        offs = np.zeros((2, 2), dtype=np.int64)
        for side in range(2):
            node = edges[k, side]
            depth = 0
            while parent[node] != node:
                path[depth] = node
                depth += 1
                node = parent[node]
            ox = 0
            oy = 0
            for step in range(depth - 1, -1, -1):  # nearest to the root first
                item = path[step]
                ox += offset[item, 0]
                oy += offset[item, 1]
                offset[item, 0] = ox
                offset[item, 1] = oy
                parent[item] = node
            roots[side] = node
            offs[side, 0] = ox
            offs[side, 1] = oy
        loop_x = offs[0, 0] + shift[k, 0] - offs[1, 0]
        loop_y = offs[0, 1] + shift[k, 1] - offs[1, 1]
        if roots[0] == roots[1]:
            if (axis == 0 and loop_x != 0) or (axis == 1 and loop_y != 0):
                return position
            if axis == -1 and (loop_x != 0 or loop_y != 0):
                return position
            continue
        parent[roots[1]] = roots[0]
        offset[roots[1], 0] = loop_x
        offset[roots[1], 1] = loop_y
    return -1


def wrapping_radius(lattice: Lattice, direction: str = "any") -> float:
    """Largest disc radius at which the free space still wraps around the periodic box.

    Edges of the Voronoi network are added in decreasing order of clearance; the clearance
    of the edge that first closes a loop winding around the box (in x, y or any direction)
    is the exact threshold radius of this realisation.

    Parameters
    ----------
    lattice : Lattice with a periodic ``box``
    direction : {"any", "x", "y"}

    Returns
    -------
    float
        ``r_c`` in the lattice's length unit.
    """
    return wrapping_radii(lattice, (direction,))[direction]


def wrapping_radii(lattice: Lattice, directions=("x", "y", "any")) -> dict[str, float]:
    """:func:`wrapping_radius` for several directions from one Voronoi network."""
    if lattice.box is None:
        raise InputError("wrapping_radius needs a periodic lattice (box); use percolates()")
    for direction in directions:
        if direction not in ("any", "x", "y"):
            raise InputError(f"direction must be 'any', 'x' or 'y', got {direction!r}")
    network = voronoi_network(lattice)
    order = np.argsort(-network.clearance).astype(np.int64)
    edges = np.ascontiguousarray(network.edges, dtype=np.int64)
    shift = np.ascontiguousarray(network.shift, dtype=np.int64)
    radii = {}
    for direction in directions:
        axis = {"x": 0, "y": 1, "any": -1}[direction]
        position = _first_wrap(edges, shift, order, axis, len(network.vertices))
        radii[direction] = 0.0 if position < 0 else float(network.clearance[order[position]])
    return radii


def percolates(
    lattice: Lattice, radius: float | None = None, tracer_radius: float = 0.0, direction: str = "x"
) -> bool:
    """Does the free space between discs of ``radius + tracer_radius`` percolate?

    Parameters
    ----------
    lattice : Lattice
        Periodic (wrapping around the box) or in a window (from side to side).
    radius : float, optional
        Obstacle radius; default ``lattice.b``.
    tracer_radius : float
        Radius ``a`` of the moving particle (rollers: 2.4 um); the discs grow to ``b + a``.
    direction : {"x", "y", "any"}
        Wrap/span along x (left-right), y (bottom-top) or either.
    """
    r = _radius(lattice, radius, tracer_radius)
    if lattice.box is not None:
        return wrapping_radius(lattice, direction) > r
    return _spans_window(lattice, r, direction)


def _spans_window(lattice: Lattice, r: float, direction: str) -> bool:
    """Side-to-side crossing of a window, through Voronoi edges of clearance > r."""
    if direction not in ("any", "x", "y"):
        raise InputError(f"direction must be 'any', 'x' or 'y', got {direction!r}")
    xmin, xmax, ymin, ymax = lattice.window  # type: ignore[misc]
    if lattice.n == 0:
        return True
    network = voronoi_network(lattice)
    open_edges = network.edges[network.clearance > r]
    labels = _components(len(network.vertices), open_edges)
    tol = 1e-7 * max(xmax - xmin, ymax - ymin)
    vx, vy = network.vertices.T

    def crosses(low, high, coordinate):
        # a vertex on a side with clearance > r there: the side is reachable
        start = set(labels[(coordinate <= low + tol) & _vertex_clear(network, r)])
        end = set(labels[(coordinate >= high - tol) & _vertex_clear(network, r)])
        return bool(start & end)

    spans_x = crosses(xmin, xmax, vx)
    spans_y = crosses(ymin, ymax, vy)
    return {"x": spans_x, "y": spans_y, "any": spans_x or spans_y}[direction]


def _vertex_clear(network: VoronoiNetwork, r: float) -> np.ndarray:
    """Vertices touching at least one open edge (their own clearance exceeds r)."""
    clear = np.zeros(len(network.vertices), dtype=bool)
    open_edges = network.edges[network.clearance > r]
    clear[open_edges.ravel()] = True
    return clear


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def largest_free_cluster_fraction(
    lattice: Lattice,
    radius: float | None = None,
    tracer_radius: float = 0.0,
    pixel: float | None = None,
) -> float:
    """Fraction of the free space that belongs to its largest connected cluster.

    Measured on a grid of side ``pixel`` (default ``r / 8``); clusters are joined across
    the periodic sides of a box (4-connectivity). 1 well below the threshold, small above.
    """
    r = _radius(lattice, radius, tracer_radius)
    step = pixel if pixel is not None else r / 8.0
    check_positive("pixel", step)
    if lattice.box is not None:
        xmin, ymin, xmax, ymax = 0.0, 0.0, lattice.box[0], lattice.box[1]
    else:
        xmin, xmax, ymin, ymax = lattice.window  # type: ignore[misc]
    nx = max(1, math.ceil((xmax - xmin) / step))
    ny = max(1, math.ceil((ymax - ymin) / step))
    if nx * ny > 50_000_000:
        raise InputError(f"grid of {nx} x {ny} pixels is too large; give a coarser pixel")
    free = _free_grid(lattice, r, xmin, ymin, (xmax - xmin) / nx, (ymax - ymin) / ny, nx, ny)
    if not free.any():
        return 0.0
    labels, count = ndimage.label(free)
    if lattice.box is not None:
        labels = _merge_periodic(labels, count)
    sizes = np.bincount(labels.ravel())[1:]
    return float(sizes.max() / free.sum())


def _free_grid(lattice, r, x0, y0, dx, dy, nx, ny) -> np.ndarray:
    covered = np.zeros((ny, nx), dtype=bool)
    centres = lattice.centers
    if lattice.box is not None:  # images of discs crossing a side
        box = np.asarray(lattice.box)
        offsets = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)])
        centres = (centres[None] + offsets[:, None] * box).reshape(-1, 2)
    reach_x, reach_y = math.ceil(r / dx) + 1, math.ceil(r / dy) + 1
    for cx, cy in centres:
        j = (cx - x0) / dx - 0.5
        i = (cy - y0) / dy - 0.5
        j0, j1 = max(0, int(j) - reach_x), min(nx, int(j) + reach_x + 2)
        i0, i1 = max(0, int(i) - reach_y), min(ny, int(i) + reach_y + 2)
        if j0 >= j1 or i0 >= i1:
            continue
        xs = x0 + (np.arange(j0, j1) + 0.5) * dx - cx
        ys = y0 + (np.arange(i0, i1) + 0.5) * dy - cy
        covered[i0:i1, j0:j1] |= xs[None, :] ** 2 + ys[:, None] ** 2 < r * r
    return ~covered


def _merge_periodic(labels: np.ndarray, count: int) -> np.ndarray:
    parent = np.arange(count + 1)

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for a, b in ((labels[:, 0], labels[:, -1]), (labels[0, :], labels[-1, :])):
        both = (a > 0) & (b > 0)
        for u, v in set(zip(a[both].tolist(), b[both].tolist(), strict=True)):
            ru, rv = root(u), root(v)
            if ru != rv:
                parent[max(ru, rv)] = min(ru, rv)
    roots = np.array([root(k) for k in range(count + 1)])
    return roots[labels]


def _radius(lattice: Lattice, radius: float | None, tracer_radius: float) -> float:
    base = radius if radius is not None else lattice.b
    if base is None:
        raise InputError("obstacle radius: give radius or a lattice with b")
    check_positive("tracer radius", tracer_radius, allow_zero=True)
    return check_positive("obstacle radius", base) + float(tracer_radius)


def threshold_samples(
    n_obstacles: int = 4000,
    seeds: Sequence[int] | int = 20,
    direction: str = "any",
    progress: bool = False,
) -> pd.DataFrame:
    """Exact per-realisation void-percolation thresholds of Poisson discs in a periodic box.

    For each seed, ``n_obstacles`` Poisson centres (unit density, a square box of side
    ``sqrt(n_obstacles)``) give the radius ``r_c`` at which the free space stops wrapping,
    and ``phi_c = rho pi r_c^2``. ``direction="xy"`` gives two rows per seed, the wrapping
    along x and along y of the same lattice (one Voronoi network). The mean over seeds
    converges to the infinite-lattice threshold 1.128 (Mertens & Moore 2012) as
    ``n_obstacles`` grows.

    Returns
    -------
    DataFrame with columns ``seed``, ``direction``, ``n``, ``box``, ``r_c``, ``phi_c``.
    """
    from rollers.lattice.generate import poisson_lattice

    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    directions = ("x", "y") if direction == "xy" else (direction,)
    side = math.sqrt(n_obstacles)
    rows = []
    for seed in tqdm(seed_list, desc="void percolation", disable=not progress):
        lattice = poisson_lattice(rho=1.0, box=side, l=1.0, seed=seed)
        for name, r_c in wrapping_radii(lattice, directions).items():
            rows.append(
                {
                    "seed": seed,
                    "direction": name,
                    "n": lattice.n,
                    "box": side,
                    "r_c": r_c,
                    "phi_c": lattice.rho * math.pi * r_c**2,
                }
            )
    return pd.DataFrame(rows)


def percolation_sweep(
    phis: Sequence[float],
    n_obstacles: int = 4000,
    seeds: Sequence[int] | int = 10,
    direction: str = "x",
    progress: bool = False,
) -> pd.DataFrame:
    """Wrapping probability of the free space versus reduced density ``phi = rho pi r^2``.

    Each seed's exact threshold (:func:`threshold_samples`) decides all densities at once:
    the lattice at density ``phi`` is the same point set with discs of radius
    ``sqrt(phi / (pi rho))``, so its free space wraps iff ``phi < phi_c(seed)``.

    Returns
    -------
    DataFrame with columns ``phi``, ``wrapping_probability``, ``n_samples``.
    """
    samples = threshold_samples(n_obstacles, seeds, direction, progress)["phi_c"].to_numpy()
    grid = np.asarray(phis, dtype=np.float64)
    probability = (samples[None, :] > grid[:, None]).mean(axis=1)
    return pd.DataFrame(
        {"phi": grid, "wrapping_probability": probability, "n_samples": len(samples)}
    )

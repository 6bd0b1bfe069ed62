"""Posts that no picture can show: the count correction of :func:`.segment_posts`.

Posts are placed uniformly at random and overlap freely (paper, "Experimental setup";
docs/design.md section 2), so some are covered almost entirely by their neighbours. A post
whose circumference lies almost wholly inside other posts leaves no edge in the picture
and is missed by every segmentation, which biases the count low (~4.5% at
rho pi b^2 = 0.89, ~8% at 1.1). For Poisson discs the expected fraction ``h(phi)`` of
posts with less than ``MIN_VISIBLE_EDGE`` of their circumference outside every other post
depends on ``phi = rho pi b^2`` alone; it is tabulated here from a seeded Monte Carlo
(:func:`hidden_fraction_monte_carlo`, 200,000 posts in a periodic box per density, seed
2026; ``tests/test_segment_hidden.py`` reproduces it with an independent seed).

The corrected density solves ``phi = phi_count / (1 - h(phi))`` (the posts seen are the
fraction ``1 - h`` of all of them, at the true density ``phi``) by fixed point.

Assumptions, to state beside every corrected number:

* the posts are Poisson (uniform, independent) discs of one radius ``b``;
* the segmentation's count (false posts included: they offset part of the misses) equals
  the number of posts with at least ``MIN_VISIBLE_EDGE`` = 3% of their circumference
  exposed (an arc of ~0.19 b). The segmentation keeps no disc that shows less of its own
  edge among the other discs found (:func:`~rollers.lattice.segmentation.segment_posts`),
  so the limit is its rule, not a constant tuned to its thresholds: on pictures drawn by
  another model (tests/test_segment_robustness.py) it finds 94-99% of the posts above the
  limit at rho pi b^2 = 1.1. The limit was 1%, calibrated on synthetic pictures against
  an exact stage that kept buried discs (``scripts/calibrate_hidden_edge.py`` checks
  either on calibration pictures). Whatever else the segmentation misses or adds stays in
  the corrected count as an error;
* bulk geometry: posts near the picture's border are treated like the others.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

MIN_VISIBLE_EDGE = 0.03  # fraction of a post's circumference below which it counts as unseen
TABLE_RHO_PI_B2 = np.round(np.arange(0.0, 1.601, 0.05), 2)
# h(phi) = hidden_fraction_monte_carlo(phi, MIN_VISIBLE_EDGE, n_posts=200_000, seed=2026)
# fmt: off
TABLE_HIDDEN = np.array(
    [
        0.00000, 0.00000, 0.00002, 0.00013, 0.00037, 0.00076, 0.00147, 0.00250,
        0.00375, 0.00541, 0.00748, 0.01005, 0.01341, 0.01714, 0.02142, 0.02613,
        0.03205, 0.03838, 0.04548, 0.05280, 0.06130, 0.07046, 0.08004, 0.09029,
        0.10104, 0.11288, 0.12485, 0.13773, 0.15100, 0.16479, 0.17900, 0.19390,
        0.20862,
    ]
)
# fmt: on


def visible_edge_fractions(
    centres: np.ndarray, radius: float, box: float | None = None, n_angles: int = 1024
) -> np.ndarray:
    """Fraction of each disc's circumference that lies outside every other disc.

    Disc ``j`` at distance ``d < 2R`` from disc ``i`` hides the arc of ``i``'s circle within
    ``acos(d / 2R)`` of the direction to ``j``; the arcs are marked on ``n_angles`` bins
    (difference array, so the cost is per pair, not per bin).

    Parameters
    ----------
    centres : ndarray (n, 2)
    radius : float
    box : float, optional
        Side of a periodic square box ``[0, box)^2``; None for open space.
    n_angles : int

    Returns
    -------
    ndarray (n,) in [0, 1]
    """
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    n = len(centres)
    if n < 2:
        return np.ones(n)
    tree = cKDTree(centres % box if box else centres, boxsize=box)
    pairs = tree.query_pairs(2.0 * radius, output_type="ndarray")
    first = np.concatenate([pairs[:, 0], pairs[:, 1]])
    second = np.concatenate([pairs[:, 1], pairs[:, 0]])
    delta = centres[second] - centres[first]
    if box:
        delta -= box * np.round(delta / box)
    distance = np.hypot(delta[:, 0], delta[:, 1])
    direction = np.arctan2(delta[:, 1], delta[:, 0]) % (2 * math.pi)
    half = np.arccos(np.clip(distance / (2.0 * radius), 0.0, 1.0))
    scale = n_angles / (2 * math.pi)
    start = np.floor((direction - half) * scale).astype(np.int64) + n_angles  # >= 0
    stop = np.ceil((direction + half) * scale).astype(np.int64) + n_angles
    visible = np.ones(n)
    chunk = max(1, 2_000_000 // n_angles)  # rows per block: bounded memory
    for low in range(0, n, chunk):
        rows = (first >= low) & (first < low + chunk)
        size = min(chunk, n - low)
        marks = np.zeros((size, 3 * n_angles + 1), dtype=np.int32)  # three turns: no wrap
        np.add.at(marks, (first[rows] - low, start[rows]), 1)
        np.add.at(marks, (first[rows] - low, stop[rows]), -1)
        turns = (np.cumsum(marks, axis=1)[:, : 3 * n_angles] > 0).reshape(size, 3, n_angles)
        hidden = turns.any(axis=1)
        visible[low : low + size] = 1.0 - hidden.mean(axis=1)
    return visible


def hidden_fraction_monte_carlo(
    rho_pi_b2: float, min_visible: float = MIN_VISIBLE_EDGE, n_posts: int = 200_000, seed: int = 0
) -> float:
    """Fraction of Poisson posts with less than ``min_visible`` of their edge exposed.

    ``n_posts`` Poisson discs of radius 1 in a periodic box at density ``rho_pi_b2 / pi``.
    """
    if rho_pi_b2 <= 0:
        return 0.0
    rng = np.random.default_rng(seed)
    box = math.sqrt(n_posts * math.pi / rho_pi_b2)
    centres = rng.uniform(0.0, box, (rng.poisson(n_posts), 2))
    visible = visible_edge_fractions(centres, 1.0, box)
    return float(np.mean(visible < min_visible))


def hidden_fraction(rho_pi_b2: float) -> float:
    """``h(phi)``: expected fraction of posts no picture shows, interpolated in the table."""
    return float(np.interp(rho_pi_b2, TABLE_RHO_PI_B2, TABLE_HIDDEN))


def corrected_rho_pi_b2(rho_pi_b2_count: float) -> tuple[float, float]:
    """Solve ``phi = phi_count / (1 - h(phi))`` by fixed point; returns ``(phi, h(phi))``.

    The map is a contraction (``h`` is small and smooth): a few iterations converge.
    """
    phi = float(rho_pi_b2_count)
    if not math.isfinite(phi) or phi <= 0:
        return phi, 0.0
    for _ in range(100):
        hidden = hidden_fraction(phi)
        new = rho_pi_b2_count / (1.0 - hidden)
        if abs(new - phi) < 1e-10:
            break
        phi = new
    return phi, hidden_fraction(phi)

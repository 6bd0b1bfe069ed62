"""Posts that no picture can show: the count correction of :func:`.segment_posts`.

Posts are placed uniformly at random and overlap freely (paper, "Experimental setup";
docs/design.md section 2), so some are covered almost entirely by their neighbours. A post
whose circumference lies almost wholly inside other posts leaves no edge in the picture
and is missed by every segmentation, which biases the count low (~4.5% at
rho pi b^2 = 0.89, ~8% at 1.1). For Poisson discs the expected fraction ``h(phi)`` of
posts that the count leaves out (below) depends on ``phi = rho pi b^2`` alone; it is
tabulated here from a seeded Monte Carlo
(:func:`hidden_fraction_monte_carlo`, 200,000 posts in a periodic box per density, seed
2026; ``tests/test_segment_hidden.py`` reproduces it with an independent seed).

A picture's border hides posts too: a post centred inside it within ``b`` of the border
whose exposed edge lies beyond the border shows nothing in the picture. Per unit length of
border their number is ``k(phi) rho b`` (:func:`frame_hidden_monte_carlo`, tabulated the
same way), so a ``W x H`` picture loses the fraction ``k(phi) F`` of its posts,
``F = b 2 (W + H) / (W H)`` (:func:`frame_ratio`; 0.07 for 512^2 px at b = 8.7 px, where
``k F`` is 0.13% at phi = 0.45, 0.40% at 0.75, 0.59% at 1.1, by the count below).

The corrected density solves ``phi = phi_count / (1 - h(phi) - k(phi) F)`` (the posts seen
are the fraction ``1 - h - k F`` of all of them, at the true density ``phi``) by fixed
point.

The count counts the posts found that show at least ``COUNT_VISIBLE_EDGE`` = 6% of their
circumference outside every other post found; ``h(phi)`` is the fraction of Poisson posts
that such a count leaves out, by the same two steps (:func:`hidden_fraction_monte_carlo`
with ``count_visible``): a post showing less than ``MIN_VISIBLE_EDGE`` = 3% among all is
kept by no segmentation, and of those kept the ones showing less than 6% among the kept are
not counted. Posts showing 3-6% are the ones a segmentation finds least often (recall 0.4-0.7
at rho pi b^2 = 1.1 on tests/test_segment_robustness.py's pictures, 0.995 above 20%), so
the count does not depend on how many of them it found. At rho pi b^2 = 1.1 on 13
appearances (512^2, b given; ``scripts/count_limit_experiment.py``), counting from 3% left
the corrected count -4.5 to +1.2% at a post step of 20 noise sigmas and -5.5 to -1.6% at
10; from 6%, -2.3 to +1.7% and -3.7 to -0.5%; from 10%, -0.1 to +5.2% and -1.8 to +2.2%
(the discs a segmentation misses among 3-20% leave their neighbours' edges more exposed,
which the Monte Carlo does not see; at 0.45-0.75 every limit within 3% at 20 sigmas;
docs/segmentation_robustness.md, "The count").

Assumptions, to state beside every corrected number:

* the posts are Poisson (uniform, independent) discs of one radius ``b``;
* the segmentation finds every post with at least ``MIN_VISIBLE_EDGE`` = 3% of its
  circumference exposed (an arc of ~0.19 b) and no other; it keeps no disc that shows
  less of its own edge among the other discs found
  (:func:`~rollers.lattice.segmentation.segment_posts`), so that limit is its rule, not a
  constant tuned to its thresholds. Misses of posts showing over 6% and false posts stay in
  the corrected count as errors (the limit was 1%, calibrated on synthetic pictures
  against an exact stage that kept buried discs; ``scripts/calibrate_hidden_edge.py``);
* a straight border: the corners of the picture (where two borders hide more) are left
  out, a share ~b / W of the border's own correction.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

MIN_VISIBLE_EDGE = 0.03  # fraction of a post's circumference below which it counts as unseen
COUNT_VISIBLE_EDGE = 0.06  # the count: discs kept that show at least this much among them
TABLE_RHO_PI_B2 = np.round(np.arange(0.0, 1.601, 0.05), 2)
# h(phi) = hidden_fraction_monte_carlo(
#     phi, MIN_VISIBLE_EDGE, n_posts=200_000, seed=2026, count_visible=COUNT_VISIBLE_EDGE)
# fmt: off
TABLE_HIDDEN = np.array(
    [
        0.00000, 0.00000, 0.00005, 0.00029, 0.00072, 0.00151, 0.00261, 0.00414,
        0.00641, 0.00918, 0.01233, 0.01649, 0.02118, 0.02688, 0.03301, 0.04034,
        0.04788, 0.05654, 0.06606, 0.07590, 0.08602, 0.09725, 0.10894, 0.12093,
        0.13340, 0.14687, 0.16082, 0.17477, 0.18923, 0.20359, 0.21850, 0.23307,
        0.24824,
    ]
)
# fmt: on
# k(phi) = frame_hidden_monte_carlo(
#     phi, MIN_VISIBLE_EDGE, n_posts=200_000, seed=2026, count_visible=COUNT_VISIBLE_EDGE)
# fmt: off
TABLE_FRAME = np.array(
    [
        0.00000, 0.00023, 0.00123, 0.00271, 0.00514, 0.00836, 0.01098, 0.01576,
        0.01974, 0.02476, 0.02989, 0.03569, 0.04129, 0.04656, 0.05226, 0.05822,
        0.06286, 0.06784, 0.07294, 0.07785, 0.08175, 0.08658, 0.08898, 0.09228,
        0.09564, 0.09787, 0.09909, 0.10149, 0.10362, 0.10106, 0.10214, 0.10318,
        0.10012,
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
    first, start, stop = _arc_marks(centres, radius, box, n_angles)
    visible = np.ones(n)
    for low, hidden in _hidden_arcs(first, start, stop, n, n_angles):
        visible[low : low + len(hidden)] = 1.0 - hidden.mean(axis=1)
    return visible


def _arc_marks(centres, radius, box, n_angles):
    """Per pair of overlapping discs (both orders): the disc, and the first and last
    angle bins (offset by one turn, so >= 0) of its arc that the other disc hides."""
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
    return first, start, stop


def _hidden_arcs(first, start, stop, n, n_angles):
    """Yield ``(low, hidden)``: for discs ``low, low + 1, ...`` a boolean (disc, angle
    bin) array, True where another disc hides that bin (blocks of rows: bounded memory)."""
    chunk = max(1, 2_000_000 // n_angles)
    for low in range(0, n, chunk):
        rows = (first >= low) & (first < low + chunk)
        size = min(chunk, n - low)
        marks = np.zeros((size, 3 * n_angles + 1), dtype=np.int32)  # three turns: no wrap
        np.add.at(marks, (first[rows] - low, start[rows]), 1)
        np.add.at(marks, (first[rows] - low, stop[rows]), -1)
        turns = (np.cumsum(marks, axis=1)[:, : 3 * n_angles] > 0).reshape(size, 3, n_angles)
        yield low, turns.any(axis=1)


def hidden_fraction_monte_carlo(
    rho_pi_b2: float,
    min_visible: float = MIN_VISIBLE_EDGE,
    n_posts: int = 200_000,
    seed: int = 0,
    count_visible: float | None = None,
) -> float:
    """Fraction of Poisson posts with less than ``min_visible`` of their edge exposed.

    ``n_posts`` Poisson discs of radius 1 in a periodic box at density ``rho_pi_b2 / pi``.
    With ``count_visible``, the fraction not counted the way :func:`.segment_posts` counts:
    the posts showing ``min_visible`` among all are the ones kept, and of those the ones
    showing ``count_visible`` among the kept are counted (a post's neighbours that no
    segmentation keeps leave more of its edge exposed).
    """
    if rho_pi_b2 <= 0:
        return 0.0
    rng = np.random.default_rng(seed)
    box = math.sqrt(n_posts * math.pi / rho_pi_b2)
    centres = rng.uniform(0.0, box, (rng.poisson(n_posts), 2))
    visible = visible_edge_fractions(centres, 1.0, box)
    if count_visible is None:
        return float(np.mean(visible < min_visible))
    shown = visible_edge_fractions(centres[visible >= min_visible], 1.0, box)
    return 1.0 - float(np.sum(shown >= count_visible)) / len(centres)


FRAME_STRIP = 3.0  # radii between the virtual picture borders of the frame Monte Carlo


def frame_hidden_monte_carlo(
    rho_pi_b2: float,
    min_visible: float = MIN_VISIBLE_EDGE,
    n_posts: int = 200_000,
    seed: int = 0,
    n_angles: int = 1024,
    count_visible: float | None = None,
) -> float:
    """``k(phi)``: the posts a picture's border hides, per radius of border and density.

    A post centred inside a picture at ``t < R`` from its border has the part of its edge
    beyond the border outside the picture; when what it shows of its edge outside the other
    posts lies there, no segmentation of the picture finds it, though it shows
    ``min_visible`` in the bulk. Per unit length of a straight border their number is
    ``k(phi) rho R`` (``rho`` the posts' number density), so a ``W x H`` picture loses the
    fraction ``k(phi) R 2 (W + H) / (W H)`` of its posts to its border, besides ``h(phi)``.
    Measured on ``n_posts`` Poisson discs of radius 1 in a periodic box, with virtual
    borders every ``FRAME_STRIP`` radii, along x and along y in turn (the picture on the
    side of larger coordinates): each post within 1 of the border before it counts when
    its edge shows ``min_visible`` in the bulk but not on the picture's side. With
    ``count_visible`` (as :func:`hidden_fraction_monte_carlo`): among the posts showing
    ``min_visible``, those counted in the bulk (``count_visible`` among them) and not on
    the picture's side; still per post of all.
    """
    if rho_pi_b2 <= 0:
        return 0.0
    rng = np.random.default_rng(seed)
    box = math.sqrt(n_posts * math.pi / rho_pi_b2)
    centres = rng.uniform(0.0, box, (rng.poisson(n_posts), 2))
    n = len(centres)
    if count_visible is not None:
        kept = visible_edge_fractions(centres, 1.0, box, n_angles) >= min_visible
        centres, min_visible = centres[kept], count_visible
    lost = _frame_lost(centres, box, min_visible, n_angles)
    # per border length L and density n / box^2: lost / (2 (box / FRAME_STRIP) box) / n
    return FRAME_STRIP * lost / (2.0 * n)


def _frame_lost(centres, box, min_visible, n_angles) -> int:
    """The posts of :func:`frame_hidden_monte_carlo` that its virtual borders hide."""
    first, start, stop = _arc_marks(centres, 1.0, box, n_angles)
    angles = (np.arange(n_angles) + 0.5) * (2 * math.pi / n_angles)
    offsets = np.stack([np.cos(angles), np.sin(angles)])  # (axis, angle bin)
    lost = 0
    for low, hidden in _hidden_arcs(first, start, stop, len(centres), n_angles):
        block = centres[low : low + len(hidden)]
        shown = ~hidden
        bulk = shown.mean(axis=1) >= min_visible
        for axis in (0, 1):
            t = block[:, axis] % FRAME_STRIP  # distance to the border before the post
            near = bulk & (t < 1.0)
            beyond = offsets[axis][None, :] < -t[near, None]  # edge bins past the border
            framed = (shown[near] & ~beyond).mean(axis=1)
            lost += int(np.sum(framed < min_visible))
    return lost


def frame_ratio(shape, radius_px: float) -> float:
    """``R 2 (W + H) / (W H)`` of a ``(H, W)`` picture: times ``k(phi)``, the fraction of
    its posts its border hides (:func:`frame_hidden_monte_carlo`)."""
    height, width = float(shape[0]), float(shape[1])
    if height <= 0 or width <= 0:
        return 0.0
    return float(radius_px) * 2.0 * (height + width) / (height * width)


def frame_hidden(rho_pi_b2: float) -> float:
    """``k(phi)``, interpolated in its table (:func:`frame_hidden_monte_carlo`)."""
    return float(np.interp(rho_pi_b2, TABLE_RHO_PI_B2, TABLE_FRAME))


def hidden_fraction(rho_pi_b2: float) -> float:
    """``h(phi)``: expected fraction of posts the count leaves out (those no picture shows,
    and those showing less than ``COUNT_VISIBLE_EDGE`` among the posts kept), interpolated
    in the table."""
    return float(np.interp(rho_pi_b2, TABLE_RHO_PI_B2, TABLE_HIDDEN))


def corrected_rho_pi_b2(rho_pi_b2_count: float, frame: float = 0.0) -> tuple[float, float]:
    """Solve ``phi = phi_count / (1 - h(phi) - k(phi) frame)`` by fixed point; returns
    ``(phi, h(phi) + k(phi) frame)``, the fraction of the posts assumed not counted.
    ``phi_count`` is the density of the posts counted: those found that show at least
    ``COUNT_VISIBLE_EDGE`` of their edge among the others kept (:func:`.segment_posts`).

    ``frame`` is :func:`frame_ratio` of the picture counted (0: bulk geometry, an
    unbounded picture): its border hides ``k(phi) frame`` of its posts besides the
    ``h(phi)`` that the other posts hide. The map is a contraction (``h`` and ``k frame``
    are small and smooth): a few iterations converge.
    """
    phi = float(rho_pi_b2_count)
    if not math.isfinite(phi) or phi <= 0:
        return phi, 0.0

    def unseen(value: float) -> float:
        return hidden_fraction(value) + frame_hidden(value) * frame

    phi = solve_uncounted(phi, unseen)
    return phi, unseen(phi)


def solve_uncounted(rho_pi_b2_count: float, unseen) -> float:
    """``phi = phi_count / (1 - unseen(phi))`` by fixed point (:func:`corrected_rho_pi_b2`
    with its tables; ``scripts/count_limit_experiment.py`` with tables of other limits)."""
    phi = float(rho_pi_b2_count)
    for _ in range(100):
        new = rho_pi_b2_count / (1.0 - unseen(phi))
        if abs(new - phi) < 1e-10:
            break
        phi = new
    return phi

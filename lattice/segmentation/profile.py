"""The picture's own post: what a single post looks like beyond the blurred-disc model.

The exact picture model (:mod:`~rollers.lattice.segmentation.exact_model`) draws a post
as a sharp disc blurred by a Gaussian. A real post is not that: its rim may mix two blur
widths (resist wall, optics), a halo may ring it, its top may be domed or dark-centred, a
temporal median may leave a tanh-like edge. Left unmodelled, every such departure is
residual around every post, and a second disc always explains some of it: the exact stage
then splits single posts (precision 0.91 on fluorescence posts with a two-blur rim, +50% of
posts on a roller movie's median).

This module measures the departure on the picture itself: the residual of the exact
model as a function of the distance ``d`` to the nearest post centre,

    Delta(d) = median { c(p) - (G_sigma * A)(p) : p nearest to one post and
                                                   farther than the reach from all others },

binned in ``d`` (0.25 px), smoothed, and zero where too few clean pixels were seen. The
picture model becomes ``M = G_sigma * A + Delta(d_nearest)``: a pixel takes the departure
of its nearest post (the halo of the union's nearest post; at the union's boundary, the
post whose edge it is). Its derivative with respect to that centre enters the refits.
The deep interior of the union, where this composition is least sure and where a second
disc changes nothing of the blurred disc, does not vote on the exact stage's decisions
(:class:`~rollers.lattice.segmentation.exact_model.Crop`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from rollers.lattice.segmentation.fast_kernels import _norm

PROFILE_STEP = 0.25  # px per bin of the distance to the centre
PROFILE_REACH = 6.0  # px beyond the radius (halo rings within it)
MIN_PIXELS_PER_BIN = 40  # fewer clean pixels at a distance: no correction there
MAX_WIDEN = 4  # ... unless the bins within this many on each side hold them (1 px)
MIN_WINDOW_POSTS = 5  # ... and they come from this many posts at least
WIDEN_INSIDE = 2.0  # px: bins nearer the centre than R - this are not widened
MIN_POSTS = 20  # fewer posts with clean pixels: no profile (the median of a few is not one)


@dataclass(frozen=True)
class Profile:
    """``Delta(d)``: the mean departure of the picture's posts from the blurred disc.

    Attributes
    ----------
    values : ndarray
        ``Delta`` at ``d = 0, step, 2 step, ...`` (coverage units); 0 beyond the last.
    step : float
        Bin width in px.
    n_posts : int
        Posts that contributed clean pixels.
    scatter : ndarray
        Robust spread of the clean pixels about ``Delta`` per bin (noise and post-to-post
        differences together).
    halo_margin : float
        How far (px) beyond the other posts' blurred edges the clean pixels were:
        ``PROFILE_REACH``, or 0 when too few posts stood that far from all others.
    """

    values: np.ndarray
    step: float
    n_posts: int
    scatter: np.ndarray
    halo_margin: float = PROFILE_REACH

    @property
    def reach(self) -> float:
        return self.step * (len(self.values) - 1)

    def at(self, distance: np.ndarray) -> np.ndarray:
        grid = np.arange(len(self.values)) * self.step
        return np.interp(distance, grid, self.values, right=0.0)


def learn_profile(
    coverage: np.ndarray,
    model: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    noise: float,
) -> Profile | None:
    """Measure ``Delta(d)`` from the pixels that only one post reaches (module docstring).

    ``model`` is the exact model ``G_sigma * A`` of ``centres`` on the whole picture.
    None when fewer than ``MIN_POSTS`` posts contribute.
    """
    if len(centres) < 2:
        return None
    outer = radius + PROFILE_REACH
    height, width = coverage.shape
    stride = 1 if height * width <= 1_200_000 else 2
    rows, cols = np.mgrid[0:height:stride, 0:width:stride]
    # the two nearest centres as far as the clean test below reads them (as cKDTree's
    # query with distance_upper_bound=2 outer did, when that is nearer)
    reach = min(outer + outer, outer + 4.0 * sigma + 2.0)
    distance, index = two_nearest_discs(
        np.ascontiguousarray(centres, dtype=np.float64),
        rows.ravel(),
        cols.ravel(),
        reach,
        height,
        width,
    )
    d1, d2 = distance[:, 0], distance[:, 1]
    for margin in (PROFILE_REACH, 0.0):
        # clean: within the profile's reach of one post, beyond every other post's edge,
        # blur and (margin) halo
        clean = (d1 < outer) & (d2 > radius + margin + 4.0 * sigma + 1.0)
        owners = index[clean, 0]
        if len(np.unique(owners)) >= MIN_POSTS:
            break
        # too few posts stand that far from all others (posts of R = 5 px at rho pi b^2 =
        # 0.75 on 320^2: none, and the exact stage split 146 of 908 posts): the pixels
        # beyond the others' blurred edges, their halos let in
    else:
        return None
    residual = (coverage - model)[rows.ravel()[clean], cols.ravel()[clean]]
    bins = np.floor(d1[clean] / PROFILE_STEP + 0.5).astype(np.int64)
    n_bins = math.ceil(outer / PROFILE_STEP) + 1
    values = np.zeros(n_bins)
    scatter = np.full(n_bins, noise)
    order = np.argsort(bins, kind="stable")
    bins, residual, owners = bins[order], residual[order], owners[order]
    edges = np.searchsorted(bins, np.arange(n_bins + 1))
    for b in range(n_bins):
        # the interior (nearer than R - 2 px) keeps its own bins: widened, they moved the
        # decisions on 512^2 grid pictures of R = 8.7 px whose edge bins hold enough
        widen = MAX_WIDEN if b * PROFILE_STEP >= radius - WIDEN_INSIDE else 0
        low, high = _filled_window(edges, owners, b, widen)
        if high > low:
            chunk = residual[edges[low] : edges[high]]
            values[b] = np.median(chunk)
            scatter[b] = 1.4826 * np.median(np.abs(chunk - values[b]))
    # light smoothing over ~1 px, and a taper to 0 over the last px of the reach
    smooth = np.convolve(np.pad(values, 2, mode="edge"), np.ones(5) / 5.0, mode="valid")
    taper = np.clip((outer - np.arange(n_bins) * PROFILE_STEP) / 1.0, 0.0, 1.0)
    return Profile(
        values=smooth * taper,
        step=PROFILE_STEP,
        n_posts=len(np.unique(owners)),
        scatter=scatter,
        halo_margin=margin,
    )


def _filled_window(
    edges: np.ndarray, owners: np.ndarray, b: int, widen: int = MAX_WIDEN
) -> tuple[int, int]:
    """The bins ``low..high - 1`` whose pixels give bin ``b``'s median: ``b`` alone when it
    holds ``MIN_PIXELS_PER_BIN``, else ``b`` and up to ``widen`` bins on each side
    until they hold as many pixels of ``MIN_WINDOW_POSTS`` posts or more (``owners``: each
    pixel's post, in bin order); none: ``(b, b)``, no correction.

    Small posts have few clean pixels at each distance: on a 320^2 picture of posts of
    R = 5 px (rho pi b^2 = 0.45, an erf edge of 1.7 px; 44 posts with clean pixels) every
    bin of the edge held fewer than 40, the profile was zero there and the exact stage split
    260 of 560 posts (precision 0.74); 640^2 of the same, 139 posts, learned it."""
    n_bins = len(edges) - 1
    for half in range(widen + 1):
        low, high = max(b - half, 0), min(b + half + 1, n_bins)
        if edges[high] - edges[low] < MIN_PIXELS_PER_BIN:
            continue
        if half == 0 or len(np.unique(owners[edges[low] : edges[high]])) >= MIN_WINDOW_POSTS:
            return low, high
    return b, b


@numba.njit(cache=True)
def _nearest_discs(
    centres, which, reach, distance, nearest, x_offset, y_offset
):  # pragma: no cover
    """Lower ``distance`` (and set ``nearest``) with the discs ``which`` within ``reach``."""
    height, width = distance.shape
    _nearest_window(
        centres, which, reach, distance, nearest, x_offset, y_offset, 0, height, 0, width
    )


@numba.njit(cache=True)
def _nearest_window(
    centres, which, reach, distance, nearest, x_offset, y_offset, ia, ib, ja, jb
):  # pragma: no cover
    """:func:`_nearest_discs` on the rows ``ia..ib - 1`` and columns ``ja..jb - 1`` only
    (each of those pixels as there: the exact refit reads them inside the crop's margin).

    The loops run on row views indexed from 0, which the compiler then vectorises without
    negative-index checks: this term was a third of an exact refit's trial."""
    for k in which:
        cx = centres[k, 0] - x_offset
        cy = centres[k, 1] - y_offset
        j0 = max(ja, math.floor(cx - reach))
        j1 = min(jb - 1, math.ceil(cx + reach))
        i0 = max(ia, math.floor(cy - reach))
        i1 = min(ib - 1, math.ceil(cy + reach))
        if j1 < j0:
            continue
        for i in range(i0, i1 + 1):
            dy = i - cy
            row = distance[i, j0 : j1 + 1]
            owner = nearest[i, j0 : j1 + 1]
            for u in range(j1 - j0 + 1):
                d = _norm(j0 + u - cx, dy)
                if d < row[u]:
                    row[u] = d
                    owner[u] = k


@numba.njit(cache=True)
def _finish_delta(distance, nearest, values, step):  # pragma: no cover - numba
    """``Delta`` and its slope at each pixel's distance to its nearest disc (``nearest`` set
    to -1 beyond the profile's reach), row by row on views."""
    height, width = distance.shape
    return _finish_window(distance, nearest, values, step, 0, height, 0, width)


@numba.njit(cache=True)
def _finish_window(distance, nearest, values, step, ia, ib, ja, jb):  # pragma: no cover
    """:func:`_finish_delta` on the rows ``ia..ib - 1`` and columns ``ja..jb - 1`` only
    (zeros elsewhere, ``nearest`` left as given there)."""
    height, width = distance.shape
    out = np.zeros((height, width))
    slope = np.zeros((height, width))
    n_values = values.shape[0]
    for i in range(ia, ib):
        owner, at = nearest[i, ja:jb], distance[i, ja:jb]
        value, rate = out[i, ja:jb], slope[i, ja:jb]
        for j in range(jb - ja):
            if owner[j] < 0:
                continue
            position = at[j] / step
            b = int(position)
            if b >= n_values - 1:
                owner[j] = -1
                continue
            fraction = position - b
            value[j] = values[b] + fraction * (values[b + 1] - values[b])
            rate[j] = (values[b + 1] - values[b]) / step
    return out, nearest, slope


@numba.njit(cache=True)
def delta_map(centres, values, step, height, width, x_offset, y_offset):  # pragma: no cover
    """``Delta(d_nearest)`` on a crop, the nearest disc of each pixel (-1: none within the
    profile's reach) and ``Delta'(d)`` there."""
    nearest = np.full((height, width), -1, dtype=np.int64)
    distance = np.full((height, width), np.inf)
    reach = step * (values.shape[0] - 1)
    which = np.arange(centres.shape[0])
    _nearest_discs(centres, which, reach, distance, nearest, x_offset, y_offset)
    return _finish_delta(distance, nearest, values, step)


@numba.njit(cache=True)
def nearest_fixed(centres, fixed, values, step, height, width, x_offset, y_offset):
    """The distance and nearest-disc maps of :func:`delta_map` over the discs ``fixed``
    alone (a refit computes them once; :func:`delta_onto_window` adds the moving discs)."""
    nearest = np.full((height, width), -1, dtype=np.int64)
    distance = np.full((height, width), np.inf)
    reach = step * (values.shape[0] - 1)
    _nearest_discs(centres, fixed, reach, distance, nearest, x_offset, y_offset)
    return distance, nearest


@numba.njit(cache=True)
def delta_onto_window(
    centres, moving, values, step, fixed_distance, fixed_nearest, x_offset, y_offset, pad
):  # pragma: no cover
    """:func:`delta_map` of ``centres`` from :func:`nearest_fixed`'s maps (every disc not
    in ``moving``), measuring only the discs ``moving``, inside the margin ``pad`` only
    (zeros there, ``nearest`` the held discs'): an exact refit reads the term on the pixels
    that vote, a quarter fewer than the crop's."""
    height, width = fixed_distance.shape
    distance = fixed_distance.copy()
    nearest = fixed_nearest.copy()
    reach = step * (values.shape[0] - 1)
    ia, ib, ja, jb = pad, max(height - pad, pad), pad, max(width - pad, pad)
    _nearest_window(centres, moving, reach, distance, nearest, x_offset, y_offset, ia, ib, ja, jb)
    return _finish_window(distance, nearest, values, step, ia, ib, ja, jb)


@numba.njit(cache=True)
def delta_columns_onto(out, nearest, slope, centres, slots, pad, x_offset, y_offset):
    """``d Delta(d_nearest) / d(x_k, y_k)`` over a crop's inner pixels (row-major), added
    onto ``out`` (the exact refit's blurred area columns) in place: column ``2 q + t`` for
    coordinate ``t`` of the disc in slot ``q`` (``slots[k]``, -1: fixed)."""  # pragma: no cover
    height, width = nearest.shape
    inner_w = max(width - 2 * pad, 0)
    for i in range(pad, height - pad):
        for j in range(pad, width - pad):
            k = nearest[i, j]
            if k < 0 or slots[k] < 0:
                continue
            dx = x_offset + j - centres[k, 0]
            dy = y_offset + i - centres[k, 1]
            d = _norm(dx, dy) + 1e-12
            row = (i - pad) * inner_w + (j - pad)
            # d/dx_k of Delta(|p - x_k|) = -Delta'(d) (p_x - x_k) / d
            out[row, 2 * slots[k]] += -slope[i, j] * dx / d
            out[row, 2 * slots[k] + 1] += -slope[i, j] * dy / d


@numba.njit(cache=True)
def two_nearest_discs(centres, rows, cols, reach, height, width):  # pragma: no cover
    """The two nearest disc centres of each pixel ``(rows[p], cols[p])`` among those within
    ``reach``: ``(distance, index)``, shape ``(n, 2)``, nearest first; ``inf`` and -1 where
    fewer than two are that close. Each disc visits only its box, so a picture's pixels
    cost what ``cKDTree.query(k=2)`` costs ~10x more for; the distances are its square
    roots of the same sums, so they are equal to the last bit."""
    slot = np.full((height, width), -1, dtype=np.int64)
    for p in range(rows.shape[0]):
        slot[rows[p], cols[p]] = p
    distance = np.full((rows.shape[0], 2), np.inf)
    index = np.full((rows.shape[0], 2), -1, dtype=np.int64)
    for k in range(centres.shape[0]):
        cx, cy = centres[k, 0], centres[k, 1]
        j0 = max(0, math.ceil(cx - reach))
        j1 = min(width - 1, math.floor(cx + reach))
        i0 = max(0, math.ceil(cy - reach))
        i1 = min(height - 1, math.floor(cy + reach))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                p = slot[i, j]
                if p < 0:
                    continue
                d = _norm(j - cx, i - cy)
                if d > reach:
                    continue
                if d < distance[p, 0]:
                    distance[p, 1] = distance[p, 0]
                    index[p, 1] = index[p, 0]
                    distance[p, 0] = d
                    index[p, 0] = k
                elif d < distance[p, 1]:
                    distance[p, 1] = d
                    index[p, 1] = k
    return distance, index

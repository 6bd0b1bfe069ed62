"""The covered fraction of a post picture: the level a single post shows at its edge, and
the excess that blur gives that level set where posts overlap.

The headline density of a post picture is ``-ln(1 - covered)`` (paper: posts placed
uniformly at random), ``covered`` the fraction of pixels above the level that a single post
of the picture shows at its radius ``b``. Optical blur (a convolution) fills the concave
corners and narrow gaps where posts overlap, so the level set of a dense picture is larger
than the union of its posts; a sloped resist wall imaged by a sharp lens (brightness a
function of the distance to the nearest post) gives the same edge on an isolated post and
fills nothing. :func:`threshold_bias` measures on the picture which of the two it shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from rollers.lattice.segmentation import exact_model
from rollers.lattice.segmentation.flatten import gaussian_blur
from rollers.lattice.segmentation.profile import delta_map, two_nearest_discs
from scipy import ndimage
from scipy.special import ndtr

KINK_REACH = 1.5  # px: pixels where the two nearest posts are this close in distance
KINK_SUB = 4  # sub-samples per pixel side there
MIN_LEVEL_PIXELS = 200  # fewer pixels showing a lone edge: the model's level
OUTLIER_FLOOR = 0.025  # coverage units: 4 of these (a tenth of the post step) is no outlier


def edge_level(radius: float, sigma: float, profile) -> float:
    """The coverage a single post shows at distance ``radius`` from its centre: the exact
    model of one disc there (mean over a ring of samples), plus the picture's profile."""
    level = float(single_post_rings(radius, sigma, np.array([radius]))[0])
    if profile is not None:
        level += float(profile.at(radius))
    return level


@dataclass(frozen=True)
class CoveredArea:
    """What :func:`covered_area` measured.

    Attributes
    ----------
    level : float
        Coverage a single post of the picture shows at its radius, measured on the
        picture (:func:`measured_edge_level`); the model's ``model_level`` where too few
        pixels show it.
    model_level : float
        The same from the model (:func:`edge_level`): one blurred disc plus the picture's
        learned profile.
    bias : float
        Covered fraction that blur adds to the level set where posts overlap
        (:func:`threshold_bias`), to subtract from the picture's fraction above ``level``.
    convolved_fraction : float
        ``f`` of :func:`threshold_bias`.
    level_pixels : int
        Pixels that the measured level read.
    blur_excess : float
        The found discs' blurred model's level set less their exact union (covered
        fraction); ``bias = convolved_fraction * blur_excess``.
    unfreed_fraction : float
        ``f`` by the plain regression, before the disc errors are taken out (the first
        estimator, for comparison: biased towards 1 on fitted discs).
    noise_bias : float
        Covered fraction that the picture's noise adds to the level set
        (:func:`noise_crossing_bias`), to subtract as well.
    """

    level: float
    model_level: float
    bias: float
    convolved_fraction: float
    level_pixels: int
    blur_excess: float = math.nan
    unfreed_fraction: float = math.nan
    noise_bias: float = 0.0


def covered_area(
    coverage: np.ndarray, centres: np.ndarray, radius: float, sigma: float, profile
) -> CoveredArea:
    """The level at which a picture is thresholded for its covered fraction, and the bias
    of that level set, from the found discs (one pass over the pixels near their edges)."""
    model_level = edge_level(radius, sigma, profile)
    if len(centres) < 2:
        return CoveredArea(model_level, model_level, 0.0, math.nan, 0)
    area, plain = _union_maps(centres, radius, sigma, coverage.shape)
    pixels = _EdgePixels.of(plain, centres, _edge_reach(radius, sigma))
    level, n_pixels = measured_edge_level(coverage, centres, radius, sigma, plain, pixels)
    blurred = _with_profile(plain, centres, profile)
    bias, fraction, excess, unfreed = _threshold_bias(
        coverage, centres, radius, sigma, blurred, model_level, area, plain, pixels
    )
    if not math.isfinite(level):
        level = model_level
    noise = noise_crossing_bias(coverage, blurred, level)
    return CoveredArea(level, model_level, bias, fraction, n_pixels, excess, unfreed, noise)


def noise_crossing_bias(coverage: np.ndarray, model: np.ndarray, level: float) -> float:
    """The covered fraction that noise adds to the level set of a picture at ``level``.

    A free pixel reads above the level, or a covered one below it, when its noise crosses
    the gap; on a picture mostly free the first wins: at a post step of 5 noise sigmas
    and rho pi b^2 = 0.1, 0.7 % of the free pixels read covered, +7 to +13 % on
    ``-ln(1 - covered)`` (independent renderer, 13 appearances; at 20 sigmas <= 0.2 %). The
    expected excess is ``mean(Phi((m - level) / s(m))) - mean(m > level)`` over the noise-free
    ``model`` ``m`` (the found discs' blurred union and learned profile), with the noise
    ``s`` read on the picture's residual from it (1.4826 MAD where ``m < 0.02`` and where
    ``m > 0.98``; between them linear in ``m``: shot noise differs on posts and free
    space). 0 where neither region has ``MIN_LEVEL_PIXELS`` pixels.
    """
    residual = coverage - model
    spreads = []
    for region in (model < 0.02, model > 0.98):
        if region.sum() >= MIN_LEVEL_PIXELS:
            values = residual[region]
            spreads.append(1.4826 * float(np.median(np.abs(values - np.median(values)))))
        else:
            spreads.append(math.nan)
    free_spread, post_spread = spreads
    if not math.isfinite(free_spread):
        free_spread = post_spread
    if not math.isfinite(post_spread):
        post_spread = free_spread
    if not math.isfinite(free_spread):
        return 0.0
    spread = free_spread + (post_spread - free_spread) * np.clip(model, 0.0, 1.0)
    expected = ndtr((model - level) / np.maximum(spread, 1e-12))
    return float(np.mean(expected) - np.mean(model > level))


def measured_edge_level(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    plain: np.ndarray | None = None,
    pixels=None,
) -> tuple[float, int]:
    """The coverage the picture's posts show at distance ``radius`` from their centres,
    read on the picture (NaN and 0 pixels where fewer than ``MIN_LEVEL_PIXELS`` show it).

    The pixels within 1 px of a found disc's edge that no other disc's edge reaches
    (``3 sigma + 2`` px beyond its radius) are fitted by a cubic in ``d - R``, common to
    all posts, whose constant term is the level; each post's pixels are first freed of
    what a shift of its centre would explain (``cos``, ``sin`` of the direction, also
    times ``d - R``). Without that the level reads the fitted centres' errors: a post
    with a neighbour shows only the arc away from it, and its centre drifts along the
    pair's axis (on our renderer's pictures, rho pi b^2 = 0.45, the learned profile's level
    was 0.483 on the found discs for 0.4767 on the true ones; 0.480 here). The model's
    level (:func:`edge_level`) needs the posts that only one post reaches to learn the
    profile, which a dense picture lacks (512^2 at rho pi b^2 = 1.1, an erf edge of 1.7 px:
    0.4645, for 0.4904 on the true discs; 0.4914 here).
    """
    cubic, n_pixels = _edge_cubic(coverage, centres, radius, sigma, plain, pixels)
    return (math.nan if cubic is None else float(cubic[0])), n_pixels


def _edge_cubic(coverage, centres, radius, sigma, plain=None, pixels=None):
    """The coefficients of :func:`measured_edge_level`'s cubic in ``d - R`` (None where
    too few pixels show the edge) and the number of lone edge pixels."""
    if len(centres) < 2:
        return None, 0
    if plain is None:
        plain = exact_model.picture_model(centres, radius, sigma, coverage.shape)
    if pixels is None:
        pixels = _EdgePixels.of(plain, centres, _edge_reach(radius, sigma))
    offset = pixels.nearest - radius
    alone = (np.abs(offset) < 1.0) & (pixels.second > radius + 3.0 * sigma + 2.0)
    if alone.sum() < MIN_LEVEL_PIXELS:
        return None, int(alone.sum())
    offset, owner, towards = offset[alone], pixels.owner[alone], pixels.towards[alone]
    values = coverage[pixels.rows[alone], pixels.cols[alone]]
    cubic = np.column_stack([np.ones_like(offset), offset, offset**2, offset**3])
    # the edge of a post the discs miss (buried posts, ~8 % at rho pi b^2 = 1.1) brightens
    # a few of these pixels far beyond the noise: out before the fit, judged on the
    # residual from the model once the centres' errors are out of it
    residual = values - plain[pixels.rows[alone], pixels.cols[alone]]
    kept = _not_outliers(*_level_fit_arrays(offset, owner, towards, residual, cubic, len(centres)))
    values, cubic = _level_fit_arrays(
        offset[kept], owner[kept], towards[kept], values[kept], cubic[kept], len(centres)
    )
    return np.linalg.lstsq(cubic, values, rcond=None)[0], int(alone.sum())


def edge_radius(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    convolved_fraction: float,
) -> float:
    """The post radius read on the picture's lone edges, for a radius that was fitted.

    The radius where the edges show the level of a post's edge: 0.5 for an edge drawn from
    the distance to the post (a resist wall, an erf or tanh profile), the blurred disc's
    own level at its radius (:func:`edge_level`, below 0.5 by the curvature) for a
    convolved one, mixed by ``convolved_fraction`` (``f`` of :func:`threshold_bias`). One
    Newton step from ``radius`` on the cubic of :func:`measured_edge_level` (at most 1 px);
    ``radius`` where too few pixels show the level or ``f`` is unknown.

    The blurred-disc fit's radius takes up the posts' departure from that model: on the
    independent renderer at R = 8.7 px, b fitted, halo 8.63-9.02 px, erf-wide 8.59-8.94,
    two-blur-rim 8.64-8.86 over rho pi b^2 0.1-1.1; read on the edges 8.61-8.72, 8.70-8.78,
    8.68-8.75 (domed 8.44-8.54 -> 8.50), and the covered fraction, thresholded at the level
    the picture shows at the radius, follows (halo 0.1: area +7.7 % -> within 2 %).
    """
    cubic, _ = _edge_cubic(coverage, centres, radius, sigma)
    if cubic is None or not (cubic[1] < 0.0 and math.isfinite(convolved_fraction)):
        return radius
    level, slope = float(cubic[0]), float(cubic[1])
    target = 0.5 + convolved_fraction * (edge_level(radius, sigma, None) - 0.5)
    return radius + float(np.clip((level - target) / -slope, -1.0, 1.0))


def _level_fit_arrays(offset, owner, towards, values, cubic, n_discs):
    """``values`` and the cubic's columns freed, post by post, of a shift of the centre
    (``cos``, ``sin`` of the direction, also times ``d - R``)."""
    shifts = np.column_stack(
        [towards[:, 0], towards[:, 1], towards[:, 0] * offset, towards[:, 1] * offset]
    )
    freed = _without_disc_errors(shifts, owner, np.column_stack([values, cubic]), n_discs)
    return freed[:, 0], freed[:, 1:]


def threshold_bias(
    coverage: np.ndarray, centres: np.ndarray, radius: float, sigma: float, profile, level: float
) -> tuple[float, float]:
    """How much more of a picture the level set at ``level`` covers than its discs do.

    At rho pi b^2 = 1.1, a Gaussian blur of 1 px on posts of 8.7 px covers 0.686 of the
    picture for a union of 0.679 (+2 % on ``-ln(1 - covered)``). Which share ``f`` of that
    filling the picture has (1 for a convolution, 0 for an edge drawn from the distance to
    the nearest post) is measured outside the found discs, where the two models of them
    differ by ``g``, the nearest post's own profile less the blurred union: the picture's
    residual from the blurred union, regressed on ``g``, has the slope ``1 - f``. The bias
    is ``f`` times the blurred model's excess of its level set (at ``level``, the model's
    own: :func:`edge_level`) over its exact union.

    The discs are fitted ones, and a fit to the blurred-union model moves them to absorb
    part of ``g`` (a distance-drawn picture's corners are darker than the model's), which a
    plain regression reads as filling (``f`` 0.65-0.74 on distance-drawn pictures at
    rho pi b^2 = 1.1, 0.0-0.24 on their true discs). So both the residual and ``g`` are
    first freed, post by post, of what a shift of the post's centre and of its radius would
    explain to second order (:func:`_shift_columns`, :func:`_without_disc_errors`), and
    ``g`` holds the pixel's own average where the nearest post changes inside it
    (:func:`_kink_excess`): ``f`` 0.07-0.21 there at rho pi b^2 = 0.75-1.1 (0.0-0.08 on the
    true discs); 0.96-1.0 on convolved pictures (our renderer, a defocus pillbox;
    docs/segmentation_robustness.md).

    Returns
    -------
    bias : float
        Covered fraction to subtract from the picture's level set.
    convolved_fraction : float
        ``f``, clipped to [0, 1]; NaN (and no correction) where the models do not differ.
    """
    if len(centres) < 2:
        return 0.0, math.nan
    area, plain = _union_maps(centres, radius, sigma, coverage.shape)
    pixels = _EdgePixels.of(plain, centres, _edge_reach(radius, sigma))
    blurred = _with_profile(plain, centres, profile)
    bias, fraction, _, _ = _threshold_bias(
        coverage, centres, radius, sigma, blurred, level, area, plain, pixels
    )
    return bias, fraction


def _union_maps(centres, radius, sigma, shape) -> tuple[np.ndarray, np.ndarray]:
    """The exact union's area fraction per pixel, and that blurred (the exact model)."""
    area = exact_model.area_map(
        exact_model._c(centres), float(radius), int(shape[0]), int(shape[1]), 0.0, 0.0
    )
    return area, gaussian_blur(area, sigma, mode="nearest")


def _edge_reach(radius: float, sigma: float) -> float:
    """A distance beyond the nearest disc centre of every pixel where the blurred union
    is not 0 (a disc meets a pixel within ``R + sqrt(2)/2``, the blur's kernel reaches
    ``int(4 sigma + 0.5)`` pixels along each axis), and beyond the distances at which the
    second centre is read (``3 sigma + 2`` px beyond ``R``; ``KINK_REACH`` beyond the
    nearest), with a pixel to spare."""
    nearest = radius + math.sqrt(0.5) + math.sqrt(2.0) * int(4.0 * sigma + 0.5)
    return max(radius + 3.0 * sigma + 2.0, nearest + KINK_REACH) + 1.0


@dataclass(frozen=True)
class _EdgePixels:
    """The pixels where the blurred union is neither 0 nor 1, with their two nearest
    disc centres."""

    rows: np.ndarray
    cols: np.ndarray
    points: np.ndarray  # (x, y)
    nearest: np.ndarray
    second: np.ndarray
    owner: np.ndarray
    second_owner: np.ndarray
    towards: np.ndarray  # unit vector from the nearest centre

    @classmethod
    def of(cls, plain: np.ndarray, centres: np.ndarray, reach: float) -> _EdgePixels:
        """``reach``: farther than this, a second centre is ``inf`` (and owner -1); it
        must exceed the nearest centre's distance of every edge pixel and the distances at
        which :func:`measured_edge_level` and :func:`_kink_excess` read the second."""
        rows, cols = np.nonzero((plain > 1e-3) & (plain < 1.0 - 1e-3))
        points = np.column_stack([cols, rows]).astype(float)
        distance, owner = two_nearest_discs(
            np.ascontiguousarray(centres, dtype=np.float64), rows, cols, reach, *plain.shape
        )
        nearest = np.maximum(distance[:, 0], 1e-9)
        towards = (points - centres[owner[:, 0]]) / nearest[:, None]
        return cls(rows, cols, points, nearest, distance[:, 1], owner[:, 0], owner[:, 1], towards)

    def subset(self, keep: np.ndarray) -> _EdgePixels:
        return _EdgePixels(*(getattr(self, name)[keep] for name in self.__dataclass_fields__))


def _with_profile(plain: np.ndarray, centres: np.ndarray, profile) -> np.ndarray:
    """The blurred union plus the picture's learned profile of its nearest disc."""
    if profile is None:
        return plain
    height, width = plain.shape
    return (
        plain
        + delta_map(exact_model._c(centres), profile.values, profile.step, height, width, 0, 0)[0]
    )


def _threshold_bias(coverage, centres, radius, sigma, blurred, level, area, plain, pixels):
    """:func:`threshold_bias` on its maps, ``blurred`` holding the learned profile."""
    # outside every disc only: inside, the picture's own interior (domed, dark-centred,
    # the higher of two overlapping posts) departs from both models
    out = pixels.subset(pixels.nearest > radius)
    distances, values = single_post_profile(radius, sigma)
    # the picture's profile term is the same in both models: it cancels in g
    g = np.interp(out.nearest, distances, values) - plain[out.rows, out.cols]
    residual = coverage[out.rows, out.cols] - blurred[out.rows, out.cols]
    unfreed = _convolved_fraction(g, residual)
    g += _kink_excess(out, centres, distances, values)
    columns = _shift_columns(out, distances, values)
    g, residual = _without_disc_errors(
        columns, out.owner, np.column_stack([g, residual]), len(centres)
    ).T
    fraction = _convolved_fraction(g, residual)
    if not math.isfinite(fraction):
        return 0.0, math.nan, math.nan, unfreed
    excess = float(np.mean(blurred > level) - np.mean(area))
    return fraction * excess, fraction, excess, unfreed


def _convolved_fraction(g: np.ndarray, residual: np.ndarray) -> float:
    """``1 - slope`` of ``residual`` regressed on ``g``, clipped to [0, 1]; NaN for g = 0."""
    spread = float(np.sum(g * g))
    if spread <= 0:
        return math.nan
    return min(max(1.0 - float(np.sum(residual * g)) / spread, 0.0), 1.0)


def _not_outliers(residual: np.ndarray, basis: np.ndarray, limit: float = 4.0) -> np.ndarray:
    """The pixels whose residual, less its least-squares fit on ``basis``, is within
    ``limit`` robust standard deviations (1.4826 MAD) of its median, or within
    ``limit * OUTLIER_FLOOR`` (a noise-free picture's small systematic departures stay)."""
    trend = basis @ np.linalg.lstsq(basis, residual, rcond=None)[0]
    scatter = residual - trend
    centre = np.median(scatter)
    spread = max(1.4826 * float(np.median(np.abs(scatter - centre))), OUTLIER_FLOOR)
    return np.abs(scatter - centre) <= limit * spread


def _shift_columns(pixels: _EdgePixels, distances, values) -> np.ndarray:
    """How a pixel's value ``P(d)`` changes when its nearest disc moves by ``(dx, dy)`` or
    its radius by ``dR``, to second order in the shift:
    ``-P' u.delta + (P'' (u.delta)^2 + P'/d (u_perp.delta)^2) / 2``, one column per
    coefficient (the fitted centres are off by 0.3-0.9 px at rho pi b^2 = 1.1, where the
    second order is as large as the corners' filling)."""
    first = np.gradient(values, distances)
    slope = np.interp(pixels.nearest, distances, first)
    curvature = np.interp(pixels.nearest, distances, np.gradient(first, distances))
    bend = slope / pixels.nearest
    ux, uy = pixels.towards[:, 0], pixels.towards[:, 1]
    return np.column_stack(
        [
            slope * ux,
            slope * uy,
            slope,
            curvature * ux * ux,
            curvature * ux * uy,
            curvature * uy * uy,
            bend * uy * uy,
            bend * ux * uy,
            bend * ux * ux,
        ]
    )


def _kink_excess(pixels: _EdgePixels, centres, distances, values) -> np.ndarray:
    """What a pixel's own area adds to the distance-drawn picture where the nearest post
    changes inside it: the pixel mean of the nearer post's profile exceeds the higher of
    the two posts' pixel means (the profile of one post already holds its pixel average).
    Left out, that excess (a few 1e-3 at the kinks) reads as filling: ``f`` 0.14 on the
    true discs of a noise-free distance-drawn picture, 0.04 with it."""
    excess = np.zeros(len(pixels.points))
    kink = np.nonzero(pixels.second - pixels.nearest < KINK_REACH)[0]
    if len(kink) == 0:
        return excess
    step = float(distances[1] - distances[0])
    excess[kink] = _kink_kernel(
        pixels.points[kink],
        np.ascontiguousarray(centres[pixels.owner[kink]]),
        np.ascontiguousarray(centres[pixels.second_owner[kink]]),
        np.ascontiguousarray(values, dtype=np.float64),
        step,
        KINK_SUB,
    )
    return excess


@numba.njit(cache=True)
def _on_grid(values, step, distance):  # pragma: no cover - numba
    """``np.interp`` on the uniform grid ``0, step, 2 step, ...`` (ends held)."""
    t = distance / step
    last = values.shape[0] - 1
    if t >= last:
        return values[last]
    i = int(t)
    return values[i] + (t - i) * (values[i + 1] - values[i])


@numba.njit(cache=True)
def _kink_kernel(points, first, second, values, step, sub):  # pragma: no cover - numba
    out = np.empty(points.shape[0])
    for p in range(points.shape[0]):
        drawn = 0.0
        own_first = 0.0
        own_second = 0.0
        for a in range(sub):
            y = points[p, 1] + (a + 0.5) / sub - 0.5
            for b in range(sub):
                x = points[p, 0] + (b + 0.5) / sub - 0.5
                d1 = math.sqrt((x - first[p, 0]) ** 2 + (y - first[p, 1]) ** 2)
                d2 = math.sqrt((x - second[p, 0]) ** 2 + (y - second[p, 1]) ** 2)
                drawn += _on_grid(values, step, min(d1, d2))
                own_first += _on_grid(values, step, d1)
                own_second += _on_grid(values, step, d2)
        out[p] = (drawn - max(own_first, own_second)) / (sub * sub)
    return out


def _without_disc_errors(
    columns: np.ndarray, owner: np.ndarray, values: np.ndarray, n_discs: int
) -> np.ndarray:
    """``values`` (one vector, or one per column of a 2-D array) less their least-squares
    fit, over each disc's pixels, by that disc's ``columns`` (how its profile changes when
    its centre or radius moves)."""
    flat = values.ndim == 1
    values = values[:, None] if flat else values
    n_columns = columns.shape[1]
    columns = np.ascontiguousarray(columns, dtype=np.float64)
    values = np.ascontiguousarray(values, dtype=np.float64)
    owner = np.ascontiguousarray(owner, dtype=np.int64)
    normal, right = _disc_normal_equations(columns, owner, values, n_discs)
    # a disc with fewer pixels than columns (a sliver): a small ridge keeps it solvable
    ridge = 1e-6 * np.trace(normal, axis1=1, axis2=2) / n_columns + 1e-12
    normal += ridge[:, None, None] * np.eye(n_columns)
    weights = np.linalg.solve(normal, right)
    freed = _minus_disc_fits(columns, owner, values, weights)
    return freed[:, 0] if flat else freed


@numba.njit(cache=True)
def _disc_normal_equations(columns, owner, values, n_discs):  # pragma: no cover - numba
    """Per disc, ``sum columns_a columns_b`` and ``sum columns_a values_j`` over its pixels,
    each sum taken in pixel order from 0 (the arithmetic of one ``np.bincount`` per entry,
    in one pass)."""
    n_columns = columns.shape[1]
    n_values = values.shape[1]
    normal = np.zeros((n_discs, n_columns, n_columns))
    right = np.zeros((n_discs, n_columns, n_values))
    for p in range(columns.shape[0]):
        k = owner[p]
        for a in range(n_columns):
            column = columns[p, a]
            for b in range(a, n_columns):
                normal[k, a, b] += column * columns[p, b]
            for j in range(n_values):
                right[k, a, j] += column * values[p, j]
    for k in range(n_discs):
        for a in range(n_columns):
            for b in range(a + 1, n_columns):
                normal[k, b, a] = normal[k, a, b]
    return normal, right


@numba.njit(cache=True)
def _minus_disc_fits(columns, owner, values, weights):  # pragma: no cover - numba
    """``values`` less each pixel's disc fit, the columns subtracted one by one in order."""
    freed = values.copy()
    for p in range(columns.shape[0]):
        k = owner[p]
        for j in range(values.shape[1]):
            value = freed[p, j]
            for a in range(columns.shape[1]):
                value -= columns[p, a] * weights[k, a, j]
            freed[p, j] = value
    return freed


def single_post_profile(radius: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance from the centre and the exact model of one blurred disc there (ring means)."""
    half = math.ceil(radius + 4.0 * sigma + 2.0)
    distances = np.linspace(0.0, half - 1.0, 8 * half)
    return distances, single_post_rings(radius, sigma, distances)


def single_post_rings(radius: float, sigma: float, distances: np.ndarray) -> np.ndarray:
    """The exact model of one blurred disc, averaged over rings at ``distances`` (px)."""
    half = math.ceil(radius + 4.0 * sigma + 2.0)
    one = exact_model.picture_model(
        np.zeros((1, 2)), radius, sigma, (2 * half + 1,) * 2, (-half, -half)
    )
    angles = np.linspace(0.0, 2 * math.pi, 64, endpoint=False)
    ys = half + distances[:, None] * np.sin(angles)
    xs = half + distances[:, None] * np.cos(angles)
    ring = ndimage.map_coordinates(one, [ys.ravel(), xs.ravel()], order=1).reshape(ys.shape)
    return ring.mean(axis=1)

"""Flattening: a post picture mapped to a coverage map (0 free space, 1 post), its polarity
chosen, and the test of whether it holds posts at all."""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np
from scipy import ndimage
from skimage.feature import peak_local_max
from skimage.filters import threshold_otsu
from skimage.measure import perimeter_crofton
from skimage.morphology import disk

TWO_LEVELS_RATIO = 4.0  # a picture holds posts: Otsu levels this many spreads apart
BOOLEAN_GUARD = 0.75  # a radius guess below this fraction of the Boolean model's is refused
CORE_LEVELS_RATIO = 6.0  # or their cores, 2 px inside each class, this many spreads apart
CUSP_OPENING_PX = 5  # ... with an opening disc of this radius (0.6 R, R = 8.7 px)
CUSP_LOSS_PER_EDGE_PX = 0.3  # polarity: opening loss of a free space with cusps (above ~0.16)


def flatten_illumination(
    image: np.ndarray,
    radius_px: float | None = None,
    polarity: str = "auto",
    degree: int = 3,
    iterations: int = 3,
) -> tuple[np.ndarray, str, float] | None:
    """Map a post picture to a coverage map: 0 on the free space, 1 inside the posts.

    Two polynomial surfaces of ``degree`` in x and y are fitted by least squares, one to
    the free-space pixels and one to the post interiors (pixels at least two pixels from
    the threshold contour), and ``c = (I - B_free) / (B_post - B_free)``. The classes come
    from an Otsu threshold, refined ``iterations`` times on ``c``.

    Returns
    -------
    (coverage, polarity, noise) or None
        None when the picture holds no posts (no two well-separated intensity levels).
        ``noise`` is the robust standard deviation of ``c`` on the free space.
    """
    smooth = gaussian_blur(image, 1.0)
    if np.ptp(smooth) <= 1e-9 * max(float(np.abs(smooth).max()), 1e-300):
        return None  # a uniform picture (up to rounding)
    first = smooth / _poly_surface(smooth, np.ones(smooth.shape, bool), degree)
    for _ in range(2):
        # the surface through the majority class alone: through every pixel, the posts
        # bend it (on a 128^2 movie median with a gradient the two levels then read 3.7
        # spreads apart and the picture was declared empty; 5.5 refitted, pure noise 2.3)
        low = first < threshold_otsu(first)
        majority = low if low.mean() >= 0.5 else ~low
        first = smooth / _poly_surface(smooth, majority, degree)
    if not _has_two_levels(first):
        return None
    low = first < threshold_otsu(first)
    used = _choose_polarity(low, radius_px) if polarity == "auto" else polarity
    posts = low if used == "dark" else ~low
    for _ in range(iterations):
        free_core = _binary_erosion(~posts, 2)
        post_core = _binary_erosion(posts, 2)
        if free_core.sum() < 50:
            return None
        free_level = _poly_surface(image, free_core, degree)
        post_level = _poly_level(image, post_core, free_core, free_level, degree)
        step = post_level - free_level
        if not _one_sign(step):
            # the post surface, extrapolated where few post pixels are (a small picture),
            # crossed the free one: a constant ratio to the free surface instead
            step = _poly_level(image, post_core, free_core, free_level, -1) - free_level
            if not _one_sign(step):
                return None
        coverage = (image - free_level) / step
        posts = gaussian_blur(coverage, 1.0) > 0.5
    noise = _robust_std(coverage[_binary_erosion(~posts, 3)])
    if posts.sum() < 20:
        return None
    return coverage, used, noise


def _poly_terms(height: int, width: int, degree: int, rows, cols) -> np.ndarray:
    u = 2.0 * cols / max(width - 1, 1) - 1.0
    v = 2.0 * rows / max(height - 1, 1) - 1.0
    return np.stack(
        [u**a * v**b for a in range(degree + 1) for b in range(degree + 1 - a)], axis=-1
    )


def _poly_surface(image: np.ndarray, where: np.ndarray, degree: int) -> np.ndarray:
    """Least-squares polynomial surface through ``image[where]`` (subsampled for speed)."""
    height, width = image.shape
    # the raster order of np.nonzero(where), from the flat indices (3x faster)
    flat = np.flatnonzero(where)
    flat = flat[:: max(1, flat.size // 40000)]
    rows, cols = np.divmod(flat, width)
    terms = _poly_terms(height, width, degree, rows.astype(float), cols.astype(float))
    coef, *_ = np.linalg.lstsq(terms, image[rows, cols], rcond=None)
    # evaluated as a sum of outer products (the terms are separable): no (H, W, n) stack
    u = 2.0 * np.arange(width) / max(width - 1, 1) - 1.0
    v = 2.0 * np.arange(height) / max(height - 1, 1) - 1.0
    powers = [(a, b) for a in range(degree + 1) for b in range(degree + 1 - a)]
    table = np.zeros((degree + 1, degree + 1))  # table[b, a]: coefficient of u^a v^b
    for c, (a, b) in zip(coef, powers, strict=True):
        table[b, a] = c
    exponents = np.arange(degree + 1)
    return (v[:, None] ** exponents) @ table @ (u[:, None] ** exponents).T


def _one_sign(step: np.ndarray) -> bool:
    # no zero and one sign: the whole surface above 0 or below it (NaN: neither)
    low, high = float(step.min()), float(step.max())
    return low > 0 or high < 0


def _poly_level(image, post_core, free_core, free_level, degree) -> np.ndarray:
    """Post-interior surface; with few interior pixels (or ``degree`` -1), a constant ratio
    to the free one."""
    if degree >= 0 and post_core.sum() >= 20 * (degree + 1) ** 2:
        return _poly_surface(image, post_core, degree)
    if post_core.sum() == 0:
        post_core = ~free_core
    ratio = np.median(image[post_core] / free_level[post_core])
    return free_level * ratio


def _has_two_levels(values: np.ndarray) -> bool:
    """True when an Otsu split gives two levels far apart compared with their spread, or
    when the cores of the two classes (their pixels 2 px inside) do (:func:`_core_levels`)."""
    flat = values.ravel()
    if flat.max() - flat.min() <= 1e-9 * max(abs(flat).max(), 1e-300):
        return False  # a uniform picture (up to rounding)
    sample = flat[:: max(1, flat.size // 200000)]
    cut = threshold_otsu(sample)
    low, high = sample[sample < cut], sample[sample >= cut]
    if low.size < 20 or high.size < 20:
        return False
    spread = math.sqrt(0.5 * (_robust_std(low) ** 2 + _robust_std(high) ** 2)) + 1e-12
    # Pure Gaussian noise split by Otsu gives medians ~1.3 sigma apart and halves of
    # robust std ~0.6 sigma: a ratio ~2 (2.3 with a gradient flattened). A post picture
    # gives up to the contrast-to-noise ratio, but less where the blurred edges widen both
    # classes: 4.6-5.7 on dense 256^2 pictures (rho pi b^2 = 1.1-1.6, SNR 20), which a
    # limit of 6 declared empty.
    if (np.median(high) - np.median(low)) / spread > TWO_LEVELS_RATIO:
        return True
    return _core_levels(values, cut) > CORE_LEVELS_RATIO


def _core_levels(values: np.ndarray, cut: float) -> float:
    """How many spreads apart the medians of the two classes' cores are (0 if a core is
    nearly empty): the pixels at least 2 px inside each class of the split at ``cut``.

    Small posts with blurred edges make most pixels edge pixels, which widen both classes:
    the whole-class ratio was 2.7-3.3 for posts of R = 3.5-5 px with an erf edge of 1.7
    px (independent renderer, rho pi b^2 0.75-1.1, SNR 20), against ~2.3 for noise, and
    such pictures were declared empty. Their cores are 8-11 spreads apart; white, 8-bit,
    JPEG and blurred noise give 3.4-4.2 (128^2 and 512^2 pictures, tests/test_segment_posts.py).
    """
    low = values < cut
    low_core = values[_binary_erosion(low, 2)]
    high_core = values[_binary_erosion(~low, 2)]
    if low_core.size < 20 or high_core.size < 20:
        return 0.0
    spread = math.sqrt(0.5 * (_robust_std(low_core) ** 2 + _robust_std(high_core) ** 2))
    return float((np.median(high_core) - np.median(low_core)) / (spread + 1e-12))


def _choose_polarity(low: np.ndarray, radius_px: float | None) -> str:
    """Which class of the thresholded picture the posts are: the minority, unless the
    lattice is dense (posts cover more than half of it, rho pi b^2 > ln 2).

    Then the free space is the minority and is made of pockets with cusps where posts
    meet: an opening by a disc of ``0.6 R`` cuts those cusps (0.4-1.7 px per boundary
    pixel at rho pi b^2 = 0.3-1.6), while from a union of discs of radius ``R`` it removes
    only the digitisation (~0.1-0.16 px per boundary pixel). ``R`` is the radius the
    majority's blobs would have as posts when it is not given. Posts smaller than the
    opening disc vanish whole rather than losing cusps, so a minority that loses 90% of
    its area is not taken for free space, and neither is a minority whose blobs are mostly
    single discs (isolated posts; free-space pockets are not discs). Checked on synthetic
    pictures at rho pi b^2 = 0.02-2.2, both polarities, b given or not.
    """
    fraction_low = low.mean()
    minority, majority = ("dark", "bright") if fraction_low < 0.5 else ("bright", "dark")
    minority_mask = low if minority == "dark" else ~low
    single_discs, n_blobs = _disc_like_areas(minority_mask)
    if single_discs is not None and len(single_discs) > 0.5 * n_blobs:
        return minority
    radius = radius_px if radius_px is not None else radius_guess(~minority_mask)
    if radius is None or radius < 2:
        return minority
    opening = max(1, int(0.6 * radius))
    footprint = disk(opening)
    boundary = max(int((low & ~_binary_erosion(low, 1)).sum()), 1)
    lost = {}
    for name, mask in ((minority, minority_mask), (majority, ~minority_mask)):
        lost[name] = int((mask & ~_binary_opening(mask, footprint)).sum())
    cusps = lost[minority] / boundary
    whole = lost[minority] / max(int(minority_mask.sum()), 1)
    # the cusps' loss grows with the opening disc: the limit was set for R = 8.7 px (an
    # opening of 5 px); posts of R = 5 px at rho pi b^2 = 0.75 lose 0.27 px per edge pixel
    # with an opening of 2 px (their discs 0.06) and the free space was taken for posts
    limit = CUSP_LOSS_PER_EDGE_PX * opening / CUSP_OPENING_PX
    if cusps > limit and cusps > 2.0 * lost[majority] / boundary and whole < 0.9:
        return majority
    return minority


def radius_guess(posts: np.ndarray) -> float | None:
    """First guess of the post radius from blobs that look like single discs.

    A single disc has ``area = pi dmax^2`` with ``dmax`` its largest distance to the free
    space; without such blobs (dense lattices), the low quantile of the distance-transform
    maxima, since every post centre sits at least ``R`` from the free space.
    """
    areas, _ = _disc_like_areas(posts)
    if areas is None:
        return None
    if len(areas) >= 5:
        return float(np.median(np.sqrt(areas / np.pi)))
    distance = _distance_transform(posts)
    peaks = peak_local_max(distance, min_distance=2, threshold_abs=2.0, exclude_border=False)
    if len(peaks) == 0:
        return None
    guess = float(np.quantile(distance[tuple(peaks.T)], 0.2)) - 0.5
    boolean = boolean_model_radius(posts)
    if boolean is not None and guess < BOOLEAN_GUARD * boolean:
        # small posts: the distance peaks of a dense union of discs of R = 5 px gave 2.2-2.5
        # px (20 % quantile), and the fitted radius then fell to 1.7 with a disc in every
        # corner (independent renderer, rho pi b^2 = 0.75, 320^2)
        return boolean
    return guess


def boolean_model_radius(posts: np.ndarray) -> float | None:
    """The disc radius of a Poisson union of discs (a Boolean model) with ``posts``' area
    fraction ``A`` and boundary length per area ``L``: ``R = 2 A' (1 - A) / L`` with
    ``A' = -ln(1 - A)`` (Miles' formulas: ``A' = rho pi R^2``, ``L = 2 rho pi R (1 - A)``).

    The posts' boundary is measured by Crofton's formula (scikit-image, 4 directions), the
    picture's border continued outward so that it is no boundary. Within 10 % of the true
    radius on the independent renderer's pictures of R = 5-16 px at rho pi b^2 0.1-1.1
    (5.75 px for 5 at 1.1); None when the mask is empty, full or without boundary.
    """
    covered = float(np.mean(posts))
    if not 0.0 < covered < 1.0:
        return None
    length = perimeter_crofton(np.pad(posts, 3, mode="edge"), directions=4) / posts.size
    if not length > 0.0:
        return None
    return 2.0 * -math.log1p(-covered) * (1.0 - covered) / length


def _disc_like_areas(mask: np.ndarray) -> tuple[np.ndarray | None, int]:
    """Areas of the blobs of ``mask`` shaped like one disc (``area ~ pi dmax^2``, ``dmax``
    the largest distance to the other class; None when ``mask`` is empty), and the number
    of blobs larger than 12 px."""
    labels, count = ndimage.label(mask)
    if count == 0:
        return None, 0
    distance = _distance_transform(mask)
    index = np.arange(1, count + 1)
    # each blob's pixel count (the sum of mask over its label, as float64: the same numbers)
    areas = np.bincount(labels.ravel(), minlength=count + 1)[index].astype(np.float64)
    # per-label maximum without ndimage.maximum's sort of the whole picture (5x faster)
    dmax = np.zeros(count + 1)
    np.maximum.at(dmax, labels.ravel(), distance.ravel())
    dmax = dmax[index]
    ratio = areas / (np.pi * np.maximum(dmax, 0.5) ** 2)
    return areas[(ratio > 0.8) & (ratio < 1.3) & (areas > 12)], int(np.sum(areas > 12))


def _binary_opening(mask: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """``ndimage.binary_opening(mask, footprint, border_value=1)`` by OpenCV (the same
    pixels for a symmetric footprint, ~20x faster at 2048^2 with a disc of radius 5)."""
    kernel = footprint.astype(np.uint8)
    border = {"borderType": cv2.BORDER_CONSTANT, "borderValue": 1}
    eroded = cv2.erode(mask.astype(np.uint8), kernel, **border)
    return cv2.dilate(eroded, kernel, **border).astype(bool)


def _binary_erosion(mask: np.ndarray, iterations: int) -> np.ndarray:
    """``ndimage.binary_erosion(mask, iterations=iterations, border_value=1)`` (the cross
    of 4-neighbours) by OpenCV: the same pixels, ~10x faster."""
    kernel = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    border = {"borderType": cv2.BORDER_CONSTANT, "borderValue": 1}
    eroded = cv2.erode(mask.astype(np.uint8), kernel, iterations=iterations, **border)
    return eroded.astype(bool)


def _distance_transform(mask: np.ndarray) -> np.ndarray:
    """``ndimage.distance_transform_edt(mask)`` by OpenCV's exact Euclidean transform, ~3x
    faster: its float32 distances are the square roots of integers, which ``d^2`` rounds
    back to while ``d^2 < 2^22`` (relative error of a float32 root 6e-8); the same float64
    roots then. Without a pixel outside ``mask``, or farther than that, scipy's own."""
    if mask.all() or not mask.any():
        return ndimage.distance_transform_edt(mask)
    single = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if float(single.max()) >= 1500.0:
        return ndimage.distance_transform_edt(mask)
    return np.sqrt(np.round(np.square(single, dtype=np.float64)))


def _robust_std(values: np.ndarray) -> float:
    if values.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


def gaussian_blur(
    image: np.ndarray, sigma: float, mode: str = "reflect", skip_zero: bool = False
) -> np.ndarray:
    """``ndimage.gaussian_filter(image, sigma, mode=mode)`` (truncate 4) of a 2-D float64
    picture, bit for bit, ~1.7x faster: each output's sum is taken in scipy's order (the
    centre tap, then the pairs of taps from the outermost in; rows first, then columns),
    over tiles that stay in cache. ``skip_zero``: tiles whose inputs are all 0 stay 0
    without being summed (a sparse map). Other dtypes, modes and pictures narrower than
    the kernel go to scipy."""
    sigma = float(sigma)
    radius = int(4.0 * sigma + 0.5)
    if (
        image.ndim != 2
        or image.dtype != np.float64
        or mode not in ("reflect", "nearest")
        or not sigma > 1e-15
        or min(image.shape) <= radius
    ):
        return ndimage.gaussian_filter(image, sigma, mode=mode)
    # scipy's weights (_gaussian_kernel1d, reversed for the correlation; symmetric)
    taps = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 / (sigma * sigma) * taps**2)
    weights = np.ascontiguousarray((weights / weights.sum())[::-1])
    return _blur_tiles(np.ascontiguousarray(image), weights, mode == "reflect", skip_zero)


@numba.njit(cache=True, inline="always")
def _source(index, n, reflect):  # pragma: no cover - numba
    """The pixel a line extended beyond ``[0, n)`` repeats (``reflect``: d c b a | a b c d)."""
    if index < 0:
        return -index - 1 if reflect else 0
    if index >= n:
        return 2 * n - 1 - index if reflect else n - 1
    return index


@numba.njit(cache=True)
def _blur_tiles(image, weights, reflect, skip_zero):  # pragma: no cover - numba
    height, width = image.shape
    r = weights.shape[0] // 2
    centre = weights[r]
    tile_rows, tile_cols = 16, 64
    out = np.zeros((height, width))
    buffer = np.empty((tile_rows, tile_cols + 2 * r))
    col_source = np.empty(tile_cols + 2 * r, dtype=np.int64)
    row_source = np.empty(tile_rows + 2 * r, dtype=np.int64)
    for i0 in range(0, height, tile_rows):
        i1 = min(i0 + tile_rows, height)
        for t in range(i1 - i0 + 2 * r):
            row_source[t] = _source(i0 - r + t, height, reflect)
        for j0 in range(0, width, tile_cols):
            j1 = min(j0 + tile_cols, width)
            n_ext = j1 - j0 + 2 * r
            for t in range(n_ext):
                col_source[t] = _source(j0 - r + t, width, reflect)
            if skip_zero and _all_zero(image, row_source, i1 - i0 + 2 * r, col_source, n_ext):
                continue
            inside = j0 - r >= 0 and j1 + r <= width
            first = j0 - r
            # along axis 0: the rows' pass over the tile's columns and their margins
            for ii in range(i1 - i0):
                row = buffer[ii]
                mid = image[row_source[ii + r]]
                for t in range(n_ext):
                    row[t] = (mid[first + t] if inside else mid[col_source[t]]) * centre
                for jj in range(-r, 0):
                    w = weights[r + jj]
                    lo = image[row_source[ii + r + jj]]
                    hi = image[row_source[ii + r - jj]]
                    if inside:
                        for t in range(n_ext):
                            row[t] += (lo[first + t] + hi[first + t]) * w
                    else:
                        for t in range(n_ext):
                            row[t] += (lo[col_source[t]] + hi[col_source[t]]) * w
            # along axis 1, from the rows' pass
            for ii in range(i1 - i0):
                row = buffer[ii]
                target = out[i0 + ii]
                for j in range(j1 - j0):
                    target[j0 + j] = row[j + r] * centre
                for jj in range(-r, 0):
                    w = weights[r + jj]
                    for j in range(j1 - j0):
                        target[j0 + j] += (row[j + r + jj] + row[j + r - jj]) * w
    return out


@numba.njit(cache=True)
def _all_zero(image, row_source, n_rows, col_source, n_cols):  # pragma: no cover - numba
    for t in range(n_rows):
        line = image[row_source[t]]
        for u in range(n_cols):
            if line[col_source[u]] != 0.0:
                return False
    return True

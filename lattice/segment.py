"""Segment a picture of the post lattice into individual posts with sub-pixel centres.

The obstacle density is the control parameter of every experiment (DESIGN.md section 2,
rho pi b^2 from 0 to 1.1; paper Figs. 1, 2 and 5). Posts are lithographed at random and
overlap freely, so one blob of the thresholded picture may hold many posts, some of them
mostly hidden under others. The pipeline:

1. *Flatten*: two smooth surfaces (low-order polynomials), one fitted to the free space and
   one to the post interiors, map the picture to a coverage map ``c`` (0 free, 1 post);
   this removes uneven illumination, additive or multiplicative, for posts darker
   (bright-field) or brighter (fluorescence) than the background.
2. *Seeds*: a circle Hough transform at the known (or first-guess) radius, each edge pixel
   voting a distance ``R`` inwards along its gradient, so that every exposed arc of a
   partly hidden post still points at its centre.
3. *Fit*: the soft disc-union model of :mod:`lattice._disc_model`
   (``M = 1 - prod_i (1 - Phi((R - |p - x_i|)/s))``) is fitted to ``c`` by least squares:
   the centres disc by disc, the common radius ``R`` (when not given) and the edge width
   ``s`` globally.
4. *Model selection*: discs are added where the residual shows unexplained post area (the
   exact least-squares gain of a new disc at every pixel, two FFT convolutions) and removed
   where they explain less than a minimum exposed area (duplicates, fully hidden posts
   that no picture can show), then refitted, a few rounds.
5. *Exact model*: that fast model blurs each disc before the union, which misfits close
   pairs (posts 0.3 b apart: ~370 noise variances at their true centres). The last rounds
   judge splits into close pairs, new discs (peaks of the exact model's gain map) and
   removals on the exact picture model (sharp discs averaged over each pixel, then blurred
   by a fitted Gaussian PSF), refitting the discs around each change
   (:mod:`lattice._segment_exact`).
6. *Density*: from the count (raw, and corrected for the posts no picture shows,
   :mod:`lattice._segment_hidden`) and from the covered area fraction, side by side.

Pixel convention: pixel ``(row i, column j)`` is centred on ``(x, y) = (j, i)`` pixels, i.e.
``(j p, i p)`` um for a pixel size ``p`` (as in trackpy); the image window is
``(-p/2, (W - 1/2) p, -p/2, (H - 1/2) p)``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rollers.lattice import _disc_model as model
from rollers.lattice import _segment_exact as exact_model
from rollers.lattice import _segment_hidden as hidden_posts
from rollers.lattice.core import Lattice
from scipy import fft, ndimage
from skimage.feature import peak_local_max
from skimage.filters import threshold_otsu
from skimage.morphology import disk
from tqdm.auto import tqdm

from rollers.core import InputError, atomic_output, check_positive

DEFAULT_INTERACTION_FACTOR = 2.0  # l ~ 2b (DESIGN.md section 2)
ADD_FRACTION = 0.5  # proposal threshold of a new disc, relative to the keep threshold
SPLIT_AXES = 1  # directions tried when splitting a disc (4 gained no recall on the grid)
RESIDUAL_VOTES = 0.08  # residual Hough: a proposal needs 8% of a full circle's votes
# exact-model stage. A disc is tried as a pair where its residual holds structure (z-score
# of exact_model.residual_structure above EXACT_TRY_Z; three directions above
# EXACT_ALL_AXES_Z), a pair (or a new disc) is kept when it lowers the squared misfit by
# EXACT_SPLIT_CHI2 noise variances, a disc is removed when it explains less than
# EXACT_KEEP_CHI2. SPLIT and KEEP 20 (were 30), chosen on calibration pictures the tests do
# not use (seeds 1045-1047 at rho pi b^2 = 0.45, 1110-1111 at 1.1): 7 more posts of 5933 at
# 0.45, +0.25 points of recall at 1.1, precision -0.05 / -0.3 points; 15 found no more posts
# and cost precision (0.992 at 0.45). The screen was the plain squared residual within
# R + 2 (above 30 variances; three directions above 80): it ranked the discs that hid a
# findable post in the top 58% of the picture where the z-score ranks them in the top 19%.
# The z-screen tries 46% of the discs at 0.45 (was 40%) and 79% at 1.1 (was 57%); on
# the same pictures it finds 5 more posts of 5933 at 0.45 (recall 0.9907 -> 0.9916) and
# recall 0.909 -> 0.914 at 1.1, precision 0.9958 -> 0.9956 and 0.9668 -> 0.9641, for
# +0% / +15% time (benchmarks/bench_segment.py); 1.5 / 2 found one more post at 0.45
# for +35% time at 1.1; every disc with three directions, 2 more for +100%.
EXACT_TRY_Z = 2.0
EXACT_SPLIT_CHI2 = 20.0
EXACT_KEEP_CHI2 = 20.0
EXACT_ALL_AXES_Z = 3.0
EXACT_ADD_CHI2 = 4.0  # a new disc is tried where it would gain this much (others held)
TWO_LEVELS_RATIO = 4.0  # a picture holds posts: Otsu levels this many spreads apart
CUSP_LOSS_PER_EDGE_PX = 0.3  # polarity: opening loss of a free space with cusps (above ~0.16)


@dataclass(frozen=True)
class Segmentation:
    """Posts found in a picture, and the densities they give.

    Attributes
    ----------
    lattice : Lattice
        Centres in um of the posts whose centre lies in the picture, ``b`` in um, the
        picture's ``window``, ``length_unit="um"``, ``edge`` True for posts cut by the border.
    rho : float
        Number density of centres, per um^2 (count / window area).
    rho_pi_b2 : float
        ``rho pi b^2`` from the count.
    covered_fraction : float
        Fraction of the picture covered by posts, from the coverage map (model-free).
    rho_pi_b2_covered : float
        ``-ln(1 - covered_fraction)``: the second estimate of ``rho pi b^2``, exact on
        average for Poisson posts (paper: posts placed uniformly at random).
    b_um, b_spread_um : float
        Post radius used (given or fitted) and the spread (std) of per-post radii.
    b_estimated : bool
        True when ``b`` was fitted.
    edge_width_px : float
        Fitted width ``s`` of the blurred edge (PSF and pixel together).
    centers_px : ndarray (n, 2)
        Centres in pixels of every fitted post, including those centred just outside.
    inside : ndarray of bool (n,)
        Which ``centers_px`` lie inside the picture (they make ``lattice``).
    coverage : ndarray (H, W)
        The flattened, normalised picture (0 free space, 1 post).
    polarity : {"dark", "bright"}
        Posts darker or brighter than the background.
    pixel_size_um : float
    info : dict
        Fit diagnostics: residual rms, rounds, number of seeds, added and removed discs.
    rho_pi_b2_corrected : float
        ``rho pi b^2`` from the count corrected for the posts no picture shows: the
        solution of ``phi = rho_pi_b2 / (1 - h(phi))``, ``h`` the expected fraction of
        Poisson posts with less than 1% of their circumference outside every other post
        (seeded Monte Carlo table, :mod:`lattice._segment_hidden`, which states the
        assumptions). ``rho_pi_b2`` stays the raw count.
    hidden_fraction : float
        ``h`` at the corrected density: the fraction of posts assumed unseen.
    """

    lattice: Lattice
    rho: float
    rho_pi_b2: float
    covered_fraction: float
    rho_pi_b2_covered: float
    b_um: float
    b_spread_um: float
    b_estimated: bool
    edge_width_px: float
    centers_px: np.ndarray
    inside: np.ndarray
    coverage: np.ndarray
    polarity: str
    pixel_size_um: float
    info: dict[str, Any] = field(default_factory=dict)
    rho_pi_b2_corrected: float = math.nan
    hidden_fraction: float = math.nan

    def summary(self) -> dict[str, Any]:
        """The numbers to print: count, radius, and both density estimates side by side."""
        return {
            "n_posts": self.lattice.n,
            "n_edge": int(self.lattice.edge.sum()) if self.lattice.edge is not None else 0,
            "b_um": self.b_um,
            "b_spread_um": self.b_spread_um,
            "b_estimated": self.b_estimated,
            "rho_per_um2": self.rho,
            "rho_pi_b2_count": self.rho_pi_b2,
            "rho_pi_b2_count_corrected": self.rho_pi_b2_corrected,
            "hidden_fraction": self.hidden_fraction,
            "covered_fraction": self.covered_fraction,
            "rho_pi_b2_covered": self.rho_pi_b2_covered,
            "polarity": self.polarity,
        }


def segment_posts(
    image: np.ndarray,
    pixel_size_um: float,
    post_radius_um: float | None = None,
    *,
    polarity: str = "auto",
    interaction_range_um: float | None = None,
    background_degree: int = 3,
    min_exposed_fraction: float = 0.005,
    max_rounds: int = 8,
    keep_outside: bool = False,
    progress: bool | None = None,
    exact_rounds: int = 3,
) -> Segmentation:
    """Find every post of a picture of the lattice, with sub-pixel centres.

    Parameters
    ----------
    image : ndarray (H, W)
        The picture (one frame, or the temporal median/minimum of a movie, see
        :func:`background_from_frames`).
    pixel_size_um : float
        Side of a pixel in um, > 0.
    post_radius_um : float, optional
        Post radius b in um (10 um in the reference experiment). Fitted when None.
    polarity : {"auto", "dark", "bright"}
        Posts darker (bright-field) or brighter (fluorescence) than the background; "auto"
        picks the minority class, or the majority when the minority has the cusps of
        free space between overlapping posts (a dense lattice; see ``_choose_polarity``).
    interaction_range_um : float, optional
        ``l`` of the returned Lattice; default ``2 b`` (DESIGN.md section 2).
    background_degree : int
        Degree of the polynomial illumination surfaces (0-5).
    min_exposed_fraction : float
        A disc is kept (or added) only if it explains at least this fraction of a post's
        area ``pi R^2`` that no other disc explains; smaller visible slivers are noise.
    max_rounds : int
        Rounds of add / remove / refit.
    keep_outside : bool
        Also put posts centred just outside the picture into the Lattice (then ``rho``
        still counts only those inside).
    progress : bool, optional
        A progress bar over the fitting rounds (tqdm); None shows it only on a terminal,
        and only when the work lasts more than two seconds.
    exact_rounds : int
        Rounds of splits, additions and removals decided on the exact picture model (sharp discs
        averaged over each pixel, then blurred; :mod:`lattice._segment_exact`) after the
        fast model's rounds; 0 keeps the fast model's answer (quicker, misses close pairs).

    Returns
    -------
    Segmentation

    Raises
    ------
    InputError
        Not a 2-D finite image, a non-positive pixel size or radius, or a radius that does
        not fit in the picture.
    """
    frame = _check_image(image)
    pixel_size_um = check_positive("pixel size (um)", pixel_size_um)
    height, width = frame.shape
    radius_px = None
    if post_radius_um is not None:
        radius_px = check_positive("post radius (um)", post_radius_um) / pixel_size_um
        if 2.0 * radius_px > min(height, width):
            raise InputError(
                f"post radius {post_radius_um:g} um = {radius_px:.1f} px is larger than the "
                f"image ({width} x {height} px) can hold"
            )
    if polarity not in ("auto", "dark", "bright"):
        raise InputError(f"polarity must be 'auto', 'dark' or 'bright', got {polarity!r}")
    if int(exact_rounds) < 0:
        raise InputError(f"exact_rounds must be >= 0, got {exact_rounds}")
    if not 0 <= int(background_degree) <= 5:
        raise InputError(f"background_degree must be 0-5, got {background_degree}")

    flat = flatten_illumination(frame, radius_px, polarity, int(background_degree))
    if flat is None:
        return _empty(frame, pixel_size_um, post_radius_um, interaction_range_um)
    coverage, used_polarity, noise = flat
    fit = _fit_discs(
        coverage, radius_px, noise, min_exposed_fraction, max_rounds, progress, int(exact_rounds)
    )
    if fit["centres"].shape[0] == 0:
        return _empty(frame, pixel_size_um, post_radius_um, interaction_range_um, coverage)
    return _result(
        fit,
        coverage,
        used_polarity,
        pixel_size_um,
        radius_px is None,
        interaction_range_um,
        keep_outside,
    )


# --------------------------------------------------------------------------- flattening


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
    smooth = ndimage.gaussian_filter(image, 1.0)
    first = smooth / _poly_surface(smooth, np.ones(smooth.shape, bool), degree)
    if not _has_two_levels(first):
        return None
    low = first < threshold_otsu(first)
    used = _choose_polarity(low, radius_px) if polarity == "auto" else polarity
    posts = low if used == "dark" else ~low
    for _ in range(iterations):
        free_core = ndimage.binary_erosion(~posts, iterations=2, border_value=1)
        post_core = ndimage.binary_erosion(posts, iterations=2, border_value=1)
        if free_core.sum() < 50:
            return None
        free_level = _poly_surface(image, free_core, degree)
        post_level = _poly_level(image, post_core, free_core, free_level, degree)
        step = post_level - free_level
        if np.any(step == 0) or np.sign(step).min() != np.sign(step).max():
            return None
        coverage = (image - free_level) / step
        posts = ndimage.gaussian_filter(coverage, 1.0) > 0.5
    noise = _robust_std(coverage[ndimage.binary_erosion(~posts, iterations=3, border_value=1)])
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
    rows, cols = np.nonzero(where)
    stride = max(1, rows.size // 40000)
    rows, cols = rows[::stride], cols[::stride]
    terms = _poly_terms(height, width, degree, rows.astype(float), cols.astype(float))
    coef, *_ = np.linalg.lstsq(terms, image[rows, cols], rcond=None)
    # evaluated as a sum of outer products (the terms are separable): no (H, W, n) stack
    u = 2.0 * np.arange(width) / max(width - 1, 1) - 1.0
    v = 2.0 * np.arange(height) / max(height - 1, 1) - 1.0
    powers = [(a, b) for a in range(degree + 1) for b in range(degree + 1 - a)]
    surface = np.zeros((height, width))
    for c, (a, b) in zip(coef, powers, strict=True):
        surface += c * np.outer(v**b, u**a)
    return surface


def _poly_level(image, post_core, free_core, free_level, degree) -> np.ndarray:
    """Post-interior surface; with few interior pixels, a constant ratio to the free one."""
    if post_core.sum() >= 20 * (degree + 1) ** 2:
        return _poly_surface(image, post_core, degree)
    if post_core.sum() == 0:
        post_core = ~free_core
    ratio = np.median(image[post_core] / free_level[post_core])
    return free_level * ratio


def _has_two_levels(values: np.ndarray) -> bool:
    """True when an Otsu split gives two levels far apart compared with their spread."""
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
    return (np.median(high) - np.median(low)) / spread > TWO_LEVELS_RATIO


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
    radius = radius_px if radius_px is not None else _radius_guess(~minority_mask)
    if radius is None or radius < 2:
        return minority
    footprint = disk(max(1, int(0.6 * radius)))
    boundary = max(int((low & ~ndimage.binary_erosion(low, border_value=1)).sum()), 1)
    lost = {}
    for name, mask in ((minority, minority_mask), (majority, ~minority_mask)):
        lost[name] = int((mask & ~ndimage.binary_opening(mask, footprint, border_value=1)).sum())
    cusps = lost[minority] / boundary
    whole = lost[minority] / max(int(minority_mask.sum()), 1)
    if cusps > CUSP_LOSS_PER_EDGE_PX and cusps > 2.0 * lost[majority] / boundary and whole < 0.9:
        return majority
    return minority


def _radius_guess(posts: np.ndarray) -> float | None:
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
    distance = ndimage.distance_transform_edt(posts)
    peaks = peak_local_max(distance, min_distance=2, threshold_abs=2.0, exclude_border=False)
    if len(peaks) == 0:
        return None
    return float(np.quantile(distance[tuple(peaks.T)], 0.2)) - 0.5


def _disc_like_areas(mask: np.ndarray) -> tuple[np.ndarray | None, int]:
    """Areas of the blobs of ``mask`` shaped like one disc (``area ~ pi dmax^2``, ``dmax``
    the largest distance to the other class; None when ``mask`` is empty), and the number
    of blobs larger than 12 px."""
    labels, count = ndimage.label(mask)
    if count == 0:
        return None, 0
    distance = ndimage.distance_transform_edt(mask)
    index = np.arange(1, count + 1)
    areas = ndimage.sum_labels(mask, labels, index)
    dmax = ndimage.maximum(distance, labels, index)
    ratio = areas / (np.pi * np.maximum(dmax, 0.5) ** 2)
    return areas[(ratio > 0.8) & (ratio < 1.3) & (areas > 12)], int(np.sum(areas > 12))


def _robust_std(values: np.ndarray) -> float:
    if values.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


# --------------------------------------------------------------------------- fitting


def _fit_discs(
    coverage, radius_px, noise, min_exposed_fraction, max_rounds, progress=None, exact_rounds=3
) -> dict[str, Any]:
    """Seeds, then rounds of refit / remove / add / split; ``R`` fitted when not given.

    After the first full refit, each round refits only the discs near a change (an added,
    split or removed disc), so that late rounds cost little.
    """
    estimate_radius = radius_px is None
    mask = ndimage.gaussian_filter(coverage, 0.7) > 0.5
    radius = radius_px if radius_px is not None else _radius_guess(mask)
    if radius is None or radius < 1.5:
        return {"centres": np.zeros((0, 2)), "radius": radius or math.nan, "s": 1.0}
    s = 1.0
    centres = hough_seeds(coverage, radius)
    info: dict[str, Any] = {"n_seeds": len(centres), "added": 0, "removed": 0, "split": 0}
    changed = None  # None: refit every disc
    seen: set[bytes] = set()
    bar = tqdm(
        total=max_rounds + 1 + exact_rounds,
        desc="segment posts",
        unit="round",
        disable=None if progress is None else not progress,
        delay=0 if progress else 2.0,
    )
    for round_index in range(max_rounds):
        bar.set_postfix(discs=len(centres))
        # the seeds miss posts, which inflates a fitted edge width: R and s wait for round 2;
        # rounds before the last refit loosely (their discs move again after the changes)
        centres, radius, s = _refine(
            coverage,
            centres,
            radius,
            s,
            estimate_radius,
            changed,
            sweeps=6,
            tol=5e-2,
            fit_globals=round_index > 0,
        )
        threshold = min_exposed_fraction * math.pi * radius**2
        before = centres
        centres, removed = _remove_weak(coverage, centres, radius, s, threshold)
        gone = _missing_rows(before, centres)
        # propose generously (a disc between two close posts hides most of their gain,
        # and neighbours that drifted over a hidden post hide it): the refit and the
        # removal of the next round decide
        added = _proposals(coverage, centres, radius, s, ADD_FRACTION * threshold)
        kept, pairs = _split_pairs(coverage, centres, radius, s, ADD_FRACTION * threshold)
        info["added"] += len(added)
        info["removed"] += removed
        info["split"] += len(pairs) // 2
        info["rounds"] = round_index + 1
        bar.update()
        if len(added) == 0 and removed == 0 and len(pairs) == 0:
            break
        centres = np.vstack([kept, pairs, added])
        state = _state_key(centres)
        if state in seen:
            break  # the same discs proposed and removed again: a cycle
        seen.add(state)
        changed = np.vstack([gone, pairs, added])
    # the rounds refitted loosely: a full, tight refit of every disc
    bar.set_postfix(discs=len(centres), stage="final refit")
    centres, radius, s = _refine(coverage, centres, radius, s, estimate_radius, None)
    centres, removed = _remove_weak(
        coverage, centres, radius, s, min_exposed_fraction * math.pi * radius**2
    )
    info["removed"] += removed
    bar.update(max_rounds + 1 - bar.n)
    focus = None  # the first exact round looks at every disc
    if estimate_radius:
        # the fast model's radius is ~0.6% small; left so, the exact model sees a ring of
        # residual round every disc and splits discs to fill it (precision 0.97 at
        # rho pi b^2 = 0.3 with b fitted, 1.00 once the radius is refitted here)
        sigma = exact_model.fit_psf_sigma(coverage, centres, radius)
        radius = exact_model.fit_radius(coverage, centres, radius, sigma)
        info["psf_sigma"] = exact_model.fit_psf_sigma(coverage, centres, radius)
    for _ in range(exact_rounds):
        # close pairs and buried posts decided on the exact picture model (its docstring)
        bar.set_postfix(discs=len(centres), stage="exact model")
        centres, exact = exact_model.exact_polish(
            coverage,
            centres,
            radius,
            noise,
            EXACT_SPLIT_CHI2,
            EXACT_KEEP_CHI2,
            EXACT_TRY_Z,
            info.get("psf_sigma"),
            focus,
            EXACT_ALL_AXES_Z,
            EXACT_ADD_CHI2,
            exact_model.MIN_PAIR_SEPARATION,
            exact_model.FAR_PARTNER_STEP,
        )
        focus = exact.pop("changed")  # the next round looks only around these changes
        for key in ("exact_split", "exact_removed", "exact_added"):
            info[key] = info.get(key, 0) + exact[key]
        info["psf_sigma"] = exact["psf_sigma"]
        bar.update()
        if len(focus) == 0:
            break
    bar.update(bar.total - bar.n)
    bar.close()
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
    steps, weights = model.radius_steps(centres, active, radius, s, coverage, logfree)
    info["residual_rms"] = math.sqrt(model.squared_residual(coverage, logfree) / coverage.size)
    info["noise"] = noise
    return {
        "centres": centres,
        "radius": radius,
        "s": s,
        "radius_steps": steps,
        "radius_weights": weights,
        "info": info,
    }


def _state_key(centres: np.ndarray) -> bytes:
    """The set of disc positions to 0.1 px, to recognise a round that repeats an earlier one."""
    rounded = np.round(np.asarray(centres) * 10.0).astype(np.int64)
    return rounded[np.lexsort(rounded.T[::-1])].tobytes()


def _missing_rows(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Rows of ``before`` absent from ``after`` (the removed discs)."""
    if len(before) == len(after):
        return np.zeros((0, 2))
    keep = {tuple(row) for row in after.tolist()}
    return np.array([row for row in before.tolist() if tuple(row) not in keep]).reshape(-1, 2)


def _proposals(coverage, centres, radius, s, threshold) -> np.ndarray:
    """New discs: gain-map peaks, and Hough peaks of the unexplained post area.

    The residual Hough transform votes with the edges of the positive residual: the
    exposed arc of a post that no disc explains points at its centre even when
    neighbouring discs have drifted over most of its area (where the gain of a new disc
    with the others held fixed is small).
    """
    gain = _gain_peaks(coverage, centres, radius, s, threshold)
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(
        np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2),
        active,
        radius,
        s,
        *coverage.shape,
    )
    unexplained = np.clip(coverage - (1.0 - np.exp(logfree)), 0.0, None)
    seeds = hough_seeds(unexplained, radius, min_votes=RESIDUAL_VOTES)
    if len(seeds) and len(centres):
        from scipy.spatial import cKDTree

        # a peak on an existing disc is its own residual edge, not a new post
        distance = cKDTree(centres).query(seeds)[0]
        seeds = seeds[distance > 1.0]
    candidates = np.vstack([gain, seeds]) if len(seeds) else gain
    if len(candidates) < 2:
        return candidates
    from scipy.spatial import cKDTree

    pairs = cKDTree(candidates).query_pairs(1.0, output_type="ndarray")
    drop = np.zeros(len(candidates), bool)
    drop[pairs[:, 1]] = True  # the same proposal from both maps
    return candidates[~drop]


def hough_seeds(coverage: np.ndarray, radius_px: float, min_votes: float = 0.05) -> np.ndarray:
    """Candidate post centres: a circle Hough transform at one radius, gradient-directed.

    Each pixel votes, with the strength of the edge it sits on, for the point ``R`` pixels
    inward along the coverage gradient, so that a post keeps its votes from every exposed
    arc even when others hide most of it. Peaks holding at least ``min_votes`` of a full
    circle's vote are kept.

    Returns
    -------
    ndarray (n, 2)
        ``(x, y)`` in pixels; centres may lie up to ``R`` outside the picture.
    """
    accumulator, pad = _hough_accumulator(coverage, radius_px)
    reference = _reference_peak(radius_px)
    peaks = peak_local_max(
        accumulator,
        min_distance=2,
        threshold_abs=min_votes * reference,
        exclude_border=False,
    )
    if len(peaks) == 0:
        return np.zeros((0, 2))
    centres = peaks[:, ::-1].astype(np.float64) - pad
    height, width = coverage.shape
    keep = (
        (centres[:, 0] > -radius_px)
        & (centres[:, 0] < width - 1 + radius_px)
        & (centres[:, 1] > -radius_px)
        & (centres[:, 1] < height - 1 + radius_px)
    )
    return centres[keep]


def _hough_accumulator(coverage: np.ndarray, radius_px: float) -> tuple[np.ndarray, int]:
    smooth = ndimage.gaussian_filter(coverage, 1.0)
    grad_y, grad_x = np.gradient(smooth)
    strength = np.hypot(grad_x, grad_y)
    voters = strength > 0.05
    rows, cols = np.nonzero(voters)
    weight = strength[voters]
    target_x = cols + radius_px * grad_x[voters] / weight
    target_y = rows + radius_px * grad_y[voters] / weight
    pad = math.ceil(radius_px) + 3
    height, width = coverage.shape
    accumulator = np.zeros((height + 2 * pad, width + 2 * pad))
    _splat(accumulator, target_x + pad, target_y + pad, weight)
    return ndimage.gaussian_filter(accumulator, 0.7), pad


def _splat(grid: np.ndarray, x: np.ndarray, y: np.ndarray, weight: np.ndarray) -> None:
    """Bilinear deposit of ``weight`` at sub-pixel positions ``(x, y)``."""
    j0 = np.floor(x).astype(int)
    i0 = np.floor(y).astype(int)
    fx, fy = x - j0, y - i0
    height, width = grid.shape
    for di, dj, w in (
        (0, 0, (1 - fx) * (1 - fy)),
        (0, 1, fx * (1 - fy)),
        (1, 0, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        i, j = i0 + di, j0 + dj
        ok = (i >= 0) & (i < height) & (j >= 0) & (j < width)
        np.add.at(grid, (i[ok], j[ok]), weight[ok] * w[ok])


def _reference_peak(radius_px: float) -> float:
    """Peak of the accumulator for one isolated, fully visible post."""
    size = int(2 * radius_px + 16)
    centre = size / 2 + 0.3
    yy, xx = np.mgrid[0:size, 0:size]
    disc = 0.5 * _erfc((np.hypot(xx - centre, yy - centre) - radius_px) / (1.0 * math.sqrt(2)))
    accumulator, _ = _hough_accumulator(disc, radius_px)
    return float(accumulator.max())


def _erfc(values: np.ndarray) -> np.ndarray:
    from scipy.special import erfc

    return erfc(values)


def _refine(
    coverage,
    centres,
    radius,
    s,
    estimate_radius,
    changed=None,
    sweeps=15,
    tol=2e-2,
    fit_globals=True,
):
    """Least-squares refinement: centres by Gauss-Seidel sweeps, then ``R`` and ``s``.

    ``changed`` (positions of added or removed discs) limits the first sweep to the discs
    near them; None sweeps all. ``fit_globals=False`` keeps ``R`` and ``s`` (one pass).
    """
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2).copy()
    active = np.ones(len(centres), dtype=np.bool_)
    if len(centres) == 0:
        return centres, radius, s
    reach = 2.0 * radius + 8.0 * s + 2.0
    neighbours = _neighbour_matrix(centres, reach)
    start = np.ones(len(centres), dtype=bool)
    if changed is not None and len(changed):
        from scipy.spatial import cKDTree

        start = cKDTree(changed).query(centres, distance_upper_bound=reach)[0] < np.inf
    elif changed is not None:
        start = np.zeros(len(centres), dtype=bool)
    for _outer in range(4):
        logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
        moving = start.copy()
        for _ in range(sweeps):
            order = np.flatnonzero(moving).astype(np.int64)
            if len(order) == 0:
                break
            shifts = model.sweep_centres(
                centres, active, radius, s, coverage, logfree, order, 0.1, 0.5 * radius
            )
            # sweep again only the discs that moved and those whose patch they touch
            moved = (shifts > tol).astype(np.float64)
            if not moved.any():
                break
            moving = (neighbours @ moved) > 0
        if not fit_globals:
            break
        new_radius, new_s = _global_step(
            coverage, centres, active, radius, s, logfree, estimate_radius
        )
        # a change of R or s far below the centre tolerance moves no centre by more than it
        global_tol = min(2e-3 * tol / 2e-2, 1e-2)
        converged = abs(new_radius - radius) < global_tol and abs(new_s - s) < global_tol
        if abs(new_radius - radius) > 0.02 or abs(new_s - s) > 0.02:
            start = np.ones(len(centres), dtype=bool)  # a new R or s moves every disc
        radius, s = new_radius, new_s
        if converged:
            break
    return centres, radius, s


def _neighbour_matrix(centres: np.ndarray, reach: float):
    """Sparse symmetric matrix (with diagonal) of discs whose patches overlap."""
    from scipy.sparse import csr_matrix, identity
    from scipy.spatial import cKDTree

    pairs = cKDTree(centres).query_pairs(reach, output_type="ndarray")
    n = len(centres)
    ones = np.ones(len(pairs))
    upper = csr_matrix((ones, (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return (upper + upper.T + identity(n, format="csr")).tocsr()


def _global_step(coverage, centres, active, radius, s, logfree, estimate_radius):
    """Damped Gauss-Newton step of (R, s), or of s alone when R is given; cost checked."""
    normal, rhs = model.global_normal_equations(centres, active, radius, s, coverage, logfree)
    cost = model.squared_residual(coverage, logfree)
    if estimate_radius:
        damped = normal + 1e-3 * np.diag(np.diag(normal)) + 1e-12 * np.eye(2)
        step = np.linalg.solve(damped, rhs)
    else:
        step = np.array([0.0, rhs[1] / (normal[1, 1] * 1.001 + 1e-12)])
    step = np.clip(step, -0.25 * radius, 0.25 * radius)
    for _ in range(5):
        trial_radius = radius + step[0]
        trial_s = min(max(s + step[1], 0.3), 5.0)
        trial = model.log_free_map(centres, active, trial_radius, trial_s, *coverage.shape)
        if model.squared_residual(coverage, trial) < cost:
            return trial_radius, trial_s
        step = 0.5 * step
    return radius, s


def _remove_weak(coverage, centres, radius, s, threshold) -> tuple[np.ndarray, int]:
    """Drop discs that explain less than ``threshold`` of squared residual (weakest first)."""
    if len(centres) == 0:
        return centres, 0
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
    costs = np.array(
        [model.removal_cost(k, centres, radius, s, coverage, logfree) for k in range(len(centres))]
    )
    order = np.argsort(costs).astype(np.int64)
    removed = model.prune(centres, active, order, radius, s, coverage, logfree, threshold)
    return centres[active], int(removed)


def _convolve_same(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``scipy.signal.fftconvolve(image, kernel, mode="same")`` for odd square kernels,
    through scipy.fft (scipy.signal alone costs a second of import)."""
    half = kernel.shape[0] // 2
    shape = [fft.next_fast_len(n + 2 * half, real=True) for n in image.shape]
    product = fft.rfft2(image, shape) * fft.rfft2(kernel, shape)
    full = fft.irfft2(product, shape)
    return full[half : half + image.shape[0], half : half + image.shape[1]]


def _split_pairs(coverage, centres, radius, s, threshold) -> tuple[np.ndarray, np.ndarray]:
    """Replace each disc that two close discs explain better by that pair (see
    :func:`lattice._disc_model.split_gains`); the next refit and removal decide."""
    if len(centres) == 0:
        return centres, np.zeros((0, 2))
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
    deltas = np.array([0.35, 0.6, 1.0, 1.5, 2.2]) * (radius / 8.7)
    gains = model.split_gains(
        centres, active, radius, s, coverage, logfree, deltas, threshold, SPLIT_AXES
    )
    chosen = gains[:, 0] > threshold
    if not chosen.any():
        return centres, np.zeros((0, 2))
    axis = gains[chosen, 2:4] * gains[chosen, 1:2]
    pairs = np.vstack([centres[chosen] - axis, centres[chosen] + axis])
    return centres[~chosen], pairs


def _gain_peaks(coverage, centres, radius, s, threshold) -> np.ndarray:
    """Positions where one more disc lowers the squared residual by more than ``threshold``.

    For the product model a new disc ``K`` at ``q`` changes the model by ``(1 - M) K``, so
    the exact gain is ``2 (K * [r (1 - M)])(q) - (K^2 * (1 - M)^2)(q)`` (``*``: correlation),
    computed at every pixel by FFT.
    """
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(
        np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2),
        active,
        radius,
        s,
        *coverage.shape,
    )
    free = np.exp(logfree)  # 1 - M
    resid = coverage - (1.0 - free)
    reach = math.ceil(radius + 4 * s + 1)
    offsets = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(offsets, offsets)
    kernel = 0.5 * _erfc((np.hypot(ox, oy) - radius) / (s * math.sqrt(2)))
    pad = math.ceil(radius)
    first = np.pad(resid * free, pad)
    second = np.pad(free * free, pad)
    gain = 2.0 * _convolve_same(first, kernel) - _convolve_same(second, kernel**2)
    peaks = peak_local_max(
        gain, min_distance=max(1, int(radius / 3)), threshold_abs=threshold, exclude_border=False
    )
    if len(peaks) == 0:
        return np.zeros((0, 2))
    order = np.argsort(-gain[tuple(peaks.T)])
    positions = peaks[order][:, ::-1].astype(np.float64) - pad
    # peaks closer than R share their gain: take the best, the next round sees the rest
    from scipy.spatial import cKDTree

    close = cKDTree(positions).query_pairs(radius - 1e-9, output_type="ndarray")
    partners: list[list[int]] = [[] for _ in range(len(positions))]
    for a, b in close:
        partners[max(a, b)].append(min(a, b))  # the better-ranked one has the lower index
    keep = np.zeros(len(positions), dtype=bool)
    for index in range(len(positions)):
        keep[index] = not any(keep[other] for other in partners[index])
    return positions[keep].reshape(-1, 2)


# --------------------------------------------------------------------------- results


def _result(
    fit, coverage, polarity, pixel_size_um, estimated, interaction_range_um, keep_outside
) -> Segmentation:
    height, width = coverage.shape
    centres = fit["centres"]
    radius = float(fit["radius"])
    inside = (
        (centres[:, 0] >= -0.5)
        & (centres[:, 0] < width - 0.5)
        & (centres[:, 1] >= -0.5)
        & (centres[:, 1] < height - 0.5)
    )
    edge = (
        (centres[:, 0] - radius < -0.5)
        | (centres[:, 0] + radius > width - 0.5)
        | (centres[:, 1] - radius < -0.5)
        | (centres[:, 1] + radius > height - 0.5)
    )
    b_um = radius * pixel_size_um
    spread = _radius_spread(fit, radius) * pixel_size_um
    window = _window_um(coverage.shape, pixel_size_um)
    area = (window[1] - window[0]) * (window[3] - window[2])
    rho = float(inside.sum()) / area
    covered = float(np.clip(coverage.mean(), 0.0, 1.0))
    keep = np.ones(len(centres), bool) if keep_outside else inside
    rho_pi_b2 = rho * math.pi * b_um**2
    corrected, hidden = hidden_posts.corrected_rho_pi_b2(rho_pi_b2)
    meta = {
        "source": "segment_posts",
        "pixel_size_um": pixel_size_um,
        "b_estimated": estimated,
        "b_spread_um": spread,
        "edge_width_px": fit["s"],
        "polarity": polarity,
        "covered_fraction": covered,
        "rho_pi_b2_covered": _minus_log_free(covered),
        "rho_pi_b2_count_corrected": corrected,
        "hidden_fraction": hidden,
        "inside": inside[keep].tolist() if keep_outside else None,
        **{k: v for k, v in fit["info"].items()},
    }
    lattice = Lattice(
        centers=centres[keep] * pixel_size_um,
        l=interaction_range_um or DEFAULT_INTERACTION_FACTOR * b_um,
        b=b_um,
        window=window,
        length_unit="um",
        edge=edge[keep],
        meta=meta,
    )
    return Segmentation(
        lattice=lattice,
        rho=rho,
        rho_pi_b2=rho_pi_b2,
        covered_fraction=covered,
        rho_pi_b2_covered=_minus_log_free(covered),
        b_um=b_um,
        b_spread_um=spread,
        b_estimated=estimated,
        edge_width_px=float(fit["s"]),
        centers_px=centres,
        inside=inside,
        coverage=coverage,
        polarity=polarity,
        pixel_size_um=pixel_size_um,
        info=fit["info"],
        rho_pi_b2_corrected=corrected,
        hidden_fraction=hidden,
    )


def _radius_spread(fit, radius) -> float:
    """Weighted std of per-post radii (one Gauss-Newton step each, others fixed).

    Only posts with at least a third of a full edge visible weigh in: the radius of a
    sliver is not measured.
    """
    steps, weights = fit["radius_steps"], fit["radius_weights"]
    good = np.isfinite(steps) & (weights > 0)
    if good.sum() < 2:
        return math.nan
    full = np.max(weights[good])
    good &= weights > full / 3
    if good.sum() < 2:
        return math.nan
    w = weights[good]
    mean = np.average(steps[good], weights=w)
    return float(math.sqrt(np.average((steps[good] - mean) ** 2, weights=w)))


def _minus_log_free(covered: float) -> float:
    return math.inf if covered >= 1.0 else -math.log1p(-covered)


def _window_um(shape, pixel_size_um) -> tuple[float, float, float, float]:
    height, width = shape
    p = pixel_size_um
    return (-0.5 * p, (width - 0.5) * p, -0.5 * p, (height - 0.5) * p)


def _empty(image, pixel_size_um, post_radius_um, interaction_range_um, coverage=None):
    """No posts: an empty lattice, rho = 0."""
    b_um = post_radius_um
    l_um = interaction_range_um or DEFAULT_INTERACTION_FACTOR * (b_um or 10.0)
    lattice = Lattice(
        centers=np.zeros((0, 2)),
        l=l_um,
        b=b_um,
        window=_window_um(image.shape, pixel_size_um),
        length_unit="um",
        edge=np.zeros(0, bool),
        meta={"source": "segment_posts", "pixel_size_um": pixel_size_um, "empty": True},
    )
    return Segmentation(
        lattice=lattice,
        rho=0.0,
        rho_pi_b2=0.0,
        covered_fraction=0.0,
        rho_pi_b2_covered=0.0,
        b_um=math.nan if b_um is None else float(b_um),
        b_spread_um=math.nan,
        b_estimated=False,
        edge_width_px=math.nan,
        centers_px=np.zeros((0, 2)),
        inside=np.zeros(0, bool),
        coverage=np.zeros(image.shape) if coverage is None else coverage,
        polarity="none",
        pixel_size_um=pixel_size_um,
        info={"empty": True},
        rho_pi_b2_corrected=0.0,
        hidden_fraction=0.0,
    )


def _check_image(image: np.ndarray) -> np.ndarray:
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[-1] in (3, 4):
        array = array[..., :3].mean(axis=-1)  # colour camera: grey level
    if array.ndim != 2:
        raise InputError(f"post image must be 2-D (H, W), got shape {array.shape}")
    if min(array.shape) < 8:
        raise InputError(f"post image is too small: {array.shape}")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise InputError("post image holds NaN or infinite pixels")
    return array


# --------------------------------------------------------------------------- movies


def background_from_frames(
    frames: Iterable[np.ndarray],
    method: str = "median",
    max_frames: int = 51,
    seed: int = 0,
) -> np.ndarray:
    """The still background of a movie: temporal median or minimum of its frames.

    Rollers move; posts do not. The median (or, for rollers brighter than everything
    else, the minimum) over time removes the rollers and keeps the posts. Memory stays
    bounded: the minimum streams over every frame, the median keeps at most
    ``max_frames`` frames, evenly spaced when ``frames`` has a length (a list, a
    tifffile page sequence, a memory map), otherwise a uniform reservoir sample.

    Parameters
    ----------
    frames : iterable of ndarray (H, W)
    method : {"median", "min"}
    max_frames : int
        Frames kept for the median (>= 1).
    seed : int
        Seed of the reservoir sample (iterables without a length).

    Returns
    -------
    ndarray (H, W) float64
    """
    if method not in ("median", "min"):
        raise InputError(f"background method must be 'median' or 'min', got {method!r}")
    if int(max_frames) < 1:
        raise InputError(f"max_frames must be >= 1, got {max_frames}")
    if method == "min":
        return _streaming_min(frames)
    chosen = _sample_frames(frames, int(max_frames), seed)
    if not chosen:
        raise InputError("movie holds no frames")
    stack = np.stack(chosen)
    return np.median(stack, axis=0).astype(np.float64)


def _streaming_min(frames: Iterable[np.ndarray]) -> np.ndarray:
    low = None
    for frame in frames:
        array = _frame(frame, None if low is None else low.shape)
        low = array.astype(np.float64) if low is None else np.minimum(low, array)
    if low is None:
        raise InputError("movie holds no frames")
    return low


def _sample_frames(frames, max_frames: int, seed: int) -> list[np.ndarray]:
    if hasattr(frames, "__len__") and hasattr(frames, "__getitem__"):
        count = len(frames)
        if count == 0:
            return []
        picks = np.unique(np.linspace(0, count - 1, min(count, max_frames)).round().astype(int))
        first = _frame(frames[int(picks[0])], None)
        return [first] + [_frame(frames[int(k)], first.shape) for k in picks[1:]]
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    shape = None
    for index, frame in enumerate(frames):
        array = _frame(frame, shape)
        shape = array.shape
        if index < max_frames:
            kept.append(array)
        else:
            slot = int(rng.integers(0, index + 1))
            if slot < max_frames:
                kept[slot] = array
    return kept


def _frame(frame, shape) -> np.ndarray:
    array = np.asarray(frame)
    if array.ndim == 3 and array.shape[-1] in (3, 4):
        array = array[..., :3].mean(axis=-1)
    if array.ndim != 2:
        raise InputError(f"movie frames must be 2-D, got shape {array.shape}")
    if shape is not None and array.shape != shape:
        raise InputError(f"movie frames change shape: {shape} then {array.shape}")
    return array


# --------------------------------------------------------------------------- figure


def plot_overlay(
    image: np.ndarray,
    segmentation: Segmentation,
    path: str | os.PathLike[str] | None = None,
    *,
    ax=None,
    dpi: int = 150,
):
    """The picture with the fitted circles, for checking by eye.

    Posts inside the picture in cyan, posts cut by the border in orange, posts centred
    outside (fitted but not counted) dashed. Written atomically to ``path`` when given.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    height, width = np.asarray(image).shape[:2]
    if ax is None:
        size = 8.0
        fig, ax = plt.subplots(figsize=(size, size * height / width))
    else:
        fig = ax.figure
    ax.imshow(image, cmap="gray", interpolation="nearest")
    radius = segmentation.b_um / segmentation.pixel_size_um
    centres = segmentation.centers_px
    edge = (
        (centres[:, 0] - radius < -0.5)
        | (centres[:, 0] + radius > width - 0.5)
        | (centres[:, 1] - radius < -0.5)
        | (centres[:, 1] + radius > height - 0.5)
    )
    groups = (
        (segmentation.inside & ~edge, "cyan", "solid"),
        (segmentation.inside & edge, "orange", "solid"),
        (~segmentation.inside, "orange", "dashed"),
    )
    for which, colour, style in groups:
        circles = [Circle((x, y), radius) for x, y in centres[which]]
        ax.add_collection(
            PatchCollection(
                circles, facecolor="none", edgecolor=colour, linewidths=0.6, linestyle=style
            )
        )
    ax.plot(centres[:, 0], centres[:, 1], "+", color="red", markersize=2, linewidth=0.5)
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    numbers = segmentation.summary()
    ax.set_title(
        f"{numbers['n_posts']} posts, b = {numbers['b_um']:.2f} um; rho pi b^2 = "
        f"{numbers['rho_pi_b2_count']:.3f} (count), {numbers['rho_pi_b2_covered']:.3f} "
        "(-ln(1-covered))",
        fontsize=8,
    )
    ax.set_axis_off()
    if path is not None:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
        plt.close(fig)
    return fig

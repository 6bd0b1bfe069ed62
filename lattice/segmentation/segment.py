"""Segment a picture of the post lattice into individual posts with sub-pixel centres.

The obstacle density is the control parameter of every experiment (docs/design.md section 2,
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
3. *Fit*: the soft disc-union model of :mod:`lattice.segmentation.fast_kernels`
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
   (:mod:`lattice.segmentation.exact_model`); every disc is placed on that model before the
   rounds and again after them (:func:`~.exact_stage.exact_refit`).
6. *Density*: from the count (raw, and corrected for the posts no picture shows,
   :mod:`lattice.segmentation.hidden`) and from the covered area fraction, side by side.

Pixel convention: pixel ``(row i, column j)`` is centred on ``(x, y) = (j, i)`` pixels, i.e.
``(j p, i p)`` um for a pixel size ``p`` (as in trackpy); the image window is
``(-p/2, (W - 1/2) p, -p/2, (H - 1/2) p)``.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from rollers.lattice.segmentation import exact_model, exact_stage
from rollers.lattice.segmentation import fast_kernels as model
from rollers.lattice.segmentation import hidden as hidden_posts
from rollers.lattice.segmentation.area import (
    covered_area,
    edge_level,
    edge_radius,
    threshold_bias,
)
from rollers.lattice.segmentation.fast_fit import (
    ADD_FRACTION,
    proposals,
    refine,
    remove_weak,
    split_pairs,
)
from rollers.lattice.segmentation.flatten import flatten_illumination, gaussian_blur, radius_guess
from rollers.lattice.segmentation.profile import learn_profile
from rollers.lattice.segmentation.result import Segmentation, build_result, empty_result
from rollers.lattice.segmentation.seeds import hough_seeds
from tqdm.auto import tqdm

from rollers.core import InputError, check_positive

CLOSE_PAIR_MERGE = 0.35  # with b fitted, pairs closer than this (times R) are merged first
# from round 3 on, the rounds stop once a round's changes fall by less than this fraction of
# the last round's: the rest is churn of marginal discs (at rho pi b^2 = 1.1 on 1024^2,
# 199, 153, 145, 140, 137 changes of ~4620 discs in rounds 3-7), left to the final removal
# and the exact stage (issue 16 item 4: each fast round costs ~0.5 s there)
STEADY_FALL = 0.25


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
    own_profile: bool = True,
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
        ``l`` of the returned Lattice; default ``2 b`` (docs/design.md section 2).
    background_degree : int
        Degree of the polynomial illumination surfaces (0-5).
    min_exposed_fraction : float
        A disc is kept (or added) only if it explains at least this fraction of a post's
        area ``pi R^2`` that no other disc explains; smaller visible slivers are noise.
    max_rounds : int
        Rounds of add / remove / refit, at most: from round 3 on they stop once a round's
        changes fall by less than ``STEADY_FALL`` of the last round's.
    keep_outside : bool
        Also put posts centred just outside the picture into the Lattice (then ``rho``
        still counts only those inside).
    progress : bool, optional
        A progress bar over the fitting rounds (tqdm); None shows it only on a terminal,
        and only when the work lasts more than two seconds.
    exact_rounds : int
        Rounds of splits, additions and removals decided on the exact picture model (sharp discs
        averaged over each pixel, then blurred; :mod:`lattice.segmentation.exact_model`) after the
        fast model's rounds; 0 keeps the fast model's answer (quicker, misses close pairs).
    own_profile : bool
        Measure the picture's own post profile (edge, halo, interior) on the posts that
        only one post reaches, and add it to the exact model
        (:mod:`~rollers.lattice.segmentation.profile`); False keeps the blurred disc. Either
        way the exact stage's thresholds are raised to what the picture's single posts gain
        from a false second disc (:func:`~.exact_stage.calibrated_rules`).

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
    if interaction_range_um is not None:
        interaction_range_um = check_positive("interaction range (um)", interaction_range_um)
    if polarity not in ("auto", "dark", "bright"):
        raise InputError(f"polarity must be 'auto', 'dark' or 'bright', got {polarity!r}")
    if int(exact_rounds) < 0:
        raise InputError(f"exact_rounds must be >= 0, got {exact_rounds}")
    if not 0 <= int(background_degree) <= 5:
        raise InputError(f"background_degree must be 0-5, got {background_degree}")

    # A uniform picture (all black: flattening would divide 0 by 0) has no posts.
    uniform = frame.max() == frame.min()
    degree = int(background_degree)
    flat = None if uniform else flatten_illumination(frame, radius_px, polarity, degree)
    if flat is None:
        reason = (
            "the picture shows no two well-separated intensity levels (posts and free "
            "space) after flattening its illumination"
        )
        return empty_result(
            frame, pixel_size_um, post_radius_um, interaction_range_um, None, reason
        )
    coverage, used_polarity, noise = flat
    try:
        fit = _fit_discs(
            coverage,
            radius_px,
            noise,
            min_exposed_fraction,
            max_rounds,
            progress,
            int(exact_rounds),
            bool(own_profile),
        )
    finally:
        exact_model.forget_picture_model()
    if fit["centres"].shape[0] == 0:
        reason = "two intensity levels, but no post-sized disc fits them"
        return empty_result(
            frame, pixel_size_um, post_radius_um, interaction_range_um, coverage, reason
        )
    return build_result(
        fit,
        coverage,
        used_polarity,
        pixel_size_um,
        radius_px is None,
        interaction_range_um,
        keep_outside,
    )


def _check_image(image: np.ndarray) -> np.ndarray:
    if isinstance(image, str | os.PathLike):
        raise InputError(
            f"the post image must be a 2-D array, got the path {os.fspath(image)!r}; read it "
            "first (rollers.commands.lattice.read_post_image, tifffile or skimage.io.imread)"
        )
    try:
        array = np.asarray(image, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            f"the post image must be a 2-D array of numbers, got {type(image).__name__}"
        ) from None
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


def _fit_discs(
    coverage,
    radius_px,
    noise,
    min_exposed_fraction,
    max_rounds,
    progress=None,
    exact_rounds=3,
    own_profile=True,
) -> dict[str, Any]:
    """Seeds, then rounds of refit / remove / add / split; ``R`` fitted when not given.

    After the first full refit, each round refits only the discs near a change (an added,
    split or removed disc), so that late rounds cost little; once the changes stop falling
    (``STEADY_FALL``) the rounds stop.
    """
    estimate_radius = radius_px is None
    mask = gaussian_blur(coverage, 0.7) > 0.5
    radius = radius_px if radius_px is not None else radius_guess(mask)
    if radius is None or radius < 1.5:
        return {"centres": np.zeros((0, 2)), "radius": radius or math.nan, "s": 1.0}
    s = 1.0
    centres = hough_seeds(coverage, radius)
    info: dict[str, Any] = {"n_seeds": len(centres), "added": 0, "removed": 0, "split": 0}
    changed = None  # None: refit every disc
    logfree = None  # the L map of centres at (radius, s), carried between the steps
    seen: set[bytes] = set()
    last_changes = math.inf
    bar = tqdm(
        total=max_rounds + 1 + exact_rounds,
        desc="segment posts",
        unit="round",
        disable=None if progress is None else not progress,
        delay=0 if progress else 2.0,
    )
    for round_index in range(max_rounds):
        bar.set_postfix(discs=len(centres), stage="fast model")
        # the seeds miss posts, which inflates a fitted edge width: R and s wait for round 2;
        # rounds before the last refit loosely (their discs move again after the changes)
        centres, radius, s, logfree = refine(
            coverage,
            centres,
            radius,
            s,
            estimate_radius,
            changed,
            sweeps=6,
            tol=5e-2,
            fit_globals=round_index > 0,
            logfree=logfree,
            return_map=True,
        )
        threshold = min_exposed_fraction * math.pi * radius**2
        before = centres
        centres, removed, logfree = remove_weak(
            coverage, centres, radius, s, threshold, logfree, return_map=True
        )
        gone = _missing_rows(before, centres)
        # propose generously (a disc between two close posts hides most of their gain,
        # and neighbours that drifted over a hidden post hide it): the refit and the
        # removal of the next round decide
        added = proposals(coverage, centres, radius, s, ADD_FRACTION * threshold, logfree)
        # every disc in the first rounds (the edge width s is fitted from round 2 on),
        # then only around the last changes
        near = changed if round_index >= 2 else None
        kept, pairs = split_pairs(
            coverage, centres, radius, s, ADD_FRACTION * threshold, near, logfree
        )
        info["added"] += len(added)
        info["removed"] += removed
        info["split"] += len(pairs) // 2
        info["rounds"] = round_index + 1
        bar.update()
        if len(added) == 0 and removed == 0 and len(pairs) == 0:
            break
        changes = len(added) + removed + len(pairs) // 2
        steady = round_index >= 3 and changes > (1.0 - STEADY_FALL) * last_changes
        last_changes = changes
        # the map follows the changes: the split discs out, their pairs and the new ones in
        model.add_discs(_missing_rows(centres, kept), radius, s, logfree, -1.0)
        model.add_discs(np.vstack([pairs, added]), radius, s, logfree, 1.0)
        centres = np.vstack([kept, pairs, added])
        state = _state_key(centres)
        if state in seen:
            break  # the same discs proposed and removed again: a cycle
        seen.add(state)
        changed = np.vstack([gone, pairs, added])
        if steady:
            break  # this round's changes are in: the final refit and removal judge them
    # the rounds refitted loosely: a full, tight refit of every disc
    bar.set_postfix(discs=len(centres), stage="final refit")
    if estimate_radius:
        # a nearly coincident pair mimics a larger disc: with the radius free, the fast
        # rounds can settle on a radius too small and a pair in every post (a 128^2 movie
        # median: b 9.44 for 10 um, 52 discs for ~30 posts). Merged here, the radius is
        # refitted on single discs; the exact stage decides close pairs on its own
        centres, merged = merge_close_pairs(centres, CLOSE_PAIR_MERGE * radius)
        info["merged"] = merged
    centres, radius, s = refine(coverage, centres, radius, s, estimate_radius, None)
    centres, removed = remove_weak(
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
    profile, rules = None, exact_stage.ExactRules()
    if exact_rounds:
        bar.set_postfix(discs=len(centres), stage="post profile")
        sigma = info.get("psf_sigma") or exact_model.fit_psf_sigma(coverage, centres, radius)
        info["psf_sigma"] = sigma
        if own_profile:
            model_now = exact_model.picture_model(centres, radius, sigma, coverage.shape)
            profile = learn_profile(coverage, model_now, centres, radius, sigma, noise)
        rules, calibration = exact_stage.calibrated_rules(
            coverage, centres, radius, sigma, noise, rules, profile
        )
        info.update(calibration)
        info["profile_posts"] = 0 if profile is None else profile.n_posts
        if profile is not None:
            info["profile_halo_margin"] = profile.halo_margin
        # the exact rounds judge each change against the discs as placed: placed by the
        # exact model first, a change is credited with its own gain only
        bar.set_postfix(discs=len(centres), stage="exact refit")
        centres, info["exact_refit_move"] = exact_stage.exact_refit(
            coverage, centres, radius, sigma, profile
        )
    for _ in range(exact_rounds):
        # close pairs and buried posts decided on the exact picture model (its docstring)
        bar.set_postfix(discs=len(centres), stage="exact model")
        centres, exact = exact_stage.exact_polish(
            coverage,
            centres,
            radius,
            noise,
            rules,
            sigma=info.get("psf_sigma"),
            focus=focus,
            profile=profile,
        )
        focus = exact.pop("changed")  # the next round looks only around these changes
        for key in ("exact_split", "exact_removed", "exact_added"):
            info[key] = info.get(key, 0) + exact[key]
        info["psf_sigma"] = exact["psf_sigma"]
        bar.update()
        if len(focus) == 0:
            break
    if exact_rounds:
        # the exact rounds refit only around their changes, and one sweep leaves the discs
        # of a cluster short of their best places together: a second sweep, as the count
        # and the area read the final places (126 grid pictures: precision at 1.1 +0.0014
        # +- 0.0003, RMS with a neighbour -0.041 px)
        bar.set_postfix(discs=len(centres), stage="exact refit")
        centres, _ = exact_stage.exact_refit(coverage, centres, radius, info["psf_sigma"], profile)
    bar.update(bar.total - bar.n)
    bar.close()
    # a disc that shows less than MIN_VISIBLE_EDGE of its circle outside the others is no
    # post the picture shows (buried discs that explain a sliver of noise, at high
    # density mostly false: 16 of 32 false discs at rho pi b^2 = 1.1); the count
    # correction counts the posts hidden below that same limit
    shown = hidden_posts.visible_edge_fractions(centres, radius)
    buried = shown < hidden_posts.MIN_VISIBLE_EDGE
    info["buried_dropped"] = int(buried.sum())
    centres = centres[~buried]
    active = np.ones(len(centres), dtype=np.bool_)
    logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
    steps, weights = model.radius_steps(centres, active, radius, s, coverage, logfree)
    info["residual_rms"] = math.sqrt(model.squared_residual(coverage, logfree) / coverage.size)
    info["noise"] = noise
    sigma = info.get("psf_sigma") or exact_model.fit_psf_sigma(coverage, centres, radius)
    if estimate_radius and len(centres) >= 2:
        # b fitted: the blurred-disc model's radius reads the posts' departure from it; the
        # radius on the edges needs only the convolved fraction, the area all at the new one
        info["radius_model_px"] = radius
        _, fraction = threshold_bias(
            coverage, centres, radius, sigma, profile, edge_level(radius, sigma, profile)
        )
        radius = edge_radius(coverage, centres, radius, sigma, fraction)
    covered = covered_area(coverage, centres, radius, sigma, profile)
    level = covered.level
    info["edge_level"] = level
    info["edge_level_model"] = covered.model_level
    info["edge_level_pixels"] = covered.level_pixels
    info["covered_blur_bias"] = covered.bias
    info["covered_noise_bias"] = covered.noise_bias
    info["convolved_fraction"] = covered.convolved_fraction
    info["convolved_fraction_unfreed"] = covered.unfreed_fraction
    info["covered_blur_excess"] = covered.blur_excess
    return {
        "centres": centres,
        "edge_level": level,
        "radius": radius,
        "s": s,
        "radius_steps": steps,
        "radius_weights": weights,
        "info": info,
    }


def merge_close_pairs(centres: np.ndarray, distance: float) -> tuple[np.ndarray, int]:
    """Replace every pair of discs closer than ``distance`` by its midpoint (closest pairs
    first, each disc merged once per call); returns the discs and the number merged."""
    from scipy.spatial import cKDTree

    if len(centres) < 2:
        return centres, 0
    pairs = cKDTree(centres).query_pairs(distance, output_type="ndarray")
    if len(pairs) == 0:
        return centres, 0
    gaps = np.hypot(*(centres[pairs[:, 0]] - centres[pairs[:, 1]]).T)
    used = np.zeros(len(centres), bool)
    merged = []
    for a, b in pairs[np.argsort(gaps)]:
        if not used[a] and not used[b]:
            used[[a, b]] = True
            merged.append(0.5 * (centres[a] + centres[b]))
    return np.vstack([centres[~used], np.array(merged)]), len(merged)


def _state_key(centres: np.ndarray) -> bytes:
    """The set of disc positions to 0.1 px, to recognise a round that repeats an earlier one."""
    rounded = np.round(np.asarray(centres) * 10.0).astype(np.int64)
    return rounded[np.lexsort(rounded.T[::-1])].tobytes()


def _missing_rows(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Rows of ``before`` absent from ``after`` (the removed discs)."""
    if len(before) == len(after):
        return np.zeros((0, 2))
    # a row as one complex number: equal rows are equal numbers (np.isin sorts, no Python set)
    before = np.asarray(before, dtype=np.float64).reshape(-1, 2)
    after = np.asarray(after, dtype=np.float64).reshape(-1, 2)
    kept = np.isin(before[:, 0] + 1j * before[:, 1], after[:, 0] + 1j * after[:, 1])
    return before[~kept].reshape(-1, 2)

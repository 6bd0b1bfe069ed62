"""The exact stage: splits into close pairs, new discs and removals decided on the misfit of
the exact picture model (:mod:`~rollers.lattice.segmentation.exact_model`), with local refits."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np
from rollers.lattice.segmentation.exact_model import (
    DEEP_INTERIOR,
    Crop,
    _c,
    fit_psf_sigma,
    gaussian_kernel,
    picture_model,
    removal_screens,
)
from rollers.lattice.segmentation.fast_fit import gain_convolution
from rollers.lattice.segmentation.flatten import gaussian_blur
from rollers.lattice.segmentation.hidden import visible_edge_fractions
from rollers.lattice.segmentation.profile import Profile, delta_map
from rollers.lattice.segmentation.seeds import sparse_peak_local_max
from scipy.spatial import cKDTree

# a pair whose discs end closer than MIN_PAIR_SEPARATION R is void. The pairs 0.05-0.1 R
# apart missed on calibration pictures at rho pi b^2 = 0.45 gain 40-230 noise variances and
# are real (0.03 R let a false pair through on a post cut by the picture's border). With R
# fitted the limit was 0.1 (a coincident pair mimicked a larger radius); since the radius
# is refitted on the exact model first, 0.05 gives the same posts there too
MIN_PAIR_SEPARATION = 0.05
FAR_PARTNER_SEPARATION = 0.5  # a far-partner pair must end this far apart (times R)
FAR_PARTNER_ITERATIONS = 10  # Gauss-Newton steps from the far start (5 from the others)
SCREEN_VISIBLE_EDGE = 0.25  # removals are judged on discs showing less of their edge
EXACT_REFIT_ITERATIONS = 3  # Gauss-Newton steps per disc in each exact_refit sweep


@dataclass(frozen=True)
class ExactRules:
    """When the exact stage changes the discs: screens in z-scores, thresholds in noise
    variances, distances in units of the radius ``R``.

    A disc is tried as a pair where its residual holds structure (z-score of
    :func:`residual_structure` above ``try_z``; three directions above ``all_axes_z``), a
    pair (or a new disc, proposed where it would gain ``add_chi2``) is kept when it lowers
    the squared misfit by ``split_chi2``, a disc is removed when it explains less than
    ``keep_chi2``. The last split trial of a disc with strong structure is a partner
    ``far_partner_step`` R away (0: never). Split and keep at 20 (were 30), chosen on
    calibration pictures the tests do not use (seeds 1045-1047 at rho pi b^2 = 0.45,
    1110-1111 at 1.1): 7 more posts of 5933 at 0.45, +0.25 points of recall at 1.1,
    precision -0.05 / -0.3 points; 15 found no more posts and cost precision (0.992 at
    0.45). The z-screen ranks the discs that hide a findable post in the top 19% of the
    picture (the plain squared residual within R + 2: top 58%); 1.5 / 2 found one more post
    at 0.45 for +35% time at 1.1; every disc with three directions, 2 more for +100%.
    """

    try_z: float = 2.0
    all_axes_z: float = 3.0
    split_chi2: float = 20.0
    keep_chi2: float = 20.0
    add_chi2: float = 4.0
    min_pair_separation: float = MIN_PAIR_SEPARATION
    far_partner_step: float = 0.7


def exact_polish(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    noise: float,
    rules: ExactRules = ExactRules(),
    *,
    sigma: float | None = None,
    focus: np.ndarray | None = None,
    profile: Profile | None = None,
) -> tuple[np.ndarray, dict]:
    """Splits, additions and removals decided on the exact model's misfit, with local refits.

    A disc whose neighbourhood's residual holds structure above the noise (the z-score of
    :func:`residual_structure` above ``rules.try_z``) is tried as a close pair (refit with
    its neighbours within ``2 R``) along the major axis of its positive residual, and along
    two more directions when the z-score is above ``rules.all_axes_z`` (the axis nearly always
    wins: the others cost time where the residual is weak); the best pair is kept when it
    lowers the misfit by more than ``rules.split_chi2`` variances and its discs stay
    ``rules.min_pair_separation`` R apart (a disc whose three directions all fail, or whose
    winning pair ends closer than ``FAR_PARTNER_SEPARATION`` R, is also tried with a
    partner ``rules.far_partner_step`` R away, 0: never). Then new discs are tried
    at the peaks of the exact model's gain map above ``rules.add_chi2`` variances
    (:func:`_try_additions`), kept on the same ``split_chi2`` rule. Then every disc whose
    removal (neighbours refitted) costs less than ``rules.keep_chi2`` is removed. ``sigma``
    (the PSF) is fitted when None. ``focus`` (positions, e.g. the changes of an earlier round)
    limits both to the discs within ``3 R`` of them; None tries every disc.
    ``info["changed"]`` holds the positions of this round's changes.
    """
    centres = _c(centres).copy()
    variance = max(noise, 1e-6) ** 2
    sigma = fit_psf_sigma(coverage, centres, radius) if sigma is None else sigma
    info = {"psf_sigma": sigma, "exact_split": 0, "exact_removed": 0, "exact_added": 0}
    _, residual = _edge_residual(coverage, centres, radius, sigma, profile)
    structure = residual_structure(residual, centres, radius, variance)
    tree = cKDTree(centres)
    near_focus = _near(centres, focus, 3.0 * radius)
    order = np.flatnonzero((structure > rules.try_z) & near_focus)
    order = order[np.argsort(-structure[order])]
    touched = np.zeros(len(centres), bool)
    new_rows: list[np.ndarray] = []
    for k in order:
        neighbours = [j for j in tree.query_ball_point(centres[k], 2.0 * radius) if j != k]
        if touched[[k, *neighbours]].any():
            continue
        n_axes = 3 if structure[k] > rules.all_axes_z else 1
        accept = rules.split_chi2 * variance
        keep = rules.keep_chi2 * variance
        result = _try_split(
            coverage,
            centres,
            tree,
            k,
            neighbours,
            radius,
            sigma,
            accept,
            n_axes,
            rules,
            profile,
            keep,
        )
        if result is None or result[0] < accept:
            continue
        _, pair, refitted = result
        centres[neighbours] = refitted
        centres[k] = pair[0]
        new_rows.append(pair[1])
        touched[[k, *neighbours]] = True
        info["exact_split"] += 1
    if new_rows:
        centres = np.vstack([centres, np.array(new_rows)])
        touched = np.concatenate([touched, np.ones(len(new_rows), bool)])
    n_before = len(centres)
    centres, added = _try_additions(
        coverage, centres, touched, radius, sigma, variance, rules, focus, profile
    )
    info["exact_added"] = len(added)
    if added:
        centres = np.vstack([centres, np.array(added)])
    new_rows += added
    changed = [centres[:n_before][touched], np.array(added).reshape(-1, 2)]
    judged = np.concatenate([near_focus, np.ones(len(new_rows), bool)])
    fresh = np.concatenate([touched, np.ones(len(added), bool)])
    kept, removed = _remove_weak_exact(
        coverage, centres, radius, sigma, rules.keep_chi2 * variance, judged, profile, fresh
    )
    changed.append(centres[~kept])
    info["exact_removed"] = int(removed)
    info["changed"] = np.vstack(changed).reshape(-1, 2)
    return centres[kept], info


def exact_refit(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    profile: Profile | None = None,
    iterations: int = EXACT_REFIT_ITERATIONS,
) -> tuple[np.ndarray, float]:
    """Every disc moved to its best place on the exact picture model, one at a time.

    One Gauss-Seidel sweep: each disc in turn is refitted (``iterations`` damped
    Gauss-Newton steps of :meth:`~.exact_model.Crop.refit`) with every other disc held
    where it now is. The fast rounds place the discs on their own model (each disc blurred
    before the union), which misplaces overlapping ones; the exact rounds judge a removal
    or a far pair against the discs as placed, so that, placed by the fast model, a change
    was also credited with what merely moving its neighbours gains (on four grid pictures at
    rho pi b^2 = 1.1 the neighbours' refit gained up to 29,000 noise variances around the
    false discs left). Placed by this sweep first, a change is credited with its own gain;
    a second sweep after the exact rounds takes the clusters nearer their best places
    together. On the robustness grid's 70 pictures and 56 more
    (``scripts/segment_seed_sweep.py``), against neither: precision +0.0030 +- 0.0005 at
    rho pi b^2 = 0.75 and +0.0037 +- 0.0007 at 1.1, the RMS of posts with a neighbour
    -0.06 / -0.08 px, recall unchanged (the first sweep alone: +0.0025, +0.0024, -0.04 px).
    Returns the centres and the largest move (px).
    """
    centres = _c(centres).copy()
    tree = cKDTree(centres)
    largest = 0.0
    for k in range(len(centres)):
        crop = Crop(coverage, centres, tree, centres[k : k + 1], radius, sigma, profile)
        local = crop.centres.copy()
        slot = np.flatnonzero(crop.members == k)
        crop.refit(local, slot, iterations)
        largest = max(largest, float(np.abs(local[slot[0]] - centres[k]).max()))
        centres[k] = local[slot[0]]
    return centres, largest


def _try_additions(coverage, centres, touched, radius, sigma, variance, rules, focus, profile=None):
    """New discs where the exact model's residual asks for one: the peaks (above
    ``rules.add_chi2`` variances) of the least-squares gain of one more disc with the others
    held, each kept when, refitted with its neighbours within ``2 R``, it lowers the misfit
    by more than ``rules.split_chi2`` variances. ``touched`` (updated) marks the discs that
    moved this round; a proposal beside one waits for the next round."""
    if not math.isfinite(rules.add_chi2) or len(centres) == 0:
        return centres, []
    model = picture_model(centres, radius, sigma, coverage.shape, profile=profile)
    gain = _addition_gain(coverage, model, radius, sigma, profile)
    peaks = sparse_peak_local_max(gain, max(1, int(radius / 4)), rules.add_chi2 * variance)
    if len(peaks) == 0:
        return centres, []
    peaks = peaks[np.argsort(-gain[tuple(peaks.T)])][:, ::-1].astype(np.float64)
    peaks = peaks[_near(peaks, focus, 3.0 * radius)]
    tree = cKDTree(centres)
    added: list[np.ndarray] = []
    for q in peaks:
        if added and np.min(np.hypot(*(np.array(added) - q).T)) < 2.0 * radius:
            continue
        neighbours = tree.query_ball_point(q, 2.0 * radius)
        if touched[neighbours].any():
            continue
        crop = Crop(coverage, centres, tree, q[None], radius, sigma, profile)
        local = crop.centres.copy()
        before = crop.misfit(local)
        slots = [int(np.flatnonzero(crop.members == j)[0]) for j in neighbours]
        trial = np.vstack([local, q])
        movable = np.array([*slots, len(local)], dtype=np.int64)
        after = crop.refit(trial, movable)
        # a new disc that ends on an old one is a split's business (and its rules)
        apart = np.hypot(*(trial[:-1] - trial[-1]).T).min() >= rules.min_pair_separation * radius
        if apart and before - after > rules.split_chi2 * variance:
            centres[neighbours] = trial[slots]
            touched[neighbours] = True
            added.append(trial[-1].copy())
    return centres, added


def _addition_gain(coverage, model, radius, sigma, profile=None) -> np.ndarray:
    """Squared-misfit drop of one more disc at each pixel, the others held: a disc ``K``
    (the exact model of one disc) changes the model by about ``(1 - M) K``, so the gain is
    ``2 K * [r (1 - M)] - K^2 * (1 - M)^2`` (``*``: convolution, ``K`` symmetric)."""
    kernel = _addition_kernel(radius, sigma, profile)
    free = 1.0 - model
    return gain_convolution((coverage - model) * free, free * free, kernel)


def _addition_gain_window(coverage, model, radius, sigma, profile, rows, cols) -> np.ndarray:
    """:func:`_addition_gain` on the rows ``rows[0]..rows[1] - 1`` and columns
    ``cols[0]..cols[1] - 1`` only (the same values but for the FFT's rounding): the
    calibration asks for the gain near a few dozen posts, not over the whole picture."""
    kernel = _addition_kernel(radius, sigma, profile)
    half = kernel.shape[0] // 2
    height, width = coverage.shape
    a0, a1, b0, b1 = rows[0] - half, rows[1] + half, cols[0] - half, cols[1] + half
    i0, i1, j0, j1 = max(a0, 0), min(a1, height), max(b0, 0), min(b1, width)
    free = 1.0 - model[i0:i1, j0:j1]
    first, second = np.zeros((2, a1 - a0, b1 - b0))  # zero beyond the picture, as the FFT's
    first[i0 - a0 : i1 - a0, j0 - b0 : j1 - b0] = (
        coverage[i0:i1, j0:j1] - model[i0:i1, j0:j1]
    ) * free
    second[i0 - a0 : i1 - a0, j0 - b0 : j1 - b0] = free * free
    return gain_convolution(first, second, kernel)[half:-half, half:-half]


def _addition_kernel(radius, sigma, profile=None) -> np.ndarray:
    """The exact model of one disc at the centre of a square reaching its blur and halo."""
    half = math.ceil(radius + 4.0 * sigma + 1.0)
    if profile is not None:
        half = max(half, math.ceil(profile.reach))
    one = np.zeros((1, 2))
    return picture_model(one, radius, sigma, (2 * half + 1,) * 2, (-half, -half), profile)


def _edge_residual(coverage, centres, radius, sigma, profile):
    """The picture model and its residual outside the union's deep interior (zero there:
    it does not vote, see :class:`Crop`)."""
    plain = picture_model(centres, radius, sigma, coverage.shape)
    model = plain
    if profile is not None:  # picture_model(..., profile=profile), without a second A
        delta = delta_map(_c(centres), profile.values, profile.step, *coverage.shape, 0.0, 0.0)
        model = plain + delta[0]
    return model, np.where(plain < DEEP_INTERIOR, coverage - model, 0.0)


def _near(centres: np.ndarray, focus: np.ndarray | None, reach: float) -> np.ndarray:
    """True for the centres within ``reach`` of any focus point (all when None)."""
    if focus is None:
        return np.ones(len(centres), bool)
    if len(focus) == 0:
        return np.zeros(len(centres), bool)
    return cKDTree(focus).query(centres, distance_upper_bound=reach)[0] < np.inf


def _try_split(
    coverage,
    centres,
    tree,
    k,
    neighbours,
    radius,
    sigma,
    accept,
    n_axes,
    rules,
    profile=None,
    keep=-math.inf,
):
    """The best pair that disc ``k`` can become (misfit drop, the pair, its neighbours
    refitted), or None: split symmetrically by 0.25 R along the residual's axis (and two
    more directions when ``n_axes`` is 3), stopping at the first that gains ``accept``;
    when all three fail, or when the first that gains ends closer than
    ``FAR_PARTNER_SEPARATION`` R, a partner ``rules.far_partner_step`` R away toward the
    positive residual is tried too (0: not tried), kept only if the pair ends
    ``FAR_PARTNER_SEPARATION`` R apart and its drop (against the discs as placed) beats the
    best close pair's (closer pairs are the symmetric trials' business). A pair that ends
    that far apart counts only when the removals would keep its new disc: its removal, the
    movable discs refitted, costs at least ``keep`` (the removals' threshold; -inf: not
    asked).

    A pair that ends closer than ``FAR_PARTNER_SEPARATION`` R is a deformation of the one
    disc: its drop is measured against that disc refitted with the same neighbours
    (``_refitted_null``), else the refit's own gain is credited to the second disc. A pair
    farther apart is a post added beside it, measured against the discs as placed (as a new
    disc of :func:`_try_additions` is; the removals then judge it)."""
    focus = centres[[k, *neighbours]]
    crop = Crop(coverage, centres, tree, focus, radius, sigma, profile)
    local = crop.centres.copy()
    index_k = int(np.flatnonzero(crop.members == k)[0])
    movable_ids = [index_k] + [int(np.flatnonzero(crop.members == j)[0]) for j in neighbours]
    movable = np.array([*movable_ids, len(local)])
    # a close pair's alternative is the single disc with the same freedom (its neighbours
    # refitted too): the drop is what the second disc explains, not what the exact model's
    # refit of discs placed by the fast model gains anyway (90th percentile on erf-wide
    # rho pi b^2 = 0.75: 165 noise variances against the disc as placed, 5.5 against it
    # refitted; the near-coincident false pairs of pictures at rho pi b^2 >= 0.75)
    as_placed = crop.misfit(local)
    before = _refitted_null(crop, local, np.array(movable_ids))
    weights, dx, dy = _positive_residual(crop, local, local[index_k], radius)
    best = None

    def consider(
        trial: np.ndarray,
        separation: float = rules.min_pair_separation,
        iterations: int = 5,
    ):
        nonlocal best
        cost = crop.refit(trial, movable, iterations)
        if np.hypot(*(trial[index_k] - trial[-1])) < separation * radius:
            return -math.inf
        # a far pair judged against the refitted disc too lost one findable post of 482
        # at rho pi b^2 = 0.45 (fluorescence-rim-halo-dome: two posts 1 b apart under
        # their neighbours, one disc found half-way, 7 variances to split)
        close = np.hypot(*(trial[index_k] - trial[-1])) < FAR_PARTNER_SEPARATION * radius
        if not close and not _removals_keep(crop, trial, movable, cost, keep):
            # judged against the discs as placed, a far pair may gain only what the refit
            # of its neighbours gains; kept, the removals drop its new disc and the pair
            # has only held its neighbours from a better split for the round
            # (two-blur-rim rho pi b^2 = 0.75: 26.8 variances against the discs as placed,
            # -4.3 against the disc refitted, the new disc then removed)
            return -math.inf
        drop = (before if close else as_placed) - cost
        if best is None or drop > best[0]:
            best = (drop, np.array([trial[index_k], trial[-1]]), trial[movable_ids[1:]])
        return drop

    for angle in _split_angles(weights, dx, dy)[:n_axes]:
        step = 0.25 * radius * np.array([math.cos(angle), math.sin(angle)])
        trial = np.vstack([local, local[index_k] + step])
        trial[index_k] -= step
        if consider(trial) > accept:
            if np.hypot(*(best[1][0] - best[1][1])) >= FAR_PARTNER_SEPARATION * radius:
                return best  # the residual's own axis (tried first) nearly always wins
            # a close pair that gains enough may be the half-way answer of a post farther
            # off (at rho pi b^2 = 1.1 false pairs 0.14-0.2 b apart, the post 0.55-0.65 b
            # away missed): the far partner is tried too, the better pair kept
            break
    close_win = best is not None and best[0] > accept
    towards = np.array([(weights * dx).sum(), (weights * dy).sum()])
    if (n_axes == 3 or close_win) and rules.far_partner_step > 0 and np.hypot(*towards) > 0:
        # a post that the disc half covers, 0.5-0.7 b from it: the symmetric start does
        # not reach it (calibration pictures: 2 more posts of 5933 at 0.45; at 1.1 the
        # same recall and +0.2 points of precision)
        far = rules.far_partner_step * radius * towards / np.hypot(*towards)
        consider(
            np.vstack([local, local[index_k] + far]), FAR_PARTNER_SEPARATION, FAR_PARTNER_ITERATIONS
        )
    return best


def _removals_keep(crop, trial: np.ndarray, movable: np.ndarray, cost: float, keep: float):
    """Whether :func:`_remove_weak_exact`'s rule keeps the last disc of ``trial`` (the crop's
    discs refitted, misfit ``cost``): removed, the other ``movable`` rows refitted, the misfit
    rises by at least ``keep``."""
    if not math.isfinite(keep):
        return True
    rest = trial[:-1].copy()
    return crop.refit(rest, movable[:-1]) - cost >= keep


def _refitted_null(crop, local: np.ndarray, movable: np.ndarray) -> float:
    """The misfit of ``local`` (the crop's discs) with the ``movable`` rows refitted (in
    place): the alternative a change is judged against, given the same freedom."""
    return crop.refit(local, movable) if len(movable) else crop.misfit(local)


def _positive_residual(crop, centres, centre, radius):
    """The squared positive residual within ``R + 3`` of ``centre`` (the crop's discs at
    ``centres``) and the offsets of its pixels from it."""
    model = picture_model(
        centres, radius, crop.sigma, crop.data.shape, (crop.j0, crop.i0), crop.profile
    )
    positive = np.clip(crop.data - model, 0.0, None) ** 2
    rows, cols = np.mgrid[crop.i0 : crop.i1 + 1, crop.j0 : crop.j1 + 1]
    dx, dy = cols - centre[0], rows - centre[1]
    # crop.inner: not the pixels beyond the picture's border
    return positive * (np.hypot(dx, dy) < radius + 3.0) * crop.inner, dx, dy


def _split_angles(weights, dx, dy) -> np.ndarray:
    """The major axis of the weights (the squared positive residual), then two more."""
    xy = (weights * dx * dy).sum()
    angle = 0.5 * math.atan2(2.0 * xy, (weights * (dx * dx - dy * dy)).sum())
    return angle + np.arange(3) * math.pi / 3


def _remove_weak_exact(
    coverage, centres, radius, sigma, threshold, judged, profile=None, fresh=None
):
    """Which discs to keep: remove, weakest first, the ``judged`` discs whose removal
    (neighbours refitted) costs less than ``threshold``. Returns (keep mask, removed).
    ``fresh``: the discs this round placed or moved, judged whatever edge they show."""
    removed = 0
    alive = np.ones(len(centres), bool)
    # screen: the removal cost with the neighbours fixed; the discs below the threshold are
    # then judged with their neighbours refitted (which can only lower the cost further)
    screen = np.full(len(centres), np.inf)
    tree = cKDTree(centres)
    # a disc that shows a quarter of its edge costs hundreds of noise variances to remove
    # at any usable SNR (each exposed edge pixel ~0.25 coverage^2): not screened further
    # (a disc beside another shares its edge: always judged)
    visible = visible_edge_fractions(centres, radius, n_angles=256)
    close = tree.query(centres, k=2)[0][:, 1] < 0.5 * radius if len(centres) > 1 else visible < 0
    # a disc this round placed or moved is judged too: a far pair is kept on its drop
    # against the discs as placed (refit gain included), and its second disc may show a
    # third of its edge yet explain only the post's mismatch (domed posts at rho pi b^2 =
    # 0.45: two such discs 0.6-0.8 b off a post once close pairs met the refitted null)
    fresh = np.zeros(len(centres), bool) if fresh is None else fresh
    screened = np.flatnonzero(judged & ((visible < SCREEN_VISIBLE_EDGE) | close | fresh))
    screen[screened] = removal_screens(coverage, centres, tree, screened, radius, sigma, profile)
    for k in np.argsort(screen):
        if screen[k] >= threshold:
            break
        crop = Crop(coverage, centres, tree, centres[k : k + 1], radius, sigma, profile, alive)
        local = centres[crop.members].copy()
        position = np.flatnonzero(crop.members == k)
        if len(position) == 0:
            continue
        # against the discs as they stand (not refitted, unlike the null of a close pair):
        # refitted too, fair to the disc, the removals kept 5 more false discs at
        # rho pi b^2 = 1.1 (grid's gaussian-blur, every change against a refitted null:
        # precision 0.9872, was 0.9921), mostly discs between posts, half-way to a post
        # missed
        before = crop.misfit(local)
        rest = np.delete(local, position[0], axis=0)
        near = np.flatnonzero(np.hypot(*(rest - centres[k]).T) < 2.0 * radius)
        after = crop.refit(rest, near) if len(near) else crop.misfit(rest)
        if after - before < threshold:
            alive[k] = False
            removed += 1
    return alive, removed


def residual_structure(
    residual: np.ndarray, centres: np.ndarray, radius: float, variance: float, width: float = 1.0
) -> np.ndarray:
    """How much structure the residual holds around each disc, as a z-score against noise.

    The residual smoothed over ``width`` px keeps a buried post's crescent and averages the
    pixel noise down (the plain squared residual within ``R + 2``, ~360 px, scatters by
    ~27 noise variances and hid 20-variance posts). Its power above the smoothed noise's
    (``variance * sum(g^2)``) within ``R + 2`` of each centre is divided by the spread of
    that sum for pure noise, ``v_s sqrt(4 pi w^2 A)`` (Gaussian smoothing: correlation
    area ``4 pi w^2`` over a disc of area ``A``): about 0 +- 1 where the model explains the
    picture.
    """
    smoothed = gaussian_blur(residual, width, mode="nearest")
    kernel = gaussian_kernel(width)
    smoothed_variance = variance * float(kernel @ kernel) ** 2
    reach = radius + 2.0
    spread = smoothed_variance * math.sqrt(4.0 * math.pi * width**2 * math.pi * reach**2)
    return _disc_sums(smoothed**2 - smoothed_variance, centres, reach) / spread


def _disc_sums(values: np.ndarray, centres: np.ndarray, reach: float) -> np.ndarray:
    """Sum of ``values`` within ``reach`` of each centre's nearest pixel (zero beyond the
    picture), summed directly at the centres: an FFT convolution of the whole picture did
    the same for every pixel (1.2 s per call at 2048^2, for a few thousand centres)."""
    rows = np.clip(np.round(centres[:, 1]).astype(np.int64), 0, values.shape[0] - 1)
    cols = np.clip(np.round(centres[:, 0]).astype(np.int64), 0, values.shape[1] - 1)
    half = math.ceil(reach)
    offsets = np.arange(-half, half + 1)
    di, dj = np.nonzero(np.hypot(*np.meshgrid(offsets, offsets, indexing="ij")) <= reach)
    return _sum_at(np.ascontiguousarray(values, dtype=np.float64), rows, cols, di - half, dj - half)


@numba.njit(cache=True)
def _sum_at(values, rows, cols, di, dj):  # pragma: no cover - numba
    """Per centre ``(rows[k], cols[k])``: the sum of ``values`` at the offsets ``(di, dj)``
    that fall inside the picture."""
    height, width = values.shape
    out = np.zeros(rows.shape[0])
    for k in range(rows.shape[0]):
        total = 0.0
        for t in range(di.shape[0]):
            i, j = rows[k] + di[t], cols[k] + dj[t]
            if 0 <= i < height and 0 <= j < width:
                total += values[i, j]
        out[k] = total
    return out


def single_post_gains(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    variance: float,
    rules: ExactRules,
    max_posts: int = 32,
    profile: Profile | None = None,
) -> dict[str, np.ndarray]:
    """What the picture's own single posts gain from a false second disc, in variances.

    The exact model is a sharp disc blurred by a Gaussian; a real post is not (its edge,
    its halo, its interior). On the posts that stand alone (no other disc within
    ``2 R + 6`` px, clear of the border), every gain a second disc shows is the mismatch
    of one post with the model, not a post. Returns, per such post (at most ``max_posts``,
    spread over the picture): ``split`` the best misfit drop of a split (the trials of
    :func:`_try_split`, three directions and the far partner), ``add`` the drop of the
    best new disc within ``2 R`` (the peak of the gain map, refitted with the post), and
    ``z`` the residual-structure score of :func:`residual_structure`.
    """
    height, width = coverage.shape
    tree = cKDTree(centres)
    if len(centres) < 2:
        return {"split": np.zeros(0), "add": np.zeros(0), "z": np.zeros(0)}
    nearest = tree.query(centres, k=2)[0][:, 1]
    margin = radius + 4.0 * sigma + 6.0
    x, y = centres[:, 0], centres[:, 1]
    alone = (
        (nearest > 2.0 * radius + 6.0)
        & (x > margin)
        & (x < width - 1 - margin)
        & (y > margin)
        & (y < height - 1 - margin)
    )
    chosen = np.flatnonzero(alone)
    if len(chosen) > max_posts:
        chosen = chosen[np.linspace(0, len(chosen) - 1, max_posts).round().astype(int)]
    model, residual = _edge_residual(coverage, centres, radius, sigma, profile)
    z = residual_structure(residual, centres[chosen], radius, variance)
    split_gains, add_gains = [], []
    every = ExactRules(**{**rules.__dict__, "far_partner_step": rules.far_partner_step})
    for k in chosen:
        best = _try_split(
            coverage, centres, tree, k, [], radius, sigma, math.inf, 3, every, profile
        )
        split_gains.append(0.0 if best is None else max(best[0], 0.0) / variance)
        add_gains.append(
            _best_nearby_addition(coverage, centres, tree, k, model, radius, sigma, profile)
        )
    return {
        "split": np.array(split_gains),
        "add": np.array(add_gains) / variance,
        "z": np.asarray(z),
    }


def _best_nearby_addition(coverage, centres, tree, k, model, radius, sigma, profile) -> float:
    """Misfit drop of one more disc at the gain map's peak within ``2 R`` of disc ``k``
    (the disc and the new one refitted; ``model``: the picture model of ``centres``)."""
    height, width = coverage.shape
    cx, cy = centres[k]
    reach = int(2.0 * radius)
    i0, i1 = max(0, int(cy) - reach), min(height, int(cy) + reach + 1)
    j0, j1 = max(0, int(cx) - reach), min(width, int(cx) + reach + 1)
    window = _addition_gain_window(coverage, model, radius, sigma, profile, (i0, i1), (j0, j1))
    i, j = np.unravel_index(int(np.argmax(window)), window.shape)
    q = np.array([j0 + j, i0 + i], dtype=np.float64)
    crop = Crop(coverage, centres, tree, np.vstack([centres[k], q]), radius, sigma, profile)
    local = crop.centres.copy()
    before = crop.misfit(local)
    slot = int(np.flatnonzero(crop.members == k)[0])
    trial = np.vstack([local, q])
    after = crop.refit(trial, np.array([slot, len(local)], dtype=np.int64))
    return max(before - after, 0.0)


FALSE_GAIN_QUANTILE = 90  # percentile of the single posts' false gains that sets the rules
FALSE_GAIN_MARGIN = 1.5  # the rules stay this far above it
# fewer single posts than this: the rules stay as given (a few "single" posts may be close
# pairs, whose gains are real; the 90th percentile of 20 or more is robust to that)
MIN_SINGLE_POSTS = 20


PAIR_MARGIN = 3.0  # a true pair must be able to gain this many times the split threshold
PAIR_SEPARATIONS = (0.05, 0.065, 0.08, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3)  # times R


def resolvable_pair_separation(
    radius: float, sigma: float, variance: float, needed: float, profile: Profile | None = None
) -> float:
    """The closest pair (times ``R``) that this picture can tell from one post.

    A noise-free pair at separation ``d`` (the picture model of two discs, isolated) is
    fitted with one disc; the misfit left, in noise variances, is the most a true pair at
    ``d`` can gain from being split (a pair in a cluster shows less edge, and gains
    less). The smallest ``d`` of ``PAIR_SEPARATIONS`` where it reaches ``needed`` is
    returned (the largest when none does). Below it a "pair" is as likely the picture's
    departure from the model as two posts: on a roller movie's median at SNR ~11 the false
    pairs kept sat 0.07-0.18 R apart.
    """
    half = math.ceil(2.0 * radius + 4.0 * sigma + 8.0)
    shape = (2 * half + 1, 2 * half + 1)
    origin = np.array([[half + 0.3, half + 0.1]])
    for d in PAIR_SEPARATIONS:
        shift = np.array([0.5 * d * radius, 0.0])
        pair = np.vstack([origin - shift, origin + shift])
        picture = picture_model(pair, radius, sigma, shape, profile=profile)
        one = origin.copy()
        crop = Crop(picture, one, cKDTree(one), one, radius, sigma, profile)
        left = crop.refit(crop.centres.copy(), np.array([0], dtype=np.int64), iterations=8)
        if left / variance >= needed:
            return d
    return PAIR_SEPARATIONS[-1]


def calibrated_rules(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    sigma: float,
    noise: float,
    rules: ExactRules = ExactRules(),
    profile: Profile | None = None,
) -> tuple[ExactRules, dict]:
    """The exact stage's rules raised to what this picture's single posts gain falsely.

    A second disc is kept only when it explains the picture better than a single post of
    this picture, drawn by the model, fails to: the split and addition thresholds (and the
    keep threshold, which must not remove what they keep) become at least
    ``FALSE_GAIN_MARGIN`` times the ``FALSE_GAIN_QUANTILE``-th percentile of the false gains
    of :func:`single_post_gains`, and the structure screen at least that percentile of
    their z-scores. On a picture the model draws well they stay as given.
    """
    variance = max(noise, 1e-6) ** 2
    separation = resolvable_pair_separation(
        radius, sigma, variance, PAIR_MARGIN * rules.split_chi2, profile
    )
    rules = replace(rules, min_pair_separation=max(rules.min_pair_separation, separation))
    gains = single_post_gains(coverage, centres, radius, sigma, variance, rules, profile=profile)
    info = {
        "single_posts": len(gains["split"]),
        "min_pair_separation": rules.min_pair_separation,
    }
    if len(gains["split"]) < MIN_SINGLE_POSTS:
        return rules, info
    false = np.concatenate([gains["split"], gains["add"]])
    level = FALSE_GAIN_MARGIN * float(np.percentile(false, FALSE_GAIN_QUANTILE))
    z_level = float(np.percentile(gains["z"], FALSE_GAIN_QUANTILE))
    scaled = ExactRules(
        try_z=max(rules.try_z, z_level),
        all_axes_z=max(rules.all_axes_z, z_level + 1.0),
        split_chi2=max(rules.split_chi2, level),
        keep_chi2=max(rules.keep_chi2, level),
        add_chi2=rules.add_chi2,
        min_pair_separation=rules.min_pair_separation,
        far_partner_step=rules.far_partner_step,
    )
    info.update(
        {
            "single_post_false_gain": float(np.percentile(false, FALSE_GAIN_QUANTILE)),
            "single_post_z": z_level,
            "split_chi2": scaled.split_chi2,
            "try_z": scaled.try_z,
        }
    )
    return scaled, info

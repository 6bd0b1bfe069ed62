"""The fast model's rounds: least-squares refinement of the disc union of
:mod:`~rollers.lattice.segmentation.fast_kernels`, removals, additions and splits."""

from __future__ import annotations

import math

import numpy as np
from rollers.lattice.segmentation import fast_kernels as model
from rollers.lattice.segmentation.seeds import hough_seeds, sparse_peak_local_max
from scipy import fft

ADD_FRACTION = 0.5  # proposal threshold of a new disc, relative to the keep threshold
SPLIT_AXES = 1  # directions tried when splitting a disc (4 gained no recall on the grid)


RESIDUAL_VOTES = 0.08  # residual Hough: a proposal needs 8% of a full circle's votes


def refine(
    coverage,
    centres,
    radius,
    s,
    estimate_radius,
    changed=None,
    sweeps=15,
    tol=2e-2,
    fit_globals=True,
    logfree=None,
    return_map=False,
):
    """Least-squares refinement: centres by Gauss-Seidel sweeps, then ``R`` and ``s``.

    ``changed`` (positions of added or removed discs) limits the first sweep to the discs
    near them; None sweeps all. ``fit_globals=False`` keeps ``R`` and ``s`` (one pass).
    ``logfree``: the ``L`` map of ``centres`` at ``radius`` and ``s`` when the caller has
    it (see :func:`free_map`; updated in place). ``return_map``: also return the ``L`` map
    of the refined discs, ``(centres, radius, s, logfree)``.
    """
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2).copy()
    active = np.ones(len(centres), dtype=np.bool_)
    if len(centres) == 0:
        if return_map:
            return centres, radius, s, free_map(coverage, centres, radius, s)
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
        if logfree is None:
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
        new_radius, new_s, accepted = _global_step(
            coverage, centres, active, radius, s, logfree, estimate_radius
        )
        # a change of R or s far below the centre tolerance moves no centre by more than it
        global_tol = min(2e-3 * tol / 2e-2, 1e-2)
        converged = abs(new_radius - radius) < global_tol and abs(new_s - s) < global_tol
        if abs(new_radius - radius) > 0.02 or abs(new_s - s) > 0.02:
            start = np.ones(len(centres), dtype=bool)  # a new R or s moves every disc
        radius, s = new_radius, new_s
        if accepted is not None:
            logfree = accepted  # the map of the new R and s (None: R, s and map unchanged)
        if converged:
            break
    if return_map:
        if logfree is None:
            logfree = model.log_free_map(centres, active, radius, s, *coverage.shape)
        return centres, radius, s, logfree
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
    """Damped Gauss-Newton step of (R, s), or of s alone when R is given; cost checked.

    Returns the new ``(R, s)`` and their ``L`` map (None when the step was refused)."""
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
            return trial_radius, trial_s, trial
        step = 0.5 * step
    return radius, s, None


def remove_weak(
    coverage, centres, radius, s, threshold, logfree=None, return_map=False
) -> tuple[np.ndarray, int] | tuple[np.ndarray, int, np.ndarray]:
    """Drop discs that explain less than ``threshold`` of squared residual (weakest first).

    ``logfree``: the ``L`` map of ``centres`` when the caller has it (updated in place);
    ``return_map``: also return the ``L`` map of the discs kept."""
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    if logfree is None:
        logfree = free_map(coverage, centres, radius, s)
    if len(centres) == 0:
        return (centres, 0, logfree) if return_map else (centres, 0)
    active = np.ones(len(centres), dtype=np.bool_)
    costs = model.removal_costs(centres, radius, s, coverage, logfree)
    order = np.argsort(costs).astype(np.int64)
    removed = model.prune(centres, active, order, radius, s, coverage, logfree, threshold, costs)
    if return_map:
        return centres[active], int(removed), logfree
    return centres[active], int(removed)


def free_map(coverage, centres, radius, s) -> np.ndarray:
    """``L = sum_i log(1 - c_i)`` of every disc of ``centres`` over the picture."""
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    active = np.ones(len(centres), dtype=np.bool_)
    return model.log_free_map(centres, active, radius, s, *coverage.shape)


def gain_convolution(
    first: np.ndarray, second: np.ndarray, kernel: np.ndarray, pad: int = 0
) -> np.ndarray:
    """``2 K * first - K^2 * second`` (``*``: ``mode="same"`` convolution, ``K`` odd,
    square and symmetric) with one inverse FFT for both terms, on ``first`` and ``second``
    zero-padded by ``pad`` pixels each side (the output has the padded shape).

    The padding and the FFT's zero fill are written once into the transform's buffer, and
    the kernels' row transforms are taken only on their rows (the others are zeros): the
    same arithmetic as ``rfft2(np.pad(first, pad), shape)`` and ``rfft2(kernel, shape)``.
    """
    half = kernel.shape[0] // 2
    height, width = first.shape[0] + 2 * pad, first.shape[1] + 2 * pad
    shape = [fft.next_fast_len(n + 2 * half, real=True) for n in (height, width)]
    inner = (slice(pad, pad + first.shape[0]), slice(pad, pad + first.shape[1]))
    spectrum = fft.rfft2(_zero_filled(first, shape, inner))
    spectrum *= _kernel_spectrum(2.0 * kernel, shape)
    spectrum -= fft.rfft2(_zero_filled(second, shape, inner)) * _kernel_spectrum(kernel**2, shape)
    full = fft.irfft2(spectrum, shape)
    return full[half : half + height, half : half + width]


def _zero_filled(values: np.ndarray, shape, inner) -> np.ndarray:
    buffer = np.zeros(shape)
    buffer[inner] = values
    return buffer


def _kernel_spectrum(kernel: np.ndarray, shape) -> np.ndarray:
    """``rfft2(kernel, shape)``: the row transforms of the kernel's rows, zero rows below
    (a row of zeros transforms to zeros), then the column transforms."""
    rows = np.zeros((shape[0], shape[1] // 2 + 1), dtype=np.complex128)
    rows[: kernel.shape[0]] = fft.rfft(kernel, n=shape[1], axis=1)
    return fft.fft(rows, axis=0, overwrite_x=True)


def split_pairs(
    coverage, centres, radius, s, threshold, changed=None, logfree=None
) -> tuple[np.ndarray, np.ndarray]:
    """Replace each disc that two close discs explain better by that pair (see
    :func:`lattice.segmentation.fast_kernels.split_gains`); the next refit and removal decide.
    ``changed`` (positions of the last round's changes) limits the trials to the discs
    within ``3 R`` of them (the others were tried on the same picture model); None: all.
    ``logfree``: the ``L`` map of ``centres`` when the caller has it (see :func:`free_map`)."""
    if len(centres) == 0:
        return centres, np.zeros((0, 2))
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    active = np.ones(len(centres), dtype=np.bool_)
    if logfree is None:
        logfree = free_map(coverage, centres, radius, s)
    tried = active.copy()
    if changed is not None:
        from scipy.spatial import cKDTree

        reach = 3.0 * radius
        tried = np.zeros(len(centres), dtype=np.bool_)
        if len(changed):
            tried = cKDTree(changed).query(centres, distance_upper_bound=reach)[0] < np.inf
    deltas = np.array([0.35, 0.6, 1.0, 1.5, 2.2]) * (radius / 8.7)
    gains = model.split_gains(
        centres, tried, radius, s, coverage, logfree, deltas, threshold, SPLIT_AXES
    )
    chosen = gains[:, 0] > threshold
    if not chosen.any():
        return centres, np.zeros((0, 2))
    axis = gains[chosen, 2:4] * gains[chosen, 1:2]
    pairs = np.vstack([centres[chosen] - axis, centres[chosen] + axis])
    return centres[~chosen], pairs


def _gain_peaks(coverage, centres, radius, s, threshold, free) -> np.ndarray:
    """Positions where one more disc lowers the squared residual by more than ``threshold``.

    For the product model a new disc ``K`` at ``q`` changes the model by ``(1 - M) K``, so
    the exact gain is ``2 (K * [r (1 - M)])(q) - (K^2 * (1 - M)^2)(q)`` (``*``: correlation),
    computed at every pixel by FFT (``free``: ``1 - M = exp(L)`` of ``centres``).
    """
    resid = coverage - (1.0 - free)
    reach = math.ceil(radius + 4 * s + 1)
    offsets = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(offsets, offsets)
    kernel = 0.5 * _erfc((np.hypot(ox, oy) - radius) / (s * math.sqrt(2)))
    pad = math.ceil(radius)
    gain = gain_convolution(resid * free, free * free, kernel, pad)
    peaks = sparse_peak_local_max(gain, max(1, int(radius / 3)), threshold)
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


def proposals(coverage, centres, radius, s, threshold, logfree=None) -> np.ndarray:
    """New discs: gain-map peaks, and Hough peaks of the unexplained post area.

    The residual Hough transform votes with the edges of the positive residual: the
    exposed arc of a post that no disc explains points at its centre even when
    neighbouring discs have drifted over most of its area (where the gain of a new disc
    with the others held fixed is small). ``logfree``: the ``L`` map of ``centres`` when
    the caller has it (see :func:`free_map`).
    """
    if logfree is None:
        logfree = free_map(coverage, centres, radius, s)
    free = np.exp(logfree)  # 1 - M, for both kinds of proposal
    gain = _gain_peaks(coverage, centres, radius, s, threshold, free)
    unexplained = np.clip(coverage - (1.0 - free), 0.0, None)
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


def _erfc(values: np.ndarray) -> np.ndarray:
    from scipy.special import erfc

    return erfc(values)

"""The exact picture model of a post lattice, for the last decisions of segmentation.

The fast model of :mod:`lattice._disc_model` blurs each disc before taking the union,
``M = 1 - prod_i (1 - Phi((R - |p - x_i|) / s))``. That is exact where two edges cross at
right angles and wrong where they run parallel: for two posts 0.3 b apart it misfits the
picture by ~370 noise variances at their true centres (~2500 for coincident discs), more
than the pair gains over one disc, so close pairs inside clusters cannot be resolved with
it. The picture itself is the union of sharp discs, averaged over each pixel and then
blurred by the point-spread function:

    M = G_sigma * A,    A(p) = area fraction of pixel p inside any disc,

which this module evaluates (``A`` by ``SUB x SUB`` sub-samples with a linear ramp across
each sub-sample, so that ``M`` is smooth in the centres; ``G_sigma`` a Gaussian) and uses
to refit small groups of discs (Gauss-Newton with the analytic Jacobian) and to decide,
on the drop of its squared misfit, splits of one disc into a close pair, new discs and
removals.
Pixel ``(row i, column j)`` is centred on ``(x, y) = (j, i)``.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.feature import peak_local_max

SUB = 4  # sub-samples per pixel side in the area coverage
_MAX_NEAR = 32
# a split whose pair merges closer than this (times R) is void. The pairs 0.05-0.1 R apart
# missed on calibration pictures at rho pi b^2 = 0.45 gain 40-230 noise variances and are
# real (0.03 R let a false pair through on a post cut by the picture's border). With R
# fitted the limit was 0.1 (a coincident pair mimicked a larger radius); since the radius
# is refitted on the exact model first, 0.05 gives the same posts there too
MIN_PAIR_SEPARATION = 0.05
# the last split trial of a disc with strong residual structure: a partner 0.7 R away,
# kept if the pair ends 0.5 R apart or more
FAR_PARTNER_STEP = 0.7
FAR_PARTNER_SEPARATION = 0.5
FAR_PARTNER_ITERATIONS = 10  # Gauss-Newton steps from the far start (5 from the others)


@numba.njit(cache=True)
def _cell_lists(centres, cell, x0, y0, ncx, ncy):  # pragma: no cover - numba
    count = np.zeros(ncx * ncy + 1, dtype=np.int64)
    cells = np.empty(centres.shape[0], dtype=np.int64)
    for k in range(centres.shape[0]):
        cx = min(max(int((centres[k, 0] - x0) / cell), 0), ncx - 1)
        cy = min(max(int((centres[k, 1] - y0) / cell), 0), ncy - 1)
        cells[k] = cy * ncx + cx
        count[cells[k] + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(centres.shape[0], dtype=np.int64)
    for k in range(centres.shape[0]):
        members[fill[cells[k]]] = k
        fill[cells[k]] += 1
    return start, members


@numba.njit(cache=True)
def area_map(centres, radius, height, width, x_offset, y_offset):  # pragma: no cover - numba
    """``A``: fraction of each pixel inside the union of discs of ``radius``.

    ``centres`` are in the picture's pixels; the map covers pixels ``(i, j)`` centred on
    ``(x_offset + j, y_offset + i)`` (a crop when the offsets are non-zero).
    """
    out = np.zeros((height, width))
    if centres.shape[0] == 0:
        return out
    cell = radius + 1.0
    x0 = x_offset - cell
    y0 = y_offset - cell
    ncx = int((width + 2 * cell) / cell) + 1
    ncy = int((height + 2 * cell) / cell) + 1
    start, members = _cell_lists(centres, cell, x0, y0, ncx, ncy)
    near = np.empty(_MAX_NEAR, dtype=np.int64)
    h = 1.0 / SUB
    for i in range(height):
        y = y_offset + i
        cy = int((y - y0) / cell)
        for j in range(width):
            x = x_offset + j
            cx = int((x - x0) / cell)
            n_near = 0
            inside = False
            for gy in range(max(cy - 1, 0), min(cy + 2, ncy)):
                for gx in range(max(cx - 1, 0), min(cx + 2, ncx)):
                    c = gy * ncx + gx
                    for m in range(start[c], start[c + 1]):
                        k = members[m]
                        d = math.hypot(x - centres[k, 0], y - centres[k, 1])
                        if d < radius - 0.75:
                            inside = True
                        elif d < radius + 0.75 and n_near < _MAX_NEAR:
                            near[n_near] = k
                            n_near += 1
            if inside:
                out[i, j] = 1.0
                continue
            if n_near == 0:
                continue
            total = 0.0
            for a in range(SUB):
                yy = y - 0.5 + (a + 0.5) * h
                for b in range(SUB):
                    xx = x - 0.5 + (b + 0.5) * h
                    best = 0.0
                    for q in range(n_near):
                        k = near[q]
                        v = (radius - math.hypot(xx - centres[k, 0], yy - centres[k, 1])) / h
                        if v + 0.5 > best:
                            best = v + 0.5
                    total += min(best, 1.0)
            out[i, j] = total / (SUB * SUB)
    return out


@numba.njit(cache=True)
def stamp_area(centres, radius, height, width, x_offset, y_offset):  # pragma: no cover - numba
    """``A`` on a crop by stamping each disc over its own box, and, per sub-sample, the
    ramp value and the disc that sets it (for :func:`stamped_jacobian`).

    Same values as :func:`area_map`; faster on crops, where each pixel meets few discs.
    """
    n_sub = SUB * SUB
    best = np.zeros((height, width, n_sub))
    arg = np.full((height, width, n_sub), -1, dtype=np.int32)
    full = np.zeros((height, width), dtype=np.bool_)
    h = 1.0 / SUB
    for k in range(centres.shape[0]):
        cx = centres[k, 0] - x_offset
        cy = centres[k, 1] - y_offset
        j0 = max(0, math.floor(cx - radius - 1))
        j1 = min(width - 1, math.ceil(cx + radius + 1))
        i0 = max(0, math.floor(cy - radius - 1))
        i1 = min(height - 1, math.ceil(cy + radius + 1))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                d = math.hypot(j - cx, i - cy)
                if d < radius - 0.75:
                    full[i, j] = True
                    continue
                if d >= radius + 0.75 or full[i, j]:
                    continue
                for a in range(SUB):
                    yy = i - 0.5 + (a + 0.5) * h - cy
                    for b in range(SUB):
                        xx = j - 0.5 + (b + 0.5) * h - cx
                        v = (radius - math.hypot(xx, yy)) / h + 0.5
                        q = a * SUB + b
                        if v > best[i, j, q]:
                            best[i, j, q] = v
                            arg[i, j, q] = k
    area = np.zeros((height, width))
    for i in range(height):
        for j in range(width):
            if full[i, j]:
                area[i, j] = 1.0
                arg[i, j, :] = -1  # saturated: no centre moves this pixel
                continue
            total = 0.0
            for q in range(n_sub):
                total += min(best[i, j, q], 1.0)
            area[i, j] = total / n_sub
    return area, best, arg


@numba.njit(cache=True)
def stamped_jacobian(centres, movable, best, arg, x_offset, y_offset):  # pragma: no cover
    """``dA / d(x_k, y_k)`` of the discs ``movable`` from :func:`stamp_area`'s buffers."""
    height, width, n_sub = best.shape
    m = movable.shape[0]
    out = np.zeros((m, 2, height, width))
    slot = np.full(centres.shape[0], -1, dtype=np.int64)
    for q in range(m):
        slot[movable[q]] = q
    h = 1.0 / SUB
    for i in range(height):
        for j in range(width):
            for t in range(n_sub):
                k = arg[i, j, t]
                if k < 0 or slot[k] < 0 or best[i, j, t] >= 1.0 or best[i, j, t] <= 0.0:
                    continue
                a = t // SUB
                b = t % SUB
                dx = x_offset + j - 0.5 + (b + 0.5) * h - centres[k, 0]
                dy = y_offset + i - 0.5 + (a + 0.5) * h - centres[k, 1]
                d = math.hypot(dx, dy) + 1e-12
                out[slot[k], 0, i, j] += dx / (d * h) / n_sub
                out[slot[k], 1, i, j] += dy / (d * h) / n_sub
    return out


@numba.njit(cache=True)
def _blur_rows(image, kernel):  # pragma: no cover - numba
    """Convolution of each row with a symmetric 1-D kernel, edges repeated (``nearest``)."""
    height, width = image.shape
    half = kernel.shape[0] // 2
    out = np.empty((height, width))
    for i in range(height):
        for j in range(width):
            total = 0.0
            for t in range(-half, half + 1):
                total += kernel[t + half] * image[i, min(max(j + t, 0), width - 1)]
            out[i, j] = total
    return out


@numba.njit(cache=True)
def _blur(image, kernel):  # pragma: no cover - numba
    """Separable convolution: the rows, then the columns (as rows of the transpose)."""
    rows = _blur_rows(image, kernel)
    return _blur_rows(np.ascontiguousarray(rows.T), kernel).T


@numba.njit(cache=True)
def _blurred_columns(jac, boxes, kernel, pad):  # pragma: no cover - numba
    """The blurred derivatives of :meth:`Crop._blurred_columns` as a matrix over the crop's
    inner pixels (row-major), column ``2 q + t`` for coordinate ``t`` of disc ``q``."""
    m, _, height, width = jac.shape
    inner_h, inner_w = max(height - 2 * pad, 0), max(width - 2 * pad, 0)
    out = np.zeros((inner_h * inner_w, 2 * m))
    for q in range(m):
        i0, i1, j0, j1 = boxes[q, 0], boxes[q, 1], boxes[q, 2], boxes[q, 3]
        if i1 <= i0 or j1 <= j0:
            continue
        for t in range(2):
            box = _blur(np.ascontiguousarray(jac[q, t, i0:i1, j0:j1]), kernel)
            for i in range(max(i0, pad), min(i1, height - pad)):
                for j in range(max(j0, pad), min(j1, width - pad)):
                    out[(i - pad) * inner_w + (j - pad), 2 * q + t] = box[i - i0, j - j0]
    return out


@functools.lru_cache(maxsize=16)
def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised 1-D Gaussian sampled to 4 sigma (as scipy.ndimage.gaussian_filter);
    cached (read-only): the refits ask for the same width hundreds of thousands of times."""
    half = int(4.0 * sigma + 0.5)
    offsets = np.arange(-half, half + 1)
    kernel = np.exp(-0.5 * (offsets / sigma) ** 2)
    kernel /= kernel.sum()
    kernel.setflags(write=False)
    return kernel


def blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a small array (a crop), without scipy's per-call overhead."""
    return _blur(np.ascontiguousarray(image, dtype=np.float64), gaussian_kernel(sigma))


def picture_model(centres: np.ndarray, radius: float, sigma: float, shape, offset=(0, 0)):
    """``M = G_sigma * A`` on a picture (or a crop at ``offset = (x0, y0)``)."""
    height, width = int(shape[0]), int(shape[1])
    if height * width > 250_000:
        area = area_map(_c(centres), float(radius), height, width, *map(float, offset))
        return ndimage.gaussian_filter(area, sigma, mode="nearest", truncate=4.0)
    area, _, _ = stamp_area(_c(centres), float(radius), height, width, *map(float, offset))
    return blur(area, sigma)


def fit_psf_sigma(
    coverage: np.ndarray, centres: np.ndarray, radius: float, max_side: int = 768
) -> float:
    """PSF width minimising the squared misfit of the exact model (golden section), on the
    central ``max_side`` square of the picture at most (plenty of edges, bounded cost)."""
    height, width = coverage.shape
    i0, j0 = max(0, (height - max_side) // 2), max(0, (width - max_side) // 2)
    coverage = coverage[i0 : i0 + max_side, j0 : j0 + max_side]
    area = area_map(_c(centres), float(radius), *coverage.shape, float(j0), float(i0))

    def cost(sigma: float) -> float:
        return float(np.sum((coverage - ndimage.gaussian_filter(area, sigma, mode="nearest")) ** 2))

    return _golden_section(cost, 0.2, 3.0, 25)


def fit_radius(
    coverage: np.ndarray, centres: np.ndarray, radius: float, sigma: float, max_side: int = 768
) -> float:
    """Disc radius minimising the squared misfit of the exact model, the centres and the
    PSF held (golden section within 5% of ``radius``, on the central ``max_side`` square).

    The fast model's radius is biased by about -0.6% (its edge is not the blurred union's),
    which the exact model sees as a ring of residual around every disc."""
    height, width = coverage.shape
    i0, j0 = max(0, (height - max_side) // 2), max(0, (width - max_side) // 2)
    crop = coverage[i0 : i0 + max_side, j0 : j0 + max_side]
    inside = _c(centres)

    def cost(r: float) -> float:
        area = area_map(inside, float(r), *crop.shape, float(j0), float(i0))
        return float(np.sum((crop - ndimage.gaussian_filter(area, sigma, mode="nearest")) ** 2))

    return _golden_section(cost, 0.95 * radius, 1.05 * radius, 16)


def _golden_section(cost, low: float, high: float, steps: int) -> float:
    """The minimum of a unimodal ``cost`` on ``[low, high]``, to ``0.618^steps`` of it."""
    ratio = (math.sqrt(5) - 1) / 2
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = cost(a), cost(b)
    for _ in range(steps):
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = cost(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = cost(b)
    return 0.5 * (low + high)


def _c(centres) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(centres, dtype=np.float64).reshape(-1, 2))


class Crop:
    """A window of the picture around some discs, with every disc that touches it."""

    def __init__(self, coverage, centres, tree, focus, radius, sigma):
        margin = radius + 4.0 * sigma + 6.0
        height, width = coverage.shape
        low = np.floor(focus.min(axis=0) - margin).astype(int)
        high = np.ceil(focus.max(axis=0) + margin).astype(int)
        self.j0, self.i0 = max(low[0], 0), max(low[1], 0)
        self.j1, self.i1 = min(high[0], width - 1), min(high[1], height - 1)
        self.data = coverage[self.i0 : self.i1 + 1, self.j0 : self.j1 + 1]
        centre = 0.5 * (low + high)
        reach = 0.5 * math.hypot(*(high - low)) + radius + 1.0
        self.members = np.array(tree.query_ball_point(centre, reach), dtype=np.int64)
        self.centres = centres[self.members]  # as they were when the crop was cut
        # the misfit is summed away from the crop's border (the blur is cut there)
        inner = np.zeros(self.data.shape, bool)
        pad = math.ceil(3.0 * sigma) + 1
        inner[pad:-pad, pad:-pad] = True
        self.inner = inner
        self._inner_rect = (slice(pad, -pad), slice(pad, -pad))  # the same pixels, as slices
        self.radius, self.sigma = radius, sigma

    def misfit(self, centres: np.ndarray) -> float:
        return self._stamped(centres)[0]

    def _stamped(self, centres: np.ndarray):
        """The misfit, the inner residual and :func:`stamp_area`'s buffers (for the
        Jacobian of the next Gauss-Newton step: one stamping per accepted step)."""
        area, best, arg = stamp_area(
            _c(centres), float(self.radius), *self.data.shape, float(self.j0), float(self.i0)
        )
        resid = (self.data - blur(area, self.sigma))[self._inner_rect].ravel()
        return float(resid @ resid), resid, best, arg

    def _blurred_columns(self, jac: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """``G * dA/dx_k`` on the inner pixels, one column per coordinate, blurring only
        the box of each disc's edge (the derivative is zero elsewhere)."""
        reach = self.radius + 1.0 + 4.0 * self.sigma + 1.0
        height, width = jac.shape[2:]
        x, y = centres[:, 0] - self.j0, centres[:, 1] - self.i0
        boxes = np.stack(
            [
                np.maximum(0, np.floor(y - reach)),
                np.minimum(height, np.ceil(y + reach) + 1),
                np.maximum(0, np.floor(x - reach)),
                np.minimum(width, np.ceil(x + reach) + 1),
            ],
            axis=1,
        ).astype(np.int64)
        pad = self._inner_rect[0].start
        return _blurred_columns(jac, boxes, gaussian_kernel(self.sigma), pad)

    def refit(self, centres: np.ndarray, movable: np.ndarray, iterations: int = 5) -> float:
        """Gauss-Newton on the ``movable`` rows of ``centres`` (in place); the misfit."""
        offset = (float(self.j0), float(self.i0))
        cost, resid, best, arg = self._stamped(centres)
        damping = 1e-3
        for _ in range(iterations):
            jac = stamped_jacobian(_c(centres), movable.astype(np.int64), best, arg, *offset)
            columns = self._blurred_columns(jac, centres[movable])
            normal = columns.T @ columns
            rhs = columns.T @ resid
            improved = False
            for _trial in range(4):
                step = np.linalg.solve(
                    normal + damping * np.diag(np.diag(normal)) + 1e-9 * np.eye(len(rhs)), rhs
                )
                step = np.clip(step, -0.3 * self.radius, 0.3 * self.radius)
                trial = centres.copy()
                trial[movable] += step.reshape(-1, 2)
                stamped = self._stamped(trial)
                new_cost = stamped[0]
                if new_cost < cost:
                    centres[movable] = trial[movable]
                    _, resid, best, arg = stamped
                    improved = abs(cost - new_cost) > 1e-6 * cost
                    cost = new_cost
                    damping = max(damping / 3, 1e-4)
                    break
                damping *= 10
            if not improved:
                break
        return cost


def exact_polish(
    coverage: np.ndarray,
    centres: np.ndarray,
    radius: float,
    noise: float,
    split_chi2: float,
    keep_chi2: float,
    candidates_z: float,
    sigma: float | None = None,
    focus: np.ndarray | None = None,
    all_axes_z: float = math.inf,
    add_chi2: float = math.inf,
    min_pair_separation: float = MIN_PAIR_SEPARATION,
    far_partner_step: float = 0.0,
) -> tuple[np.ndarray, dict]:
    """Splits, additions and removals decided on the exact model's misfit, with local refits.

    A disc whose neighbourhood's residual holds structure above the noise (the z-score of
    :func:`residual_structure` above ``candidates_z``) is tried as a close pair (refit with
    its neighbours within ``2 R``) along the major axis of its positive residual, and along
    two more directions when the z-score is above ``all_axes_z`` (the axis nearly always
    wins: the others cost time where the residual is weak); the best pair is kept when it
    lowers the misfit by more than ``split_chi2`` variances and its discs stay
    ``min_pair_separation`` R apart (a disc whose three directions all fail is last tried
    with a partner ``far_partner_step`` R away, 0: never). Then new discs are tried
    at the peaks of the exact model's gain map above ``add_chi2`` variances
    (:func:`_try_additions`), kept on the same ``split_chi2`` rule. Then every disc whose
    removal (neighbours refitted) costs less than ``keep_chi2`` is removed. ``sigma`` (the
    PSF) is fitted when None. ``focus`` (positions, e.g. the changes of an earlier round)
    limits both to the discs within ``3 R`` of them; None tries every disc.
    ``info["changed"]`` holds the positions of this round's changes.
    """
    centres = _c(centres).copy()
    variance = max(noise, 1e-6) ** 2
    sigma = fit_psf_sigma(coverage, centres, radius) if sigma is None else sigma
    info = {"psf_sigma": sigma, "exact_split": 0, "exact_removed": 0, "exact_added": 0}
    model = picture_model(centres, radius, sigma, coverage.shape)
    structure = residual_structure(coverage - model, centres, radius, variance)
    tree = cKDTree(centres)
    near_focus = _near(centres, focus, 3.0 * radius)
    order = np.flatnonzero((structure > candidates_z) & near_focus)
    order = order[np.argsort(-structure[order])]
    touched = np.zeros(len(centres), bool)
    new_rows: list[np.ndarray] = []
    for k in order:
        neighbours = [j for j in tree.query_ball_point(centres[k], 2.0 * radius) if j != k]
        if touched[[k, *neighbours]].any():
            continue
        n_axes = 3 if structure[k] > all_axes_z else 1
        result = _try_split(
            coverage,
            centres,
            tree,
            k,
            neighbours,
            radius,
            sigma,
            split_chi2 * variance,
            n_axes,
            min_pair_separation,
            far_partner_step,
        )
        if result is None or result[0] < split_chi2 * variance:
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
        coverage, centres, touched, radius, sigma, variance, add_chi2, split_chi2, focus
    )
    info["exact_added"] = len(added)
    if added:
        centres = np.vstack([centres, np.array(added)])
    new_rows += added
    changed = [centres[:n_before][touched], np.array(added).reshape(-1, 2)]
    judged = np.concatenate([near_focus, np.ones(len(new_rows), bool)])
    kept, removed = _remove_weak_exact(
        coverage, centres, radius, sigma, keep_chi2 * variance, judged
    )
    changed.append(centres[~kept])
    info["exact_removed"] = int(removed)
    info["changed"] = np.vstack(changed).reshape(-1, 2)
    return centres[kept], info


def _try_additions(
    coverage, centres, touched, radius, sigma, variance, propose_chi2, accept_chi2, focus
):
    """New discs where the exact model's residual asks for one: the peaks (above
    ``propose_chi2`` variances) of the least-squares gain of one more disc with the others
    held, each kept when, refitted with its neighbours within ``2 R``, it lowers the misfit
    by more than ``accept_chi2`` variances. ``touched`` (updated) marks the discs that
    moved this round; a proposal beside one waits for the next round."""
    if not math.isfinite(propose_chi2) or len(centres) == 0:
        return centres, []
    model = picture_model(centres, radius, sigma, coverage.shape)
    gain = _addition_gain(coverage, model, radius, sigma)
    peaks = peak_local_max(
        gain,
        min_distance=max(1, int(radius / 4)),
        threshold_abs=propose_chi2 * variance,
        exclude_border=False,
    )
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
        crop = Crop(coverage, centres, tree, q[None], radius, sigma)
        local = crop.centres.copy()
        before = crop.misfit(local)
        slots = [int(np.flatnonzero(crop.members == j)[0]) for j in neighbours]
        trial = np.vstack([local, q])
        movable = np.array([*slots, len(local)], dtype=np.int64)
        after = crop.refit(trial, movable)
        if before - after > accept_chi2 * variance:
            centres[neighbours] = trial[slots]
            touched[neighbours] = True
            added.append(trial[-1].copy())
    return centres, added


def _addition_gain(coverage, model, radius, sigma) -> np.ndarray:
    """Squared-misfit drop of one more disc at each pixel, the others held: a disc ``K``
    (the exact model of one disc) changes the model by about ``(1 - M) K``, so the gain is
    ``2 K * [r (1 - M)] - K^2 * (1 - M)^2`` (``*``: convolution, ``K`` symmetric)."""
    from scipy.signal import fftconvolve

    half = math.ceil(radius + 4.0 * sigma + 1.0)
    kernel = picture_model(np.zeros((1, 2)), radius, sigma, (2 * half + 1,) * 2, (-half, -half))
    free = 1.0 - model
    first = fftconvolve((coverage - model) * free, kernel, mode="same")
    return 2.0 * first - fftconvolve(free * free, kernel**2, mode="same")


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
    n_axes=3,
    min_separation=MIN_PAIR_SEPARATION,
    far_step=0.0,
):
    """The best pair that disc ``k`` can become (misfit drop, the pair, its neighbours
    refitted), or None: split symmetrically by 0.25 R along the residual's axis (and two
    more directions when ``n_axes`` is 3); when all three fail, a partner ``far_step`` R
    away toward the positive residual (0: not tried), kept only if the pair ends
    ``FAR_PARTNER_SEPARATION`` R apart (closer pairs are the symmetric trials' business)."""
    focus = centres[[k, *neighbours]]
    crop = Crop(coverage, centres, tree, focus, radius, sigma)
    local = crop.centres.copy()
    index_k = int(np.flatnonzero(crop.members == k)[0])
    movable_ids = [index_k] + [int(np.flatnonzero(crop.members == j)[0]) for j in neighbours]
    movable = np.array([*movable_ids, len(local)])
    before = crop.misfit(local)
    weights, dx, dy = _positive_residual(crop, local[index_k], radius)
    best = None

    def consider(trial: np.ndarray, separation: float = min_separation, iterations: int = 5):
        nonlocal best
        cost = crop.refit(trial, movable, iterations)
        if np.hypot(*(trial[index_k] - trial[-1])) < separation * radius:
            return -math.inf
        drop = before - cost
        if best is None or drop > best[0]:
            best = (drop, np.array([trial[index_k], trial[-1]]), trial[movable_ids[1:]])
        return drop

    for angle in _split_angles(weights, dx, dy)[:n_axes]:
        step = 0.25 * radius * np.array([math.cos(angle), math.sin(angle)])
        trial = np.vstack([local, local[index_k] + step])
        trial[index_k] -= step
        if consider(trial) > accept:
            return best  # the residual's own axis (tried first) nearly always wins
    towards = np.array([(weights * dx).sum(), (weights * dy).sum()])
    if n_axes == 3 and far_step > 0 and np.hypot(*towards) > 0:
        # a post that the disc half covers, 0.5-0.7 b from it: the symmetric start does
        # not reach it (calibration pictures: 2 more posts of 5933 at 0.45; at 1.1 the
        # same recall and +0.2 points of precision)
        far = far_step * radius * towards / np.hypot(*towards)
        consider(
            np.vstack([local, local[index_k] + far]), FAR_PARTNER_SEPARATION, FAR_PARTNER_ITERATIONS
        )
    return best


def _positive_residual(crop, centre, radius):
    """The squared positive residual within ``R + 3`` of ``centre`` and the offsets of
    its pixels from it."""
    model = picture_model(crop.centres, radius, crop.sigma, crop.data.shape, (crop.j0, crop.i0))
    positive = np.clip(crop.data - model, 0.0, None) ** 2
    rows, cols = np.mgrid[crop.i0 : crop.i1 + 1, crop.j0 : crop.j1 + 1]
    dx, dy = cols - centre[0], rows - centre[1]
    return positive * (np.hypot(dx, dy) < radius + 3.0), dx, dy


def _split_angles(weights, dx, dy) -> np.ndarray:
    """The major axis of the weights (the squared positive residual), then two more."""
    xy = (weights * dx * dy).sum()
    angle = 0.5 * math.atan2(2.0 * xy, (weights * (dx * dx - dy * dy)).sum())
    return angle + np.arange(3) * math.pi / 3


def _remove_weak_exact(coverage, centres, radius, sigma, threshold, judged):
    """Which discs to keep: remove, weakest first, the ``judged`` discs whose removal
    (neighbours refitted) costs less than ``threshold``. Returns (keep mask, removed)."""
    removed = 0
    alive = np.ones(len(centres), bool)
    model = picture_model(centres, radius, sigma, coverage.shape)
    squared = (coverage - model) ** 2
    # screen: the removal cost with the neighbours fixed; the discs below the threshold are
    # then judged with their neighbours refitted (which can only lower the cost further)
    screen = np.full(len(centres), np.inf)
    tree = cKDTree(centres)
    for k in np.flatnonzero(judged):
        crop = Crop(coverage, centres, tree, centres[k : k + 1], radius, sigma)
        local = centres[crop.members]
        with_k = squared[crop.i0 : crop.i1 + 1, crop.j0 : crop.j1 + 1][crop.inner].sum()
        screen[k] = crop.misfit(local[crop.members != k]) - with_k
    for k in np.argsort(screen):
        if screen[k] >= threshold:
            break
        live = np.flatnonzero(alive)
        tree = cKDTree(centres[live])
        crop = Crop(coverage, centres[live], tree, centres[k : k + 1], radius, sigma)
        local = centres[live][crop.members].copy()
        position = np.flatnonzero(live[crop.members] == k)
        if len(position) == 0:
            continue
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
    smoothed = ndimage.gaussian_filter(residual, width, mode="nearest")
    kernel = gaussian_kernel(width)
    smoothed_variance = variance * float(kernel @ kernel) ** 2
    reach = radius + 2.0
    spread = smoothed_variance * math.sqrt(4.0 * math.pi * width**2 * math.pi * reach**2)
    return _disc_sums(smoothed**2 - smoothed_variance, centres, reach) / spread


def _disc_sums(values: np.ndarray, centres: np.ndarray, reach: float) -> np.ndarray:
    """Sum of ``values`` within ``reach`` of each centre (FFT convolution, then sampled)."""
    from scipy import fft

    size = 2 * math.ceil(reach) + 1
    offsets = np.arange(size) - size // 2
    kernel = (np.hypot(*np.meshgrid(offsets, offsets)) <= reach).astype(np.float64)
    half = size // 2
    shape = [fft.next_fast_len(n + 2 * half, real=True) for n in values.shape]
    full = fft.irfft2(fft.rfft2(values, shape) * fft.rfft2(kernel, shape), shape)
    summed = full[half : half + values.shape[0], half : half + values.shape[1]]
    rows = np.clip(np.round(centres[:, 1]).astype(int), 0, values.shape[0] - 1)
    cols = np.clip(np.round(centres[:, 0]).astype(int), 0, values.shape[1] - 1)
    return summed[rows, cols]

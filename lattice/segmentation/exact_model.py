"""The exact picture model of a post lattice, for the last decisions of segmentation.

The fast model of :mod:`lattice.segmentation.fast_kernels` blurs each disc before taking the union,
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
import itertools
import math

import numba
import numpy as np
from rollers.lattice.segmentation.fast_kernels import _norm
from rollers.lattice.segmentation.flatten import gaussian_blur
from rollers.lattice.segmentation.profile import (
    Profile,
    delta_columns_onto,
    delta_map,
    delta_onto_window,
    nearest_fixed,
)

SUB = 4  # sub-samples per pixel side in the area coverage
DEEP_INTERIOR = 0.98  # blurred-disc coverage above which a pixel is inside the union
_MAX_NEAR = 32
RELATIVE_GAIN_STOP = 1e-6  # a refit stops after a step that gains less (relative misfit)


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
    reached = _reached_pixels(centres, radius, height, width, x_offset, y_offset)
    near = np.empty(_MAX_NEAR, dtype=np.int64)
    h = 1.0 / SUB
    for i in range(height):
        y = y_offset + i
        cy = int((y - y0) / cell)
        for j in range(width):
            if reached[i, j] == 2:
                out[i, j] = 1.0  # a disc's inner part covers the pixel
                continue
            if reached[i, j] == 0:
                continue  # no disc's edge comes within 0.75 px
            x = x_offset + j
            cx = int((x - x0) / cell)
            n_near = 0
            inside = False
            for gy in range(max(cy - 1, 0), min(cy + 2, ncy)):
                for gx in range(max(cx - 1, 0), min(cx + 2, ncx)):
                    c = gy * ncx + gx
                    for m in range(start[c], start[c + 1]):
                        k = members[m]
                        d = _norm(x - centres[k, 0], y - centres[k, 1])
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
                        v = (radius - _norm(xx - centres[k, 0], yy - centres[k, 1])) / h
                        if v + 0.5 > best:
                            best = v + 0.5
                    total += min(best, 1.0)
            out[i, j] = total / (SUB * SUB)
    return out


@numba.njit(cache=True)
def _reached_pixels(centres, radius, height, width, x_offset, y_offset):  # pragma: no cover
    """Per pixel of :func:`area_map`: 2 where a disc's centre is closer than ``radius -
    0.75``, else 1 where one is closer than ``radius + 0.75``, else 0 (each distance as
    :func:`area_map` takes it), stamped disc by disc: the cell scan then visits only the
    pixels on an edge."""
    out = np.zeros((height, width), dtype=np.int8)
    reach = radius + 0.75
    for k in range(centres.shape[0]):
        cx = centres[k, 0]
        cy = centres[k, 1]
        j0 = max(0, math.floor(cx - x_offset - reach) - 1)
        j1 = min(width - 1, math.ceil(cx - x_offset + reach) + 1)
        i0 = max(0, math.floor(cy - y_offset - reach) - 1)
        i1 = min(height - 1, math.ceil(cy - y_offset + reach) + 1)
        for i in range(i0, i1 + 1):
            y = y_offset + i
            for j in range(j0, j1 + 1):
                if out[i, j] == 2:
                    continue
                d = _norm(x_offset + j - cx, y - cy)
                if d < radius - 0.75:
                    out[i, j] = 2
                elif d < reach:
                    out[i, j] = 1
    return out


@numba.njit(cache=True)
def _stamp_discs(centres, which, radius, best, arg, full, x_offset, y_offset):  # pragma: no cover
    """Stamp the discs ``which`` of ``centres`` into the buffers of :func:`stamp_area`."""
    height, width = full.shape
    h = 1.0 / SUB
    for k in which:
        cx = centres[k, 0] - x_offset
        cy = centres[k, 1] - y_offset
        j0 = max(0, math.floor(cx - radius - 1))
        j1 = min(width - 1, math.ceil(cx + radius + 1))
        i0 = max(0, math.floor(cy - radius - 1))
        i1 = min(height - 1, math.ceil(cy + radius + 1))
        for i in range(i0, i1 + 1):
            saturated = full[i]  # row and pixel views: no negative-index checks
            for j in range(j0, j1 + 1):
                d = _norm(j - cx, i - cy)
                if d < radius - 0.75:
                    saturated[j] = True
                    continue
                if d >= radius + 0.75 or saturated[j]:
                    continue
                ramp, owner = best[i, j], arg[i, j]
                for a in range(SUB):
                    yy = i - 0.5 + (a + 0.5) * h - cy
                    for b in range(SUB):
                        xx = j - 0.5 + (b + 0.5) * h - cx
                        v = (radius - _norm(xx, yy)) / h + 0.5
                        q = a * SUB + b
                        if v > ramp[q]:
                            ramp[q] = v
                            owner[q] = k


@numba.njit(cache=True)
def _finish_area(best, arg, full):  # pragma: no cover - numba
    """``A`` from the stamped buffers (saturated pixels: no centre moves them)."""
    height, width, n_sub = best.shape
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
    return area


@numba.njit(cache=True)
def stamp_area(centres, radius, height, width, x_offset, y_offset):  # pragma: no cover - numba
    """``A`` on a crop by stamping each disc over its own box, and, per sub-sample, the
    ramp value and the disc that sets it (for :func:`_moving_jacobian`).

    Same values as :func:`area_map`; faster on crops, where each pixel meets few discs.
    """
    best = np.zeros((height, width, SUB * SUB))
    arg = np.full((height, width, SUB * SUB), -1, dtype=np.int32)
    full = np.zeros((height, width), dtype=np.bool_)
    which = np.arange(centres.shape[0])
    _stamp_discs(centres, which, radius, best, arg, full, x_offset, y_offset)
    return _finish_area(best, arg, full), best, arg


@numba.njit(cache=True)
def stamp_fixed(centres, fixed, radius, height, width, x_offset, y_offset):  # pragma: no cover
    """The buffers of :func:`stamp_area` with only the discs ``fixed`` stamped (a refit
    stamps them once; :func:`_stamp_logged` adds the moving discs at every trial)."""
    best = np.zeros((height, width, SUB * SUB))
    arg = np.full((height, width, SUB * SUB), -1, dtype=np.int32)
    full = np.zeros((height, width), dtype=np.bool_)
    _stamp_discs(centres, fixed, radius, best, arg, full, x_offset, y_offset)
    return best, arg, full


@numba.njit(cache=True)
def _blur(image, kernel):  # pragma: no cover - numba
    """Separable convolution with a symmetric 1-D kernel, edges repeated (``nearest``):
    the rows, then the columns. Zero rows and the zero ends of rows are skipped (their
    terms are exact zeros), so that a disc's derivative, zero off its edge, blurs fast."""
    height, width = image.shape
    return _blur_window(image, kernel, 0, height, 0, width)


@numba.njit(cache=True)
def _blur_window(image, kernel, oi0, oi1, oj0, oj1):  # pragma: no cover - numba
    """:func:`_blur` on the rows ``oi0..oi1 - 1`` and columns ``oj0..oj1 - 1`` only (zeros
    elsewhere; each of those pixels by the same operations as in the whole blur): a crop's
    misfit reads the blurred model only inside its margin."""
    height, width = image.shape
    half = kernel.shape[0] // 2
    rows = np.zeros((height, width))
    nonzero = np.zeros(height, dtype=np.bool_)
    # the rows and columns the window's outputs read
    for i in range(max(oi0 - half, 0), min(oi1 + half, height)):
        first, last = -1, -1
        for j in range(width):
            if image[i, j] != 0.0:
                if first < 0:
                    first = j
                last = j
        if first < 0:
            continue
        nonzero[i] = True
        ja, jb = max(first - half, oj0, 0), min(last + half + 1, oj1, width)
        _blur_row(image, kernel, i, ja, jb, rows)
    out = np.zeros((height, width))
    ja, jb = max(oj0, 0), min(oj1, width)
    for i in range(max(oi0, 0), min(oi1, height)):
        # on row views indexed from 0, the loop over the columns runs vectorised
        target = out[i, ja:jb]
        for t in range(-half, half + 1):
            source = min(max(i + t, 0), height - 1)
            if not nonzero[source]:
                continue
            weight = kernel[t + half]
            line = rows[source, ja:jb]
            for j in range(jb - ja):
                target[j] += weight * line[j]
    return out


@numba.njit(cache=True)
def _blur_row(image, kernel, i, ja, jb, rows):  # pragma: no cover - numba
    """Row ``i`` of :func:`_blur_window`'s row pass at the columns ``ja..jb - 1``.

    Each output is summed tap by tap from 0.0 in the kernel's order, as a scalar loop over
    the taps sums it; the taps loop outside the columns so that the columns' sums, which
    are independent, run side by side (the scalar loop waits on each addition: 9 taps at
    sigma ~1 made the row pass the blur's bottleneck). Columns within ``half`` of the
    crop's side read repeated edge pixels, tap by tap in the same order."""
    width = image.shape[1]
    half = kernel.shape[0] // 2
    ia, ib = max(ja, half), min(jb, width - half)  # the columns whose taps stay inside
    for j in range(ja, jb):
        if ia <= j < ib:
            continue
        total = 0.0
        for t in range(-half, half + 1):
            total += kernel[t + half] * image[i, min(max(j + t, 0), width - 1)]
        rows[i, j] = total
    if ib <= ia:
        return
    out = rows[i, ia:ib]
    for t in range(kernel.shape[0]):
        weight = kernel[t]
        source = image[i, ia - half + t : ib - half + t]
        for j in range(ib - ia):
            out[j] += weight * source[j]


@numba.njit(cache=True)
def _blurred_columns(jac, origins, boxes, kernel, pad, height, width):  # pragma: no cover
    """The blurred derivatives of :meth:`Crop._blurred_columns` as a matrix over the crop's
    inner pixels (row-major), column ``2 q + t`` for coordinate ``t`` of disc ``q``, from
    :func:`_moving_jacobian`'s boxes (disc ``q``'s starting at row and column
    ``origins[q]`` of the ``height`` x ``width`` crop, zeros beyond them)."""
    m, _, side_i, side_j = jac.shape
    inner_h, inner_w = max(height - 2 * pad, 0), max(width - 2 * pad, 0)
    out = np.zeros((inner_h * inner_w, 2 * m))
    for q in range(m):
        i0, i1, j0, j1 = boxes[q, 0], boxes[q, 1], boxes[q, 2], boxes[q, 3]
        if i1 <= i0 or j1 <= j0:
            continue
        # the box's blur is read only inside the crop's margin
        wi0, wi1 = max(i0, pad) - i0, min(i1, height - pad) - i0
        wj0, wj1 = max(j0, pad) - j0, min(j1, width - pad) - j0
        # the derivative's box within the blur's box (the same values as the whole crop's)
        oi, oj = origins[q, 0], origins[q, 1]
        ci0, ci1 = max(i0, oi), min(i1, oi + side_i)
        cj0, cj1 = max(j0, oj), min(j1, oj + side_j)
        for t in range(2):
            source = np.zeros((i1 - i0, j1 - j0))
            for i in range(ci0, ci1):
                for j in range(cj0, cj1):
                    source[i - i0, j - j0] = jac[q, t, i - oi, j - oj]
            box = _blur_window(source, kernel, wi0, wi1, wj0, wj1)
            for i in range(max(i0, pad), min(i1, height - pad)):
                for j in range(max(j0, pad), min(j1, width - pad)):
                    out[(i - pad) * inner_w + (j - pad), 2 * q + t] = box[i - i0, j - j0]
    return out


# --- one exact-model refit of a crop in one compiled call -------------------------------
# Crop.refit used to run each Gauss-Newton step as ~30 small numpy / numba calls (stamp,
# blur, profile term, Jacobian, its blur, normal equations, solve, trial): half of the
# exact stage's time was Python-level. The functions below do the same arithmetic in one
# call; ``values`` of length 0 means no profile term.


@numba.njit(cache=True)
def _profile_term(
    centres, moving, values, step, fixed_distance, fixed_nearest, height, width, x0, y0
):  # pragma: no cover - numba
    """The learned profile's term on a ``height`` x ``width`` crop, the nearest disc of each
    pixel and its slope, with the discs ``moving`` added to the held discs' distance map
    (zeros when ``values`` is empty: no profile term, and the held maps are placeholders)."""
    return _voting_profile_term(
        centres, moving, values, step, fixed_distance, fixed_nearest, height, width, x0, y0, 0
    )


@numba.njit(cache=True)
def _voting_profile_term(
    centres, moving, values, step, fixed_distance, fixed_nearest, height, width, x0, y0, pad
):  # pragma: no cover - numba
    """:func:`_profile_term` inside the margin ``pad`` only (:func:`delta_onto_window`),
    where the misfit and the Jacobian read it."""
    if values.shape[0] == 0:
        delta = np.zeros((height, width))
        nearest = np.full((height, width), -1, dtype=np.int64)
        return delta, nearest, np.zeros((height, width))
    return delta_onto_window(
        centres, moving, values, step, fixed_distance, fixed_nearest, x0, y0, pad
    )


@numba.njit(cache=True)
def _band_residual(data, plain, delta, band0, pad):
    """Misfit, residual and mask of the voting pixels inside ``pad``: those in ``band0`` or
    off the deep interior of the blurred area ``plain``."""  # pragma: no cover - numba
    height, width = data.shape
    inner_w = max(width - 2 * pad, 0)
    n_inner = max(height - 2 * pad, 0) * inner_w
    band = np.zeros(n_inner, dtype=np.bool_)
    resid = np.empty(n_inner)
    n_band = 0
    cost = 0.0
    for i in range(pad, height - pad):
        for j in range(pad, width - pad):
            r = (i - pad) * inner_w + (j - pad)
            if band0[r] or plain[i, j] < DEEP_INTERIOR:
                band[r] = True
                value = data[i, j] - (plain[i, j] + delta[i, j])
                resid[n_band] = value
                n_band += 1
                cost += value * value
    return cost, resid[:n_band], band


@numba.njit(cache=True)
def _no_fixed(height, width, n_sub, with_profile):  # pragma: no cover - numba
    """Empty fixed buffers (every disc moving)."""
    side = (height, width) if with_profile else (1, 1)
    return (
        np.zeros((height, width, n_sub)),
        np.full((height, width, n_sub), -1, dtype=np.int32),
        np.zeros((height, width), dtype=np.bool_),
        np.full(side, np.inf),
        np.full(side, -1, dtype=np.int64),
    )


@numba.njit(cache=True)
def crop_misfit(data, centres, radius, kernel, values, step, x0, y0, pad, band0):
    """Misfit of every disc of ``centres`` on a crop (voting pixels: ``band0`` or off the
    deep interior) and the blurred discs alone (without the profile term; inside the
    margin ``pad`` only, where the misfit reads them)."""  # pragma: no cover
    height, width = data.shape
    best, arg, full, distance, nearest = _no_fixed(height, width, SUB * SUB, values.shape[0] > 0)
    moving = np.arange(centres.shape[0])
    _stamp_discs(centres, moving, radius, best, arg, full, x0, y0)
    return _screen_misfit(
        data,
        centres,
        moving,
        kernel,
        values,
        step,
        x0,
        y0,
        pad,
        best,
        full,
        distance,
        nearest,
        band0,
    )


@numba.njit(cache=True)
def _normal_equations(columns, band, resid):  # pragma: no cover - numba
    """``C^T C`` and ``C^T r`` over the voting rows of ``columns``."""
    n = columns.shape[1]
    normal = np.zeros((n, n))
    rhs = np.zeros(n)
    used = np.empty(n, dtype=np.int64)
    q = 0
    for r in range(columns.shape[0]):
        if not band[r]:
            continue
        row = columns[r]
        value = resid[q]
        q += 1
        # the non-zero entries only (a pixel meets few discs' blurred edges): the terms
        # left out are exact zeros, the others summed in the same order
        n_used = 0
        for a in range(n):
            if row[a] != 0.0:
                used[n_used] = a
                n_used += 1
        for u in range(n_used):
            a = used[u]
            rhs[a] += row[a] * value
            for w in range(n_used):
                b = used[w]
                normal[a, b] += row[a] * row[b]
    return normal, rhs


# --- a trial stamps its moving discs into the held discs' buffers and unstamps them ------
# (Crop.refit's trials copied the crop's sub-sample buffers, ~0.4 MB, at every trial.)


@numba.njit(cache=True)
def _discs_box(centres, moving, reach, extra, height, width, x0, y0):  # pragma: no cover
    """Rows ``i0..i1`` and columns ``j0..j1`` of the crop within ``reach + extra`` of the
    discs ``moving``, each box clipped as :func:`_stamp_discs` (``extra`` 1) and
    :func:`_nearest_discs` (``extra`` 0) clip theirs, by the same arithmetic (empty:
    ``i1 < i0``)."""
    i0, i1, j0, j1 = height, -1, width, -1
    for k in moving:
        cx = centres[k, 0] - x0
        cy = centres[k, 1] - y0
        a0 = max(0, math.floor(cx - reach - extra))
        a1 = min(width - 1, math.ceil(cx + reach + extra))
        b0 = max(0, math.floor(cy - reach - extra))
        b1 = min(height - 1, math.ceil(cy + reach + extra))
        if a1 < a0 or b1 < b0:
            continue
        i0, i1, j0, j1 = min(i0, b0), max(i1, b1), min(j0, a0), max(j1, a1)
    if i1 < i0:
        return 0, -1, 0, -1
    return i0, i1, j0, j1


@numba.njit(cache=True)
def _stamp_logged(centres, which, radius, best, arg, full, x0, y0, log):
    """:func:`_stamp_discs` in place, each value it overwrites kept in ``log`` (flat
    index, ``best``, ``arg``; then the pixels it made saturated) for :func:`_unstamp`."""
    log_index, log_best, log_arg, full_index, counts = log
    height, width = full.shape
    n_sub = SUB * SUB
    h = 1.0 / SUB
    n_log, n_full = 0, 0
    for k in which:
        cx = centres[k, 0] - x0
        cy = centres[k, 1] - y0
        j0 = max(0, math.floor(cx - radius - 1))
        j1 = min(width - 1, math.ceil(cx + radius + 1))
        i0 = max(0, math.floor(cy - radius - 1))
        i1 = min(height - 1, math.ceil(cy + radius + 1))
        for i in range(i0, i1 + 1):
            saturated = full[i]  # row and pixel views: no negative-index checks
            for j in range(j0, j1 + 1):
                d = _norm(j - cx, i - cy)
                if d < radius - 0.75:
                    if not saturated[j]:
                        saturated[j] = True
                        full_index[n_full] = i * width + j
                        n_full += 1
                    continue
                if d >= radius + 0.75 or saturated[j]:
                    continue
                ramp, owner = best[i, j], arg[i, j]
                for a in range(SUB):
                    yy = i - 0.5 + (a + 0.5) * h - cy
                    for b in range(SUB):
                        xx = j - 0.5 + (b + 0.5) * h - cx
                        v = (radius - _norm(xx, yy)) / h + 0.5
                        q = a * SUB + b
                        if v > ramp[q]:
                            log_index[n_log] = (i * width + j) * n_sub + q
                            log_best[n_log] = ramp[q]
                            log_arg[n_log] = owner[q]
                            n_log += 1
                            ramp[q] = v
                            owner[q] = k
    counts[0], counts[1] = n_log, n_full


@numba.njit(cache=True)
def _unstamp(best, arg, full, log):  # pragma: no cover - numba
    """Undo :func:`_stamp_logged` (the held discs' buffers again)."""
    log_index, log_best, log_arg, full_index, counts = log
    flat_best, flat_arg, flat_full = best.reshape(-1), arg.reshape(-1), full.reshape(-1)
    for t in range(counts[0] - 1, -1, -1):
        flat_best[log_index[t]] = log_best[t]
        flat_arg[log_index[t]] = log_arg[t]
    for t in range(counts[1]):
        flat_full[full_index[t]] = False


@numba.njit(cache=True)
def _stamp_log(n_moving, radius):  # pragma: no cover - numba
    """Room for :func:`_stamp_logged` of ``n_moving`` discs (each touches its box once)."""
    box = (int(2.0 * radius) + 5) ** 2 * max(n_moving, 1)
    return (
        np.empty(box * SUB * SUB, dtype=np.int64),
        np.empty(box * SUB * SUB),
        np.empty(box * SUB * SUB, dtype=np.int32),
        np.empty(box, dtype=np.int64),
        np.zeros(2, dtype=np.int64),
    )


@numba.njit(cache=True)
def _window_area(best, full, wi0, wi1, wj0, wj1):  # pragma: no cover - numba
    """:func:`_finish_area` over the rows ``wi0..wi1`` and columns ``wj0..wj1``."""
    n_sub = best.shape[2]
    area = np.zeros((wi1 - wi0 + 1, wj1 - wj0 + 1))
    for i in range(wi0, wi1 + 1):
        for j in range(wj0, wj1 + 1):
            if full[i, j]:
                area[i - wi0, j - wj0] = 1.0
                continue
            total = 0.0
            for q in range(n_sub):
                total += min(best[i, j, q], 1.0)
            area[i - wi0, j - wj0] = total / n_sub
    return area


@numba.njit(cache=True)
def _moving_jacobian(centres, movable, radius, best, arg, full, wi0, wi1, wj0, wj1, x0, y0):
    """``dA / d(x_k, y_k)`` of the discs ``movable`` from :func:`stamp_area`'s buffers,
    over the moving discs' boxes (rows ``wi0..wi1``, columns
    ``wj0..wj1``; no movable disc sets a sub-sample outside them), saturated pixels
    skipped (where :func:`_finish_area` clears ``arg``). Disc ``q``'s derivative is kept
    on its own stamp box only (it is zero elsewhere), from row and column ``origins[q]``:
    a whole crop per disc and coordinate, zeroed at every accepted step, cost half of the
    Jacobian's time."""  # pragma: no cover - numba
    height, width, n_sub = best.shape
    m = movable.shape[0]
    origins = np.zeros((m, 2), dtype=np.int64)
    side_i, side_j = 1, 1
    for q in range(m):
        # the box of _stamp_discs / _stamp_logged, by the same arithmetic
        cx = centres[movable[q], 0] - x0
        cy = centres[movable[q], 1] - y0
        j0 = max(0, math.floor(cx - radius - 1))
        j1 = min(width - 1, math.ceil(cx + radius + 1))
        i0 = max(0, math.floor(cy - radius - 1))
        i1 = min(height - 1, math.ceil(cy + radius + 1))
        origins[q, 0], origins[q, 1] = i0, j0
        side_i, side_j = max(side_i, i1 - i0 + 1), max(side_j, j1 - j0 + 1)
    out = np.zeros((m, 2, side_i, side_j))
    slot = np.full(centres.shape[0], -1, dtype=np.int64)
    for q in range(m):
        slot[movable[q]] = q
    h = 1.0 / SUB
    for i in range(wi0, wi1 + 1):
        for j in range(wj0, wj1 + 1):
            if full[i, j]:
                continue
            for t in range(n_sub):
                k = arg[i, j, t]
                if k < 0 or slot[k] < 0 or best[i, j, t] >= 1.0 or best[i, j, t] <= 0.0:
                    continue
                a = t // SUB
                b = t % SUB
                dx = x0 + j - 0.5 + (b + 0.5) * h - centres[k, 0]
                dy = y0 + i - 0.5 + (a + 0.5) * h - centres[k, 1]
                d = _norm(dx, dy) + 1e-12
                s = slot[k]
                u, v = i - origins[s, 0], j - origins[s, 1]
                out[s, 0, u, v] += dx / (d * h) / n_sub
                out[s, 1, u, v] += dy / (d * h) / n_sub
    return out, origins


@numba.njit(cache=True)
def _evaluate_moving(
    data,
    centres,
    moving,
    movable,
    radius,
    kernel,
    values,
    step,
    x0,
    y0,
    pad,
    fixed,
    band0,
    log,
    beat,
    gain,
):
    """The misfit of :func:`crop_misfit` with the discs ``moving`` stamped into the held
    discs' buffers in place and unstamped after (no copy of the buffers per trial); with
    the exact-model
    Jacobian of the discs ``movable`` (in that order) when the misfit is below ``beat`` by
    more than ``gain * beat`` (``beat`` inf: always), i.e. when :func:`refit_held` will
    take another step from it. Each value is computed as in :func:`crop_misfit`: the same
    misfits to the last bit. ``fixed`` holds the held discs' buffers and their ``A``:
    outside the moving discs' boxes no stamp changes it, and it is copied from there."""
    best, arg, full, fixed_distance, fixed_nearest, fixed_area = fixed
    height, width = data.shape
    wi0, wi1, wj0, wj1 = _discs_box(centres, moving, radius, 1, height, width, x0, y0)
    _stamp_logged(centres, moving, radius, best, arg, full, x0, y0, log)
    area = fixed_area.copy()
    if wi1 >= wi0:
        area[wi0 : wi1 + 1, wj0 : wj1 + 1] = _window_area(best, full, wi0, wi1, wj0, wj1)
    # the misfit reads the blurred model only inside the margin ``pad``
    plain = _blur_window(area, kernel, pad, height - pad, pad, width - pad)
    delta, nearest, slope = _voting_profile_term(
        centres, moving, values, step, fixed_distance, fixed_nearest, height, width, x0, y0, pad
    )
    cost, resid, band = _band_residual(data, plain, delta, band0, pad)
    if cost < beat and (beat == np.inf or abs(beat - cost) > gain * beat):
        jac, origins = _moving_jacobian(
            centres, movable, radius, best, arg, full, wi0, wi1, wj0, wj1, x0, y0
        )
    else:
        jac, origins = np.zeros((0, 2, 1, 1)), np.zeros((0, 2), dtype=np.int64)
    _unstamp(best, arg, full, log)
    return cost, resid, band, jac, origins, nearest, slope


@numba.njit(cache=True)
def held_buffers(centres, movable, radius, values, step, height, width, x0, y0):
    """What :func:`refit_held` holds fixed: the buffers of :func:`stamp_fixed`, the maps of
    :func:`nearest_fixed` and the ``A`` of every disc not in ``movable``. A refit leaves
    them as it found them, so that the refits of one crop with the same discs held share
    them (two thirds of the exact stage's refits)."""  # pragma: no cover - numba
    is_moving = np.zeros(centres.shape[0], dtype=np.bool_)
    for k in movable:
        is_moving[k] = True
    held = np.flatnonzero(~is_moving)
    fixed_best, fixed_arg, fixed_full = stamp_fixed(centres, held, radius, height, width, x0, y0)
    if values.shape[0] > 0:
        fixed_distance, fixed_nearest = nearest_fixed(
            centres, held, values, step, height, width, x0, y0
        )
    else:
        fixed_distance = np.full((1, 1), np.inf)
        fixed_nearest = np.full((1, 1), -1, dtype=np.int64)
    fixed_area = _window_area(fixed_best, fixed_full, 0, height - 1, 0, width - 1)
    return fixed_best, fixed_arg, fixed_full, fixed_distance, fixed_nearest, fixed_area


@numba.njit(cache=True)
def refit_held(
    fixed,
    data,
    centres,
    movable,
    radius,
    sigma,
    kernel,
    values,
    step,
    x0,
    y0,
    pad,
    band0,
    iterations,
):  # pragma: no cover - numba
    """:meth:`Crop.refit` in one compiled call: damped Gauss-Newton on the rows ``movable``
    of ``centres`` (in place), the held discs' :func:`held_buffers` given (``fixed``, left as
    found); returns the misfit."""
    height, width = data.shape
    n = centres.shape[0]
    is_moving = np.zeros(n, dtype=np.bool_)
    for k in movable:
        is_moving[k] = True
    moving = np.flatnonzero(is_moving)
    log = _stamp_log(moving.shape[0], radius)
    state = _evaluate_moving(
        data,
        centres,
        moving,
        movable,
        radius,
        kernel,
        values,
        step,
        x0,
        y0,
        pad,
        fixed,
        band0,
        log,
        np.inf,
        0.0,
    )
    cost = state[0]
    m = movable.shape[0]
    slots = np.full(n, -1, dtype=np.int64)
    for q in range(m):
        slots[movable[q]] = q
    reach = radius + 1.0 + 4.0 * sigma + 1.0
    boxes = np.empty((m, 4), dtype=np.int64)
    damping = 1e-3
    limit = 0.3 * radius
    for iteration in range(iterations):
        _, resid, band, jac, origins, nearest, slope = state
        # an accepted step's Jacobian serves only a next step: none after the last
        # iteration, nor after a gain below the stop test's (same stop test as below)
        last = iteration == iterations - 1
        for q in range(m):
            x = centres[movable[q], 0] - x0
            y = centres[movable[q], 1] - y0
            boxes[q, 0] = max(0, math.floor(y - reach))
            boxes[q, 1] = min(height, math.ceil(y + reach) + 1)
            boxes[q, 2] = max(0, math.floor(x - reach))
            boxes[q, 3] = min(width, math.ceil(x + reach) + 1)
        columns = _blurred_columns(jac, origins, boxes, kernel, pad, height, width)
        if values.shape[0] > 0:
            delta_columns_onto(columns, nearest, slope, centres, slots, pad, x0, y0)
        normal, rhs = _normal_equations(columns, band, resid)
        improved = False
        for _trial in range(4):
            damped = normal.copy()
            for a in range(2 * m):
                damped[a, a] += damping * normal[a, a] + 1e-9
            shift = np.linalg.solve(damped, rhs)
            trial = centres.copy()
            for q in range(m):
                trial[movable[q], 0] += min(max(shift[2 * q], -limit), limit)
                trial[movable[q], 1] += min(max(shift[2 * q + 1], -limit), limit)
            new_state = _evaluate_moving(
                data,
                trial,
                moving,
                movable,
                radius,
                kernel,
                values,
                step,
                x0,
                y0,
                pad,
                fixed,
                band0,
                log,
                -np.inf if last else cost,
                RELATIVE_GAIN_STOP,
            )
            new_cost = new_state[0]
            if new_cost < cost:
                for q in range(m):
                    centres[movable[q], 0] = trial[movable[q], 0]
                    centres[movable[q], 1] = trial[movable[q], 1]
                state = new_state
                improved = abs(cost - new_cost) > RELATIVE_GAIN_STOP * cost
                cost = new_cost
                damping = max(damping / 3, 1e-4)
                break
            damping *= 10
        if not improved:
            break
    return cost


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


def picture_model(
    centres: np.ndarray,
    radius: float,
    sigma: float,
    shape,
    offset=(0, 0),
    profile: Profile | None = None,
):
    """``M = G_sigma * A`` on a picture (or a crop at ``offset = (x0, y0)``), plus the
    picture's own departure ``Delta(d_nearest)`` when a ``profile`` is given."""
    height, width = int(shape[0]), int(shape[1])
    x0, y0 = map(float, offset)
    if height * width > 250_000:
        model = _blurred_area(_c(centres), float(radius), float(sigma), height, width, x0, y0)
    else:
        area, _, _ = stamp_area(_c(centres), float(radius), height, width, x0, y0)
        model = blur(area, sigma)
    if profile is not None:
        values, step = profile.values, profile.step
        model += delta_map(_c(centres), values, step, height, width, x0, y0)[0]
    return model


def _blurred_area(centres, radius, sigma, height, width, x0, y0) -> np.ndarray:
    """``G_sigma * A`` on a whole picture. The last one is kept (until
    :func:`forget_picture_model`): a segmentation asks for the same discs' map several
    times in a row (profile, calibration, first exact round: 0.5-0.8 s each at 2048^2)."""
    key = (centres.tobytes(), radius, sigma, height, width, x0, y0)
    entry = _LAST_PICTURE_MODEL[0]
    if entry is None or entry[0] != key:
        area = area_map(centres, radius, height, width, x0, y0)
        entry = (key, gaussian_blur(area, sigma, mode="nearest"))
        _LAST_PICTURE_MODEL[0] = entry
    return entry[1].copy()


_LAST_PICTURE_MODEL: list = [None]


def forget_picture_model() -> None:
    """Drop the picture model kept by :func:`picture_model` (memory of one picture)."""
    _LAST_PICTURE_MODEL[0] = None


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
        return float(np.sum((coverage - gaussian_blur(area, sigma, mode="nearest")) ** 2))

    return _golden_section(cost, 0.2, 3.0, 25)


def fit_radius(
    coverage: np.ndarray, centres: np.ndarray, radius: float, sigma: float, max_side: int = 768
) -> float:
    """Disc radius minimising the squared misfit of the exact model, the centres and the
    PSF held (golden section within 8% of ``radius``, on the central ``max_side`` square).

    The fast model's radius is biased by about -0.6% (its edge is not the blurred union's),
    which the exact model sees as a ring of residual around every disc."""
    height, width = coverage.shape
    i0, j0 = max(0, (height - max_side) // 2), max(0, (width - max_side) // 2)
    crop = coverage[i0 : i0 + max_side, j0 : j0 + max_side]
    inside = _c(centres)

    def cost(r: float) -> float:
        area = area_map(inside, float(r), *crop.shape, float(j0), float(i0))
        return float(np.sum((crop - gaussian_blur(area, sigma, mode="nearest")) ** 2))

    return _golden_section(cost, 0.92 * radius, 1.08 * radius, 18)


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


def _crop_box(shape, low, high):
    """Rows ``i0..i1`` and columns ``j0..j1`` of the crop whose margin-widened focus spans
    ``low..high`` (x, y), clipped to the picture (scalars, or arrays of many crops)."""
    height, width = shape
    return (
        np.maximum(low[1], 0),
        np.minimum(high[1], height - 1),
        np.maximum(low[0], 0),
        np.minimum(high[0], width - 1),
    )


def _window(coverage: np.ndarray, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
    """``coverage[i0 : i1 + 1, j0 : j1 + 1]``, its border pixels repeated where the window
    reaches beyond the picture (those pixels never vote: :class:`Crop`)."""
    height, width = coverage.shape
    inside = coverage[max(i0, 0) : min(i1, height - 1) + 1, max(j0, 0) : min(j1, width - 1) + 1]
    widths = ((max(-i0, 0), max(i1 - height + 1, 0)), (max(-j0, 0), max(j1 - width + 1, 0)))
    return np.pad(inside, widths, mode="edge") if any(map(any, widths)) else inside


class Crop:
    """A window of the picture around some discs, with every disc that touches it (of
    those ``alive``, when given: a mask over ``centres``)."""

    def __init__(self, coverage, centres, tree, focus, radius, sigma, profile=None, alive=None):
        margin = radius + 4.0 * sigma + 6.0
        if len(focus) == 1:  # the common case, without numpy's per-call overheads
            low = [math.floor(float(v) - margin) for v in focus[0]]
            high = [math.ceil(float(v) + margin) for v in focus[0]]
        else:
            low = np.floor(focus.min(axis=0) - margin).astype(int).tolist()
            high = np.ceil(focus.max(axis=0) + margin).astype(int).tolist()
        # the misfit is summed away from the crop's border (the blur is cut there); at the
        # picture's border the crop reaches that far beyond it, so that the picture's own
        # border pixels vote (cut there, posts within 3 sigma + 1 px of the border lost the
        # edge that pins them: at rho pi b^2 = 1.1 displaced 6 px, one false and one missed)
        pad = math.ceil(3.0 * sigma) + 1
        height, width = coverage.shape
        self.j0, self.i0 = max(low[0], -pad), max(low[1], -pad)
        self.j1, self.i1 = min(high[0], width - 1 + pad), min(high[1], height - 1 + pad)
        self.data = _window(coverage, self.i0, self.i1, self.j0, self.j1)
        centre = [0.5 * (low[0] + high[0]), 0.5 * (low[1] + high[1])]
        reach = 0.5 * math.hypot(high[0] - low[0], high[1] - low[1]) + radius + 1.0
        if profile is not None:
            reach += profile.reach - radius  # a post's halo reaches beyond its edge
        self.members = np.array(tree.query_ball_point(centre, reach), dtype=np.int64)
        if alive is not None:  # the tree holds discs since removed (``alive`` False)
            self.members = self.members[alive[self.members]]
        self.centres = centres[self.members]  # as they were when the crop was cut
        inner = np.zeros(self.data.shape, bool)
        inner[pad:-pad, pad:-pad] = True
        self.inner = inner  # the pixels that vote (not those beyond the picture's border)
        self._inner_rect = (slice(pad, -pad), slice(pad, -pad))  # the same pixels, as slices
        self.radius, self.sigma, self.profile = radius, sigma, profile
        # the deep interior of the union does not vote: there a second disc changes nothing
        # of the blurred discs, and what the picture shows is the post's interior, which no
        # disc model draws for sure (domes, dark centres). A pixel votes when it is off the
        # deep interior of the discs as cut or of the discs as they are now, so that a
        # change which uncovers a pixel pays for it
        self._data = np.ascontiguousarray(self.data, dtype=np.float64)
        self._pad = pad
        self._kernel = gaussian_kernel(sigma)
        self._values = np.zeros(0) if profile is None else profile.values
        self._step = 1.0 if profile is None else float(profile.step)
        n_inner = max(self.data.shape[0] - 2 * pad, 0) * max(self.data.shape[1] - 2 * pad, 0)
        misfit, plain = self._misfit(self.centres, np.zeros(n_inner, dtype=np.bool_))
        self._initial_band = (plain[self._inner_rect] < DEEP_INTERIOR).ravel()
        self._initial_misfit = misfit  # every caller asks for it first
        self._held = None  # the last refit's held_buffers and what they hold

    def _misfit(self, centres: np.ndarray, band: np.ndarray):
        """The misfit over the pixels ``band`` and those off the deep interior, and the
        blurred discs alone (:func:`crop_misfit`)."""
        return crop_misfit(
            self._data,
            _c(centres),
            float(self.radius),
            self._kernel,
            self._values,
            self._step,
            float(self.j0),
            float(self.i0),
            self._pad,
            band,
        )

    def misfit(self, centres: np.ndarray) -> float:
        if np.array_equal(centres, self.centres):
            return self._initial_misfit
        return float(self._misfit(centres, self._initial_band)[0])

    def refit(self, centres: np.ndarray, movable: np.ndarray, iterations: int = 5) -> float:
        """Damped Gauss-Newton on the ``movable`` rows of ``centres`` (in place), the other
        discs held; the misfit (:func:`refit_held`: one compiled call)."""
        work = _c(centres).copy()
        cost = refit_held(
            self._held_buffers(work, movable),
            self._data,
            work,
            np.ascontiguousarray(movable, dtype=np.int64),
            float(self.radius),
            float(self.sigma),
            self._kernel,
            self._values,
            self._step,
            float(self.j0),
            float(self.i0),
            self._pad,
            self._initial_band,
            int(iterations),
        )
        centres[...] = work.reshape(np.shape(centres))
        return float(cost)

    def _held_buffers(self, work: np.ndarray, movable: np.ndarray):
        """:func:`held_buffers` of ``work``, kept for the next refit that holds the same
        discs at the same places (a split's trials and nulls do: ~45 us per refit)."""
        held = np.ones(len(work), dtype=np.bool_)
        held[movable] = False
        key = (held.tobytes(), work[held].tobytes())
        if self._held is None or self._held[0] != key:
            height, width = self._data.shape
            buffers = held_buffers(
                work,
                np.ascontiguousarray(movable, dtype=np.int64),
                float(self.radius),
                self._values,
                self._step,
                height,
                width,
                float(self.j0),
                float(self.i0),
            )
            self._held = (key, buffers)
        return self._held[1]


@numba.njit(cache=True)
def _removal_screens(
    coverage, centres, which, boxes, start, members, radius, kernel, values, step, pad
):  # pragma: no cover - numba
    """Per disc ``which[q]``: the misfit of its crop (``boxes[q]``: i0, i1, j0, j1, with the
    discs ``members[start[q]:start[q + 1]]``) without it, less the misfit with it; the
    other discs are stamped once for both."""
    out = np.empty(which.shape[0])
    log = _stamp_log(1, radius)
    for q in range(which.shape[0]):
        i0, i1, j0, j1 = boxes[q, 0], boxes[q, 1], boxes[q, 2], boxes[q, 3]
        height, width = i1 - i0 + 1, j1 - j0 + 1
        data = np.empty((height, width))  # border pixels repeated beyond the picture's
        for i in range(height):
            source = min(max(i0 + i, 0), coverage.shape[0] - 1)
            for j in range(width):
                data[i, j] = coverage[source, min(max(j0 + j, 0), coverage.shape[1] - 1)]
        local = np.empty((start[q + 1] - start[q], 2))
        slot = -1
        for t in range(local.shape[0]):
            k = members[start[q] + t]
            local[t, 0] = centres[k, 0]
            local[t, 1] = centres[k, 1]
            if k == which[q]:
                slot = t
        held = np.array([t for t in range(local.shape[0]) if t != slot], dtype=np.int64)
        moving = np.array([slot], dtype=np.int64)
        x0, y0 = float(j0), float(i0)
        best, arg, full = stamp_fixed(local, held, radius, height, width, x0, y0)
        if values.shape[0] > 0:
            distance, nearest = nearest_fixed(local, held, values, step, height, width, x0, y0)
        else:
            distance = np.full((1, 1), np.inf)
            nearest = np.full((1, 1), -1, dtype=np.int64)
        n_inner = max(height - 2 * pad, 0) * max(width - 2 * pad, 0)
        none = np.zeros(n_inner, dtype=np.bool_)
        # with the disc: stamped into the held discs' buffers in place and unstamped after
        # (as stamping them on copies, the same values); then without it, on them
        _stamp_logged(local, moving, radius, best, arg, full, x0, y0, log)
        with_cost, plain = _screen_misfit(
            data,
            local,
            moving,
            kernel,
            values,
            step,
            x0,
            y0,
            pad,
            best,
            full,
            distance,
            nearest,
            none,
        )
        _unstamp(best, arg, full, log)
        band = np.zeros(n_inner, dtype=np.bool_)
        inner_w = max(width - 2 * pad, 0)
        for i in range(pad, height - pad):
            for j in range(pad, width - pad):
                band[(i - pad) * inner_w + (j - pad)] = plain[i, j] < DEEP_INTERIOR
        without_cost, _ = _screen_misfit(
            data,
            local,
            moving[:0],
            kernel,
            values,
            step,
            x0,
            y0,
            pad,
            best,
            full,
            distance,
            nearest,
            band,
        )
        out[q] = without_cost - with_cost
    return out


@numba.njit(cache=True)
def _screen_misfit(
    data,
    centres,
    moving,
    kernel,
    values,
    step,
    x0,
    y0,
    pad,
    best,
    full,
    distance,
    nearest,
    band0,
):  # pragma: no cover - numba
    """The misfit and the blurred discs (inside the margin ``pad``) from buffers already
    stamped with every disc of the model."""
    height, width = data.shape
    area = _window_area(best, full, 0, height - 1, 0, width - 1)
    plain = _blur_window(area, kernel, pad, height - pad, pad, width - pad)
    delta, _, _ = _profile_term(
        centres, moving, values, step, distance, nearest, height, width, x0, y0
    )
    cost, _, _ = _band_residual(data, plain, delta, band0, pad)
    return cost, plain


def removal_screens(coverage, centres, tree, which, radius, sigma, profile=None) -> np.ndarray:
    """``Crop(..., centres[k : k + 1], ...).misfit`` of the discs without ``k``, less that
    with it, for every ``k`` of ``which`` (the same crops and pixels as :class:`Crop`; one
    compiled call)."""
    which = np.asarray(which, dtype=np.int64)
    if len(which) == 0:
        return np.zeros(0)
    centres = _c(centres)
    height, width = coverage.shape
    margin = radius + 4.0 * sigma + 6.0
    focus = centres[which]
    low = np.floor(focus - margin).astype(np.int64)
    high = np.ceil(focus + margin).astype(np.int64)
    boxes = np.column_stack(_crop_box((height, width), low.T, high.T)).astype(np.int64)
    side = high - low
    reach = 0.5 * np.hypot(side[:, 0], side[:, 1]) + radius + 1.0
    if profile is not None:
        reach = reach + (profile.reach - radius)
    found = tree.query_ball_point(0.5 * (low + high), reach)
    start = np.zeros(len(which) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(f) for f in found])
    members = np.fromiter(itertools.chain.from_iterable(found), np.int64, int(start[-1]))
    values = np.zeros(0) if profile is None else profile.values
    step = 1.0 if profile is None else float(profile.step)
    pad = math.ceil(3.0 * sigma) + 1
    return _removal_screens(
        np.ascontiguousarray(coverage, dtype=np.float64),
        centres,
        which,
        boxes,
        start,
        members,
        float(radius),
        gaussian_kernel(sigma),
        values,
        step,
        pad,
    )

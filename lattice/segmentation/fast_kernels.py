"""Numba kernels of the soft disc-union model fitted to post pictures.

The picture, flattened and normalised to a coverage map ``c(p)`` (0 on the free space, 1 on
the posts), is modelled as the union of equal discs of radius ``R`` whose edges are blurred
into an error-function step of width ``s`` (PSF and pixel box together):

    c_i(p) = Phi((R - |p - x_i|) / s),      M(p) = 1 - prod_i (1 - c_i(p)).

The union is kept as ``L(p) = sum_i log(1 - c_i(p))`` so that adding, moving or removing
one disc touches only its own patch. Centres are refined disc by disc (block Gauss-Seidel
with a damped 2 x 2 Gauss-Newton step and a cost check), which no library does on a
product model of thousands of overlapping discs without building a dense Jacobian: hence
hand-written kernels. Pixel ``(row i, column j)`` is centred on ``(x, y) = (j, i)``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
_LOG_FLOOR = -50.0  # log(1 - c) inside a disc: deep enough that exp() of it is zero
_BAND = 4.0  # edge half-width in units of s beyond which a disc is a hard step
_TABLE_STEPS = 8192  # samples of the edge profile over u in [-_BAND, _BAND]
# log of the other discs' free factor below which a pixel is covered: a disc's change moves
# the model there by less than 1e-12 (squared-residual changes below 1e-12 per pixel)
_NEGLIGIBLE_LOG = math.log(1e-12)
# in a disc's edge band its own log(1 - c) is >= log Phi(-_BAND) = -10.4: a pixel whose L is
# below this holds the other discs' free factor below 1e-12
_COVERED_IN_BAND = _NEGLIGIBLE_LOG - 10.5


def _edge_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``log Phi(u)``, ``Phi(u)`` and ``phi(u)`` sampled on ``u = (d - R) / s`` in the band.

    The kernels interpolate these linearly (error < 1e-7) instead of calling ``erfc``,
    ``log`` and ``exp`` at every pixel of every disc: that was most of the fitting time.
    """
    from scipy.special import log_ndtr, ndtr

    u = np.linspace(-_BAND, _BAND, _TABLE_STEPS + 1)
    log_phi = np.maximum(log_ndtr(u), _LOG_FLOOR)
    return log_phi, ndtr(u), _INV_SQRT_2PI * np.exp(-0.5 * u * u)


_LOG_CDF, _CDF, _PDF = _edge_tables()
_TABLE_SCALE = _TABLE_STEPS / (2.0 * _BAND)


@numba.njit(cache=True, inline="always")
def _norm(dx, dy):  # pragma: no cover - numba
    """``|(dx, dy)|``: ``math.hypot`` guards against overflow, which pixel offsets never
    reach, at 2.5x the cost of the square root (most of the kernels' time is distances)."""
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True, inline="always")
def _span(x, dy, reach, j0, j1):  # pragma: no cover - numba
    """The columns of ``j0..j1`` in a row ``dy`` from a centre at column ``x`` that may lie
    within ``reach`` of it (one pixel of slack each side; empty when none): the kernels
    skip the corners of a disc's box, where every pixel is beyond its edge band."""
    left = reach * reach - dy * dy
    if left < 0.0:
        return j1 + 1, j0 - 1  # empty, and neutral in a min / max union of two spans
    half = math.sqrt(left)
    return max(j0, math.floor(x - half) - 1), min(j1, math.ceil(x + half) + 1)


@numba.njit(cache=True, inline="always")
def _table(values, u):  # pragma: no cover - numba
    """Linear interpolation of a band table at ``u`` in ``[-_BAND, _BAND]``."""
    position = (u + _BAND) * _TABLE_SCALE
    index = min(int(position), _TABLE_STEPS - 1)
    fraction = position - index
    return values[index] + fraction * (values[index + 1] - values[index])


@numba.njit(cache=True, inline="always")
def _log_free(d, radius, s):  # pragma: no cover - numba
    """log(1 - c_i) = log Phi((d - R) / s), exactly 0 beyond the band and floored inside.

    The cut at ``|d - R| = 4 s`` (an error of 3e-5 in coverage) lets every kernel skip
    pixels away from an edge and still add up the same ``L``.
    """
    if d - radius > _BAND * s:
        return 0.0
    if radius - d > _BAND * s:
        return _LOG_FLOOR
    return _table(_LOG_CDF, (d - radius) / s)


@numba.njit(cache=True, inline="always")
def _free(d, radius, s):  # pragma: no cover - numba
    """1 - c_i = Phi((d - R) / s) from the table (1 beyond the band, 0 inside)."""
    if d - radius > _BAND * s:
        return 1.0
    if radius - d > _BAND * s:
        return 0.0
    return _table(_CDF, (d - radius) / s)


@numba.njit(cache=True, inline="always")
def _log_and_free(d, radius, s):  # pragma: no cover - numba
    """``(_log_free, _free)`` of one distance, its band test taken once (the sweep keeps
    both for a disc's trial moves)."""
    if d - radius > _BAND * s:
        return 0.0, 1.0
    if radius - d > _BAND * s:
        return _LOG_FLOOR, 0.0
    u = (d - radius) / s
    return _table(_LOG_CDF, u), _table(_CDF, u)


@numba.njit(cache=True, inline="always")
def _covered(log_free):  # pragma: no cover - numba
    """``1 - exp(L)``, without the exponential where it is exact anyway: 0 where ``L`` is 0
    (free space) and 1 where ``exp(L)`` is below half a unit of the last place of 1
    (``L < -40``: exp(L) < 4.3e-18 < 2**-54), which is most of a picture's pixels."""
    if log_free == 0.0:
        return 0.0
    if log_free < -40.0:
        return 1.0
    return 1.0 - math.exp(log_free)


@numba.njit(cache=True)
def _bounds(x, y, reach, height, width):  # pragma: no cover - numba
    j0 = max(0, math.floor(x - reach))
    j1 = min(width - 1, math.ceil(x + reach))
    i0 = max(0, math.floor(y - reach))
    i1 = min(height - 1, math.ceil(y + reach))
    return i0, i1, j0, j1


@numba.njit(cache=True)
def log_free_map(centres, active, radius, s, height, width):  # pragma: no cover - numba
    """``L(p) = sum_i log(1 - c_i(p))`` over the active discs."""
    out = np.zeros((height, width), dtype=np.float64)
    reach = radius + _BAND * s + 1.0
    for k in range(centres.shape[0]):
        if not active[k]:
            continue
        x = centres[k, 0]
        y = centres[k, 1]
        i0, i1, j0, j1 = _bounds(x, y, reach, height, width)
        for i in range(i0, i1 + 1):
            first, last = _span(x, i - y, radius + _BAND * s, j0, j1)
            for j in range(first, last + 1):
                out[i, j] += _log_free(_norm(j - x, i - y), radius, s)
    return out


@numba.njit(cache=True)
def sweep_centres(centres, active, radius, s, cobs, logfree, order, damping, max_step):
    """One Gauss-Seidel sweep of damped Gauss-Newton steps on each disc centre.

    Updates ``centres`` and ``logfree`` in place; returns the accepted shift of each disc.
    """  # pragma: no cover - numba
    height, width = cobs.shape
    reach = radius + _BAND * s + 1.0
    band = _BAND * s
    shifts = np.zeros(centres.shape[0])
    # the pixels a trial move changes and by how much, so that an accepted move is applied
    # without recomputing it (the box of _cost_change at the largest step)
    side = 2 * math.ceil(reach + 0.5 * max_step) + 3
    rows = np.empty(side * side, dtype=np.int64)
    cols = np.empty(side * side, dtype=np.int64)
    deltas = np.empty(side * side)
    # each pixel's distance from the disc's centre and the disc's log(1 - c) and 1 - c there,
    # taken for the normal equations and read again by the trial moves (the box of _bounds
    # at ``reach``: at most ``box`` on a side)
    box = 2 * math.ceil(reach) + 2
    known = np.empty((box * box, 3))
    row_first = np.empty(box, dtype=np.int64)
    row_last = np.empty(box, dtype=np.int64)
    for k in order:
        if not active[k]:
            continue
        x = centres[k, 0]
        y = centres[k, 1]
        i0, i1, j0, j1 = _bounds(x, y, reach, height, width)
        a00 = 0.0
        a01 = 0.0
        a11 = 0.0
        b0 = 0.0
        b1 = 0.0
        for i in range(i0, i1 + 1):
            first, last = _span(x, i - y, radius + band, j0, j1)
            row_first[i - i0] = first
            row_last[i - i0] = last
            for j in range(first, last + 1):
                dx = j - x
                dy = i - y
                d = _norm(dx, dy)
                own_log, own_free = _log_and_free(d, radius, s)
                at = (i - i0) * box + j - j0
                known[at, 0] = d
                known[at, 1] = own_log
                known[at, 2] = own_free
                if abs(d - radius) > band or d < 1e-9:
                    continue
                if logfree[i, j] < _COVERED_IN_BAND:
                    continue  # another disc covers the pixel: no slope of this one shows
                free = math.exp(logfree[i, j])
                resid = cobs[i, j] - (1.0 - free)
                # the other discs' free factor, and the disc's own edge slope
                g = free / own_free * _table(_PDF, (d - radius) / s) / s
                jx = g * dx / d
                jy = g * dy / d
                a00 += jx * jx
                a01 += jx * jy
                a11 += jy * jy
                b0 += jx * resid
                b1 += jy * resid
        a00d = a00 * (1.0 + damping) + 1e-9
        a11d = a11 * (1.0 + damping) + 1e-9
        det = a00d * a11d - a01 * a01
        if det <= 0.0:
            continue
        step_x = (a11d * b0 - a01 * b1) / det
        step_y = (a00d * b1 - a01 * b0) / det
        norm = math.hypot(step_x, step_y)
        if norm > max_step:
            step_x *= max_step / norm
            step_y *= max_step / norm
        for _trial in range(4):
            change, n_changed = _cost_change(
                x,
                y,
                x + step_x,
                y + step_y,
                radius,
                s,
                cobs,
                logfree,
                rows,
                cols,
                deltas,
                known,
                box,
                i0,
                i1,
                j0,
                row_first,
                row_last,
            )
            if change < 0.0:
                for t in range(n_changed):
                    logfree[rows[t], cols[t]] += deltas[t]
                centres[k, 0] = x + step_x
                centres[k, 1] = y + step_y
                shifts[k] = math.hypot(step_x, step_y)
                break
            step_x *= 0.5
            step_y *= 0.5
    return shifts


@numba.njit(cache=True)
def _cost_change(
    x0, y0, x1, y1, radius, s, cobs, logfree, rows, cols, deltas, known, box, k0, k1, l0, kf, kl
):  # pragma: no cover - numba
    """Change of the squared residual when one disc moves from ``(x0, y0)`` to
    ``(x1, y1)``, and the number of pixels of ``L`` it changes (their rows, columns and
    changes written into ``rows``, ``cols``, ``deltas``).

    ``known``: the distances from ``(x0, y0)`` and the disc's ``log(1 - c)`` and ``1 - c``
    there, already taken, of the pixels of rows ``k0..k1`` and columns
    ``kf[i - k0]..kl[i - k0]``, at row ``(i - k0) * box + j - l0``."""
    height, width = cobs.shape
    reach = radius + _BAND * s + 1.0
    i0, i1, j0, j1 = _bounds(
        0.5 * (x0 + x1), 0.5 * (y0 + y1), reach + 0.5 * math.hypot(x1 - x0, y1 - y0), height, width
    )
    change = 0.0
    n = 0
    band = _BAND * s
    for i in range(i0, i1 + 1):
        first0, last0 = _span(x0, i - y0, radius + band, j0, j1)
        first1, last1 = _span(x1, i - y1, radius + band, j0, j1)
        known_first, known_last = (kf[i - k0], kl[i - k0]) if k0 <= i <= k1 else (1, 0)
        for j in range(min(first0, first1), max(last0, last1) + 1):
            if known_first <= j <= known_last:
                at = (i - k0) * box + j - l0
                d0, lg0, free0 = known[at, 0], known[at, 1], known[at, 2]
            else:
                d0 = _norm(j - x0, i - y0)
                lg0, free0 = _log_and_free(d0, radius, s)
            d1 = _norm(j - x1, i - y1)
            if (d0 - radius > band and d1 - radius > band) or (
                radius - d0 > band and radius - d1 > band
            ):
                continue  # outside both edges, or inside both: the model is unchanged
            lg1 = _log_free(d1, radius, s)
            if lg0 == lg1:
                continue
            rows[n], cols[n], deltas[n] = i, j, lg1 - lg0
            n += 1
            if logfree[i, j] - lg0 < _NEGLIGIBLE_LOG:
                continue  # another disc covers the pixel: the model stays 1 there
            # one exp per pixel: the other discs' free factor, times this disc's before/after
            others = math.exp(logfree[i, j] - lg0)
            m0 = 1.0 - others * free0
            m1 = 1.0 - others * _free(d1, radius, s)
            r0 = cobs[i, j] - m0
            r1 = cobs[i, j] - m1
            change += r1 * r1 - r0 * r0
    return change, n


@numba.njit(cache=True)
def removal_cost(k, centres, radius, s, cobs, logfree):  # pragma: no cover - numba
    """Increase of the squared residual if disc ``k`` were removed (negative: remove)."""
    height, width = cobs.shape
    x = centres[k, 0]
    y = centres[k, 1]
    i0, i1, j0, j1 = _bounds(x, y, radius + _BAND * s + 1.0, height, width)
    change = 0.0
    for i in range(i0, i1 + 1):
        first, last = _span(x, i - y, radius + _BAND * s, j0, j1)
        for j in range(first, last + 1):
            lg = _log_free(_norm(j - x, i - y), radius, s)
            if lg == 0.0 or logfree[i, j] - lg < _NEGLIGIBLE_LOG:
                continue  # outside the disc, or covered by another disc with or without it
            m0 = _covered(logfree[i, j])
            m1 = _covered(logfree[i, j] - lg)
            r0 = cobs[i, j] - m0
            r1 = cobs[i, j] - m1
            change += r1 * r1 - r0 * r0
    return change


@numba.njit(cache=True)
def removal_costs(centres, radius, s, cobs, logfree):  # pragma: no cover - numba
    """:func:`removal_cost` of every disc."""
    out = np.empty(centres.shape[0])
    for k in range(centres.shape[0]):
        out[k] = removal_cost(k, centres, radius, s, cobs, logfree)
    return out


@numba.njit(cache=True)
def add_disc(x, y, radius, s, logfree, sign):  # pragma: no cover - numba
    """Add (sign = +1) or remove (sign = -1) one disc from ``logfree`` in place."""
    height, width = logfree.shape
    i0, i1, j0, j1 = _bounds(x, y, radius + _BAND * s + 1.0, height, width)
    for i in range(i0, i1 + 1):
        first, last = _span(x, i - y, radius + _BAND * s, j0, j1)
        for j in range(first, last + 1):
            logfree[i, j] += sign * _log_free(_norm(j - x, i - y), radius, s)


@numba.njit(cache=True)
def add_discs(centres, radius, s, logfree, sign):  # pragma: no cover - numba
    """:func:`add_disc` of every row of ``centres``."""
    for k in range(centres.shape[0]):
        add_disc(centres[k, 0], centres[k, 1], radius, s, logfree, sign)


@numba.njit(cache=True)
def prune(centres, active, order, radius, s, cobs, logfree, threshold, costs):  # pragma: no cover
    """Drop, in ``order``, every disc whose removal costs less than ``threshold``.

    ``costs``: :func:`removal_costs` on this ``logfree``; a disc's cost is recomputed only
    when a disc whose box meets its box was removed before it (elsewhere it is the same
    number)."""
    removed = 0
    reach = radius + _BAND * s + 1.0
    cell = 2.0 * reach + 2.0  # farther apart than this, two discs' boxes never meet
    n = centres.shape[0]
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for k in range(n):
        x0, x1 = min(x0, centres[k, 0]), max(x1, centres[k, 0])
        y0, y1 = min(y0, centres[k, 1]), max(y1, centres[k, 1])
    ncx = int((x1 - x0) / cell) + 1 if n else 1
    ncy = int((y1 - y0) / cell) + 1 if n else 1
    cells = np.empty(n, dtype=np.int64)
    count = np.zeros(ncx * ncy + 1, dtype=np.int64)
    for k in range(n):
        cells[k] = int((centres[k, 1] - y0) / cell) * ncx + int((centres[k, 0] - x0) / cell)
        count[cells[k] + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for k in range(n):
        members[fill[cells[k]]] = k
        fill[cells[k]] += 1
    stale = np.zeros(n, dtype=np.bool_)
    for k in order:
        if not active[k]:
            continue
        cost = costs[k]
        if stale[k]:
            cost = removal_cost(k, centres, radius, s, cobs, logfree)
        if cost < threshold:
            add_disc(centres[k, 0], centres[k, 1], radius, s, logfree, -1.0)
            active[k] = False
            removed += 1
            cx, cy = cells[k] % ncx, cells[k] // ncx
            for gy in range(max(cy - 1, 0), min(cy + 2, ncy)):
                for gx in range(max(cx - 1, 0), min(cx + 2, ncx)):
                    c = gy * ncx + gx
                    for m in range(start[c], start[c + 1]):
                        other = members[m]
                        dx = abs(centres[other, 0] - centres[k, 0])
                        if dx <= cell and abs(centres[other, 1] - centres[k, 1]) <= cell:
                            stale[other] = True
    return removed


@numba.njit(cache=True)
def global_normal_equations(centres, active, radius, s, cobs, logfree):  # pragma: no cover
    """Normal equations of the shared radius ``R`` and edge width ``s`` (2 x 2, and rhs).

    Sums over pixels of ``J J^T`` and ``J r`` with ``J = (dM/dR, dM/ds)``; the per-pixel
    derivatives gather every disc whose edge crosses the pixel.
    """
    height, width = cobs.shape
    jac_r = np.zeros((height, width))
    jac_s = np.zeros((height, width))
    reach = radius + _BAND * s + 1.0
    band = _BAND * s
    for k in range(centres.shape[0]):
        if not active[k]:
            continue
        x = centres[k, 0]
        y = centres[k, 1]
        i0, i1, j0, j1 = _bounds(x, y, reach, height, width)
        for i in range(i0, i1 + 1):
            first, last = _span(x, i - y, radius + band, j0, j1)
            for j in range(first, last + 1):
                d = _norm(j - x, i - y)
                if abs(d - radius) > band:
                    continue
                lg = _log_free(d, radius, s)
                other = math.exp(logfree[i, j] - lg)
                u = (radius - d) / s
                phi = other * _table(_PDF, u)  # phi is even: the table of (d - R) / s serves
                jac_r[i, j] += phi / s
                jac_s[i, j] -= phi * u / s
    normal = np.zeros((2, 2))
    rhs = np.zeros(2)
    for i in range(height):
        for j in range(width):
            if jac_r[i, j] == 0.0 and jac_s[i, j] == 0.0:
                continue
            resid = cobs[i, j] - _covered(logfree[i, j])
            normal[0, 0] += jac_r[i, j] * jac_r[i, j]
            normal[0, 1] += jac_r[i, j] * jac_s[i, j]
            normal[1, 1] += jac_s[i, j] * jac_s[i, j]
            rhs[0] += jac_r[i, j] * resid
            rhs[1] += jac_s[i, j] * resid
    normal[1, 0] = normal[0, 1]
    return normal, rhs


@numba.njit(cache=True)
def radius_steps(centres, active, radius, s, cobs, logfree):  # pragma: no cover - numba
    """One Gauss-Newton step of each disc's own radius, others fixed: (step, weight)."""
    height, width = cobs.shape
    n = centres.shape[0]
    steps = np.full(n, np.nan)
    weights = np.zeros(n)
    reach = radius + _BAND * s + 1.0
    band = _BAND * s
    for k in range(n):
        if not active[k]:
            continue
        x = centres[k, 0]
        y = centres[k, 1]
        i0, i1, j0, j1 = _bounds(x, y, reach, height, width)
        a = 0.0
        b = 0.0
        for i in range(i0, i1 + 1):
            first, last = _span(x, i - y, radius + band, j0, j1)
            for j in range(first, last + 1):
                d = _norm(j - x, i - y)
                if abs(d - radius) > band:
                    continue
                lg = _log_free(d, radius, s)
                other = math.exp(logfree[i, j] - lg)
                u = (radius - d) / s
                jr = other * _INV_SQRT_2PI * math.exp(-0.5 * u * u) / s
                resid = cobs[i, j] - _covered(logfree[i, j])
                a += jr * jr
                b += jr * resid
        if a > 0.0:
            steps[k] = b / a
            weights[k] = a
    return steps, weights


@numba.njit(cache=True)
def squared_residual(cobs, logfree):  # pragma: no cover - numba
    total = 0.0
    height, width = cobs.shape
    for i in range(height):
        for j in range(width):
            r = cobs[i, j] - _covered(logfree[i, j])
            total += r * r
    return total


@numba.njit(cache=True)
def split_gains(
    centres, active, radius, s, cobs, logfree, deltas, threshold, n_axes
):  # pragma: no cover - numba
    """Best replacement of each disc by two at ``x -+ delta e``: (gain, delta, ex, ey).

    Two posts closer than a fraction of their radius look like one slightly elongated
    disc; one fitted disc between them leaves positive residual at both ends of the pair
    axis. ``e`` is the major axis of that positive residual about the centre; the gain is
    the exact decrease of the squared residual for the best ``delta``. Discs with less
    than ``threshold`` of positive residual around them are skipped.
    """
    height, width = cobs.shape
    n = centres.shape[0]
    out = np.zeros((n, 4))
    reach = radius + _BAND * s + 1.0 + deltas.max()
    # a pixel farther than band_of[t] from the edge is beyond the band of both discs
    # displaced by deltas[t] (|d_a - d| <= delta, with slack for the rounding of d)
    band_of = _BAND * s + deltas + 1e-6
    # the residual of a pixel, taken once for every box it lies in (NaN: not taken yet); at
    # rho pi b^2 = 1.1 a pixel lies in 3-7 of the tried discs' boxes (rounds 0-1)
    residual = np.full((height, width), np.nan)
    for k in range(n):
        if not active[k]:
            continue
        x = centres[k, 0]
        y = centres[k, 1]
        i0, i1, j0, j1 = _bounds(x, y, reach, height, width)
        mxx = 0.0
        mxy = 0.0
        myy = 0.0
        mass = 0.0
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                resid = residual[i, j]
                if resid != resid:
                    resid = cobs[i, j] - _covered(logfree[i, j])
                    residual[i, j] = resid
                if resid <= 0.0:
                    continue
                dx = j - x
                dy = i - y
                mass += resid
                mxx += resid * dx * dx
                mxy += resid * dx * dy
                myy += resid * dy * dy
        if mass < threshold:
            continue  # too little unexplained area around this disc to gain from a split
        axis_angle = 0.5 * math.atan2(2.0 * mxy, mxx - myy)
        best = 0.0
        best_delta = 0.0
        best_ex = math.cos(axis_angle)
        best_ey = math.sin(axis_angle)
        n_deltas = deltas.shape[0]
        reach_band = _BAND * s + deltas.max() + 1e-9
        for turn in range(n_axes):
            # the residual's major axis first, then others: in a cluster the neighbours'
            # residual can tilt that axis away from the pair's
            angle = axis_angle + math.pi * turn / n_axes
            ex = math.cos(angle)
            ey = math.sin(angle)
            changes = np.zeros(n_deltas)
            for i in range(i0, i1 + 1):
                first, last = _span(x, i - y, radius + reach_band, j0, j1)
                for j in range(first, last + 1):
                    d = _norm(j - x, i - y)
                    if abs(d - radius) > reach_band:
                        continue  # no edge of the three discs comes here
                    lg = _log_free(d, radius, s)
                    if logfree[i, j] - lg < _NEGLIGIBLE_LOG:
                        continue  # deep inside another disc: no split changes the model here
                    others = math.exp(logfree[i, j] - lg)  # once per pixel, for every delta
                    r0 = cobs[i, j] - (1.0 - others * _free(d, radius, s))
                    for t in range(n_deltas):
                        if abs(d - radius) > band_of[t]:
                            continue  # the pair's discs are both outside or both inside too
                        dx = deltas[t] * ex
                        dy = deltas[t] * ey
                        lga = _log_free(_norm(j - x + dx, i - y + dy), radius, s)
                        lgb = _log_free(_norm(j - x - dx, i - y - dy), radius, s)
                        if lg == lga and lg == lgb and (lg == 0.0 or lg == _LOG_FLOOR):
                            continue  # outside all three, or inside all three
                        m1 = 1.0 - others * math.exp(lga + lgb)
                        r1 = cobs[i, j] - m1
                        changes[t] += r1 * r1 - r0 * r0
            for t in range(n_deltas):
                if -changes[t] > best:
                    best = -changes[t]
                    best_delta = deltas[t]
                    best_ex = ex
                    best_ey = ey
        out[k, 0] = best
        out[k, 1] = best_delta
        out[k, 2] = best_ex
        out[k, 3] = best_ey
    return out


@numba.njit(cache=True)
def local_maxima(image, half, threshold):  # pragma: no cover - numba
    """Pixels above ``threshold`` equal to the maximum of their ``(2 half + 1)^2`` square,
    edges repeated: the peak mask of ``skimage.feature.peak_local_max`` (``min_distance =
    half``, ``mode="nearest"``) without a maximum filter over the whole picture (the gain
    maps exceed their threshold on a few pixels)."""
    height, width = image.shape
    out = np.zeros((height, width), dtype=np.bool_)
    for i in range(height):
        for j in range(width):
            value = image[i, j]
            if not value > threshold:
                continue
            peak = True
            for a in range(max(i - half, 0), min(i + half, height - 1) + 1):
                for b in range(max(j - half, 0), min(j + half, width - 1) + 1):
                    if image[a, b] > value:
                        peak = False
                        break
                if not peak:
                    break
            out[i, j] = peak
    return out


@numba.njit(cache=True)
def spaced_peaks(rows, cols, min_distance, height, width):  # pragma: no cover - numba
    """Greedy spacing of peaks in their order: a peak is kept unless a kept one lies less
    than ``min_distance`` from it in both coordinates (Chebyshev distance), as
    ``skimage``'s ``ensure_spacing`` with ``p_norm=inf`` (its batches keep the same peaks:
    the kept ones of a batch come first in the next). Returns the mask of kept peaks."""
    taken = np.zeros((height, width), dtype=np.bool_)
    keep = np.zeros(rows.shape[0], dtype=np.bool_)
    reach = min_distance - 1
    for q in range(rows.shape[0]):
        i, j = rows[q], cols[q]
        near = False
        for a in range(max(i - reach, 0), min(i + reach, height - 1) + 1):
            for b in range(max(j - reach, 0), min(j + reach, width - 1) + 1):
                if taken[a, b]:
                    near = True
                    break
            if near:
                break
        if not near:
            keep[q] = True
            taken[i, j] = True
    return keep

"""numba kernels of the fast detection engine: trackpy.locate's arithmetic, fused.

Each kernel reproduces one step of :func:`trackpy.locate` (trackpy 0.7, scipy's
``correlate1d``/``uniform_filter1d`` underneath) in the same floating-point operations in
the same order, so the default (float64) results are those of trackpy bit for bit; they
only avoid the full-frame temporaries and the passes over memory between the steps:

- :func:`bandpass_uint`: trackpy.preprocessing.bandpass of an 8/16-bit frame, one row at a
  time: the Gaussian low-pass (zero padding) down the columns then along the row, with
  scipy's summation order for a symmetric kernel (centre term first, then the pairs from
  the outside in); the boxcar as exact integer running sums, truncated after each axis as
  scipy does when it filters an integer array in place (a sum of integers is exact in a
  double, and the correctly rounded quotient truncates to the exact floor); the
  subtraction and the threshold. Returns the maximum, which the conversion needs.
- :func:`scale_to_int`: trackpy.preprocessing.convert_to_int with the histogram of the
  result, from which the percentile threshold is read exactly.
- :func:`maxima_of_dilation`: the local-maximum test of trackpy.find.grey_dilation on the
  image dilated by OpenCV (same box, same centring for even sizes).
- :func:`refine_centroids`: trackpy.refine.refine_com's numba loop (``_numba_refine_2D_c``):
  the same integer sums, the same masks in the same order, with the minmass cut applied
  before the characterisation (which changes nothing but the cost).
- :func:`background_sums`: the count, sum and sum of squares of the raw pixels outside the
  dilated features (trackpy.uncertainty.measure_noise), exact in integers.

With a float32 low-pass (``precision="float32"``) the same code runs in single precision:
the values then differ from trackpy's by ~1e-7 relative, enough to flip the integer
truncation of a few band-pass pixels and so, rarely, a candidate.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.extending import overload


def _as(value, like):  # pragma: no cover - replaced by the overload in numba code
    """``value`` in the float type of ``like`` (float32 or float64), in numba code."""
    return type(like)(value)


@overload(_as)
def _as_overload(value, like):
    if like == types.float32:
        return lambda value, like: np.float32(value)
    return lambda value, like: np.float64(value)


#: Half-width of the Gaussian kernels the unrolled band-pass takes (sigma <= 1.1 at
#: trackpy's truncation of 4 sigma); wider kernels take the general loop.
UNROLLED_HALF_WIDTH = 4


def bandpass_uint(image, kernel_y, kernel_x, size_y, size_x, threshold, out):
    """trackpy's band-pass of an unsigned-integer frame into ``out``; returns ``out.max()``.

    ``kernel_y``, ``kernel_x``: odd, symmetric Gaussian kernels (trackpy.masks.
    gaussian_kernel; ``[1.0]`` for no smoothing), in the float type of ``out``.
    ``size_y``, ``size_x``: boxcar sizes (odd). ``threshold``: the band-pass floor.
    Box sums are int32: the caller checks ``(width + size_x) * max pixel < 2**31``.

    Kernels of half-width up to :data:`UNROLLED_HALF_WIDTH` are padded with zero weights
    on the outside and run unrolled: scipy adds the outermost pairs right after the
    centre term, and adding ``0 * pair`` there leaves every sum unchanged to the bit.
    """
    half = max(len(kernel_y), len(kernel_x)) // 2
    if half <= UNROLLED_HALF_WIDTH:
        width = 2 * UNROLLED_HALF_WIDTH + 1
        return _bandpass_unrolled(
            image,
            _pad_kernel(kernel_y, width),
            _pad_kernel(kernel_x, width),
            size_y,
            size_x,
            threshold,
            out,
        )
    return _bandpass_general(image, kernel_y, kernel_x, size_y, size_x, threshold, out)


def _pad_kernel(kernel: np.ndarray, length: int) -> np.ndarray:
    padded = np.zeros(length, kernel.dtype)
    start = (length - len(kernel)) // 2
    padded[start : start + len(kernel)] = kernel
    return padded


@numba.njit(cache=True, nogil=True, inline="always")
def _floor_quotient(total, size, inverse):  # pragma: no cover - numba
    """``floor(total / size)`` for integers 0 <= total < 2**50 held in doubles, exactly
    (what scipy's truncation of ``total / size`` gives), without a division: the product
    with the rounded inverse is within one of the quotient, and the products with
    ``size`` are exact."""
    q = np.floor(total * inverse)
    q = q + 1.0 if (q + 1.0) * size <= total else q
    return q - 1.0 if q * size > total else q


@numba.njit(cache=True, nogil=True)
def _box_row(column, mean_y, scratch, sums, size_y, half_bx):  # pragma: no cover - numba
    """Column means of the running column sums (truncated), then their row sums over the
    box with the edges repeated, into ``sums`` (exact integers)."""
    width = column.shape[0]
    inverse_y = 1.0 / size_y
    for j in range(width):
        mean_y[j] = np.int32(_floor_quotient(np.float64(column[j]), size_y, inverse_y))
    size_x = 2 * half_bx + 1
    if size_x <= 16:
        # Small boxes: shifted vector additions (a running sum is one long chain of
        # dependent additions).
        edged = scratch[: width + 2 * half_bx]
        for k in range(half_bx):
            edged[k] = mean_y[0]
            edged[half_bx + width + k] = mean_y[width - 1]
        for j in range(width):
            edged[half_bx + j] = mean_y[j]
        for j in range(width):
            sums[j] = edged[j]
        for k in range(1, size_x):
            shifted = edged[k : k + width]
            for j in range(width):
                sums[j] += shifted[j]
        return
    prefix = scratch
    total = np.int32(0)
    prefix[0] = 0
    for k in range(half_bx):
        total += mean_y[0]
        prefix[k + 1] = total
    for k in range(width):
        total += mean_y[k]
        prefix[half_bx + k + 1] = total
    for k in range(half_bx):
        total += mean_y[width - 1]
        prefix[half_bx + width + k + 1] = total
    for j in range(width):
        sums[j] = prefix[j + size_x] - prefix[j]


@numba.njit(cache=True, nogil=True)
def _largest(values):  # pragma: no cover - numba
    peak = 0.0
    for value in values:
        peak = max(peak, value)
    return peak


@numba.njit(cache=True, nogil=True)
def _start_columns(image, column, half_by):  # pragma: no cover - numba
    height, width = image.shape
    for d in range(-half_by, half_by + 1):
        source = image[min(max(d, 0), height - 1)]
        for j in range(width):
            column[j] += source[j]


@numba.njit(cache=True, nogil=True)
def _advance_columns(image, column, i, half_by):  # pragma: no cover - numba
    height, width = image.shape
    added = image[min(i + half_by + 1, height - 1)]
    removed = image[max(i - half_by, 0)]
    for j in range(width):
        column[j] += np.int32(added[j]) - np.int32(removed[j])


@numba.njit(cache=True, nogil=True)
def _bandpass_unrolled(image, ky, kx, size_y, size_x, threshold, out):  # pragma: no cover
    """:func:`bandpass_uint` for 9-tap kernels (zero-padded), sums held in registers."""
    height, width = image.shape
    zeros = np.zeros(width, image.dtype)
    padded = np.zeros(width + 8, out.dtype)
    half_by = size_y // 2
    half_bx = size_x // 2
    inverse_x = 1.0 / size_x
    column = np.zeros(width, np.int32)
    _start_columns(image, column, half_by)
    mean_y = np.empty(width, np.int32)
    scratch = np.zeros(width + 2 * half_bx + 1, np.int32)
    box_sums = np.empty(width, np.int32)
    # Weights in locals: loads from an array that a store might alias are not hoisted.
    y0, y1, y2, y3, y4 = ky[0], ky[1], ky[2], ky[3], ky[4]
    x0, x1, x2, x3, x4 = kx[0], kx[1], kx[2], kx[3], kx[4]
    peaks = np.zeros(width, out.dtype)
    for i in range(height):
        _box_row(column, mean_y, scratch, box_sums, size_y, half_bx)
        # Rows outside the frame are zeros (scipy's constant mode): (0 + x) * w = x * w.
        u4 = image[i - 4] if i >= 4 else zeros
        u3 = image[i - 3] if i >= 3 else zeros
        u2 = image[i - 2] if i >= 2 else zeros
        u1 = image[i - 1] if i >= 1 else zeros
        d1 = image[i + 1] if i + 1 < height else zeros
        d2 = image[i + 2] if i + 2 < height else zeros
        d3 = image[i + 3] if i + 3 < height else zeros
        d4 = image[i + 4] if i + 4 < height else zeros
        centre = image[i]
        for j in range(width):
            acc = _as(centre[j], y0) * y4
            acc += _as(np.int32(u4[j]) + np.int32(d4[j]), y0) * y0
            acc += _as(np.int32(u3[j]) + np.int32(d3[j]), y0) * y1
            acc += _as(np.int32(u2[j]) + np.int32(d2[j]), y0) * y2
            acc += _as(np.int32(u1[j]) + np.int32(d1[j]), y0) * y3
            padded[4 + j] = acc
        target = out[i]
        for j in range(width):
            acc = padded[4 + j] * x4
            acc += (padded[j] + padded[j + 8]) * x0
            acc += (padded[j + 1] + padded[j + 7]) * x1
            acc += (padded[j + 2] + padded[j + 6]) * x2
            acc += (padded[j + 3] + padded[j + 5]) * x3
            box = _floor_quotient(np.float64(box_sums[j]), size_x, inverse_x)
            value = acc - _as(box, y0)
            target[j] = value if value >= threshold else 0.0
        for j in range(width):  # elementwise (vectorised), reduced once at the end
            a = peaks[j]
            b = target[j]
            peaks[j] = a if a > b else b
        _advance_columns(image, column, i, half_by)
    return _largest(peaks)


@numba.njit(cache=True, nogil=True)
def _bandpass_general(  # pragma: no cover - numba
    image, kernel_y, kernel_x, size_y, size_x, threshold, out
):
    """:func:`bandpass_uint` for kernels of any width."""
    height, width = image.shape
    half_ky = len(kernel_y) // 2
    half_kx = len(kernel_x) // 2
    padded = np.zeros(width + 2 * half_kx, out.dtype)
    lowpass = np.empty(width, out.dtype)
    half_by = size_y // 2
    half_bx = size_x // 2
    inverse_x = 1.0 / size_x
    column = np.zeros(width, np.int32)
    _start_columns(image, column, half_by)
    mean_y = np.empty(width, np.int32)
    scratch = np.zeros(width + 2 * half_bx + 1, np.int32)
    box_sums = np.empty(width, np.int32)
    peaks = np.zeros(width, out.dtype)
    for i in range(height):
        _box_row(column, mean_y, scratch, box_sums, size_y, half_bx)
        line = padded[half_kx : half_kx + width]
        source = image[i]
        for j in range(width):
            line[j] = source[j] * kernel_y[half_ky]
        for k in range(half_ky, 0, -1):
            weight = kernel_y[half_ky - k]
            top = i - k
            bottom = i + k
            if top >= 0 and bottom < height:
                above = image[top]
                below = image[bottom]
                for j in range(width):
                    line[j] += (np.float64(above[j]) + np.float64(below[j])) * weight
            elif top >= 0 or bottom < height:
                alone = image[top] if top >= 0 else image[bottom]
                for j in range(width):
                    line[j] += np.float64(alone[j]) * weight
        for j in range(width):
            lowpass[j] = line[j] * kernel_x[half_kx]
        for k in range(half_kx, 0, -1):
            weight = kernel_x[half_kx - k]
            left = padded[half_kx - k : half_kx - k + width]
            right = padded[half_kx + k : half_kx + k + width]
            for j in range(width):
                lowpass[j] += (left[j] + right[j]) * weight
        target = out[i]
        for j in range(width):
            box = _floor_quotient(np.float64(box_sums[j]), size_x, inverse_x)
            value = lowpass[j] - box
            target[j] = value if value >= threshold else 0.0
        for j in range(width):  # elementwise (vectorised), reduced once at the end
            a = peaks[j]
            b = target[j]
            peaks[j] = a if a > b else b
        _advance_columns(image, column, i, half_by)
    return _largest(peaks)


@numba.njit(cache=True, nogil=True)
def scale_to_int(image, scale, out, histogram):  # pragma: no cover - numba
    """``out = (scale * image).astype(out.dtype)`` for image >= 0 (truncation, as numpy),
    counting the values into ``histogram`` on the way (for the percentile threshold).

    ``histogram`` has 8 bins beyond the pixel range: zeros, the commonest value, are
    spread over them by column so that consecutive increments of one bin do not wait on
    each other; bin 0 gets their total at the end.
    """
    height, width = image.shape
    top = histogram.shape[0] - 8
    for i in range(height):
        source = image[i]
        target = out[i]
        for j in range(width):
            target[j] = scale * source[j]
        for j in range(width):
            value = np.int64(target[j])
            histogram[value if value != 0 else top + (j & 7)] += 1
    for k in range(8):
        histogram[0] += histogram[top + k]
        histogram[top + k] = 0


@numba.njit(cache=True, nogil=True)
def maxima_of_dilation(image, dilation, threshold, margin_y, margin_x):  # pragma: no cover
    """trackpy.find.grey_dilation's local maxima (``precise=False``): (row, col) of the
    pixels equal to their grey dilation and above ``threshold`` (of the image's integer
    type), outside the margins, in row-major order (np.where's). Flags are computed
    branch-free (a pixel above the threshold is a coin flip for a branch predictor),
    then the sparse flags are scanned."""
    height, width = image.shape
    flags = np.zeros(width, np.uint8)
    capacity = 4 * width
    rows = np.empty(capacity, np.int64)
    cols = np.empty(capacity, np.int64)
    n = 0
    for i in range(margin_y, height - margin_y):
        row = image[i]
        dilated = dilation[i]
        for j in range(width):
            value = row[j]
            flags[j] = (value > threshold) & (value == dilated[j])
        if n + width > capacity:
            capacity = 2 * capacity + width
            rows_grown = np.empty(capacity, np.int64)
            cols_grown = np.empty(capacity, np.int64)
            rows_grown[:n] = rows[:n]
            cols_grown[:n] = cols[:n]
            rows, cols = rows_grown, cols_grown
        for j in range(margin_x, width - margin_x):
            if flags[j]:
                rows[n] = i
                cols[n] = j
                n += 1
    found = np.empty((n, 2), np.int64)
    found[:, 0] = rows[:n]
    found[:, 1] = cols[:n]
    return found


@numba.njit(cache=True, nogil=True)
def refine_centroids(
    raw_image,
    image,
    radius_y,
    radius_x,
    coords,
    max_iterations,
    shift_thresh,
    mask_y,
    mask_x,
    r2_mask,
    cos_mask,
    sin_mask,
    scale,
    minmass,
    characterize,
):  # pragma: no cover - numba
    """trackpy's centre-of-mass refinement of ``coords`` (int, rows of (y, x)).

    Returns ``(results, kept)``: rows ``y, x, mass, size, ecc, signal, raw_mass`` of the
    candidates whose ``mass / scale > minmass`` (the others would be dropped by
    trackpy.locate's minmass cut; they never remove a brighter feature in where_close),
    and the indices of those candidates.
    """
    n_coords = coords.shape[0]
    n_mask = mask_y.shape[0]
    # The mask as one span of columns per row: [span_start, span_stop) in row dy.
    span_start = np.full(2 * radius_y + 1, 2 * radius_x + 1, np.int64)
    span_stop = np.zeros(2 * radius_y + 1, np.int64)
    for m in range(n_mask):
        span_start[mask_y[m]] = min(span_start[mask_y[m]], mask_x[m])
        span_stop[mask_y[m]] = max(span_stop[mask_y[m]], mask_x[m] + 1)
    height, width = image.shape
    upper_y = height - radius_y - 1
    upper_x = width - radius_x - 1
    results = np.empty((n_coords, 7), np.float64)
    kept = np.empty(n_coords, np.int64)
    n = 0
    for feature in range(n_coords):
        coord_y = coords[feature, 0]
        coord_x = coords[feature, 1]
        square_y = coord_y - radius_y
        square_x = coord_x - radius_x
        mass = 0.0
        cm_y = 0.0
        cm_x = 0.0
        for _ in range(max_iterations):
            square_y = coord_y - radius_y
            square_x = coord_x - radius_x
            # Integer sums: exact in any order, so row by row over the mask's spans.
            sum_y = 0
            sum_x = 0
            sum_mass = 0
            for dy in range(2 * radius_y + 1):
                row = image[square_y + dy]
                row_mass = 0
                row_x = 0
                for dx in range(span_start[dy], span_stop[dy]):
                    px = np.int64(row[square_x + dx])
                    row_mass += px
                    row_x += px * dx
                sum_mass += row_mass
                sum_x += row_x
                sum_y += row_mass * dy
            mass = float(sum_mass)
            cm_ny = sum_y / mass
            cm_nx = sum_x / mass
            cm_y = cm_ny - radius_y + coord_y
            cm_x = cm_nx - radius_x + coord_x
            off_y = cm_ny - radius_y
            off_x = cm_nx - radius_x
            if abs(off_y) < shift_thresh and abs(off_x) < shift_thresh:
                break
            if off_y > shift_thresh:
                coord_y += 1
            elif off_y < -shift_thresh:
                coord_y -= 1
            if off_x > shift_thresh:
                coord_x += 1
            elif off_x < -shift_thresh:
                coord_x -= 1
            coord_y = min(max(coord_y, radius_y), upper_y)
            coord_x = min(max(coord_x, radius_x), upper_x)
        if not mass / scale > minmass:
            continue
        kept[n] = feature
        results[n, 0] = cm_y
        results[n, 1] = cm_x
        results[n, 2] = mass
        if characterize:
            rg = 0.0
            ecc1 = 0.0
            ecc2 = 0.0
            raw_mass = 0.0
            signal = 0.0
            for m in range(n_mask):
                px = image[square_y + mask_y[m], square_x + mask_x[m]]
                rg += r2_mask[m] * px
                ecc1 += cos_mask[m] * px
                ecc2 += sin_mask[m] * px
                raw_mass += raw_image[square_y + mask_y[m], square_x + mask_x[m]]
                if px > signal:
                    signal = px
            centre = image[square_y + radius_y, square_x + radius_x]
            results[n, 3] = np.sqrt(rg / mass)
            results[n, 4] = np.sqrt(ecc1**2 + ecc2**2) / (mass - centre + 1e-6)
            results[n, 5] = signal
            results[n, 6] = raw_mass
        n += 1
    return results[:n], kept[:n]


@numba.njit(cache=True, nogil=True)
def background_sums(raw_image, covered):  # pragma: no cover - numba
    """Count, sum and sum of squares (int64, exact) of ``raw_image`` where ``covered == 0``
    (branch-free: about half the pixels are background, a coin flip for a branch)."""
    height, width = raw_image.shape
    count = 0
    total = 0
    squares = 0
    for i in range(height):
        raw_row = raw_image[i]
        covered_row = covered[i]
        for j in range(width):
            outside = np.int64(covered_row[j] == 0)
            value = np.int64(raw_row[j]) * outside
            count += outside
            total += value
            squares += value * value
    return count, total, squares

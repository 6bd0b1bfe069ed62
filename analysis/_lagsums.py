"""Engine of the lag statistics: per-trajectory FFT correlation sums, gap-aware.

Every time-averaged statistic of this package (MSD, VACF) is a ratio of two sums over
all pairs of samples ``(i, i + n)`` present in a trajectory:

    numerator(n) = sum_i m_i m_{i+n} f(i, i+n),     n_pairs(n) = sum_i m_i m_{i+n}

where ``m_i`` is 1 when sample ``i`` is present (0 in a gap). With the missing samples
set to zero, both are correlations, which the FFT gives for every lag at once in
O(S log S) for a trajectory spanning S frames:

* MSD: ``|r_{i+n} - r_i|^2 = |r_{i+n}|^2 + |r_i|^2 - 2 r_i . r_{i+n}``, so the numerator
  is ``corr(m, q)(n) + corr(q, m)(n) - 2 (corr(x, x) + corr(y, y))(n)``, q = m |r|^2, whose
  spectrum ``2 Re(conj(M) Q) - 2 (|X|^2 + |Y|^2)`` needs a single inverse transform.
* VACF: the numerator is ``corr(ux, ux) + corr(uy, uy)`` of the unit headings, the
  pair count ``corr(mv, mv)`` with ``mv`` the mask of the defined velocities.

Gap-free trajectories skip the mask transforms (``n_pairs = S - n``, and the ``q`` sums
are cumulative sums, as in trackpy's ``_msd_fft``), and the x and y spectra are added
before the one inverse transform. Positions are centred on each trajectory's mean first,
which bounds the cancellation error of ``S1 - 2 S2`` to about 1e-16 x (spread of the
trajectory)^2 / MSD(n) relative.

numpy and scipy have no masked all-lag correlation, hence this module; the transforms
themselves are ``scipy.fft`` (pocketfft) with ``workers``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.fft as sfft
from tqdm.auto import tqdm

from rollers.core import InputError

# Elements (trajectories x rows x padded length) transformed at once: bounds the memory to
# some hundred MB whatever the size of the table.
_BATCH_ELEMENTS = 1 << 22
KINDS = ("msd", "vacf")


def fft_workers() -> int:
    """Threads for scipy.fft: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Segments:
    """Row ranges of the trajectories of a sorted table."""

    particle: np.ndarray  # label of each trajectory
    start: np.ndarray  # first row
    stop: np.ndarray  # one past the last row
    first_frame: np.ndarray
    span: np.ndarray  # last frame - first frame + 1

    @property
    def n_rows(self) -> np.ndarray:
        return self.stop - self.start

    @property
    def gap_free(self) -> np.ndarray:
        return self.n_rows == self.span


def segments(table: pd.DataFrame) -> Segments:
    """Split a validated, sorted table into its trajectories (no copy of the data)."""
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    if len(particle) == 0:
        raise InputError("the trajectory table is empty")
    cut = np.flatnonzero(np.diff(particle)) + 1
    start = np.concatenate(([0], cut))
    stop = np.concatenate((cut, [len(particle)]))
    first = frame[start]
    span = frame[stop - 1] - first + 1
    return Segments(particle[start], start, stop, first, span)


@dataclass
class LagSums:
    """Numerators and pair counts of a lag statistic, summed and (optionally) per trajectory.

    ``total[n]`` and ``pairs[n]`` are summed over all trajectories for lags
    ``n = 0 .. max_lag``; ``per_particle`` and ``per_pairs`` hold the same for each
    trajectory (rows in the order of ``particle``) for the first ``keep`` lags.
    """

    total: np.ndarray
    pairs: np.ndarray
    particle: np.ndarray
    per_particle: np.ndarray | None = None
    per_pairs: np.ndarray | None = None

    def ratio(self) -> np.ndarray:
        """Ensemble average at each lag (NaN where there is no pair)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.pairs > 0, self.total / np.maximum(self.pairs, 1), np.nan)


def _pad_len(width: int, max_lag: int) -> int:
    """FFT length for linear (non-wrapping) correlations at lags 0..max_lag of width samples."""
    need = width + min(max_lag, width - 1)
    return sfft.next_fast_len(max(need, 2), real=True)


def heading_rows(table: pd.DataFrame, lag_frames: int) -> tuple[np.ndarray, ...]:
    """Displacement over ``lag_frames`` from each row, gap-aware (never across a gap).

    Returns ``(dx, dy, valid)`` per row: ``valid`` is False where frame ``f + lag_frames``
    of the same particle is absent (its ``dx, dy`` are then 0).
    """
    particle = table["particle"].to_numpy()
    frame = table["frame"].to_numpy()
    x = table["x"].to_numpy(dtype=np.float64)
    y = table["y"].to_numpy(dtype=np.float64)
    n = len(frame)
    dx = np.zeros(n)
    dy = np.zeros(n)
    valid = np.zeros(n, dtype=bool)
    if n == 0:
        return dx, dy, valid
    # Rows are sorted by (particle, frame): without a gap nearby, the partner frame
    # f + lag is exactly lag rows ahead.
    head = max(n - lag_frames, 0)
    direct = (particle[lag_frames:] == particle[:head]) & (
        frame[lag_frames:] - frame[:head] == lag_frames
    )
    valid[:head] = direct
    dx[:head] = np.where(direct, x[lag_frames:] - x[:head], 0.0)
    dy[:head] = np.where(direct, y[lag_frames:] - y[:head], 0.0)
    if lag_frames > 1:
        # With a gap inside the interval the partner is fewer rows ahead: search it.
        odd = np.flatnonzero(~valid)
        span = int(frame.max() - frame.min()) + lag_frames + 1
        key = (particle - particle.min()) * span + (frame - frame.min())
        target = key[odd] + lag_frames
        pos = np.searchsorted(key, target)
        hit = (pos < n) & (key[np.minimum(pos, n - 1)] == target)
        rows, partner = odd[hit], pos[hit]
        valid[rows] = True
        dx[rows] = x[partner] - x[rows]
        dy[rows] = y[partner] - y[rows]
    return dx, dy, valid


def lag_sums(
    table: pd.DataFrame,
    kinds: Sequence[str] = KINDS,
    *,
    max_lag: int | None = None,
    lag_frames: int = 1,
    keep: int = 0,
    vacf_dtype: type = np.float64,
    progress: bool | None = False,
) -> dict[str, LagSums]:
    """Sum the MSD and/or VACF numerators and pair counts over all trajectories, one pass.

    Parameters
    ----------
    table : DataFrame
        Validated trajectory table (sorted by particle, frame).
    kinds : sequence of {"msd", "vacf"}
    max_lag : int, optional
        Largest lag in frames (default: the longest trajectory's span - 1, resp. its
        number of velocity samples - 1).
    lag_frames : int
        VACF only: headings from displacements over this many frames.
    keep : int
        Keep per-trajectory sums for lags ``0 .. keep - 1`` (for bootstraps and errors).
    vacf_dtype : numpy float type
        Precision of the VACF transforms (float32 halves their cost; the headings are unit
        vectors, so the absolute error stays below ~1e-6 x S / n_pairs).
    progress : bool or None
        Show a tqdm bar over batches (None: only on a terminal).
    """
    kinds = tuple(kinds)
    if not kinds or any(k not in KINDS for k in kinds):
        raise ValueError(f"kinds must be a subset of {KINDS}, got {kinds}")
    if int(lag_frames) < 1:
        raise InputError(f"lag_frames must be a positive integer, got {lag_frames}")
    lag = int(lag_frames)
    segs = segments(table)
    frame = table["frame"].to_numpy()
    x = table["x"].to_numpy(dtype=np.float64)
    y = table["y"].to_numpy(dtype=np.float64)
    shift = {"msd": 0, "vacf": lag}
    kmax = {}
    for kind in kinds:
        longest = int(segs.span.max()) - shift[kind]
        if longest < 1:
            raise InputError(
                f"no trajectory spans more than {lag} frame(s): no velocity can be formed"
            )
        kmax[kind] = longest - 1 if max_lag is None else min(int(max_lag), longest - 1)
        if kmax[kind] < 0:
            raise InputError(f"max_lag must be >= 0, got {max_lag}")
    out = {}
    n_traj = len(segs.span)
    for kind in kinds:
        k = min(int(keep), kmax[kind] + 1)
        out[kind] = LagSums(
            np.zeros(kmax[kind] + 1),
            np.zeros(kmax[kind] + 1),
            segs.particle,
            np.zeros((n_traj, k)) if k else None,
            np.zeros((n_traj, k)) if k else None,
        )
    # Centring each trajectory on its mean is an exact shift that shrinks the
    # cancellation error of the MSD; it happens while scattering onto the dense grid.
    n_rows = segs.n_rows.astype(np.float64)
    mean_x = np.add.reduceat(x, segs.start) / n_rows
    mean_y = np.add.reduceat(y, segs.start) / n_rows

    # Gap-free trajectories first, then the others, each group longest first: a batch
    # then shares one FFT length and (mostly) the gap-free code path.
    span = segs.span
    order = np.lexsort((-span, ~segs.gap_free))
    jobs = []
    i = 0
    while i < len(order):
        length = _pad_len(int(span[order[i]]), max(kmax.values()))
        size = max(1, _BATCH_ELEMENTS // (4 * length))
        jobs.append(order[i : i + size])
        i += size
    bar = tqdm(
        jobs,
        desc="+".join(k.upper() for k in kinds) + " (FFT)",
        unit="batch",
        disable=(not progress) if progress is not None else None,
        leave=False,
    )
    work = _Workspace()
    for idx in bar:
        width = int(span[idx].max())
        n_b = len(idx)
        # Gap-free batches skip the mask transforms, whatever the lengths of their rows.
        full = bool(segs.gap_free[idx].all())
        # Positions go straight into the rows of the MSD transform buffer (centred, zero in
        # the gaps and the padding); the VACF reads them from there before the transform.
        if "msd" in kinds:
            length = _pad_len(width, min(kmax["msd"], width - 1))
        else:
            length = width
        nrow = 2 if full else 4
        buf = work.get("pos", (n_b, nrow, length), np.float64)
        buf[:, :, width:] = 0.0
        mask = None
        if not full:
            buf[:, :, :width] = 0.0
            mask = work.get("mask", (n_b, width), bool)
            mask[:] = False
        for b, j in enumerate(idx):
            s, e = segs.start[j], segs.stop[j]
            if segs.gap_free[j]:
                np.subtract(x[s:e], mean_x[j], out=buf[b, 0, : e - s])
                np.subtract(y[s:e], mean_y[j], out=buf[b, 1, : e - s])
                if mask is not None:
                    mask[b, : e - s] = True
                else:
                    buf[b, :, e - s : width] = 0.0  # shorter than the batch: zero padding
            else:
                cols = frame[s:e] - segs.first_frame[j]
                buf[b, 0, cols] = x[s:e] - mean_x[j]
                buf[b, 1, cols] = y[s:e] - mean_y[j]
                mask[b, cols] = True
        xd, yd = buf[:, 0, :width], buf[:, 1, :width]
        results = {}
        if "vacf" in kinds and width > lag:
            results["vacf"] = _vacf_batch(
                xd, yd, mask, span[idx], lag, kmax["vacf"], vacf_dtype, work
            )
        if "msd" in kinds:
            results["msd"] = _msd_batch(buf, width, mask, span[idx], kmax["msd"])
        for kind, (num, cnt) in results.items():
            res = out[kind]
            res.total[: num.shape[1]] += num.sum(axis=0)
            res.pairs[: cnt.shape[1]] += cnt.sum(axis=0)
            if res.per_particle is not None:
                k = min(res.per_particle.shape[1], num.shape[1])
                res.per_particle[idx, :k] = num[:, :k]
                res.per_pairs[idx, :k] = cnt[:, :k]
    return out


class _Workspace:
    """Buffers reused from batch to batch (fresh multi-MB arrays cost page faults)."""

    def __init__(self):
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        size = int(np.prod(shape))
        have = self._arrays.get(name)
        if have is None or have.size < size or have.dtype != np.dtype(dtype):
            have = np.empty(size, dtype=dtype)
            self._arrays[name] = have
        return have[:size].reshape(shape)


def _spectra(buf: np.ndarray) -> np.ndarray:
    return sfft.rfft(buf, axis=-1, workers=fft_workers())


def _inverse(spec: np.ndarray, length: int) -> np.ndarray:
    return sfft.irfft(spec, n=length, axis=-1, workers=fft_workers(), overwrite_x=True)


def _power_sum(spec: np.ndarray, rows) -> np.ndarray:
    """Sum over ``rows`` of |spec[:, row]|^2, as a real array."""
    out = spec[:, rows[0]].real ** 2
    out += spec[:, rows[0]].imag ** 2
    for row in rows[1:]:
        out += spec[:, row].real ** 2
        out += spec[:, row].imag ** 2
    return out


def _msd_batch(buf, width, mask, spans, kmax) -> tuple[np.ndarray, np.ndarray]:
    """MSD numerators and pair counts (B, kb+1) of one batch, kb = min(kmax, width-1).

    ``buf`` (B, 2 or 4, length) holds the centred positions in rows 0 and 1 (zero beyond
    each row's span and in the gaps). ``mask`` is None when every trajectory of the batch
    is gap-free (row b spans ``spans[b]`` frames); otherwise the missing frames are
    masked, and rows 2 and 3 receive the mask and ``|r|^2``.
    """
    n_b, _, length = buf.shape
    kb = min(kmax, width - 1)  # lags beyond the batch's longest span have no pairs
    lags = np.arange(kb + 1)
    xd, yd = buf[:, 0, :width], buf[:, 1, :width]
    if mask is None:
        c0 = np.empty((n_b, width + 1))
        c0[:, 0] = 0.0
        q = np.square(xd, out=c0[:, 1:])
        q += yd * yd
        np.cumsum(q, axis=1, out=q)
        spec = _spectra(buf)
        s2 = _inverse(_power_sum(spec, (0, 1)), length)[:, : kb + 1]
        del spec
        remaining = spans[:, None] - lags[None, :]  # pairs of each row at each lag
        if (spans == width).all():
            head = c0[:, width - lags]  # sum_{i < S - n} q_i
        else:
            head = np.take_along_axis(c0, np.clip(remaining, 0, width), axis=1)
        tail = c0[:, [-1]] - c0[:, lags]  # sum_{i >= n} q_i (q is 0 past the span)
        head += tail
        head -= 2.0 * s2
        return _clean(head), np.clip(remaining, 0, None).astype(np.float64)
    buf[:, 2, :width] = mask
    np.square(xd, out=buf[:, 3, :width])
    buf[:, 3, :width] += yd * yd
    spec = _spectra(buf)
    # One inverse for the numerator: corr(m, q)(n) + corr(m, q)(-n) - 2 (Rxx + Ryy)(n)
    # has the real spectrum 2 Re(conj(M) Q) - 2 (|X|^2 + |Y|^2); one for the pair counts.
    prods = np.empty((n_b, 2, spec.shape[-1]))
    m_hat, q_hat = spec[:, 2], spec[:, 3]
    np.multiply(m_hat.real, q_hat.real, out=prods[:, 0])
    prods[:, 0] += m_hat.imag * q_hat.imag
    prods[:, 0] -= _power_sum(spec, (0, 1))
    prods[:, 0] *= 2.0
    prods[:, 1] = _power_sum(spec, (2,))
    del spec, m_hat, q_hat
    corr = _inverse(prods, length)
    cnt = np.rint(corr[:, 1, : kb + 1])
    num = _clean(corr[:, 0, : kb + 1])
    num[cnt == 0] = 0.0
    return num, cnt


def _clean(num: np.ndarray) -> np.ndarray:
    """Squared displacements: exactly 0 at lag 0, and never negative from rounding."""
    num[:, 0] = 0.0
    return np.maximum(num, 0.0, out=num)


def _vacf_batch(xd, yd, mask, spans, lag, kmax, dtype, work) -> tuple[np.ndarray, np.ndarray]:
    """VACF numerators (sums of heading dot products) and pair counts of one batch.

    ``mask`` is None for a gap-free batch; then row b has ``spans[b] - lag`` velocities.
    """
    n_b, width = xd.shape
    width -= lag  # velocity samples: frames first .. last - lag
    kb = min(kmax, width - 1)
    length = _pad_len(width, kb)
    n_vel = np.maximum(spans - lag, 0)
    valid = None
    if mask is not None:
        valid = mask[:, lag:] & mask[:, :-lag]
    elif (n_vel != width).any():
        valid = np.arange(width)[None, :] < n_vel[:, None]  # the padding has no velocity
    buf = work.get("vel", (n_b, 2 if mask is None else 3, length), dtype)
    buf[:, :, width:] = 0.0
    ux, uy = buf[:, 0, :width], buf[:, 1, :width]
    np.subtract(xd[:, lag:], xd[:, :-lag], out=ux, casting="same_kind")
    np.subtract(yd[:, lag:], yd[:, :-lag], out=uy, casting="same_kind")
    norm = ux * ux
    norm += uy * uy
    np.sqrt(norm, out=norm)
    moving = norm > 0
    if mask is None and (moving if valid is None else moving | ~valid).all():
        # Gap-free and never at rest: the pair counts are known.
        if valid is None:
            ux /= norm
            uy /= norm
        else:
            np.divide(ux, norm, out=ux, where=valid)
            np.divide(uy, norm, out=uy, where=valid)
            ux[~valid] = 0.0
            uy[~valid] = 0.0
        spec = _spectra(buf)
        corr = _inverse(_power_sum(spec, (0, 1)), length)
        cnt = np.clip(n_vel[:, None] - np.arange(kb + 1)[None, :], 0, None).astype(np.float64)
        return corr[:, : kb + 1].astype(np.float64), cnt
    if buf.shape[1] == 2:  # gap-free, but at rest somewhere: the counts need the mask too
        wider = work.get("vel3", (n_b, 3, length), dtype)
        wider[:, :2] = buf
        wider[:, 2, width:] = 0.0
        buf = wider
        ux, uy = buf[:, 0, :width], buf[:, 1, :width]
    valid = moving if valid is None else valid & moving
    with np.errstate(invalid="ignore", divide="ignore"):
        np.divide(ux, norm, out=ux, where=valid)
        np.divide(uy, norm, out=uy, where=valid)
    ux[~valid] = 0.0
    uy[~valid] = 0.0
    buf[:, 2, :width] = valid
    spec = _spectra(buf)
    prods = np.empty((n_b, 2, spec.shape[-1]), dtype=spec.real.dtype)
    prods[:, 0] = _power_sum(spec, (0, 1))
    prods[:, 1] = _power_sum(spec, (2,))
    del spec
    corr = _inverse(prods, length)
    cnt = np.rint(corr[:, 1, : kb + 1]).astype(np.float64)
    num = corr[:, 0, : kb + 1].astype(np.float64)
    num[cnt == 0] = 0.0
    return num, cnt

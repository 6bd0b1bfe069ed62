"""numba kernels of the two engines (paper eqs. 1-2 in reduced units, v0 = l = 1).

Heading equation (paper eq. 2 with B(r) a step, plus the optional hard core)::

    dtheta/dt = sum_j [B 1(d_j < 1) + B_hc 1(d_j < b)] sin(theta - phi_j) + sqrt(2 D) xi

with ``sin(theta - phi_j) = (sin(theta) dx_j - cos(theta) dy_j) / d_j`` and
``(dx_j, dy_j) = r_j - r`` (no atan2 needed).

* Reference engine: forward Euler with the paper's adaptive step (appendix
  "Simulations"), ``dt = dt_scale 1e-3/B min[1, 1/|sum_j u_j.v|]``, clipped so that
  output times are hit exactly.
* Fast engine: outside every interaction disc the motion is a straight line, and the next
  disc entry is solved exactly (ray-disc intersection over the cell list). Inside one or
  several discs, Dormand-Prince 5(4) with error control integrates the smooth ODE of the
  current set of active discs; because the torque is a step function of distance, every
  crossing of a disc (radius 1) or core (radius b) boundary is an event: it is bracketed
  by samples of the step's 4th-order continuous extension (dense output; a curvature bound
  on which boundaries to sample also catches grazes inside a step), located to rounding
  by Illinois iterations on that interpolant (no extra torque evaluations), and the
  integration restarts there with the new active set and a step rescaled by the jump of
  the total torque strength. With noise, the heading receives exact Gaussian increments
  of variance ``2 D noise_dt`` at multiples of ``noise_dt``.

Arguments travel in small named tuples (numba passes them as structs): the periodic cell
list (:class:`Obstacles`), the torque model (:class:`Model`), the start states
(:class:`Starts`), the engine's controls (:class:`FastControl`,
:class:`ReferenceControl`), the output buffers (:class:`Output`) and, inside a particle,
its Verlet-list work arrays (:class:`Verlet`). Each driver is written once with
``numba.prange`` and compiled twice (:func:`_serial_and_parallel`).
"""

from __future__ import annotations

import math
import types
from typing import NamedTuple

import numba
import numpy as np
from rollers.lattice.neighbors import neighbors_within
from rollers.simulate._rng import standard_normal
from rollers.simulate.multitau import push

SKIN = 0.6  # Verlet-list skin (in l): candidates are obstacles within 1 + SKIN
H_MAX = 0.5 * SKIN  # longest RK step; the list is rebuilt after moving SKIN / 2
N_SAMPLES = 16  # interpolant samples per step when a boundary may be crossed or grazed
# A flag disagreeing with d^2 - R^2 by less than this is rounding at a located boundary,
# not a missed crossing (positions ~1e4 l have ulps ~1e-12).
G_SLACK = 1e-10

# Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett & Wanner, Table 5.2)
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0
A64, A65 = 49.0 / 176.0, -5103.0 / 18656.0
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0
E5, E6, E7 = -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0
# its continuous extension of order 4 (Hairer, Norsett & Wanner, section II.6; dopri5 CONTD5)
D1, D3 = -12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0
D4, D5 = -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0
D6, D7 = -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0


class Obstacles(NamedTuple):
    """Periodic cell list of the obstacle centres, in reduced units (l = 1)."""

    centers: np.ndarray  # (n, 2), folded into the box
    lx: float
    ly: float
    nx: int
    ny: int
    cstart: np.ndarray  # cell c holds cobst[cstart[c]:cstart[c + 1]]
    cobst: np.ndarray


class Model(NamedTuple):
    """Torque strengths ``B l/v0``, ``B_hc l/v0``, hard-core radius (0: none), ``D l/v0``."""

    bl: float
    bb: float
    b: float
    D: float


class Starts(NamedTuple):
    """Start states and per-particle random streams (shape (n, 1), uint64)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    rng: np.ndarray


class Output(NamedTuple):
    """Output times and buffers: ``states[p, k] = (x, y, theta)`` at ``times[k]``,
    ``written[p]`` output points done (progress), ``stats[p]`` = (steps, rejected,
    events, flights). The time-averaged MSD is accumulated beside it, in a
    :class:`simulate.multitau.Correlator` (a separate argument: numba's parallel
    lowering takes flat tuples only)."""

    times: np.ndarray
    states: np.ndarray
    written: np.ndarray
    stats: np.ndarray


class FastControl(NamedTuple):
    """Fast engine: local error tolerance, noise grid, capacity of the Verlet list."""

    tol: float
    noise_dt: float
    cap: int


class ReferenceControl(NamedTuple):
    """Reference engine: multiplier of the paper's step, capacity of the neighbour list."""

    dt_scale: float
    cap: int


class Verlet(NamedTuple):
    """Work arrays of one particle's Verlet list (candidates within 1 + SKIN).

    ``cid``, ``ccx``, ``ccy``: obstacle id and unwrapped centre of candidate k; ``in_l``,
    ``in_b``: whether the roller is inside its disc and its core; ``act``: indices of the
    candidates whose disc holds the roller; ``oid``, ``oin_l``, ``oin_b``: the previous
    list's flags, carried over by id; ``qidx``, ``qdisp``: neighbour-query buffers.
    """

    qidx: np.ndarray
    qdisp: np.ndarray
    cid: np.ndarray
    ccx: np.ndarray
    ccy: np.ndarray
    in_l: np.ndarray
    in_b: np.ndarray
    act: np.ndarray
    oid: np.ndarray
    oin_l: np.ndarray
    oin_b: np.ndarray


@numba.njit(cache=True, nogil=True)
def _new_verlet(cap):
    return Verlet(
        np.empty(cap, dtype=np.int64),
        np.empty((cap, 2)),
        np.empty(cap, dtype=np.int64),
        np.empty(cap),
        np.empty(cap),
        np.zeros(cap, dtype=np.bool_),
        np.zeros(cap, dtype=np.bool_),
        np.zeros(cap, dtype=np.int64),
        np.empty(cap, dtype=np.int64),
        np.zeros(cap, dtype=np.bool_),
        np.zeros(cap, dtype=np.bool_),
    )


@numba.njit(cache=True, nogil=True)
def _torque(x, y, th, ccx, ccy, act, in_b, n_act, strength_l, strength_b):
    """Angular velocity from the active discs ``act[:n_act]`` and their cores (paper eq. 2)."""
    s = math.sin(th)
    c = math.cos(th)
    w = 0.0
    for m in range(n_act):
        k = act[m]
        dx = ccx[k] - x
        dy = ccy[k] - y
        d = math.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            strength = strength_l + strength_b if in_b[k] else strength_l
            w += strength * (s * dx - c * dy) / d
    return w


@numba.njit(cache=True, nogil=True)
def _torque_cs(x, y, c, s, ccx, ccy, act, in_b, n_act, strength_l, strength_b):
    """:func:`_torque` with the heading given as the vector ``(c, s)``."""
    w = 0.0
    for m in range(n_act):
        k = act[m]
        dx = ccx[k] - x
        dy = ccy[k] - y
        d = math.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            strength = strength_l + strength_b if in_b[k] else strength_l
            w += strength * (s * dx - c * dy) / d
    return w


@numba.njit(cache=True, nogil=True)
def _dp_step(x, y, th, w1, h, ccx, ccy, act, in_b, n_act, bl, bb, dense):
    """One Dormand-Prince 5(4) step; returns the 5th-order state, its torque, the error.

    ``dense[i]`` (i = x, y, theta) receives the coefficients of the step's continuous
    extension (:func:`_dense_at`), which event location evaluates instead of new sub-steps.

    The stages carry the heading also as the vector (c, s) = (cos, sin)(theta), with
    c' = -s w and s' = c w, so that no stage needs a sine or cosine; the system is
    equivalent on c^2 + s^2 = 1 and the step starts on it (``th`` is authoritative).
    """
    c1, s1 = math.cos(th), math.sin(th)
    x2 = x + h * A21 * c1
    y2 = y + h * A21 * s1
    c2 = c1 + h * A21 * (-s1 * w1)
    s2 = s1 + h * A21 * (c1 * w1)
    w2 = _torque_cs(x2, y2, c2, s2, ccx, ccy, act, in_b, n_act, bl, bb)
    x3 = x + h * (A31 * c1 + A32 * c2)
    y3 = y + h * (A31 * s1 + A32 * s2)
    c3 = c1 - h * (A31 * s1 * w1 + A32 * s2 * w2)
    s3 = s1 + h * (A31 * c1 * w1 + A32 * c2 * w2)
    w3 = _torque_cs(x3, y3, c3, s3, ccx, ccy, act, in_b, n_act, bl, bb)
    x4 = x + h * (A41 * c1 + A42 * c2 + A43 * c3)
    y4 = y + h * (A41 * s1 + A42 * s2 + A43 * s3)
    c4 = c1 - h * (A41 * s1 * w1 + A42 * s2 * w2 + A43 * s3 * w3)
    s4 = s1 + h * (A41 * c1 * w1 + A42 * c2 * w2 + A43 * c3 * w3)
    w4 = _torque_cs(x4, y4, c4, s4, ccx, ccy, act, in_b, n_act, bl, bb)
    x5 = x + h * (A51 * c1 + A52 * c2 + A53 * c3 + A54 * c4)
    y5 = y + h * (A51 * s1 + A52 * s2 + A53 * s3 + A54 * s4)
    c5 = c1 - h * (A51 * s1 * w1 + A52 * s2 * w2 + A53 * s3 * w3 + A54 * s4 * w4)
    s5 = s1 + h * (A51 * c1 * w1 + A52 * c2 * w2 + A53 * c3 * w3 + A54 * c4 * w4)
    w5 = _torque_cs(x5, y5, c5, s5, ccx, ccy, act, in_b, n_act, bl, bb)
    x6 = x + h * (A61 * c1 + A62 * c2 + A63 * c3 + A64 * c4 + A65 * c5)
    y6 = y + h * (A61 * s1 + A62 * s2 + A63 * s3 + A64 * s4 + A65 * s5)
    c6 = c1 - h * (A61 * s1 * w1 + A62 * s2 * w2 + A63 * s3 * w3 + A64 * s4 * w4 + A65 * s5 * w5)
    s6 = s1 + h * (A61 * c1 * w1 + A62 * c2 * w2 + A63 * c3 * w3 + A64 * c4 * w4 + A65 * c5 * w5)
    w6 = _torque_cs(x6, y6, c6, s6, ccx, ccy, act, in_b, n_act, bl, bb)
    x7 = x + h * (B1 * c1 + B3 * c3 + B4 * c4 + B5 * c5 + B6 * c6)
    y7 = y + h * (B1 * s1 + B3 * s3 + B4 * s4 + B5 * s5 + B6 * s6)
    t7 = th + h * (B1 * w1 + B3 * w3 + B4 * w4 + B5 * w5 + B6 * w6)
    c7 = c1 - h * (B1 * s1 * w1 + B3 * s3 * w3 + B4 * s4 * w4 + B5 * s5 * w5 + B6 * s6 * w6)
    s7 = s1 + h * (B1 * c1 * w1 + B3 * c3 * w3 + B4 * c4 * w4 + B5 * c5 * w5 + B6 * c6 * w6)
    w7 = _torque_cs(x7, y7, c7, s7, ccx, ccy, act, in_b, n_act, bl, bb)
    ex = h * (E1 * c1 + E3 * c3 + E4 * c4 + E5 * c5 + E6 * c6 + E7 * c7)
    ey = h * (E1 * s1 + E3 * s3 + E4 * s4 + E5 * s5 + E6 * s6 + E7 * s7)
    et = h * (E1 * w1 + E3 * w3 + E4 * w4 + E5 * w5 + E6 * w6 + E7 * w7)
    err = max(abs(ex), abs(ey), abs(et))
    _dense_fill(
        dense,
        0,
        x,
        x7,
        h * c1,
        h * c7,
        h * (D1 * c1 + D3 * c3 + D4 * c4 + D5 * c5 + D6 * c6 + D7 * c7),
    )
    _dense_fill(
        dense,
        1,
        y,
        y7,
        h * s1,
        h * s7,
        h * (D1 * s1 + D3 * s3 + D4 * s4 + D5 * s5 + D6 * s6 + D7 * s7),
    )
    _dense_fill(
        dense,
        2,
        th,
        t7,
        h * w1,
        h * w7,
        h * (D1 * w1 + D3 * w3 + D4 * w4 + D5 * w5 + D6 * w6 + D7 * w7),
    )
    return x7, y7, t7, w7, err


@numba.njit(cache=True, nogil=True)
def _dense_fill(dense, i, y0, y1, hk1, hk7, r5):
    """Continuous-extension coefficients of one component (dopri5's CONT array)."""
    diff = y1 - y0
    bspl = hk1 - diff
    dense[i, 0] = y0
    dense[i, 1] = diff
    dense[i, 2] = bspl
    dense[i, 3] = diff - hk7 - bspl
    dense[i, 4] = r5


@numba.njit(cache=True, nogil=True)
def _dense_at(dense, i, s):
    """Component ``i`` of the step's 4th-order interpolant at ``s`` in [0, 1]."""
    r = 1.0 - s
    return dense[i, 0] + s * (dense[i, 1] + r * (dense[i, 2] + s * (dense[i, 3] + r * dense[i, 4])))


@numba.njit(cache=True, nogil=True)
def _is_post(g, inside):
    """Whether ``g = d^2 - R^2`` lies on the far side of a boundary for that flag."""
    return g > 0.0 if inside else g < 0.0


@numba.njit(cache=True, nogil=True)
def _dense_g(dense, s, cx, cy, r2):
    return (_dense_at(dense, 0, s) - cx) ** 2 + (_dense_at(dense, 1, s) - cy) ** 2 - r2


@numba.njit(cache=True, nogil=True)
def _chord_deviation(dense):
    """Bound on the distance of the step's interpolated path from its chord.

    Each coordinate is ``chord(s) + s (1 - s) (D2 + s D3 + s (1 - s) D4)``
    (:func:`_dense_at`), with ``s (1 - s) <= 1/4`` and the bracket at most
    ``max(|D2|, |D2 + D3|) + |D4| / 4`` in magnitude on [0, 1].
    """
    dev2 = 0.0
    for i in range(2):
        bracket = max(abs(dense[i, 2]), abs(dense[i, 2] + dense[i, 3])) + 0.25 * abs(dense[i, 4])
        dev2 += (0.25 * bracket) ** 2
    return math.sqrt(dev2)


@numba.njit(cache=True, nogil=True)
def _fill_samples(dense, samples):
    """Interpolated positions at ``s = i / N_SAMPLES``, shared by every boundary scanned."""
    for i in range(N_SAMPLES + 1):
        s = i / N_SAMPLES
        samples[i, 0] = _dense_at(dense, 0, s)
        samples[i, 1] = _dense_at(dense, 1, s)


@numba.njit(cache=True, nogil=True)
def _scan_crossing(dense, samples, cx, cy, r2, inside):
    """First crossing of one boundary on the step's interpolant: ``s`` in (0, 1], or 2.

    The ``N_SAMPLES`` samples (:func:`_fill_samples`) bracket the first sign change;
    Illinois (regula falsi) iterations then locate it to rounding, and the post-crossing
    end of the bracket is returned, so that the flipped flag agrees with the position.
    """
    s_prev = 0.0
    g_prev = (samples[0, 0] - cx) ** 2 + (samples[0, 1] - cy) ** 2 - r2
    for i in range(1, N_SAMPLES + 1):
        s = i / N_SAMPLES
        g = (samples[i, 0] - cx) ** 2 + (samples[i, 1] - cy) ** 2 - r2
        if _is_post(g, inside):
            lo, g_lo, hi, g_hi = s_prev, g_prev, s, g
            side = 0
            for _ in range(60):
                if hi - lo <= 1e-15 or abs(g_hi) <= 1e-14:
                    break
                denominator = g_lo - g_hi
                mid = (lo * -g_hi + hi * g_lo) / denominator if denominator != 0.0 else lo
                if not lo < mid < hi:
                    mid = 0.5 * (lo + hi)
                g_mid = _dense_g(dense, mid, cx, cy, r2)
                if _is_post(g_mid, inside):
                    hi, g_hi = mid, g_mid
                    if side == 1:
                        g_lo *= 0.5
                    side = 1
                else:
                    lo, g_lo = mid, g_mid
                    if side == -1:
                        g_hi *= 0.5
                    side = -1
            return hi
        s_prev, g_prev = s, g
    return 2.0


@numba.njit(cache=True, nogil=True)
def _needs_scan(x0, y0, x1, y1, d0sq, cx, cy, r2, radius, inside, delta):
    """Whether the interpolated path may cross one boundary in the step (-1: crossed at
    the start already, flag out of date; 1: scan; 0: it cannot).

    The path lies within ``delta`` of its chord: a disc left must have an end of the
    chord within ``delta`` of the boundary, a disc entered must have the chord come within
    ``delta`` of it.
    """
    if _is_post(d0sq - r2, inside) and abs(d0sq - r2) > G_SLACK:
        return -1
    d1sq = (x1 - cx) ** 2 + (y1 - cy) ** 2
    if _is_post(d1sq - r2, inside):
        return 1
    if inside:
        return 1 if delta >= radius or max(d0sq, d1sq) > (radius - delta) ** 2 else 0
    ux, uy = x1 - x0, y1 - y0
    chord2 = ux * ux + uy * uy
    u = 0.0
    if chord2 > 0.0:
        u = min(1.0, max(0.0, ((cx - x0) * ux + (cy - y0) * uy) / chord2))
    dmin2 = (x0 + u * ux - cx) ** 2 + (y0 + u * uy - cy) ** 2
    return 1 if dmin2 < (radius + delta) ** 2 else 0


@numba.njit(cache=True, nogil=True)
def _earliest_event(x0, y0, x1, y1, h, dense, samples, ccx, ccy, in_l, in_b, n, b):
    """Earliest boundary crossing in a step: ``(s_cross, k, which)``; k = -1 if none.

    ``which`` is 0 for the interaction disc (radius 1) and 1 for the hard core (radius b).
    ``s_cross = 0`` flags a boundary already crossed at the start (flag out of date).
    A boundary that the chord of the step misses by less than the interpolant's distance
    from the chord (:func:`_chord_deviation`) is searched for a graze. The path is h long,
    so ``|d(tau) - d0| <= h``: a boundary farther than h from the start (outside the
    annulus ``|d0 - R| <= h``) is not reachable, and costs two comparisons; flags are out
    of date only by rounding at a located boundary, inside the annulus. The samples are
    computed once per step, for the first boundary that needs them.
    """
    delta = _chord_deviation(dense) + 1e-13
    best_s, best_k, best_w = 2.0, -1, -1
    near_l, far_l = (1.0 - h) ** 2 if h < 1.0 else -1.0, (1.0 + h) ** 2
    near_b, far_b = (b - h) ** 2 if h < b else -1.0, (b + h) ** 2
    b2 = b * b
    sampled = False
    for k in range(n):
        cx, cy = ccx[k], ccy[k]
        d0sq = (x0 - cx) ** 2 + (y0 - cy) ** 2
        # one test for both sides of the boundary: rarely true, so well predicted
        disc = near_l <= d0sq <= far_l
        core = b > 0.0 and near_b <= d0sq <= far_b
        if not (disc or core):
            continue
        for which in range(2):
            if which == 0:
                if not disc:
                    continue
                inside, r2, radius = in_l[k], 1.0, 1.0
            else:
                if not core:
                    continue
                inside, r2, radius = in_b[k], b2, b
            need = _needs_scan(x0, y0, x1, y1, d0sq, cx, cy, r2, radius, inside, delta)
            if need < 0:
                return 0.0, k, which
            if need == 0:
                continue
            if not sampled:
                _fill_samples(dense, samples)
                sampled = True
            s = _scan_crossing(dense, samples, cx, cy, r2, inside)
            if s < best_s:
                best_s, best_k, best_w = s, k, which
    return best_s, best_k, best_w


@numba.njit(cache=True, nogil=True)
def _build_list(x, y, carry, n_old, obstacles, b2, v):
    """Verlet list of obstacles within 1 + SKIN of (x, y); flags carried over by id.

    With ``carry``, the list is rebuilt within SKIN of the previous one's centre, so every
    disc or core holding the roller was a candidate there: the raised flags are carried
    over (not recomputed, which would move a located boundary by rounding) and every
    other flag is down.
    """
    n_keep = 0
    if carry:
        for o in range(n_old):
            if v.in_l[o] or v.in_b[o]:
                v.oid[n_keep] = v.cid[o]
                v.oin_l[n_keep] = v.in_l[o]
                v.oin_b[n_keep] = v.in_b[o]
                n_keep += 1
    o = obstacles
    m = neighbors_within(
        x, y, 1.0 + SKIN, o.centers, o.lx, o.ly, o.nx, o.ny, o.cstart, o.cobst, v.qidx, v.qdisp
    )
    for q in range(m):
        v.cid[q] = v.qidx[q]
        v.ccx[q] = x + v.qdisp[q, 0]
        v.ccy[q] = y + v.qdisp[q, 1]
        if carry:
            v.in_l[q] = False
            v.in_b[q] = False
            for o in range(n_keep):
                if v.oid[o] == v.cid[q]:
                    v.in_l[q] = v.oin_l[o]
                    v.in_b[q] = v.oin_b[o]
                    break
        else:
            d2 = v.qdisp[q, 0] ** 2 + v.qdisp[q, 1] ** 2
            v.in_l[q] = d2 < 1.0
            v.in_b[q] = b2 > 0.0 and d2 < b2
    return m


@numba.njit(cache=True, nogil=True)
def _first_entry(x, y, c, s, s_max, obstacles, qidx, qdisp):
    """Exact straight-flight distance to the first interaction disc entered, within s_max.

    The ray is cut in chunks of one cell side; obstacles whose disc meets a chunk have
    their centre within half a chunk + 1 of its middle. Returns ``(s, j)`` or (inf, -1).
    """
    centers, lx, ly, nx, ny, cstart, cobst = obstacles
    if centers.shape[0] == 0:
        return math.inf, -1
    chunk = min(lx / nx, ly / ny)
    best = math.inf
    best_j = -1
    s0 = 0.0
    while s0 < s_max:
        mid = s0 + 0.5 * chunk
        m = neighbors_within(
            x + mid * c,
            y + mid * s,
            0.5 * chunk + 1.0,
            centers,
            lx,
            ly,
            nx,
            ny,
            cstart,
            cobst,
            qidx,
            qdisp,
        )
        for q in range(m):
            rx = qdisp[q, 0] + mid * c
            ry = qdisp[q, 1] + mid * s
            proj = rx * c + ry * s
            if proj <= 0.0:
                continue  # moving away: a disc just left, or behind
            dist2 = rx * rx + ry * ry
            perp2 = dist2 - proj * proj
            if perp2 >= 1.0:
                continue
            # entry root of |r + s v - c| = 1 in the cancellation-free form
            s_hit = max(0.0, (dist2 - 1.0) / (proj + math.sqrt(1.0 - perp2)))
            if s_hit < best:
                best = s_hit
                best_j = qidx[q]
        if best <= s0 + chunk:
            break
        s0 += chunk
    if best > s_max:
        return math.inf, -1
    return best, best_j


@numba.njit(cache=True, nogil=True)
def _fill_active(in_l, n, act):
    """Write the indices of the active candidates into ``act``; return how many."""
    count = 0
    for k in range(n):
        if in_l[k]:
            act[count] = k
            count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _kappa(act, n_active, in_b, bl, bb):
    """Total torque strength of the active discs: a bound on the path's curvature."""
    total = 0.0
    for m in range(n_active):
        total += bl + bb if in_b[act[m]] else bl
    return total


@numba.njit(cache=True, nogil=True)
def fast_particle(p, starts, obstacles, model, control, output, msd):
    """Fast engine for one particle; writes ``output.states[p, k]`` at ``output.times[k]``."""
    x, y, th = starts.x[p], starts.y[p], starts.theta[p]
    rng = starts.rng[p]
    bl, bb, b, D = model.bl, model.bb, model.b, model.D
    tol, noise_dt = control.tol, control.noise_dt
    times, out, progress, stats = output.times, output.states, output.written, output.stats
    v = _new_verlet(control.cap)
    in_l, in_b, act, ccx, ccy = v.in_l, v.in_b, v.act, v.ccx, v.ccy
    dense = np.empty((3, 5))
    samples = np.empty((N_SAMPLES + 1, 2))
    b2 = b * b if b > 0.0 else 0.0
    n_out = times.shape[0]
    kick_sigma = math.sqrt(2.0 * D * noise_dt)
    kick = 1
    next_kick = noise_dt if D > 0.0 else math.inf
    t = 0.0
    io = 0
    n_sample = 0
    next_sample = 0.0 if msd.dt < math.inf else math.inf
    n = _build_list(x, y, False, 0, obstacles, b2, v)
    list_x, list_y = x, y
    n_active = _fill_active(in_l, n, act)
    h = min(H_MAX, 0.1 / (bl + bb))
    w1 = 0.0
    w1_valid = False
    while io < n_out:
        t_out = times[io]
        t_stop = min(t_out, next_kick, next_sample)
        if t >= t_stop:
            if t >= next_sample:
                push(msd, p, x, y)
                n_sample += 1
                next_sample = n_sample * msd.dt
            if t >= t_out:
                out[p, io, 0] = x
                out[p, io, 1] = y
                out[p, io, 2] = th
                io += 1
                progress[p] = io
            if t >= next_kick:
                th += kick_sigma * standard_normal(rng)
                kick += 1
                next_kick = kick * noise_dt
                w1_valid = False
            continue
        if n_active == 0:
            c, s = math.cos(th), math.sin(th)
            s_max = t_stop - t
            s_hit, j = _first_entry(x, y, c, s, s_max, obstacles, v.qidx, v.qdisp)
            stats[p, 3] += 1
            if j < 0:
                x += s_max * c
                y += s_max * s
                t = t_stop
                continue
            x += s_hit * c
            y += s_hit * s
            t = t_stop if s_hit >= s_max else t + s_hit
            n = _build_list(x, y, False, 0, obstacles, b2, v)
            list_x, list_y = x, y
            for k in range(n):
                if v.cid[k] == j:
                    in_l[k] = True
            n_active = _fill_active(in_l, n, act)
            w1_valid = False
            stats[p, 2] += 1
            continue
        if (x - list_x) ** 2 + (y - list_y) ** 2 > (0.5 * SKIN) ** 2:
            n = _build_list(x, y, True, n, obstacles, b2, v)
            list_x, list_y = x, y
            n_active = _fill_active(in_l, n, act)  # candidate indices changed
        if not w1_valid:
            w1 = _torque(x, y, th, ccx, ccy, act, in_b, n_active, bl, bb)
            w1_valid = True
        remaining = t_stop - t
        h_try = min(h, H_MAX)
        last = h_try >= remaining
        if last:
            h_try = remaining
        while True:
            x1, y1, th1, w7, err = _dp_step(
                x, y, th, w1, h_try, ccx, ccy, act, in_b, n_active, bl, bb, dense
            )
            ratio = err / tol
            if ratio <= 1.0 or h_try < 1e-13:
                break
            h_try *= max(0.2, 0.9 * ratio**-0.2)
            last = False
            stats[p, 1] += 1
        stats[p, 0] += 1
        grow = 5.0 if ratio == 0.0 else min(5.0, 0.9 * ratio**-0.2)
        if not last:
            h = h_try * grow
        s_cross, k, which = _earliest_event(
            x, y, x1, y1, h_try, dense, samples, ccx, ccy, in_l, in_b, n, b
        )
        if k < 0:
            x, y, th, w1 = x1, y1, th1, w7
            t = t_stop if last else t + h_try
            continue
        stats[p, 2] += 1
        if s_cross > 0.0:
            # the state on the boundary, from the step's interpolant (no new sub-steps)
            x = _dense_at(dense, 0, s_cross)
            y = _dense_at(dense, 1, s_cross)
            th = _dense_at(dense, 2, s_cross)
            t = t_stop if (last and s_cross >= 1.0) else t + s_cross * h_try
        kappa = _kappa(act, n_active, in_b, bl, bb)
        if which == 0:
            in_l[k] = not in_l[k]
        else:
            in_b[k] = not in_b[k]
        # in candidate order (not appended): the torque sums in the same order as before
        n_active = _fill_active(in_l, n, act)
        # the torque jumps at the boundary: keep kappa h, the step's turning scale, unchanged
        kappa_new = _kappa(act, n_active, in_b, bl, bb)
        if kappa_new > 0.0:
            h *= kappa / kappa_new
        w1_valid = False


@numba.njit(cache=True, nogil=True)
def reference_particle(p, starts, obstacles, model, control, output, msd):
    """The paper's forward Euler (appendix "Simulations") for one particle."""
    x, y, th = starts.x[p], starts.y[p], starts.theta[p]
    rng = starts.rng[p]
    bl, bb, b, D = model.bl, model.bb, model.b, model.D
    times, out, progress, stats = output.times, output.states, output.written, output.stats
    centers, lx, ly, nx, ny, cstart, cobst = obstacles
    qidx = np.empty(control.cap, dtype=np.int64)
    qdisp = np.empty((control.cap, 2))
    b2 = b * b if b > 0.0 else 0.0
    base = 1e-3 / bl * control.dt_scale
    n_out = times.shape[0]
    t = 0.0
    io = 0
    n_sample = 0
    next_sample = 0.0 if msd.dt < math.inf else math.inf
    while io < n_out:
        t_out = times[io]
        if t >= next_sample:
            push(msd, p, x, y)
            n_sample += 1
            next_sample = n_sample * msd.dt
            continue
        t_stop = min(t_out, next_sample)
        if t >= t_out:
            out[p, io, 0] = x
            out[p, io, 1] = y
            out[p, io, 2] = th
            io += 1
            progress[p] = io
            continue
        m = neighbors_within(x, y, 1.0, centers, lx, ly, nx, ny, cstart, cobst, qidx, qdisp)
        c, s = math.cos(th), math.sin(th)
        alignment = 0.0
        w = 0.0
        for q in range(m):
            dx, dy = qdisp[q, 0], qdisp[q, 1]
            d2 = dx * dx + dy * dy
            d = math.sqrt(d2)
            if d > 0.0:
                alignment += (c * dx + s * dy) / d
                strength = bl + bb if d2 < b2 else bl
                w += strength * (s * dx - c * dy) / d
        dt = base / abs(alignment) if abs(alignment) > 1.0 else base
        last = t + dt >= t_stop
        if last:
            dt = t_stop - t
        dth = dt * w
        if D > 0.0:
            dth += math.sqrt(2.0 * D * dt) * standard_normal(rng)
        x += dt * c
        y += dt * s
        th += dth
        t = t_stop if last else t + dt
        stats[p, 0] += 1


def _serial_and_parallel(driver):
    """Compile one driver twice: over the thread pool (``parallel=True``, where
    ``numba.prange`` splits the particles) and on the calling thread (where ``prange`` is
    a plain ``range``: one core, no thread pool and no spin-waits).

    The serial twin is a copy of the function under its own name, so that numba's
    on-disk cache keeps the two compilations apart.
    """
    name = driver.__name__
    serial = types.FunctionType(driver.__code__, driver.__globals__, f"{name}_serial")
    serial.__qualname__ = f"{name}_serial"
    serial.__doc__ = driver.__doc__
    options = {"cache": True, "nogil": True}
    return numba.njit(parallel=True, **options)(driver), numba.njit(**options)(serial)


def _run_fast(starts, obstacles, model, control, output, msd):
    """Fast engine over all particles (``numba.prange``)."""
    for p in numba.prange(starts.x.shape[0]):
        fast_particle(p, starts, obstacles, model, control, output, msd)


def _run_reference(starts, obstacles, model, control, output, msd):
    """Reference engine over all particles (``numba.prange``)."""
    for p in numba.prange(starts.x.shape[0]):
        reference_particle(p, starts, obstacles, model, control, output, msd)


run_fast, run_fast_serial = _serial_and_parallel(_run_fast)
run_reference, run_reference_serial = _serial_and_parallel(_run_reference)

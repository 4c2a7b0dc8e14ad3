"""The numba kernels of the robust pole method: one slot's lines, pairs and track decision.

:func:`eventkit.pole_robust.robust_pole` is the plain NumPy/Python reference of
:func:`robust_slot_kernel` (same inputs, same pole and track, bit for bit); tests compare the
two. The kernel repeats the reference's arithmetic operation for operation, in its order,
because a gate decided on the last bit changes which pair wins. What the kernel does not
repeat is left to the reference's own code, called by :func:`eventkit.pole_robust.robust_pole_fast`
around it: the track's prediction (``Track.predict``: NumPy's 2x2 products may run through
BLAS, whose fused multiply-adds a kernel cannot be sure to match) and a new track's
covariance (CPython's ``x ** 2`` is libm's ``pow``, not ``x * x``).

Lines are (K, 6) float64 arrays with the columns of :data:`eventkit.lines.LINE_DTYPE`;
candidates are (M, 9) arrays with the columns of :data:`eventkit.pole_robust.CAND_FIELDS`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from eventkit._refine_kernel import refine_kernel
from eventkit.lines import _cluster_kernel, _follow_kernel, _stats_kernel
from eventkit.pole_refine import REFINE_ITERATIONS

# columns of a line (LINE_DTYPE's order)
_L_TH, _L_RHO, _L_SUP, _L_TM, _L_STT, _L_STR = range(6)
# columns of a candidate (CAND_FIELDS' order)
_TH, _W, _COL, _STR, _TOT, _TMID, _VEL, _CON, _COFF = range(9)

# merge_moving's defaults, as robust_pole calls it
_MERGE_DTHETA, _MERGE_GAP, _MERGE_SPEED = 3.0, 2.0, 50e-6
_FOLLOW_ITERATIONS = 3
_SINGLE_EDGE_MIN_HITS = 3  # pole_robust.SINGLE_EDGE_MIN_HITS (checked by the tests)
_COAST_MIN_HITS = 5        # pole_robust.COAST_MIN_HITS

# params: the config's scalars, in this order (eventkit.pole_robust.kernel_params)
(P_ROW, P_SLOT_US, P_MAX_DTHETA, P_MIN_WIDTH, P_WIDTH_LIMIT, P_MAX_TILT, P_SENSOR_W, P_RT,
 P_RR, P_MIN_SUPPORT, P_MAX_LINES, P_PRIOR, P_GATE, P_PREFERENCE, P_REPLACE, P_NOISE2,
 P_SINGLE_EDGE, P_TIMEOUT, P_MARGIN, P_ACCEL, P_MERGE, P_REFINE, P_REFINE_WINDOW,
 P_INNER_FRAC, P_MIN_EVENTS, P_MAX_SLOPE, P_DRIFT, P_COL_END, P_COAST, N_PARAMS) = range(30)

# trk: the live track and its prediction for this slot (alive = 0: none)
(T_ALIVE, T_GAP, T_COL, T_VEL, T_W0, T_SINGLE, T_STRENGTH, T_HITS, T_THETA, T_MID0, T_MID1,
 T_PRED, T_PX0, T_PX1, T_PC00, T_PC01, T_PC10, T_PC11, N_TRACK) = range(19)

# out: the pole, and what becomes of the track
(O_POLE, O_THETA, O_WIDTH, O_OFFSET, O_EDGES, O_ACTION, O_COL, O_VEL, O_X0, O_X1, O_C00,
 O_C01, O_C10, O_C11, O_MID0, O_MID1, O_STRENGTH, O_TRACK_THETA, N_OUT) = range(19)
KEEP, NEW, UPDATE, SINGLE = 0, 1, 2, 3
"""Track actions: unchanged, started from the pair, Kalman-updated, one-edge report."""

_DEG = np.pi / 180.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def column_at(theta_deg, rho, row):
    """:func:`eventkit.lines.line_column` of one line (NaN for a horizontal one)."""
    th = theta_deg * _DEG
    s = np.sin(th)
    if s == 0.0:
        return np.nan
    return (rho - row * np.cos(th)) / s


@numba.njit(cache=True, nogil=True)
def _by_support(lines):
    """Strongest first, ties in their order (``argsort(-support, kind="stable")``)."""
    return lines[np.argsort(-lines[:, _L_SUP], kind="mergesort")]


@numba.njit(cache=True, nogil=True)
def _extract(theta, rho, t, wt, rt, rr, min_support, max_lines):
    """:func:`eventkit.lines.extract_lines` of one polarity's spikes, as a (K, 6) array."""
    if theta.size == 0:
        return np.empty((0, 6))
    labels = _cluster_kernel(theta, rho, wt, rt, rr, min_support, max_lines)
    n_lines = labels.max() + 1
    out = np.empty((max(n_lines, 0), 6))
    if n_lines <= 0:
        return out
    sw, st, sr, stm, s_tt, s_tr = _stats_kernel(labels, n_lines, theta, rho, t, wt)
    out[:, _L_TH], out[:, _L_RHO], out[:, _L_SUP] = st, sr, sw
    out[:, _L_TM], out[:, _L_STT], out[:, _L_STR] = stm, s_tt, s_tr
    return out


@numba.njit(cache=True, nogil=True)
def _follow(lines, theta, rho, t, wt, rt, rr):
    """:func:`eventkit.lines.follow_motion` (the same kernel, the same sort)."""
    if lines.shape[0] == 0:
        return lines
    th = theta.astype(np.float64)
    r = rho.astype(np.float64)
    stats, ok = _follow_kernel(lines.copy(), th, r, t, wt, rt + 0.5, rr + 0.5,
                               _FOLLOW_ITERATIONS)
    return _by_support(stats[ok])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _drift(line):
    return line[_L_STR] / line[_L_STT] if line[_L_STT] > 0 else 0.0


@numba.njit(cache=True, nogil=True)
def _joinable(arr, n):
    """:func:`eventkit.lines._joinable` among the first ``n`` rows: ``(i, j)`` or (-1, -1)."""
    v = np.empty(n)
    for i in range(n):
        v[i] = _drift(arr[i])
    for i in range(n):
        for j in range(i + 1, n):
            if (abs(arr[i, _L_TH] - arr[j, _L_TH]) > _MERGE_DTHETA or v[i] * v[j] <= 0
                    or min(abs(v[i]), abs(v[j])) < _MERGE_SPEED):
                continue
            dt = arr[j, _L_TM] - arr[i, _L_TM]
            dr = arr[j, _L_RHO] - arr[i, _L_RHO]
            if abs(dr - v[i] * dt) <= _MERGE_GAP and abs(dr - v[j] * dt) <= _MERGE_GAP:
                return i, j
    return -1, -1


@numba.njit(cache=True, nogil=True)
def _pool(arr, i, j):
    """Row ``i`` becomes the union of rows ``i`` and ``j`` (:func:`eventkit.lines._pooled`)."""
    sa, sb = arr[i, _L_SUP], arr[j, _L_SUP]
    ta, tb = arr[i, _L_TM], arr[j, _L_TM]
    ra, rb = arr[i, _L_RHO], arr[j, _L_RHO]
    n = sa + sb
    t = (sa * ta + sb * tb) / n
    r = (sa * ra + sb * rb) / n
    th = (sa * arr[i, _L_TH] + sb * arr[j, _L_TH]) / n
    da, db = ta - t, tb - t
    s_tt = arr[i, _L_STT] + arr[j, _L_STT] + sa * da * da + sb * db * db
    s_tr = arr[i, _L_STR] + arr[j, _L_STR] + sa * da * (ra - r) + sb * db * (rb - r)
    arr[i, _L_TH], arr[i, _L_RHO], arr[i, _L_SUP] = th, r, n
    arr[i, _L_TM], arr[i, _L_STT], arr[i, _L_STR] = t, s_tt, s_tr


@numba.njit(cache=True, nogil=True)
def merge_moving_kernel(lines):
    """:func:`eventkit.lines.merge_moving` with its default thresholds."""
    arr = lines.copy()
    n = arr.shape[0]
    moving = 0
    for i in range(n):
        moving += abs(_drift(arr[i])) >= _MERGE_SPEED
    while moving >= 2:
        i, j = _joinable(arr, n)
        if i < 0:
            break
        _pool(arr, i, j)
        arr[j:n - 1] = arr[j + 1:n].copy()
        n -= 1
    return _by_support(arr[:n])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pair_candidates_kernel(lp, lm, params):
    """:func:`eventkit.pole_robust.pair_candidates` (rows in its order)."""
    out = np.empty((lp.shape[0] * lm.shape[0], 9))
    m = 0
    row, slot_us, prior = params[P_ROW], params[P_SLOT_US], params[P_PRIOR]
    drift, col_end = params[P_DRIFT] != 0, params[P_COL_END] != 0
    for i in range(lp.shape[0]):
        a = lp[i]
        for j in range(lm.shape[0]):
            b = lm[j]
            tc = (a[_L_TH] + b[_L_TH]) / 2
            tmid = (a[_L_TM] + b[_L_TM]) / 2
            ra, rb, beta = a[_L_RHO], b[_L_RHO], 0.0
            if drift:
                beta = (a[_L_STR] + b[_L_STR]) / (a[_L_STT] + b[_L_STT] + prior)
                ra = ra + beta * (tmid - a[_L_TM])
                rb = rb + beta * (tmid - b[_L_TM])
            ca = column_at(a[_L_TH], ra, row)
            cb = column_at(b[_L_TH], rb, row)
            sin = np.sin(tc * _DEG)
            width = abs(ca - cb) * sin
            col = (ca + cb) / 2
            vel = beta / sin * slot_us
            end = col + vel * (slot_us - tmid) / slot_us if col_end else col
            if not (abs(a[_L_TH] - b[_L_TH]) <= params[P_MAX_DTHETA]
                    and abs(tc - 90) <= params[P_MAX_TILT]
                    and width >= params[P_MIN_WIDTH] and width <= params[P_WIDTH_LIMIT]
                    and col >= 0 and col <= params[P_SENSOR_W] - 1):
                continue
            out[m] = (tc, width, end, min(a[_L_SUP], b[_L_SUP]), a[_L_SUP] + b[_L_SUP],
                      tmid, vel, ca, cb)
            m += 1
    return out[:m]


@numba.njit(cache=True, nogil=True)
def strongest(c, mask):
    """:func:`eventkit.pole_robust._strongest` among the rows where ``mask``: the first
    smallest ``(-strength, -total, width)``, or -1."""
    best = -1
    for k in range(c.shape[0]):
        if not mask[k]:
            continue
        if best < 0:
            best = k
            continue
        s, bs = -c[k, _STR], -c[best, _STR]
        t, bt = -c[k, _TOT], -c[best, _TOT]
        if s < bs or (s == bs and (t < bt or (t == bt and c[k, _W] < c[best, _W]))):
            best = k
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _consistent(c, trk, params):
    """:func:`eventkit.pole_robust._consistent`: the rows within the track's gates."""
    gap = trk[T_GAP]
    s = trk[T_PC00] + params[P_NOISE2]
    width_gate = 3 * math.sqrt(s) + 0.2 * trk[T_PX0]
    gate = params[P_GATE] * math.sqrt(gap)
    ok = np.empty(c.shape[0], np.bool_)
    for k in range(c.shape[0]):
        ok[k] = (abs(c[k, _COL] - trk[T_PRED]) <= gate
                 and abs(c[k, _W] - trk[T_PX0]) <= width_gate)
    return ok


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _single_edge(lp, lm, trk, params, out):
    """:func:`eventkit.pole_robust._single_edge`: ``(found, support)``; a pole found is in
    ``out[O_THETA:O_EDGES]``, its velocity in ``out[O_VEL]``."""
    pred = trk[T_PRED]
    half = trk[T_W0] / 2
    left, right = pred - half, pred + half
    last = params[P_SENSOR_W] - 1
    margin = params[P_MARGIN]
    if left < -margin and 0 <= right <= last:
        edge, sign = right, -1.0   # the right edge is seen; the centre lies left of it
    elif 0 <= left <= last and right > last + margin:
        edge, sign = left, 1.0
    else:
        return False, 0.0
    lines = np.concatenate((lp, lm))
    gate = params[P_GATE] * math.sqrt(trk[T_GAP])
    best, best_col = -1, 0.0
    for k in range(lines.shape[0]):  # the first of the most support, as np.argmax
        col = column_at(lines[k, _L_TH], lines[k, _L_RHO], params[P_ROW])
        if (abs(lines[k, _L_TH] - 90) <= params[P_MAX_TILT] and abs(col - edge) <= gate
                and (best < 0 or lines[k, _L_SUP] > lines[best, _L_SUP])):
            best, best_col = k, col
    if best < 0:
        return False, 0.0
    line = lines[best]
    slot_us = params[P_SLOT_US]
    vel = trk[T_VEL]
    if params[P_DRIFT] != 0:
        vel = (line[_L_STR] / (line[_L_STT] + params[P_PRIOR])
               / math.sin(math.radians(line[_L_TH])) * slot_us)
    col = best_col
    if params[P_COL_END] != 0:
        col += vel * (slot_us - line[_L_TM]) / slot_us
    out[O_THETA], out[O_WIDTH], out[O_OFFSET] = line[_L_TH], trk[T_W0], col + sign * half
    out[O_VEL] = vel
    return True, line[_L_SUP]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _coasted(trk, params, out):
    """:func:`eventkit.pole_robust._coasted`: the predicted pole into ``out``, or none."""
    out[O_POLE] = 0.0
    if (trk[T_ALIVE] == 0 or trk[T_HITS] < _COAST_MIN_HITS
            or not 0 < trk[T_GAP] <= params[P_COAST]):
        return
    col = trk[T_PRED]
    half = trk[T_W0] / 2
    if col - half < 0 or col + half > params[P_SENSOR_W] - 1:
        return
    out[O_POLE], out[O_THETA], out[O_WIDTH], out[O_OFFSET] = 1.0, trk[T_THETA], trk[T_W0], col
    out[O_EDGES] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _refined(c, ev, params):
    """:func:`eventkit.pole_robust._refined`: the candidate refitted to the events
    ``ev = (x, y, t, on)``, or as it is."""
    x, y, t, on = ev
    if x.size == 0 or params[P_REFINE] == 0:
        return c
    slot_us = params[P_SLOT_US]
    vel = c[_VEL] / slot_us
    theta = c[_TH]
    slope = -1.0 / math.tan(math.radians(theta)) if theta % 180 else 0.0
    c_on, c_off, vel, ok = refine_kernel(
        x, y, t, on, c[_CON], c[_COFF], slope, c[_TMID], vel, params[P_ROW],
        params[P_REFINE_WINDOW], params[P_INNER_FRAC], int(params[P_MIN_EVENTS]),
        REFINE_ITERATIONS, params[P_MAX_SLOPE])
    if not ok:
        return c
    out = c.copy()
    out[_CON], out[_COFF], out[_VEL] = c_on, c_off, vel * slot_us
    out[_W] = abs(c_on - c_off) * math.sin(math.radians(theta))
    mid = (c_on + c_off) / 2
    out[_COL] = mid + vel * (slot_us - c[_TMID]) if params[P_COL_END] != 0 else mid
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _report_pair(c, trk, alive, slot, params, out):
    """:func:`eventkit.pole_robust._report_pair`, for the live track ``trk`` or, unless
    ``alive``, for a new one (whose covariance the caller makes)."""
    slot_us = params[P_SLOT_US]
    col_end = params[P_COL_END] != 0
    vel, width, t_mid = c[_VEL], c[_W], c[_TMID]
    col_mid = c[_COL] - (vel * (slot_us - t_mid) / slot_us if col_end else 0.0)
    mid1 = np.int64(slot) * np.int64(slot_us) + t_mid
    gap = trk[T_GAP]
    if params[P_DRIFT] == 0:  # no measured drift: the motion between the last reports
        recent = alive and gap <= 2 and math.isfinite(trk[T_MID0])
        vel = ((col_mid - trk[T_MID0]) / (mid1 - trk[T_MID1]) * slot_us if recent else 0.0)
    elif alive:  # _plausible_velocity, with min and max as Python's
        limit = params[P_ACCEL] * gap
        lo, hi = trk[T_VEL] - limit, trk[T_VEL] + limit
        vel = lo if lo > vel else vel
        vel = hi if hi < vel else vel
    col = col_mid + (vel * (slot_us - t_mid) / slot_us if col_end else 0.0)
    out[O_COL], out[O_VEL], out[O_X0], out[O_X1] = col, vel, width, 0.0
    out[O_ACTION] = NEW
    if alive:  # _update_width with the prediction the caller made
        s = trk[T_PC00] + params[P_NOISE2]
        g0, g1 = trk[T_PC00] / s, trk[T_PC10] / s
        px0, px1 = trk[T_PX0], trk[T_PX1]
        out[O_X0], out[O_X1] = px0 + g0 * (width - px0), px1 + g1 * (width - px0)
        out[O_C00], out[O_C01] = trk[T_PC00] - g0 * trk[T_PC00], trk[T_PC01] - g0 * trk[T_PC01]
        out[O_C10], out[O_C11] = trk[T_PC10] - g1 * trk[T_PC00], trk[T_PC11] - g1 * trk[T_PC01]
        out[O_ACTION] = UPDATE
    out[O_MID0], out[O_MID1] = col_mid, mid1
    out[O_STRENGTH], out[O_TRACK_THETA] = c[_STR], c[_TH]
    out[O_POLE], out[O_THETA], out[O_WIDTH], out[O_OFFSET] = 1.0, c[_TH], width, col
    out[O_EDGES] = 2.0


@numba.njit(cache=True, nogil=True)
def _polarity_split(theta, rho, t, polarity, wt, t0, positive):
    """One polarity's spikes as the reference hands them to ``extract_lines``: int64 angles
    and distances, float64 times from ``t0``, float64 weights (ones where ``wt`` is empty)."""
    n = 0
    for i in range(theta.size):
        n += (polarity[i] > 0) == positive
    th = np.empty(n, np.int64)
    r = np.empty(n, np.int64)
    tt = np.empty(n)
    w = np.ones(n)
    k = 0
    for i in range(theta.size):
        if (polarity[i] > 0) == positive:
            th[k], r[k] = theta[i], rho[i]
            tt[k] = np.float64(np.int64(t[i]) - t0)
            if wt.size:
                w[k] = wt[i]
            k += 1
    return th, r, tt, w


@numba.njit(cache=True, nogil=True)
def _slot_lines(theta, rho, t, polarity, wt, t0, params, positive):
    """One polarity's lines: extracted, and followed and merged where ``P_MERGE``."""
    th, r, tt, w = _polarity_split(theta, rho, t, polarity, wt, t0, positive)
    rt, rr = int(params[P_RT]), int(params[P_RR])
    lines = _extract(th, r, tt, w, rt, rr, params[P_MIN_SUPPORT], int(params[P_MAX_LINES]))
    if params[P_MERGE] != 0:
        lines = merge_moving_kernel(_follow(lines, th, r, tt, w, rt, rr))
    return lines


@numba.njit(cache=True, nogil=True)
def _events(x, y, t, p, t0):
    """The slot's events as ``_refined`` takes them: float64 x, y, t from ``t0``; bool ON."""
    n = x.size
    fx, fy, ft = np.empty(n), np.empty(n), np.empty(n)
    on = np.empty(n, np.bool_)
    for i in range(n):
        fx[i], fy[i] = x[i], y[i]
        ft[i] = np.float64(t[i] - t0)
        on[i] = p[i] != 0
    return fx, fy, ft, on


@numba.njit(cache=True, nogil=True, error_model="numpy")
def robust_slot_kernel(theta, rho, t, polarity, wt, t0, ex, ey, et, ep, e_t0, slot, params,
                       trk, out):
    """One slot of :func:`eventkit.pole_robust.robust_pole` into ``out`` (``O_*``).

    ``theta, rho, t, polarity``: the slot's spikes (``t`` µs, absolute; ``t0`` the slot's
    start); ``wt`` their weights, or empty for ones; ``ex, ey, et, ep``: the slot's events
    (``e_t0`` subtracted from ``et``), or empty; ``trk``: the live track (``T_*``, its
    prediction for ``slot`` included) or ``trk[T_ALIVE] == 0``.
    """
    out[:] = 0.0
    lp = _slot_lines(theta, rho, t, polarity, wt, t0, params, True)
    lm = _slot_lines(theta, rho, t, polarity, wt, t0, params, False)
    cand = pair_candidates_kernel(lp, lm, params)
    best = strongest(cand, np.ones(cand.shape[0], np.bool_))
    floor = params[P_PREFERENCE] * cand[best, _STR] if best >= 0 else 0.0
    alive = trk[T_ALIVE] != 0
    if alive:
        if best >= 0:
            k = strongest(cand, _consistent(cand, trk, params))
            if k >= 0 and cand[k, _STR] >= floor:
                c = _refined(cand[k], _events(ex, ey, et, ep, e_t0), params)
                _report_pair(c, trk, True, slot, params, out)
                return
        if (params[P_SINGLE_EDGE] != 0 and trk[T_SINGLE] < params[P_TIMEOUT]
                and trk[T_HITS] >= _SINGLE_EDGE_MIN_HITS):
            found, support = _single_edge(lp, lm, trk, params, out)
            # a visible edge must beat every pair: a seen pair is better evidence
            if found and (best < 0 or support >= cand[best, _STR]):
                out[O_POLE], out[O_EDGES], out[O_ACTION] = 1.0, 1.0, SINGLE
                out[O_COL] = out[O_OFFSET]
                return
    if best < 0 or (alive and cand[best, _STR] < params[P_REPLACE] * trk[T_STRENGTH]):
        _coasted(trk, params, out)  # a weak pair elsewhere does not end a strong track
        return
    c = _refined(cand[best], _events(ex, ey, et, ep, e_t0), params)
    _report_pair(c, trk, False, slot, params, out)


@numba.njit(cache=True, nogil=True)
def trig_kernel(x):
    """sin and cos of each ``x`` as the kernels compute them (to check them against NumPy's)."""
    s, c = np.empty(x.size), np.empty(x.size)
    for i in range(x.size):
        s[i], c[i] = np.sin(x[i]), np.cos(x[i])
    return s, c

"""The numba kernels of the robust pole method: one slot's lines and candidate pairs.

:func:`slot_candidates_kernel` computes what
:func:`eventkit.perception.pole.target.robust_pole_reference`
computes
with NumPy before it decides (the ON and OFF lines, :func:`eventkit.perception.lines.extract_lines`
followed and merged, and :func:`eventkit.perception.pole.robust.pair_candidates`), operation for
operation in the reference's order, because a gate decided on the last bit changes which
pair wins; tests compare the two. The decision itself
(:func:`eventkit.perception.pole.target.decide`)
is the same Python code for both paths.

Lines are (K, 6) float64 arrays with the columns of :data:`eventkit.perception.lines.LINE_DTYPE`;
candidates are (M, 9) arrays with the columns of
:data:`eventkit.perception.pole.robust.CAND_FIELDS`.
"""

from __future__ import annotations

import numba
import numpy as np

from eventkit.perception._lines_kernel import cluster_kernel, follow_kernel, stats_kernel

# columns of a line (LINE_DTYPE's order)
_L_TH, _L_RHO, _L_SUP, _L_TM, _L_STT, _L_STR = range(6)
# columns of a candidate (CAND_FIELDS' order)
_TH, _W, _COL, _STR, _TOT, _TMID, _VEL, _CON, _COFF = range(9)

# merge_moving's defaults, as robust_pole_reference calls it
_MERGE_DTHETA, _MERGE_GAP, _MERGE_SPEED = 3.0, 2.0, 50e-6
_FOLLOW_ITERATIONS = 3

# params: the config's scalars, in this order (eventkit.perception.pole.robust.kernel_params)
(P_ROW, P_SLOT_US, P_MAX_DTHETA, P_MIN_WIDTH, P_WIDTH_LIMIT, P_MAX_TILT, P_SENSOR_W, P_RT,
 P_RR, P_MIN_SUPPORT, P_MAX_LINES, P_PRIOR, P_MERGE, P_DRIFT, P_COL_END, N_PARAMS) = range(16)

_DEG = np.pi / 180.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def column_at(theta_deg, rho, row):
    """:func:`eventkit.perception.lines.line_column` of one line (NaN for a horizontal one)."""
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
    """:func:`eventkit.perception.lines.extract_lines` of one polarity's spikes, as a (K, 6)
    array."""
    if theta.size == 0:
        return np.empty((0, 6))
    labels = cluster_kernel(theta, rho, wt, rt, rr, min_support, max_lines)
    n_lines = labels.max() + 1
    out = np.empty((max(n_lines, 0), 6))
    if n_lines <= 0:
        return out
    sw, st, sr, stm, s_tt, s_tr = stats_kernel(labels, n_lines, theta, rho, t, wt)
    out[:, _L_TH], out[:, _L_RHO], out[:, _L_SUP] = st, sr, sw
    out[:, _L_TM], out[:, _L_STT], out[:, _L_STR] = stm, s_tt, s_tr
    return out


@numba.njit(cache=True, nogil=True)
def _follow(lines, theta, rho, t, wt, rt, rr):
    """:func:`eventkit.perception.lines.follow_motion` (the same kernel, the same sort)."""
    if lines.shape[0] == 0:
        return lines
    th = theta.astype(np.float64)
    r = rho.astype(np.float64)
    stats, ok = follow_kernel(lines.copy(), th, r, t, wt, rt + 0.5, rr + 0.5,
                               _FOLLOW_ITERATIONS)
    return _by_support(stats[ok])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _drift(line):
    return line[_L_STR] / line[_L_STT] if line[_L_STT] > 0 else 0.0


@numba.njit(cache=True, nogil=True)
def _joinable(arr, n):
    """:func:`eventkit.perception.lines._joinable` among the first ``n`` rows: ``(i, j)`` or (-1,
    -1)."""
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
    """Row ``i`` becomes the union of rows ``i`` and ``j``
    (:func:`eventkit.perception.lines._pooled`)."""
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
    """:func:`eventkit.perception.lines.merge_moving` with its default thresholds."""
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
    """:func:`eventkit.perception.pole.robust.pair_candidates` (rows in its order)."""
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
def slot_candidates_kernel(theta, rho, t, polarity, wt, t0, params):
    """One slot's ON lines, OFF lines and candidate pairs, as
    :func:`eventkit.perception.pole.target.robust_pole_reference` computes them: ``(lp, lm, cand)``.

    ``theta, rho, t, polarity``: the slot's spikes (``t`` µs, absolute; ``t0`` the slot's
    start); ``wt`` their weights, or empty for ones.
    """
    lp = _slot_lines(theta, rho, t, polarity, wt, t0, params, True)
    lm = _slot_lines(theta, rho, t, polarity, wt, t0, params, False)
    return lp, lm, pair_candidates_kernel(lp, lm, params)


@numba.njit(cache=True, nogil=True)
def trig_kernel(x):
    """sin and cos of each ``x`` as the kernels compute them (to check them against NumPy's)."""
    s, c = np.empty(x.size), np.empty(x.size)
    for i in range(x.size):
        s[i], c[i] = np.sin(x[i]), np.cos(x[i])
    return s, c

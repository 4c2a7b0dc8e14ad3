"""The numba kernels of :mod:`eventkit.perception.lines`: clustering spikes into lines, each
line's sums, and following a moving line. Their references are in ``lines.py``
(:func:`~eventkit.perception.lines.cluster_lines_reference`, ``line_stats_reference``,
``follow_motion_reference``); the pole's kernels call these too, so they import nothing
from the module that wraps them."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def cluster_kernel(theta, rho, wt, rt, rr, min_support, max_lines):
    n = theta.size
    labels = np.full(n, -1, np.int64)
    r0 = rho.min()
    n1 = rho.max() - r0 + 1
    # only the rows within rt of a spike's angle can hold a non-zero window sum
    a_lo = max(theta.min() - rt, 0)
    n0 = min(theta.max() + rt + 1, 180) - a_lo
    # window sums, each spike added to the cells whose window holds it (and taken off again
    # when its line is removed): far fewer additions than summing every window, and exact
    # for integer weights in any order, so equal to the reference's
    box = np.zeros((n0, n1))
    for i in range(n):
        _scatter(box, theta[i] - a_lo, rho[i] - r0, rt, rr, wt[i])
    row_best = np.empty(n0)
    row_arg = np.empty(n0, np.int64)
    for a in range(n0):
        _row_max(box, a, row_best, row_arg)
    for line in range(max_lines):
        best, tk = -np.inf, 0
        for a in range(n0):  # first maximum in row-major order, as np.argmax
            if row_best[a] > best:
                best, tk = row_best[a], a
        if best < min_support:
            break
        rk = row_arg[tk]
        found = False
        for i in range(n):
            if (labels[i] < 0 and abs(theta[i] - a_lo - tk) <= rt
                    and abs(rho[i] - r0 - rk) <= rr):
                labels[i] = line
                _scatter(box, theta[i] - a_lo, rho[i] - r0, rt, rr, -wt[i])
                found = True
        if not found:
            break
        # the removed spikes lie within rt of row tk: only rows within 2 rt of it change
        for a in range(max(tk - 2 * rt, 0), min(tk + 2 * rt + 1, n0)):
            _row_max(box, a, row_best, row_arg)
    return labels


@numba.njit(cache=True, nogil=True)
def _row_max(box, a, row_best, row_arg):
    best, arg = -np.inf, 0
    for b in range(box.shape[1]):
        if box[a, b] > best:
            best, arg = box[a, b], b
    row_best[a], row_arg[a] = best, arg


@numba.njit(cache=True, nogil=True)
def _scatter(box, a, b, rt, rr, w):
    """Add ``w`` to the window sums of the cells within (rt, rr) of cell (a, b)."""
    for i in range(max(a - rt, 0), min(a + rt + 1, box.shape[0])):
        for j in range(max(b - rr, 0), min(b + rr + 1, box.shape[1])):
            box[i, j] += w


@numba.njit(cache=True, nogil=True)
def stats_kernel(labels, n_lines, theta, rho, t, wt):
    """Each line's weighted support, means and centred sums (see :data:`LINE_DTYPE`), in
    the order :func:`eventkit.perception.lines.line_stats_reference` adds them."""
    sw = np.zeros(n_lines)
    st = np.zeros(n_lines)
    sr = np.zeros(n_lines)
    stm = np.zeros(n_lines)
    for i in range(labels.size):
        k = labels[i]
        if k >= 0:
            sw[k] += wt[i]
            st[k] += wt[i] * theta[i]
            sr[k] += wt[i] * np.float64(rho[i])
            stm[k] += wt[i] * t[i]
    st /= sw
    sr /= sw
    stm /= sw
    s_tt = np.zeros(n_lines)
    s_tr = np.zeros(n_lines)
    for i in range(labels.size):
        k = labels[i]
        if k >= 0:
            dt = t[i] - stm[k]
            s_tt[k] += wt[i] * dt * dt
            s_tr[k] += wt[i] * dt * (np.float64(rho[i]) - sr[k])
    return sw, st, sr, stm, s_tt, s_tr


@numba.njit(cache=True, nogil=True)
def follow_kernel(start, th, r, tt, w, half_theta, half_rho, iterations):
    n = th.size
    taken = np.zeros(n, np.bool_)
    member = np.zeros(n, np.bool_)
    out = start.copy()
    ok = np.zeros(start.shape[0], np.bool_)
    for k in range(start.shape[0]):
        cur = start[k].copy()
        found = False
        for _ in range(iterations):
            v = cur[5] / cur[4] if cur[4] > 0 else 0.0
            sw = swr = swt = swth = 0.0
            for i in range(n):
                member[i] = (not taken[i] and abs(th[i] - cur[0]) <= half_theta
                             and abs(r[i] - cur[1] - v * (tt[i] - cur[3])) <= half_rho)
                if member[i]:
                    sw += w[i]
                    swr += w[i] * r[i]
                    swt += w[i] * tt[i]
                    swth += w[i] * th[i]
            if sw == 0.0:
                found = False
                break
            found = True
            rm, tm = swr / sw, swt / sw
            stt = str_ = 0.0
            for i in range(n):
                if member[i]:
                    dt = tt[i] - tm
                    stt += w[i] * dt * dt
                    str_ += w[i] * dt * (r[i] - rm)
            cur[0], cur[1], cur[2], cur[3], cur[4], cur[5] = swth / sw, rm, sw, tm, stt, str_
        if found:
            for i in range(n):
                if member[i]:
                    taken[i] = True
            out[k] = cur
            ok[k] = True
    return out, ok

"""The numba kernel of :func:`eventkit.perception.pole.refine.refine_pair`.

:func:`eventkit.perception.pole.refine.refine_pair_reference` is its plain NumPy reference (same
arguments, same result to round-off); tests compare the two.
"""

from __future__ import annotations

import numba
import numpy as np

from eventkit.perception._linalg import solve_small


@numba.njit(cache=True, nogil=True)
def _fit(x, dy, dt, on, c_on, c_off, slope, vel, half, inner, min_events):
    """One selection and least-squares fit of both sheets; (solution, ok).

    An event counts for its polarity's edge when its residual from that edge's sheet lies
    within ``half``, and within ``inner`` on the side of the other edge. The normal
    equations add ``row[p]·row[q]`` per event for the design row ``(on, off, dy, dt)``; only
    the upper triangle's non-zero terms are added (a product commutes exactly, and adding a
    zero term changes no sum: they start at +0 and never become -0)."""
    m = np.zeros((4, 4))
    b = np.zeros(4)
    n_on = 0
    n_off = 0
    toward_on = c_off - c_on   # the OFF edge's side, seen from the ON edge
    lim = min(half, inner)
    lo_on, hi_on = (-half, lim) if toward_on > 0 else (-lim, half)
    lo_off, hi_off = (-half, lim) if -toward_on > 0 else (-lim, half)
    for i in range(x.shape[0]):
        shift = slope * dy[i] + vel * dt[i]
        if on[i]:
            r = x[i] - c_on - shift
            if not (r >= lo_on and r <= hi_on):
                continue
            n_on += 1
            m[0, 2] += dy[i]
            m[0, 3] += dt[i]
            b[0] += x[i]
        else:
            r = x[i] - c_off - shift
            if not (r >= lo_off and r <= hi_off):
                continue
            n_off += 1
            m[1, 2] += dy[i]
            m[1, 3] += dt[i]
            b[1] += x[i]
        m[2, 2] += dy[i] * dy[i]
        m[2, 3] += dy[i] * dt[i]
        m[3, 3] += dt[i] * dt[i]
        b[2] += dy[i] * x[i]
        b[3] += dt[i] * x[i]
    if min(n_on, n_off) < min_events:
        return b, False
    m[0, 0], m[1, 1] = n_on, n_off
    for p in range(4):
        for q in range(p):
            m[p, q] = m[q, p]
    return solve_small(m, b)


@numba.njit(cache=True, nogil=True)
def refine_kernel(x, y, t, on, c_on, c_off, slope, t_mid, vel, row, half, inner_frac,
                  min_events, iterations, max_slope):
    """(c_on, c_off, velocity, ok): see :func:`eventkit.perception.pole.refine.refine_pair`."""
    n = x.shape[0]
    dy = np.empty(n)
    dt = np.empty(n)
    for i in range(n):
        dy[i] = y[i] - row
        dt[i] = t[i] - t_mid
    for _ in range(iterations):
        sol, ok = _fit(x, dy, dt, on, c_on, c_off, slope, vel, half, np.inf, min_events)
        if not ok:
            return c_on, c_off, vel, False
        c_on, c_off, slope, vel = sol[0], sol[1], sol[2], sol[3]
    inner = inner_frac * abs(c_off - c_on)
    sol, ok = _fit(x, dy, dt, on, c_on, c_off, slope, vel, half, inner, min_events)
    if ok:
        mid = (c_on + c_off) / 2
        half_width = (sol[1] - sol[0]) / 2
        c_on, c_off = mid - half_width, mid + half_width
    if abs(slope) > max_slope:
        return c_on, c_off, vel, False
    return c_on, c_off, vel, True

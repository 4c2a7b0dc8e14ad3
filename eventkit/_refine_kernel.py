"""The numba kernel of :func:`eventkit.pole_refine.refine_pair`.

:func:`eventkit.pole_refine.refine_pair_reference` is its plain NumPy reference (same
arguments, same result to round-off); tests compare the two.
"""

from __future__ import annotations

import numba
import numpy as np

from eventkit._linalg import solve_small


@numba.njit(cache=True, nogil=True)
def _fit(x, dy, dt, on, c_on, c_off, slope, vel, half, inner, min_events):
    """One selection and least-squares fit of both sheets; (solution, ok).

    An event counts for its polarity's edge when its residual from that edge's sheet lies
    within ``half``, and within ``inner`` on the side of the other edge."""
    m = np.zeros((4, 4))
    b = np.zeros(4)
    n_on = 0
    n_off = 0
    toward_on = c_off - c_on   # the OFF edge's side, seen from the ON edge
    lim = min(half, inner)
    for i in range(x.shape[0]):
        shift = slope * dy[i] + vel * dt[i]
        if on[i]:
            r = x[i] - c_on - shift
            toward = toward_on
        else:
            r = x[i] - c_off - shift
            toward = -toward_on
        if toward > 0:
            keep = r >= -half and r <= lim
        else:
            keep = r <= half and r >= -lim
        if not keep:
            continue
        row0 = 1.0 if on[i] else 0.0
        row1 = 1.0 - row0
        row = (row0, row1, dy[i], dt[i])
        for p in range(4):
            for q in range(4):
                m[p, q] += row[p] * row[q]
            b[p] += row[p] * x[i]
        if on[i]:
            n_on += 1
        else:
            n_off += 1
    if min(n_on, n_off) < min_events:
        return b, False
    return solve_small(m, b)


@numba.njit(cache=True, nogil=True)
def refine_kernel(x, y, t, on, c_on, c_off, slope, t_mid, vel, row, half, inner_frac,
                  min_events, iterations, max_slope):
    """(c_on, c_off, velocity, ok): see :func:`eventkit.pole_refine.refine_pair`."""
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

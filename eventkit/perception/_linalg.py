"""A small dense linear solve for numba kernels (the refit's 4×4, the depth fit's 6×6).

Gaussian elimination with partial pivoting; the kernels' NumPy references use
``np.linalg.solve`` on the same normal equations, and tests compare the two.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def solve_small(m, b):
    """Solve ``m @ s = b`` for a small square ``m``: ``(s, ok)``; ``ok`` is False when a
    pivot vanishes (relative to the largest entry) or the solution is not finite."""
    k = b.shape[0]
    a = m.copy()
    r = b.copy()
    scale = 0.0
    for i in range(k):
        for j in range(k):
            scale = max(scale, abs(a[i, j]))
    if not scale > 0.0:
        return r, False
    for c in range(k):
        p = c
        for i in range(c + 1, k):
            if abs(a[i, c]) > abs(a[p, c]):
                p = i
        if abs(a[p, c]) <= 1e-13 * scale:
            return r, False
        if p != c:
            for j in range(k):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            r[c], r[p] = r[p], r[c]
        for i in range(c + 1, k):
            f = a[i, c] / a[c, c]
            for j in range(c, k):
                a[i, j] -= f * a[c, j]
            r[i] -= f * r[c]
    for c in range(k - 1, -1, -1):
        s = r[c]
        for j in range(c + 1, k):
            s -= a[c, j] * r[j]
        r[c] = s / a[c, c]
    for c in range(k):
        if not np.isfinite(r[c]):
            return r, False
    return r, True

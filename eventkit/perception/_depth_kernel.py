"""The numba kernel of :func:`eventkit.perception.depth.robust_fit`.

:func:`eventkit.perception.depth.robust_fit_reference` is its plain NumPy reference (same result to
round-off); tests compare the two.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from eventkit.perception._linalg import solve_small


@numba.njit(cache=True, nogil=True)
def _row(x, s, sm, omega, k, out):
    """The design row ``[1, s − s̄, sin ωx, cos ωx, sin 2ωx, cos 2ωx][:k]`` (``s`` the line's
    crawl time, ``x`` the gait's clock)."""
    out[0] = 1.0
    out[1] = s - sm
    if k > 2:
        out[2] = math.sin(omega * x)
        out[3] = math.cos(omega * x)
        out[4] = math.sin(2 * omega * x)
        out[5] = math.cos(2 * omega * x)


@numba.njit(cache=True, nogil=True)
def _fitted(x, s, omega, k, coef, row):
    """The fit's ``1/w`` at one sample (``row`` is scratch space for its design row)."""
    _row(x, s, 0.0, omega, k, row)
    f = coef[0] + coef[1] * s
    for p in range(2, k):
        f += coef[p] * row[p]
    return f


@numba.njit(cache=True, nogil=True)
def _wls(x, s, w, keep, omega, k):
    """Weighted (``w⁴``) least squares of ``1/w`` on the design; ``(coef, ok, var)`` with
    ``coef[0]`` the value at ``s = 0``, ``coef[1]`` the slope and ``var`` the slope's entry
    of the inverse normal matrix (its variance per unit residual variance)."""
    sw = 0.0
    sx = 0.0
    for i in range(x.shape[0]):
        if keep[i]:
            wt = w[i] ** 4
            sw += wt
            sx += wt * s[i]
    coef = np.zeros(k)
    if not sw > 0:
        return coef, False, np.nan
    xm = sx / sw
    m = np.zeros((k, k))
    b = np.zeros(k)
    row = np.empty(k)
    for i in range(x.shape[0]):
        if not keep[i]:
            continue
        wt = w[i] ** 4
        _row(x[i], s[i], xm, omega, k, row)
        y = 1.0 / w[i]
        for p in range(k):
            for q in range(k):
                m[p, q] += wt * row[p] * row[q]
            b[p] += wt * row[p] * y
    if k == 2:
        # the reference's closed form: slope from the centred sums, then the intercept
        if not m[1, 1] > 0:
            return coef, False, np.nan
        coef[1] = b[1] / m[1, 1]
        coef[0] = b[0] / sw - coef[1] * xm
        return coef, True, 1.0 / m[1, 1]
    coef, ok = solve_small(m, b)
    coef[0] -= coef[1] * xm
    unit = np.zeros(k)
    unit[1] = 1.0
    inv, ok_inv = solve_small(m, unit)
    return coef, ok and ok_inv, inv[1]


@numba.njit(cache=True, nogil=True)
def fit_kernel(t_us, w, outlier_px, omega, lag_us):
    """``(alpha, beta, beta_rel_se, keep, ok)``: see
    :func:`eventkit.perception.depth.robust_fit`."""
    n = t_us.shape[0]
    k = 6 if omega > 0 else 2
    x = np.empty(n)
    s = np.empty(n)
    keep = np.empty(n, np.bool_)
    s_last = max(t_us[n - 1] - lag_us, 0.0)
    for i in range(n):
        x[i] = (t_us[i] - t_us[n - 1]) * 1e-6
        s[i] = (max(t_us[i] - lag_us, 0.0) - s_last) * 1e-6
        keep[i] = np.isfinite(w[i]) and w[i] > 0
    need = 3 + (k - 2)
    if keep.sum() < need:
        return np.nan, np.nan, np.nan, keep, False
    coef, ok, _ = _wls(x, s, w, keep, omega, k)
    if not ok:
        return np.nan, np.nan, np.nan, keep, False
    # residuals in px: the fitted width against the measured one
    resid = np.full(n, np.inf)
    row = np.empty(k)
    for i in range(n):
        if not keep[i]:
            continue
        f = _fitted(x[i], s[i], omega, k, coef, row)
        if f != 0.0:
            fit_w = 1.0 / f
            if np.isfinite(fit_w) and fit_w > 0:
                resid[i] = w[i] - fit_w
    finite = np.isfinite(resid)
    scale = 0.1
    if finite.any():
        scale = max(1.4826 * np.median(np.abs(resid[finite])), 0.1)
    for i in range(n):
        keep[i] = abs(resid[i]) <= outlier_px * scale
    if keep.sum() < need:
        return np.nan, np.nan, np.nan, keep, False
    coef, ok, var = _wls(x, s, w, keep, omega, k)
    if not ok:
        return np.nan, np.nan, np.nan, keep, False
    alpha, beta = coef[0], coef[1]
    if not (beta < 0 and alpha > 0):
        return np.nan, np.nan, np.nan, keep, False
    return alpha, beta, _slope_rel_se(x, s, w, keep, omega, k, coef, var), keep, True


@numba.njit(cache=True, nogil=True)
def _slope_rel_se(x, s, w, keep, omega, k, coef, var):
    """The slope's standard error relative to it: the weighted residual variance (``n − k``
    degrees of freedom) times ``var``, square-rooted, over ``|β|``."""
    n_keep = 0
    ss = 0.0
    row = np.empty(k)
    for i in range(x.shape[0]):
        if not keep[i]:
            continue
        f = _fitted(x[i], s[i], omega, k, coef, row)
        ss += w[i] ** 4 * (1.0 / w[i] - f) ** 2
        n_keep += 1
    if n_keep <= k or not var >= 0:
        return np.inf
    return math.sqrt(ss / (n_keep - k) * var) / abs(coef[1])

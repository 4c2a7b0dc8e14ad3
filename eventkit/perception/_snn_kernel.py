"""The numba kernels of :mod:`eventkit.perception.snn` and the constant tables they read.

:func:`eventkit.perception.snn.hough_reference` is the plain-Python reference of
:func:`_hough_kernel`;
tests compare them spike for spike. The network's arithmetic is described in
``docs/snn.md``.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

N_THETA = 180
"""Number of angles: ``theta = 0..179`` degrees, 1 degree apart (paper, Sect. 4.1)."""

N_RHO = 180
"""Number of distances of the paper's DVS128: ``rho = 1..180`` px (paper, Sect. 4.1); other
sensors have :func:`rho_count` of them."""


def rho_count(width: int, height: int) -> int:
    """Distances of a ``width`` x ``height`` sensor's grid: ``rho = 1..⌈d⌉`` with ``d`` the
    distance from the first pixel's centre to the last one's, so every pixel reaches the
    grid on the angles where its ``rho`` is positive (180 on the DVS128, the paper's).

    Examples
    --------
    >>> rho_count(128, 128), rho_count(240, 180), rho_count(346, 260), rho_count(640, 480)
    (180, 299, 432, 799)
    """
    return max(1, math.ceil(math.hypot(width - 1, height - 1)))

_SIN = np.sin(np.deg2rad(np.arange(N_THETA, dtype=np.float64)))
_COS = np.cos(np.deg2rad(np.arange(N_THETA, dtype=np.float64)))

# The kernel runs its per-angle loops in blocks of _BLOCK angles (the vector loops then need
# no scalar tail); the tables are padded with angles whose rho is never valid.
_BLOCK = 8
_SIN_K = np.concatenate([_SIN, np.full(2 * _BLOCK, -1000.0)])
_COS_K = np.concatenate([_COS, np.full(2 * _BLOCK, -1000.0)])
for _a in (_SIN, _COS, _SIN_K, _COS_K):
    _a.flags.writeable = False

# Index of the dummy cell, after the 180 x 180 neurons of the DVS128, that absorbs the angles
# of an event whose rho is outside 1..180 (it always stays 0); a sensor with n_rho distances
# has it at N_THETA * n_rho (dummy_index).
_DUMMY = N_THETA * N_RHO


def dummy_index(n_rho: int) -> int:
    """The dummy cell's index, after the ``N_THETA * n_rho`` neurons."""
    return N_THETA * n_rho

# Potentials are int32. Threshold + input must fit in 2**29 units, and the leak term of the
# encoding (leak * (t - t_base)) is kept below 2**30 by moving t_base forward (exactly).
_MAX_UNITS = 2**29
_REBASE = 2**30


@numba.njit(cache=True, nogil=True)
def _rebase(w, leak_units, dt):
    """Move the encoding's time origin forward by ``dt`` µs (exact)."""
    if dt >= 2**31:
        w[:] = 0  # leak_units >= 1, so every |v| has decayed to 0
        return
    d = leak_units * dt
    for q in range(w.shape[0]):
        wv = np.int64(w[q])
        if wv > 0:
            m = wv - d
            w[q] = m if m > 0 else 0
        elif wv < 0:
            m = -wv - d
            w[q] = -m if m > 0 else 0


@numba.njit(cache=True, nogil=True)
def _theta_range_kernel(width, height, sin_t, cos_t, n_rho):
    """First and one-past-last angle with a valid rho, for every pixel (row-major)."""
    lo = np.zeros(width * height, np.uint8)
    hi = np.zeros(width * height, np.uint8)
    for yy in range(height):
        for xx in range(width):
            xf = np.float64(xx)
            yf = np.float64(yy)
            first = -1
            last = -1
            for j in range(N_THETA):
                u = xf * sin_t[j] + yf * cos_t[j] + 0.5
                if u >= 1.0 and u < n_rho + 1.0:
                    if first < 0:
                        first = j
                    last = j
            if first >= 0:
                lo[yy * width + xx] = first
                hi[yy * width + xx] = last + 1
    return lo, hi


@functools.lru_cache(maxsize=8)
def _theta_ranges(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel angle ranges for a sensor (a constant of the sensor size, not state)."""
    lo, hi = _theta_range_kernel(width, height, _SIN, _COS, rho_count(width, height))
    lo.flags.writeable = False
    hi.flags.writeable = False
    return lo, hi


# A per-pixel table of neuron indices saves the index arithmetic (a quarter of the kernel's
# time) but costs 2 bytes per pixel and angle; sensors whose table would exceed this compute
# the indices per event instead.
_TABLE_MAX_BYTES = 64 * 2**20


@numba.njit(cache=True, nogil=True)
def _index_table_kernel(width, height, sin_t, cos_t, n_rho, table):
    """Flat neuron index of every padded angle of every pixel (the dummy where rho is invalid),
    into ``table`` (uint16 or uint32, as the indices need).

    Row ``y * width + x``, column ``j``: the same expression as the kernel's step (1).
    """
    nbuf = sin_t.shape[0]
    table[:] = N_THETA * n_rho
    for yy in range(height):
        for xx in range(width):
            xf = np.float64(xx)
            yf = np.float64(yy)
            for j in range(nbuf):
                u = xf * sin_t[j] + yf * cos_t[j] + 0.5
                if u >= 1.0 and u < n_rho + 1.0:
                    table[yy * width + xx, j] = j * n_rho + np.int32(u) - 1
    return table


@functools.lru_cache(maxsize=2)
def _index_table(width: int, height: int) -> np.ndarray:
    """:func:`_index_table_kernel` for a sensor, or an empty table where it is too large."""
    n_rho = rho_count(width, height)
    dtype = np.uint16 if dummy_index(n_rho) < 2**16 else np.uint32
    if width * height * _SIN_K.size * np.dtype(dtype).itemsize > _TABLE_MAX_BYTES:
        return np.empty((0, 0), np.uint16)
    table = np.empty((width * height, _SIN_K.size), dtype)
    _index_table_kernel(width, height, _SIN_K, _COS_K, n_rho, table)
    table.flags.writeable = False
    return table


@numba.njit(cache=True, nogil=True, inline="always")
def _charged(wv, lt, s):
    """The potential ``v`` after the leak to now and the input ``s``, from its encoding ``wv``.

    Numba widens int32 arithmetic to int64, which halves the kernel's vector width; the casts
    keep every step in 32 bits, exactly so: ``|w|`` stays below 2**31 (see the bounds above).
    """
    a = max(np.int32(abs(wv) - lt), np.int32(0))
    return np.int32((a if wv > 0 else np.int32(-a)) + s)


@numba.njit(cache=True, nogil=True, inline="always")
def _encoded(v, lt):
    """The encoding ``sign(v) * (|v| + lt)`` of a potential ``v`` (int32, like ``v``)."""
    return np.int32(v + lt) if v > 0 else (np.int32(v - lt) if v < 0 else np.int32(0))


@numba.njit(cache=True, nogil=True)
def _hough_kernel(t, x, y, p, start, w, refr, use_refr, theta_lo, theta_hi, table, width,
                  sin_t, cos_t, t_base, max_dt, input_units, leak_units, threshold_units,
                  inhibition, refractory_us, out_t, out_theta, out_rho, out_pol, n_rho):
    """Run events ``start..`` through the network.

    Returns ``(next event, spikes written, t_base)``. Stops early, before an event, when
    fewer than 180 output slots are left, so that the caller can empty the buffers and call
    again. ``max_dt`` is the largest ``t - t_base`` (µs) for which ``leak_units * (t -
    t_base)`` stays below 2**30; beyond it the time origin moves forward.

    Per event: (1) the flat neuron index of every angle in the pixel's range (an invalid
    rho, or a neuron in its refractory period, goes to the dummy cell, which is reset to 0
    after each event); (2) gather the potentials; (3) decay, add and test them all,
    vectorised; (4) if none fired, scatter them back; otherwise write back those before the
    first firing angle and go on one angle at a time, so that each reset is seen by the
    angles after it.
    """
    n = t.shape[0]
    cap = out_t.shape[0]
    nbuf = sin_t.shape[0]
    dummy = N_THETA * n_rho
    use_table = table.shape[0] > 0
    idx = np.empty(nbuf, np.uint32)
    wl = np.empty(nbuf, np.int32)
    nw = np.empty(nbuf, np.int32)
    zero = np.int32(0)
    thr = np.int32(threshold_units)
    s_on = np.int32(input_units)
    s_off = np.int32(-input_units)
    k = 0
    i = start
    while i < n:
        if cap - k < N_THETA:
            break
        ti = t[i]
        dt = ti - t_base
        if dt > max_dt:
            _rebase(w, leak_units, dt)
            t_base = ti
            dt = 0
        lt = np.int32(leak_units * dt)
        s = s_on if p[i] != 0 else s_off
        xi = np.int64(x[i])
        yi = np.int64(y[i])
        pix = yi * width + xi
        lo = np.int64(theta_lo[pix])
        m = (np.int64(theta_hi[pix]) - lo + (_BLOCK - 1)) // _BLOCK * _BLOCK
        xf = np.float64(xi)
        yf = np.float64(yi)
        # (1) rho = floor(u) is valid iff 1 <= u < n_rho + 1, and then floor(u) == int(u).
        if use_table:
            row = table[pix]
            for q in range(m):
                idx[q] = row[lo + q]
        else:
            for q in range(m):
                j = lo + q
                u = xf * sin_t[j] + yf * cos_t[j] + 0.5
                ok = (u >= 1.0) & (u < n_rho + 1.0)
                r = np.int32(u)
                idx[q] = j * n_rho + r - 1 if ok else dummy
        if use_refr:
            # A neuron in its refractory period has v = 0 and ignores its input: leaving it
            # alone is the same, so its input goes to the dummy cell.
            for q in range(m):
                if ti < refr[idx[q]]:
                    idx[q] = dummy
        # (2) gather
        for q in range(m):
            wl[q] = w[idx[q]]
        # (3) |v| <- max(|v| - leak (t - t_last), 0) with the sign kept; v <- v + s.
        # The dummy cell is 0 when gathered, so its v is s: it can fire only if the
        # threshold is one input or less, and (4) then skips it.
        fire = False
        for q in range(m):
            v = _charged(wl[q], lt, s)
            fire |= np.int32(abs(v)) >= thr
            nw[q] = _encoded(v, lt)
        # (4) scatter
        if not fire:
            for q in range(m):
                w[idx[q]] = nw[q]
        else:
            q0 = 0
            while True:
                v = _charged(wl[q0], lt, s)
                if np.int32(abs(v)) >= thr and idx[q0] != dummy:
                    break
                q0 += 1
                if q0 == m:
                    break
            for q in range(q0):
                w[idx[q]] = nw[q]
            for q in range(q0, m):
                f = idx[q]
                if f == dummy:
                    continue
                v = _charged(w[f], lt, s)
                if np.int32(abs(v)) >= thr:
                    j = lo + q
                    c = np.int64(f) - j * n_rho
                    out_t[k] = ti
                    out_theta[k] = j
                    out_rho[k] = c + 1
                    out_pol[k] = 1 if v > 0 else -1
                    k += 1
                    for jj in range(max(j - inhibition, 0), min(j + inhibition, N_THETA - 1) + 1):
                        for cc in range(max(c - inhibition, 0), min(c + inhibition, n_rho - 1) + 1):
                            w[jj * n_rho + cc] = zero
                    if use_refr:
                        refr[f] = ti + refractory_us
                else:
                    w[f] = _encoded(v, lt)
        w[dummy] = zero
        i += 1
    return i, k, t_base

"""The numba kernel that packs event columns into :data:`eventkit.events.EVENT_DTYPE` rows.

NumPy fills one field of the packed 13-byte rows at a time through its unaligned strided
copy (about 0.6 ns per field and event); this loop writes each row's four fields at once,
in about half the time. ``eventkit.io.recording._pack`` is its NumPy reference (which also
converts other column dtypes); tests compare the two.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True)
def pack_kernel(out, t, x, y, p):
    """``out[i] = (t[i], x[i], y[i], p[i])`` for every row of ``out`` (columns of the
    fields' own dtypes, at least as long as ``out``)."""
    for i in range(out.shape[0]):
        row = out[i]
        row.t = t[i]
        row.x = x[i]
        row.y = y[i]
        row.p = p[i]


@numba.njit(cache=True, nogil=True)
def unpack_kernel(events, t_offset, t, x, y, p):
    """The columns of ``events`` (``t`` less ``t_offset``) into ``t``, ``x``, ``y``, ``p``;
    returns whether ``t`` ever decreases, and the largest ``x`` and ``y`` (0 when empty)."""
    decreases = False
    x_max = 0
    y_max = 0
    previous = 0
    for i in range(events.shape[0]):
        row = events[i]
        ti = row.t - t_offset
        t[i] = ti
        x[i] = row.x
        y[i] = row.y
        p[i] = row.p
        if i > 0 and ti < previous:
            decreases = True
        previous = ti
        x_max = max(x_max, row.x)
        y_max = max(y_max, row.y)
    return decreases, x_max, y_max

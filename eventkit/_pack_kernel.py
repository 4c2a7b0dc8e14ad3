"""The numba kernel that packs event columns into :data:`eventkit.events.EVENT_DTYPE` rows.

NumPy fills one field of the packed 13-byte rows at a time through its unaligned strided
copy (about 0.6 ns per field and event); this loop writes each row's four fields at once,
in about half the time. ``eventkit.recording._pack`` is its NumPy reference (which also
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

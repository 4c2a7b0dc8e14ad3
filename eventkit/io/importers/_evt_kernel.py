"""The numba kernels that decode and encode Prophesee EVT 2.0, 2.1 and 3.0 words.

Each decoder walks a block of words from ``start``, carries its whole state (time high, time
low, loop count, y, vector base, polarity) in the ``state`` array from one call to the next,
and stops early when the output array could not hold the largest number of events one more
word can make (12 in EVT 3.0, 32 in EVT 2.1), so a file of any length is decoded in bounded
memory and a block may be cut anywhere. Counts of what was decoded and skipped go to
``counts`` (indices ``C_*``), an event outside the sensor stops the walk and is described in
``err`` (``err[0] = ERR_BOUNDS``, word index, x, y).

The rules are the vendor's (Prophesee's format documentation, and OpenEB's decoders where it
is silent); ``docs/formats.md`` lists them, and the plain-Python references in
:mod:`eventkit.io.importers.evt` (``decode_evt3_reference`` etc.) implement them word by word.
The encoders, used by :mod:`eventkit.io.export`, write only words every decoder reads alike.
"""

from __future__ import annotations

import numba
import numpy as np

# counts[...]: what a decoder saw
C_EVENTS = 0           # CD events produced
C_TRIGGERS = 1         # EXT_TRIGGER words (counted, not kept)
C_LOOPS = 2            # time-high loops counted (2**24 us in EVT 3.0, 2**34 us in EVT 2.x)
C_BEFORE_TIME_HIGH = 3  # words before the first TIME_HIGH (no time base yet: skipped)
C_OTHERS = 4           # OTHERS words (extensions: rate-control counters, monitoring, ...)
C_CONTINUED = 5        # CONTINUED / CONTINUED_4 / CONTINUED_12 words
C_UNKNOWN = 6          # words of a reserved type
C_NO_Y = 7             # EVT 3.0 event or vector words before any EVT_ADDR_Y
C_NO_BASE = 8          # EVT 3.0 vector words before any VECT_BASE_X
C_BACKWARDS = 9        # TIME_HIGH words that went back without being a loop
N_COUNTS = 10

ERR_BOUNDS = 1
"""``err[0]`` when an event lies outside the sensor."""

# state[...] of the EVT 3.0 decoder
S3_STARTED, S3_HIGH, S3_LOW, S3_LOOPS, S3_Y, S3_BASE, S3_POL, S3_T0 = range(8)
# state[...] of the EVT 2.0 / 2.1 decoders: the time base in us (loops included), t0
S2_STARTED, S2_BASE, S2_T0 = range(3)

EVT3_LOOP_HALF = 1 << 11
"""A TIME_HIGH at least this much below the previous one is a loop (OpenEB's EVT 3.0 rule)."""
EVT3_MAX_STEP = (1 << 11) - 1
"""Largest TIME_HIGH step up the EVT 3.0 encoder writes."""
EVT2_MAX_BASE = ((1 << 28) - 1) << 6
"""Largest EVT 2.x time base, us; 2**34 us is one loop."""
EVT2_LOOP_SLACK = 10_000
"""OpenEB's EVT 2.0 decoder counts a loop when the base drops by at least
``EVT2_MAX_BASE - EVT2_LOOP_SLACK`` us."""


@numba.njit(cache=True, nogil=True)
def _event(out, n, t, x, y, p):
    row = out[n]
    row.t = t
    row.x = x
    row.y = y
    row.p = p


@numba.njit(cache=True, nogil=True)
def _bounds(err, i, x, y):
    err[0] = ERR_BOUNDS
    err[1] = i
    err[2] = x
    err[3] = y


@numba.njit(cache=True, nogil=True, inline="always")
def _count_skipped(kind, counts, continued):
    """Count a word of type ``kind`` that carries no event: a trigger, an OTHERS word, a
    CONTINUED word (type 0xF, or ``continued`` as well: EVT 3.0's CONTINUED_4 is 0x7), or a
    reserved type."""
    if kind == 0xA:
        counts[C_TRIGGERS] += 1
    elif kind == 0xE:
        counts[C_OTHERS] += 1
    elif kind == 0xF or kind == continued:
        counts[C_CONTINUED] += 1
    else:
        counts[C_UNKNOWN] += 1


@numba.njit(cache=True, nogil=True)
def decode_evt3_kernel(words, start, state, counts, err, out, width, height):
    """Decode 16-bit EVT 3.0 ``words[start:]``; returns ``(events written, next word)``."""
    started = state[S3_STARTED]
    high = state[S3_HIGH]
    low = state[S3_LOW]
    loops = state[S3_LOOPS]
    y = state[S3_Y]
    base = state[S3_BASE]
    pol = state[S3_POL]
    t0 = state[S3_T0]
    cap = out.shape[0]
    n = 0
    i = start
    failed = False
    while i < words.shape[0] and n + 12 <= cap and not failed:
        w = np.int64(words[i])
        kind = w >> 12
        payload = w & 0xFFF
        if started == 0:
            if kind == 0x8:
                started = 1
                high = payload
                low = 0
            else:
                counts[C_BEFORE_TIME_HIGH] += 1
        elif kind == 0x2:  # EVT_ADDR_X: one event at the current y and time
            if y < 0:
                counts[C_NO_Y] += 1
            else:
                x = w & 0x7FF
                if x >= width or y >= height:
                    _bounds(err, i, x, y)
                    failed = True
                else:
                    _event(out, n, t0 + (loops << 24) + (high << 12) + low, x, y, (w >> 11) & 1)
                    n += 1
        elif kind == 0x0:  # EVT_ADDR_Y (bit 11, master/slave, is not part of y)
            y = w & 0x7FF
        elif kind == 0x3:  # VECT_BASE_X
            base = w & 0x7FF
            pol = (w >> 11) & 1
        elif kind == 0x4 or kind == 0x5:  # VECT_12 / VECT_8
            size = 12 if kind == 0x4 else 8
            if y < 0:
                counts[C_NO_Y] += 1
            elif base < 0:
                counts[C_NO_BASE] += 1
            else:
                t = t0 + (loops << 24) + (high << 12) + low
                for b in range(size):
                    if (payload >> b) & 1:
                        x = base + b
                        if x >= width or y >= height:
                            _bounds(err, i, x, y)
                            failed = True
                            break
                        _event(out, n, t, x, y, pol)
                        n += 1
            if base >= 0 and not failed:
                base += size
        elif kind == 0x6:  # EVT_TIME_LOW: a later one replaces an earlier one
            low = payload
        elif kind == 0x8:  # EVT_TIME_HIGH
            if high >= payload + EVT3_LOOP_HALF:
                loops += 1
                counts[C_LOOPS] += 1
            elif payload < high:
                counts[C_BACKWARDS] += 1
            if payload != high:
                low = 0  # until the TIME_LOW that follows
            high = payload
        else:
            _count_skipped(kind, counts, 0x7)
        if not failed:
            i += 1
    counts[C_EVENTS] += n
    state[S3_STARTED] = started
    state[S3_HIGH] = high
    state[S3_LOW] = low
    state[S3_LOOPS] = loops
    state[S3_Y] = y
    state[S3_BASE] = base
    state[S3_POL] = pol
    return n, i


@numba.njit(cache=True, nogil=True)
def _evt2_time_high(base, value, counts, exact_loop):
    """The new EVT 2.x time base (us) after a TIME_HIGH ``value`` (28 bits)."""
    loop_start = (base >> 34) << 34
    new = loop_start + (value << 6)
    if new < base:
        drop = base - new
        if (exact_loop and drop >= EVT2_MAX_BASE) or (
                not exact_loop and drop >= EVT2_MAX_BASE - EVT2_LOOP_SLACK):
            new += 1 << 34
            counts[C_LOOPS] += 1
        else:
            counts[C_BACKWARDS] += 1
    return new


@numba.njit(cache=True, nogil=True)
def decode_evt2_kernel(words, start, state, counts, err, out, width, height):
    """Decode 32-bit EVT 2.0 ``words[start:]``; returns ``(events written, next word)``."""
    started = state[S2_STARTED]
    base = state[S2_BASE]
    t0 = state[S2_T0]
    cap = out.shape[0]
    n = 0
    i = start
    while i < words.shape[0] and n < cap:
        w = np.int64(words[i])
        kind = w >> 28
        if started == 0:
            if kind == 0x8:
                started = 1
                base = (w & 0xFFFFFFF) << 6
            else:
                counts[C_BEFORE_TIME_HIGH] += 1
        elif kind <= 0x1:  # CD_OFF / CD_ON
            x = (w >> 11) & 0x7FF
            y = w & 0x7FF
            if x >= width or y >= height:
                _bounds(err, i, x, y)
                break
            _event(out, n, t0 + base + ((w >> 22) & 0x3F), x, y, kind)
            n += 1
        elif kind == 0x8:
            base = _evt2_time_high(base, w & 0xFFFFFFF, counts, False)
        else:
            _count_skipped(kind, counts, 0xF)
        i += 1
    counts[C_EVENTS] += n
    state[S2_STARTED] = started
    state[S2_BASE] = base
    return n, i


@numba.njit(cache=True, nogil=True)
def decode_evt21_kernel(words, start, state, counts, err, out, width, height,
                        high_half):
    """Decode EVT 2.1 ``words[start:]``, given as ``(N, 2)`` uint32 halves (``high_half``: the
    column of bits 63..32); returns ``(events written, next word)``."""
    started = state[S2_STARTED]
    base = state[S2_BASE]
    t0 = state[S2_T0]
    low_half = 1 - high_half
    cap = out.shape[0]
    n = 0
    i = start
    failed = False
    while i < words.shape[0] and n + 32 <= cap and not failed:
        hi = np.int64(words[i, high_half])
        kind = hi >> 28
        if started == 0:
            if kind == 0x8:
                started = 1
                base = _evt2_time_high(0, hi & 0xFFFFFFF, counts, True)
            else:
                counts[C_BEFORE_TIME_HIGH] += 1
        elif kind <= 0x1:  # EVT_NEG / EVT_POS: up to 32 events from x on
            mask = np.int64(words[i, low_half])
            x0 = (hi >> 11) & 0x7FF
            y = hi & 0x7FF
            t = t0 + base + ((hi >> 22) & 0x3F)
            for b in range(32):
                if (mask >> b) & 1:
                    x = x0 + b
                    if x >= width or y >= height:
                        _bounds(err, i, x, y)
                        failed = True
                        break
                    _event(out, n, t, x, y, kind)
                    n += 1
        elif kind == 0x8:
            base = _evt2_time_high(base, hi & 0xFFFFFFF, counts, True)
        else:
            _count_skipped(kind, counts, 0xF)
        if not failed:
            i += 1
    counts[C_EVENTS] += n
    state[S2_STARTED] = started
    state[S2_BASE] = base
    return n, i


# --------------------------------------------------------------------------- encoders

# state[...] of the encoders: started, the current time high (loops included), the last
# TIME_LOW written (-1: none since the last TIME_HIGH), the last y written (-1: none)
E_STARTED, E_HIGH, E_LOW, E_Y = range(4)


@numba.njit(cache=True, nogil=True)
def encode_evt3_kernel(t, x, y, p, start, state, out):
    """Encode events ``start:`` (``t`` µs from 0, non-decreasing) as EVT 3.0 words into
    ``out``; returns ``(next event, words written, ok)``, ``ok`` False if ``t`` decreased."""
    high = state[E_HIGH]
    low = state[E_LOW]
    last_y = state[E_Y]
    cap = out.shape[0]
    n = 0
    i = start
    if state[E_STARTED] == 0 and cap > 0:
        out[0] = 0x8000  # TIME_HIGH 0: decoders start at the first TIME_HIGH
        n = 1
        high = 0
        low = -1
        state[E_STARTED] = 1
    ok = True
    while i < t.shape[0] and n + 4 <= cap:
        target = t[i] >> 12
        if target < high:
            ok = False
            break
        if target != high:
            # A wrap of the 24-bit time is always written as 0xFFF then 0x000, which every
            # decoder counts (OpenEB: a drop of 2**11 or more; faery: 0xFFF -> 0), and no
            # step up is larger than EVT3_MAX_STEP (faery ignores steps of 4094 or more).
            crosses = (high >> 12) != (target >> 12)
            if crosses and (high & 0xFFF) == 0xFFF:
                high += 1
            else:
                high = min(high | 0xFFF if crosses else target, high + EVT3_MAX_STEP)
            out[n] = 0x8000 | (high & 0xFFF)
            n += 1
            low = -1
            continue
        if low != (t[i] & 0xFFF):
            low = t[i] & 0xFFF
            out[n] = 0x6000 | low
            n += 1
        if np.int64(y[i]) != last_y:
            last_y = np.int64(y[i])
            out[n] = last_y
            n += 1
        out[n] = 0x2000 | (np.int64(p[i] != 0) << 11) | np.int64(x[i])
        n += 1
        i += 1
    state[E_HIGH] = high
    state[E_LOW] = low
    state[E_Y] = last_y
    return i, n, ok


@numba.njit(cache=True, nogil=True)
def encode_evt2_kernel(t, x, y, p, start, state, out):
    """Encode events ``start:`` (``t`` µs from 0, non-decreasing) as EVT 2.0 words into
    ``out``; returns ``(next event, words written, ok)``, ``ok`` False if ``t`` decreased."""
    high = state[E_HIGH]
    cap = out.shape[0]
    n = 0
    i = start
    mask = (1 << 28) - 1
    if state[E_STARTED] == 0 and cap > 0:
        out[0] = 0x80000000  # EVT_TIME_HIGH 0
        n = 1
        high = 0
        state[E_STARTED] = 1
    ok = True
    while i < t.shape[0] and n + 1 <= cap:
        target = t[i] >> 6
        if target < high:
            ok = False
            break
        if target != high:
            # Across a 2**34 us loop: the last time high, then 0 (a drop every decoder counts).
            if (high >> 28) != (target >> 28):
                high = high | mask if (high & mask) != mask else high + 1
            else:
                high = target
            out[n] = 0x80000000 | (high & mask)
            n += 1
            continue
        out[n] = ((np.int64(p[i] != 0) << 28) | ((t[i] & 0x3F) << 22)
                  | (np.int64(x[i]) << 11) | np.int64(y[i]))
        n += 1
        i += 1
    state[E_HIGH] = high
    return i, n, ok

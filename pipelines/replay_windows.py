"""How replay reads event windows and runs the line detector on them (:mod:`pipelines.replay`).

A replay feeds the stages window by window (50 ms), as the online loop does; this module
makes that cheap without changing a row:

- the recording is read many windows at a time and cut in memory (:func:`window_reads`):
  one read per window costs several times the events' decoding;
- the spiking network takes several windows in one call (:func:`detect_batch`);
- with a second core, the detector runs in a thread of its own, ahead of the pole, depth
  and control stages and the writing (:func:`detected`): its kernel releases the GIL.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from eventkit.io.recording import Recording
from eventkit.perception.chain import Perception

WINDOWS_PER_READ = 24
"""Windows read from a recording at once (a multiple of :data:`DETECT_BATCH`)."""

READ_MAX_EVENTS = 1 << 18
"""Most events read at once: memory stays bounded by a few MiB, not by the event rate."""

DETECT_BATCH = 24
"""Windows the spiking network takes in one call (:func:`detect_batch`). Each call costs
the detector's thread a wait for the GIL, up to Python's 5 ms switch interval while the
main thread runs the later stages: 24 windows a call replayed a paper case 5-10 % faster
than 8."""

DETECT_AHEAD = 2
"""Batches the line detector may run ahead of the stages after it (:func:`detected`)."""

Read = tuple[np.ndarray, list[tuple[int, int, int]]]
"""Events read at once, and its windows as ``(until, a, b)``: the events ``[a:b]``, the
stream complete before ``until`` µs."""


def window_reads(rec: Recording, window_us: int) -> Iterator[Read]:
    """The windows of ``rec.iter_time_windows(window_us)``, :data:`WINDOWS_PER_READ` at a
    time, each ``until`` its start plus ``window_us``.

    A read is cut where its times reach each window's end. A read of more than
    :data:`READ_MAX_EVENTS` events, or whose times are out of order or outside its span
    (where cutting its times need not give the recording index's windows), is read window
    by window instead, as ``iter_time_windows`` reads it.
    """
    t1 = (rec.t_end or 0) + 1
    span = window_us * WINDOWS_PER_READ
    i0 = rec.index_at(0)
    for start in range(0, t1, span):
        i1 = rec.index_at(min(start + span, t1))
        starts = [s for s in range(start, start + span, window_us) if s < t1]
        stops = [min(s + window_us, t1) for s in starts]
        untils = [s + window_us for s in starts]
        if 0 <= i1 - i0 <= READ_MAX_EVENTS:
            events = rec.events(i0, i1)
            t = events["t"]
            cuts = np.searchsorted(t, stops).tolist()
            if not t.size or (t[0] >= start and cuts[-1] == t.size
                              and not np.any(t[1:] < t[:-1])):
                yield events, list(zip(untils, [0, *cuts[:-1]], cuts, strict=True))
                i0 = i1
                continue
        for s, events in rec.iter_time_windows(window_us, t0=start, t1=min(start + span, t1)):
            yield events, [(s + window_us, 0, len(events))]
        i0 = i1


def _cores() -> int:
    """Cores for this replay's threads: 1 in a worker process (a pool of replays already
    gives each core a process of its own)."""
    if multiprocessing.parent_process() is not None:
        return 1
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def _batches(reads: Iterator[Read], size: int) -> Iterator[Read]:
    """Each read's windows in batches of up to ``size``, each batch's events one view."""
    for events, windows in reads:
        for k in range(0, len(windows), size):
            part = windows[k:k + size]
            a0, b1 = part[0][1], part[-1][2]
            yield events[a0:b1], [(until, a - a0, b - a0) for until, a, b in part]


def _cut_in_time(events: np.ndarray, windows: list) -> bool:
    """Whether each window's events lie before its ``until`` and from the last one's on."""
    t = events["t"]
    last = None
    for until, a, b in windows:
        if b > a and (t[b - 1] >= until or (last is not None and t[a] < last)):
            return False
        last = until
    return True


def detect_batch(chain: Perception, events: np.ndarray, windows: list) -> list[np.ndarray]:
    """``chain.detect`` of each window ``(until, a, b)`` of ``events``.

    The spiking network takes a batch cut in time in one call: it gives the same spikes for
    any cut of its input and stamps each spike with its event's time, so the spikes split at
    the windows' ends are each window's (as views of the batch's)."""
    if chain.detector_group != "snn" or len(windows) < 2 or not _cut_in_time(events, windows):
        return [chain.detect(events[a:b], until=until) for until, a, b in windows]
    spikes = chain.detect(events)
    return np.split(spikes, np.searchsorted(spikes["t"], [w[0] for w in windows[:-1]]))


def detected(reads: Iterator[Read],
             chain: Perception) -> Iterator[tuple[np.ndarray, int, np.ndarray]]:
    """``(events, until, lines)`` for each window of ``reads``, the lines from the detector.

    With a second core, the detector runs in a thread of its own, up to
    :data:`DETECT_AHEAD` batches ahead. It keeps a state of its own, fed the windows in
    order, so every row is what a serial loop gives; memory holds a few batches more.
    """
    size = DETECT_BATCH if chain.detector_group == "snn" else 1
    batches = _batches(reads, size)
    if _cores() < 2:
        for events, windows in batches:
            yield from _joined(events, windows, detect_batch(chain, events, windows))
        return
    ahead: collections.deque = collections.deque()
    with ThreadPoolExecutor(1, thread_name_prefix="eventkit-detect") as pool:
        for events, windows in batches:
            ahead.append((events, windows, pool.submit(detect_batch, chain, events, windows)))
            if len(ahead) > DETECT_AHEAD:
                events, windows, lines = ahead.popleft()
                yield from _joined(events, windows, lines.result())
        while ahead:
            events, windows, lines = ahead.popleft()
            yield from _joined(events, windows, lines.result())


def _joined(events: np.ndarray, windows: list,
            lines: list) -> Iterator[tuple[np.ndarray, int, np.ndarray]]:
    for (until, a, b), found in zip(windows, lines, strict=True):
        yield events[a:b], until, found

"""The event array: one structured dtype for the whole project.

Events are NumPy structured arrays with the fields ``t, x, y, p`` -- tonic's field names, so
they can be handed to tonic transforms unchanged.

Notes
-----
- ``t`` : int64, microseconds.
- ``x``, ``y`` : uint16, pixels, origin at the top-left pixel, ``x`` to the right, ``y`` down.
- ``p`` : uint8, 1 = ON (brighter), 0 = OFF.
"""

from __future__ import annotations

import numpy as np

from eventkit.errors import NonMonotonicTimestampsError, OutOfBoundsError

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
"""dtype of an event array: ``t`` µs (int64), ``x``/``y`` px (uint16), ``p`` 1 ON / 0 OFF."""

SPIKE_DTYPE = np.dtype([("t", "<i8"), ("theta", "<i2"), ("rho", "<i2"), ("polarity", "i1")])
"""dtype of the Hough network's output spikes: ``theta`` deg 0-179, ``rho`` px 1-180, ±1."""


def make_events(t, x, y, p) -> np.ndarray:
    """Build an event array from four columns.

    Parameters
    ----------
    t, x, y, p : (N,) array_like
        Timestamps (µs), columns, rows (px) and polarities (1 ON, 0 OFF; any nonzero value
        counts as ON).

    Returns
    -------
    events : (N,) structured ndarray of :data:`EVENT_DTYPE`

    Examples
    --------
    >>> ev = make_events([0, 5], [1, 2], [3, 4], [1, 0])
    >>> ev["t"].tolist(), ev["p"].tolist()
    ([0, 5], [1, 0])
    """
    t = np.asarray(t)
    events = np.empty(t.shape[0], dtype=EVENT_DTYPE)
    events["t"] = t
    events["x"] = x
    events["y"] = y
    events["p"] = np.asarray(p) != 0
    return events


def empty_events() -> np.ndarray:
    """Return a zero-length event array."""
    return np.empty(0, dtype=EVENT_DTYPE)


def first_decrease(t: np.ndarray, previous: int | None = None) -> int:
    """Index of the first timestamp smaller than its predecessor, or -1 if none.

    Parameters
    ----------
    t : (N,) int ndarray
        Timestamps.
    previous : int, optional
        Timestamp of the event just before ``t[0]`` (from an earlier chunk).

    Examples
    --------
    >>> first_decrease(np.array([1, 2, 2, 1, 0]))
    3
    >>> first_decrease(np.array([5, 6]), previous=7)
    0
    """
    if t.size == 0:
        return -1
    if previous is not None and t[0] < previous:
        return 0
    bad = np.flatnonzero(t[1:] < t[:-1])
    return int(bad[0]) + 1 if bad.size else -1


def check_monotonic(
    t: np.ndarray, *, previous: int | None = None, offset: int = 0, where: str = "events"
) -> None:
    """Raise :class:`NonMonotonicTimestampsError` if ``t`` ever decreases.

    ``offset`` is the index of ``t[0]`` in the whole stream, so the message names the index a
    user can look up.
    """
    i = first_decrease(t, previous)
    if i >= 0:
        before = previous if i == 0 else int(t[i - 1])
        index = offset + i
        raise NonMonotonicTimestampsError(
            f"{where}: timestamp decreases at event index {index} "
            f"({int(t[i])} us after {before} us); pass --sort to sort the stream by time",
            index,
        )


def check_bounds(events: np.ndarray, width: int, height: int, *, offset: int = 0,
                 where: str = "events") -> None:
    """Raise :class:`OutOfBoundsError` if an event lies outside a ``width`` x ``height`` sensor."""
    outside = (events["x"] >= width) | (events["y"] >= height)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        e = events[i]
        raise OutOfBoundsError(
            f"{where}: event index {offset + i} at (x={int(e['x'])}, y={int(e['y'])}) lies "
            f"outside the {width}x{height} sensor; pass the right --width/--height"
        )

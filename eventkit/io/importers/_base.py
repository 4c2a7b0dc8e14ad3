"""What every importer shares: the :class:`EventSource`, re-chunking and the sensor-size rule.

The format modules only decode; this module owns the contract the rest of eventkit relies on:
chunks of at most ``chunk_size`` events of :data:`~eventkit.events.EVENT_DTYPE`, in file order,
and one rule for where the sensor size comes from.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from eventkit.errors import (
    CorruptFileError,
    EventkitError,
    MissingSensorSizeError,
    OutOfBoundsError,
)
from eventkit.events import EVENT_DTYPE
from eventkit.io.schema import MAX_SENSOR_SIZE

MAX_COORD = np.iinfo(np.uint16).max
"""Largest pixel coordinate an event array can hold (``x``/``y`` are uint16)."""


@dataclass(frozen=True, kw_only=True)
class EventSource:
    """An opened recording: its sensor size, facts from its header, and its events in chunks.

    Opening reads only headers and metadata (and, for AEDAT 2.0, one counting pass over the
    records); events are decoded lazily by :meth:`chunks`, which can be called again to
    re-read the file from the start.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    format : str
        One of :data:`eventkit.io.importers.FORMATS`.
    width, height : int
        Sensor size in pixels, from the file where it says, else from the caller.
    extra : dict
        JSON-able facts from the file (chip or camera name, skipped record counts, ...); the
        keys per format are listed in ``docs/formats.md``.
    chunk_size : int
        Largest number of events per chunk.
    num_events : int or None
        Number of events :meth:`chunks` will yield, where the file says so without decoding
        it (npy, HDF5, AEDAT 2.0, AEDAT 4.0); None for text and EVT files.

    Notes
    -----
    Events follow the eventkit conventions: ``t`` int64 µs as the file gives them (absolute,
    offsets such as DSEC's ``/t_offset`` already added), origin at the top-left pixel, ``x``
    right, ``y`` down, ``p`` 1 = ON, 0 = OFF. Importers neither sort nor check timestamps or
    sensor bounds: that is the converter's job (:func:`eventkit.events.check_monotonic`,
    :func:`eventkit.events.check_bounds`).
    """

    path: pathlib.Path
    format: str
    width: int
    height: int
    extra: dict = field(default_factory=dict)
    chunk_size: int = 1_000_000
    num_events: int | None = None
    _read: Callable[[int], Iterable[np.ndarray]] = field(repr=False, compare=False)

    def chunks(self) -> Iterator[np.ndarray]:
        """Yield the events in file order, ``chunk_size`` per chunk (the last may be shorter).

        Yields
        ------
        events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            ``1 <= N <= chunk_size``; only the last chunk has ``N < chunk_size``.
        """
        yield from rechunk(self._read(self.chunk_size), self.chunk_size)


def rechunk(pieces: Iterable[np.ndarray], chunk_size: int) -> Iterator[np.ndarray]:
    """Regroup event arrays of any lengths into chunks of exactly ``chunk_size`` events.

    Decoders produce pieces whose size depends on the file (compressed packets, skipped
    records); regrouping makes the chunk boundaries depend on ``chunk_size`` only, and keeps
    memory bounded by ``chunk_size`` plus one piece.

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> pieces = [make_events(range(k), [0] * k, [0] * k, [1] * k) for k in (3, 0, 4)]
    >>> [len(c) for c in rechunk(pieces, 2)]
    [2, 2, 2, 1]
    """
    pending: list[np.ndarray] = []
    count = 0
    for piece in pieces:
        if len(piece) == 0:
            continue
        pending.append(piece)
        count += len(piece)
        if count < chunk_size:
            continue
        merged = np.concatenate(pending) if len(pending) > 1 else pending[0]
        stop = len(merged) - len(merged) % chunk_size
        for start in range(0, stop, chunk_size):
            yield merged[start:start + chunk_size]
        pending = [merged[stop:]] if stop < len(merged) else []
        count = len(merged) - stop
    if count:
        yield np.concatenate(pending) if len(pending) > 1 else pending[0]


def resolve_size(path: pathlib.Path, what: str, file_size: tuple[int, int] | None,
                 width: int | None, height: int | None, *, hint: str = "",
                 inferred: tuple[int, int] | None = None) -> tuple[int, int]:
    """Apply the sensor-size rule: the file's size, else the caller's, else the size inferred
    from the camera the file names, else an error.

    Parameters
    ----------
    path : pathlib.Path
        The file, for messages.
    what : str
        What the file is (``"DSEC events file"``), for messages.
    file_size : (int, int) or None
        ``(width, height)`` as the file states it, None if it does not.
    width, height : int or None
        The caller's size (``--width/--height``); both or neither.
    hint : str
        Appended to the missing-size message, e.g. the usual size of such cameras.
    inferred : (int, int) or None
        ``(width, height)`` of the camera the file names without stating a size (a Prophesee
        RAW header's ``plugin_name``); the caller's size replaces it, since a name is a
        guess where a stated size is a fact.

    Raises
    ------
    MissingSensorSizeError
        Neither the file, nor the caller, nor an inferred size gives one.
    CorruptFileError
        The file's size is outside 1..:data:`~eventkit.io.schema.MAX_SENSOR_SIZE`.
    EventkitError
        The caller's size contradicts the file's.
    """
    if file_size is not None:
        if not all(1 <= int(v) <= MAX_SENSOR_SIZE for v in file_size):
            raise CorruptFileError(
                f"{path}: the file says the sensor is {file_size[0]}x{file_size[1]}, but a "
                f"sensor side must be 1..{MAX_SENSOR_SIZE} px; the header is corrupt")
        if width is not None and (width, height) != tuple(file_size):
            raise EventkitError(
                f"{path}: the file says the sensor is {file_size[0]}x{file_size[1]}, but "
                f"--width/--height give {width}x{height}; drop --width/--height or make them "
                "match the file"
            )
        return int(file_size[0]), int(file_size[1])
    if width is None and inferred is not None:
        return int(inferred[0]), int(inferred[1])
    if width is None:
        raise MissingSensorSizeError(
            f"{path}: this {what} does not say how large the sensor is; pass the sensor size "
            f"with --width/--height{hint}"
        )
    return int(width), int(height)


def events_from_columns(t: np.ndarray, x: np.ndarray, y: np.ndarray, p: np.ndarray, *,
                        path: pathlib.Path, first_index: int = 0) -> np.ndarray:
    """Build an event chunk from decoded columns, refusing coordinates uint16 cannot hold.

    Parameters
    ----------
    t : (N,) int ndarray
        Timestamps, µs.
    x, y : (N,) int ndarray
        Pixel coordinates, already in eventkit orientation.
    p : (N,) ndarray
        Polarity: 0/1, -1/+1 or bool; 1 is ON, 0 and -1 OFF. Other values are refused.
    path : pathlib.Path
        The file, for messages.
    first_index : int
        Index of the first row in the whole file, for messages.

    Raises
    ------
    OutOfBoundsError
        A coordinate is negative or above 65535 (it would wrap around in uint16).
    CorruptFileError
        A polarity is not -1, 0 or 1 (e.g. 7: not a polarity in any convention).
    """
    for name, values in (("x", x), ("y", y)):
        if values.dtype.kind == "u" and values.dtype.itemsize <= 2:
            continue  # always representable
        bad = (values < 0) | (values > MAX_COORD)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise OutOfBoundsError(
                f"{path}: event {first_index + i} has {name}={values[i]}, which is not a pixel "
                f"coordinate (0..{MAX_COORD}); the file is corrupt or not in the layout it was "
                "read as"
            )
    if t.dtype == np.uint64 and len(t) and t.max() > np.iinfo(np.int64).max:
        i = int(np.argmax(t > np.iinfo(np.int64).max))
        raise CorruptFileError(f"{path}: event {first_index + i} has t={t[i]} us, beyond "
                               "int64 µs; the file is corrupt")
    if p.dtype.kind != "b":
        bad = (p < -1) | (p > 1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise CorruptFileError(
                f"{path}: event {first_index + i} has p={p[i]}, which is not a polarity "
                "(0/1 or -1/+1); the file is corrupt or not in the layout it was read as")
    events = np.empty(len(t), dtype=EVENT_DTYPE)
    events["t"] = t
    events["x"] = x
    events["y"] = y
    events["p"] = p > 0
    return events


def check_size_args(path: pathlib.Path, width: int | None, height: int | None) -> None:
    """Refuse a half-given or impossible ``--width/--height``."""
    if (width is None) != (height is None):
        raise EventkitError(
            f"{path}: give both --width and --height or neither (got width={width}, "
            f"height={height})"
        )
    for name, value in (("width", width), ("height", height)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise EventkitError(f"{path}: --{name} must be an integer, got {value!r}")
        if not 1 <= value <= MAX_SENSOR_SIZE:
            raise EventkitError(
                f"{path}: --{name} must be between 1 and {MAX_SENSOR_SIZE}, got {value}"
            )


def faery_events(stream: Iterable[np.ndarray],
                 failure: Callable[[int, Exception], Exception]) -> Iterator[np.ndarray]:
    """Convert the packets of a faery stream; if faery fails after ``done`` events, raise
    ``failure(done, error)`` (an :class:`~eventkit.errors.EventkitError` naming the file)."""
    done = 0
    try:
        for packet in stream:
            done += len(packet)
            yield events_from_faery(packet)
    except Exception as e:
        raise failure(done, e) from e


def events_from_faery(packet: np.ndarray) -> np.ndarray:
    """Convert a faery event array (``t`` u64, ``x``, ``y`` u16, ``on`` bool) to ours.

    faery already uses the top-left origin (it flips the y of bottom-left formats such as
    Event Stream on reading), so only the field types change.
    """
    events = np.empty(len(packet), dtype=EVENT_DTYPE)
    events["t"] = packet["t"]
    events["x"] = packet["x"]
    events["y"] = packet["y"]
    events["p"] = packet["on"]
    return events

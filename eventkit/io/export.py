"""Export events to other event-camera formats: AEDAT 4.0, EVT 2.0/3.0, ``.npy`` and text.

AEDAT 4.0 is written by faery, the library eventkit reads it with; Prophesee RAW (EVT 2.0,
EVT 3.0) by eventkit's own encoders (the kernels of :mod:`eventkit.io.importers._evt_kernel`,
:func:`encode_evt3_reference` and :func:`encode_evt2_reference` their references), which
write only words every EVT decoder reads alike; ``.npy`` and text are written here, in
exactly the layouts :mod:`eventkit.io.importers.npy` and :mod:`eventkit.io.importers.txt`
read. Every format keeps the
eventkit conventions (``docs/formats.md``, "Exporting"): integer µs as the input gives them
(absolute), origin at the top-left pixel with ``y`` pointing down, ``p`` 1 = ON.

Files are written under ``<out>.partial`` and renamed when complete
(:func:`eventkit.io.publish.written_atomically`); a failure leaves nothing under either name.

Examples
--------
>>> import tempfile
>>> from eventkit.events import make_events
>>> from eventkit.io.importers import open_source
>>> out = Path(tempfile.mkdtemp()) / "ev.txt"
>>> output_format(out)
'txt'
>>> export_events(out, "txt", [make_events([1, 2_000_003], [0, 3], [1, 2], [1, 0])],
...               width=4, height=3)
2
>>> print(out.read_text(), end="")
4 3
0.000001 0 1 1
2.000003 3 2 0
>>> [c["t"].tolist() for c in open_source(out).chunks()]
[[1, 2000003]]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, check_bounds, check_monotonic
from eventkit.io.publish import written_atomically

EXPORT_FORMATS: tuple[str, ...] = ("eventkit", "aedat4", "evt2", "evt3", "npy", "txt")
"""Formats ``eventkit convert --to`` writes; ``eventkit`` is our own HDF5 recording."""

EXTENSIONS = {".h5": "eventkit", ".hdf5": "eventkit", ".aedat4": "aedat4", ".npy": "npy",
              ".txt": "txt", ".csv": "txt"}
"""The output format an extension implies when ``--to`` is not given (``.raw`` needs it)."""

MAX_SIZE = {"aedat4": 32767, "evt2": 2048, "evt3": 2048}
"""Largest sensor width/height per format: AEDAT 4.0 stores int16 coordinates (faery refuses
sizes from 32768 on); EVT 2.0 and 3.0 have 11-bit x and y fields."""

UNSIGNED_TIME = ("aedat4", "evt2", "evt3")
"""Formats whose timestamps are unsigned (faery writes AEDAT's ``t`` as u64; EVT holds µs after
a ``% t0`` that cannot be negative): no negative µs."""

EVT3_WRAP_US = 1 << 24
"""EVT 3.0 timestamps are 24 bits (12-bit TIME_HIGH, 12-bit TIME_LOW): they wrap every
16.777216 s, and the encoder writes each wrap as TIME_HIGH 0xFFF then 0x000."""

EVT2_WRAP_US = 1 << 34
"""EVT 2.0 timestamps are 34 bits (28-bit TIME_HIGH, 6 bits in each event): 4.77 hours."""

_NPY_HEADER_BYTES = 256
"""Size of the ``.npy`` header written (a multiple of 64, as NumPy aligns it)."""


def output_format(out: str | os.PathLike, to: str | None = None) -> str:
    """The format to write ``out`` in: ``to`` if given, else the one its extension implies.

    Raises
    ------
    EventkitError
        ``to`` is not one of :data:`EXPORT_FORMATS`, or it is None and the extension implies
        no format (``.raw`` is EVT 2.0 or EVT 3.0, so it needs ``to``).

    Examples
    --------
    >>> output_format("rec.h5"), output_format("ev.CSV"), output_format("ev.raw", "evt2")
    ('eventkit', 'txt', 'evt2')
    """
    choices = "|".join(EXPORT_FORMATS)
    if to is not None:
        if to not in EXPORT_FORMATS:
            raise EventkitError(f"{out}: unknown output format --to {to!r}; choose --to "
                                f"{choices}")
        return to
    suffix = Path(out).suffix.lower()
    if suffix == ".raw":
        raise EventkitError(f"{out}: a .raw file may be EVT 2.0 or EVT 3.0; pass --to evt2 or "
                            "--to evt3")
    if suffix not in EXTENSIONS:
        raise EventkitError(
            f"{out}: cannot tell the output format from the extension {suffix or '(none)'!r}; "
            f"name the file .h5, .aedat4, .raw, .npy, .txt or .csv, or pass --to {choices}"
        )
    return EXTENSIONS[suffix]


def check_size(out: str | os.PathLike, to: str, width: int, height: int) -> None:
    """Refuse a sensor size the format cannot store (before any file is created)."""
    limit = MAX_SIZE.get(to)
    if limit is not None and max(width, height) > limit:
        raise EventkitError(
            f"{out}: the sensor is {width}x{height}, but {to} stores at most {limit}x{limit}; "
            "export to aedat4, npy, txt or eventkit instead"
        )


def export_events(out: str | os.PathLike, to: str, chunks: Iterable[np.ndarray], *,
                  width: int, height: int, where: str | None = None,
                  progress: Callable[[int], object] | None = None) -> int:
    """Write event chunks to ``out`` in the format ``to`` (not ``eventkit``).

    Parameters
    ----------
    out : path-like
        Output file; written as ``<out>.partial`` and renamed when complete. The caller checks
        beforehand whether it may be written (:func:`eventkit.io.publish.check_output_path`).
    to : str
        One of :data:`EXPORT_FORMATS` except ``eventkit`` (:class:`RecordingWriter
        <eventkit.io.recording.RecordingWriter>` writes that).
    chunks : iterable of EVENT_DTYPE arrays
        The events, absolute µs, in time order.
    width, height : int
        Sensor size, px; written into the file where the format has a place for it (all but
        ``.npy``), and every event is checked against it.
    where : str, optional
        What to name in errors about the events (default: ``out``).
    progress : callable, optional
        Called with the length of every chunk once it is written.

    Returns
    -------
    int
        Number of events written.

    Raises
    ------
    NonMonotonicTimestampsError, OutOfBoundsError
        As in :meth:`RecordingWriter.append <eventkit.io.recording.RecordingWriter.append>`.
    EventkitError
        The format cannot store the size or a negative timestamp (AEDAT, EVT); faery failed
        to write.
    """
    if to not in _WRITERS:
        raise EventkitError(f"{out}: cannot export to {to!r}; choose one of "
                            f"{', '.join(_WRITERS)}")
    check_size(out, to, width, height)
    counter = _Checked(chunks, to, width, height, where or str(out), progress)
    try:
        with written_atomically(out) as tmp:
            try:
                _WRITERS[to](tmp, counter, width, height)
            except EventkitError:
                raise
            except Exception as e:  # faery's and the file system's errors, named for the user
                raise EventkitError(f"{out}: writing {to} failed ({e})") from e
    except OSError as e:  # creating or renaming the temporary file
        raise EventkitError(f"{out}: cannot create the file ({e.strerror or e}); choose "
                            "another output folder") from e
    return counter.count


class _Checked:
    """Iterate chunks after the checks every export needs; count the events."""

    def __init__(self, chunks: Iterable[np.ndarray], to: str, width: int, height: int,
                 where: str, progress: Callable[[int], object] | None):
        self.chunks, self.to, self.width, self.height = chunks, to, width, height
        self.where, self.progress = where, progress
        self.count = 0
        self._last: int | None = None

    def __iter__(self) -> Iterator[np.ndarray]:
        for chunk in self.chunks:
            if len(chunk) == 0:
                continue
            t = chunk["t"]
            check_monotonic(t, previous=self._last, offset=self.count, where=self.where)
            check_bounds(chunk, self.width, self.height, offset=self.count, where=self.where)
            if self.to in UNSIGNED_TIME and int(t[0]) < 0:
                raise EventkitError(
                    f"{self.where}: event index {self.count} has t={int(t[0])} us; {self.to} "
                    "cannot store negative timestamps; shift the timestamps or export to npy, "
                    "txt or eventkit"
                )
            yield chunk
            self.count += len(chunk)
            self._last = int(t[-1])
            if self.progress is not None:
                self.progress(len(chunk))


# --------------------------------------------------------------------------- the writers


def _faery_stream(chunks: Iterable[np.ndarray], width: int, height: int):
    """A faery events stream over our chunks (faery's dtype: ``t`` u64, ``x``/``y`` u16,
    ``on`` bool), for faery's file encoders."""
    import faery  # ~0.1 s to import; only the AEDAT 4.0 export needs it

    class _Stream(faery.EventsStream):
        def __iter__(self):
            for chunk in chunks:
                packet = np.empty(len(chunk), dtype=faery.EVENTS_DTYPE)
                packet["t"] = chunk["t"]
                packet["x"] = chunk["x"]
                packet["y"] = chunk["y"]
                packet["on"] = chunk["p"] != 0
                yield packet

        def dimensions(self):
            return (width, height)

    return _Stream()


def _write_aedat4(path: Path, chunks: Iterable[np.ndarray], width: int, height: int) -> None:
    # One event track (sizeX/sizeY = the sensor), LZ4-compressed packets, absolute µs.
    _faery_stream(chunks, width, height).to_file(path, file_type="aedat")


def _write_evt(version: str) -> Callable[[Path, Iterable[np.ndarray], int, int], None]:
    def write(path: Path, chunks: Iterable[np.ndarray], width: int, height: int) -> None:
        # Header: % evt, % format ...;height;width, % geometry WxH, % t0 <first event, µs>,
        # % end; the words hold times relative to t0, which our importer (and faery) adds
        # back. The header waits for the first event, which gives t0.
        encoder = None
        with open(path, "wb") as f:
            for chunk in chunks:
                if encoder is None:
                    encoder = EvtEncoder(version, t0=int(chunk["t"][0]))
                    f.write(evt_header(version, width, height, encoder.t0))
                for words in encoder.feed(chunk):
                    f.write(words.tobytes())
            if encoder is None:
                f.write(evt_header(version, width, height, None))

    return write


def evt_header(version: str, width: int, height: int, t0: int | None) -> bytes:
    """The ``%`` header eventkit writes before EVT 2.0 / 3.0 words.

    Examples
    --------
    >>> print(evt_header("evt3", 640, 480, 12).decode(), end="")
    % evt 3.0
    % format EVT3;height=480;width=640
    % geometry 640x480
    % t0 12
    % end
    """
    name = {"evt2": "EVT2", "evt3": "EVT3"}[version]
    lines = [f"% evt {name[3]}.0", f"% format {name};height={height};width={width}",
             f"% geometry {width}x{height}"]
    if t0 is not None:
        lines.append(f"% t0 {t0}")
    return ("\n".join([*lines, "% end"]) + "\n").encode("ascii")


class EvtEncoder:
    """A streaming EVT 2.0 / 3.0 encoder: feed it time-ordered event chunks, get words.

    Parameters
    ----------
    version : {"evt2", "evt3"}
    t0 : int
        Subtracted from every timestamp (the header's ``% t0``); no event may be earlier.
    capacity : int
        Largest number of words one :meth:`feed` step yields.

    Notes
    -----
    The words are the plainest the formats allow: a TIME_HIGH first (decoders skip
    everything before one), TIME_HIGH whenever the time's high bits change -- a wrap of the
    time (EVT 3.0: 2**24 µs; EVT 2.0: 2**34 µs) always as the largest value followed by 0,
    which OpenEB, faery and our decoder all count as a loop, and in EVT 3.0 in steps up of
    at most 2047 (faery's decoder ignores a step of 4094 or more) --, then a TIME_LOW (EVT 3.0)
    whenever the low bits change, EVT_ADDR_Y when y changes, and one EVT_ADDR_X (EVT 3.0) or
    CD word (EVT 2.0) per event. EVT 3.0 vectors are not written: OpenEB's decoder reads a
    VECT_12 as the first of a VECT_12, VECT_12, VECT_8 group, so lone vector words (as
    faery writes them) are not read by every decoder alike.
    """

    def __init__(self, version: str, *, t0: int = 0, capacity: int = 1 << 16):
        from eventkit.io.importers import _evt_kernel

        self.version, self.t0 = version, int(t0)
        self._kernel = {"evt2": _evt_kernel.encode_evt2_kernel,
                        "evt3": _evt_kernel.encode_evt3_kernel}[version]
        self._state = np.array([0, 0, -1, -1], np.int64)
        self._out = np.empty(max(int(capacity), 16), "<u2" if version == "evt3" else "<u4")

    def feed(self, events: np.ndarray) -> Iterator[np.ndarray]:
        """Encode ``events`` (EVENT_DTYPE), continuing from the previous call.

        Raises
        ------
        EventkitError
            A timestamp is before ``t0`` or before the previous event's.
        """
        t = events["t"].astype(np.int64) - self.t0
        if len(t) and int(t.min()) < 0:
            raise EventkitError(f"an event at {int(events['t'].min())} us is before the "
                                f"file's t0 ({self.t0} us)")
        x, y, p = (np.ascontiguousarray(events[k]) for k in "xyp")
        start = 0
        while start < len(t):
            start, n, ok = self._kernel(t, x, y, p, start, self._state, self._out)
            if not ok:
                raise EventkitError(f"event {start} of the chunk goes back in time; sort "
                                    "the events first")
            if n:
                yield self._out[:n].copy()


def encode_evt3(events: np.ndarray, *, t0: int = 0) -> np.ndarray:
    """EVT 3.0 words (uint16) for ``events``, through the kernel (:class:`EvtEncoder`)."""
    parts = list(EvtEncoder("evt3", t0=t0).feed(events))
    return np.concatenate(parts) if parts else np.empty(0, "<u2")


def encode_evt2(events: np.ndarray, *, t0: int = 0) -> np.ndarray:
    """EVT 2.0 words (uint32) for ``events``, through the kernel (:class:`EvtEncoder`)."""
    parts = list(EvtEncoder("evt2", t0=t0).feed(events))
    return np.concatenate(parts) if parts else np.empty(0, "<u4")


def encode_evt3_reference(events: np.ndarray, *, t0: int = 0) -> np.ndarray:
    """The reference of :func:`encode_evt3`: the same words, one event at a time."""
    words = [0x8000] if len(events) else []  # TIME_HIGH 0 before the first event
    high, low, last_y = 0, None, None
    for e in events:
        t = int(e["t"]) - t0
        while high != t >> 12:  # TIME_HIGH steps up of at most 2047; a wrap as 0xFFF, 0x000
            crosses = high >> 12 != t >> 24
            if crosses and high & 0xFFF == 0xFFF:
                high += 1
            else:
                high = min(high | 0xFFF if crosses else t >> 12, high + 2047)
            words.append(0x8000 | high & 0xFFF)
            low = None
        if low != t & 0xFFF:
            low = t & 0xFFF
            words.append(0x6000 | low)
        if last_y != int(e["y"]):
            last_y = int(e["y"])
            words.append(last_y)  # EVT_ADDR_Y, system type 0 (master)
        words.append(0x2000 | int(e["p"] != 0) << 11 | int(e["x"]))  # EVT_ADDR_X
    return np.array(words, "<u2")


def encode_evt2_reference(events: np.ndarray, *, t0: int = 0) -> np.ndarray:
    """The reference of :func:`encode_evt2`: the same words, one event at a time."""
    top = (1 << 28) - 1
    words = [0x80000000] if len(events) else []  # EVT_TIME_HIGH 0 before the first event
    high = 0
    for e in events:
        t = int(e["t"]) - t0
        while high != t >> 6:  # a loop as 0xFFFFFFF, then 0
            crosses = high >> 28 != t >> 34
            high = (high + 1 if high & top == top else high | top) if crosses else t >> 6
            words.append(0x80000000 | high & top)
        words.append(int(e["p"] != 0) << 28 | (t & 0x3F) << 22 | int(e["x"]) << 11
                     | int(e["y"]))
    return np.array(words, "<u4")


def _npy_header(n: int) -> bytes:
    """A version 1.0 ``.npy`` header for ``n`` events of EVENT_DTYPE, padded to a fixed size
    (so it can be rewritten in place once ``n`` is known)."""
    from numpy.lib import format as npy_format

    meta = {"descr": npy_format.dtype_to_descr(EVENT_DTYPE), "fortran_order": False,
            "shape": (n,)}
    text = repr(meta).encode("latin-1")
    prefix = npy_format.MAGIC_PREFIX + bytes([1, 0])
    size = _NPY_HEADER_BYTES - len(prefix) - 2
    return prefix + size.to_bytes(2, "little") + text.ljust(size - 1) + b"\n"


def _write_npy(path: Path, chunks: Iterable[np.ndarray], width: int, height: int) -> None:
    # A structured array t, x, y, p of EVENT_DTYPE (tonic's field names). The count is
    # unknown until the end, so the header is written twice; .npy has no place for the size.
    n = 0
    with open(path, "wb") as f:
        f.write(_npy_header(0))
        for chunk in chunks:
            f.write(np.ascontiguousarray(chunk, dtype=EVENT_DTYPE).tobytes())
            n += len(chunk)
        f.seek(0)
        f.write(_npy_header(n))


def _write_txt(path: Path, chunks: Iterable[np.ndarray], width: int, height: int) -> None:
    # "width height", then "t x y p" per line with t in seconds, exactly six decimals (the
    # integer µs written as a decimal: no float rounding), p 1 ON / 0 OFF.
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(f"{width} {height}\n")
        for chunk in chunks:
            t = chunk["t"].astype(np.int64)
            seconds, micros = np.divmod(np.abs(t), 1_000_000)
            sign = np.where(t < 0, "-", "")
            f.writelines(
                f"{s}{a}.{b:06d} {x} {y} {p}\n" for s, a, b, x, y, p in zip(
                    sign.tolist(), seconds.tolist(), micros.tolist(), chunk["x"].tolist(),
                    chunk["y"].tolist(), (chunk["p"] != 0).astype(np.uint8).tolist(),
                    strict=True)
            )


_WRITERS: dict[str, Callable[[Path, Iterable[np.ndarray], int, int], None]] = {
    "aedat4": _write_aedat4,
    "evt2": _write_evt("evt2"),
    "evt3": _write_evt("evt3"),
    "npy": _write_npy,
    "txt": _write_txt,
}
"""One writer per exported format: ``(temporary path, checked chunks, width, height)``."""

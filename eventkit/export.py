"""Export events to other event-camera formats: AEDAT 4.0, EVT 2.0/3.0, ``.npy`` and text.

AEDAT 4.0 and Prophesee RAW (EVT 2.0, EVT 3.0) are written by faery, the library eventkit
reads them with; ``.npy`` and text are written here, in exactly the layouts
:mod:`eventkit.importers.npy` and :mod:`eventkit.importers.txt` read. Every format keeps the
eventkit conventions (``docs/formats.md``, "Exporting"): integer µs as the input gives them
(absolute), origin at the top-left pixel with ``y`` pointing down, ``p`` 1 = ON.

Files are written under ``<out>.partial`` and renamed when complete
(:func:`eventkit.h5out.written_atomically`); a failure leaves nothing under either name.

Examples
--------
>>> import tempfile
>>> from eventkit.events import make_events
>>> from eventkit.importers import open_source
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
from eventkit.h5out import written_atomically

EXPORT_FORMATS: tuple[str, ...] = ("eventkit", "aedat4", "evt2", "evt3", "npy", "txt")
"""Formats ``eventkit convert --to`` writes; ``eventkit`` is our own HDF5 recording."""

EXTENSIONS = {".h5": "eventkit", ".hdf5": "eventkit", ".aedat4": "aedat4", ".npy": "npy",
              ".txt": "txt", ".csv": "txt"}
"""The output format an extension implies when ``--to`` is not given (``.raw`` needs it)."""

MAX_SIZE = {"aedat4": 32767, "evt2": 2048, "evt3": 2048}
"""Largest sensor width/height per format: AEDAT 4.0 stores int16 coordinates (faery refuses
sizes from 32768 on); EVT 2.0 and 3.0 have 11-bit x and y fields."""

UNSIGNED_TIME = ("aedat4", "evt2", "evt3")
"""Formats whose timestamps are unsigned (faery writes ``t`` as u64): no negative µs."""

EVT3_WRAP_US = 1 << 24
"""EVT 3.0 timestamps are 24 bits (12-bit TIME_HIGH, 12-bit TIME_LOW): they wrap every
16.777216 s."""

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
        beforehand whether it may be written (:func:`eventkit.h5out.check_output_path`).
    to : str
        One of :data:`EXPORT_FORMATS` except ``eventkit`` (:class:`RecordingWriter
        <eventkit.recording.RecordingWriter>` writes that).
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
        As in :meth:`RecordingWriter.append <eventkit.recording.RecordingWriter.append>`.
    EventkitError
        The format cannot store the size, a negative timestamp (AEDAT, EVT) or an EVT 3.0
        gap that faery would misread (see :func:`evt3_misread`); faery failed to write.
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
        self._t0: int | None = None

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
            if self.to == "evt3":
                if self._t0 is None:
                    self._t0 = int(t[0])
                previous = None if self._last is None else self._last - self._t0
                i = evt3_misread(t - self._t0, previous)
                if i >= 0:
                    before = int(t[i - 1]) if i else self._last
                    raise EventkitError(
                        f"{self.where}: event index {self.count + i} at {int(t[i])} us follows "
                        f"the previous event ({before} us) across a 16.78 s EVT 3.0 time wrap "
                        "with no event in between, which faery (the EVT reader) would misdate "
                        "together with every later event; export with --to evt2 or --to aedat4"
                    )
            yield chunk
            self.count += len(chunk)
            self._last = int(t[-1])
            if self.progress is not None:
                self.progress(len(chunk))


def evt3_misread(t: np.ndarray, previous: int | None = None) -> int:
    """Index of the first event whose EVT 3.0 timestamp faery 0.7 would read back wrongly, -1
    if none.

    ``t`` is in µs relative to the file's ``% t0`` (the first event), ``previous`` the
    relative time of the event before ``t[0]``. faery's encoder raises TIME_HIGH (4096 µs
    units, 12 bits) in steps of at most 1024; its decoder counts a wrap of the 24-bit time
    only when TIME_HIGH drops from 0xFFF to 0x000 and ignores any other decrease. So a pair
    of consecutive events is misread from the moment it straddles a multiple of 2**24 µs,
    unless the first lies in the last 4096 µs before it and the second in the first 4096 µs
    after it. Dense recordings always have such pairs; a pause of a few ms at the wrong
    moment, or any pause of 16.78 s or more, breaks the file.

    Examples
    --------
    >>> wrap = 1 << 24
    >>> evt3_misread(np.array([0, wrap - 10, wrap + 10])), evt3_misread(np.array([0, wrap]))
    (-1, 1)
    """
    full = np.asarray(t, dtype=np.int64)
    if previous is not None:
        full = np.concatenate(([np.int64(previous)], full))
    msb = full >> 12
    a, b = msb[:-1], msb[1:]
    bad = ((a >> 12) != (b >> 12)) & ~((b == a + 1) & ((a & 0xFFF) == 0xFFF))
    if not bad.any():
        return -1
    return int(np.flatnonzero(bad)[0]) + (0 if previous is not None else 1)


# --------------------------------------------------------------------------- the writers


def _faery_stream(chunks: Iterable[np.ndarray], width: int, height: int):
    """A faery events stream over our chunks (faery's dtype: ``t`` u64, ``x``/``y`` u16,
    ``on`` bool), for faery's file encoders."""
    import faery  # ~0.1 s to import; only the AEDAT and EVT exports need it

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
        # Header: % evt, % format ...;width;height, % geometry WxH, % t0 <first event, µs>;
        # the words hold times relative to t0 (zero_t0), which faery adds back on reading.
        _faery_stream(chunks, width, height).to_file(path, file_type="evt", version=version,
                                                     zero_t0=True)

    return write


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

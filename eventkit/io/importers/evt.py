"""Prophesee RAW files in EVT 2.0, EVT 2.1 and EVT 3.0, decoded by eventkit as the vendor does.

A RAW file starts with ``%`` header lines; the version comes from ``% evt 2.0`` /
``% evt 3.0`` or ``% format EVT3;width=...;height=...``, the sensor size from
``% geometry WxH`` or the ``format`` line, and for older files, which state no size (such as
the sparklers sample), from the camera the header names (:mod:`.sensors`).

The words are decoded here, following Prophesee's format documentation and, where it is
silent, OpenEB's decoders (``docs/formats.md`` lists every rule): :func:`decode_evt3` and
its siblings run the numba kernels of :mod:`._evt_kernel` through a :class:`WordDecoder`
that carries the state from block to block; :func:`decode_evt3_reference` and its siblings
are the plain-Python readings of the specification that the tests compare them with.

Examples
--------
>>> import numpy as np
>>> words = np.array([0x8001, 0x6005, 0x0003, 0x2802, 0x6007, 0x6009, 0x2004], "<u2")
>>> events, counts = decode_evt3(words, 8, 8)
>>> events["t"].tolist(), events["x"].tolist(), events["p"].tolist()
([4101, 4105], [2, 4], [1, 0])
>>> decode_evt3_reference(words, 8, 8)[0]["t"].tolist()  # the second TIME_LOW replaced 7
[4101, 4105]
"""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from eventkit.errors import CorruptFileError, OutOfBoundsError, UnsupportedFormatError
from eventkit.events import EVENT_DTYPE
from eventkit.io.importers._base import EventSource, resolve_size
from eventkit.io.importers.sensors import sensor_from_header

VERSIONS = {"2": "evt2", "2.0": "evt2", "3": "evt3", "3.0": "evt3", "2.1": "evt2.1",
            "evt2": "evt2", "evt2.0": "evt2", "evt3": "evt3", "evt3.0": "evt3",
            "evt21": "evt2.1", "evt2.1": "evt2.1"}
"""Spellings of the version in ``% evt`` and ``% format`` lines, lower-cased."""

FAMILY = {"evt2": "evt2", "evt2.1": "evt2", "evt3": "evt3"}
"""The importer format (:data:`eventkit.io.importers.FORMATS`) of each version: EVT 2.1 is
read as ``evt2``, its version in ``extra``."""

LABEL = {"evt2": "EVT 2.0", "evt2.1": "EVT 2.1", "evt3": "EVT 3.0"}
WORD_DTYPE = {"evt2": np.dtype("<u4"), "evt2.1": np.dtype("<u8"), "evt3": np.dtype("<u2")}
"""One word: EVT 2.0 32-bit, EVT 2.1 64-bit, EVT 3.0 16-bit, little-endian."""
WORD_BYTES = {v: d.itemsize for v, d in WORD_DTYPE.items()}

SIZE_HINT = (" (Prophesee Gen3 VGA sensors are 640x480, Gen4/IMX636 HD sensors 1280x720, "
             "GenX320 320x320)")

COUNT_KEYS = {
    "evt3": {"decoded": ("events", "triggers", "time_loops", "time_high_backwards"),
             "skipped_words": ("before_first_time_high", "others", "continued",
                               "unknown_type", "without_addr_y", "vector_without_base")},
    "evt2": {"decoded": ("events", "triggers", "time_loops", "time_high_backwards"),
             "skipped_words": ("before_first_time_high", "others", "continued",
                               "unknown_type")},
}
COUNT_KEYS["evt2.1"] = COUNT_KEYS["evt2"]
"""What ``extra["decoded"]`` and ``extra["skipped_words"]`` hold once a file is decoded."""

_COUNT_NAMES = {"events": "C_EVENTS", "triggers": "C_TRIGGERS", "time_loops": "C_LOOPS",
                "time_high_backwards": "C_BACKWARDS",
                "before_first_time_high": "C_BEFORE_TIME_HIGH", "others": "C_OTHERS",
                "continued": "C_CONTINUED", "unknown_type": "C_UNKNOWN",
                "without_addr_y": "C_NO_Y", "vector_without_base": "C_NO_BASE"}
"""Each count's index in the kernels' ``counts`` array (a constant of :mod:`._evt_kernel`)."""

_BLOCK_BYTES = 1 << 20
"""How much of a file is read at a time (a multiple of every word size)."""


@dataclass(frozen=True)
class Header:
    """What the ``%`` header of a RAW file says.

    Attributes
    ----------
    version : {"evt2", "evt2.1", "evt3"} or None
    size : (int, int) or None
        ``(width, height)`` as the header states it (``geometry``, ``format``,
        ``Width``/``Height``).
    fields : dict of str to str
        Every ``% key value`` line (e.g. ``serial_number``, ``plugin_name``).
    data_offset : int
        Byte offset of the first event word (after the ``%`` lines or ``% end``).
    size_key : str or None
        The header line the size came from.
    legacy : bool
        EVT 2.1 with the two 32-bit halves of every word swapped (``endianness=legacy`` in
        the ``format`` line: IMX636 and Gen4.1 cameras).
    t0 : int
        ``% t0`` (µs), written by faery's and eventkit's encoders: added to every timestamp.
    """

    version: str | None
    size: tuple[int, int] | None
    fields: dict[str, str] = field(default_factory=dict)
    data_offset: int = 0
    size_key: str | None = None
    legacy: bool = False
    t0: int = 0


def read_header(path: pathlib.Path, limit: int = 1 << 20) -> Header:
    """Parse the ``%`` lines at the start of ``path``.

    Raises
    ------
    CorruptFileError
        ``% t0`` is not a non-negative integer below 2**62.
    """
    fields: dict[str, str] = {}
    version = size = size_key = None
    width = height = None
    legacy = False
    with open(path, "rb") as f:
        while (offset := f.tell()) < limit:
            line = f.readline()
            if not line.startswith(b"%"):
                break
            offset = f.tell()
            key, _, value = line[1:].decode("latin-1").strip().partition(" ")
            value = value.strip()
            if key == "end":
                break
            fields[key] = value
            if key == "evt":
                version = VERSIONS.get(value.lower(), value)
            elif key == "format":
                name, *options = value.split(";")
                version = VERSIONS.get(name.strip().lower(), name.strip())
                opts = {k.strip(): v.strip() for k, _, v in (o.partition("=") for o in options)}
                legacy = opts.get("endianness", "").lower() == "legacy"
                if opts.get("width", "").isdigit() and opts.get("height", "").isdigit():
                    size, size_key = (int(opts["width"]), int(opts["height"])), "format"
            elif key == "geometry":
                w, _, h = value.partition("x")
                if w.strip().isdigit() and h.strip().isdigit():
                    size, size_key = (int(w), int(h)), "geometry"
            elif key == "Width" and value.isdigit():
                width = int(value)
            elif key == "Height" and value.isdigit():
                height = int(value)
    if size is None and width is not None and height is not None:
        size, size_key = (width, height), "Width/Height"
    t0 = fields.get("t0", "0")
    if not t0.isdigit() or int(t0) >= 1 << 62:
        raise CorruptFileError(f"{path}: the RAW header's '% t0 {t0}' is not a time in µs "
                               "(a non-negative integer); the header is corrupt")
    return Header(version=version, size=size, fields=fields, data_offset=offset,
                  size_key=size_key, legacy=legacy, t0=int(t0))


def open_evt(path: pathlib.Path, *, version: str | None = None, width: int | None = None,
             height: int | None = None, chunk_size: int = 1_000_000) -> EventSource:
    """Open a Prophesee RAW file.

    Parameters
    ----------
    path : pathlib.Path
    version : {"evt2", "evt3"}, optional
        Asked for by the caller (``evt2`` covers EVT 2.0 and 2.1); must agree with the
        header, and is needed only when the header names no version.
    width, height : int, optional
        Sensor size (``--width/--height``): must agree with a size the header states, and
        replaces one inferred from the camera the header names.
    chunk_size : int

    Returns
    -------
    EventSource
        ``format`` is ``"evt2"`` (EVT 2.0 and 2.1) or ``"evt3"``; ``extra`` holds
        ``version``, ``header`` (every ``% key value`` line) and ``size_from``; once
        :meth:`~EventSource.chunks` has run to the end, also ``decoded`` and
        ``skipped_words`` (counts; ``docs/formats.md``).
    """
    header = read_header(path)
    found = decode_version(path, header, version)
    check_whole_words(path, found, header.data_offset)
    sensor = sensor_from_header(header.fields)
    hint = SIZE_HINT
    if header.fields.get("plugin_name"):
        hint = (f" (its plugin_name {header.fields['plugin_name']} is not a camera of known "
                f"size; {SIZE_HINT[2:]}")
    w, h = resolve_size(path, "Prophesee RAW header", header.size, width, height, hint=hint,
                        inferred=None if sensor is None else (sensor[0].width,
                                                              sensor[0].height))
    if header.size is not None:
        size_from = header.size_key
    elif width is not None:
        size_from = "--width/--height"
    else:
        size_from = f"{sensor[1]} ({sensor[0].name})"
    extra = {"version": LABEL[found][4:], "header": header.fields, "size_from": size_from}
    read = functools.partial(_read, path, found, header, (w, h), size_from, extra)
    return EventSource(path=path, format=FAMILY[found], width=w, height=h, extra=extra,
                       chunk_size=chunk_size, _read=read)


def check_whole_words(path: pathlib.Path, version: str, data_offset: int) -> None:
    """Refuse a file that ends mid-word, as AEDAT 2.0 refuses a cut record."""
    size = path.stat().st_size - data_offset
    word = WORD_BYTES[version]
    if size % word:
        cut = data_offset + size - size % word
        raise CorruptFileError(
            f"{path}: the {size} bytes after the {LABEL[version]} header (from byte "
            f"{data_offset}) are not a whole number of {word}-byte words: the file ends "
            f"mid-word, {size % word} byte(s) from byte {cut} on; it is truncated; cut it to "
            f"{cut} bytes to read what is there")


def choose_version(path: pathlib.Path, header: Header, asked: str | None) -> str:
    """The importer format of the file (``evt2`` for EVT 2.0 and 2.1, or ``evt3``), as
    :func:`eventkit.io.importers.detect_format` reports it; see :func:`decode_version`."""
    return FAMILY[decode_version(path, header, asked)]


def decode_version(path: pathlib.Path, header: Header, asked: str | None) -> str:
    """The EVT version to decode with (``evt2``, ``evt2.1``, ``evt3``): the header's, else
    the caller's (``evt2`` or ``evt3``, as :data:`FAMILY` names them)."""
    if header.version not in (None, *FAMILY):
        raise UnsupportedFormatError(
            f"{path}: unknown EVT version {header.version!r} in the RAW header; supported: "
            "EVT 2.0, EVT 2.1, EVT 3.0")
    if header.version is not None and asked is not None and asked != FAMILY[header.version]:
        raise UnsupportedFormatError(
            f"{path}: the RAW header says {LABEL[header.version]}, not {asked}; pass "
            f"format='auto' (or '{FAMILY[header.version]}')")
    found = header.version or asked
    if found is None:
        raise UnsupportedFormatError(
            f"{path}: the RAW header names no EVT version (no '% evt' or '% format' line); "
            "pass format='evt2' or format='evt3'")
    return found


def _read(path: pathlib.Path, version: str, header: Header, size: tuple[int, int],
          size_from: str, extra: dict, chunk_size: int) -> Iterator[np.ndarray]:
    """Stream the words after the header through a :class:`WordDecoder`, a block at a time;
    when the end is reached, put the counts into ``extra``."""
    if size_from == header.size_key:
        note = f" (stated by the header's {size_from} line)"
    elif size_from == "--width/--height":
        note = " (given by --width/--height; pass the right size)"
    else:
        note = f" (inferred from the header's {size_from}; pass the right --width/--height)"
    decoder = WordDecoder(version, *size, t0=header.t0, legacy=header.legacy,
                          where=str(path), first_byte=header.data_offset, size_note=note,
                          capacity=chunk_size)
    with open(path, "rb") as f:
        f.seek(header.data_offset)
        while block := f.read(_BLOCK_BYTES):
            yield from decoder.feed(np.frombuffer(block, WORD_DTYPE[version]))
    yield from decoder.finish()
    extra |= decoder.summary()


def _kernels():
    """:mod:`._evt_kernel`, imported on first use: importing the importers (``eventkit info``
    on any file) should not load numba (about 0.5 s)."""
    from eventkit.io.importers import _evt_kernel

    return _evt_kernel


class WordDecoder:
    """A streaming EVT decoder: feed it word arrays cut anywhere, get the events.

    Parameters
    ----------
    version : {"evt2", "evt2.1", "evt3"}
    width, height : int
        The sensor; an event outside it raises :class:`~eventkit.errors.OutOfBoundsError`.
    t0 : int
        Added to every timestamp (the header's ``% t0``), µs.
    legacy : bool
        EVT 2.1 only: the 32-bit halves of each word are swapped (``endianness=legacy``).
    where : str
        What to name in errors (the file).
    first_byte : int
        Byte offset of the first word fed, for errors.
    size_note : str
        Appended to the out-of-bounds message (where the size came from).
    capacity : int
        Events per yielded array: :meth:`feed` yields arrays of exactly ``capacity`` events,
        :meth:`finish` the rest, so that :func:`~eventkit.io.importers._base.rechunk` has
        nothing to concatenate (a copy of packed 13-byte rows costs ~20 ns per event).
    """

    def __init__(self, version: str, width: int, height: int, *, t0: int = 0,
                 legacy: bool = False, where: str = "EVT words", first_byte: int = 0,
                 size_note: str = "", capacity: int = 1 << 16):
        self.version, self.width, self.height = version, int(width), int(height)
        self.legacy, self.where, self.size_note = legacy, where, size_note
        self.first_byte = first_byte
        self.words_done = 0
        self._k = K = _kernels()
        self.counts = np.zeros(K.N_COUNTS, np.int64)
        self.state = np.zeros(8, np.int64)
        if version == "evt3":
            self.state[[K.S3_Y, K.S3_BASE]] = -1  # none seen yet
            self.state[K.S3_T0] = t0
        else:
            self.state[K.S2_T0] = t0
        self._err = np.zeros(4, np.int64)
        self.capacity = max(int(capacity), 1)
        self._out = self._buffer()
        self._n = 0  # events in self._out

    def _buffer(self) -> np.ndarray:
        # 32 rows beyond the capacity: one more word's events (12 in EVT 3.0, 32 in 2.1)
        # always fit, and the kernel can run until the capacity is reached.
        return np.empty(self.capacity + 32, EVENT_DTYPE)

    def feed(self, words: np.ndarray) -> Iterator[np.ndarray]:
        """Decode ``words`` (of :data:`WORD_DTYPE`), continuing from the previous call.

        Yields
        ------
        events : (capacity,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            Fresh arrays, in stream order; the events that do not fill one wait for the
            next call or for :meth:`finish`.
        """
        K = self._k
        words = np.ascontiguousarray(words, WORD_DTYPE[self.version])
        pairs = words.view("<u4").reshape(-1, 2) if self.version == "evt2.1" else None
        start = 0
        while start < len(words):
            room = self._out[self._n:]
            if self.version == "evt3":
                n, start = K.decode_evt3_kernel(words, start, self.state, self.counts,
                                                self._err, room, self.width, self.height)
            elif self.version == "evt2":
                n, start = K.decode_evt2_kernel(words, start, self.state, self.counts,
                                                self._err, room, self.width, self.height)
            else:
                n, start = K.decode_evt21_kernel(pairs, start, self.state, self.counts,
                                                 self._err, room, self.width, self.height,
                                                 0 if self.legacy else 1)
            self._n += n
            if self._err[0]:
                index, x, y = (int(v) for v in self._err[1:])
                raise self.outside(self.words_done + index, int(words[index]), x, y)
            while self._n >= self.capacity:  # (a small capacity can be exceeded twice)
                full, self._out = self._out, self._buffer()
                rest = self._n - self.capacity
                self._out[:rest] = full[self.capacity:self._n]
                self._n = rest
                yield full[:self.capacity]
        self.words_done += len(words)

    def finish(self) -> Iterator[np.ndarray]:
        """Yield the events :meth:`feed` has not yielded yet (fewer than ``capacity``)."""
        if self._n:
            rest, self._out, self._n = self._out[:self._n], self._buffer(), 0
            yield rest

    def outside(self, index: int, word: int, x: int, y: int) -> OutOfBoundsError:
        """The error for an event at ``(x, y)`` decoded from word ``index``."""
        nbytes = WORD_BYTES[self.version]
        return OutOfBoundsError(
            f"{self.where}: byte {self.first_byte + index * nbytes} ({LABEL[self.version]} "
            f"word {index}, 0x{word:0{2 * nbytes}x}): an event at x={x}, y={y} lies outside "
            f"the {self.width}x{self.height} sensor{self.size_note}; the file is corrupt "
            "or the size is wrong")

    def summary(self) -> dict[str, dict[str, int]]:
        """The counts so far: ``{"decoded": {...}, "skipped_words": {...}}``."""
        return {group: {k: int(self.counts[getattr(self._k, _COUNT_NAMES[k])]) for k in keys}
                for group, keys in COUNT_KEYS[self.version].items()}


def concatenate(parts: list[np.ndarray]) -> np.ndarray:
    """Event arrays joined as bytes (NumPy copies packed structured rows field by field,
    some 40 times slower)."""
    if not parts:
        return np.empty(0, EVENT_DTYPE)
    return np.concatenate([p.view(np.uint8) for p in parts]).view(EVENT_DTYPE)


def _decode_all(version: str, words, width: int, height: int, t0: int, legacy: bool):
    decoder = WordDecoder(version, width, height, t0=t0, legacy=legacy, capacity=1 << 20)
    parts = list(decoder.feed(np.asarray(words, WORD_DTYPE[version])))
    return concatenate(parts + list(decoder.finish())), decoder.summary()


def decode_evt3(words, width: int, height: int, *, t0: int = 0):
    """Decode EVT 3.0 words with the kernel.

    Parameters
    ----------
    words : (N,) array_like of uint16
        The words after the header, in file order.
    width, height : int
        The sensor.
    t0 : int
        Added to every timestamp, µs.

    Returns
    -------
    events : (M,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
    counts : dict
        ``{"decoded": {...}, "skipped_words": {...}}`` (:data:`COUNT_KEYS`).

    Raises
    ------
    OutOfBoundsError
        An event lies outside ``width`` x ``height``; the message names the word.
    """
    return _decode_all("evt3", words, width, height, t0, False)


def decode_evt2(words, width: int, height: int, *, t0: int = 0):
    """Decode EVT 2.0 words (uint32) with the kernel; as :func:`decode_evt3`."""
    return _decode_all("evt2", words, width, height, t0, False)


def decode_evt21(words, width: int, height: int, *, t0: int = 0, legacy: bool = False):
    """Decode EVT 2.1 words (uint64, as read little-endian from the file) with the kernel;
    ``legacy``: the two 32-bit halves are swapped. As :func:`decode_evt3`."""
    return _decode_all("evt2.1", words, width, height, t0, legacy)


# --------------------------------------------------------------------------- references
# Plain Python, one word at a time, from Prophesee's format pages (docs.prophesee.ai,
# "EVT 3.0 Format", "EVT 2.1 Format", "EVT 2.0 Format"); the rules they leave open are
# OpenEB's (docs/formats.md). The tests compare the kernels with these, state and all.


class _Collect:
    """Events and counts of a reference decoder; raises like :class:`WordDecoder`."""

    def __init__(self, version, width, height):
        self.version, self.width, self.height = version, width, height
        self.rows: list[tuple[int, int, int, int]] = []
        self.counts = dict.fromkeys(_COUNT_NAMES, 0)
        self.index = self.word = 0

    def event(self, t, x, y, p):
        if x >= self.width or y >= self.height:
            raise WordDecoder(self.version, self.width, self.height).outside(
                self.index, self.word, x, y)
        self.rows.append((t, x, y, p))
        self.counts["events"] += 1

    def result(self):
        events = np.array(self.rows, dtype=np.int64).reshape(-1, 4)
        out = np.empty(len(events), EVENT_DTYPE)
        for k, name in enumerate("txyp"):
            out[name] = events[:, k]
        return out, {g: {k: self.counts[k] for k in keys}
                     for g, keys in COUNT_KEYS[self.version].items()}


def decode_evt3_reference(words, width: int, height: int, *, t0: int = 0):
    """Decode EVT 3.0 words, one at a time, as the format page describes them; the
    reference of :func:`decode_evt3` (same arguments and results)."""
    out = _Collect("evt3", width, height)
    started = False
    time_high = time_low = loops = 0
    y = base = None  # no EVT_ADDR_Y / VECT_BASE_X yet
    polarity = 0
    for out.index, word in enumerate(int(w) for w in words):
        out.word = word
        kind, payload = word >> 12, word & 0xFFF
        if not started:  # nothing has a time before the first TIME_HIGH
            if kind == 0b1000:
                started, time_high, time_low = True, payload, 0
            else:
                out.counts["before_first_time_high"] += 1
            continue
        now = t0 + loops * (1 << 24) + time_high * 4096 + time_low
        if kind == 0b0000:  # EVT_ADDR_Y: bits 10..0 y, bit 11 the system type
            y = payload & 0x7FF
        elif kind == 0b0010:  # EVT_ADDR_X: bit 11 polarity, bits 10..0 x
            if y is None:
                out.counts["without_addr_y"] += 1
            else:
                out.event(now, payload & 0x7FF, y, payload >> 11)
        elif kind == 0b0011:  # VECT_BASE_X: bit 11 polarity, bits 10..0 x
            base, polarity = payload & 0x7FF, payload >> 11
        elif kind in (0b0100, 0b0101):  # VECT_12 (12 valid bits) / VECT_8 (8 valid bits)
            length = 12 if kind == 0b0100 else 8
            if y is None:
                out.counts["without_addr_y"] += 1
            elif base is None:
                out.counts["vector_without_base"] += 1
            else:
                for i in range(length):
                    if payload >> i & 1:  # "valid event at X = VECT_BASE_X.x + i"
                        out.event(now, base + i, y, polarity)
            if base is not None:
                base += length  # "VECT_BASE_X.x = VECT_BASE_X.x + 12" (or + 8)
        elif kind == 0b0110:  # EVT_TIME_LOW
            time_low = payload
        elif kind == 0b1000:  # EVT_TIME_HIGH
            if time_high - payload >= 1 << 11:  # went back by half the range: a loop
                loops += 1
                out.counts["time_loops"] += 1
            elif payload < time_high:
                out.counts["time_high_backwards"] += 1
            if payload != time_high:
                time_low = 0
            time_high = payload
        elif kind == 0b1010:  # EXT_TRIGGER: bits 11..8 channel, bit 0 value
            out.counts["triggers"] += 1
        elif kind == 0b1110:  # OTHERS
            out.counts["others"] += 1
        elif kind in (0b0111, 0b1111):  # CONTINUED_4, CONTINUED_12
            out.counts["continued"] += 1
        else:
            out.counts["unknown_type"] += 1
    return out.result()


def _evt2x_reference(version, words, width, height, t0, legacy):
    """EVT 2.0 (32-bit) and EVT 2.1 (64-bit) words: 6 low time bits in every event, the 28
    high ones in EVT_TIME_HIGH; 34-bit time."""
    out = _Collect(version, width, height)
    max_base = ((1 << 28) - 1) << 6
    base = None  # µs, loops included; None before the first TIME_HIGH
    for out.index, word in enumerate(int(w) for w in words):
        out.word = word
        if version == "evt2.1":
            if legacy:  # the 32-bit half holding the type came first
                word = (word & 0xFFFFFFFF) << 32 | word >> 32
            head, valid = word >> 32, word & 0xFFFFFFFF
        else:
            head, valid = word, None
        kind = head >> 28
        if kind == 0b1000:  # EVT_TIME_HIGH: bits 27..0 (of the head) are time bits 33..6
            new = (head & 0xFFFFFFF) << 6
            if base is None:
                base = new
                continue
            new += base - base % (1 << 34)
            drop = base - new
            # OpenEB: EVT 2.0 counts a loop from a drop of nearly the whole range, EVT 2.1
            # only from the largest value to 0.
            if drop >= (max_base - 10_000 if version == "evt2" else max_base):
                new += 1 << 34
                out.counts["time_loops"] += 1
            elif drop > 0:
                out.counts["time_high_backwards"] += 1
            base = new
        elif base is None:
            out.counts["before_first_time_high"] += 1
        elif kind in (0b0000, 0b0001):  # CD_OFF / CD_ON (EVT_NEG / EVT_POS)
            t = t0 + base + (head >> 22 & 0x3F)
            x, y = head >> 11 & 0x7FF, head & 0x7FF
            if valid is None:
                out.event(t, x, y, kind)
            else:
                for i in range(32):  # bit i: an event at x + i
                    if valid >> i & 1:
                        out.event(t, x + i, y, kind)
        elif kind == 0b1010:
            out.counts["triggers"] += 1
        elif kind == 0b1110:
            out.counts["others"] += 1
        elif kind == 0b1111:
            out.counts["continued"] += 1
        else:
            out.counts["unknown_type"] += 1
    return out.result()


def decode_evt2_reference(words, width: int, height: int, *, t0: int = 0):
    """The reference of :func:`decode_evt2`, from the EVT 2.0 format page."""
    return _evt2x_reference("evt2", words, width, height, t0, False)


def decode_evt21_reference(words, width: int, height: int, *, t0: int = 0,
                           legacy: bool = False):
    """The reference of :func:`decode_evt21`, from the EVT 2.1 format page."""
    return _evt2x_reference("evt2.1", words, width, height, t0, legacy)

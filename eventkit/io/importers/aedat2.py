"""jAER's AEDAT 2.0: ``#`` header lines, then big-endian (int32 address, int32 µs) records.

Two address layouts are decoded, chosen by the header's ``# AEChip:`` class (or, in files that
name no chip, such as v2e's, by the caller's sensor size):

- DVS128 (``...retina.DVS128``): polarity bit 0, x bits 1-7, y bits 8-14; records with bit 15
  (external sync) or bit 31 set are special events and skipped.
- DAVIS240/346 (``...davis.DAVIS240C``, ``...Davis346B``, ...): bit 31 clear and bit 10 clear is
  a DVS event, polarity bit 11, x bits 12-21, y bits 22-30. Bit 31 set is an APS sample, or an
  IMU sample when bits 10 and 11 are both set too; bit 31 clear with bit 10 set is a special
  (external input) event. Non-DVS records are skipped and counted.

Orientation, polarity and timestamp unwrapping are explained in ``docs/formats.md``; in short:
DVS128 ``x = 127 - raw``, ``y = 127 - raw``, ON when bit 0 is *clear*; DAVIS
``x = W - 1 - raw``, ``y = H - 1 - raw``, ON when bit 11 is set; int32 timestamps that jump
back by more than 2**31 µs wrapped around and get 2**32 µs added.
"""

from __future__ import annotations

import functools
import pathlib
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from eventkit.errors import (
    CorruptFileError,
    MissingSensorSizeError,
    OutOfBoundsError,
    UnsupportedFormatError,
)
from eventkit.io.importers._base import EventSource, events_from_columns, resolve_size

MAGIC = b"#!AER-DAT2.0"
"""First line of an AEDAT 2.0 file."""

RECORD_DTYPE = np.dtype([("address", ">u4"), ("t", ">i4")])
"""One record on disk: big-endian (Java) uint32 address and int32 timestamp in µs."""

WRAP = 1 << 32
"""Period of the int32 µs timestamp (about 71.6 min)."""

_SCAN_BLOCK = 1 << 22
"""Records per block of the counting pass at open time (32 MiB)."""

_CHIPS = (
    # (class-name prefix, lower case; layout; sensor size). The prefix is matched against the
    # last component of the jAER class name so that variants (DAVIS240C, Davis346B,
    # Davis346Red, ...) share one entry.
    ("dvs128", "dvs128", (128, 128)),
    ("davis240", "davis", (240, 180)),
    ("davis346", "davis", (346, 260)),
)
SUPPORTED_CHIPS = "DVS128, DAVIS240*, DAVIS346*"


@dataclass(frozen=True)
class Header:
    """What the header of an AEDAT 2.0 file says.

    Attributes
    ----------
    data_offset : int
        Byte offset of the first record.
    chip : str or None
        The ``# AEChip:`` class name, None if the header has none.
    lines : tuple of str
        The header lines, decoded as Latin-1, without line ends.
    """

    data_offset: int
    chip: str | None
    lines: tuple[str, ...]


def read_header(path: pathlib.Path) -> Header:
    """Read the ``#`` lines at the start of ``path``.

    Raises
    ------
    UnsupportedFormatError
        The first line is not ``#!AER-DAT2.0`` (AEDAT 1.0 and 3.x are refused here).
    CorruptFileError
        The file ends inside a header line.
    """
    lines = []
    offset = 0
    with open(path, "rb") as f:
        while True:
            line = f.readline()
            # jAER stops the header at the first line that does not start with '#'.
            if not line.startswith(b"#"):
                break
            if not line.endswith(b"\n"):  # EOF inside a header line: jAER wrote no records
                raise CorruptFileError(
                    f"{path}: the file ends inside its ASCII header (header line "
                    f"{len(lines) + 1}, from byte {offset}, has no line end): it is truncated "
                    "before the first event record")
            offset += len(line)
            lines.append(line.rstrip(b"\r\n").decode("latin-1"))
    first = lines[0] if lines else ""
    if not first.startswith(MAGIC.decode()):
        raise UnsupportedFormatError(version_message(path, first))
    chip = None
    for line in lines:
        m = re.match(r"#\s*AEChip:\s*(\S+)", line)
        if m:
            chip = m.group(1)
    return Header(data_offset=offset, chip=chip, lines=tuple(lines))


def version_message(path: pathlib.Path, first: str) -> str:
    """Say why a jAER file that is not AEDAT 2.0 is refused."""
    if first.startswith("#!AER-DAT3"):
        return (f"{path}: AEDAT {first[9:].strip()} (cAER/DV) files are not supported; convert "
                "the file to AEDAT 4.0 with iniVation's DV software (or dv-processing) and "
                "import that")
    if first.startswith("#!AER-DAT"):
        return (f"{path}: AEDAT version {first[9:].strip()!r} is not supported; only 2.0 "
                "(jAER) and 4.0 (DV) are")
    return (f"{path}: not an AEDAT 2.0 file (its first line is {first[:40]!r}, not "
            f"{MAGIC.decode()!r}); AEDAT 1.0 files are not supported")


def layout_for(path: pathlib.Path, chip: str | None, width: int | None,
               height: int | None) -> tuple[str, tuple[int, int] | None]:
    """Choose the address layout from the chip class, or from the caller's size.

    Returns
    -------
    layout : {"dvs128", "davis"}
    size : (int, int) or None
        The chip's sensor size, None when the header names no chip.
    """
    if chip is not None:
        name = chip.rsplit(".", 1)[-1].lower()
        for prefix, layout, size in _CHIPS:
            if name.startswith(prefix):
                return layout, size
        raise UnsupportedFormatError(
            f"{path}: AEDAT 2.0 files of the jAER chip {chip!r} are not supported (supported "
            f"chips: {SUPPORTED_CHIPS}); convert the file with jAER to one of these, or to text"
        )
    if width is None:
        raise MissingSensorSizeError(
            f"{path}: this AEDAT 2.0 header names no '# AEChip:', so neither the sensor size "
            "nor the address layout is known; pass --width/--height (128x128 selects the "
            "DVS128 layout, any other size the DAVIS layout that v2e writes)"
        )
    if (width, height) == (128, 128):
        return "dvs128", None
    if width > 1024 or height > 512:
        raise UnsupportedFormatError(
            f"{path}: a {width}x{height} sensor does not fit the DAVIS address layout (x 10 "
            "bits, y 9 bits)"
        )
    return "davis", None


def open_aedat2(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
                chunk_size: int = 1_000_000) -> EventSource:
    """Open a jAER AEDAT 2.0 file.

    Parameters
    ----------
    path : pathlib.Path
        The ``.aedat`` file.
    width, height : int, optional
        Sensor size, needed only when the header names no chip.
    chunk_size : int
        Largest number of events per chunk.

    Returns
    -------
    EventSource
        ``extra`` holds ``version``, ``chip``, ``layout``, ``records`` (all records),
        ``skipped_records`` (``{"aps", "imu", "special"}`` counts) and ``timestamp_wraps``.

    Raises
    ------
    UnsupportedFormatError
        Not AEDAT 2.0 (e.g. AEDAT 3.1), or an unsupported chip.
    CorruptFileError
        The data after the header is not a whole number of 8-byte records.
    """
    header = read_header(path)
    layout, chip_size = layout_for(path, header.chip, width, height)
    w, h = resolve_size(path, "AEDAT 2.0 file", chip_size, width, height)
    records = _records(path, header.data_offset)
    counts, wraps = _scan(records, layout)
    skipped = {k: v for k, v in counts.items() if k != "dvs"}
    extra = {
        "version": "2.0",
        "chip": header.chip,
        "layout": layout,
        "records": int(len(records)),
        "skipped_records": skipped,
        "timestamp_wraps": wraps,
    }
    read = functools.partial(_read, path, header.data_offset, layout, w, h)
    return EventSource(path=path, format="aedat2", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=counts["dvs"], _read=read)


def _records(path: pathlib.Path, offset: int) -> np.ndarray:
    """Map the records after the header (read-only; an empty array if there are none)."""
    size = path.stat().st_size - offset
    if size % RECORD_DTYPE.itemsize:
        raise CorruptFileError(
            f"{path}: the {size} bytes after the AEDAT 2.0 header are not a whole number of "
            f"8-byte records ({size % 8} bytes left over): the file is truncated or corrupt; "
            "cut it to the last whole record to read what is there"
        )
    n = size // RECORD_DTYPE.itemsize
    if n == 0:
        return np.empty(0, dtype=RECORD_DTYPE)
    return np.memmap(path, dtype=RECORD_DTYPE, mode="r", offset=offset, shape=(n,))


def classify(address: np.ndarray, layout: str) -> dict[str, np.ndarray]:
    """Masks of the record kinds, from the raw addresses.

    Parameters
    ----------
    address : (N,) uint32 ndarray
    layout : {"dvs128", "davis"}

    Returns
    -------
    dict of str to (N,) bool ndarray
        ``dvs`` plus the skipped kinds (``special`` for DVS128; ``aps``, ``imu``, ``special``
        for DAVIS).

    Examples
    --------
    >>> a = np.array([0, 1 << 10, 1 << 31, (1 << 31) | (3 << 10)], dtype=np.uint32)
    >>> {k: m.tolist() for k, m in classify(a, "davis").items()}  # doctest: +NORMALIZE_WHITESPACE
    {'dvs': [True, False, False, False], 'aps': [False, False, True, False],
     'imu': [False, False, False, True], 'special': [False, True, False, False]}
    """
    if layout == "dvs128":
        # jAER DVS128 extractor: sync bit 15 or the special bit 31 marks a non-pixel event.
        special = (address & np.uint32(0x8000_8000)) != 0
        return {"dvs": ~special, "special": special}
    high = (address & np.uint32(0x8000_0000)) != 0
    # jAER DavisChip.ADDRESS_TYPE_IMU = 0x80000C00: bit 31 plus both event-type bits.
    imu = (address & np.uint32(0x8000_0C00)) == np.uint32(0x8000_0C00)
    bit10 = (address & np.uint32(0x400)) != 0
    return {"dvs": ~high & ~bit10, "aps": high & ~imu, "imu": imu, "special": ~high & bit10}


def _scan(records: np.ndarray, layout: str) -> tuple[dict[str, int], int]:
    """Count the record kinds and the timestamp wrap-arounds, block by block."""
    counts: dict[str, int] = {}
    wraps = 0
    previous = None
    for start in range(0, len(records), _SCAN_BLOCK):
        block = records[start:start + _SCAN_BLOCK]
        for kind, mask in classify(block["address"].astype(np.uint32), layout).items():
            counts[kind] = counts.get(kind, 0) + int(np.count_nonzero(mask))
        t = block["t"].astype(np.int64)
        wraps += int(np.count_nonzero(_wrap_steps(t, previous)))
        previous = int(t[-1])
    if not counts:
        counts = {k: 0 for k in classify(np.empty(0, np.uint32), layout)}
    return counts, wraps


def _wrap_steps(t: np.ndarray, previous: int | None) -> np.ndarray:
    """True where the int32 timestamp jumps back by more than half its range: a wrap-around.

    A smaller backward jump is a genuine decrease (e.g. a timestamp reset) and is left for
    the converter's monotonicity check.
    """
    before = np.empty_like(t)
    before[0] = t[0] if previous is None else previous
    before[1:] = t[:-1]
    return (t - before) < -(WRAP // 2)


def unwrap(t: np.ndarray, previous: int | None, wraps: int) -> tuple[np.ndarray, int]:
    """Add ``WRAP`` µs per wrap-around seen so far to int32 timestamps.

    Parameters
    ----------
    t : (N,) int64 ndarray
        Raw signed timestamps of consecutive records.
    previous : int or None
        Raw timestamp of the record before ``t[0]``, None at the start of the file.
    wraps : int
        Wrap-arounds before ``t[0]``.

    Returns
    -------
    t : (N,) int64 ndarray
        Unwrapped timestamps.
    wraps : int
        Wrap-arounds up to and including ``t[-1]``.

    Examples
    --------
    >>> unwrap(np.array([2**31 - 2, -2**31 + 3]), None, 0)[0].tolist()
    [2147483646, 2147483651]
    """
    steps = np.cumsum(_wrap_steps(t, previous)) + wraps
    return t + steps * WRAP, int(steps[-1])


def decode(records: np.ndarray, layout: str, width: int, height: int, *,
           path: pathlib.Path, first_record: int = 0) -> np.ndarray:
    """Decode the DVS events of consecutive records (timestamps already unwrapped).

    Parameters
    ----------
    records : (N,) structured ndarray with fields ``address`` (uint32) and ``t`` (int64)
    layout : {"dvs128", "davis"}
    width, height : int
        Sensor size; the DAVIS flips need it.
    path : pathlib.Path
        The file, for messages.
    first_record : int
        Index of ``records[0]`` in the file, for messages.

    Returns
    -------
    events : (M,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`, M <= N

    Examples
    --------
    Raw DVS128 x = 0, y = 0, bit 0 clear (ON) lands at the bottom-right pixel:

    >>> r = np.array([(0, 5)], dtype=[("address", "u4"), ("t", "i8")])
    >>> decode(r, "dvs128", 128, 128, path=pathlib.Path("f")).tolist()
    [(5, 127, 127, 1)]
    """
    a = records["address"]
    dvs = classify(a, layout)["dvs"]
    a = a[dvs]
    t = records["t"][dvs]
    if layout == "dvs128":
        # jAER/libcaer: x is mirrored by the camera and y counts up from the bottom; raw
        # polarity 0 is ON ("Invert polarity bit. Hardware is like this.", libcaer dvs128.c).
        x = 127 - ((a >> 1) & 0x7F).astype(np.int32)
        y = 127 - ((a >> 8) & 0x7F).astype(np.int32)
        p = 1 - (a & 1).astype(np.int8)
    else:
        raw_x = ((a >> 12) & 0x3FF).astype(np.int32)
        raw_y = ((a >> 22) & 0x1FF).astype(np.int32)
        _check_raw(raw_x, raw_y, width, height, np.flatnonzero(dvs), path, first_record)
        # jAER DavisEventExtractor: x = sizeX-1-raw, y = raw with y up; v2e's AEDAT 2.0 writer
        # applies the same two flips to top-left (x, y).
        x = (width - 1) - raw_x
        y = (height - 1) - raw_y
        p = ((a >> 11) & 1).astype(np.int8)
    return events_from_columns(t, x, y, p, path=path)


def _check_raw(raw_x: np.ndarray, raw_y: np.ndarray, width: int, height: int,
               index: np.ndarray, path: pathlib.Path, first_record: int) -> None:
    """Refuse DAVIS addresses that do not fit the sensor (the flips would make them negative)."""
    bad = (raw_x >= width) | (raw_y >= height)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise OutOfBoundsError(
            f"{path}: record {first_record + int(index[i])} has raw address x={raw_x[i]}, "
            f"y={raw_y[i]}, outside the {width}x{height} sensor; pass the right "
            "--width/--height (or the file is not from a DAVIS)"
        )


def _read(path: pathlib.Path, offset: int, layout: str, width: int, height: int,
          chunk_size: int) -> Iterator[np.ndarray]:
    """Yield decoded events, reading ``chunk_size`` records at a time."""
    records = _records(path, offset)
    previous = None
    wraps = 0
    for start in range(0, len(records), chunk_size):
        block = records[start:start + chunk_size]
        raw_t = block["t"].astype(np.int64)
        t, wraps = unwrap(raw_t, previous, wraps)
        previous = int(raw_t[-1])
        native = np.empty(len(block), dtype=[("address", "u4"), ("t", "i8")])
        native["address"] = block["address"]
        native["t"] = t
        yield decode(native, layout, width, height, path=path, first_record=start)

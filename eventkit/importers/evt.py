"""Prophesee RAW files in EVT 2.0 and EVT 3.0, decoded by faery.

A RAW file starts with ``%`` header lines; the version comes from ``% evt 2.0`` /
``% evt 3.0`` or ``% format EVT3;width=...;height=...``, the sensor size from
``% geometry WxH`` or the ``format`` line. Older files (such as the sparklers sample) carry no
size at all: then the caller must give it.
"""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from eventkit.errors import CorruptFileError, OutOfBoundsError, UnsupportedFormatError
from eventkit.importers._base import EventSource, faery_events, resolve_size

VERSIONS = {"2": "evt2", "2.0": "evt2", "3": "evt3", "3.0": "evt3", "2.1": "evt2.1",
            "evt2": "evt2", "evt2.0": "evt2", "evt3": "evt3", "evt3.0": "evt3",
            "evt21": "evt2.1", "evt2.1": "evt2.1"}
"""Spellings of the version in ``% evt`` and ``% format`` lines, lower-cased."""

SIZE_HINT = " (Prophesee Gen3 VGA sensors are 640x480, Gen4/IMX636 HD sensors 1280x720)"


@dataclass(frozen=True)
class Header:
    """What the ``%`` header of a RAW file says.

    Attributes
    ----------
    version : {"evt2", "evt3", "evt2.1"} or None
    size : (int, int) or None
        ``(width, height)``.
    fields : dict of str to str
        Every ``% key value`` line (e.g. ``serial_number``, ``plugin_name``).
    data_offset : int
        Byte offset of the first event word (after the ``%`` lines or ``% end``).
    """

    version: str | None
    size: tuple[int, int] | None
    fields: dict[str, str] = field(default_factory=dict)
    data_offset: int = 0


WORD_BYTES = {"evt2": 4, "evt3": 2}
"""Size of one event word: EVT 2.0 words are 32-bit, EVT 3.0 words 16-bit."""


def read_header(path: pathlib.Path, limit: int = 1 << 20) -> Header:
    """Parse the ``%`` lines at the start of ``path`` (the same keys faery understands)."""
    fields: dict[str, str] = {}
    version = None
    size = None
    width = height = None
    with open(path, "rb") as f:
        while (offset := f.tell()) < limit:
            line = f.readline()
            if not line.startswith(b"%"):
                break
            offset = f.tell()
            text = line[1:].decode("latin-1").strip()
            key, _, value = text.partition(" ")
            value = value.strip()
            if key == "end":
                break
            fields[key] = value
            if key == "evt":
                version = VERSIONS.get(value.lower(), value)
            elif key == "format":
                name, *options = value.split(";")
                version = VERSIONS.get(name.strip().lower(), name.strip())
                opts = dict(o.strip().partition("=")[::2] for o in options)
                if opts.get("width", "").isdigit() and opts.get("height", "").isdigit():
                    size = (int(opts["width"]), int(opts["height"]))
            elif key == "geometry":
                w, _, h = value.partition("x")
                if w.strip().isdigit() and h.strip().isdigit():
                    size = (int(w), int(h))
            elif key == "Width" and value.isdigit():
                width = int(value)
            elif key == "Height" and value.isdigit():
                height = int(value)
    if size is None and width is not None and height is not None:
        size = (width, height)
    return Header(version=version, size=size, fields=fields, data_offset=offset)


def open_evt(path: pathlib.Path, *, version: str | None = None, width: int | None = None,
             height: int | None = None, chunk_size: int = 1_000_000) -> EventSource:
    """Open a Prophesee RAW file.

    Parameters
    ----------
    path : pathlib.Path
    version : {"evt2", "evt3"}, optional
        Asked for by the caller; must agree with the header, and is needed only when the
        header names no version.
    width, height : int, optional
        Sensor size, needed when the header has no ``geometry``/``format`` size.
    chunk_size : int

    Returns
    -------
    EventSource
        ``format`` is ``"evt2"`` or ``"evt3"``; ``extra`` holds ``version`` and ``header``
        (every ``% key value`` line).
    """
    header = read_header(path)
    found = choose_version(path, header, version)
    check_whole_words(path, found, header.data_offset)
    w, h = resolve_size(path, "Prophesee RAW header", header.size, width, height,
                        hint=SIZE_HINT)
    extra = {"version": "2.0" if found == "evt2" else "3.0", "header": header.fields}
    read = functools.partial(_read, path, found, (w, h), header.size is None)
    return EventSource(path=path, format=found, width=w, height=h, extra=extra,
                       chunk_size=chunk_size, _read=read)


def check_whole_words(path: pathlib.Path, version: str, data_offset: int) -> None:
    """Refuse a file that ends mid-word (faery would drop the cut word silently), as AEDAT 2.0
    refuses a cut record."""
    size = path.stat().st_size - data_offset
    word = WORD_BYTES[version]
    if size % word:
        cut = data_offset + size - size % word
        raise CorruptFileError(
            f"{path}: the {size} bytes after the {version.upper()} header (from byte "
            f"{data_offset}) are not a whole number of {word}-byte words: the file ends "
            f"mid-word, {size % word} byte(s) from byte {cut} on; it is truncated; cut it to "
            f"{cut} bytes to read what is there")


def choose_version(path: pathlib.Path, header: Header, asked: str | None) -> str:
    """The EVT version to decode with: the header's, else the caller's."""
    if header.version == "evt2.1":
        raise UnsupportedFormatError(
            f"{path}: EVT 2.1 RAW files are not supported (faery cannot decode them yet); "
            "convert the file to EVT 3.0 with Metavision (metavision_file_to_... tools)"
        )
    if header.version not in (None, "evt2", "evt3"):
        raise UnsupportedFormatError(
            f"{path}: unknown EVT version {header.version!r} in the RAW header; supported: "
            "EVT 2.0, EVT 3.0"
        )
    if header.version is not None and asked is not None and asked != header.version:
        raise UnsupportedFormatError(
            f"{path}: the RAW header says {header.version}, not {asked}; pass format='auto' "
            f"(or '{header.version}')"
        )
    found = header.version or asked
    if found is None:
        raise UnsupportedFormatError(
            f"{path}: the RAW header names no EVT version (no '% evt' or '% format' line); "
            "pass format='evt2' or format='evt3'"
        )
    return found


def _read(path: pathlib.Path, version: str, size: tuple[int, int], size_from_caller: bool,
          chunk_size: int) -> Iterator[np.ndarray]:
    """Yield faery's event packets, converted; its errors become eventkit errors."""
    import faery  # ~0.1 s to import; only EVT files need it

    stream = faery.events_stream_from_file(path, dimensions_fallback=size,
                                           version_fallback=version, file_type="evt")

    def failure(done: int, e: Exception) -> Exception:
        if "overflow" in str(e) and size_from_caller:
            return OutOfBoundsError(
                f"{path}: an event after the first {done} lies outside the {size[0]}x{size[1]} "
                f"sensor given by --width/--height ({e}); pass the right size{SIZE_HINT}")
        return CorruptFileError(
            f"{path}: {version.upper()} decoding failed after {done} events ({e}); the file "
            "is truncated or corrupt")

    yield from faery_events(stream, failure)

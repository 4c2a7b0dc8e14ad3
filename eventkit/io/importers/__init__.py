"""Importers: real event-camera recordings in, eventkit event chunks out.

>>> import eventkit.io.importers as imp
>>> imp.FORMATS[:3]
('aedat2', 'aedat4', 'evt2')

Use :func:`open_source` (which calls :func:`detect_format` unless told the format) and iterate
:meth:`EventSource.chunks`. Conventions of the chunks (µs, top-left origin, ON = 1) and the
choices made per format are documented in ``docs/formats.md``.
"""

from __future__ import annotations

import os
import pathlib

import h5py

from eventkit.errors import EventkitError, UnsupportedFormatError
from eventkit.io.importers import _hdf5, aedat2, aedat4, dsec, evt, npy, recording, txt, v2e
from eventkit.io.importers._base import EventSource, check_size_args

__all__ = ["FORMATS", "EventSource", "detect_format", "open_source"]

FORMATS: tuple[str, ...] = ("aedat2", "aedat4", "evt2", "evt3", "txt", "npy", "dsec", "v2e",
                            "eventkit")
"""Formats :func:`open_source` reads; ``"eventkit"`` is our own HDF5 recording."""

_HEAD_BYTES = 1 << 16
"""How much of a file content detection looks at."""

_EXTENSIONS = {".aedat": "aedat2", ".aedat2": "aedat2", ".aedat4": "aedat4", ".raw": "evt3",
               ".txt": "txt", ".npy": "npy", ".h5": "an HDF5 format", ".hdf5": "an HDF5 format"}
"""What an extension usually means; used only when the content decides nothing."""

_OPENERS = {
    "aedat2": aedat2.open_aedat2,
    "aedat4": aedat4.open_aedat4,
    "txt": txt.open_txt,
    "npy": npy.open_npy,
    "dsec": dsec.open_dsec,
    "v2e": v2e.open_v2e,
    "eventkit": recording.open_recording,
}


def detect_format(path: str | os.PathLike) -> str:
    """Tell a recording's format from its content (magic bytes, header, HDF5 layout).

    The extension is only a tie-breaker, for an empty file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    str
        One of :data:`FORMATS`.

    Raises
    ------
    UnsupportedFormatError
        The content matches no supported format (or a known but unsupported one, such as
        AEDAT 3.1 or Prophesee DAT); the message names the file and the supported formats.
    NotARecordingError
        An HDF5 file in none of the DSEC, v2e and eventkit layouts.
    CorruptFileError
        An HDF5 file h5py cannot open.
    """
    path = _existing(path)
    with open(path, "rb") as f:
        head = f.read(_HEAD_BYTES)
    found = _from_content(path, head)
    if found is not None:
        return found
    if not head and _EXTENSIONS.get(path.suffix.lower()) == "txt":
        return "txt"  # an empty .txt is an empty event list
    raise UnsupportedFormatError(_unknown_message(path, head))


def _from_content(path: pathlib.Path, head: bytes) -> str | None:
    """The format the first bytes announce, None if they announce none."""
    if head.startswith(aedat2.MAGIC):
        return "aedat2"
    if head.startswith(aedat4.MAGIC):
        return "aedat4"
    if head.startswith(b"#!AER-DAT"):
        raise UnsupportedFormatError(aedat2.version_message(path, head.split(b"\n")[0]
                                                             .decode("latin-1").strip()))
    if head.startswith(npy.MAGIC):
        return "npy"
    if head.startswith(_hdf5.MAGIC) or (head and h5py.is_hdf5(path)):
        return _hdf5_format(path)
    if head.startswith(b"%"):
        return _evt_format(path)
    if head.startswith(b"Event Stream"):
        raise UnsupportedFormatError(
            f"{path}: Event Stream (.es) files are not supported; convert with faery "
            f"(faery input file {path.name} output file out.aedat4); supported: "
            f"{', '.join(FORMATS)}"
        )
    if txt.looks_like_text(head):
        return "txt"
    return None


def _hdf5_format(path: pathlib.Path) -> str:
    """``dsec``, ``v2e`` or ``eventkit``, from the layout of an HDF5 file."""
    with _hdf5.open_file(path) as f:
        found = _hdf5.layout(f)
        if found is None:
            raise _hdf5.not_a_recording(path, f)
    return found


def _evt_format(path: pathlib.Path) -> str:
    """``evt2`` (EVT 2.0 and 2.1, told apart by the header) or ``evt3`` from a ``%`` header;
    Prophesee DAT is refused."""
    header = evt.read_header(path)
    dat = header.fields.get("Data", "").startswith("file containing") or "Version" in header.fields
    if header.version is None and (dat or path.suffix.lower() == ".dat"):
        raise UnsupportedFormatError(
            f"{path}: a Prophesee DAT file, which is not supported; convert it to RAW (EVT 3.0) "
            f"or AEDAT 4.0 (e.g. with faery); supported: {', '.join(FORMATS)}"
        )
    return evt.choose_version(path, header, None)


def _unknown_message(path: pathlib.Path, head: bytes) -> str:
    """Name the file, what it looks like and what is supported."""
    what = "it is empty" if not head else f"its first bytes are {head[:16]!r}"
    guess = _EXTENSIONS.get(path.suffix.lower())
    ext = (f"; its extension {path.suffix!r} suggests {guess}, but the content does not match"
           if guess else "")
    return (f"{path}: unknown event file format ({what}{ext}); supported formats: "
            f"{', '.join(FORMATS)}")


def _existing(path: str | os.PathLike) -> pathlib.Path:
    """``path`` as a Path, refusing a missing file or a folder with an EventkitError."""
    path = pathlib.Path(path)
    if not path.is_file():
        problem = "is a folder" if path.is_dir() else "does not exist"
        raise EventkitError(f"{path}: {problem}; give the path of a recording file")
    return path


def open_source(path: str | os.PathLike, format: str = "auto", *, width: int | None = None,
                height: int | None = None, chunk_size: int = 1_000_000) -> EventSource:
    """Open a recording for reading events in chunks.

    Parameters
    ----------
    path : str or path-like
        The recording.
    format : str
        One of :data:`FORMATS`, or ``"auto"`` to call :func:`detect_format`.
    width, height : int, optional
        Sensor size (``--width/--height``), for files that do not state it; if the file does,
        these must agree with it.
    chunk_size : int
        Largest number of events per chunk; memory use is bounded by it, not by the file.

    Returns
    -------
    EventSource

    Raises
    ------
    EventkitError
        Any problem with the file or the arguments (subclasses: UnsupportedFormatError,
        CorruptFileError, NotARecordingError, MissingSensorSizeError, SchemaVersionError,
        OutOfBoundsError); the message names the file.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from eventkit.events import make_events
    >>> tmp = pathlib.Path(tempfile.mkdtemp()) / "ev.npy"
    >>> np.save(tmp, make_events([0, 7], [1, 2], [3, 4], [1, 0]))
    >>> src = open_source(tmp, width=128, height=128)
    >>> src.format, [c["t"].tolist() for c in src.chunks()]
    ('npy', [[0, 7]])
    """
    path = _existing(path)
    check_size_args(path, width, height)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise EventkitError(f"{path}: chunk_size must be a positive integer, got {chunk_size!r}")
    if format == "auto":
        format = detect_format(path)
    if format in ("evt2", "evt3"):
        return evt.open_evt(path, version=format, width=width, height=height,
                            chunk_size=chunk_size)
    if format not in _OPENERS:
        raise UnsupportedFormatError(
            f"{path}: unknown format {format!r}; supported formats: {', '.join(FORMATS)} "
            "(or 'auto')"
        )
    return _OPENERS[format](path, width=width, height=height, chunk_size=chunk_size)

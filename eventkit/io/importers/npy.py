"""NumPy ``.npy`` event arrays, memory-mapped and never unpickled.

Two layouts: a structured array with fields ``t, x, y, p`` in any order (tonic's
``events_struct``; other fields are ignored), or a plain ``(N, 4)`` integer array with columns
``t, x, y, p``. ``t`` must be integer microseconds (tonic's convention); ``p`` may be 0/1,
-1/+1 or bool (any other value is refused). The file says nothing about the sensor size.
"""

from __future__ import annotations

import functools
import pathlib
import tokenize
from collections.abc import Iterator

import numpy as np

from eventkit.errors import CorruptFileError, UnsupportedFormatError
from eventkit.io.importers._base import EventSource, events_from_columns, resolve_size

MAGIC = b"\x93NUMPY"
"""First bytes of a ``.npy`` file."""

FIELDS = ("t", "x", "y", "p")


def load(path: pathlib.Path) -> np.ndarray:
    """Memory-map ``path`` read-only without ever running pickle.

    Raises
    ------
    UnsupportedFormatError
        The file holds Python objects (pickled data), or is an ``.npz`` archive.
    CorruptFileError
        The header or size is inconsistent.
    """
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        pickled = head[:1] == b"\x80"  # pickle protocols 2+ start with PROTO
        raise UnsupportedFormatError(
            f"{path}: not an .npy file (it does not start with the NumPy magic"
            + ("; it looks like a pickle, which eventkit never loads because unpickling can "
               "run code" if pickled else "") + ")"
        )
    try:
        # allow_pickle=False: reading a data file must never run code from it.
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except ValueError as e:
        if "pickle" in str(e) or "object" in str(e).lower():
            raise UnsupportedFormatError(
                f"{path}: this .npy holds Python objects (pickled data), which eventkit never "
                "loads because unpickling can run code; save the events as a plain structured "
                "array (fields t, x, y, p) or an (N, 4) integer array"
            ) from e
        raise CorruptFileError(f"{path}: not a readable .npy file ({e})") from e
    except (OSError, EOFError, SyntaxError, tokenize.TokenError) as e:
        # A cut or garbled header dict fails in NumPy's literal parser (TokenError).
        raise CorruptFileError(
            f"{path}: cannot read the .npy file ({type(e).__name__}: {e}); its header or data "
            "is truncated or corrupt"
        ) from e
    if not isinstance(array, np.ndarray):
        raise UnsupportedFormatError(f"{path}: an .npz archive, not an .npy array; extract it")
    return array


def layout_of(path: pathlib.Path, array: np.ndarray) -> str:
    """``"structured"`` or ``"columns"``, after checking the dtype can hold events."""
    if array.dtype.names is not None:
        missing = [f for f in FIELDS if f not in array.dtype.names]
        if missing:
            raise UnsupportedFormatError(
                f"{path}: the structured array lacks the field(s) {', '.join(missing)} (it has "
                f"{', '.join(array.dtype.names)}); eventkit needs t, x, y, p"
            )
        if array.ndim != 1:
            raise UnsupportedFormatError(
                f"{path}: the structured array has shape {array.shape}, expected (N,)"
            )
        _check_integer(path, {f: array.dtype[f] for f in FIELDS})
        return "structured"
    if array.ndim != 2 or array.shape[1] != 4:
        raise UnsupportedFormatError(
            f"{path}: an array of shape {array.shape} and dtype {array.dtype} is not an event "
            "array; expected a structured array with fields t, x, y, p or an (N, 4) integer "
            "array with columns t, x, y, p"
        )
    _check_integer(path, {"t, x, y, p": array.dtype})
    return "columns"


def _check_integer(path: pathlib.Path, dtypes: dict[str, np.dtype]) -> None:
    """Refuse float (or other non-integer) columns: seconds and µs cannot be told apart."""
    for name, dtype in dtypes.items():
        if dtype.kind not in "iub":
            raise UnsupportedFormatError(
                f"{path}: {name} has dtype {dtype}; eventkit reads integer microseconds and "
                "pixels. If t is in seconds, convert it first, e.g. "
                "t_us = np.rint(t * 1e6).astype('int64')"
            )


def open_npy(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
             chunk_size: int = 1_000_000) -> EventSource:
    """Open an ``.npy`` event array (memory-mapped; chunks are copied out of the map).

    Returns
    -------
    EventSource
        ``extra`` holds ``layout`` (``"structured"`` or ``"columns"``) and ``dtype``.
    """
    array = load(path)
    layout = layout_of(path, array)
    w, h = resolve_size(path, ".npy array", None, width, height)
    extra = {"layout": layout, "dtype": str(array.dtype)}
    read = functools.partial(_read, path, layout)
    return EventSource(path=path, format="npy", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=int(len(array)), _read=read)


def _read(path: pathlib.Path, layout: str, chunk_size: int) -> Iterator[np.ndarray]:
    """Yield events ``chunk_size`` rows at a time from a fresh memory map."""
    array = load(path)
    for start in range(0, len(array), chunk_size):
        rows = array[start:start + chunk_size]
        if layout == "structured":
            columns = [np.asarray(rows[f]) for f in FIELDS]
        else:
            columns = [np.asarray(rows[:, k]) for k in range(4)]
        t, x, y, p = columns
        if p.dtype.kind == "b":
            p = p.astype(np.int8)
        yield events_from_columns(t, x, y, p, path=path, first_index=start)

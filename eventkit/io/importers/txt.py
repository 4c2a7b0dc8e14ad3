"""The RPG / ESIM text format: one event per line, ``t x y p``, ``t`` in seconds.

An optional first line ``width height`` (the E2VID / rpg_e2vid convention) gives the sensor
size. Columns are separated by whitespace; blank lines and lines starting with ``#`` are
ignored. ``p`` is 0/1 or -1/+1 (-1 and 0 are OFF).

The file is parsed ``chunk_size`` lines at a time with pandas' C parser; only when a block
fails to parse is it walked line by line, to name the offending line.
"""

from __future__ import annotations

import decimal
import functools
import io
import itertools
import math
import pathlib
from collections.abc import Iterator

import numpy as np

from eventkit.errors import CorruptFileError, OutOfBoundsError
from eventkit.io.importers._base import MAX_COORD, EventSource, events_from_columns, resolve_size

_EXACT_LIMIT_S = 1e6
"""Below this magnitude (s), float64 seconds times 1e6 rounds to the exact microsecond."""

MAX_SECONDS = 9.2e12
"""Largest |t| (s) read: int64 µs end at 9.22e12 s (292,000 years); beyond, t is refused."""


def first_line(text: str) -> tuple[int, list[str]] | None:
    """The first line that is neither blank nor a ``#`` comment: (0-based index, tokens)."""
    for i, line in enumerate(text.splitlines()):
        tokens = line.split()
        if tokens and not tokens[0].startswith("#"):
            return i, tokens
    return None


def looks_like_text(head: bytes) -> bool:
    """Whether the start of a file reads as this text format (size line or an event line).

    Examples
    --------
    >>> looks_like_text(b"240 180\\n0.000003 1 2 1\\n"), looks_like_text(b"\\x00\\x01garbage")
    (True, False)
    """
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError:
        return False
    found = first_line(text)
    if found is None:
        return False
    tokens = found[1]
    if len(tokens) == 2:
        return all(tok.isdigit() for tok in tokens)
    return len(tokens) == 4 and _line_problem(tokens) is None


def _line_problem(tokens: list[str]) -> str | None:
    """Why ``tokens`` is not an event line ``t x y p``, or None if it is one."""
    if len(tokens) != 4:
        return f"expected 4 columns 't x y p', found {len(tokens)}"
    try:
        t = float(tokens[0])
    except ValueError:
        return f"t={tokens[0]!r} is not a number of seconds"
    if not math.isfinite(t):
        return f"t={tokens[0]!r} is not a finite number of seconds"
    if abs(t) >= MAX_SECONDS:
        return f"t={tokens[0]!r} s is beyond int64 microseconds (|t| < {MAX_SECONDS:g} s)"
    for name, tok in zip("xy", tokens[1:3], strict=True):
        try:
            v = int(tok)
        except ValueError:
            return f"{name}={tok!r} is not an integer pixel coordinate"
        if not 0 <= v <= MAX_COORD:
            return f"{name}={v} is not a pixel coordinate (0..{MAX_COORD})"
    try:
        p = float(tokens[3])
    except ValueError:
        return f"p={tokens[3]!r} is not a polarity"
    if p not in (-1.0, 0.0, 1.0):
        return f"p={tokens[3]!r} is not a polarity (0/1 or -1/+1)"
    return None


def open_txt(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
             chunk_size: int = 1_000_000) -> EventSource:
    """Open an RPG-style text file.

    Returns
    -------
    EventSource
        ``extra`` holds ``size_line`` (whether the file starts with ``width height``).

    Raises
    ------
    CorruptFileError
        The first line is neither ``width height`` nor ``t x y p``.
    MissingSensorSizeError
        No size line and no ``width``/``height``.
    """
    size_line, size = _size_line(path)
    w, h = resolve_size(path, "text file (no 'width height' first line)", size, width, height)
    extra = {"size_line": size_line is not None}
    read = functools.partial(_read, path, size_line)
    return EventSource(path=path, format="txt", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, _read=read)


def _size_line(path: pathlib.Path) -> tuple[int | None, tuple[int, int] | None]:
    """Index and value of a leading ``width height`` line, if there is one."""
    with open(path, encoding="latin-1") as f:
        for i, line in enumerate(f):
            tokens = line.split()
            if not tokens or tokens[0].startswith("#"):
                continue
            if len(tokens) == 2:
                if not all(tok.isdigit() for tok in tokens) or min(map(int, tokens)) < 1:
                    raise CorruptFileError(
                        f"{path}: line {i + 1}: {line.strip()!r} is neither a 'width height' "
                        "line of two positive integers nor an event 't x y p'"
                    )
                return i, (int(tokens[0]), int(tokens[1]))
            return None, None
    return None, None


def _read(path: pathlib.Path, size_line: int | None, chunk_size: int) -> Iterator[np.ndarray]:
    """Yield the events of ``chunk_size`` lines at a time."""
    with open(path, encoding="latin-1") as f:
        first = 0  # 0-based index of the block's first line in the file
        while True:
            lines = list(itertools.islice(f, chunk_size))
            if not lines:
                return
            if size_line is not None and first <= size_line < first + len(lines):
                lines[size_line - first] = "\n"
            yield _parse_block(lines, first, path)
            first += len(lines)


def _parse_block(lines: list[str], first: int, path: pathlib.Path) -> np.ndarray:
    """Parse consecutive lines; ``first`` is the 0-based file index of ``lines[0]``."""
    import pandas as pd  # ~0.45 s to import; only text files need it

    try:
        frame = pd.read_csv(io.StringIO("".join(lines)), sep=r"\s+", header=None,
                            names=["t", "x", "y", "p"], comment="#", engine="c",
                            dtype={"t": str, "x": np.int64, "y": np.int64, "p": np.float64})
        t_text = frame["t"].to_numpy(dtype=object)
        x, y, p = (frame[c].to_numpy() for c in "xyp")
        t = seconds_to_us(t_text)
    except pd.errors.EmptyDataError:
        return events_from_columns(*(np.empty(0, np.int64),) * 4, path=path)
    except (ValueError, TypeError, decimal.InvalidOperation, pd.errors.ParserError) as e:
        raise _bad_line(lines, first, path) from e
    bad = ~np.isin(p, (-1.0, 0.0, 1.0)) | (x < 0) | (x > MAX_COORD) | (y < 0) | (y > MAX_COORD)
    if bad.any():
        raise _bad_line(lines, first, path)
    return events_from_columns(t, x, y, p, path=path)


def seconds_to_us(t: np.ndarray) -> np.ndarray:
    """Convert decimal seconds (as text) to integer microseconds, rounding to nearest.

    Parameters
    ----------
    t : (N,) object ndarray of str

    Returns
    -------
    (N,) int64 ndarray

    Notes
    -----
    Below 1e6 s, float64 carries the value to well under 0.001 µs, so ``rint(t * 1e6)`` is
    the exact nearest microsecond; larger values (e.g. Unix-epoch seconds, where float64
    resolves only 0.2 µs) are converted exactly with :mod:`decimal`.

    Examples
    --------
    >>> seconds_to_us(np.array(["0.000003", "1.0000005", "1700000000.123457"], dtype=object))
    array([               3,          1000000, 1700000000123457])
    """
    if len(t) == 0:
        return np.empty(0, dtype=np.int64)
    seconds = t.astype(np.float64)
    if not np.isfinite(seconds).all():
        raise ValueError("timestamp is not finite")
    if np.abs(seconds).max() >= MAX_SECONDS:
        raise ValueError("timestamp beyond int64 microseconds")
    if np.abs(seconds).max() < _EXACT_LIMIT_S:
        return np.rint(seconds * 1e6).astype(np.int64)
    micro = decimal.Decimal(1_000_000)
    return np.array([int((decimal.Decimal(s) * micro).to_integral_value(decimal.ROUND_HALF_EVEN))
                     for s in t], dtype=np.int64)


def _bad_line(lines: list[str], first: int, path: pathlib.Path) -> Exception:
    """The error naming the first line of the block that is not an event ``t x y p``."""
    for i, line in enumerate(lines):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        problem = _line_problem(tokens)
        if problem is None:
            continue
        cls = OutOfBoundsError if "pixel coordinate (0.." in problem else CorruptFileError
        return cls(f"{path}: line {first + i + 1}: {problem} (line: {line.strip()[:80]!r}); "
                   "fix or delete the line")
    return CorruptFileError(
        f"{path}: lines {first + 1}-{first + len(lines)} do not parse as 't x y p' events"
    )

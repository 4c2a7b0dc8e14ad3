"""Whole chunks of Blosc-compressed columns, decompressed past HDF5's filter pipeline.

HDF5 decompresses every chunk into a buffer of its own and copies it from there into the
caller's memory through the dataspace selection; for the event columns that is about a
third of a read. :func:`read_chunk` instead reads a chunk's stored bytes
(``H5Dread_chunk``) and decompresses them with python-blosc2 straight into the caller's
buffer, which stays in the CPU cache for packing (docs/performance.md, "I/O").

Only a dataset that :func:`chunk_rows` accepts takes this path: 1-D, chunked, Blosc
(filter 32001, the one hdf5plugin registers) as its only filter, stored in the machine's
byte order; and only reads of at least ``eventkit.io.recording.BULK_EVENTS`` events.
Everything else is read by HDF5 (:func:`eventkit.io.h5in.read_into`), which is also the
reference the tests compare with.
"""

from __future__ import annotations

import functools
import threading

import h5py
import numpy as np

from eventkit.errors import CorruptFileError

BLOSC_FILTER = 32001
"""HDF5 filter id of Blosc (registered by hdf5plugin; the filter DSEC files and ours use)."""

_FILTER_SKIPPED = 1
"""Bit 0 of a chunk's filter mask: HDF5 stored it without the (optional) Blosc filter,
which happens when Blosc cannot make the chunk smaller."""


@functools.cache
def _blosc2():
    # Imported on first use: it costs about 0.2 s, which small reads never need to pay.
    import blosc2

    return blosc2


def chunk_rows(ds: h5py.Dataset) -> int | None:
    """Rows per chunk of ``ds`` when :func:`read_chunk` can read it, else None."""
    if ds.chunks is None or len(ds.shape) != 1 or not ds.dtype.isnative:
        return None
    plist = ds.id.get_create_plist()
    if plist.get_nfilters() != 1 or plist.get_filter(0)[0] != BLOSC_FILTER:
        return None
    return int(ds.chunks[0])


class LastChunk:
    """The chunk of each column read last, decompressed: consecutive reads that share a
    chunk (``iter_chunks``, whose blocks need not end on a chunk's boundary) decompress it
    once, as HDF5's chunk cache would.

    Not for concurrent use without holding :attr:`lock`: :meth:`read` refills the buffers
    it returned before.
    """

    def __init__(self, path, datasets: dict[str, h5py.Dataset], rows: int):
        self.path, self.rows, self.lock = path, rows, threading.Lock()
        self._datasets = datasets
        self._columns = [(name, np.empty(rows, dtype=ds.dtype)) for name, ds in datasets.items()]
        self._row: int | None = None

    @classmethod
    def of(cls, path, datasets: dict[str, h5py.Dataset]) -> LastChunk | None:
        """A :class:`LastChunk` for ``datasets`` when every one has the same :func:`chunk_rows`,
        else None (they are read by HDF5)."""
        rows = {chunk_rows(ds) for ds in datasets.values()}
        if len(rows) != 1 or None in rows:
            return None
        return cls(path, datasets, rows.pop())

    def read(self, row: int) -> list[tuple[str, np.ndarray]]:
        """``(name, values)`` of each column's chunk that begins at ``row`` (a multiple of
        :attr:`rows`), decompressed; valid until the next call."""
        if row != self._row:
            self._row = None  # a failed read leaves no chunk half replaced behind
            for name, values in self._columns:
                read_chunk(self.path, self._datasets[name], row, values)
            self._row = row
        return self._columns


def read_chunk(path, ds: h5py.Dataset, row: int, out: np.ndarray) -> None:
    """Decompress the chunk of ``ds`` that begins at ``row`` into ``out``.

    ``out`` is contiguous, of ``ds``'s dtype and one chunk long (:func:`chunk_rows`); a chunk
    that is missing, or whose bytes do not decompress to exactly ``out``'s size, raises
    :class:`CorruptFileError`.
    """
    try:
        mask, raw = ds.id.read_direct_chunk((row,))
    except (OSError, RuntimeError, ValueError, KeyError) as e:
        raise CorruptFileError(
            f"{path}: cannot read the chunk of {ds.name} at row {row} ({e}); the file is "
            "truncated or corrupt") from e
    if mask & _FILTER_SKIPPED:
        if len(raw) != out.nbytes:
            raise _wrong_size(path, ds, row, len(raw), out.nbytes)
        out.view(np.uint8)[:] = np.frombuffer(raw, dtype=np.uint8)
        return
    blosc2 = _blosc2()
    try:
        size = blosc2.get_cbuffer_sizes(raw)[0]
    except (RuntimeError, ValueError, TypeError) as e:
        raise _undecodable(path, ds, row, e) from e
    if size != out.nbytes:
        raise _wrong_size(path, ds, row, size, out.nbytes)
    try:
        blosc2.decompress(raw, dst=out)
    except (RuntimeError, ValueError, TypeError) as e:
        raise _undecodable(path, ds, row, e) from e


def _undecodable(path, ds: h5py.Dataset, row: int, e: Exception) -> CorruptFileError:
    return CorruptFileError(
        f"{path}: the chunk of {ds.name} at row {row} does not decompress ({e}); the file is "
        "corrupt")


def _wrong_size(path, ds: h5py.Dataset, row: int, got: int, want: int) -> CorruptFileError:
    return CorruptFileError(
        f"{path}: the chunk of {ds.name} at row {row} holds {got} bytes, not the {want} of "
        "one chunk; the file is corrupt")

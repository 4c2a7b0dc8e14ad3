"""Crash-tolerant HDF5 output: temporary name, appendable datasets, periodic flush.

Every file eventkit writes goes through :class:`H5Output` (or, for files written in one go,
:func:`written_atomically`): it is written as ``<name>.partial`` beside its final name and
renamed only by :meth:`H5Output.close`, so no half-written file ever carries the final name.
Appends are written by a flush at least every ``flush_interval_s`` seconds, so a process
that is killed loses at most that much (docs/format.md, "What a kill or a full disk leaves").

The publish protocol (``.partial``, locks, the final rename) is :mod:`eventkit.io.publish`;
compaction at close :mod:`eventkit.io.compact`; compression names :mod:`eventkit.io.compression`.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from eventkit.errors import EventkitError, os_error_text
from eventkit.io import compact
from eventkit.io.compression import DEFAULT_COMPRESSION, compression_kwargs
from eventkit.io.publish import (
    check_output_path,
    claim_partial,
    hidden_path,
    interrupt,
    partial_path,
)

MAX_BUFFER_BYTES = 8 << 20
"""Appended rows held in memory before an early flush of the whole chunks (see
:meth:`H5Output.maybe_flush`). Measured on 1M-event appends: 12 % faster than 64 MiB, as the
rows are compressed soon after they were made."""

WRITE_CACHE = {"rdcc_nbytes": 0, "rdcc_nslots": 1}
"""No chunk cache while writing: every chunk is written whole (see
:meth:`H5Output._write_chunks`), so HDF5 compresses and writes it at once, without holding
and copying it in a cache (measured: 20 % less time than HDF5 2's default of 8 MiB)."""


def _write_rows(ds: h5py.Dataset, start: int, values: np.ndarray) -> None:
    """``ds[start:start + len(values)] = values``, with less of h5py's per-call work: one
    HDF5 write of the rows as they are (HDF5 converts them to the dataset's dtype)."""
    values = np.ascontiguousarray(values)
    if values.dtype.hasobject or values.dtype.kind in "OUSV" or ds.dtype.kind in "OUSV":
        ds[start:start + len(values)] = values  # strings and compounds: h5py's own path
        return
    space = ds.id.get_space()
    space.select_hyperslab((start, *(0,) * (values.ndim - 1)), values.shape)
    ds.id.write(h5py.h5s.create_simple(values.shape), space, values)


class KeepOnSuccess:
    """A ``with`` block over a writer with ``close()`` and ``discard()``: the file is kept
    (closed under its final name) when the block ends, discarded when it raises."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.discard()


class H5Output(KeepOnSuccess):
    """An HDF5 file written under a temporary name, with appendable 1-D/N-D datasets.

    Parameters
    ----------
    path : path-like
        Final name. The file is prepared under a hidden name, shown as ``<path>.partial``
        by :meth:`publish` (or the first flush) and renamed to ``path`` by :meth:`close`.
    force : bool
        Overwrite an existing file at ``path`` (and a ``.partial`` left by a killed writer;
        never one that another process is writing).
    inputs : tuple of path-like
        Files this output is made from; an output that is one of them is refused.
    compression : str
        One of :data:`COMPRESSIONS`.
    flush_interval_s : float
        Flush to disk at least this often while appending.
    chunk_rows : int
        HDF5 chunk length of appendable datasets.
    """

    def __init__(self, path, *, force: bool = False, inputs: tuple = (),
                 compression: str = DEFAULT_COMPRESSION, flush_interval_s: float = 1.0,
                 chunk_rows: int = 1 << 16):
        self.path = check_output_path(path, force=force, inputs=inputs)
        self.tmp_path = partial_path(self.path)
        self._hidden = hidden_path(self.path)
        self._force = force
        self._lock: int | None = None  # set once the file is shown as .partial
        compression_kwargs(compression)  # an unknown name fails here, before any file exists
        self._compression = compression
        self._flush_interval = flush_interval_s
        self._chunk_rows = chunk_rows
        self._last_flush = time.monotonic()
        self._datasets: dict[str, h5py.Dataset] = {}
        self._buffers: dict[str, list[np.ndarray]] = {}
        self._buffered_bytes = 0
        # Per dataset: the row its last chunk that is not full begins at, and that chunk's
        # rows (on disk or not yet); the next write rewrites that chunk whole from them.
        self._tails: dict[str, tuple[int, np.ndarray]] = {}
        self.closed = False
        with self._guard():
            # A fresh unique name: truncates nothing. Freed space is never reused, so the
            # chunks the last flush points to stay intact while later ones are written.
            self.h5 = h5py.File(self._hidden, "w", fs_strategy="none", **WRITE_CACHE)

    @contextlib.contextmanager
    def _guard(self) -> Iterator[None]:
        """A failed write (full disk, file size limit, I/O error) discards the file and
        becomes one :class:`EventkitError`."""
        try:
            yield
        except (OSError, RuntimeError) as e:  # h5py raises either for a failed write
            self.discard()
            raise EventkitError(f"{self.path}: cannot write {self.tmp_path.name}: "
                                f"{os_error_text(e)}; free some space or choose another "
                                "output folder (nothing was kept)") from e

    @contextlib.contextmanager
    def discarded_on_error(self) -> Iterator[None]:
        """For setting the file up: any error (Ctrl-C included) discards it."""
        try:
            with self._guard():
                yield
        except BaseException:
            self.discard()
            raise

    def publish(self) -> None:
        """Show the file as ``<name>.partial`` (done by the first flush otherwise).

        What was written so far (attributes, empty datasets) is closed first, so the name
        carries a complete HDF5 file from its first instant and a process killed at any
        later point leaves it readable; it is then reopened for appending.

        Raises
        ------
        OutputBusyError
            Another process is writing the same output.
        """
        if self._lock is not None or self.closed:
            return
        with self._guard():
            self._flush_then_close(self.h5)
        try:
            self._lock = claim_partial(self._hidden, self.path, force=self._force)
        except BaseException:
            self.discard()
            raise
        with self._guard():
            # HDF5's own flock on its descriptor would clash with the one we hold.
            self.h5 = h5py.File(self.tmp_path, "r+", locking=False, **WRITE_CACHE)
            self._datasets = {name: self.h5[name] for name in self._datasets}
        self._last_flush = time.monotonic()

    def create(self, name: str, dtype, shape_tail: tuple[int, ...] = ()) -> h5py.Dataset:
        """Create an empty appendable dataset ``name`` with rows of shape ``shape_tail``."""
        rows = max(1, self._chunk_rows // max(1, int(np.prod(shape_tail))))
        with self._guard():
            ds = self.h5.create_dataset(
                name, shape=(0, *shape_tail), maxshape=(None, *shape_tail), dtype=dtype,
                chunks=(rows, *shape_tail), **compression_kwargs(self._compression, dtype),
            )
        self._datasets[name] = ds
        return ds

    def scalar(self, name: str, value) -> None:
        """Create or overwrite the scalar dataset ``name``, written to disk at once."""
        with self._guard():
            if name in self.h5:
                ds = self.h5[name]
                ds[()] = value
            else:
                ds = self.h5.create_dataset(name, data=value)
            self._flush_then_close(ds)

    def _flush_then_close(self, obj) -> None:
        """Close a file or dataset after flushing the file. An object whose own close
        fails (full disk) is left half closed, and closing it again crashes HDF5; a failed
        flush leaves everything closable (see :func:`eventkit.io.compact.close_doomed`)."""
        self.h5.flush()
        if isinstance(obj, h5py.File):
            obj.close()
        else:
            obj.id.close()

    def append(self, name: str, values: np.ndarray, *, copy: bool = True) -> None:
        """Append rows to dataset ``name`` (created on first use), at the next flush.

        ``copy=False``: ``values`` is kept as it is until then, not copied; for arrays the
        caller made for this call and never changes.
        """
        self._buffer(name, values, copy)
        self.maybe_flush()

    def _buffer(self, name: str, values: np.ndarray, copy: bool = True) -> None:
        # A copy unless the caller hands the array over: the caller may reuse its array.
        values = np.array(values) if copy else np.ascontiguousarray(values)
        self._buffers.setdefault(name, []).append(values)
        self._buffered_bytes += values.nbytes

    def append_columns(self, group: str, columns: dict[str, np.ndarray]) -> None:
        """Append one block of equal-length columns to ``group/<column>`` datasets."""
        for key, values in columns.items():
            self._buffer(f"{group}/{key}", values)
        self.maybe_flush()

    def _drain(self, whole_chunks: bool = False) -> None:
        """Write the buffered rows; ``whole_chunks``: only those that fill whole chunks, the
        rest waits in memory for the next flush."""
        names = [name for name, parts in self._buffers.items()
                 if parts or (not whole_chunks and name in self._tails)]
        for name in names:  # in the order of the first appends: events/t last
            parts = self._buffers[name]
            ds = self._datasets.get(name)
            if ds is None:
                ds = self.create(name, parts[0].dtype, parts[0].shape[1:])
            with self._guard():
                self._write_chunks(name, ds, parts, whole_chunks)
        self._buffers = {name: [] for name in self._buffers}
        self._buffered_bytes = 0

    def _write_chunks(self, name: str, ds: h5py.Dataset, parts: list[np.ndarray],
                      whole_chunks: bool = False) -> None:
        """Append ``parts`` to ``ds`` in whole chunks.

        HDF5 compresses a chunk each time it is written; one written in part is read back,
        decompressed, merged and compressed again by the next write into it. So every chunk
        is written whole, in one piece: the runs of whole chunks within a part straight from
        it, the chunks that parts share put together first. The rows of the last chunk, if
        it is not full, are kept: a flush writes that chunk as it is, an early flush
        (``whole_chunks``) not at all, and the next write starts with them, rewriting the
        chunk whole instead of reading it back.
        """
        n = ds.shape[0]
        rows = ds.chunks[0]
        start, kept = self._tails.pop(name, (n, None))
        if kept is not None and start % rows == 0 and start <= n <= start + len(kept):
            stream = [kept, *parts]
        else:  # nothing kept, or the dataset changed since: HDF5 completes the last chunk
            start, stream = n, list(parts)
        end = start + sum(len(part) for part in stream)
        if end <= n:  # nothing that is not on disk yet
            if kept is not None:
                self._tails[name] = (start, kept)
            return
        last = end // rows * rows  # where the last chunk that is not full begins
        stop = last if whole_chunks and start % rows == 0 else end  # written up to here
        if stop > n:
            ds.resize(stop, axis=0)
        shared: dict[int, list[tuple[int, np.ndarray]]] = {}  # chunk: pieces of it (row, rows)
        at = start
        for part in stream:
            lo, hi = at, min(at + len(part), stop)
            if lo < hi:
                first = -(-lo // rows) * rows  # the first chunk boundary in the part
                whole = hi // rows * rows  # and the last
                if first < whole:
                    _write_rows(ds, first, part[first - at:whole - at])
                if first > whole:  # within one chunk
                    first = whole = hi
                for a, b in ((lo, first), (whole, hi)):  # pieces of the chunks at either end
                    if a < b:
                        shared.setdefault(a // rows, []).append((a, part[a - at:b - at]))
            at += len(part)
        for pieces in shared.values():
            values = (pieces[0][1] if len(pieces) == 1
                      else np.concatenate([piece for _, piece in pieces]))
            _write_rows(ds, pieces[0][0], values)
        if last < end and start <= last:  # keep the last chunk's rows (a copy: parts go)
            tail, at = [], start
            for part in stream:
                if at + len(part) > last:
                    tail.append(part[max(last - at, 0):])
                at += len(part)
            self._tails[name] = (last, np.concatenate(tail) if len(tail) > 1 else tail[0].copy())

    def maybe_flush(self) -> None:
        """:meth:`flush` if the last one is older than the flush interval; an early flush of
        the whole chunks if the rows held in memory exceed :data:`MAX_BUFFER_BYTES`."""
        if time.monotonic() - self._last_flush >= self._flush_interval:
            self.flush()
        elif self._buffered_bytes >= MAX_BUFFER_BYTES:
            self._flush(whole_chunks=True)

    def flush(self) -> None:
        """Write every buffered row and flush the file.

        Appends are held in memory until a flush (this, or an early one: :meth:`maybe_flush`),
        so flushes are the only moments the file on disk changes: a process killed at any
        other time leaves the file as the last flush did (HDF5 alone writes metadata and
        chunks whenever its caches evict them, and a file killed between such writes could
        contradict itself).
        """
        self._flush()

    def _flush(self, whole_chunks: bool = False) -> None:
        """Flush; ``whole_chunks`` (an early flush, for memory): write only the rows that fill
        whole chunks, and leave the time of the last flush as it is, so that the rest is
        written within the flush interval as before."""
        self.publish()
        self._drain(whole_chunks)
        with self._guard():
            self.h5.flush()
        if not whole_chunks:
            self._last_flush = time.monotonic()

    def close(self) -> Path:
        """Flush, close and rename to the final name; return the final path."""
        if not self.closed:
            try:
                self.publish()
                self._drain()
                with self._guard():
                    self._flush_then_close(self.h5)
                interrupt.check()
                smaller = compact.compacted(self.tmp_path, self.path)
                if interrupt.pending and smaller is not None:
                    smaller.unlink(missing_ok=True)
                interrupt.check()
                with self._guard():
                    os.replace(smaller or self.tmp_path, self.path)
                    self.tmp_path.unlink(missing_ok=True)
            except BaseException:  # Ctrl-C or SIGTERM while closing, too
                self.discard()
                raise
            self.closed = True
            self._release()
        return self.path

    def discard(self) -> None:
        """Close and delete the file: nothing is left under any name."""
        if self.closed:
            return
        self.closed = True
        try:
            if getattr(self, "h5", None) is not None:  # None if it could not be created
                compact.close_doomed(self.h5)
        finally:
            self._hidden.unlink(missing_ok=True)
            if self._lock is not None:  # only the lock's holder may delete the .partial
                self.tmp_path.unlink(missing_ok=True)
            self._release()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

"""Crash-tolerant HDF5 output: temporary name, appendable datasets, periodic flush.

Every file eventkit writes goes through :class:`H5Output`: it is created as
``<name>.partial`` beside its final name and renamed only by :meth:`H5Output.close`, so no
half-written file ever carries the final name. Appending flushes at least every
``flush_interval_s`` seconds, so a process that is killed loses at most that much.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np

from eventkit.errors import EventkitError, OutputExistsError

PARTIAL_SUFFIX = ".partial"
"""Suffix of a file being written; it stays after a crash (SIGKILL), see docs/format.md."""

COMPRESSIONS = ("blosc-lz4", "blosc-zstd", "gzip", "none")


def compression_kwargs(name: str) -> dict[str, Any]:
    """h5py dataset keyword arguments for a compression name of :data:`COMPRESSIONS`."""
    if name == "blosc-lz4":
        return dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))
    if name == "blosc-zstd":
        return dict(hdf5plugin.Blosc(cname="zstd", clevel=3, shuffle=hdf5plugin.Blosc.SHUFFLE))
    if name == "gzip":
        return {"compression": "gzip", "compression_opts": 4, "shuffle": True}
    if name == "none":
        return {}
    raise EventkitError(f"compression {name!r} unknown; choose one of {', '.join(COMPRESSIONS)}")


def partial_path(path: Path) -> Path:
    """The temporary name a file is written under: ``<path>.partial``."""
    return path.with_name(path.name + PARTIAL_SUFFIX)


@contextlib.contextmanager
def written_atomically(path: str | os.PathLike) -> Iterator[Path]:
    """Write a file under its temporary name: yields ``<path>.partial``, renamed to ``path``
    when the block ends and deleted when it raises, so neither a half-written file nor a
    temporary one is left behind.

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp()) / "rows.json"
    >>> with written_atomically(out) as tmp:
    ...     _ = tmp.write_text("[]")
    >>> out.read_text(), partial_path(out).exists()
    ('[]', False)
    """
    path = Path(path)
    tmp = partial_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_output_path(path: str | os.PathLike, *, force: bool) -> Path:
    """Refuse an output path that exists (unless ``force``) or whose folder is not writable."""
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a directory; give a file name ending in .h5")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite it")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise EventkitError(f"{path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise EventkitError(f"{path}: folder {folder} is not writable; choose another --out")
    return path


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
        Final name. The file is written as ``<path>.partial`` until :meth:`close`.
    force : bool
        Overwrite an existing file at ``path``.
    compression : str
        One of :data:`COMPRESSIONS`.
    flush_interval_s : float
        Flush to disk at least this often while appending.
    chunk_rows : int
        HDF5 chunk length of appendable datasets.
    """

    def __init__(self, path, *, force: bool = False, compression: str = "blosc-lz4",
                 flush_interval_s: float = 1.0, chunk_rows: int = 1 << 16):
        self.path = check_output_path(path, force=force)
        self.tmp_path = partial_path(self.path)
        self._compression = compression_kwargs(compression)
        self._flush_interval = flush_interval_s
        self._chunk_rows = chunk_rows
        try:
            self.h5 = h5py.File(self.tmp_path, "w")
        except OSError as e:
            raise EventkitError(f"{self.path}: cannot create {self.tmp_path}: {e}") from e
        self._last_flush = time.monotonic()
        self._datasets: dict[str, h5py.Dataset] = {}
        self._buffers: dict[str, list[np.ndarray]] = {}
        self._buffered_rows = 0
        self.closed = False

    def create(self, name: str, dtype, shape_tail: tuple[int, ...] = ()) -> h5py.Dataset:
        """Create an empty appendable dataset ``name`` with rows of shape ``shape_tail``."""
        rows = max(1, self._chunk_rows // max(1, int(np.prod(shape_tail))))
        ds = self.h5.create_dataset(
            name, shape=(0, *shape_tail), maxshape=(None, *shape_tail), dtype=dtype,
            chunks=(rows, *shape_tail), **self._compression,
        )
        self._datasets[name] = ds
        return ds

    def append(self, name: str, values: np.ndarray) -> None:
        """Append rows to dataset ``name``, creating it on first use."""
        self._write(name, np.asarray(values))
        self.maybe_flush()

    def _write(self, name: str, values: np.ndarray) -> None:
        ds = self._datasets.get(name)
        if ds is None:
            ds = self.create(name, values.dtype, values.shape[1:])
        n = ds.shape[0]
        if len(values):
            ds.resize(n + len(values), axis=0)
            ds[n:] = values

    def append_columns(self, group: str, columns: dict[str, np.ndarray]) -> None:
        """Append one block of equal-length columns to ``group/<column>`` datasets.

        Small blocks are buffered in memory (at most ``chunk_rows`` rows, and never past the
        next flush), because one HDF5 resize per tiny block costs more than the data.
        """
        for key, values in columns.items():
            values = np.array(values)  # a copy: the caller may reuse its array
            self._buffers.setdefault(f"{group}/{key}", []).append(values)
            self._buffered_rows += len(values)
        if self._buffered_rows >= self._chunk_rows:
            self._drain()
        self.maybe_flush()

    def _drain(self) -> None:
        for name, parts in self._buffers.items():
            if parts:
                self._write(name, np.concatenate(parts))
        self._buffers = {name: [] for name in self._buffers}
        self._buffered_rows = 0

    def maybe_flush(self) -> None:
        """Write buffers and flush if the last flush is older than the flush interval."""
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval:
            self._drain()
            self.h5.flush()
            self._last_flush = now

    def close(self) -> Path:
        """Flush, close and rename to the final name; return the final path."""
        if not self.closed:
            self._drain()
            self.h5.close()
            os.replace(self.tmp_path, self.path)
            self.closed = True
        return self.path

    def discard(self) -> None:
        """Close and delete the temporary file: nothing is left under any name."""
        if not self.closed:
            try:
                self.h5.close()
            finally:
                self.tmp_path.unlink(missing_ok=True)
                self.closed = True

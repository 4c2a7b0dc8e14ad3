"""Crash-tolerant HDF5 output: temporary name, appendable datasets, periodic flush.

Every file eventkit writes goes through :class:`H5Output` (or, for files written in one go,
:func:`written_atomically`): it is written as ``<name>.partial`` beside its final name and
renamed only by :meth:`H5Output.close`, so no half-written file ever carries the final name.
Appends are written by a flush at least every ``flush_interval_s`` seconds, so a process
that is killed loses at most that much (docs/format.md, "What a kill or a full disk leaves").

Writers are exclusive (:func:`claim_partial`): a file is built under a hidden unique name,
closed, and only then linked to ``<name>.partial``, which fails if that name exists, so
what carries the ``.partial`` name is a readable HDF5 file from its first instant and a
second writer can never truncate the first one's. The writer holds ``flock`` on it while
it writes: a ``.partial`` whose lock is free was left by a process that died.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import secrets
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np

from eventkit.errors import EventkitError, OutputBusyError, OutputExistsError, os_error_text

PARTIAL_SUFFIX = ".partial"
"""Suffix of a file being written; it stays after a crash (SIGKILL), see docs/format.md."""

COMPRESSIONS = ("blosc-lz4", "blosc-zstd", "gzip", "none")

MAX_BUFFER_BYTES = 64 << 20
"""Appended rows held in memory before an early flush (see :meth:`H5Output.flush`)."""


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


def hidden_path(path: Path) -> Path:
    """A unique hidden name beside ``path``, where a file is prepared before it is shown
    (same folder, so that linking and renaming it are atomic)."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


def claim_partial(ready: Path, path: Path, *, force: bool) -> int:
    """Show the finished file ``ready`` as ``<path>.partial``, exclusively.

    Returns a descriptor holding ``flock`` on the file: close it once the file is renamed
    or deleted. A ``.partial`` that exists is another writer's while its lock is held
    (:class:`OutputBusyError`, even with ``force``); with its lock free it was left by a
    killed writer, and is replaced only with ``force``. ``ready`` is gone afterwards.
    """
    tmp = partial_path(path)
    lock = os.open(ready, os.O_RDONLY)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # before the name is visible
        for _ in range(5):
            try:
                _show(ready, tmp)
                return lock
            except FileExistsError:
                _remove_stale(tmp, force=force)
        raise OutputBusyError(f"{tmp}: other processes keep creating it; wait for them")
    except BaseException:
        os.close(lock)
        ready.unlink(missing_ok=True)
        raise


def _show(ready: Path, tmp: Path) -> None:
    """Give ``ready`` the name ``tmp`` unless ``tmp`` exists (FileExistsError)."""
    try:
        os.link(ready, tmp)  # atomic, and refuses an existing name
    except FileExistsError:
        raise
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        # A file system without hard links: claim the name, then move the file onto it.
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        os.replace(ready, tmp)
        return
    ready.unlink()


def _remove_stale(tmp: Path, *, force: bool) -> None:
    """Delete ``tmp`` if no writer holds it and ``force`` allows; else refuse."""
    try:
        fd = os.open(tmp, os.O_RDONLY)
    except FileNotFoundError:
        return  # gone meanwhile: try again
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputBusyError(
                f"{tmp}: another eventkit process is writing this output right now; wait "
                "for it to finish or choose another output name") from None
        if not force:
            raise OutputExistsError(
                f"{tmp}: left by a writer that was killed (readable up to its last flush: "
                f"eventkit info {tmp}); rename it to keep it, or pass --force to replace it")
        tmp.unlink()  # while holding its lock, so no other writer takes it meanwhile
    finally:
        os.close(fd)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)  # hard links, symbolic links, ./x and x
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


@contextlib.contextmanager
def written_atomically(path: str | os.PathLike) -> Iterator[Path]:
    """Write a file under its temporary name: yields ``<path>.partial``, renamed to ``path``
    when the block ends and deleted when it raises, so neither a half-written file nor a
    temporary one is left behind. While another process writes the same file this raises
    :class:`OutputBusyError`; a ``.partial`` left by a killed writer is replaced.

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
    ready = hidden_path(path)
    os.close(os.open(ready, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    lock = claim_partial(ready, path, force=True)  # a killed writer's leftover is replaced
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(lock)


def check_output_path(path: str | os.PathLike, *, force: bool,
                      inputs: tuple[str | os.PathLike, ...] = ()) -> Path:
    """Refuse an output path that exists (unless ``force``), whose folder is not writable,
    or that is (or whose ``.partial`` is) one of ``inputs``: writing would destroy it."""
    path = Path(path)
    for src in map(Path, inputs):
        for name in (path, partial_path(path)):
            if src.exists() and _same_file(src, name):
                raise EventkitError(f"{src}: is also the output {name}; writing would destroy "
                                    "the input, choose another output name")
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a directory; give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite it")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise EventkitError(f"{path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise EventkitError(f"{path}: folder {folder} is not writable; choose another --out")
    return path


def _close_doomed(h5: h5py.File) -> None:
    """Close a file that is about to be deleted, without writing to it.

    After a failed write (full disk) HDF5 retries the write when the file closes, fails
    again, and a second close or the one at exit crashed the process. Its content is thrown
    away anyway, so the file's descriptor is pointed at /dev/null first.
    """
    if not h5.id.valid:
        return
    null = os.open(os.devnull, os.O_RDWR)
    try:
        os.dup2(null, h5.id.get_vfd_handle())
    finally:
        os.close(null)
    with contextlib.suppress(OSError, RuntimeError):
        h5.close()


def _compacted(tmp: Path, path: Path) -> Path | None:
    """A copy of the closed file ``tmp`` without the space its flushes left unused, when
    that is a large part of it; None otherwise, or when copying fails (full disk).

    :class:`H5Output` never reuses freed space (``fs_strategy="none"``): each flush
    rewrites the last, partial chunk of a dataset elsewhere, so that the chunks the previous
    flush points to stay intact until the next flush is complete. Slow streams (robot state,
    ground truth) thereby grow a recording to several times its content (measured: 6.0 MB
    instead of 2.4 MB for 10 s); fast ones (imports) fill their chunks between flushes.
    """
    copy = hidden_path(path)
    try:
        with h5py.File(tmp, "r", locking=False) as src:
            sizes: list[int] = []
            src.visititems(lambda _, obj: sizes.append(obj.id.get_storage_size())
                           if isinstance(obj, h5py.Dataset) else None)
            if tmp.stat().st_size < 1.5 * sum(sizes) + (1 << 20):
                return None
            dst = h5py.File(copy, "w")
            try:
                for name in src.attrs:  # with their stored types
                    dst.attrs.create(name, src.attrs[name], dtype=src.attrs.get_id(name).dtype)
                for name in src:
                    src.copy(src[name], dst, name=name)  # chunks as they are, not recompressed
                dst.flush()  # fails here, not in close (see _close_doomed)
            except BaseException:
                _close_doomed(dst)
                raise
            dst.close()
        return copy
    except (OSError, RuntimeError):  # the file as it is is complete: keep it
        copy.unlink(missing_ok=True)
        return None
    except BaseException:
        copy.unlink(missing_ok=True)
        raise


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
                 compression: str = "blosc-lz4", flush_interval_s: float = 1.0,
                 chunk_rows: int = 1 << 16):
        self.path = check_output_path(path, force=force, inputs=inputs)
        self.tmp_path = partial_path(self.path)
        self._hidden = hidden_path(self.path)
        self._force = force
        self._lock: int | None = None  # set once the file is shown as .partial
        self._compression = compression_kwargs(compression)
        self._flush_interval = flush_interval_s
        self._chunk_rows = chunk_rows
        self._last_flush = time.monotonic()
        self._datasets: dict[str, h5py.Dataset] = {}
        self._buffers: dict[str, list[np.ndarray]] = {}
        self._buffered_bytes = 0
        self.closed = False
        with self._guard():
            # A fresh unique name: truncates nothing. Freed space is never reused, so the
            # chunks the last flush points to stay intact while later ones are written.
            self.h5 = h5py.File(self._hidden, "w", fs_strategy="none")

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
            self.h5 = h5py.File(self.tmp_path, "r+", locking=False)
            self._datasets = {name: self.h5[name] for name in self._datasets}
        self._last_flush = time.monotonic()

    def create(self, name: str, dtype, shape_tail: tuple[int, ...] = ()) -> h5py.Dataset:
        """Create an empty appendable dataset ``name`` with rows of shape ``shape_tail``."""
        rows = max(1, self._chunk_rows // max(1, int(np.prod(shape_tail))))
        with self._guard():
            ds = self.h5.create_dataset(
                name, shape=(0, *shape_tail), maxshape=(None, *shape_tail), dtype=dtype,
                chunks=(rows, *shape_tail), **self._compression,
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
        flush leaves everything closable (see :func:`_close_doomed`)."""
        self.h5.flush()
        if isinstance(obj, h5py.File):
            obj.close()
        else:
            obj.id.close()

    def append(self, name: str, values: np.ndarray) -> None:
        """Append rows to dataset ``name`` (created on first use), at the next flush."""
        self._buffer(name, values)
        self.maybe_flush()

    def _buffer(self, name: str, values: np.ndarray) -> None:
        values = np.array(values)  # a copy: the caller may reuse its array
        self._buffers.setdefault(name, []).append(values)
        self._buffered_bytes += values.nbytes

    def _write(self, name: str, values: np.ndarray) -> None:
        ds = self._datasets.get(name)
        if ds is None:
            ds = self.create(name, values.dtype, values.shape[1:])
        n = ds.shape[0]
        if len(values):
            with self._guard():
                ds.resize(n + len(values), axis=0)
                ds[n:] = values

    def append_columns(self, group: str, columns: dict[str, np.ndarray]) -> None:
        """Append one block of equal-length columns to ``group/<column>`` datasets."""
        for key, values in columns.items():
            self._buffer(f"{group}/{key}", values)
        self.maybe_flush()

    def _drain(self) -> None:
        for name, parts in self._buffers.items():
            if parts:
                self._write(name, parts[0] if len(parts) == 1 else np.concatenate(parts))
        self._buffers = {name: [] for name in self._buffers}
        self._buffered_bytes = 0

    def maybe_flush(self) -> None:
        """:meth:`flush` if the last one is older than the flush interval, or if the rows
        held in memory exceed :data:`MAX_BUFFER_BYTES`."""
        if (time.monotonic() - self._last_flush >= self._flush_interval
                or self._buffered_bytes >= MAX_BUFFER_BYTES):
            self.flush()

    def flush(self) -> None:
        """Write every buffered row and flush the file.

        Appends are held in memory until here, so this is the only moment the file on disk
        changes: a process killed at any other time leaves the file as the last flush did
        (HDF5 alone writes metadata and chunks whenever its caches evict them, and a file
        killed between such writes could contradict itself).
        """
        self.publish()
        self._drain()
        with self._guard():
            self.h5.flush()
        self._last_flush = time.monotonic()

    def close(self) -> Path:
        """Flush, close and rename to the final name; return the final path."""
        if not self.closed:
            try:
                self.publish()
                self._drain()
                with self._guard():
                    self._flush_then_close(self.h5)
                compact = _compacted(self.tmp_path, self.path)
                with self._guard():
                    os.replace(compact or self.tmp_path, self.path)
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
                _close_doomed(self.h5)
        finally:
            self._hidden.unlink(missing_ok=True)
            if self._lock is not None:  # only the lock's holder may delete the .partial
                self.tmp_path.unlink(missing_ok=True)
            self._release()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

"""Compaction: a closed file copied without the space its flushes left unused, and closing a
file that is about to be deleted after a failed write."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import h5py

from eventkit.io.publish import hidden_path


def close_doomed(h5: h5py.File) -> None:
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


def compacted(tmp: Path, path: Path) -> Path | None:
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
                dst.flush()  # fails here, not in close (see close_doomed)
            except BaseException:
                close_doomed(dst)
                raise
            dst.close()
        return copy
    except (OSError, RuntimeError):  # the file as it is is complete: keep it
        copy.unlink(missing_ok=True)
        return None
    except BaseException:
        copy.unlink(missing_ok=True)
        raise

"""HDF5 plumbing shared by the DSEC, v2e and eventkit importers: opening, layout, slicing.

Opening and the checks of what an HDF5 input may contain (no references outside the file,
integer 1-D event columns, storage that covers the declared length) live in
:mod:`eventkit.io.h5in`, shared with :class:`eventkit.io.recording.Recording`.
"""

from __future__ import annotations

import contextlib
import pathlib
from collections.abc import Iterator

import h5py
import hdf5plugin  # noqa: F401 - registers the Blosc filter DSEC files are compressed with
import numpy as np

from eventkit.errors import CorruptFileError, NotARecordingError
from eventkit.io import h5in

MAGIC = b"\x89HDF\r\n\x1a\n"
"""HDF5 superblock signature (at offset 0 unless the file has a user block)."""

INT64 = np.iinfo(np.int64)


@contextlib.contextmanager
def open_file(path: pathlib.Path) -> Iterator[h5py.File]:
    """``with open_file(path) as f``: ``path`` opened read-only by
    :func:`eventkit.io.h5in.open_h5` (refuses references outside the file); h5py errors in the
    block become :class:`CorruptFileError`."""
    f = h5in.open_h5(path)
    try:
        with h5in.corrupt_on_error(path):
            yield f
    finally:
        f.close()


def layout(f: h5py.File) -> str | None:
    """Which event layout an open file has: ``"eventkit"``, ``"dsec"``, ``"v2e"`` or None.

    Our own recordings carry the root attribute ``eventkit_schema``; DSEC's ``events.h5`` has
    a group ``/events`` with a dataset ``t``; v2e writes one ``(N, 4)`` dataset ``/events``
    (``/event`` in v2e versions before 2021).
    """
    if "eventkit_schema" in f.attrs:
        return "eventkit"
    events = f.get("events")
    if isinstance(events, h5py.Group) and isinstance(events.get("t"), h5py.Dataset):
        return "dsec"
    for name in ("events", "event"):
        ds = f.get(name)
        if isinstance(ds, h5py.Dataset) and ds.ndim == 2 and ds.shape[1] == 4:
            return "v2e"
    return None


def not_a_recording(path: pathlib.Path, f: h5py.File) -> NotARecordingError:
    """The error for an HDF5 file with none of the known layouts."""
    top = ", ".join(sorted(f.keys())[:10]) or "nothing"
    return NotARecordingError(
        f"{path}: this HDF5 file is not an event recording eventkit knows: it has no dataset "
        f"/events/t (DSEC and eventkit layout) and no (N, 4) dataset /events (v2e layout); "
        f"its top level holds {top}"
    )


def event_datasets(path: pathlib.Path, f: h5py.File, group: str = "events"
                   ) -> dict[str, h5py.Dataset]:
    """The four 1-D integer datasets ``/events/{t,x,y,p}`` of one common length, checked by
    :func:`eventkit.io.h5in.event_datasets`."""
    return h5in.event_datasets(path, f, group)


def scalar(path: pathlib.Path, f: h5py.File, name: str, default: int | None = None) -> int:
    """Read an integer scalar dataset such as ``/t_offset``
    (:func:`eventkit.io.h5in.int_scalar`)."""
    return h5in.int_scalar(path, f, name, default)


def read_slices(path: pathlib.Path, datasets: dict[str, h5py.Dataset], chunk_size: int
                ) -> Iterator[dict[str, np.ndarray]]:
    """Yield ``{column: values}`` for consecutive slices of at most ``chunk_size`` rows."""
    n = len(next(iter(datasets.values())))
    for start in range(0, n, chunk_size):
        yield {k: h5in.read(path, ds, np.s_[start:start + chunk_size])
               for k, ds in datasets.items()}


def absolute_times(path: pathlib.Path, t: np.ndarray, t_offset: int, first_index: int
                   ) -> np.ndarray:
    """``t + t_offset`` as int64 µs, refusing sums that overflow int64 (they would wrap)."""
    t = np.asarray(t)
    # Python-int bounds: NumPy compares them exactly, whatever t's integer dtype.
    bad = np.flatnonzero((t > int(INT64.max) - t_offset) | (t < int(INT64.min) - t_offset))
    if bad.size:
        i = int(bad[0])
        raise CorruptFileError(
            f"{path}: event {first_index + i} has t={int(t[i])} us, which plus "
            f"/t_offset={t_offset} us overflows int64 µs; the file is corrupt")
    return t.astype(np.int64) + t_offset

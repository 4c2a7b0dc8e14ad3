"""v2e's HDF5 output (``--dvs_h5``): one ``(N, 4)`` uint32 dataset ``/events``, columns t, x, y, p.

Layout from v2e's ``v2ecore/emulator.py`` (SensorsINI/v2e): ``create_dataset(name="events",
shape=(0, 4), maxshape=(None, 4), dtype="uint32")``; rows are ``[t, x, y, p]`` with ``t`` in µs
(``t * 1e6``), ``x`` the column, ``y`` the row (top-left origin), ``p`` 1 ON / 0 OFF (v2e's -1
is written as 0). v2e before 2021 named the dataset ``/event``. The sensor size is not stored,
but ``/frame`` (the input frames, ``(n, height, width)`` uint8) gives it when present.
"""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Iterator

import h5py
import numpy as np

from eventkit.errors import UnsupportedFormatError
from eventkit.io import h5in
from eventkit.io.importers import _hdf5
from eventkit.io.importers._base import EventSource, events_from_columns, resolve_size


def _dataset(path: pathlib.Path, f: h5py.File) -> h5py.Dataset:
    """The ``(N, 4)`` event dataset (``/events``, or the legacy ``/event``)."""
    for name in ("events", "event"):
        ds = f.get(name)
        if isinstance(ds, h5py.Dataset) and ds.ndim == 2 and ds.shape[1] == 4:
            if ds.dtype.kind not in "iu":
                raise UnsupportedFormatError(
                    f"{path}: /{name} has dtype {ds.dtype}; v2e writes uint32 (t in µs), and "
                    "float columns cannot be told apart from seconds"
                )
            h5in.check_allocated(path, ds)
            return ds
    raise _hdf5.not_a_recording(path, f)


def open_v2e(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
             chunk_size: int = 1_000_000) -> EventSource:
    """Open a v2e HDF5 file.

    Returns
    -------
    EventSource
        ``extra`` holds ``dataset`` (``"events"`` or ``"event"``) and ``frames`` (number of
        input frames stored, 0 if none).
    """
    with _hdf5.open_file(path) as f:
        ds = _dataset(path, f)
        name, n = ds.name.lstrip("/"), ds.shape[0]
        frame = f.get("frame")
        size = None
        frames = 0
        if isinstance(frame, h5py.Dataset) and frame.ndim == 3:
            frames, fh, fw = frame.shape
            size = (int(fw), int(fh))
    w, h = resolve_size(path, "v2e HDF5 file (no /frame dataset)", size, width, height)
    extra = {"dataset": name, "frames": int(frames)}
    read = functools.partial(_read, path, name)
    return EventSource(path=path, format="v2e", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=int(n), _read=read)


def _read(path: pathlib.Path, name: str, chunk_size: int) -> Iterator[np.ndarray]:
    """Yield rows of ``/name`` in slices of ``chunk_size``."""
    with _hdf5.open_file(path) as f:
        ds = f[name]
        for start in range(0, ds.shape[0], chunk_size):
            rows = h5in.read(path, ds, np.s_[start:start + chunk_size])
            yield events_from_columns(rows[:, 0], rows[:, 1], rows[:, 2],
                                      rows[:, 3], path=path, first_index=start)

"""DSEC's ``events.h5``: ``/events/{t,x,y,p}``, ``/ms_to_idx``, ``/t_offset``; Blosc-compressed.

``t`` is in µs relative to ``/t_offset``; events are returned with ``t + t_offset``. The file
does not store the sensor size (DSEC's event cameras, Prophesee Gen3.1, are 640x480).
"""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Iterator

import numpy as np

from eventkit.io.importers import _hdf5
from eventkit.io.importers._base import EventSource, events_from_columns, resolve_size

SIZE_HINT = " (DSEC's event cameras are 640x480: --width 640 --height 480)"


def open_dsec(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
              chunk_size: int = 1_000_000) -> EventSource:
    """Open a DSEC ``events.h5`` (or any file with that layout and no eventkit attributes).

    Returns
    -------
    EventSource
        ``extra`` holds ``t_offset`` (µs, 0 if the file has none) and ``ms_to_idx``
        (whether the index is present).
    """
    with _hdf5.open_file(path) as f:
        datasets = _hdf5.event_datasets(path, f)
        n = len(datasets["t"])
        t_offset = _hdf5.scalar(path, f, "t_offset", default=0)
        has_index = "ms_to_idx" in f
    w, h = resolve_size(path, "DSEC events file", None, width, height, hint=SIZE_HINT)
    extra = {"t_offset": t_offset, "ms_to_idx": has_index}
    read = functools.partial(read_events, path, t_offset)
    return EventSource(path=path, format="dsec", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=n, _read=read)


def read_events(path: pathlib.Path, t_offset: int, chunk_size: int) -> Iterator[np.ndarray]:
    """Yield ``/events/*`` in slices of ``chunk_size``, with ``t_offset`` added to ``t``."""
    with _hdf5.open_file(path) as f:
        datasets = _hdf5.event_datasets(path, f)
        first = 0
        for cols in _hdf5.read_slices(path, datasets, chunk_size):
            t = _hdf5.absolute_times(path, cols["t"], t_offset, first)
            yield events_from_columns(t, cols["x"], cols["y"], cols["p"], path=path,
                                      first_index=first)
            first += len(t)

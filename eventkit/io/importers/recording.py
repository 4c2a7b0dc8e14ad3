"""Our own recording (schema 1, docs/format.md): DSEC's event layout plus eventkit attributes.

A minimal reader: ``/events/*`` and ``/t_offset``, the size from the root attributes
``sensor_width``/``sensor_height``. The full recording reader (robot, ground truth, online
outputs) lives elsewhere in eventkit.
"""

from __future__ import annotations

import functools
import pathlib

from eventkit.io import h5in
from eventkit.io.importers import _hdf5
from eventkit.io.importers._base import EventSource, resolve_size
from eventkit.io.importers.dsec import read_events
from eventkit.io.schema import SCHEMA_VERSION, RecordingMeta

SCHEMA_VERSIONS = (SCHEMA_VERSION,)
"""Schema versions this importer reads (checked by :meth:`RecordingMeta.from_attrs`)."""


def open_recording(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
                   chunk_size: int = 1_000_000) -> EventSource:
    """Open an eventkit recording for its events.

    Returns
    -------
    EventSource
        ``extra`` holds ``schema``, ``t_offset``, ``source``, ``created_by`` and
        ``complete`` (``"unknown"``/False where the file has none).

    Raises
    ------
    SchemaVersionError
        ``eventkit_schema`` is not a version this eventkit reads.
    NotARecordingError
        ``sensor_width``/``sensor_height`` or an event dataset is missing.
    CorruptFileError
        An attribute or dataset breaks the rules of docs/format.md ("What an input may
        contain").
    """
    with _hdf5.open_file(path) as f:
        # The reader's own attribute rules (eventkit.io.schema), so import and read agree.
        meta = RecordingMeta.from_attrs(f.attrs, where=str(path))
        datasets = _hdf5.event_datasets(path, f)
        h5in.ms_to_idx(path, f)  # not read here, but the file must be a valid recording
        n = len(datasets["t"])
        t_offset = _hdf5.scalar(path, f, "t_offset")
    size = (meta.sensor_width, meta.sensor_height)
    w, h = resolve_size(path, "eventkit recording", size, width, height)
    extra = {"schema": meta.schema, "t_offset": t_offset, "source": meta.source,
             "created_by": meta.created_by, "complete": meta.complete}
    read = functools.partial(read_events, path, t_offset)
    return EventSource(path=path, format="eventkit", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=n, _read=read)

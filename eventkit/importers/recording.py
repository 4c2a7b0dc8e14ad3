"""Our own recording (schema 1, see DESIGN.md): DSEC's event layout plus eventkit attributes.

A minimal reader: ``/events/*`` and ``/t_offset``, the size from the root attributes
``sensor_width``/``sensor_height``. The full recording reader (robot, ground truth, online
outputs) lives elsewhere in eventkit.
"""

from __future__ import annotations

import functools
import pathlib

from eventkit.errors import NotARecordingError, SchemaVersionError
from eventkit.importers import _hdf5
from eventkit.importers._base import EventSource, resolve_size
from eventkit.importers.dsec import read_events

SCHEMA_VERSIONS = (1,)
"""Schema versions this importer reads."""


def open_recording(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
                   chunk_size: int = 1_000_000) -> EventSource:
    """Open an eventkit recording for its events.

    Returns
    -------
    EventSource
        ``extra`` holds ``schema``, ``t_offset``, and, where present, ``source``,
        ``created_by`` and ``complete``.

    Raises
    ------
    SchemaVersionError
        ``eventkit_schema`` is not a version this eventkit reads.
    NotARecordingError
        ``sensor_width``/``sensor_height`` or an event dataset is missing.
    """
    with _hdf5.open_file(path) as f:
        attrs = {k: _hdf5.attr_json(v) for k, v in f.attrs.items()}
        schema = attrs.get("eventkit_schema")
        if schema not in SCHEMA_VERSIONS:
            raise SchemaVersionError(
                f"{path}: eventkit_schema={schema!r}, but this eventkit reads schema "
                f"{', '.join(map(str, SCHEMA_VERSIONS))}; upgrade eventkit"
            )
        for key in ("sensor_width", "sensor_height"):
            if key not in attrs:
                raise NotARecordingError(
                    f"{path}: the root attribute {key} is missing; an eventkit recording must "
                    "have sensor_width and sensor_height"
                )
        datasets = _hdf5.event_datasets(path, f)
        n = len(datasets["t"])
        t_offset = _hdf5.scalar(path, f, "t_offset")
    size = (int(attrs["sensor_width"]), int(attrs["sensor_height"]))
    w, h = resolve_size(path, "eventkit recording", size, width, height)
    extra = {"schema": schema, "t_offset": t_offset}
    extra.update({k: attrs[k] for k in ("source", "created_by", "complete") if k in attrs})
    read = functools.partial(read_events, path, t_offset)
    return EventSource(path=path, format="eventkit", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=n, _read=read)

"""iniVation's AEDAT 4.0 (DV), decoded by faery.

The container holds several tracks (events, frames, IMU, triggers); the first event track is
read and the others are counted in ``extra["skipped_records"]`` from the file's data table,
without decompressing them.
"""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Iterator

import numpy as np

from eventkit.errors import CorruptFileError, UnsupportedFormatError
from eventkit.io.importers._base import EventSource, faery_events, resolve_size

MAGIC = b"#!AER-DAT4.0"
"""First bytes of an AEDAT 4.0 file."""


def open_aedat4(path: pathlib.Path, *, width: int | None = None, height: int | None = None,
                chunk_size: int = 1_000_000) -> EventSource:
    """Open an AEDAT 4.0 file; the sensor size comes from its event track.

    Returns
    -------
    EventSource
        ``extra`` holds ``camera`` (the DV ``source`` name, e.g. ``DVXplorer_DXB00010``),
        ``track_id``, ``tracks`` (``{id: type}``), ``records`` (elements per track type) and
        ``skipped_records`` (elements of the other tracks).

    Raises
    ------
    CorruptFileError
        faery cannot read the header or the data table.
    UnsupportedFormatError
        The file has no event track.
    """
    from faery.extension import aedat  # faery costs ~0.1 s to import; only AEDAT4 needs it

    try:
        with aedat.Decoder(path) as decoder:
            tracks = decoder.tracks()
            description = decoder.description()
            try:
                table = decoder.file_data_definitions()
            except Exception:  # noqa: BLE001 - an unfinished file has no table; counts unknown
                table = None
    except Exception as e:
        raise CorruptFileError(
            f"{path}: cannot read the AEDAT 4.0 header ({e}); the file is truncated or corrupt"
        ) from e
    track = next((tr for tr in tracks if tr.data_type == "events"), None)
    if track is None:
        kinds = sorted({tr.data_type for tr in tracks})
        raise UnsupportedFormatError(
            f"{path}: this AEDAT 4.0 file has no event track (only {', '.join(kinds) or 'none'}); "
            "there are no events to import"
        )
    w, h = resolve_size(path, "AEDAT 4.0 file", track.dimensions, width, height)
    records = _count(tracks, table)
    extra = {
        "camera": _camera(description, track.id),
        "track_id": track.id,
        "tracks": {str(tr.id): tr.data_type for tr in tracks},
        "records": records,
        "skipped_records": None if records is None else
        {k: v for k, v in records.items() if k != "events"},
    }
    num = None if records is None else records.get("events", 0)
    read = functools.partial(_read, path, track.id)
    return EventSource(path=path, format="aedat4", width=w, height=h, extra=extra,
                       chunk_size=chunk_size, num_events=num, _read=read)


def _count(tracks: list, table: list | None) -> dict[str, int] | None:
    """Elements per track type from the data table (event counts of the first event track)."""
    if table is None:
        return None
    first_events = next(tr.id for tr in tracks if tr.data_type == "events")
    kind = {tr.id: tr.data_type for tr in tracks}
    counts: dict[str, int] = {}
    for entry in table:
        name = kind.get(entry.track_id, "unknown")
        if name == "events" and entry.track_id != first_events:
            name = "other_events"
        counts[name] = counts.get(name, 0) + int(entry.elements_count)
    counts.setdefault("events", 0)
    return counts


def _camera(description: list, track_id: int) -> str | None:
    """The ``source`` attribute of the track's ``info`` node (the camera's name)."""
    for node in description:
        for output in node.nodes:
            if output.name != str(track_id):
                continue
            for info in output.nodes:
                if info.name == "info" and "source" in info.attributes:
                    return str(info.attributes["source"].value)
    return None


def _read(path: pathlib.Path, track_id: int, chunk_size: int) -> Iterator[np.ndarray]:
    """Yield the event packets of one track, converted; faery errors become CorruptFileError."""
    import faery

    stream = faery.events_stream_from_file(path, track_id=track_id, file_type="aedat")
    yield from faery_events(stream, lambda done, e: CorruptFileError(
        f"{path}: AEDAT 4.0 decoding failed after {done} events ({e}); the file is "
        "truncated or corrupt"))

"""Import a real event-camera recording into an eventkit recording (or export it to another
format through :mod:`eventkit.io.export`)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eventkit.events import EVENT_DTYPE
from eventkit.io.compression import DEFAULT_COMPRESSION
from eventkit.io.export import export_events, output_format
from eventkit.io.importers import EventSource, open_source
from eventkit.io.publish import check_output_path
from eventkit.io.recording import RecordingWriter


@dataclass(frozen=True)
class ConvertResult:
    """What :func:`convert` wrote."""

    path: Path
    format: str
    events: int
    width: int
    height: int


def _sorted_chunks(source: EventSource, chunk_size: int) -> Iterator[np.ndarray]:
    # Sorting needs the whole stream at once: memory is 13 bytes per event.
    parts = list(source.chunks())
    events = np.concatenate(parts) if parts else np.empty(0, EVENT_DTYPE)
    events = events[np.argsort(events["t"], kind="stable")]
    for start in range(0, len(events), chunk_size):
        yield events[start:start + chunk_size]


def convert(src: str | os.PathLike, out: str | os.PathLike, *, format: str = "auto",
            width: int | None = None, height: int | None = None, sort: bool = False,
            force: bool = False, compression: str = DEFAULT_COMPRESSION,
            chunk_size: int = 1_000_000, progress: bool | None = None,
            to: str | None = None) -> ConvertResult:
    """Convert ``src`` (any importable format) into the recording ``out``, or export it.

    Parameters
    ----------
    src : path-like
        Input recording (AEDAT 2/4, EVT 2/3, text, .npy, DSEC or v2e HDF5).
    out : path-like
        Output ``.h5``; written under a temporary name and renamed when complete.
    format : str
        ``auto`` (detected from the content) or a name of
        :data:`eventkit.io.importers.FORMATS`.
    width, height : int, optional
        Sensor size, for formats whose files do not say it.
    sort : bool
        Sort events by time (stable) instead of refusing decreasing timestamps. Holds the
        whole stream in memory.
    force : bool
        Overwrite an existing ``out``.
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).
    to : str, optional
        Output format, one of :data:`eventkit.io.export.EXPORT_FORMATS` (default: from the
        extension of ``out``, see :func:`eventkit.io.export.output_format`); all but
        ``eventkit`` are written by :func:`eventkit.io.export.export_events`.

    Raises
    ------
    EventkitError
        On any bad input, an output that is the input (or its ``.partial``), another
        process writing ``out``, or a full disk; no file is then left under ``out``.
    """
    out = check_output_path(out, force=force, inputs=(src,))
    to = output_format(out, to)
    source = open_source(src, format, width=width, height=height, chunk_size=chunk_size)
    config = {
        "convert": {"input": str(Path(src).resolve()), "format": source.format, "sort": sort,
                    "width": source.width, "height": source.height,
                    "compression": compression},
        "import": source.extra,
    }
    chunks = _sorted_chunks(source, chunk_size) if sort else source.chunks()
    if to != "eventkit":
        with tqdm(desc=f"export {Path(src).name}", unit="ev", unit_scale=True,
                  disable=None if progress is None else not progress) as bar:
            n = export_events(out, to, chunks, width=source.width, height=source.height,
                              where=str(src), progress=bar.update)
        return ConvertResult(out, source.format, n, source.width, source.height)
    writer = RecordingWriter(out, width=source.width, height=source.height,
                             source=source.format, config=config, force=force,
                             compression=compression)
    with writer, tqdm(desc=f"convert {Path(src).name}", unit="ev", unit_scale=True,
                      disable=None if progress is None else not progress) as bar:
        for chunk in chunks:
            writer.append(chunk)
            bar.update(len(chunk))
        writer.update_config({"import": source.extra})  # complete only once it is all read
    return ConvertResult(out, source.format, writer.n_events, source.width, source.height)

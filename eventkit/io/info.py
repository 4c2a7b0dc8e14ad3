"""Summaries of recordings, replay files and importable files (``eventkit info``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from eventkit.io.importers import detect_format, open_source
from eventkit.io.recording import Recording
from eventkit.io.replayfile import ReplayFile, is_replay


def _span(n: int, t_start: int | None, t_end: int | None) -> dict[str, Any]:
    duration = (t_end - t_start) / 1e6 if n else 0.0
    return {
        "events": n,
        "t_start_us": t_start,
        "t_end_us": t_end,
        "duration_s": duration,
        "rate_eps": n / duration if duration > 0 else 0.0,
    }


def recording_info(path: str | os.PathLike) -> dict[str, Any]:
    """Summary of an eventkit recording; times are absolute (``t_offset`` added)."""
    with Recording(path) as rec:
        n = len(rec)
        off = rec.t_offset
        info = {"file": str(path), "format": "eventkit", "width": rec.width,
                "height": rec.height}
        info |= _span(n, off + rec.t_start if n else None, off + rec.t_end if n else None)
        info |= {"complete": rec.complete, "schema": rec.meta.schema,
                 "source": rec.meta.source, "groups": rec.groups(),
                 "created_by": rec.meta.created_by}
        if "import" in rec.config:  # what the importer learned, e.g. skipped APS/IMU records
            info["extra"] = rec.config["import"]
    return info


def source_info(path: str | os.PathLike, *, format: str = "auto", width: int | None = None,
                height: int | None = None) -> dict[str, Any]:
    """Summary of any importable file, streamed chunk by chunk (bounded memory)."""
    src = open_source(path, format, width=width, height=height)
    n, t_start, t_end = 0, None, None
    for chunk in src.chunks():
        if len(chunk):
            t_start = int(chunk["t"][0]) if t_start is None else t_start
            t_end = int(chunk["t"][-1])
            n += len(chunk)
    info = {"file": str(path), "format": src.format, "width": src.width,
            "height": src.height}
    info |= _span(n, t_start, t_end)
    info |= {"complete": True, "schema": None, "source": src.format, "groups": [],
             "extra": src.extra}
    return info


def replay_info(path: str | os.PathLike) -> dict[str, Any]:
    """Summary of a replay file: the stage it ran to, the recording it came from, each
    group's rows, the detector and whether it is complete.

    The ``events`` and time span are the replayed stream's (its ``events`` attribute and
    the last row's time); ``groups`` maps each group to its number of rows.
    """
    with ReplayFile(path) as rf:
        attrs, config = rf.attrs, rf.config
        rows = {}
        for group in rf.groups():
            cols = rf.h5[group]
            first = next((cols[k] for k in cols if hasattr(cols[k], "shape")), None)
            rows[group] = int(first.shape[0]) if first is not None and first.ndim else 0
        t_end = max((int(rf.h5[g]["t"][-1]) for g in rows
                     if rows[g] and "t" in rf.h5[g]), default=None)
        info = {"file": str(path), "format": "eventkit replay", "width": rf.width,
                "height": rf.height, "stage": rf.stage, "input": rf.input,
                "events": int(attrs.get("events", 0)), "t_end_us": t_end,
                "complete": rf.complete, "groups": rows,
                "detector": config.get("perception", {}).get("detector", ""),
                "created_by": str(attrs.get("created_by", ""))}
        if "detector" in attrs:  # module, class, version, params (JSON)
            try:
                info["detector_provenance"] = json.loads(attrs["detector"])
            except (TypeError, ValueError):
                info["detector_provenance"] = str(attrs["detector"])
    return info


def info(path: str | os.PathLike, *, format: str = "auto", width: int | None = None,
         height: int | None = None) -> dict[str, Any]:
    """Summary of ``path``: an eventkit recording, a replay file (:func:`replay_info`), or any
    file :mod:`eventkit.io.importers` reads.

    Returns
    -------
    dict
        ``events``, ``width``, ``height``, ``t_start_us``, ``t_end_us``, ``duration_s``,
        ``rate_eps``, ``complete``, ``schema`` (None for a foreign file), ``groups``,
        ``format``, ``source``, and for foreign files ``extra`` (e.g. skipped records).
    """
    if format == "auto" and is_replay(path):
        return replay_info(path)
    fmt = detect_format(path) if format == "auto" else format
    if fmt == "eventkit":
        return recording_info(path)
    return source_info(Path(path), format=fmt, width=width, height=height)

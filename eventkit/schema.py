"""The recording file format, schema version 1, as data: names, dtypes, attributes.

This module does no I/O (h5py reading and writing live in :mod:`eventkit.recording`). It
describes the layout of DESIGN.md so that the writer, the reader and the docs agree.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eventkit.errors import NotARecordingError, SchemaVersionError

SCHEMA_VERSION = 1
"""The schema version this eventkit writes and reads."""

EVENT_FIELDS: dict[str, np.dtype] = {
    "t": np.dtype("<i8"),
    "x": np.dtype("<u2"),
    "y": np.dtype("<u2"),
    "p": np.dtype("u1"),
}
"""Datasets under ``/events``: ``t`` µs relative to ``/t_offset``, ``x``/``y`` px, ``p`` 1 ON."""

MS_TO_IDX_DTYPE = np.dtype("<u8")
"""dtype of ``/ms_to_idx``: ``ms_to_idx[k]`` is the index of the first event with t >= k ms."""

REQUIRED_DATASETS = ("events/t", "events/x", "events/y", "events/p", "ms_to_idx", "t_offset")
"""Datasets every recording has (DSEC's event layout)."""

ROBOT_FIELDS = {"t": "<i8", "joint_pos": "<f4", "joint_target": "<f4"}
GROUND_TRUTH_FIELDS = {
    "t": "<i8",
    "camera_pos": "<f8",
    "camera_quat": "<f8",
    "body_pos": "<f4",
    "pole_depth": "<f8",
    "pole_distance": "<f8",
    "pole_width_px": "<f4",
    "pole_offset_px": "<f4",
}


@dataclass(frozen=True, kw_only=True)
class RecordingMeta:
    """The root attributes of a recording.

    Examples
    --------
    >>> meta = RecordingMeta(sensor_width=128, sensor_height=128, source="sim",
    ...                      created_by="eventkit 0.1.0", complete=True, config={"seed": 1})
    >>> RecordingMeta.from_attrs(meta.to_attrs()) == meta
    True
    """

    sensor_width: int
    """Sensor width, px."""
    sensor_height: int
    """Sensor height, px."""
    source: str
    """``sim`` or the format the events were imported from (``aedat2``, ``evt2``, ...)."""
    created_by: str
    """``eventkit <version>`` that wrote the file."""
    complete: bool
    """False while writing, and forever for a recording that was interrupted."""
    fov_deg: float = 65.0
    """Horizontal field of view, degrees (DVS128 lens of the paper)."""
    config: Mapping[str, Any] = field(default_factory=dict)
    """Every parameter that produced the file, seed included."""
    schema: int = SCHEMA_VERSION
    """Schema version (``eventkit_schema`` attribute)."""

    def to_attrs(self) -> dict[str, Any]:
        """HDF5 root attributes for this metadata."""
        return {
            "eventkit_schema": self.schema,
            "sensor_width": self.sensor_width,
            "sensor_height": self.sensor_height,
            "fov_deg": self.fov_deg,
            "source": self.source,
            "created_by": self.created_by,
            "complete": self.complete,
            "config": json.dumps(self.config, sort_keys=True),
        }

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any], *, where: str = "recording") -> RecordingMeta:
        """Parse root attributes; the schema version is checked first."""
        if "eventkit_schema" not in attrs:
            raise NotARecordingError(
                f"{where}: no 'eventkit_schema' attribute, so not an eventkit recording; "
                "import it with 'eventkit convert'"
            )
        schema = int(attrs["eventkit_schema"])
        if schema != SCHEMA_VERSION:
            raise SchemaVersionError(
                f"{where}: schema version {schema}, this eventkit reads version "
                f"{SCHEMA_VERSION}; upgrade eventkit"
            )
        missing = [k for k in ("sensor_width", "sensor_height") if k not in attrs]
        if missing:
            raise NotARecordingError(f"{where}: missing root attribute {missing[0]!r}")
        config = attrs.get("config", "{}")
        return cls(
            schema=schema,
            sensor_width=int(attrs["sensor_width"]),
            sensor_height=int(attrs["sensor_height"]),
            fov_deg=float(attrs.get("fov_deg", 65.0)),
            source=str(attrs.get("source", "unknown")),
            created_by=str(attrs.get("created_by", "unknown")),
            complete=bool(attrs.get("complete", False)),
            config=json.loads(config) if isinstance(config, str) else dict(config),
        )


def ms_to_idx_entries(t: np.ndarray, first_ms: int, last_ms: int, base: int) -> np.ndarray:
    """``ms_to_idx`` entries ``first_ms..last_ms`` for a sorted chunk ``t`` starting at ``base``.

    Valid when every event before the chunk has ``t < first_ms * 1000``.

    Examples
    --------
    >>> ms_to_idx_entries(np.array([0, 999, 1000, 3500]), 0, 3, 0).tolist()
    [0, 2, 3, 3]
    """
    if last_ms < first_ms:
        return np.empty(0, dtype=MS_TO_IDX_DTYPE)
    edges = np.arange(first_ms, last_ms + 1, dtype=np.int64) * 1000
    return (base + np.searchsorted(t, edges, side="left")).astype(MS_TO_IDX_DTYPE)

"""The recording and replay file formats, schema version 1, as data: names, dtypes, attributes.

This module does no I/O (h5py reading and writing live in :mod:`eventkit.io.recording` and
:mod:`eventkit.io.replayfile`). It describes the layout of docs/format.md so that the
writers, the readers and the docs agree: every group and top-level dataset name of both
files is spelled here once, and everything that opens one of them (recorder, replay,
metrics, figures, rerun logging) names groups through these constants. A group renamed here
is renamed everywhere; ``tests/test_schema_names.py`` counts the names spelled elsewhere.

Examples
--------
>>> h5path(GROUND_TRUTH, "camera_pos"), online(POLE), rooted(online(CONTROL))
('ground_truth/camera_pos', 'online/pole', '/online/control')
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eventkit.errors import CorruptFileError, NotARecordingError, SchemaVersionError

SCHEMA_VERSION = 1
"""The schema version this eventkit writes and reads."""

# --- the recording's groups and top-level datasets --------------------------------------------

EVENTS = "events"
"""Group of the event columns (:data:`EVENT_FIELDS`): DSEC's layout, so DSEC's tools read it."""
MS_TO_IDX = "ms_to_idx"
"""Dataset: the index of the first event of every millisecond (:data:`MS_TO_IDX_DTYPE`)."""
T_OFFSET = "t_offset"
"""Scalar dataset: µs added to ``/events/t`` for the source's absolute time."""
ROBOT = "robot"
"""Group of what the robot measured and commanded every control tick (:data:`ROBOT_FIELDS`,
``head_angle``, ``command``); simulated recordings only."""
GROUND_TRUTH = "ground_truth"
"""Group of the simulator's truth every 10 ms (:data:`GROUND_TRUTH_FIELDS`)."""
ONLINE = "online"
"""Group of what the closed loop's perception computed while recording, one subgroup per
stage (:func:`online`), so a replay can be compared with what the robot acted on."""
SCENE = "scene"
"""Group without datasets: its attributes hold the simulated scene (:data:`SCENE_ATTR`,
``name``)."""
SCENE_ATTR = "scene"
"""Attribute of :data:`SCENE`: the scene as JSON (:meth:`eventkit.scene.model.Scene.to_json`)."""

# --- the replay file's groups (and the recording's online/<stage>) ------------------------------

SNN = "snn"
"""Spikes of the Hough network: ``t``, ``theta``, ``rho``, ``polarity``."""
FRAMEHOUGH = "framehough"
"""Lines of the frame-based (OpenCV) detector, one row per line as :data:`SNN`'s rows."""
POLE = "pole"
"""Pole detections, one row per slot with a pole."""
DEPTH = "depth"
"""Depth estimates (paper's and robust)."""
HEADMOTION = "headmotion"
"""The head's lateral swing: in a replay, the analysis of the ground truth (attributes and
series); in a recording (``online/headmotion``), the calibration crawl the controller used."""
CONTROL = "control"
"""Steering decisions."""
LINES = "lines"
"""Reserved for a group of detected lines whatever the detector (not written yet)."""

REPLAY_GROUPS = (SNN, FRAMEHOUGH, POLE, DEPTH, HEADMOTION, CONTROL)
"""The groups a replay file may hold, in the order of the chain."""


def h5path(*parts: str) -> str:
    """A group or dataset path relative to the file's root, as h5py takes it: ``a/b/c``.

    One spelling of the separator, so that paths are built from the names above, never
    typed.
    """
    return "/".join(parts)


def online(stage: str) -> str:
    """The recording's group of the rows ``stage`` computed online: ``online/<stage>``."""
    return h5path(ONLINE, stage)


def rooted(path: str) -> str:
    """``/<path>``: a path as docs/format.md, messages and figure metadata show it."""
    return "/" + path


EVENT_FIELDS: dict[str, np.dtype] = {
    "t": np.dtype("<i8"),
    "x": np.dtype("<u2"),
    "y": np.dtype("<u2"),
    "p": np.dtype("u1"),
}
"""Datasets under ``/events``: ``t`` µs relative to ``/t_offset``, ``x``/``y`` px, ``p`` 1 ON."""

MS_TO_IDX_DTYPE = np.dtype("<u8")
"""dtype of ``/ms_to_idx``: ``ms_to_idx[k]`` is the index of the first event with t >= k ms."""

REQUIRED_DATASETS = (*(h5path(EVENTS, name) for name in EVENT_FIELDS), MS_TO_IDX, T_OFFSET)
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
        """Parse root attributes strictly; the schema version is checked first.

        Raises
        ------
        NotARecordingError
            ``eventkit_schema``, ``sensor_width`` or ``sensor_height`` is missing.
        SchemaVersionError
            ``eventkit_schema`` is an integer other than :data:`SCHEMA_VERSION`.
        CorruptFileError
            An attribute has the wrong type (a string, an array, ``complete='False'``), is out
            of range, or ``config`` is not a JSON object.
        """
        if "eventkit_schema" not in attrs:
            raise NotARecordingError(
                f"{where}: no 'eventkit_schema' attribute, so not an eventkit recording; "
                "import it with 'eventkit convert'"
            )
        schema = attr_int(attrs, "eventkit_schema", where)
        if schema != SCHEMA_VERSION:
            raise SchemaVersionError(
                f"{where}: eventkit_schema={schema}, but this eventkit reads schema version "
                f"{SCHEMA_VERSION}; upgrade eventkit"
            )
        missing = [k for k in ("sensor_width", "sensor_height") if k not in attrs]
        if missing:
            raise NotARecordingError(f"{where}: missing root attribute {missing[0]!r}")
        return cls(
            schema=schema,
            sensor_width=attr_int(attrs, "sensor_width", where, bounds=(1, MAX_SENSOR_SIZE)),
            sensor_height=attr_int(attrs, "sensor_height", where, bounds=(1, MAX_SENSOR_SIZE)),
            fov_deg=attr_float(attrs, "fov_deg", where, default=65.0, bounds=(0.0, 180.0)),
            source=attr_str(attrs, "source", where, default="unknown"),
            created_by=attr_str(attrs, "created_by", where, default="unknown"),
            complete=attr_bool(attrs, "complete", where, default=False),
            config=attr_config(attrs, where),
        )


MAX_SENSOR_SIZE = 65535
"""Largest sensor width or height a reader accepts (faery's and AEDAT 4's sizes are 16-bit)."""

_NO_DEFAULT = object()


def _scalar(attrs: Mapping[str, Any], key: str, where: str, default: Any) -> Any:
    """``attrs[key]`` unwrapped from NumPy, refusing arrays; ``default`` when absent."""
    if key not in attrs:
        if default is _NO_DEFAULT:
            raise NotARecordingError(f"{where}: missing root attribute {key!r}")
        return default
    value = attrs[key]
    if isinstance(value, np.ndarray):
        raise CorruptFileError(
            f"{where}: root attribute {key} is an array of shape {value.shape}; it must be a "
            "single value")
    return value.item() if isinstance(value, np.generic) else value


def _bad(where: str, key: str, value: Any, want: str) -> CorruptFileError:
    return CorruptFileError(f"{where}: root attribute {key}={value!r:.80} is not {want}; "
                            "the file is corrupt or was not written by eventkit")


def attr_int(attrs: Mapping[str, Any], key: str, where: str, *, default: Any = _NO_DEFAULT,
             bounds: tuple[int, int] | None = None) -> int:
    """An integer attribute (not a bool, string or float), optionally within ``bounds``."""
    value = _scalar(attrs, key, where, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(where, key, value, "an integer")
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise _bad(where, key, value, f"between {bounds[0]} and {bounds[1]}")
    return value


def attr_float(attrs: Mapping[str, Any], key: str, where: str, *, default: Any = _NO_DEFAULT,
               bounds: tuple[float, float] | None = None) -> float:
    """A finite number attribute, optionally strictly within ``bounds``."""
    value = _scalar(attrs, key, where, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise _bad(where, key, value, "a finite number")
    if bounds is not None and not bounds[0] < value < bounds[1]:
        raise _bad(where, key, value, f"strictly between {bounds[0]:g} and {bounds[1]:g}")
    return float(value)


def attr_str(attrs: Mapping[str, Any], key: str, where: str, *,
             default: Any = _NO_DEFAULT) -> str:
    """A text attribute (HDF5 variable- or fixed-length string, UTF-8)."""
    value = _scalar(attrs, key, where, default)
    if isinstance(value, bytes):
        try:
            value = value.decode("utf-8")
        except UnicodeDecodeError:
            raise _bad(where, key, value, "UTF-8 text") from None
    if not isinstance(value, str):
        raise _bad(where, key, value, "a string")
    return value


def attr_bool(attrs: Mapping[str, Any], key: str, where: str, *,
              default: Any = _NO_DEFAULT) -> bool:
    """A boolean attribute: only HDF5's bool type (the string ``'False'`` would be truthy)."""
    value = _scalar(attrs, key, where, default)
    if not isinstance(value, bool):
        raise _bad(where, key, value, "a boolean (h5py bool)")
    return value


def attr_config(attrs: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The ``config`` attribute: a JSON object (``{}`` when absent)."""
    if isinstance(attrs.get("config"), Mapping):  # a mapping given in Python, not from HDF5
        return dict(attrs["config"])
    text = attr_str(attrs, "config", where, default="{}")
    try:
        config = json.loads(text)
    except ValueError as e:
        raise _bad(where, "config", text, f"valid JSON ({e})") from None
    if not isinstance(config, dict):
        raise _bad(where, "config", text, "a JSON object")
    return config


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

"""Reading for :mod:`pipelines.rrd`: a replay's tables, the recording's world, events by slot.

Plain arrays only (no rerun): :func:`read_replay` (the replay's small groups and its
configuration, through :class:`eventkit.io.replayfile.ReplayFile`), :func:`read_world` (ground
truth, scene and online decisions of a recording), :func:`iter_slots` (a recording's or any
importable file's events, slot by slot) and :class:`SpikeStream` (a replay's spikes, slot by
slot, one HDF5 block in memory).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import hdf5plugin  # noqa: F401  (registers the Blosc filter for reading)
import numpy as np

from eventkit.config import from_jsonable
from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE
from eventkit.io.importers import detect_format
from eventkit.io.recording import Recording, is_recording
from eventkit.io.replayfile import ReplayFile
from eventkit.io.schema import (
    CONTROL,
    DEPTH,
    FRAMEHOUGH,
    GROUND_TRUTH,
    LINES,
    POLE,
    SCENE,
    SCENE_ATTR,
    SNN,
    h5path,
    online,
)
from eventkit.perception.snn import SNNConfig


@dataclass(frozen=True)
class ReplayTables:
    """What :func:`read_replay` reads from a ``.replay.h5``: small groups whole, config.

    Attributes
    ----------
    width, height : int
        Sensor size, px.
    line_group : str or None
        ``snn`` or ``framehough`` (the detector's spikes, streamed by :class:`SpikeStream`),
        None when the replay has neither.
    pole, depth, control : structured ndarray or None
        The rows of ``/pole``, ``/depth``, ``/control``; None where the group is missing.
    lines : structured ndarray or None
        The rows of ``/lines`` (``--stage lines`` or ``all``), None where missing.
    pole_row : float
        Reference row of the pole's column ``l``, px (``pole.row`` of the replay's config).
    slot_ms : float
        The pole detector's time slot, ms.
    snn : SNNConfig
        The network's configuration the replay ran with.
    """

    path: Path
    width: int
    height: int
    line_group: str | None
    pole: np.ndarray | None
    depth: np.ndarray | None
    control: np.ndarray | None
    pole_row: float
    slot_ms: float
    snn: SNNConfig
    lines: np.ndarray | None = None


@dataclass(frozen=True)
class WorldTables:
    """What :func:`read_world` reads from the recording besides the events.

    Every field is None for a file without it (an imported real recording has none).
    ``truth`` holds ``/ground_truth`` (``t``, ``camera_pos`` [N,3], ``body_pos`` [N,16,3],
    ``pole_width_px``, ``pole_offset_px``, ``pole_depth``); ``scene`` the ``/scene`` JSON;
    ``online_control`` the columns ``t``, ``command`` of ``/online/control``.
    """

    truth: dict[str, np.ndarray] | None = None
    scene: dict | None = None
    online_control: dict[str, np.ndarray] | None = None


def read_replay(replay_path: str | os.PathLike) -> ReplayTables:
    """Read a replay's small groups and configuration (``/snn`` is streamed, not read here).

    Raises
    ------
    EventkitError
        The file is missing, not HDF5, or not a replay (no ``sensor_width`` attribute).
    """
    path = Path(replay_path)
    with ReplayFile(path) as replay:
        width, height = replay.width, replay.height
        stored = replay.config
        pole_cfg = stored.get("pole", {}) if isinstance(stored.get("pole"), dict) else {}
        line_group = next((g for g in (SNN, FRAMEHOUGH) if h5path(g, "t") in replay), None)
        return ReplayTables(
            path=path, width=width, height=height, line_group=line_group,
            pole=replay.rows(POLE), depth=replay.rows(DEPTH), control=replay.rows(CONTROL),
            lines=replay.rows(LINES),
            # pole.row null (or absent): the sensor's middle row, as PoleConfig.row_px
            pole_row=float(height / 2 if pole_cfg.get("row") is None else pole_cfg["row"]),
            slot_ms=float(pole_cfg.get("slot_ms", 50.0)),
            snn=from_jsonable({"snn": SNNConfig()}, stored)["snn"],
        )


_TRUTH_FIELDS = ("t", "camera_pos", "body_pos", "pole_width_px", "pole_offset_px",
                 "pole_depth")


def read_world(recording_path: str | os.PathLike) -> WorldTables:
    """Ground truth, scene and online decisions of an eventkit recording (plain arrays).

    A file that is not an eventkit recording (an importable format), or a recording without
    these groups, gives None fields.
    """
    if not is_recording(recording_path):
        return WorldTables()
    with Recording(recording_path) as rec:
        h5 = rec.h5
        truth = None
        if h5path(GROUND_TRUTH, "t") in h5:
            g = h5[GROUND_TRUTH]
            truth = {k: g[k][()] for k in _TRUTH_FIELDS if k in g}
        scene = None
        if SCENE in h5 and SCENE_ATTR in h5[SCENE].attrs:
            try:
                scene = json.loads(h5[SCENE].attrs[SCENE_ATTR])
            except (TypeError, ValueError):
                scene = None
        decided = None
        columns = {k: h5path(online(CONTROL), k) for k in ("t", "command")}
        if all(name in h5 for name in columns.values()):
            decided = {k: h5[name][()] for k, name in columns.items()}
        return WorldTables(truth=truth, scene=scene, online_control=decided)


def iter_slots(recording_path: str | os.PathLike, slot_us: int, *,
               max_slots: int | None = None, width: int | None = None,
               height: int | None = None) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield ``(t0, t1, events)`` for consecutive slots ``[t0, t1)`` from time 0 (µs).

    An eventkit recording is read through :meth:`Recording.iter_time_windows`, up to its last
    event; any other importable file through its importer (:class:`pipelines.replay.
    EventInput`), re-cut into slots, with times relative to its first event as ``eventkit
    convert`` stores them. Memory holds one slot (or one importer chunk). ``width``,
    ``height``: the sensor size the caller expects (an :class:`EventkitError` if the file's
    differs).
    """
    from pipelines.replay import EventInput  # replay imports tqdm etc.; keep this module light

    if slot_us < 1:
        raise EventkitError(f"slot of {slot_us} us: must be at least 1 us")

    def check(w: int, h: int) -> None:
        if (width is not None and w != width) or (height is not None and h != height):
            raise EventkitError(
                f"{recording_path}: sensor {w}x{h} px, but the replay is of a "
                f"{width}x{height} sensor; give the recording the replay was made from")

    if detect_format(recording_path) == "eventkit":
        with Recording(recording_path) as rec:
            check(rec.width, rec.height)
            t_stop = (rec.t_end or 0) + 1
            if max_slots is not None:
                t_stop = min(t_stop, max_slots * slot_us)
            for t0, events in rec.iter_time_windows(slot_us, t1=t_stop):
                yield t0, t0 + slot_us, events
        return
    source = EventInput(recording_path, width=width, height=height)
    try:
        check(source.width, source.height)
        yield from _reslot(source.windows(slot_us), slot_us, max_slots)
    finally:
        source.close()


def _reslot(chunks, slot_us: int, max_slots: int | None):
    """Cut ``(events, complete_until)`` chunks into regular slots."""
    pending: list[np.ndarray] = []
    k = 0
    for events, until in chunks:
        pending.append(events)
        buf = np.concatenate(pending) if len(pending) > 1 else pending[0]
        while (k + 1) * slot_us <= until:
            t1 = (k + 1) * slot_us
            cut = int(np.searchsorted(buf["t"], t1, side="left"))
            yield k * slot_us, t1, buf[:cut]
            buf, k = buf[cut:], k + 1
            if max_slots is not None and k >= max_slots:
                return
        pending = [buf]
    buf = np.concatenate(pending) if pending else np.empty(0, EVENT_DTYPE)
    while len(buf) and (max_slots is None or k < max_slots):
        t1 = (k + 1) * slot_us
        cut = int(np.searchsorted(buf["t"], t1, side="left"))
        yield k * slot_us, t1, buf[:cut]
        buf, k = buf[cut:], k + 1


class SpikeStream:
    """Read a replay's ``/snn`` (or ``/framehough``) rows slot by slot, in order.

    Memory holds one HDF5 block (``block`` rows) plus the rows of one slot.
    """

    def __init__(self, replay_path: str | os.PathLike, group: str, *, block: int = 1 << 16):
        self._file = ReplayFile(replay_path)
        try:
            self._ds = self._file.column_datasets(group, ("t", "theta", "rho", "polarity"))
        except BaseException:
            self._file.close()
            raise
        self._n = min(ds.shape[0] for ds in self._ds.values())
        self._dtype = [(k, ds.dtype) for k, ds in self._ds.items()]
        self._pos = 0
        self._block = block
        self._buf = np.empty(0, self._dtype)

    def until(self, t_end: int) -> np.ndarray:
        """The next rows with ``t < t_end`` (µs)."""
        while self._pos < self._n and (not len(self._buf) or self._buf["t"][-1] < t_end):
            stop = min(self._pos + self._block, self._n)
            more = np.empty(stop - self._pos, self._dtype)
            for k, ds in self._ds.items():
                more[k] = self._file.read_slice(ds, self._pos, stop)
            self._buf = np.concatenate([self._buf, more])
            self._pos = stop
        cut = int(np.searchsorted(self._buf["t"], t_end, side="left"))
        out, self._buf = self._buf[:cut], self._buf[cut:]
        return out

    def close(self) -> None:
        self._file.close()

"""Reading and writing eventkit recordings (schema 1, see :mod:`eventkit.io.schema`).

The event part follows DSEC's layout (``/events/{t,x,y,p}``, ``/ms_to_idx``,
``/t_offset``), so DSEC's ``EventSlicer`` reads our files.

Examples
--------
>>> import tempfile, pathlib
>>> from eventkit.events import make_events
>>> path = pathlib.Path(tempfile.mkdtemp()) / "rec.h5"
>>> with RecordingWriter(path, width=128, height=128, source="doc", t_offset=0) as w:
...     w.append(make_events([10, 1500, 2500], [1, 2, 3], [4, 5, 6], [1, 0, 1]))
>>> with Recording(path) as rec:
...     len(rec), rec.time_window(1000, 3000)["t"].tolist()
(3, [1500, 2500])
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter for reading)
import numpy as np

from eventkit._version import __version__
from eventkit.errors import CorruptFileError, EventkitError, NotARecordingError
from eventkit.events import EVENT_DTYPE, check_bounds, check_monotonic
from eventkit.io import h5chunks, h5in
from eventkit.io.compression import DEFAULT_COMPRESSION
from eventkit.io.h5out import H5Output, KeepOnSuccess
from eventkit.io.schema import (
    EVENT_FIELDS,
    EVENTS,
    MS_TO_IDX,
    MS_TO_IDX_DTYPE,
    REQUIRED_DATASETS,
    T_OFFSET,
    RecordingMeta,
    h5path,
    ms_to_idx_entries,
)

_INT64 = (int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max))

READ_BLOCK = 1 << 20
"""Most rows of a column read from the file at once by HDF5 in :meth:`Recording.events`
(one HDF5 read per column into a buffer, then packed into the events: memory beyond the
result is bounded by this many events)."""

BULK_EVENTS = 1 << 19
"""Reads and appends of at least this many events take the bulk path. A read
(:meth:`Recording.events`) decompresses the whole Blosc chunks past HDF5
(:mod:`eventkit.io.h5chunks`; python-blosc2 is imported by the first such read, about 0.2 s);
with :data:`COMPILED_IO`, reads pack and appends (:meth:`RecordingWriter.append`) take the
events apart and check them with compiled kernels (:mod:`eventkit.io._pack_kernel`). Smaller
reads and appends, such as a replay's or a recorder's, stay on HDF5 and NumPy. Every path
gives the same result (docs/performance.md, "I/O")."""

COMPILED_IO: bool | None = None
"""Whether bulk reads and appends use the compiled kernels. ``None`` (the default): where
numba is already imported in the process (the spiking network, the recorder and the replay
import it), since importing it and loading a first kernel costs about 0.5 s, more than a
conversion of a hundred million events saves (1-3 ms per million); ``True`` or ``False``
to choose."""

UNPACK_ROWS = 1 << 14
"""Events taken apart into columns at a time by :meth:`RecordingWriter.append` (the block
being read stays in the CPU cache while its four fields are copied out)."""

PACK_ROWS = 1 << 14
"""Events packed at a time from the column buffers into the structured array: the part of
the output being written stays in the CPU cache while its four fields are filled."""


class RecordingWriter(KeepOnSuccess):
    """Stream events (and other groups) into a recording file.

    Parameters
    ----------
    path : path-like
        Final file name; written as ``<path>.partial`` and renamed by :meth:`close`.
    width, height : int
        Sensor size, px; every appended event is checked against it.
    source : str
        ``sim`` or the format imported from.
    config : mapping, optional
        Every parameter that produced the file (stored as JSON in the ``config`` attribute).
    t_offset : int, optional
        µs subtracted from every timestamp. Default: the first event's timestamp.
    fov_deg : float
        Horizontal field of view, degrees.
    force : bool
        Overwrite an existing file.
    compression : str
        See :data:`eventkit.io.compression.COMPRESSIONS`; Blosc (BloscLZ) by default, which DSEC's
        tools read as they read their own Blosc files.
    flush_interval_s : float
        The file is flushed at least this often while appending.

    Notes
    -----
    ``ms_to_idx`` is extended with every append, so a file that was flushed but never closed
    is still sliceable by time up to its last flush. :meth:`close` adds the final entry
    (``len(events)`` for the millisecond after the last event) and sets ``complete=True``.
    """

    def __init__(self, path, *, width: int, height: int, source: str,
                 config: Mapping[str, Any] | None = None, t_offset: int | None = None,
                 fov_deg: float = 65.0, force: bool = False, compression: str = DEFAULT_COMPRESSION,
                 flush_interval_s: float = 1.0):
        self.meta = RecordingMeta(
            sensor_width=int(width), sensor_height=int(height), source=source,
            created_by=f"eventkit {__version__}", complete=False, fov_deg=fov_deg,
            config=dict(config or {}),
        )
        self.out = H5Output(path, force=force, compression=compression,
                            flush_interval_s=flush_interval_s)
        self.path = self.out.path
        self.t_offset = t_offset
        self.n_events = 0
        self._next_ms = 0
        self._last_t: int | None = None
        with self.out.discarded_on_error():
            self.out.h5.attrs.update(self.meta.to_attrs())
            for name, dtype in EVENT_FIELDS.items():
                self.out.create(h5path(EVENTS, name), dtype)
            self.out.create(MS_TO_IDX, MS_TO_IDX_DTYPE)
            # Present from the start, so the .partial is a readable recording before the
            # first event; an unknown offset is set by the first event.
            self.out.scalar(T_OFFSET, np.int64(t_offset or 0))
            self.out.publish()

    def _write_t_offset(self, t_offset: int) -> None:
        self.t_offset = int(t_offset)
        self.out.scalar(T_OFFSET, np.int64(self.t_offset))

    def append(self, events: np.ndarray) -> None:
        """Append a chunk of events (absolute µs; ``t_offset`` is subtracted here).

        Raises
        ------
        NonMonotonicTimestampsError
            If a timestamp is smaller than its predecessor (in this or an earlier chunk).
        OutOfBoundsError
            If an event lies outside the sensor.
        """
        if len(events) == 0:
            return
        where = str(self.path)
        t_in = events["t"]
        if self._last_t is not None and t_in[0] < self._last_t:
            check_monotonic(t_in, previous=self._last_t, offset=self.n_events, where=where)
        # Taken apart into contiguous columns (t relative to the offset, the first event's if
        # not yet known), which go to the file without another copy; the checks run on them,
        # the full ones, for their messages, only for a chunk that fails.
        t_offset = int(t_in[0]) if self.t_offset is None else self.t_offset
        t, columns, decreases, x_max, y_max = _columns(events, t_offset)
        if decreases:
            check_monotonic(t_in, previous=self._last_t, offset=self.n_events, where=where)
        if x_max >= self.meta.sensor_width or y_max >= self.meta.sensor_height:
            check_bounds(events, self.meta.sensor_width, self.meta.sensor_height,
                         offset=self.n_events, where=where)
        if self.t_offset is None:
            self._write_t_offset(t_offset)
        if t[0] < 0:
            raise EventkitError(
                f"{where}: event index {self.n_events} at {int(events['t'][0])} us lies before "
                f"t_offset {self.t_offset} us"
            )
        last_ms = int(t[-1]) // 1000
        self.out.append(MS_TO_IDX, ms_to_idx_entries(t, self._next_ms, last_ms, self.n_events),
                        copy=False)
        self._next_ms = last_ms + 1
        for name, values in columns.items():
            self.out.append(h5path(EVENTS, name), values, copy=False)
        # t last, so that a reader never sees t ahead of x/y/p
        self.out.append(h5path(EVENTS, "t"), t, copy=False)
        self.n_events += len(events)
        self._last_t = int(events["t"][-1])

    def append_group(self, group: str, **columns: np.ndarray) -> None:
        """Append rows to datasets of another group (``robot``, ``ground_truth``, ...)."""
        self.out.append_columns(group, columns)

    def update_config(self, sections: Mapping[str, Any]) -> None:
        """Replace sections of the stored ``config`` with what is known only at the end of
        the stream (an importer's counts of the words it skipped, say)."""
        self.meta = dataclasses.replace(self.meta, config={**self.meta.config, **sections})
        self.out.h5.attrs.update(self.meta.to_attrs())

    def set_attrs(self, group: str, **attrs: Any) -> None:
        """Set attributes on a group (created if needed); ``/`` is the root."""
        self.out.h5.require_group(group).attrs.update(attrs)

    def close(self, *, complete: bool = True) -> Path:
        """Finish the file and move it to its final name.

        ``complete=False`` keeps a stream that was interrupted (Ctrl-C) readable under the
        final name with ``complete=False``.
        """
        if self.t_offset is None:
            self._write_t_offset(0)
        self.out.append(MS_TO_IDX, np.array([self.n_events], dtype=MS_TO_IDX_DTYPE))
        self.out.h5.attrs["complete"] = bool(complete)
        return self.out.close()

    def discard(self) -> None:
        """Abandon the file: nothing is left under the final or the temporary name."""
        self.out.discard()


def is_recording(path) -> bool:
    """True if ``path`` is a safe HDF5 file (:func:`eventkit.io.h5in.open_h5`) with the
    ``eventkit_schema`` attribute."""
    try:
        with h5in.open_h5(path) as h5:
            return "eventkit_schema" in h5.attrs
    except (OSError, EventkitError):
        return False


class Recording:
    """A lazily read recording: nothing but the metadata is loaded at open.

    Parameters
    ----------
    path : path-like
        An eventkit recording (also one that was interrupted: ``complete=False``).

    Notes
    -----
    Times taken and returned by the methods are relative to ``t_offset`` (µs), as stored in
    ``/events/t``; add :attr:`t_offset` for the file's absolute time.
    """

    def __init__(self, path):
        self.path = Path(path)
        where = str(self.path)
        if not self.path.exists():
            raise EventkitError(f"{where}: no such file")
        # A small chunk cache per dataset keeps windowed reads bounded (HDF5 2 defaults
        # to several MiB per dataset); two 512 KiB chunks suffice for sequential reads.
        self.h5 = h5in.open_h5(self.path, rdcc_nbytes=1 << 20, rdcc_nslots=521)
        try:
            with h5in.corrupt_on_error(where):
                self._open(where)
        except Exception:
            self.h5.close()
            raise

    def _open(self, where: str) -> None:
        """Read and check the metadata (docs/format.md, "What an input may contain")."""
        self.meta = RecordingMeta.from_attrs(self.h5.attrs, where=where)
        for name in REQUIRED_DATASETS:
            if name not in self.h5:
                raise NotARecordingError(f"{where}: missing dataset /{name}")
        # An interrupted file may hold a few more rows in one column than another.
        self._ds = h5in.event_datasets(where, self.h5, equal=False)
        self.n_events = min(ds.shape[0] for ds in self._ds.values())
        self._chunks = h5chunks.LastChunk.of(where, self._ds)
        self._columns_packed = all(ds.dtype == EVENT_DTYPE[name] for name, ds in self._ds.items())
        self._ms = h5in.ms_to_idx(where, self.h5)
        self.t_offset = h5in.int_scalar(where, self.h5, T_OFFSET)
        for t in (self.t_start, self.t_end):  # t is sorted: its ends bound t + t_offset
            if t is not None and not _INT64[0] <= t + self.t_offset <= _INT64[1]:
                raise CorruptFileError(
                    f"{where}: t={t} us plus /t_offset={self.t_offset} us overflows int64 µs; "
                    "the file is corrupt")

    @property
    def width(self) -> int:
        return self.meta.sensor_width

    @property
    def height(self) -> int:
        return self.meta.sensor_height

    @property
    def sensor_size(self) -> tuple[int, int, int]:
        """``(width, height, 2)``: tonic's ``sensor_size`` (x, y, polarities), so that
        ``tonic.transforms.ToFrame(sensor_size=rec.sensor_size, ...)(rec.events())`` works."""
        return (self.width, self.height, 2)

    @property
    def complete(self) -> bool:
        return self.meta.complete

    @property
    def config(self) -> Mapping[str, Any]:
        return self.meta.config

    def __len__(self) -> int:
        return self.n_events

    def groups(self) -> list[str]:
        """Top-level groups present (``events``, ``robot``, ...)."""
        return sorted(k for k, v in self.h5.items() if isinstance(v, h5py.Group))

    @property
    def t_start(self) -> int | None:
        """Timestamp of the first event, µs relative to ``t_offset`` (None when empty)."""
        return self._t(0) if self.n_events else None

    @property
    def t_end(self) -> int | None:
        """Timestamp of the last event, µs relative to ``t_offset`` (None when empty)."""
        return self._t(self.n_events - 1) if self.n_events else None

    def _t(self, i: int) -> int:
        return int(h5in.read(self.path, self._ds["t"], i))

    def events(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Events ``start:stop`` by index, as an :data:`EVENT_DTYPE` array."""
        stop = self.n_events if stop is None else min(stop, self.n_events)
        start = min(max(start, 0), stop)
        out = np.empty(stop - start, dtype=EVENT_DTYPE)
        large = stop - start >= BULK_EVENTS
        pack = _pack_compiled if large and self._columns_packed and _use_compiled() else _pack
        if large and self._chunks is not None:
            self._read_chunks(out, start, stop, pack)
        else:
            self._read_through_hdf5(out, start, stop, pack)
        return out

    def _read_through_hdf5(self, out: np.ndarray, start: int, stop: int, pack) -> None:
        """Fill ``out`` with events ``start:stop``, read by HDF5."""
        # Each column is read into a buffer of its own dtype (packing converts it as NumPy
        # assignment does), at most READ_BLOCK rows at a time, then packed.
        buffers = {name: np.empty(min(READ_BLOCK, stop - start), dtype=ds.dtype)
                   for name, ds in self._ds.items()}
        for a in range(start, stop, READ_BLOCK):
            n = min(READ_BLOCK, stop - a)
            columns = [(name, buf[:n]) for name, buf in buffers.items()]
            for name, values in columns:
                h5in.read_into(self.path, self._ds[name], a, values)
            pack(out[a - start:a - start + n], columns)

    def _read_chunks(self, out: np.ndarray, start: int, stop: int, pack) -> None:
        """Fill ``out`` with events ``start:stop``, decompressed chunk by chunk."""
        chunks = self._chunks
        with chunks.lock:
            for row in range(start - start % chunks.rows, stop, chunks.rows):
                a, b = max(row, start), min(row + chunks.rows, stop)
                pack(out[a - start:b - start],
                     [(name, values[a - row:b - row]) for name, values in chunks.read(row)])

    def index_at(self, t_us: int) -> int:
        """Index of the first event with ``t >= t_us`` (relative µs), through ``ms_to_idx``.

        The two index entries used are checked against ``t`` (in bounds, ordered, and
        ``t[lo - 1] < lo_ms * 1000 <= t[lo]``); a corrupt entry is not trusted and the whole
        of ``t`` is searched instead, so a damaged index costs time, never events.
        """
        if t_us <= 0:
            return 0
        k = t_us // 1000
        n_ms = self._ms.shape[0]
        # Beyond the index (an interrupted file): search the unindexed tail.
        k_lo, k_hi = (k, k + 1) if k + 1 < n_ms else (n_ms - 1, None)
        lo = self._ms_entry(k_lo) if k_lo >= 0 else 0
        hi = self.n_events if k_hi is None else self._ms_entry(k_hi)
        if not self._entry_ok(lo, k_lo) or hi < lo or (k_hi is not None
                                                       and not self._entry_ok(hi, k_hi)):
            lo, hi = 0, self.n_events
        return self._search(t_us, lo, hi)

    def _ms_entry(self, k: int) -> int:
        return int(h5in.read(self.path, self._ms, k))

    def _entry_ok(self, i: int, k: int) -> bool:
        """Whether ``i`` can be ``ms_to_idx[k]``: the first event with ``t >= 1000 k``."""
        if not 0 <= i <= self.n_events:
            return False
        return (i == 0 or self._t(i - 1) < 1000 * k) and (
            i == self.n_events or self._t(i) >= 1000 * k)

    def _search(self, t_us: int, lo: int, hi: int) -> int:
        """First index in ``lo..hi`` with ``t >= t_us``, reading at most ~64k values of t."""
        while hi - lo > 1 << 16:  # bisect on single reads first: bounded memory
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if self._t(mid) < t_us else (lo, mid)
        t = h5in.read(self.path, self._ds["t"], np.s_[lo:hi])
        return lo + int(np.searchsorted(t, t_us, side="left"))

    def time_window(self, t0: int, t1: int) -> np.ndarray:
        """Events with ``t0 <= t < t1`` (relative µs)."""
        return self.events(self.index_at(t0), self.index_at(t1))

    def iter_time_windows(self, window_us: int, *, t0: int = 0,
                          t1: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(window_start, events)`` for consecutive windows of ``window_us``.

        Windows start at ``t0`` (default 0) and cover the file up to its last event (or
        ``t1``). Empty windows are yielded too, so the window start advances regularly.
        Memory holds one window at a time.
        """
        if window_us <= 0:
            raise EventkitError(f"window must be positive, got {window_us} us")
        if t1 is None:
            t1 = (self.t_end or 0) + 1
        start = t0
        i0 = self.index_at(t0)
        while start < t1:
            stop = min(start + window_us, t1)
            i1 = self.index_at(stop)
            yield start, self.events(i0, i1)
            start, i0 = stop, i1

    def iter_chunks(self, n_events: int) -> Iterator[np.ndarray]:
        """Yield consecutive chunks of at most ``n_events`` events."""
        if n_events <= 0:
            raise EventkitError(f"chunk size must be positive, got {n_events}")
        for start in range(0, self.n_events, n_events):
            yield self.events(start, start + n_events)

    def read_group(self, group: str) -> dict[str, np.ndarray]:
        """All datasets of a group as arrays (for the small groups: robot, ground truth)."""
        if group not in self.h5:
            raise NotARecordingError(f"{self.path}: no group /{group}")
        out = {}
        for name, ds in self.h5[group].items():
            if isinstance(ds, h5py.Dataset):
                h5in.check_allocated(self.path, ds)
                out[name] = h5in.read(self.path, ds)
        return out

    def close(self) -> None:
        self.h5.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _columns(events: np.ndarray, t_offset: int
             ) -> tuple[np.ndarray, dict[str, np.ndarray], bool, int, int]:
    """``t - t_offset`` (int64) and the other columns of ``events``, contiguous; whether
    ``t`` decreases anywhere, and the largest ``x`` and ``y``."""
    t = np.empty(len(events), dtype=np.int64)
    columns = {name: np.empty(len(events), dtype=events.dtype[name]) for name in "xyp"}
    if len(events) >= BULK_EVENTS and events.dtype == EVENT_DTYPE and _use_compiled():
        found = _compiled().unpack_kernel(events, t_offset, t, *columns.values())
        return t, columns, bool(found[0]), int(found[1]), int(found[2])
    for a in range(0, len(events), UNPACK_ROWS):  # a block at a time, in the CPU cache
        block = events[a:a + UNPACK_ROWS]
        part = t[a:a + UNPACK_ROWS]
        if block.dtype["t"] == np.int64:
            np.subtract(block["t"], t_offset, out=part)
        else:
            part[...] = block["t"]
            part -= t_offset
        for name, values in columns.items():
            values[a:a + UNPACK_ROWS] = block[name]
    return (t, columns, bool((t[1:] < t[:-1]).any()), int(columns["x"].max()),
            int(columns["y"].max()))


def _pack(out: np.ndarray, columns: list[tuple[str, np.ndarray]]) -> None:
    """Copy the column buffers into the fields of ``out``, PACK_ROWS events at a time, so
    that the part of ``out`` being filled stays in the CPU cache."""
    for i in range(0, len(out), PACK_ROWS):
        part = out[i:i + PACK_ROWS]
        for name, values in columns:
            part[name] = values[i:i + PACK_ROWS]


def _pack_compiled(out: np.ndarray, columns: list[tuple[str, np.ndarray]]) -> None:
    """:func:`_pack` by the compiled kernel, for columns of :data:`EVENT_DTYPE`'s dtypes."""
    values = dict(columns)
    _compiled().pack_kernel(out, values["t"], values["x"], values["y"], values["p"])


def _use_compiled() -> bool:
    return "numba" in sys.modules if COMPILED_IO is None else COMPILED_IO


@functools.cache
def _compiled():
    # Imported on first use: see COMPILED_IO.
    from eventkit.io import _pack_kernel

    return _pack_kernel


def open_recording(path: str | os.PathLike) -> Recording:
    """Open an eventkit recording for reading (see :class:`Recording`)."""
    return Recording(path)

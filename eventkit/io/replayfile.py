"""Replay files (``<name>.replay.h5``): their writer and their reader, side by side.

``eventkit replay`` writes one group per stage (``/snn``, ``/pole``, ``/depth``,
``/headmotion``, ``/control``; names in :mod:`eventkit.io.schema`), one 1-D dataset per
column, and root attributes: ``stage``, ``config`` (JSON), ``sensor_width``,
``sensor_height``, ``input``, ``complete`` ... (docs/format.md). :class:`ReplayWriter` writes
them (crash-tolerant, through :class:`eventkit.io.h5out.H5Output`), so that this module
alone spells the attributes and :class:`ReplayFile` reads what the writer wrote.

:class:`ReplayFile` opens one through :func:`eventkit.io.h5in.open_h5` (so nothing outside
the file is ever read) and reads its configuration, completeness, groups, columns and slices
of columns. The column helpers (:func:`read_dataset`, :func:`group_columns`,
:func:`group_rows`, :func:`first_group`) take any open HDF5 file, so readers use them on a
recording's groups (``/ground_truth``, ``/online/<stage>``) too; :func:`is_complete` and
:func:`has_group` look into a file without keeping it open.

Examples
--------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> rows = np.array([(50_000, 4.0), (100_000, 4.5)], [("t", "<i8"), ("width", "<f4")])
>>> with ReplayWriter(folder / "run.replay.h5", source=folder / "run.h5") as out:
...     out.start(stage="pole", source_format="eventkit", configs={"pole": {"slot_ms": 50.0}},
...               width=128, height=128, groups={"pole": rows.dtype})
...     out.append_rows({"pole": rows})
...     out.finish(events=0)
>>> with ReplayFile(folder / "run.replay.h5") as replay:
...     replay.stage, replay.groups(), replay.config["pole"]["slot_ms"], replay.complete
('pole', ['pole'], 50.0, True)
>>> with ReplayFile(folder / "run.replay.h5") as replay:
...     replay.rows("pole")["width"].tolist(), replay.columns("pole")["t"].tolist()
([4.0, 4.5], [50000, 100000])
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from eventkit._version import __version__
from eventkit.config import dumps
from eventkit.errors import CorruptFileError, EventkitError, printable
from eventkit.io import h5in
from eventkit.io.h5out import H5Output
from eventkit.io.schema import h5path, rooted


def open_replay(path: str | os.PathLike) -> h5py.File:
    """Open a ``<name>.replay.h5`` for reading, or say in one line why it is not one.

    Raises
    ------
    EventkitError
        No such file, or a file without the ``stage`` and ``sensor_width`` attributes.
    CorruptFileError
        Not HDF5, or it refers outside itself (:func:`eventkit.io.h5in.open_h5`).
    """
    path = Path(path)
    if not path.is_file():
        raise EventkitError(f"{path}: no such replay file; make one with `eventkit replay`")
    h5 = h5in.open_h5(path)  # refuses links and storage outside the file
    if "stage" not in h5.attrs or "sensor_width" not in h5.attrs:
        h5.close()
        raise EventkitError(f"{path}: not an eventkit replay (no 'stage' attribute); make one "
                            "with `eventkit replay RECORDING --stage control`")
    return h5


def is_replay(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an HDF5 file with a replay's root attributes (``stage`` and
    ``sensor_width``); False for anything else, unreadable files included."""
    path = Path(path)
    if not path.is_file():
        return False
    try:
        with h5in.open_h5(path) as h5:
            return "stage" in h5.attrs and "sensor_width" in h5.attrs and "events" not in h5
    except (OSError, EventkitError):
        return False


def plain(value: Any) -> Any:
    """An attribute's value as plain Python: NumPy scalars as ``int``/``float``/``bool``,
    bytes as ``str``; anything else unchanged.

    Examples
    --------
    >>> plain(np.float32(0.5)), plain(b"reached"), plain("x")
    (0.5, 'reached', 'x')
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode()
    return value


def read_dataset(h5: h5py.File | h5py.Group | None, name: str,
                 ndim: int = 1) -> np.ndarray | None:
    """Dataset ``name`` of ``h5`` as an array; None when ``h5`` is None, or the dataset is
    absent or not ``ndim``-dimensional.

    Raises
    ------
    CorruptFileError
        It declares more rows than it stores, or cannot be read.
    """
    obj = None if h5 is None else h5.get(name)
    if not isinstance(obj, h5py.Dataset) or obj.ndim != ndim:
        return None
    h5in.check_allocated(h5.file.filename, obj)  # a declared 2**40 rows would never finish
    return h5in.read(h5.file.filename, obj)


def group_columns(h5: h5py.File | h5py.Group, group: str) -> dict[str, np.ndarray] | None:
    """Every dataset of ``group``, whole, as ``{name: array}``; None if there is no such
    group (or ``group`` is a dataset). Columns keep their own lengths."""
    g = h5.get(group)
    if not isinstance(g, h5py.Group):
        return None
    out = {}
    for name, ds in g.items():
        if isinstance(ds, h5py.Dataset):
            h5in.check_allocated(h5.file.filename, ds)
            out[name] = h5in.read(h5.file.filename, ds)
    return out


def group_rows(h5: h5py.File | h5py.Group, group: str) -> np.ndarray | None:
    """The 1-D datasets of ``group`` as one structured array, one field per column, cut to
    their common length (an interrupted file may hold a row more in one column); None if
    the group is missing or has no ``t`` column."""
    g = h5.get(group)
    if not isinstance(g, h5py.Group):
        return None
    ds = {k: v for k, v in g.items() if isinstance(v, h5py.Dataset) and v.ndim == 1}
    if "t" not in ds:
        return None
    n = min(v.shape[0] for v in ds.values())
    rows = np.empty(n, dtype=[(k, v.dtype) for k, v in ds.items()])
    for k, v in ds.items():
        h5in.check_allocated(h5.file.filename, v)
        rows[k] = h5in.read(h5.file.filename, v, np.s_[:n])
    return rows


def first_group(candidates: Iterable[tuple[h5py.File | None, str]], names: tuple[str, ...]
                ) -> tuple[dict[str, np.ndarray], str]:
    """The first ``(h5, prefix)`` holding every 1-D ``prefix/<name>``: ``(columns,
    "/prefix")``.

    Columns are cut to their common length (an interrupted file may hold a few more rows in
    one). ``({}, "")`` when none holds them all; an ``h5`` of None holds nothing (a replay
    that was not given).
    """
    for h5, prefix in candidates:
        cols = {name: read_dataset(h5, h5path(prefix, name)) for name in names}
        if all(v is not None for v in cols.values()):
            n = min(len(v) for v in cols.values())
            return {k: v[:n] for k, v in cols.items()}, rooted(prefix)
    return {}, ""


def is_complete(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a readable HDF5 file whose root attribute ``complete`` is true (a
    replay or recording that was closed normally); False for a missing or damaged file."""
    try:
        with h5in.open_h5(path) as h5:
            return bool(h5.attrs.get("complete", False))
    except (OSError, EventkitError):
        return False


def has_group(path: str | os.PathLike, name: str) -> bool:
    """Whether ``path`` is a readable HDF5 file holding ``name`` (e.g. ``ground_truth``);
    False for a missing file or one that is not HDF5 (an AEDAT file, say)."""
    try:
        with h5in.open_h5(path) as h5:
            return name in h5
    except (OSError, EventkitError):
        return False


class ReplayWriter:
    """Write a replay file, the one :class:`ReplayFile` reads.

    Use it in a ``with`` block, in this order: :meth:`start`, :meth:`append_rows` and
    :meth:`write_group` as the stages produce rows, :meth:`finish`. The block's end renames
    the file to its final name; an exception (Ctrl-C included) discards it. Crash tolerance
    is :class:`~eventkit.io.h5out.H5Output`'s: the file is ``<name>.partial`` from
    :meth:`start` on, flushed at least every second, and says ``complete=False`` until
    :meth:`finish`.

    Parameters
    ----------
    path : path-like
        Final name (``<name>.replay.h5``).
    source : path-like
        The recording or importable file replayed; an output that is it is refused.
    force : bool
        Overwrite an existing file at ``path``.

    Attributes
    ----------
    path : Path
        The final name.
    rows : dict of str to int
        Rows appended so far per group, in the order the groups were created.
    """

    def __init__(self, path: str | os.PathLike, *, source: str | os.PathLike,
                 force: bool = False):
        self.source = Path(source)
        self.out = H5Output(path, force=force, inputs=(self.source,))
        self.path = self.out.path
        self.rows: dict[str, int] = {}

    def start(self, *, stage: str, source_format: str, configs: Mapping[str, Any],
              width: int, height: int, groups: Mapping[str, np.dtype],
              detector: Mapping[str, Any] | None = None) -> None:
        """Write the root attributes and every group's empty columns, then show the file.

        Parameters
        ----------
        stage : str
            The ``--stage`` replayed to.
        source_format : str
            The input's format (``eventkit``, ``aedat4``, ...).
        configs : mapping
            Every configuration the stages run with (stored as JSON).
        width, height : int
            Sensor size, px.
        groups : mapping of str to structured dtype
            The groups the chain fills and the dtype of their rows: each field becomes an
            empty 1-D dataset now, so a replay that finds nothing still has its groups.
        detector : mapping, optional
            What made the poles (:func:`eventkit.perception.plugin.provenance`: spec,
            module, class, version, params), stored as JSON in the ``detector`` attribute.

        Raises
        ------
        OutputBusyError
            Another process writes the same output.
        """
        self.out.h5.attrs.update({
            "created_by": f"eventkit {__version__}",
            "input": printable(str(self.source.resolve())),  # HDF5 strings are UTF-8
            "input_format": source_format, "stage": stage, "config": dumps(configs),
            "sensor_width": width, "sensor_height": height, "complete": False,
        })
        if detector is not None:
            self.out.h5.attrs["detector"] = json.dumps(dict(detector), sort_keys=True)
        for group, dtype in groups.items():
            for name, field in dtype.fields.items():
                self.out.create(h5path(group, name), field[0])
            self.rows[group] = 0
        self.out.publish()  # before any row: refused here if another process writes it

    def append_rows(self, rows: Mapping[str, np.ndarray]) -> None:
        """Append each group's new rows (structured arrays), one dataset per field."""
        for group, data in rows.items():
            self.out.append_columns(group, {name: data[name] for name in data.dtype.names})
            self.rows[group] = self.rows.get(group, 0) + len(data)

    def write_group(self, group: str, columns: Mapping[str, np.ndarray],
                    attrs: Mapping[str, Any]) -> None:
        """Write a whole group at once: equal-length ``columns`` and the group's ``attrs``
        (the ``/headmotion`` analysis)."""
        self.out.append_columns(group, dict(columns))
        self.out.h5.require_group(group).attrs.update(attrs)
        self.rows[group] = len(next(iter(columns.values())))

    def finish(self, *, events: int) -> None:
        """Mark the file complete, with the number of ``events`` replayed."""
        self.out.h5.attrs["events"] = events
        self.out.h5.attrs["complete"] = True

    def close(self) -> Path:
        """Flush, close and rename to the final name; return it."""
        return self.out.close()

    def discard(self) -> None:
        """Close and delete the file: nothing is left under any name."""
        self.out.discard()

    def __enter__(self) -> ReplayWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()


class ReplayFile:
    """A replay file (``eventkit replay``'s output) opened for reading.

    Parameters
    ----------
    path : path-like
        A ``<name>.replay.h5``; checked by :func:`open_replay`.

    Attributes
    ----------
    path : Path
    h5 : h5py.File
        The open file (read-only), for what the methods do not cover.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.h5 = open_replay(self.path)

    @property
    def attrs(self) -> dict[str, Any]:
        """The root attributes as plain Python values (:func:`plain`)."""
        return {k: plain(v) for k, v in self.h5.attrs.items()}

    @property
    def stage(self) -> str:
        """The ``--stage`` it was replayed to (``snn`` ... ``all``)."""
        return str(plain(self.h5.attrs["stage"]))

    @property
    def width(self) -> int:
        """Sensor width, px."""
        return int(self.h5.attrs["sensor_width"])

    @property
    def height(self) -> int:
        """Sensor height, px."""
        return int(self.h5.attrs["sensor_height"])

    @property
    def complete(self) -> bool:
        """False for a replay that was interrupted (docs/format.md, crash behaviour)."""
        return bool(self.h5.attrs.get("complete", False))

    @property
    def input(self) -> str:
        """The path of the recording it was made from, as stored (``""`` if none)."""
        return str(plain(self.h5.attrs.get("input", "")))

    @property
    def config(self) -> dict[str, Any]:
        """Every configuration it ran with: the ``config`` attribute's JSON (``{}`` if none).

        Raises
        ------
        CorruptFileError
            The attribute is not JSON.
        """
        try:
            return json.loads(self.h5.attrs.get("config", "{}"))
        except (TypeError, ValueError) as e:
            raise CorruptFileError(f"{self.path}: attribute config is not JSON ({e})") from e

    def groups(self) -> list[str]:
        """Top-level groups present (``snn``, ``pole`` ...), sorted."""
        return sorted(k for k, v in self.h5.items() if isinstance(v, h5py.Group))

    def __contains__(self, name: str) -> bool:
        return name in self.h5

    def group_attrs(self, group: str) -> dict[str, Any] | None:
        """A group's attributes as plain Python values; None if there is no such group."""
        g = self.h5.get(group)
        if not isinstance(g, h5py.Group):
            return None
        return {k: plain(v) for k, v in g.attrs.items()}

    def columns(self, group: str) -> dict[str, np.ndarray] | None:
        """:func:`group_columns` of this file."""
        return group_columns(self.h5, group)

    def rows(self, group: str) -> np.ndarray | None:
        """:func:`group_rows` of this file."""
        return group_rows(self.h5, group)

    def column_datasets(self, group: str, names: Iterable[str]) -> dict[str, h5py.Dataset]:
        """The 1-D datasets ``group/<name>``, checked, for reading in slices
        (:meth:`read_slice`).

        Raises
        ------
        CorruptFileError
            A column is missing, not 1-D, or declares more rows than it stores.
        """
        out = {}
        for name in names:
            ds = self.h5.get(h5path(group, name))
            if not isinstance(ds, h5py.Dataset) or ds.ndim != 1:
                raise CorruptFileError(f"{self.path}: /{group}/{name} is missing or not a "
                                       "1-D dataset; replay the recording again")
            h5in.check_allocated(self.path, ds)
            out[name] = ds
        return out

    def read_slice(self, ds: h5py.Dataset, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` of one of :meth:`column_datasets`' datasets."""
        return h5in.read(self.path, ds, np.s_[start:stop])

    def close(self) -> None:
        self.h5.close()

    def __enter__(self) -> ReplayFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

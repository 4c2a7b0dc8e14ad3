"""Reading replay files (``<name>.replay.h5``), beside :class:`~eventkit.recording.Recording`.

``eventkit replay`` writes one group per stage (``/snn``, ``/pole``, ``/depth``,
``/headmotion``, ``/control``), one 1-D dataset per column, and root attributes: ``stage``,
``config`` (JSON), ``sensor_width``, ``sensor_height``, ``input``, ``complete`` ...
(docs/format.md). :class:`ReplayFile` opens one through :func:`eventkit.h5in.open_h5` (so
nothing outside the file is ever read) and reads its configuration, completeness, groups,
columns and slices of columns. The column helpers (:func:`read_dataset`,
:func:`group_columns`, :func:`group_rows`, :func:`first_group`) take any open HDF5 file,
so readers use them on a recording's groups (``/ground_truth``, ``/online/<stage>``) too;
:func:`is_complete` and :func:`has_group` look into a file without keeping it open.

Examples
--------
>>> import tempfile, pathlib
>>> from eventkit.h5out import H5Output
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run.replay.h5"
>>> with H5Output(path) as out:
...     out.h5.attrs.update({"stage": "pole", "sensor_width": 128, "sensor_height": 128,
...                          "config": '{"pole": {"slot_ms": 50.0}}', "complete": True})
...     out.append_columns("pole", {"t": np.array([50_000, 100_000]),
...                                 "width": np.array([4.0, 4.5], np.float32)})
>>> with ReplayFile(path) as replay:
...     replay.stage, replay.groups(), replay.config["pole"]["slot_ms"], replay.complete
('pole', ['pole'], 50.0, True)
>>> with ReplayFile(path) as replay:
...     replay.rows("pole")["width"].tolist(), replay.columns("pole")["t"].tolist()
([4.0, 4.5], [50000, 100000])
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from eventkit import h5in
from eventkit.errors import CorruptFileError, EventkitError


def open_replay(path: str | os.PathLike) -> h5py.File:
    """Open a ``<name>.replay.h5`` for reading, or say in one line why it is not one.

    Raises
    ------
    EventkitError
        No such file, or a file without the ``stage`` and ``sensor_width`` attributes.
    CorruptFileError
        Not HDF5, or it refers outside itself (:func:`eventkit.h5in.open_h5`).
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
        cols = {name: read_dataset(h5, f"{prefix}/{name}") for name in names}
        if all(v is not None for v in cols.values()):
            n = min(len(v) for v in cols.values())
            return {k: v[:n] for k, v in cols.items()}, f"/{prefix}"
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
            ds = self.h5.get(f"{group}/{name}")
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

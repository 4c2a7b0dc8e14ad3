"""HDF5 plumbing shared by the DSEC, v2e and eventkit importers: opening, layout, slicing."""

from __future__ import annotations

import pathlib
from collections.abc import Iterator

import h5py
import hdf5plugin  # noqa: F401 - registers the Blosc filter DSEC files are compressed with
import numpy as np

from eventkit.errors import CorruptFileError, NotARecordingError

MAGIC = b"\x89HDF\r\n\x1a\n"
"""HDF5 superblock signature (at offset 0 unless the file has a user block)."""

EVENT_COLUMNS = ("t", "x", "y", "p")


def open_file(path: pathlib.Path) -> h5py.File:
    """Open ``path`` read-only, turning h5py's OSError into :class:`CorruptFileError`."""
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise CorruptFileError(
            f"{path}: HDF5 cannot open the file ({e}); it is truncated or not HDF5"
        ) from e


def layout(f: h5py.File) -> str | None:
    """Which event layout an open file has: ``"eventkit"``, ``"dsec"``, ``"v2e"`` or None.

    Our own recordings carry the root attribute ``eventkit_schema``; DSEC's ``events.h5`` has
    a group ``/events`` with a dataset ``t``; v2e writes one ``(N, 4)`` dataset ``/events``
    (``/event`` in v2e versions before 2021).
    """
    if "eventkit_schema" in f.attrs:
        return "eventkit"
    events = f.get("events")
    if isinstance(events, h5py.Group) and isinstance(events.get("t"), h5py.Dataset):
        return "dsec"
    for name in ("events", "event"):
        ds = f.get(name)
        if isinstance(ds, h5py.Dataset) and ds.ndim == 2 and ds.shape[1] == 4:
            return "v2e"
    return None


def not_a_recording(path: pathlib.Path, f: h5py.File) -> NotARecordingError:
    """The error for an HDF5 file with none of the known layouts."""
    top = ", ".join(sorted(f.keys())[:10]) or "nothing"
    return NotARecordingError(
        f"{path}: this HDF5 file is not an event recording eventkit knows: it has no dataset "
        f"/events/t (DSEC and eventkit layout) and no (N, 4) dataset /events (v2e layout); "
        f"its top level holds {top}"
    )


def event_datasets(path: pathlib.Path, f: h5py.File, group: str = "events"
                   ) -> dict[str, h5py.Dataset]:
    """The four 1-D datasets ``/events/{t,x,y,p}``, checked to have one common length."""
    found = {}
    for name in EVENT_COLUMNS:
        ds = f.get(f"{group}/{name}")
        if not isinstance(ds, h5py.Dataset):
            raise NotARecordingError(
                f"{path}: the dataset /{group}/{name} is missing; an event file needs "
                f"/{group}/t, /{group}/x, /{group}/y and /{group}/p"
            )
        found[name] = ds
    lengths = {name: ds.shape for name, ds in found.items()}
    if len(set(lengths.values())) != 1 or len(found["t"].shape) != 1:
        raise CorruptFileError(
            f"{path}: the event datasets have different shapes ({lengths}); the file is "
            "truncated or corrupt"
        )
    return found


def scalar(path: pathlib.Path, f: h5py.File, name: str, default: int | None = None) -> int:
    """Read an integer scalar dataset such as ``/t_offset``."""
    ds = f.get(name)
    if ds is None:
        if default is None:
            raise NotARecordingError(f"{path}: the dataset /{name} is missing")
        return default
    try:
        return int(np.asarray(ds[()]).reshape(-1)[0])
    except (IndexError, TypeError, ValueError, OSError) as e:
        raise CorruptFileError(f"{path}: /{name} is not an integer scalar ({e})") from e


def read_slices(path: pathlib.Path, datasets: dict[str, h5py.Dataset], chunk_size: int
                ) -> Iterator[dict[str, np.ndarray]]:
    """Yield ``{column: values}`` for consecutive slices of at most ``chunk_size`` rows."""
    n = len(next(iter(datasets.values())))
    for start in range(0, n, chunk_size):
        try:
            yield {k: ds[start:start + chunk_size] for k, ds in datasets.items()}
        except OSError as e:
            raise CorruptFileError(
                f"{path}: cannot read events {start}..{start + chunk_size} ({e}); the file is "
                "truncated or corrupt"
            ) from e


def attr_json(value: object) -> object:
    """An HDF5 attribute value as a JSON-able Python value."""
    if isinstance(value, bytes | np.bytes_):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [attr_json(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value

"""Reading HDF5 inputs safely: one open that every reader of an HDF5 file goes through.

HDF5 can make a file read bytes that are not in it: external links (``h5py.ExternalLink``),
external raw storage (``create_dataset(..., external=...)``, e.g. pointing at /etc/passwd) and
virtual datasets (``h5py.VirtualLayout``) over other files. Reading an input must never read
outside it, so :func:`open_h5` walks every link of the file and refuses these, and soft links
that dangle or loop. It also offers the checks every event reader shares: datasets whose
declared length their storage cannot hold (reads would yield fill values without end), the
dtypes and shapes of ``/events/{t,x,y,p}`` and integer scalars such as ``/t_offset``.

The rules are listed in docs/format.md, "What an input may contain".
"""

from __future__ import annotations

import contextlib
import math
import mmap
import os
from collections.abc import Iterator

import h5py
import hdf5plugin  # noqa: F401 - registers the Blosc filter DSEC files and ours are compressed with
import numpy as np

from eventkit.errors import CorruptFileError, EventkitError, NotARecordingError

MAX_OBJECTS = 100_000
"""Most links :func:`check_references` walks; a file with more is refused (bounded time)."""

MAX_SOFT_DEPTH = 16
"""Most soft links followed in a row; more is taken for a loop (HDF5's own limit is 16)."""

EVENT_COLUMNS = ("t", "x", "y", "p")

INTEGER_KINDS = {"t": "iu", "x": "iu", "y": "iu", "p": "iub"}
"""dtype kinds each event column may have: integers (µs, px), and bool for ``p``."""


def open_h5(path: str | os.PathLike, **kwargs) -> h5py.File:
    """Open ``path`` read-only after refusing anything that reads outside it.

    ``kwargs`` go to :class:`h5py.File` (e.g. the chunk cache size).

    Raises
    ------
    CorruptFileError
        h5py cannot open the file, or a link or dataset refers outside it.
    """
    try:
        f = h5py.File(path, "r", **kwargs)
    except OSError as e:
        raise CorruptFileError(
            f"{path}: HDF5 cannot open the file ({e}); it is truncated or not HDF5"
        ) from e
    try:
        with corrupt_on_error(path):
            check_references(path, f)
    except BaseException:
        f.close()
        raise
    return f


H5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError)
"""What h5py raises on damaged metadata (HDF5's error stack maps onto all of these)."""


@contextlib.contextmanager
def corrupt_on_error(path) -> Iterator[None]:
    """Turn h5py's errors inside the block into one :class:`CorruptFileError`.

    A byte-corrupted file can fail at any metadata access, with any of :data:`H5_ERRORS`;
    the reader's own errors (:class:`EventkitError`) pass unchanged.
    """
    try:
        yield
    except EventkitError:
        raise
    except H5_ERRORS as e:
        text = " ".join(str(e).split()) or type(e).__name__
        raise CorruptFileError(f"{path}: HDF5 cannot read the file ({text}); it is "
                               "truncated or corrupt") from e


def check_references(path: str | os.PathLike, f: h5py.File) -> None:
    """Walk every link of ``f``; refuse external links and storage, virtual datasets and soft
    links that do not resolve inside the file, and damaged global heaps."""
    seen: set[tuple[int, int]] = set()
    pending: list[h5py.Group] = [f]
    count = 0
    holders: list[h5py.HLObject] = []  # objects with attributes that keep data in the heap
    in_data = False  # whether a dataset keeps its values there (then the whole file is scanned)
    while pending:
        group = pending.pop()
        info = h5py.h5o.get_info(group.id)
        if (info.fileno, info.addr) in seen:  # a hard link back to a group already walked
            continue
        seen.add((info.fileno, info.addr))
        if _check_attrs(group):
            holders.append(group)
        for name in list(group.keys()):
            count += 1
            if count > MAX_OBJECTS:
                raise CorruptFileError(f"{path}: more than {MAX_OBJECTS} HDF5 links; refused "
                                       "as no event recording needs that many")
            obj = _resolve(path, group, name)
            if isinstance(obj, h5py.Group):
                pending.append(obj)
            elif isinstance(obj, h5py.Dataset):
                if _check_attrs(obj):
                    holders.append(obj)
                in_data |= obj.dtype.hasobject
                _check_storage(path, obj)
            elif isinstance(obj, h5py.Datatype) and _check_attrs(obj):
                holders.append(obj)
    if in_data:
        check_global_heaps(path, f)
    elif holders:
        check_global_heaps(path, f, holders)


def _check_attrs(obj: h5py.HLObject) -> bool:
    """Open every attribute header, so that damaged ones fail here, at open, in one place;
    True if one holds variable-length data or references (kept in the global heap)."""
    heap = False
    for i in range(h5py.h5a.get_num_attrs(obj.id)):  # by index: no name lookups
        heap |= h5py.h5a.open(obj.id, index=i).dtype.hasobject
    return heap


GCOL = b"GCOL\x01"
"""How a global-heap collection starts: signature and version 1 (what HDF5 checks)."""

MAX_HEAP_COLLECTIONS = 10_000
"""Most global-heap collections the attributes' references lead to before the whole file is
scanned instead (bounded time)."""


def check_global_heaps(path, f: h5py.File, holders: list[h5py.HLObject] | None = None) -> None:
    """Refuse a global-heap collection whose object table is damaged, before HDF5 reads it.

    Variable-length strings (our ``config``, ``source`` ...) live in global-heap collections.
    HDF5 parses a collection's objects in a loop that never advances past an object of size
    0 (one corrupt byte), hanging the process; so every collection HDF5 can be made to parse
    is walked here first, as HDF5 walks it.

    HDF5 parses a collection only to read a value that a heap ID (the collection's address
    and an index) points into. ``holders`` are the objects whose attributes hold such IDs:
    those IDs lie in the objects' headers (their attributes' values are stored there), so
    every collection that an address anywhere in those headers points at is walked, and
    those that the collections' own bytes point at (nested values), and so on. That reads a
    few KB. Where a header is not one this reads with certainty (not version 1, shared
    messages, a user block, or its chunks are not the ones HDF5 counted), and where a
    dataset's values live in the heap (``holders`` None), every collection in the file is
    walked instead: one scan of the file (about 1 ms per MB).
    """
    sizes = f.id.get_create_plist().get_sizes()  # bytes of an "offset" and a "length" field
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
        starts = None if holders is None else _referenced_collections(m, f, holders, *sizes)
        if starts is None:
            return _walk_every_collection(path, m, sizes[1])
        done: set[int] = set()
        while starts:
            at = starts.pop()
            if at in done:
                continue
            done.add(at)
            if len(done) > MAX_HEAP_COLLECTIONS:
                return _walk_every_collection(path, m, sizes[1])
            end = _check_collection(path, m, at, sizes[1])
            if end is not None:  # values may hold heap IDs themselves (nested sequences)
                starts |= _collections_named(m, m[at + 8:end], sizes[0])


def _walk_every_collection(path, m: mmap.mmap, length: int) -> None:
    """Walk every collection signature in the file (one scan of it)."""
    at = m.find(GCOL)
    while at >= 0:
        _check_collection(path, m, at, length)
        at = m.find(GCOL, at + len(GCOL))


def _referenced_collections(m: mmap.mmap, f: h5py.File, holders, offset: int,
                            length: int) -> set[int] | None:
    """Addresses of the collections that the headers of ``holders`` may point into (every
    address-sized value at any byte of the headers that lands on a collection signature),
    or None where a header is not read with certainty (then the file is scanned)."""
    if offset not in (2, 4, 8) or f.id.get_create_plist().get_userblock() != 0:
        return None
    found: set[int] = set()
    for obj in holders:
        chunks = _header_chunks(m, h5py.h5o.get_info(obj.id), offset, length)
        if chunks is None:
            return None
        for start, end in chunks:
            found |= _collections_named(m, m[start:end], offset)
    return found


def _header_chunks(m: mmap.mmap, info, offset: int, length: int
                   ) -> list[tuple[int, int]] | None:
    """The byte ranges of a version-1 object header: its first chunk and those continuation
    messages add, read as HDF5 reads them; None unless they are exactly the chunks HDF5
    counted (number and total size) and no message is stored elsewhere (shared)."""
    hdr = info.hdr
    addr = info.addr
    if hdr.version != 1 or hdr.mesg.shared or addr + 16 > len(m) or m[addr] != 1:
        return None
    first = addr + 16  # prefix: version, reserved, messages (2), references (4), size (4), pad
    chunks = [(addr, first + int.from_bytes(m[addr + 8:addr + 12], "little"))]
    todo = [(first, chunks[0][1])]
    while todo:
        p, end = todo.pop(0)
        if end > len(m) or len(chunks) > hdr.nchunks:
            return None
        while p + 8 <= end:  # message: type (2), size (2), flags (1), reserved (3), data
            kind = int.from_bytes(m[p:p + 2], "little")
            size = int.from_bytes(m[p + 2:p + 4], "little")
            if size % 8 or p + 8 + size > end:
                return None
            if kind == 0x10:  # continuation: address and length of the next chunk
                if size < offset + length:
                    return None
                at = int.from_bytes(m[p + 8:p + 8 + offset], "little")
                n = int.from_bytes(m[p + 8 + offset:p + 8 + offset + length], "little")
                chunks.append((at, at + n))
                todo.append((at, at + n))
            p += 8 + size
        if p != end:
            return None
    if len(chunks) != hdr.nchunks or sum(e - s for s, e in chunks) != hdr.space.total:
        return None
    return chunks


def _collections_named(m: mmap.mmap, raw: bytes, offset: int) -> set[int]:
    """Every address-sized little-endian value at any byte of ``raw`` that points at a
    collection signature in ``m``."""
    found = set()
    for k in range(min(offset, len(raw))):
        at = np.frombuffer(raw, f"<u{offset}", (len(raw) - k) // offset, k)
        found.update(at[(at > 0) & (at <= len(m) - 16)].tolist())
    return {at for at in found if m[at:at + len(GCOL)] == GCOL}


def _check_collection(path, m: mmap.mmap, at: int, length: int) -> int | None:
    """Walk the collection at byte ``at`` as HDF5 does; return where it ends (None for a
    chance match of the signature)."""
    size = int.from_bytes(m[at + 8:at + 8 + length], "little")
    end = at + size
    if size < 4096 or end > len(m):
        return None  # not a collection HDF5 wrote (they are >= 4 KiB): a chance match in data
    header = 8 + length  # object: index (2), references (2), reserved (4), size (length)
    p = at + 8 + length
    while p + header <= end:  # what is left after the last object header is free space
        index = int.from_bytes(m[p:p + 2], "little")
        obj = int.from_bytes(m[p + 8:p + 8 + length], "little")
        need = header + -(-obj // 8) * 8 if index else obj  # objects are 8-byte aligned
        if need <= 0 or p + need > end:
            raise CorruptFileError(
                f"{path}: the global heap at byte {at} is damaged (object {index} at byte {p} "
                f"has size {obj}); the file is corrupt")
        p += need
    return end


def _resolve(path, group: h5py.Group, name: str, depth: int = 0):
    """The object ``group/name`` links to, after refusing links that leave the file.

    Soft links are followed here, one path component at a time, rather than by HDF5: a soft
    link into an external link would otherwise open the other file before it is refused.
    """
    link = group.get(name, getlink=True)
    if isinstance(link, h5py.HardLink):
        return group[name]
    where = f"{path}: {group.name.rstrip('/')}/{name}"
    if link is None:
        raise CorruptFileError(f"{where} does not exist (a soft link points at it)")
    if isinstance(link, h5py.ExternalLink):
        raise CorruptFileError(
            f"{where} is an external link to {link.filename}:{link.path}; eventkit reads only "
            "what is inside the input file: copy the data in (h5copy) and link nothing")
    if not isinstance(link, h5py.SoftLink):
        raise CorruptFileError(f"{where} is a user-defined HDF5 link, which eventkit refuses")
    if depth >= MAX_SOFT_DEPTH:
        raise CorruptFileError(f"{where}: soft links nest deeper than {MAX_SOFT_DEPTH} (a soft "
                               "link that loops); point it at a dataset or group")
    obj = group.file if link.path.startswith("/") else group
    for part in [p for p in link.path.split("/") if p and p != "."]:
        if not isinstance(obj, h5py.Group):
            raise CorruptFileError(f"{where} is a soft link to {link.path}, which does not "
                                   "exist")
        obj = _resolve(path, obj, part, depth + 1)
    return obj


def _check_storage(path, ds: h5py.Dataset) -> None:
    """Refuse datasets whose bytes live in other files."""
    virtual, external = ds.is_virtual, ds.external
    if virtual:
        raise CorruptFileError(
            f"{path}: {ds.name} is a virtual dataset (its data lives in other files); "
            "eventkit reads only what is inside the input file: store the data itself")
    if external:
        files = ", ".join(str(e[0]) for e in external)
        raise CorruptFileError(
            f"{path}: {ds.name} keeps its raw data in external file(s) {files}; eventkit "
            "reads only what is inside the input file: store the data itself")


def check_allocated(path, ds: h5py.Dataset) -> None:
    """Refuse a dataset that declares more elements than its storage holds.

    A 3 KB file can declare 2**40 rows in chunks that were never written; reading them yields
    fill values without end. Chunked: every chunk the extent needs must be stored (so any
    compression is fine); contiguous or compact: the stored bytes must cover the extent.
    """
    if ds.size == 0:
        return
    try:
        if ds.chunks is None:
            stored, needed = ds.id.get_storage_size(), ds.size * ds.dtype.itemsize
            unit = "bytes"
        else:
            stored = ds.id.get_num_chunks()
            needed = math.prod(-(-n // c) for n, c in zip(ds.shape, ds.chunks, strict=True))
            unit = "chunks"
    except (OSError, RuntimeError, ValueError) as e:
        raise CorruptFileError(f"{path}: {ds.name}: unreadable storage ({e})") from e
    if stored < needed:
        raise CorruptFileError(
            f"{path}: {ds.name} declares shape {ds.shape} but stores only {stored} of the "
            f"{needed} {unit} that needs; the file is truncated or was never written")


def event_datasets(path, f: h5py.File, group: str = "events", *, equal: bool = True
                   ) -> dict[str, h5py.Dataset]:
    """The four 1-D integer datasets ``/group/{t,x,y,p}``, checked.

    Parameters
    ----------
    equal : bool
        Require one common length (False: an interrupted recording may hold a few more rows
        in one column than another; the reader then uses the shortest).

    Raises
    ------
    NotARecordingError
        A column is missing or is not a dataset.
    CorruptFileError
        A column is not 1-D, not of an integer dtype (bool for ``p``), declares more rows
        than it stores, or the lengths differ.
    """
    found = {}
    for name in EVENT_COLUMNS:
        ds = f.get(f"{group}/{name}")
        if not isinstance(ds, h5py.Dataset):
            what = "missing" if ds is None else f"a {type(ds).__name__.lower()}, not a dataset"
            raise NotARecordingError(
                f"{path}: /{group}/{name} is {what}; an event file needs the datasets "
                f"/{group}/t, /{group}/x, /{group}/y and /{group}/p")
        check_column(path, ds, INTEGER_KINDS[name])
        found[name] = ds
    lengths = {name: ds.shape[0] for name, ds in found.items()}
    if equal and len(set(lengths.values())) != 1:
        raise CorruptFileError(
            f"{path}: the event datasets have different lengths ({lengths}); the file is "
            "truncated or corrupt")
    return found


def check_column(path, ds: h5py.Dataset, kinds: str) -> None:
    """Refuse a column that is not 1-D, not of a dtype kind in ``kinds``, or not stored."""
    if ds.ndim != 1:
        raise CorruptFileError(f"{path}: {ds.name} has shape {ds.shape}; it must be 1-D")
    if ds.dtype.kind not in kinds or ds.dtype.itemsize > 8:
        allowed = "integer" + (" or bool" if "b" in kinds else "")
        raise CorruptFileError(
            f"{path}: {ds.name} has dtype {ds.dtype}; it must be {allowed} (µs and pixels "
            "are stored as integers; convert floats explicitly before importing)")
    check_allocated(path, ds)


def ms_to_idx(path, f: h5py.File) -> h5py.Dataset:
    """The ``/ms_to_idx`` dataset of a recording, checked to be a stored 1-D integer column
    (its entries are checked against ``t`` where used: :meth:`Recording.index_at`)."""
    ds = f.get("ms_to_idx")
    if not isinstance(ds, h5py.Dataset):
        what = "missing" if ds is None else "a group"
        raise NotARecordingError(f"{path}: /ms_to_idx is {what}; a recording needs the "
                                 "dataset /ms_to_idx (DSEC's millisecond index)")
    check_column(path, ds, "iu")
    return ds


def int_scalar(path, f: h5py.File, name: str, default: int | None = None) -> int:
    """An integer scalar dataset such as ``/t_offset`` (one element, integer dtype).

    Raises
    ------
    NotARecordingError
        The dataset is missing and there is no ``default``.
    CorruptFileError
        It is a group, not an integer, or holds more than one value.
    """
    ds = f.get(name)
    if ds is None:
        if default is None:
            raise NotARecordingError(f"{path}: the dataset /{name} is missing")
        return default
    if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "iu" or ds.size != 1:
        what = (f"a {type(ds).__name__.lower()}" if not isinstance(ds, h5py.Dataset)
                else f"of dtype {ds.dtype} and shape {ds.shape}")
        raise CorruptFileError(
            f"{path}: /{name} is {what}; it must be one integer (µs)")
    value = int(read(path, ds).reshape(-1)[0])
    if not np.iinfo(np.int64).min <= value <= np.iinfo(np.int64).max:
        raise CorruptFileError(f"{path}: /{name}={value} does not fit int64 µs")
    return value


def read_into(path, ds: h5py.Dataset, start: int, out: np.ndarray) -> None:
    """Rows ``start:start + len(out)`` of the 1-D dataset ``ds`` into ``out`` (contiguous, of
    ``ds``'s dtype), with no array allocated; read failures become :class:`CorruptFileError`."""
    try:
        space = ds.id.get_space()
        space.select_hyperslab((start,), (len(out),))
        ds.id.read(h5py.h5s.create_simple((len(out),)), space, out)
    except (OSError, RuntimeError, ValueError) as e:
        raise CorruptFileError(
            f"{path}: cannot read {ds.name} ({e}); the file is truncated or corrupt") from e


def read(path, ds: h5py.Dataset, selection=()) -> np.ndarray:
    """``ds[selection]`` as an array; HDF5 read failures become :class:`CorruptFileError`."""
    try:
        return np.asarray(ds[selection])
    except (OSError, RuntimeError, ValueError) as e:
        raise CorruptFileError(
            f"{path}: cannot read {ds.name} ({e}); the file is truncated or corrupt") from e

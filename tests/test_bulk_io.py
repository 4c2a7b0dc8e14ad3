"""The bulk paths of reads and appends of at least ``BULK_EVENTS`` events: whole Blosc chunks
decompressed past HDF5, columns packed and taken apart by compiled kernels.

Every result is compared with the path that smaller reads and appends take (HDF5 and NumPy)
and with the original events, on files written every way a reader meets.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
from unittest import mock

import h5py
import numpy as np
import pytest
from hdf5plugin import Blosc
from hypothesis import given, settings
from hypothesis import strategies as st

import eventkit.io.recording as recording
from eventkit.errors import (
    CorruptFileError,
    EventkitError,
    NonMonotonicTimestampsError,
    OutOfBoundsError,
)
from eventkit.events import EVENT_DTYPE, make_events
from eventkit.io import h5chunks
from eventkit.io._pack_kernel import pack_kernel, unpack_kernel
from eventkit.io.recording import Recording, RecordingWriter

N = 300_000
"""Events of the test files: four full chunks of 65,536 rows and a partial fifth."""


def stream(seed: int, n: int = N) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return make_events(np.cumsum(rng.integers(0, 40, n)), rng.integers(0, 128, n),
                       rng.integers(0, 128, n), rng.integers(0, 2, n))


def write(path, events, compression="blosc"):
    with RecordingWriter(path, width=128, height=128, source="test", t_offset=0,
                         compression=compression) as w:
        w.append(events)
    return path


@pytest.fixture
def bulk(monkeypatch):
    """Every read and append of at least 1,000 events takes the bulk path, compiled."""
    monkeypatch.setattr(recording, "BULK_EVENTS", 1000)
    monkeypatch.setattr(recording, "COMPILED_IO", True)


def hdf5_reads(rec: Recording, start: int, stop: int) -> np.ndarray:
    """``rec.events(start, stop)`` as HDF5 and NumPy read it (the reference)."""
    out = np.empty(stop - start, dtype=EVENT_DTYPE)
    rec._read_through_hdf5(out, start, stop, recording._pack)
    return out


@pytest.mark.parametrize("compression", ["blosc", "blosc-lz4", "blosc-zstd", "gzip", "none"])
def test_bulk_reads_equal_hdf5_reads(tmp_path, bulk, compression):
    events = stream(1)
    path = write(tmp_path / "r.h5", events, compression)
    rng = np.random.default_rng(2)
    ranges = [(0, N), (0, 65_536), (65_536, 131_072), (65_535, 131_073), (N - 1001, N)]
    ranges += [tuple(sorted(rng.integers(0, N + 1, 2))) for _ in range(40)]
    with Recording(path) as rec:
        assert (rec._chunks is not None) == compression.startswith("blosc")
        for a, b in ranges:
            back = rec.events(a, b)
            np.testing.assert_array_equal(back, hdf5_reads(rec, a, b))
            np.testing.assert_array_equal(back, events[a:b])
        chunks = list(rec.iter_chunks(70_001))
    np.testing.assert_array_equal(np.concatenate(chunks), events)


def test_large_reads_go_past_hdf5_and_small_ones_do_not(tmp_path, monkeypatch):
    events = stream(3)
    path = write(tmp_path / "r.h5", events)
    read = []
    monkeypatch.setattr(h5chunks, "read_chunk",
                        lambda path, ds, row, out, real=h5chunks.read_chunk:
                        read.append((ds.name, row)) or real(path, ds, row, out))
    monkeypatch.setattr(recording, "BULK_EVENTS", 100_000)
    with Recording(path) as rec:
        np.testing.assert_array_equal(rec.events(1000, 100_999), events[1000:100_999])
        assert not read
        np.testing.assert_array_equal(rec.events(70_000, 170_000), events[70_000:170_000])
        # chunks 65,536 and 131,072, each column once
        assert sorted(read) == sorted((f"/events/{c}", r) for c in "txyp"
                                      for r in (65_536, 131_072))
        rec.events(150_000, 250_000)  # the last chunk read is kept, not decompressed again
        assert len(read) == 12


def test_a_small_read_imports_neither_blosc2_nor_numba(tmp_path):
    path = write(tmp_path / "r.h5", stream(4))
    code = textwrap.dedent(f"""
        import sys
        from eventkit.io.recording import BULK_EVENTS, Recording
        with Recording({str(path)!r}) as rec:
            for _, w in rec.iter_time_windows(50_000):
                pass
            small = ("blosc2" in sys.modules, "numba" in sys.modules)
            rec.events(0, BULK_EVENTS)
        print(small, ("blosc2" in sys.modules, "numba" in sys.modules))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    # the file is smaller than BULK_EVENTS: its whole read is small too
    assert done.stdout.split() == ["(False,", "False)", "(False,", "False)"]


@pytest.mark.parametrize("numba_first", [False, True], ids=["cold", "numba-loaded"])
def test_bulk_reads_and_appends_use_the_kernels_only_where_numba_is_loaded(tmp_path,
                                                                           numba_first):
    n = recording.BULK_EVENTS
    path = write(tmp_path / "r.h5", stream(5, n))
    code = textwrap.dedent(f"""
        import sys
        if {numba_first}:
            import numba
        from eventkit.io.recording import Recording, RecordingWriter
        with Recording({str(path)!r}) as rec:
            events = rec.events()
        read = ("blosc2" in sys.modules, "eventkit.io._pack_kernel" in sys.modules)
        with RecordingWriter({str(tmp_path / "w.h5")!r}, width=128, height=128,
                             source="test") as w:
            w.append(events)
        print(read, "numba" in sys.modules, "eventkit.io._pack_kernel" in sys.modules)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    # blosc2 decompresses the chunks either way; the kernels need numba already there
    assert done.stdout.split() == ["(True,", f"{numba_first})", f"{numba_first}",
                                   f"{numba_first}"]


@pytest.mark.parametrize("compiled", [False, True])
def test_compiled_io_chooses_the_path_and_both_give_the_same(tmp_path, monkeypatch, compiled):
    monkeypatch.setattr(recording, "BULK_EVENTS", 1000)
    monkeypatch.setattr(recording, "COMPILED_IO", compiled)
    used = []
    kernels = recording._compiled()
    monkeypatch.setattr(recording, "_compiled", lambda: used.append(1) or kernels)
    events = stream(20)
    path = write(tmp_path / "r.h5", events)
    with Recording(path) as rec:
        np.testing.assert_array_equal(rec.events(), events)
    assert bool(used) == compiled


def test_chunk_rows_accepts_blosc_alone_in_native_order(tmp_path):
    values = np.arange(10_000, dtype="<i8")
    with h5py.File(tmp_path / "d.h5", "w") as f:
        made = {
            "blosc": f.create_dataset("a", data=values, chunks=(4096,), **Blosc()),
            "gzip": f.create_dataset("b", data=values, chunks=(4096,), compression="gzip"),
            "none": f.create_dataset("c", data=values, chunks=(4096,)),
            "contiguous": f.create_dataset("d", data=values),
            "blosc+fletcher32": f.create_dataset("e", data=values, chunks=(4096,),
                                                 fletcher32=True, **Blosc()),
            "big-endian": f.create_dataset("g", data=values.astype(">i8"), chunks=(4096,),
                                           **Blosc()),
            "2-D": f.create_dataset("h", data=values.reshape(-1, 2), chunks=(1024, 2),
                                    **Blosc()),
        }
        rows = {name: h5chunks.chunk_rows(ds) for name, ds in made.items()}
    assert rows == {"blosc": 4096, "gzip": None, "none": None, "contiguous": None,
                    "blosc+fletcher32": None, "big-endian": None, "2-D": None}


def test_columns_chunked_differently_are_read_by_hdf5(tmp_path, bulk):
    events = stream(6)
    path = write(tmp_path / "r.h5", events)
    with h5py.File(path, "r+") as f:
        x = f["events/x"][()]
        del f["events/x"]
        f.create_dataset("events/x", data=x, chunks=(10_000,), maxshape=(None,),
                         **Blosc())
    with Recording(path) as rec:
        assert rec._chunks is None
        np.testing.assert_array_equal(rec.events(), events)


def test_a_chunk_stored_without_blosc_is_read_as_stored(tmp_path, bulk):
    # HDF5 skips an optional filter that cannot shrink a chunk and marks it in the mask
    events = stream(7)
    path = write(tmp_path / "r.h5", events)
    with h5py.File(path, "r+") as f:
        y = f["events/y"]
        y.id.write_direct_chunk((65_536,), events["y"][65_536:131_072].tobytes(),
                                filter_mask=1)
    with Recording(path) as rec:
        assert rec.h5["events/y"].id.read_direct_chunk((65_536,))[0] == 1
        np.testing.assert_array_equal(rec.events(), events)
        np.testing.assert_array_equal(hdf5_reads(rec, 0, N), events)


def damage(path, column: str, row: int, raw: bytes, filter_mask: int = 0) -> None:
    with h5py.File(path, "r+") as f:
        f[f"events/{column}"].id.write_direct_chunk((row,), raw, filter_mask=filter_mask)


def blosc_bytes(values: np.ndarray) -> bytes:
    import blosc2

    return blosc2.compress(values.tobytes(), typesize=values.itemsize)


@pytest.mark.parametrize("how", ["junk", "truncated", "half a chunk", "unfiltered, short"])
def test_a_damaged_chunk_is_refused_with_its_place(tmp_path, bulk, how):
    events = stream(8)
    path = write(tmp_path / "r.h5", events)
    with h5py.File(path, "r") as f:
        stored = f["events/x"].id.read_direct_chunk((131_072,))[1]
    raw, mask = {
        "junk": (bytes(np.random.default_rng(9).integers(0, 256, 4000, dtype=np.uint8)), 0),
        "truncated": (stored[:len(stored) // 2], 0),
        "half a chunk": (blosc_bytes(events["x"][131_072:131_072 + 32_768]), 0),
        "unfiltered, short": (events["x"][131_072:131_072 + 100].tobytes(), 1),
    }[how]
    damage(path, "x", 131_072, raw, mask)
    with Recording(path) as rec:
        np.testing.assert_array_equal(rec.events(0, 131_072), events[:131_072])
        with pytest.raises(CorruptFileError, match=r"chunk of /events/x at row 131072"):
            rec.events()
        # a failed read leaves no chunk half replaced behind (t's buffer was refilled
        # before x failed: the chunk read before it must be read again)
        np.testing.assert_array_equal(rec.events(65_536, 131_072), events[65_536:131_072])


def test_reads_from_two_threads_at_once_are_each_right(tmp_path, bulk):
    events = stream(11)
    path = write(tmp_path / "r.h5", events)
    errors = []
    with Recording(path) as rec:
        def reader(seed):
            rng = np.random.default_rng(seed)
            for _ in range(30):
                a, b = sorted(rng.integers(0, N + 1, 2))
                if not np.array_equal(rec.events(a, b), events[a:b]):
                    errors.append((a, b))

        threads = [threading.Thread(target=reader, args=(s,)) for s in (12, 13)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert not errors


def test_pack_kernel_equals_numpy_packing():
    rng = np.random.default_rng(14)
    n = 10_000
    t = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, n, dtype=np.int64,
                     endpoint=True)
    t[:2] = np.iinfo(np.int64).min, np.iinfo(np.int64).max
    columns = [("t", t), ("x", rng.integers(0, 65_536, n).astype("<u2")),
               ("y", rng.integers(0, 65_536, n).astype("<u2")),
               ("p", rng.integers(0, 256, n).astype("u1"))]
    expected = np.zeros(n, dtype=EVENT_DTYPE)
    recording._pack(expected, columns)
    for m in (n, 1, 0, 4097):  # the columns may be longer than the rows filled
        got = np.zeros(m, dtype=EVENT_DTYPE)
        values = dict(columns)
        pack_kernel(got, values["t"], values["x"], values["y"], values["p"])
        np.testing.assert_array_equal(got, expected[:m])
    part = np.zeros(n, dtype=EVENT_DTYPE)
    recording._pack_compiled(part[100:200], [(k, v[:100]) for k, v in columns])
    np.testing.assert_array_equal(part[100:200], expected[:100])
    untouched = np.concatenate([part[:100], part[200:]])
    np.testing.assert_array_equal(untouched, np.zeros(len(untouched), dtype=EVENT_DTYPE))


@settings(max_examples=20, deadline=None)
@given(data=st.data())
def test_damaged_bytes_give_events_or_a_corrupt_file_error(tmp_path_factory, data):
    events = stream(15, 140_000)
    path = write(tmp_path_factory.mktemp("bytes") / "r.h5", events)
    raw = bytearray(path.read_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(len(raw) // 8, len(raw) - 1))  # mostly chunk bytes
        junk = data.draw(st.binary(min_size=1, max_size=64))
        raw[at:at + len(junk)] = junk
    path.write_bytes(bytes(raw))
    with (mock.patch.object(recording, "BULK_EVENTS", 1000),  # no fixtures under @given
          mock.patch.object(recording, "COMPILED_IO", True)):
        try:
            rec = Recording(path)
        except EventkitError:
            return
        with rec:
            for a in (0, 65_536):
                try:
                    back = rec.events(a)
                except CorruptFileError:
                    continue
                assert back.dtype == EVENT_DTYPE and len(back) == len(rec) - a


def written(path, events, parts: int) -> dict[str, np.ndarray]:
    with RecordingWriter(path, width=128, height=128, source="test") as w:
        for part in np.array_split(events, parts):
            w.append(part)
    with h5py.File(path, "r") as f:
        return {name: f[name][()] for name in ("events/t", "events/x", "events/y",
                                                "events/p", "ms_to_idx", "t_offset")}


def test_bulk_appends_write_what_numpy_appends_write(tmp_path, monkeypatch):
    events = stream(16)
    events["t"] += 10**15  # an offset of its own
    numpy_path = written(tmp_path / "a.h5", events, 7)
    monkeypatch.setattr(recording, "BULK_EVENTS", 1000)
    monkeypatch.setattr(recording, "COMPILED_IO", True)
    bulk_path = written(tmp_path / "b.h5", events, 7)
    assert numpy_path.keys() == bulk_path.keys()
    for name, values in numpy_path.items():
        np.testing.assert_array_equal(bulk_path[name], values, err_msg=name)
    np.testing.assert_array_equal(bulk_path["events/t"], events["t"] - events["t"][0])


@pytest.mark.parametrize("bulk", [False, True], ids=["numpy", "bulk"])
def test_bulk_appends_refuse_what_numpy_appends_refuse(tmp_path, monkeypatch, bulk):
    if bulk:
        monkeypatch.setattr(recording, "BULK_EVENTS", 1000)
        monkeypatch.setattr(recording, "COMPILED_IO", True)
    events = stream(17, 5000)
    events["t"][3001] = events["t"][3000] - 1
    with pytest.raises(NonMonotonicTimestampsError, match="at event index 3001 ") as e:
        written(tmp_path / "a.h5", events, 1)
    assert e.value.index == 3001
    events = stream(18, 5000)
    events["y"][4321] = 128
    with pytest.raises(OutOfBoundsError, match=r"event index 4321 at \(x=\d+, y=128\)"):
        written(tmp_path / "b.h5", events, 1)
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_unpack_kernel_equals_numpy_unpacking():
    rng = np.random.default_rng(19)
    n = 5000
    events = np.zeros(n, dtype=EVENT_DTYPE)
    events["t"] = np.sort(rng.integers(-2**62, 2**62, n))
    events["x"] = rng.integers(0, 65_536, n)
    events["y"] = rng.integers(0, 65_536, n)
    events["p"] = rng.integers(0, 256, n)
    events["x"][17], events["y"][4000] = 65_535, 65_535
    for t_offset, chosen in ((0, events), (-2**62, events), (12345, events[::3]),
                             (0, events[:1]), (0, events[:0])):
        columns = [np.full(len(chosen), 7, dtype=EVENT_DTYPE[name]) for name in "txyp"]
        found = unpack_kernel(chosen, t_offset, *columns)
        np.testing.assert_array_equal(columns[0], chosen["t"] - t_offset)
        for name, values in zip("xyp", columns[1:], strict=True):
            np.testing.assert_array_equal(values, chosen[name])
        assert found == (False, int(chosen["x"].max(initial=0)), int(chosen["y"].max(initial=0)))
    shuffled = events.copy()
    shuffled["t"][2500], shuffled["t"][2501] = shuffled["t"][2501], shuffled["t"][2500] - 1
    columns = [np.empty(n, dtype=EVENT_DTYPE[name]) for name in "txyp"]
    assert unpack_kernel(shuffled, 0, *columns)[0]

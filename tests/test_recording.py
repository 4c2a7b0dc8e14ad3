"""The recording format: writer/reader round trips, ms_to_idx, DSEC compatibility, crashes."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eventkit.errors import (
    NonMonotonicTimestampsError,
    NotARecordingError,
    OutOfBoundsError,
    OutputExistsError,
)
from eventkit.events import EVENT_DTYPE, make_events
from eventkit.io.recording import Recording, RecordingWriter


def random_stream(rng, n, *, t0=0, max_gap=3000, width=128, height=128):
    t = t0 + np.cumsum(rng.integers(0, max_gap, n))
    return make_events(t, rng.integers(0, width, n), rng.integers(0, height, n),
                       rng.integers(0, 2, n))


def write(path, events, *, chunks=1, **kw):
    kw.setdefault("t_offset", 0)
    with RecordingWriter(path, width=128, height=128, source="test", **kw) as w:
        for part in np.array_split(events, chunks):
            w.append(part)
    return path


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 3000),
       chunks=st.integers(1, 7), t0=st.integers(0, 5_000_000))
def test_round_trip_random_streams(tmp_path_factory, seed, n, chunks, t0):
    rng = np.random.default_rng(seed)
    events = random_stream(rng, n, t0=t0)
    path = write(tmp_path_factory.mktemp("rt") / "r.h5", events, chunks=chunks, t_offset=None)
    with Recording(path) as rec:
        back = rec.events()
        assert len(rec) == n and rec.complete
        np.testing.assert_array_equal(back["x"], events["x"])
        np.testing.assert_array_equal(back["p"], events["p"])
        # t_offset defaults to the first event: stored times start at 0
        np.testing.assert_array_equal(back["t"] + rec.t_offset, events["t"])
        assert_ms_to_idx_invariants(rec.h5)


def assert_ms_to_idx_invariants(h5):
    t = h5["events/t"][()]
    assert h5["ms_to_idx"].dtype == np.uint64
    ms = h5["ms_to_idx"][()].astype(np.int64)
    n = len(t)
    assert ms[0] == 0 and ms[-1] == n
    assert np.all(np.diff(ms) >= 0)
    # the definition, entry by entry: first index with t >= k*1000
    expected = np.searchsorted(t, np.arange(len(ms)) * 1000, side="left")
    np.testing.assert_array_equal(ms, expected)
    # it covers the last event: ceil((t_last+1)/1000) is a valid index
    if n:
        assert len(ms) - 1 == t[-1] // 1000 + 1


def test_chunked_writes_equal_one_write(tmp_path):
    events = random_stream(np.random.default_rng(1), 20_000)
    one = write(tmp_path / "one.h5", events)
    many = write(tmp_path / "many.h5", events, chunks=37)
    with h5py.File(one) as a, h5py.File(many) as b:
        for name in ("events/t", "events/x", "events/y", "events/p", "ms_to_idx"):
            np.testing.assert_array_equal(a[name][()], b[name][()])


def dsec_get_events(h5, t_start_us, t_end_us):
    """DSEC's EventSlicer.get_events logic, restated: conservative ms window, then exact."""
    t_offset = int(h5["t_offset"][()])
    ms_to_idx = h5["ms_to_idx"][()]
    t_start_us -= t_offset
    t_end_us -= t_offset
    start_ms, end_ms = math.floor(t_start_us / 1000), math.ceil(t_end_us / 1000)
    if end_ms >= ms_to_idx.size:
        return None
    lo, hi = int(ms_to_idx[start_ms]), int(ms_to_idx[end_ms])
    t = h5["events/t"][lo:hi]
    i0 = lo + np.searchsorted(t, t_start_us, side="left")
    i1 = lo + np.searchsorted(t, t_end_us, side="left")
    return {k: h5[f"events/{k}"][i0:i1] for k in "txyp"}


def test_dsec_event_slicer_reads_our_files(tmp_path):
    events = random_stream(np.random.default_rng(2), 5000, t0=1_000_000)
    path = write(tmp_path / "r.h5", events, t_offset=None)
    t_first, t_last = int(events["t"][0]), int(events["t"][-1])
    rng = np.random.default_rng(3)
    with h5py.File(path) as h5:
        for _ in range(50):
            a, b = sorted(rng.integers(t_first, t_last + 2, 2))
            if a == b:
                continue
            got = dsec_get_events(h5, int(a), int(b))
            assert got is not None, (a, b)
            mask = (events["t"] >= a) & (events["t"] < b)
            np.testing.assert_array_equal(got["t"] + int(h5["t_offset"][()]), events["t"][mask])
            np.testing.assert_array_equal(got["x"], events["x"][mask])
        # the whole span, up to one past the last event, is addressable
        assert len(dsec_get_events(h5, t_first, t_last + 1)["t"]) == len(events)


def test_time_windows_and_chunks_cover_the_stream(tmp_path):
    events = random_stream(np.random.default_rng(4), 30_000)
    with Recording(write(tmp_path / "r.h5", events)) as rec:
        windows = list(rec.iter_time_windows(50_000))
        assert all(np.all((w["t"] >= s) & (w["t"] < s + 50_000)) for s, w in windows)
        starts = [s for s, _ in windows]
        assert starts == list(range(0, int(events["t"][-1]) + 1, 50_000))
        whole = np.concatenate([w for _, w in windows])
        np.testing.assert_array_equal(whole, events)
        np.testing.assert_array_equal(np.concatenate(list(rec.iter_chunks(7777))), events)
        t0, t1 = 123_456, 2_345_678
        mask = (events["t"] >= t0) & (events["t"] < t1)
        np.testing.assert_array_equal(rec.time_window(t0, t1), events[mask])


def test_reader_returns_tonic_compatible_structured_arrays(tmp_path):
    events = random_stream(np.random.default_rng(5), 100)
    with Recording(write(tmp_path / "r.h5", events)) as rec:
        back = rec.events()
    # tonic's transforms index events by these field names and expect integer t in us
    assert set(back.dtype.names) == {"t", "x", "y", "p"}
    assert back.dtype == EVENT_DTYPE
    assert back.dtype["t"] == np.int64 and np.issubdtype(back.dtype["x"], np.integer)
    # what tonic.transforms.TimeJitter/Denoise do: field access and sorting by t
    assert np.all(np.diff(back["t"]) >= 0) and back[["x", "y"]].shape == (100,)


def test_writer_refuses_decreasing_times_with_the_global_index(tmp_path):
    events = random_stream(np.random.default_rng(6), 1000)
    w = RecordingWriter(tmp_path / "r.h5", width=128, height=128, source="test", t_offset=0)
    w.append(events[:600])
    bad = events[600:].copy()
    bad["t"][10] = 0
    with pytest.raises(NonMonotonicTimestampsError) as info:
        w.append(bad)
    assert info.value.index == 610 and "610" in str(info.value)
    w.discard()
    assert not any(tmp_path.iterdir())


def test_writer_refuses_events_outside_the_sensor(tmp_path):
    events = make_events([1, 2], [5, 128], [3, 3], [1, 1])
    with pytest.raises(OutOfBoundsError, match="index 1"):
        write(tmp_path / "r.h5", events)
    assert not any(tmp_path.iterdir())


def test_existing_output_is_refused_unless_forced(tmp_path):
    path = write(tmp_path / "r.h5", random_stream(np.random.default_rng(7), 10))
    with pytest.raises(OutputExistsError, match="--force"):
        write(path, random_stream(np.random.default_rng(7), 10))
    write(path, random_stream(np.random.default_rng(7), 20), force=True)
    with Recording(path) as rec:
        assert len(rec) == 20


def test_not_a_recording_names_the_missing_dataset(tmp_path):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs["eventkit_schema"] = 1
        h5.attrs["sensor_width"] = h5.attrs["sensor_height"] = 128
        h5["events/t"] = np.zeros(1, np.int64)
    with pytest.raises(NotARecordingError, match="/events/x"):
        Recording(path)


def test_killed_writer_leaves_a_readable_partial_file(tmp_path):
    """SIGKILL-like death (os._exit) after a flush: the .partial file opens, complete=False."""
    path = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import os, numpy as np
        from eventkit.events import make_events
        from eventkit.io.recording import RecordingWriter
        w = RecordingWriter({str(path)!r}, width=128, height=128, source="test",
                            t_offset=0, flush_interval_s=0.0)
        for k in range(5):
            t = np.arange(1000) + k * 1000
            w.append(make_events(t, t % 128, t % 100, t % 2))
        os._exit(9)
    """)
    subprocess.run([sys.executable, "-c", script], check=False)
    partial = path.with_name(path.name + ".partial")
    assert not path.exists() and partial.exists()
    with Recording(partial) as rec:
        assert not rec.complete and len(rec) == 5000
        assert len(rec.time_window(1000, 2000)) == 1000
        assert len(rec.time_window(4500, 10_000)) == 500


# --- the I/O paths: blocks, earlier defaults, other column dtypes ---------------------------

def test_reads_and_writes_cut_into_blocks_give_the_same_events(tmp_path, monkeypatch):
    import eventkit.io.recording as recording

    monkeypatch.setattr(recording, "UNPACK_ROWS", 113)
    monkeypatch.setattr(recording, "READ_BLOCK", 1000)
    monkeypatch.setattr(recording, "PACK_ROWS", 97)
    events = random_stream(np.random.default_rng(8), 20_000, t0=777)
    path = write(tmp_path / "r.h5", events, chunks=9, t_offset=None)
    rng = np.random.default_rng(9)
    with Recording(path) as rec:
        np.testing.assert_array_equal(rec.events()["t"] + rec.t_offset, events["t"])
        for _ in range(30):
            a, b = sorted(rng.integers(0, 20_001, 2))
            back = rec.events(a, b)
            np.testing.assert_array_equal(back[["x", "y", "p"]], events[a:b][["x", "y", "p"]])
            np.testing.assert_array_equal(back["t"] + rec.t_offset, events["t"][a:b])
        assert_ms_to_idx_invariants(rec.h5)


def test_a_decrease_across_appends_and_a_time_before_the_offset_are_refused(tmp_path):
    w = RecordingWriter(tmp_path / "r.h5", width=128, height=128, source="test", t_offset=500)
    w.append(make_events([600, 700], [1, 2], [1, 2], [0, 1]))
    with pytest.raises(NonMonotonicTimestampsError, match="index 2 "):
        w.append(make_events([650, 800], [1, 2], [1, 2], [0, 1]))
    with pytest.raises(Exception, match="lies before t_offset 500"):
        RecordingWriter(tmp_path / "s.h5", width=8, height=8, source="test",
                        t_offset=500).append(make_events([400], [1], [1], [1]))
    w.discard()


def _write_by_hand(path, events, blosc, dtypes=None):
    """A recording written with h5py directly: the layout, with given compression/dtypes."""
    from eventkit.io.schema import RecordingMeta, ms_to_idx_entries

    meta = RecordingMeta(sensor_width=128, sensor_height=128, source="test",
                         created_by="eventkit 0.1.0", complete=True)
    t = events["t"].astype(np.int64)
    with h5py.File(path, "w") as f:
        f.attrs.update(meta.to_attrs())
        for name in "txyp":
            values = t if name == "t" else events[name]
            if dtypes and name in dtypes:
                values = values.astype(dtypes[name])
            f.create_dataset(f"events/{name}", data=values, chunks=(65536,),
                             maxshape=(None,), **blosc)
        last = int(t[-1]) // 1000
        f["ms_to_idx"] = np.append(ms_to_idx_entries(t, 0, last, 0), len(t)).astype("<u8")
        f["t_offset"] = np.int64(0)
    return path


def test_files_written_with_the_earlier_defaults_read_as_before(tmp_path):
    # eventkit 0.1.0 wrote every column Blosc-LZ4 level 5 with byte shuffle
    from hdf5plugin import Blosc

    events = random_stream(np.random.default_rng(10), 150_000)
    old = _write_by_hand(tmp_path / "old.h5", events, Blosc("lz4", 5, Blosc.SHUFFLE))
    new = write(tmp_path / "new.h5", events, chunks=3)
    for path in (old, new):
        with Recording(path) as rec:
            np.testing.assert_array_equal(rec.events(), events)
            np.testing.assert_array_equal(np.concatenate(list(rec.iter_chunks(40_000))), events)
            np.testing.assert_array_equal(rec.time_window(100_000, 900_000),
                                          events[(events["t"] >= 100_000)
                                                 & (events["t"] < 900_000)])


def test_columns_of_other_integer_dtypes_read_as_event_dtype(tmp_path):
    from hdf5plugin import Blosc

    events = random_stream(np.random.default_rng(11), 5000, width=100, height=100)
    path = _write_by_hand(tmp_path / "r.h5", events, Blosc("zstd", 1, Blosc.SHUFFLE),
                          dtypes={"t": "<u4", "x": "u1", "y": "<i4", "p": "?"})
    with Recording(path) as rec:
        back = rec.events()
    assert back.dtype == EVENT_DTYPE
    np.testing.assert_array_equal(back, events)

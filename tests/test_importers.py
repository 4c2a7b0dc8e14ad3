"""Importers: real recordings reproduce their published counts, synthetic files round-trip.

Expected values come from outside the importers: the counts of $EVENTKIT_TEST_DATA/README.md, and
files written here with independent code (np.savetxt, h5py, faery's encoders, a hand-packed
AEDAT 2.0 writer that follows jAER's and v2e's layouts).
"""

from __future__ import annotations

import pathlib
import pickle
import shutil

import faery
import h5py
import hdf5plugin
import numpy as np
import pytest

from eventkit.errors import (
    CorruptFileError,
    EventkitError,
    MissingSensorSizeError,
    NotARecordingError,
    OutOfBoundsError,
    SchemaVersionError,
    UnsupportedFormatError,
)
from eventkit.events import EVENT_DTYPE, check_bounds
from eventkit.io.importers import FORMATS, EventSource, detect_format, open_source

# --------------------------------------------------------------------------------------------
# helpers (independent of the code under test)
# --------------------------------------------------------------------------------------------


def read_all(path, **kwargs) -> tuple[EventSource, np.ndarray]:
    """Open ``path`` and concatenate its chunks."""
    src = open_source(path, **kwargs)
    chunks = list(src.chunks())
    events = np.concatenate(chunks) if chunks else np.empty(0, EVENT_DTYPE)
    return src, events


def synthetic(n=3000, width=320, height=240, seed=0, t0=1_000_000) -> np.ndarray:
    """Random events with increasing timestamps."""
    rng = np.random.default_rng(seed)
    ev = np.empty(n, dtype=EVENT_DTYPE)
    ev["t"] = t0 + np.cumsum(rng.integers(0, 50, n))
    ev["x"] = rng.integers(0, width, n)
    ev["y"] = rng.integers(0, height, n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


def write_aedat2(path, addresses, timestamps, chip="ch.unizh.ini.jaer.chip.retina.DVS128"):
    """Write an AEDAT 2.0 file: CRLF '#' header, then big-endian int32 (address, timestamp)."""
    header = "#!AER-DAT2.0\r\n# This is a raw AE data file - do not edit\r\n"
    if chip is not None:
        header += f"# AEChip: {chip}\r\n"
    records = np.empty((len(addresses), 2), dtype=">u4")
    records[:, 0] = np.asarray(addresses, dtype=np.uint64).astype(np.uint32)
    records[:, 1] = np.asarray(timestamps, dtype=np.int64).astype(np.int32).view(np.uint32)
    path.write_bytes(header.encode() + records.tobytes())
    return path


def to_faery(ev: np.ndarray) -> np.ndarray:
    out = np.zeros(len(ev), dtype=faery.EVENTS_DTYPE)
    out["t"], out["x"], out["y"], out["on"] = ev["t"], ev["x"], ev["y"], ev["p"] == 1
    return out


def assert_events_equal(got: np.ndarray, expected: np.ndarray) -> None:
    assert got.dtype == EVENT_DTYPE
    assert len(got) == len(expected)
    for f in "txyp":
        np.testing.assert_array_equal(got[f], expected[f], err_msg=f"field {f}")


# --------------------------------------------------------------------------------------------
# real recordings ($EVENTKIT_TEST_DATA/README.md)
# --------------------------------------------------------------------------------------------

REAL = [
    # file, format, kwargs, events, width, height, span in s (rounded as in the README)
    ("dvs128_pen_sweeps.aedat", "aedat2", {}, 370_039, 128, 128, (23.50, 2)),
    ("davis240_translating_boxes.aedat", "aedat2", {}, 162_771, 240, 180, (2.07, 2)),
    ("dvxplorer_person.aedat4", "aedat4", {}, 111_954, 320, 240, (0.59, 2)),
    # The RAW header has no size; 1280x720 is the README's (faery's default); see below.
    ("prophesee_sparklers_evt2.raw", "evt2", {"width": 1280, "height": 720}, 521_252, 1280,
     720, (0.096, 3)),
]


@pytest.mark.parametrize("name, fmt, kwargs, n, width, height, span", REAL,
                         ids=[r[0] for r in REAL])
def test_real_recording_matches_readme(shared_data, name, fmt, kwargs, n, width, height, span):
    src, ev = read_all(shared_data / name, **kwargs)
    assert src.format == fmt
    assert (src.width, src.height) == (width, height)
    assert len(ev) == n
    assert src.num_events in (None, n)
    assert round((int(ev["t"][-1]) - int(ev["t"][0])) / 1e6, span[1]) == span[0]
    check_bounds(ev, src.width, src.height)
    assert set(np.unique(ev["p"]).tolist()) == {0, 1}


def test_davis_skipped_records_are_counted(shared_data):
    src = open_source(shared_data / "davis240_translating_boxes.aedat")
    assert src.extra["chip"] == "eu.seebetter.ini.chips.davis.DAVIS240C"
    assert src.extra["records"] == 196_608
    skipped = src.extra["skipped_records"]
    assert sum(skipped.values()) == 196_608 - 162_771
    assert skipped == {"aps": 0, "imu": 196_608 - 162_771, "special": 0}


def test_dvs128_header_facts(shared_data):
    src = open_source(shared_data / "dvs128_pen_sweeps.aedat")
    assert src.extra["chip"] == "ch.unizh.ini.jaer.chip.retina.DVS128"
    assert src.extra["layout"] == "dvs128"
    assert src.extra["skipped_records"] == {"special": 0}


def test_aedat4_extra_counts_other_tracks(shared_data):
    src = open_source(shared_data / "dvxplorer_person.aedat4")
    assert src.extra["camera"].startswith("DVXplorer")
    assert src.extra["records"]["events"] == 111_954
    assert "events" not in src.extra["skipped_records"]


def test_sparklers_raw_size_comes_from_its_plugin_name(shared_data, tmp_path):
    path = shared_data / "prophesee_sparklers_evt2.raw"
    # No geometry: the header names the camera (a Gen3 VGA sensor), whose events fill
    # exactly 640x480; --width/--height replace a size inferred from a name.
    src, ev = read_all(path)
    assert (src.width, src.height) == (640, 480)
    assert src.extra["size_from"] == "plugin_name hal_plugin_gen3_fx3 (Prophesee Gen3.0 VGA)"
    assert (int(ev["x"].max()), int(ev["y"].max())) == (639, 479)
    assert src.extra["header"]["plugin_name"] == "hal_plugin_gen3_fx3"
    assert src.extra["decoded"]["events"] == 521_252
    big = open_source(path, width=1280, height=720)
    assert (big.width, big.height, big.extra["size_from"]) == (1280, 720, "--width/--height")
    # A camera not in the table keeps the one-line request for the size.
    unknown = tmp_path / "unknown.raw"
    data = path.read_bytes().replace(b"hal_plugin_gen3_fx3", b"hal_plugin_other_x").replace(
        b"% system_ID 21", b"% system_ID 99")
    unknown.write_bytes(data)
    error = raises(MissingSensorSizeError, unknown, match="--width/--height")
    assert "hal_plugin_other_x" in str(error) and "\n" not in str(error)


@pytest.mark.parametrize("name, fmt", [(r[0], r[1]) for r in REAL])
def test_detection_uses_content_not_extension(shared_data, tmp_path, name, fmt):
    wrong = {"aedat2": ".raw", "aedat4": ".txt", "evt2": ".aedat"}[fmt]
    copy = tmp_path / f"recording{wrong}"
    shutil.copyfile(shared_data / name, copy)
    assert detect_format(copy) == fmt


@pytest.mark.parametrize("name, kwargs", [(r[0], r[2]) for r in REAL])
def test_real_chunking_is_invariant(shared_data, name, kwargs):
    small = open_source(shared_data / name, chunk_size=1000, **kwargs)
    lengths = [len(c) for c in small.chunks()]
    assert max(lengths) == 1000 and all(k == 1000 for k in lengths[:-1])
    _, whole = read_all(shared_data / name, chunk_size=10**7, **kwargs)
    assert_events_equal(np.concatenate(list(small.chunks())), whole)


# --------------------------------------------------------------------------------------------
# AEDAT 2.0 address decoding on hand-built records
# --------------------------------------------------------------------------------------------


def test_dvs128_address_bits(tmp_path):
    # (raw x, raw y, bit 0) -> expected (x, y, p): x and y mirrored, bit 0 clear is ON.
    raw = [(0, 0, 0), (5, 10, 1), (127, 127, 0), (64, 3, 1)]
    addresses = [(y << 8) | (x << 1) | b for x, y, b in raw]
    addresses.insert(2, 0x8000)  # external sync event: skipped
    path = write_aedat2(tmp_path / "dvs128.aedat", addresses, [10, 20, 25, 30, 40])
    src, ev = read_all(path)
    assert (src.width, src.height) == (128, 128)
    assert ev["t"].tolist() == [10, 20, 30, 40]
    assert ev["x"].tolist() == [127, 122, 0, 63]
    assert ev["y"].tolist() == [127, 117, 0, 124]
    assert ev["p"].tolist() == [1, 0, 1, 0]
    assert src.extra["skipped_records"] == {"special": 1}


def test_davis_address_bits(tmp_path):
    w, h = 240, 180

    def dvs(x, y, p):
        return (y << 22) | (x << 12) | (p << 11)

    addresses = [
        dvs(0, 0, 1),             # -> (239, 179, ON)
        dvs(10, 20, 0),           # -> (229, 159, OFF)
        (1 << 31) | dvs(3, 4, 0),  # APS sample
        (1 << 31) | (3 << 10),    # IMU sample
        dvs(1, 1, 0) | (1 << 10),  # special (external input) event
        dvs(239, 179, 1),         # -> (0, 0, ON)
    ]
    path = write_aedat2(tmp_path / "davis.aedat", addresses, range(6),
                        chip="eu.seebetter.ini.chips.davis.DAVIS240C")
    src, ev = read_all(path)
    assert (src.width, src.height) == (w, h)
    assert ev["t"].tolist() == [0, 1, 5]
    assert ev["x"].tolist() == [239, 229, 0]
    assert ev["y"].tolist() == [179, 159, 0]
    assert ev["p"].tolist() == [1, 0, 1]
    assert src.extra["skipped_records"] == {"aps": 1, "imu": 1, "special": 1}
    assert src.num_events == 3


def test_v2e_written_aedat2_round_trips(tmp_path):
    """A file written the way v2e's AEDat2Output writes it (no AEChip line) reads back."""
    w, h = 346, 260
    ev = synthetic(500, w, h)
    # v2e: x -> sizex-1-x, y -> sizey-1-y, polarity at bit 11, x at 12, y at 22.
    raw = ((w - 1 - ev["x"].astype(np.int64)) << 12) | ((h - 1 - ev["y"].astype(np.int64)) << 22) \
        | (ev["p"].astype(np.int64) << 11)
    path = write_aedat2(tmp_path / "v2e.aedat", raw, ev["t"], chip=None)
    with pytest.raises(MissingSensorSizeError, match="AEChip"):
        open_source(path)
    src, got = read_all(path, width=w, height=h)
    assert src.extra["layout"] == "davis"
    assert_events_equal(got, ev)


def test_aedat2_timestamp_wraparound_is_unwrapped(tmp_path):
    t = [2**31 - 10, 2**31 - 1, -(2**31) + 5, -(2**31) + 6]  # int32 wraps after the 2nd
    path = write_aedat2(tmp_path / "wrap.aedat", [0, 2, 4, 6], t)
    for chunk_size in (1, 3, 100):
        src, ev = read_all(path, chunk_size=chunk_size)
        assert ev["t"].tolist() == [2**31 - 10, 2**31 - 1, 2**31 + 5, 2**31 + 6]
    assert src.extra["timestamp_wraps"] == 1


def test_aedat2_small_backward_jump_is_not_a_wrap(tmp_path):
    path = write_aedat2(tmp_path / "reset.aedat", [0, 2, 4], [1000, 5, 6])
    _, ev = read_all(path)
    assert ev["t"].tolist() == [1000, 5, 6]  # left for the converter's monotonicity check


# --------------------------------------------------------------------------------------------
# round trips of synthetic files
# --------------------------------------------------------------------------------------------


def test_txt_round_trip_with_size_line(tmp_path):
    ev = synthetic(2500, 240, 180)
    ev["t"][:3] = [3, 4, 1_000_001]
    ev["t"].sort()
    rows = np.column_stack([ev["t"] / 1e6, ev["x"], ev["y"], ev["p"]])
    path = tmp_path / "events.txt"
    np.savetxt(path, rows, fmt=["%.6f", "%d", "%d", "%d"], header="240 180", comments="")
    src, got = read_all(path, chunk_size=700)
    assert (src.width, src.height) == (240, 180)
    assert got["t"][0] == 3  # 0.000003 s is 3 us, not 2
    assert_events_equal(got, ev)


def test_txt_plus_minus_one_polarity_and_no_size_line(tmp_path):
    ev = synthetic(100)
    rows = np.column_stack([ev["t"] / 1e6, ev["x"], ev["y"], 2 * ev["p"].astype(int) - 1])
    path = tmp_path / "events.txt"
    np.savetxt(path, rows, fmt=["%.6f", "%d", "%d", "%+d"])
    with pytest.raises(MissingSensorSizeError, match="--width/--height"):
        open_source(path)
    src, got = read_all(path, width=320, height=240)
    assert_events_equal(got, ev)


def test_txt_rounds_epoch_seconds_exactly(tmp_path):
    path = tmp_path / "epoch.txt"
    path.write_text("1700000000.123457 1 2 1\n1700000000.1234575 1 2 0\n0.0000025 0 0 1\n")
    _, got = read_all(path, width=8, height=8)
    assert got["t"].tolist() == [1_700_000_000_123_457, 1_700_000_000_123_458, 2]


@pytest.mark.parametrize("order", [("t", "x", "y", "p"), ("p", "y", "extra", "t", "x")])
def test_npy_structured_round_trip(tmp_path, order):
    ev = synthetic(2000)
    types = {"t": "<i8", "x": "<u2", "y": "<i4", "p": "i1", "extra": "<f4"}
    arr = np.zeros(len(ev), dtype=[(f, types[f]) for f in order])
    for f in "txy":
        arr[f] = ev[f]
    arr["p"] = 2 * ev["p"].astype(np.int8) - 1  # tonic-style -1/+1
    path = tmp_path / "events.npy"
    np.save(path, arr)
    src, got = read_all(path, width=320, height=240, chunk_size=333)
    assert src.num_events == 2000 and src.extra["layout"] == "structured"
    assert_events_equal(got, ev)


def test_npy_columns_round_trip(tmp_path):
    ev = synthetic(1500)
    path = tmp_path / "cols.npy"
    np.save(path, np.column_stack([ev[f].astype(np.int64) for f in "txyp"]))
    src, got = read_all(path, width=320, height=240)
    assert src.extra["layout"] == "columns"
    assert_events_equal(got, ev)


def write_dsec(path, ev, t_offset):
    """Write a DSEC-layout events.h5 as DSEC does (Blosc-compressed, t relative to offset)."""
    blosc = hdf5plugin.Blosc(cname="zstd", clevel=1)
    with h5py.File(path, "w") as f:
        f.create_dataset("events/t", data=(ev["t"] - t_offset).astype(np.uint32), **blosc)
        f.create_dataset("events/x", data=ev["x"], **blosc)
        f.create_dataset("events/y", data=ev["y"], **blosc)
        f.create_dataset("events/p", data=ev["p"], **blosc)
        ms = np.searchsorted(ev["t"] - t_offset, np.arange(0, 1 + (ev["t"][-1] - t_offset)
                                                           // 1000) * 1000)
        f.create_dataset("ms_to_idx", data=ms.astype(np.uint64))
        f.create_dataset("t_offset", data=np.int64(t_offset))
    return path


def test_dsec_round_trip_adds_t_offset(tmp_path):
    ev = synthetic(4000, 640, 480, t0=50_000_000_000)
    path = write_dsec(tmp_path / "events.h5", ev, t_offset=49_999_000_000)
    assert detect_format(path) == "dsec"
    with pytest.raises(MissingSensorSizeError, match="640x480") as info:
        open_source(path)
    assert str(path) in str(info.value)
    src, got = read_all(path, width=640, height=480, chunk_size=999)
    assert src.extra == {"t_offset": 49_999_000_000, "ms_to_idx": True}
    assert_events_equal(got, ev)


def test_v2e_h5_round_trip_size_from_frames(tmp_path):
    ev = synthetic(3000, 346, 260, t0=0)
    path = tmp_path / "v2e-dvs-events.h5"
    with h5py.File(path, "w") as f:  # as v2ecore/emulator.py creates it
        ds = f.create_dataset("events", shape=(0, 4), maxshape=(None, 4), dtype="uint32",
                              compression="gzip")
        rows = np.column_stack([ev[k].astype(np.uint32) for k in "txyp"])
        ds.resize(len(rows), axis=0)
        ds[:] = rows
        f.create_dataset("frame", shape=(5, 260, 346), dtype="uint8")
    assert detect_format(path) == "v2e"
    src, got = read_all(path, chunk_size=1000)
    assert (src.width, src.height) == (346, 260)
    assert src.extra == {"dataset": "events", "frames": 5}
    assert_events_equal(got, ev)


def test_v2e_legacy_dataset_name(tmp_path):
    ev = synthetic(100, 240, 180, t0=0)
    path = tmp_path / "old.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("event", data=np.column_stack([ev[k].astype(np.uint32) for k in "txyp"]))
    src, got = read_all(path, width=240, height=180)
    assert src.format == "v2e"
    assert_events_equal(got, ev)


def write_recording(path, ev, t_offset, schema=1, width=128, height=128):
    with h5py.File(path, "w") as f:
        f.attrs.update(eventkit_schema=schema, sensor_width=width, sensor_height=height,
                       source="sim", complete=True)
        for k in "txyp":
            f.create_dataset(f"events/{k}", data=ev[k] - (t_offset if k == "t" else 0))
        f.create_dataset("t_offset", data=np.int64(t_offset))
        f.create_dataset("ms_to_idx", data=np.zeros(1, np.uint64))
    return path


def test_eventkit_recording_round_trip(tmp_path):
    ev = synthetic(1200, 128, 128, t0=10_000)
    path = write_recording(tmp_path / "rec.h5", ev, t_offset=7_000)
    assert detect_format(path) == "eventkit"
    src, got = read_all(path)
    assert (src.width, src.height) == (128, 128)
    assert src.extra["source"] == "sim" and src.extra["complete"] is True
    assert_events_equal(got, ev)


@pytest.mark.parametrize("version", ["evt3", "evt2"])
def test_evt_round_trip_through_faery_encoder(tmp_path, version):
    # faery writes lone EVT 3.0 vector words (VECT_12 / VECT_8), read word by word as the
    # format page describes them.
    ev = synthetic(5000, 320, 240)
    run = slice(1000, 1300)  # one row at one time and polarity: faery writes vectors
    ev["t"][run], ev["x"][run], ev["y"][run], ev["p"][run] = ev["t"][1000], np.arange(300), 7, 1
    path = tmp_path / f"{version}.raw"
    faery.events_stream_from_array(to_faery(ev), dimensions=(320, 240)).to_file(
        path, version=version)
    assert detect_format(path) == version
    src, got = read_all(path, chunk_size=1234)
    assert (src.format, src.width, src.height) == (version, 320, 240)
    assert_events_equal(got, ev)


def test_aedat4_round_trip_through_faery_encoder(tmp_path):
    ev = synthetic(4000, 346, 260)
    path = tmp_path / "out.aedat4"
    faery.events_stream_from_array(to_faery(ev), dimensions=(346, 260)).to_file(path)
    src, got = read_all(path, chunk_size=1000)
    assert (src.width, src.height, src.num_events) == (346, 260, 4000)
    assert_events_equal(got, ev)


def test_synthetic_chunking_is_invariant(tmp_path):
    ev = synthetic(5003)
    path = tmp_path / "c.npy"
    np.save(path, ev)
    small = [len(c) for c in open_source(path, width=320, height=240, chunk_size=1000).chunks()]
    assert small == [1000] * 5 + [3]
    _, whole = read_all(path, width=320, height=240, chunk_size=10**7)
    assert_events_equal(whole, ev)


def test_source_pickles_and_rereads(tmp_path):
    ev = synthetic(50)
    path = tmp_path / "p.npy"
    np.save(path, ev)
    src = open_source(path, width=320, height=240)
    clone = pickle.loads(pickle.dumps(src))
    assert_events_equal(np.concatenate(list(clone.chunks())), ev)
    assert_events_equal(np.concatenate(list(src.chunks())), ev)  # a second pass


# --------------------------------------------------------------------------------------------
# bad input: the right error class, a message naming the file
# --------------------------------------------------------------------------------------------


def raises(cls, path, match=None, **kwargs):
    """Assert ``open_source(path)`` and reading it raises ``cls`` naming ``path``."""
    with pytest.raises(cls, match=match) as info:
        src = open_source(path, **kwargs)
        for _ in src.chunks():
            pass
    assert str(path) in str(info.value)
    return info.value


def test_unknown_format(tmp_path):
    path = tmp_path / "noise.aedat"
    path.write_bytes(np.random.default_rng(0).bytes(4000).replace(b"#", b"x"))
    err = raises(UnsupportedFormatError, path)
    assert all(f in str(err) for f in FORMATS)
    with pytest.raises(UnsupportedFormatError, match="aedat2"):
        detect_format(path)


def test_unknown_format_name(tmp_path):
    path = tmp_path / "e.npy"
    np.save(path, synthetic(3))
    raises(UnsupportedFormatError, path, match="'mp4'", format="mp4")


def test_aedat31_is_refused(tmp_path):
    path = tmp_path / "dvs.aedat"
    path.write_bytes(b"#!AER-DAT3.1\r\n#Format: RAW\r\n#!END-HEADER\r\n" + bytes(28))
    raises(UnsupportedFormatError, path, match="3.1")
    with pytest.raises(UnsupportedFormatError, match="3.1"):
        open_source(path, format="aedat2")


def test_aedat2_truncated(tmp_path, shared_data):
    data = (shared_data / "dvs128_pen_sweeps.aedat").read_bytes()
    path = tmp_path / "cut.aedat"
    path.write_bytes(data[:-3])
    raises(CorruptFileError, path, match="8-byte records")


def test_aedat2_unknown_chip_and_missing_chip(tmp_path):
    path = write_aedat2(tmp_path / "c.aedat", [0], [0], chip="ch.unizh.ini.jaer.chip.cochlea.X")
    raises(UnsupportedFormatError, path, match="cochlea")
    path = write_aedat2(tmp_path / "n.aedat", [0], [0], chip=None)
    raises(MissingSensorSizeError, path, match="--width/--height")


def test_davis_address_outside_sensor(tmp_path):
    path = write_aedat2(tmp_path / "big.aedat", [300 << 12], [0],
                        chip="eu.seebetter.ini.chips.davis.DAVIS240C")
    raises(OutOfBoundsError, path, match="x=300")


def test_size_contradicting_the_file(shared_data):
    path = shared_data / "dvs128_pen_sweeps.aedat"
    err = raises(EventkitError, path, match="128x128", width=240, height=180)
    assert "file says" in str(err)


def test_hdf5_that_h5py_cannot_open(tmp_path):
    path = tmp_path / "broken.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(200))
    raises(CorruptFileError, path)


def test_hdf5_without_events(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("images", data=np.zeros((2, 3)))
    err = raises(NotARecordingError, path)
    assert "/events/t" in str(err)
    raises(NotARecordingError, path, match="/events/t", format="dsec", width=8, height=8)


def test_eventkit_schema_and_size(tmp_path):
    ev = synthetic(10, 128, 128)
    raises(SchemaVersionError, write_recording(tmp_path / "s2.h5", ev, 0, schema=2),
           match="eventkit_schema=2")
    raises(EventkitError, write_recording(tmp_path / "s1.h5", ev, 0), match="file says",
           width=346, height=260)


def test_text_line_that_does_not_parse(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("128 128\n0.1 1 2 1\n0.2 1 two 0\n0.3 1 2 1\n")
    raises(CorruptFileError, path, match="line 3")
    path.write_text("0.1 1 2 1\n\n0.2 1 2 1 9\n")
    raises(CorruptFileError, path, match="line 3", width=8, height=8)
    path.write_text("0.1 1 2 1\n0.2 1 2 5\n")
    raises(CorruptFileError, path, match="line 2.*polarity", width=8, height=8)


def test_text_negative_coordinate(tmp_path):
    path = tmp_path / "neg.txt"
    path.write_text("0.1 1 2 1\n0.2 -4 2 0\n")
    raises(OutOfBoundsError, path, match="line 2", width=8, height=8)


class _Marker:
    """Unpickling this touches a file: proof that no code ran if the file stays absent."""

    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (pathlib.Path.touch, (self.target,))


def test_pickled_npy_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "code-ran"
    path = tmp_path / "evil.npy"
    np.save(path, np.array([_Marker(marker)], dtype=object), allow_pickle=True)
    raises(UnsupportedFormatError, path, match="pickle", width=8, height=8)
    plain = tmp_path / "evil2.npy"
    plain.write_bytes(pickle.dumps(_Marker(marker)))
    raises(UnsupportedFormatError, plain, format="npy", width=8, height=8)
    raises(UnsupportedFormatError, plain, width=8, height=8)
    assert not marker.exists()


def test_npy_float_timestamps_are_refused(tmp_path):
    path = tmp_path / "f.npy"
    np.save(path, np.zeros((3, 4), dtype=np.float64))
    raises(UnsupportedFormatError, path, match="seconds", width=8, height=8)


def test_evt21_is_read_and_unversioned_raw_is_refused(tmp_path):
    path = tmp_path / "x.raw"
    path.write_bytes(b"% format EVT21;width=1280;height=720\n% end\n" + bytes(64))
    assert detect_format(path) == "evt2"  # EVT 2.1 is read as evt2, its version in extra
    src, got = read_all(path)
    assert src.extra["version"] == "2.1" and len(got) == 0
    assert src.extra["skipped_words"]["before_first_time_high"] == 8
    path.write_bytes(b"% serial_number 1\n" + bytes(64))
    raises(UnsupportedFormatError, path, match="evt2")


def test_evt_events_outside_the_given_size(shared_data):
    raises(OutOfBoundsError, shared_data / "prophesee_sparklers_evt2.raw", width=320,
           height=240)


def test_evt_header_size_contradiction(tmp_path):
    path = tmp_path / "g.raw"
    faery.events_stream_from_array(to_faery(synthetic(10)), dimensions=(320, 240)).to_file(
        path, version="evt3")
    raises(EventkitError, path, match="320x240", width=640, height=480)


def test_truncated_aedat4(tmp_path, shared_data):
    path = tmp_path / "cut.aedat4"
    path.write_bytes((shared_data / "dvxplorer_person.aedat4").read_bytes()[:400_000])
    raises(CorruptFileError, path)


def test_missing_file_and_bad_arguments(tmp_path):
    raises(EventkitError, tmp_path / "nothing.aedat", match="does not exist")
    path = tmp_path / "e.npy"
    np.save(path, synthetic(3))
    raises(EventkitError, path, match="both", width=8)
    raises(EventkitError, path, match="chunk_size", width=8, height=8, chunk_size=0)

"""Export (``eventkit convert IN OUT --to ...``): every format read back, by iniVation's own
library for AEDAT 4.0 and by our importers for all, with the conventions of docs/formats.md
(µs, top-left origin with y down, p 1 = ON, the sensor size) holding both ways."""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventkit.errors import EventkitError, NonMonotonicTimestampsError, OutOfBoundsError
from eventkit.events import EVENT_DTYPE, make_events
from eventkit.io.convert import convert
from eventkit.io.export import EVT3_WRAP_US, export_events, output_format
from eventkit.io.importers import open_source

needs_dv = pytest.mark.skipif(importlib.util.find_spec("dv_processing") is None,
                              reason="dv-processing is a test extra: pip install -e '.[test]'")

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- helpers


def read_back(path, width=None, height=None) -> tuple[np.ndarray, int, int]:
    """All events of ``path`` through our importers, and the sensor size they report."""
    src = open_source(path, width=width, height=height)
    parts = list(src.chunks())
    events = np.concatenate(parts) if parts else np.empty(0, EVENT_DTYPE)
    return events, src.width, src.height


def read_dv(path) -> tuple[np.ndarray, tuple[int, int]]:
    """All events of an AEDAT 4.0 file through dv-processing, as (t, x, y, p) columns."""
    import dv_processing as dv

    rec = dv.io.MonoCameraRecording(str(path))
    assert rec.isEventStreamAvailable()
    parts = []
    while (batch := rec.getNextEventBatch()) is not None:
        parts.append(batch.numpy())
    if parts:
        a = np.concatenate(parts)
        cols = (a["timestamp"], a["x"], a["y"], a["polarity"])
    else:
        cols = (np.empty(0, np.int64),) * 4
    out = np.empty(len(cols[0]), EVENT_DTYPE)
    for name, col in zip("txyp", cols, strict=True):
        out[name] = col
    return out, tuple(rec.getEventResolution())


def assert_same(a: np.ndarray, b: np.ndarray) -> None:
    assert len(a) == len(b)
    for name in "txyp":
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@st.composite
def event_arrays(draw, max_size=2048, t_min=0, t_max=1 << 40, max_events=60):
    """A sensor size and a time-ordered event array on it: 0, 1 or many events, equal
    timestamps, coordinates at 0 and at width-1 / height-1."""
    width = draw(st.integers(1, max_size))
    height = draw(st.integers(1, max_size))
    n = draw(st.integers(0, max_events))
    start = draw(st.integers(t_min, t_max))
    steps = draw(st.lists(st.one_of(st.just(0), st.integers(0, 70), st.integers(0, 5000),
                                    st.integers(0, 3_000_000)), min_size=n, max_size=n))
    t = start + np.cumsum(np.array(steps, dtype=np.int64))
    coord = lambda size: st.one_of(st.just(0), st.just(size - 1),  # noqa: E731
                                   st.integers(0, size - 1))
    x = draw(st.lists(coord(width), min_size=n, max_size=n))
    y = draw(st.lists(coord(height), min_size=n, max_size=n))
    p = draw(st.lists(st.integers(0, 1), min_size=n, max_size=n))
    return make_events(t, np.array(x, dtype=np.int64), np.array(y, dtype=np.int64), p), \
        width, height


def export_tmp(folder: Path, name: str, to: str, events, width, height) -> Path:
    out = folder / name
    assert export_events(out, to, [events[: len(events) // 2], events[len(events) // 2:]],
                         width=width, height=height) == len(events)
    assert not list(folder.glob("*.partial"))
    return out


def assert_one_line_error(status, err, *words):
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("eventkit: error: "), err
    for word in words:
        assert word in lines[0], (word, lines[0])


# --------------------------------------------------------------------------- synthetic


@needs_dv
@SETTINGS
@given(event_arrays(max_size=32767))
def test_aedat4_export_is_read_event_for_event_by_dv_processing(case):
    events, width, height = case
    with tempfile.TemporaryDirectory() as folder:
        out = export_tmp(Path(folder), "ev.aedat4", "aedat4", events, width, height)
        got, resolution = read_dv(out)
        assert resolution == (width, height)
        assert_same(got, events)
        again, w, h = read_back(out)  # and through our own importer
        assert (w, h) == (width, height)
        assert_same(again, events)


@SETTINGS
@given(event_arrays(), st.sampled_from(["evt2", "evt3"]))
def test_evt_export_reimports_identically(case, version):
    events, width, height = case  # gaps of up to 3 s: EVT 3.0 streams cross time wraps
    with tempfile.TemporaryDirectory() as folder:
        out = export_tmp(Path(folder), "ev.raw", version, events, width, height)
        got, w, h = read_back(out)
        src = open_source(out)
        assert src.format == version and (w, h) == (width, height)
        assert src.extra["header"]["geometry"] == f"{width}x{height}"
        assert_same(got, events)


@st.composite
def around_evt3_wraps(draw):
    """Events whose times (relative to the first) cluster near multiples of 2**24 µs."""
    near = st.builds(lambda k, d: k * EVT3_WRAP_US + d, st.integers(1, 2),
                     st.integers(-3 * 4096, 3 * 4096))
    offsets = draw(st.lists(st.one_of(near, st.integers(0, 3 * EVT3_WRAP_US)), max_size=12))
    t = draw(st.integers(0, 1 << 36)) + np.array(sorted([0, *offsets]), dtype=np.int64)
    n = len(t)
    return make_events(t, np.arange(n) % 64, np.arange(n) % 48, np.arange(n) % 2)


def read_with_faery(path: Path) -> np.ndarray:
    """All events of an EVT file through faery's own decoder, as EVENT_DTYPE."""
    import faery

    parts = list(faery.events_stream_from_file(path, file_type="evt"))
    back = np.concatenate(parts) if parts else np.empty(0, faery.EVENTS_DTYPE)
    return make_events(back["t"].astype(np.int64), back["x"], back["y"], back["on"])


@SETTINGS
@given(around_evt3_wraps(), st.sampled_from(["evt2", "evt3"]))
def test_evt_export_crosses_time_wraps(events, version):
    """Any gap, 16.78 s and more included, round-trips: the encoder writes every wrap of
    EVT 3.0's 24-bit time as TIME_HIGH 0xFFF, 0x000 (the refusal of faery-era exports is
    gone); faery's decoder reads the same file alike."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "ev.raw"
        export_events(out, version, [events[:3], events[3:]], width=64, height=48)
        got, w, h = read_back(out)
        assert (w, h) == (64, 48)
        assert_same(got, events)
        assert_same(read_with_faery(out), events)


@SETTINGS
@given(event_arrays(max_size=65535, t_min=-(1 << 40), t_max=1 << 50))
def test_npy_and_txt_round_trip(case):
    events, width, height = case
    with tempfile.TemporaryDirectory() as folder:
        npy = export_tmp(Path(folder), "ev.npy", "npy", events, width, height)
        got, _, _ = read_back(npy, width, height)  # .npy holds no sensor size
        assert_same(got, events)
        assert np.load(npy, allow_pickle=False).dtype == EVENT_DTYPE
        txt = export_tmp(Path(folder), "ev.txt", "txt", events, width, height)
        got, w, h = read_back(txt)  # the "width height" first line
        assert (w, h) == (width, height)
        assert_same(got, events)


@needs_dv
def test_conventions_hold_both_ways(tmp_path):
    """Top-right ON and bottom-left OFF stay where they are, in µs, in every format; and
    a file written by dv-processing itself is imported with the same conventions."""
    import dv_processing as dv

    w, h = 64, 48
    events = make_events([1_500_000, 1_500_000, 2_000_001], [w - 1, 0, 5], [0, h - 1, 6],
                         [1, 0, 1])
    got, res = read_dv(export_tmp(tmp_path, "c.aedat4", "aedat4", events, w, h))
    assert res == (w, h)
    assert got["t"].tolist() == [1_500_000, 1_500_000, 2_000_001]  # µs, absolute
    assert (got["x"][0], got["y"][0], got["p"][0]) == (w - 1, 0, 1)  # top right, ON
    assert (got["x"][1], got["y"][1], got["p"][1]) == (0, h - 1, 0)  # bottom left, OFF
    for name, to in (("c.raw", "evt2"), ("c3.raw", "evt3"), ("c.txt", "txt")):
        assert_same(read_back(export_tmp(tmp_path, name, to, events, w, h))[0], events)
    assert (tmp_path / "c.txt").read_text().splitlines()[:2] == ["64 48", "1.500000 63 0 1"]
    header = (tmp_path / "c.raw").read_bytes().split(b"\n")[:4]
    assert b"% geometry 64x48" in header and b"% t0 1500000" in header

    config = dv.io.MonoCameraWriter.EventOnlyConfig("eventkit-test", (w, h))
    writer = dv.io.MonoCameraWriter(str(tmp_path / "dv.aedat4"), config)
    store = dv.EventStore()
    for e in events:
        store.push_back(int(e["t"]), int(e["x"]), int(e["y"]), bool(e["p"]))
    writer.writeEvents(store)
    del writer  # closes the file
    got, gw, gh = read_back(tmp_path / "dv.aedat4")
    assert (gw, gh) == (w, h)
    assert_same(got, events)


def test_library_checks(tmp_path):
    ev = make_events([5, 3], [1, 2], [1, 2], [1, 0])
    with pytest.raises(NonMonotonicTimestampsError, match="index 1"):
        export_events(tmp_path / "a.npy", "npy", [ev], width=4, height=4)
    with pytest.raises(OutOfBoundsError, match="3x3"):
        export_events(tmp_path / "b.aedat4", "aedat4", [make_events([1], [3], [0], [1])],
                      width=3, height=3)
    with pytest.raises(EventkitError, match="negative"):
        export_events(tmp_path / "c.raw", "evt2", [make_events([-1], [0], [0], [1])],
                      width=3, height=3)
    with pytest.raises(EventkitError, match="2048x2048"):
        export_events(tmp_path / "d.raw", "evt3", [], width=4096, height=10)
    with pytest.raises(EventkitError, match="32767x32767"):
        export_events(tmp_path / "e.aedat4", "aedat4", [], width=32768, height=10)
    assert not list(tmp_path.iterdir())  # nothing left, not even a .partial
    assert output_format("x.HDF5") == "eventkit" and output_format("x.aedat4") == "aedat4"


# --------------------------------------------------------------------------- real recordings


@needs_dv
def test_real_aedat4_through_eventkit_and_back_matches_dv_processing(tmp_path, shared_data):
    original = shared_data / "dvxplorer_person.aedat4"
    reference, resolution = read_dv(original)
    assert len(reference) == 111_954 and resolution == (320, 240)  # data README
    direct = convert(original, tmp_path / "direct.aedat4").path
    rec = convert(original, tmp_path / "person.h5").path
    via_h5 = convert(rec, tmp_path / "via-h5.aedat4").path  # t_offset added back
    for path in (direct, via_h5):
        got, res = read_dv(path)
        assert res == resolution
        assert_same(got, reference)


def test_real_recordings_round_trip_through_every_format(tmp_path, shared_data):
    pen = shared_data / "dvs128_pen_sweeps.aedat"  # 23.5 s: crosses an EVT 3.0 time wrap
    events, w, h = read_back(pen)
    assert len(events) == 370_039 and (w, h) == (128, 128)
    assert events["t"][-1] - events["t"][0] > EVT3_WRAP_US
    for name, to in (("pen2.raw", "evt2"), ("pen3.raw", "evt3"), ("pen.aedat4", None),
                     ("pen.npy", None), ("pen.csv", None)):
        out = convert(pen, tmp_path / name, to=to).path
        got, gw, gh = read_back(out, *((w, h) if to is None and name.endswith(".npy")
                                       else (None, None)))
        assert (gw, gh) == (w, h), name
        assert_same(got, events)

    sparklers = shared_data / "prophesee_sparklers_evt2.raw"  # size from its plugin_name
    events, _, _ = read_back(sparklers)
    out = convert(sparklers, tmp_path / "sparklers.raw", to="evt3").path
    got, gw, gh = read_back(out)  # the size is now in the header
    assert (gw, gh) == (640, 480)
    assert_same(got, events)


# --------------------------------------------------------------------------- the CLI


def write_txt(path: Path, events, header="128 128") -> Path:
    lines = [header] + [f"{e['t'] / 1e6:.6f} {e['x']} {e['y']} {e['p']}" for e in events]
    path.write_text("\n".join(lines) + "\n")
    return path


def stream(n=300):
    rng = np.random.default_rng(0)
    return make_events(np.cumsum(rng.integers(1, 2000, n)), rng.integers(0, 128, n),
                       rng.integers(0, 128, n), rng.integers(0, 2, n))


@needs_dv
def test_cli_exports_by_extension_and_by_to(tmp_path, run_cli):
    events = stream()
    src = write_txt(tmp_path / "ev.txt", events)
    status, out, _ = run_cli("convert", src, tmp_path / "ev.aedat4")
    assert status == 0 and "300 events" in out
    assert_same(read_dv(tmp_path / "ev.aedat4")[0], events)
    assert run_cli("convert", src, tmp_path / "ev.raw", "--to", "evt3")[0] == 0
    assert open_source(tmp_path / "ev.raw").format == "evt3"
    assert run_cli("convert", src, tmp_path / "ev.dat", "--to", "npy")[0] == 0
    assert_same(read_back(tmp_path / "ev.dat", 128, 128)[0], events)


def test_cli_errors_are_one_line(tmp_path, run_cli):
    src = write_txt(tmp_path / "ev.txt", stream())
    cases = [
        (("convert", src, tmp_path / "o.aedat4", "--to", "hdf9"), ("--to", "hdf9", "evt2")),
        (("convert", src, tmp_path / "o.raw"), ("o.raw", "--to evt2", "--to evt3")),
        (("convert", src, tmp_path / "o.xyz"), ("o.xyz", ".aedat4", "--to")),
        (("convert", src, "/proc/eventkit-test.aedat4"), ("/proc/eventkit-test.aedat4",)),
        (("convert", src, tmp_path / "missing" / "o.npy"), ("missing", "create it")),
    ]
    for args, words in cases:
        status, _, err = run_cli(*args)
        assert_one_line_error(status, err, *words)
    wide = tmp_path / "wide.txt"
    write_txt(wide, make_events([1], [3000], [0], [1]), header="4096 16")
    status, _, err = run_cli("convert", wide, tmp_path / "w.raw", "--to", "evt2")
    assert_one_line_error(status, err, "4096x16", "2048", "aedat4")
    gap = write_txt(tmp_path / "gap.txt", make_events([0, 20_000_000], [1, 2], [1, 2], [1, 0]))
    assert run_cli("convert", gap, tmp_path / "g3.raw", "--to", "evt3")[0] == 0  # 20 s gap
    assert read_back(tmp_path / "g3.raw")[0]["t"].tolist() == [0, 20_000_000]
    assert run_cli("convert", gap, tmp_path / "g.raw", "--to", "evt2")[0] == 0
    status, _, err = run_cli("convert", gap, tmp_path / "g.raw", "--to", "evt2")
    assert_one_line_error(status, err, "--force")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(("o.", "w."))]
    assert not list(tmp_path.glob("*.partial"))


def test_cli_export_refuses_decreasing_time_unless_sorted(tmp_path, run_cli):
    events = stream()
    events["t"][77] = 0
    src = write_txt(tmp_path / "bad.txt", events)
    status, _, err = run_cli("convert", src, tmp_path / "o.npy")
    assert_one_line_error(status, err, "bad.txt", "index 77", "--sort")
    assert not list(tmp_path.glob("o.npy*"))
    assert run_cli("convert", src, tmp_path / "o.npy", "--sort")[0] == 0
    got = np.load(tmp_path / "o.npy")
    np.testing.assert_array_equal(got["t"], np.sort(events["t"]))

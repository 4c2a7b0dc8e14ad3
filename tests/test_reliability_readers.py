"""What an input may contain (docs/format.md): every reader refuses bad input in one line.

Each class of bad input is run through the CLI (``info``, ``convert``, ``figures``,
``replay``) and must end in one line ``eventkit: error: ...`` on stderr with exit status 2:
references outside the file, malformed attributes and datasets, byte corruption, sizes that
overflow, declared lengths the storage cannot hold, cut files. The files are written here with
h5py, NumPy, faery and plain bytes, independently of the readers under test.
"""

from __future__ import annotations

import contextlib
import io
import json
import posixpath
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import faery
import h5py
import hdf5plugin  # noqa: F401 - the recordings written here are Blosc-compressed
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from eventkit.cli import main
from eventkit.errors import CorruptFileError
from eventkit.events import make_events
from eventkit.io.recording import Recording, RecordingWriter

N = 300
SIZE_ARGS = ("--width", "256", "--height", "256")
FAST = settings(max_examples=25, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def run_cli(*args) -> tuple[int, str, str]:
    """``eventkit ARGS`` in-process: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main([str(a) for a in args])
        except SystemExit as e:
            status = e.code
    return status, out.getvalue(), err.getvalue()


def assert_refused(result, *words) -> str:
    """The CLI promise: exit 2, one line ``eventkit: error: ...``, no traceback."""
    status, out, err = result
    lines = err.strip().splitlines()
    assert status == 2, (status, out, err)
    assert len(lines) == 1 and lines[0].startswith("eventkit: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def command(name: str, src: Path, tmp: Path, *, foreign: bool = False) -> tuple:
    """The arguments of ``eventkit NAME`` on ``src`` (``foreign``: pass a sensor size)."""
    size = SIZE_ARGS if foreign else ()
    return {"info": ("info", src, *size),
            "convert": ("convert", src, tmp / "out.h5", *size),
            "figures": ("figures", src, "--out", tmp / "figs"),
            "replay": ("replay", src, "--out", tmp / "out.replay.h5", *size)}[name]


def refused_everywhere(src: Path, tmp: Path, *words, foreign=False,
                       commands=("info", "convert", "figures", "replay")) -> None:
    for name in commands:
        assert_refused(run_cli(*command(name, src, tmp, foreign=foreign)), *words)
        assert not (tmp / "out.h5").exists() and not (tmp / "out.replay.h5").exists()


def columns(n=N, seed=0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"t": 1000 + np.cumsum(rng.integers(1, 50, n)).astype(np.int64),
            "x": rng.integers(0, 128, n).astype(np.uint16),
            "y": rng.integers(0, 128, n).astype(np.uint16),
            "p": rng.integers(0, 2, n).astype(np.uint8)}


def plain(group, name, data, tmp):
    group.create_dataset(name, data=data)


def write_layout(path: Path, layout: str, make=plain) -> Path:
    """A small eventkit, DSEC or v2e file whose event column (``/events/t``, or v2e's
    ``/events``) is created by ``make(group, name, data, folder)``."""
    cols = columns()
    with h5py.File(path, "w") as f:
        if layout == "v2e":
            rows = np.column_stack([cols[k].astype(np.uint32) for k in "txyp"])
            make(f, "events", rows, path.parent)
            return path
        if layout == "eventkit":
            f.attrs.update(eventkit_schema=1, sensor_width=128, sensor_height=128, source="sim",
                           created_by="test", complete=True, fov_deg=65.0, config="{}")
        g = f.create_group("events")
        make(g, "t", cols["t"], path.parent)
        for k in "xyp":
            g.create_dataset(k, data=cols[k])
        ms = np.searchsorted(cols["t"], np.arange(cols["t"][-1] // 1000 + 2) * 1000)
        f.create_dataset("ms_to_idx", data=ms.astype(np.uint64))
        f.create_dataset("t_offset", data=np.int64(0))
    return path


def write_recording(path: Path, *, ground_truth: bool = False, n=N, seed=0) -> Path:
    """A valid recording written by eventkit itself (optionally with what figures draw)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(1, 500, n))
    with RecordingWriter(path, width=128, height=128, source="sim", t_offset=0) as w:
        w.append(make_events(t, rng.integers(0, 128, n), rng.integers(0, 128, n),
                             rng.integers(0, 2, n)))
        if ground_truth:
            gt_t = np.linspace(0, t[-1], 100).astype(np.int64)
            pos = np.column_stack([gt_t * 1e-7, 0.05 * np.sin(gt_t * 6e-6), 0 * gt_t])
            w.append_group("ground_truth", t=gt_t, camera_pos=pos,
                           pole_width_px=np.linspace(5, 30, 100).astype("f4"))
            w.append_group("robot", t=gt_t, command=np.zeros(100, "i1"))
    return path


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail instead of hanging in a Python loop (a reader that trusts a declared length
    never ends); a loop inside HDF5 holds the interpreter and needs a child process."""
    def expired(*_):
        raise AssertionError(f"still running after {seconds} s")
    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@contextlib.contextmanager
def scratch():
    """A fresh folder per hypothesis example."""
    folder = Path(tempfile.mkdtemp(prefix="ek-rel-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# 7. references outside the file
# --------------------------------------------------------------------------------------------


def _other(tmp, data):
    other = tmp / "other.h5"
    with h5py.File(other, "w") as o:
        o.create_dataset("d", data=data)
    return other


def external_storage(group, name, data, tmp):
    secret = tmp / "secret.bin"  # stands for /etc/passwd: bytes outside the input
    secret.write_bytes(data.tobytes())
    group.create_dataset(name, shape=data.shape, dtype=data.dtype,
                         external=[(str(secret), 0, data.nbytes)])


def external_link(group, name, data, tmp):
    group[name] = h5py.ExternalLink(str(_other(tmp, data)), "/d")


def virtual(group, name, data, tmp, source=None):
    layout = h5py.VirtualLayout(shape=data.shape, dtype=data.dtype)
    layout[...] = h5py.VirtualSource(str(source or _other(tmp, data)), "d", shape=data.shape)
    group.create_virtual_dataset(name, layout, fillvalue=0)


def virtual_missing(group, name, data, tmp):
    virtual(group, name, data, tmp, source=tmp / "missing.h5")


def soft_loop(group, name, data, tmp):
    group[name] = h5py.SoftLink(posixpath.join(group.name, name))


def soft_dangling(group, name, data, tmp):
    group[name] = h5py.SoftLink("/nowhere")


def soft_into_external(group, name, data, tmp):
    group.file["ext"] = h5py.ExternalLink(str(_other(tmp, data)), "/")
    group[name] = h5py.SoftLink("/ext/d")


POISONS = [(external_storage, "external file"), (external_link, "external link"),
           (virtual, "virtual dataset"), (virtual_missing, "virtual dataset"),
           (soft_loop, "loop"), (soft_dangling, "does not exist"),
           (soft_into_external, "external link")]


@pytest.mark.parametrize("layout", ["eventkit", "dsec", "v2e"])
def test_valid_layouts_are_read(tmp_path, layout):
    src = write_layout(tmp_path / "ok.h5", layout)
    for name in ("info", "convert"):
        status, _, err = run_cli(*command(name, src, tmp_path, foreign=layout != "eventkit"))
        assert status == 0, err


@pytest.mark.parametrize("poison, word", POISONS, ids=[p[0].__name__ for p in POISONS])
@pytest.mark.parametrize("layout", ["eventkit", "dsec", "v2e"])
def test_references_outside_the_file_are_refused(tmp_path, layout, poison, word):
    src = write_layout(tmp_path / "in.h5", layout, make=poison)
    refused_everywhere(src, tmp_path, word, foreign=layout != "eventkit")


def test_a_poisoned_dataset_anywhere_in_the_file_is_refused(tmp_path):
    src = write_recording(tmp_path / "rec.h5")
    with h5py.File(src, "r+") as f:
        external_storage(f.create_group("robot"), "joint_pos", np.arange(9.0), tmp_path)
    refused_everywhere(src, tmp_path, "/robot/joint_pos", "external file")


# --------------------------------------------------------------------------------------------
# 8. malformed attributes and datasets of a recording
# --------------------------------------------------------------------------------------------


def _replace(name, **kwargs):
    def mutate(f):
        del f[name]
        f.create_dataset(name, **kwargs)
    return mutate


def _attr(key, value):
    def mutate(f):
        f.attrs[key] = value
    return mutate


def _link(name, link):
    def mutate(f):
        del f[name]
        f[name] = link
    return mutate


def _group(name):
    def mutate(f):
        del f[name]
        f.create_group(name)
    return mutate


MALFORMED = {
    "string sensor_width": (_attr("sensor_width", "128"), "sensor_width"),
    "string fov_deg": (_attr("fov_deg", "wide"), "fov_deg"),
    "string eventkit_schema": (_attr("eventkit_schema", "1"), "eventkit_schema"),
    "invalid JSON config": (_attr("config", "{not json"), "config"),
    "config not an object": (_attr("config", "[1, 2]"), "config"),
    "array sensor_width": (_attr("sensor_width", [128, 128]), "sensor_width"),
    "array complete": (_attr("complete", [True]), "complete"),
    "array fov_deg": (_attr("fov_deg", np.array([65.0, 1.0])), "fov_deg"),
    "complete 'False'": (_attr("complete", "False"), "complete"),
    "sensor_width 10**12": (_attr("sensor_width", 10**12), "sensor_width"),
    "sensor_height 0": (_attr("sensor_height", 0), "sensor_height"),
    "t soft link to itself": (_link("events/t", h5py.SoftLink("/events/t")), "/events/t"),
    "t_offset string": (_replace("t_offset", data="0"), "/t_offset"),
    "t_offset array": (_replace("t_offset", data=np.arange(3)), "/t_offset"),
    "t_offset group": (_group("t_offset"), "/t_offset"),
    "t as strings": (_replace("events/t", data=np.array([b"1"] * N)), "/events/t"),
    "t 2-D": (_replace("events/t", data=np.zeros((N, 2), np.int64)), "/events/t"),
    "t compound": (_replace("events/t", data=np.zeros(N, [("a", "i8"), ("b", "i8")])),
                   "/events/t"),
    "t group": (_group("events/t"), "/events/t"),
    "t float": (_replace("events/t", data=np.arange(N) * 1.5), "/events/t"),
    "x float": (_replace("events/x", data=np.full(N, 1.5)), "/events/x"),
    "p strings": (_replace("events/p", data=np.array(["on"] * N, dtype="S2")), "/events/p"),
    "ms_to_idx float": (_replace("ms_to_idx", data=np.zeros(4)), "/ms_to_idx"),
}


@pytest.mark.parametrize("case", MALFORMED, ids=list(MALFORMED))
def test_malformed_recording_is_refused_in_one_line(tmp_path, case):
    mutate, word = MALFORMED[case]
    src = write_recording(tmp_path / "rec.h5", ground_truth=True)
    with h5py.File(src, "r+") as f:
        mutate(f)
    refused_everywhere(src, tmp_path, str(src), word)


def _invalid_attrs():
    text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                   max_size=12)
    arrays = st.lists(st.integers(0, 300), min_size=1, max_size=3).map(np.array)
    floats = st.floats(allow_nan=True, allow_infinity=True)
    size = st.one_of(text, floats, arrays, st.booleans(), st.integers(65536, 2**62),
                     st.integers(-2**62, 0))
    not_json_object = text.filter(lambda s: not _is_json_object(s))
    int64 = st.integers(-2**63, 2**63 - 1)  # what an HDF5 attribute can hold
    return st.one_of(
        st.tuples(st.sampled_from(["sensor_width", "sensor_height"]), size),
        st.tuples(st.just("fov_deg"), st.one_of(text, arrays, st.booleans(),
                                                floats.filter(lambda v: not 0 < v < 180))),
        st.tuples(st.just("eventkit_schema"),
                  st.one_of(text, floats, arrays, st.integers(2, 2**62), st.integers(-9, 0))),
        st.tuples(st.just("complete"), st.one_of(text, st.integers(-5, 5), arrays)),
        st.tuples(st.just("config"), st.one_of(not_json_object, int64, arrays)),
        st.tuples(st.sampled_from(["source", "created_by"]), st.one_of(int64, arrays)))


def _is_json_object(text: str) -> bool:
    try:
        return isinstance(json.loads(text), dict)
    except ValueError:
        return False


@FAST
@given(key_value=_invalid_attrs())
def test_every_malformed_root_attribute_is_refused(key_value):
    key, value = key_value
    with scratch() as tmp:
        src = write_recording(tmp / "rec.h5")
        with h5py.File(src, "r+") as f:
            f.attrs[key] = value
        for name in ("info", "convert"):
            assert_refused(run_cli(*command(name, src, tmp)), key)


@settings(max_examples=12, deadline=None)
@given(data=st.data())
def test_byte_corruption_never_gives_a_traceback(data):
    with scratch() as tmp:
        src = write_recording(tmp / "rec.h5", ground_truth=True)
        raw = bytearray(src.read_bytes())
        size = len(raw)
        for _ in range(data.draw(st.integers(1, 4))):
            at = data.draw(st.integers(256, size - 1))
            junk = data.draw(st.binary(min_size=1, max_size=32))
            raw[at:at + len(junk)] = junk
        src.write_bytes(bytes(raw[:size]))
        for name in ("info", "convert", "figures"):
            with deadline(60):
                result = run_cli(*command(name, src, tmp))
            if result[0] != 0:
                assert_refused(result)


def test_a_damaged_global_heap_is_refused_not_looped_on(tmp_path):
    # An object of size 0 in the collection holding the string attributes: HDF5's own parser
    # never advances past it. Run in a child process, as a signal cannot stop a C loop.
    src = write_recording(tmp_path / "rec.h5")
    raw = bytearray(src.read_bytes())
    at = raw.index(b"GCOL\x01\x00\x00\x00")
    raw[at + 16:at + 32] = bytes(16)  # first object: index 0, size 0
    src.write_bytes(bytes(raw))
    for name in ("info", "convert"):
        done = subprocess.run([sys.executable, "-m", "eventkit", *map(str, command(
            name, src, tmp_path))], capture_output=True, text=True, timeout=120)
        assert_refused((done.returncode, done.stdout, done.stderr), "global heap")


def _damage_collection_holding(path: Path, marker: bytes) -> None:
    """Zero the first object header of the global-heap collection that holds ``marker``."""
    raw = bytearray(path.read_bytes())
    at = raw.index(marker)
    at = raw.rindex(b"GCOL\x01\x00\x00\x00", 0, at)
    raw[at + 16:at + 32] = bytes(16)
    path.write_bytes(bytes(raw))


def _info_in_a_child(src: Path):
    done = subprocess.run([sys.executable, "-m", "eventkit", "info", str(src)],
                          capture_output=True, text=True, timeout=120)
    return done.returncode, done.stdout, done.stderr


@pytest.mark.parametrize("where", ["dataset attribute", "group attribute, v2 headers",
                                   "dataset values", "sequences in an attribute"])
def test_a_damaged_heap_anywhere_a_value_points_is_refused(tmp_path, where):
    # Each string is longer than a collection's 4 KiB, so it gets a collection of its own:
    # the one damaged is reached only through that attribute or dataset.
    src = write_recording(tmp_path / "rec.h5")
    note = "N" * 5000
    if where == "dataset attribute":
        with h5py.File(src, "r+") as f:
            f["events/t"].attrs["note"] = note
    elif where == "group attribute, v2 headers":
        with h5py.File(src, "r+", libver="latest") as f:
            f.create_group("notes", track_order=True).attrs["note"] = note
    elif where == "dataset values":
        with h5py.File(src, "r+") as f:
            f.create_dataset("notes", data=[note, "short"], dtype=h5py.string_dtype())
    else:
        sequences = np.empty(2, dtype=object)
        sequences[:] = [np.frombuffer(b"N" * 5000, np.uint8), np.zeros(3, np.uint8)]
        with h5py.File(src, "r+") as f:
            f.attrs.create("notes", data=sequences, dtype=h5py.vlen_dtype(np.uint8))
    _damage_collection_holding(src, b"N" * 64)
    assert_refused(_info_in_a_child(src), "global heap")


def test_opening_reads_the_heap_collections_attributes_point_at_not_the_whole_file(
        tmp_path, monkeypatch):
    import eventkit.io.h5in as h5in

    scans = []
    monkeypatch.setattr(h5in, "_walk_every_collection", lambda *args: scans.append(args))
    src = write_recording(tmp_path / "rec.h5", ground_truth=True)
    with Recording(src) as rec:
        assert rec.meta.source == "sim"
    assert scans == []  # our recordings: a few KB of headers, however large the file
    with h5py.File(src, "r+") as f:
        f.create_dataset("notes", data=["a", "b"], dtype=h5py.string_dtype())
    with Recording(src):
        pass
    assert len(scans) == 1  # values in the heap: every collection in the file


def test_a_collection_signature_inside_event_data_does_not_refuse_the_file(tmp_path):
    # Uncompressed x values that spell a damaged collection: HDF5 never parses them as one
    # (nothing points there), so the file is read; a scan for signatures refused it.
    fake = b"GCOL\x01\x00\x00\x00" + (8192).to_bytes(8, "little") + bytes(16)
    x = np.resize(np.frombuffer(fake, "<u2"), 20_000)
    n = len(x)
    with RecordingWriter(tmp_path / "rec.h5", width=65535, height=8, source="sim",
                         t_offset=0, compression="none") as w:
        w.append(make_events(np.arange(n), x, np.zeros(n), np.ones(n)))
    assert fake in (tmp_path / "rec.h5").read_bytes()
    with Recording(tmp_path / "rec.h5") as rec:
        np.testing.assert_array_equal(rec.events()["x"], x)


# --------------------------------------------------------------------------------------------
# 9, 11. values that overflow
# --------------------------------------------------------------------------------------------


def write_evt(path: Path, version: str, geometry: str | None = None) -> Path:
    ev = np.zeros(50, dtype=faery.EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["on"] = np.arange(50) * 10, 5, 7, True
    faery.events_stream_from_array(ev, dimensions=(320, 240)).to_file(path, version=version)
    if geometry is not None:  # rewrite every size the header states
        text = path.read_bytes()
        text = text.replace(b"320x240", geometry.encode())
        w, h = geometry.split("x")
        text = text.replace(b"width=320;height=240", f"width={w};height={h}".encode())
        path.write_bytes(text)
    return path


@pytest.mark.parametrize("geometry", ["70000x70000", "65536x65536", "1000000000000x480"])
def test_evt_sensor_size_beyond_16_bits_is_refused(tmp_path, geometry):
    src = write_evt(tmp_path / "big.raw", "evt2", geometry)
    refused_everywhere(src, tmp_path, "1..65535", commands=("info", "convert", "replay"))


@pytest.mark.parametrize("size_line", ["1000000000000 240", "65536 10", "0 5"])
def test_text_size_line_out_of_range_is_refused(tmp_path, size_line):
    src = tmp_path / "ev.txt"
    src.write_text(f"{size_line}\n0.000001 1 2 1\n")
    refused_everywhere(src, tmp_path, "ev.txt", commands=("info", "convert", "replay"))


@pytest.mark.parametrize("t", ["1e300", "-1e300", "9.3e12"])
def test_text_time_beyond_int64_microseconds_is_refused(tmp_path, t):
    src = tmp_path / "ev.txt"
    src.write_text(f"10 10\n0.5 1 2 1\n{t} 1 2 1\n")
    refused_everywhere(src, tmp_path, "line 3", commands=("info", "convert", "replay"))


@FAST
@given(cut=st.integers(0, 200), pad=st.sampled_from([b" ", b"\n", b"}"]))
def test_npy_with_a_cut_header_dict_is_refused(cut, pad):
    with scratch() as tmp:
        np.save(tmp / "ok.npy", make_events([1, 2, 3], [1, 2, 3], [1, 2, 3], [1, 0, 1]))
        raw = (tmp / "ok.npy").read_bytes()
        n = int.from_bytes(raw[8:10], "little")
        header = raw[10:10 + n]
        end = header.index(b"}") + 1
        assume(cut < end)
        cut_header = header[:cut] + pad * (n - cut - 1) + b"\n"
        src = tmp / "cut.npy"
        src.write_bytes(raw[:10] + cut_header[:n] + raw[10 + n:])
        status, _, err = run_cli(*command("info", src, tmp, foreign=True))
        if status != 0:  # a cut that still parses (e.g. a missing trailing ", ") is fine
            assert_refused((status, "", err), "cut.npy")


@pytest.mark.parametrize("t_offset, t", [(2**63 - 100, [0, 50, 200]),
                                         (-2**63 + 10, [-20, 0, 5])])
def test_dsec_time_plus_offset_overflowing_int64_is_refused(tmp_path, t_offset, t):
    src = tmp_path / "events.h5"
    with h5py.File(src, "w") as f:
        f.create_dataset("events/t", data=np.array(t, np.int64))
        for k in "xyp":
            f.create_dataset(f"events/{k}", data=np.zeros(3, np.uint8))
        f.create_dataset("t_offset", data=np.int64(t_offset))
    refused_everywhere(src, tmp_path, "overflows int64", foreign=True,
                       commands=("info", "convert", "replay"))
    with h5py.File(src, "r+") as f:  # the same as an eventkit recording
        f.attrs.update(eventkit_schema=1, sensor_width=8, sensor_height=8, complete=True)
        f.create_dataset("ms_to_idx", data=np.zeros(1, np.uint64))
    refused_everywhere(src, tmp_path, "overflows int64")


# --------------------------------------------------------------------------------------------
# 12. declared lengths the storage cannot hold
# --------------------------------------------------------------------------------------------


def declared_huge(group, name, data, tmp, chunks=(1 << 16,)):
    shape = (2**40,) + data.shape[1:]
    group.create_dataset(name, shape=shape, dtype=data.dtype,
                         chunks=None if chunks is None else chunks + data.shape[1:])


@pytest.mark.parametrize("chunked", [True, False], ids=["chunked", "contiguous"])
@pytest.mark.parametrize("layout", ["eventkit", "dsec", "v2e"])
def test_declared_length_beyond_the_storage_is_refused(tmp_path, layout, chunked):
    def make(group, name, data, tmp):
        if layout == "v2e" or chunked:
            declared_huge(group, name, data, tmp, chunks=(1 << 16,) if chunked else None)
        else:  # contiguous, allocated late: the extent is declared, no byte is stored
            group.create_dataset(name, shape=data.shape, dtype=data.dtype)

    src = write_layout(tmp_path / "huge.h5", layout, make=make)
    if layout != "v2e" and chunked:  # every column declares 2**40 rows
        with h5py.File(src, "r+") as f:
            for k in "xyp":
                del f[f"events/{k}"]
                declared_huge(f["events"], k, np.zeros(1, np.uint16), tmp_path)
    assert src.stat().st_size < 64_000
    foreign = layout != "eventkit"  # figures read recordings only: others are refused anyway
    commands = ("info", "convert", "replay") + (() if foreign else ("figures",))
    with deadline(60):
        refused_everywhere(src, tmp_path, "stores only", foreign=foreign, commands=commands)


def test_figures_refuse_a_ground_truth_declaring_more_than_it_stores(tmp_path):
    src = write_recording(tmp_path / "rec.h5", ground_truth=True)
    with h5py.File(src, "r+") as f:
        del f["ground_truth/camera_pos"]
        declared_huge(f["ground_truth"], "camera_pos", np.zeros((1, 3)), tmp_path)
    with deadline(60):
        assert_refused(run_cli(*command("figures", src, tmp_path)), "/ground_truth/camera_pos",
                       "stores only")


# --------------------------------------------------------------------------------------------
# 13. cut files, ranges, types
# --------------------------------------------------------------------------------------------


@FAST
@given(version=st.sampled_from(["evt2", "evt3"]), extra=st.integers(1, 3))
def test_evt_ending_mid_word_is_refused_and_says_where(version, extra):
    word = {"evt2": 4, "evt3": 2}[version]
    assume(extra < word)  # the last word keeps 1..word-1 of its bytes
    with scratch() as tmp:
        src = write_evt(tmp / "cut.raw", version)
        raw = src.read_bytes()
        src.write_bytes(raw[:len(raw) - word] + raw[len(raw) - word:][:extra])
        cut = len(raw) - word
        for name in ("info", "convert"):
            assert_refused(run_cli(*command(name, src, tmp)), "mid-word", f"byte {cut}")


AEDAT2_HEADER = (b"#!AER-DAT2.0\r\n# This is a raw AE data file - do not edit\r\n"
                 b"# AEChip: ch.unizh.ini.jaer.chip.retina.DVS128\r\n")


@FAST
@given(cut=st.integers(1, len(AEDAT2_HEADER) - 1))
def test_aedat2_ending_inside_its_header_is_refused(cut):
    assume(AEDAT2_HEADER[cut - 1:cut] != b"\n")  # a whole header without records is valid
    with scratch() as tmp:
        src = tmp / "cut.aedat"
        src.write_bytes(AEDAT2_HEADER[:cut])
        for name in ("info", "convert"):
            assert_refused(run_cli(*command(name, src, tmp, foreign=True)), "cut.aedat")
        if cut > 12:  # past the magic line: it is recognised as AEDAT 2.0, and cut
            assert_refused(run_cli(*command("info", src, tmp, foreign=True)),
                           "ends inside its ASCII header")


def test_aedat2_whole_header_without_records_is_an_empty_recording(tmp_path):
    src = tmp_path / "empty.aedat"
    src.write_bytes(AEDAT2_HEADER)
    status, out, err = run_cli("info", src, "--json")
    assert status == 0 and json.loads(out)["events"] == 0, err


@FAST
@given(p=st.integers(-1000, 1000).filter(lambda v: v not in (-1, 0, 1)),
       at=st.integers(0, N - 1), dtype=st.sampled_from(["i2", "i4", "i8"]))
def test_npy_polarity_outside_the_conventions_is_refused(p, at, dtype):
    with scratch() as tmp:
        cols = columns()
        rows = np.column_stack([cols[k].astype(dtype) for k in "txyp"])
        rows[at, 3] = p
        src = tmp / "ev.npy"
        np.save(src, rows)
        assert_refused(run_cli(*command("convert", src, tmp, foreign=True)),
                       f"event {at}", f"p={p}")


@pytest.mark.parametrize("p", [[-1, 1], [0, 1], [False, True]], ids=["pm1", "01", "bool"])
def test_npy_polarity_conventions_are_read(tmp_path, p):
    ev = np.zeros(4, [("t", "i8"), ("x", "u2"), ("y", "u2"), ("p", np.asarray(p).dtype)])
    ev["t"], ev["p"] = [1, 2, 3, 4], p * 2
    np.save(tmp_path / "ev.npy", ev)
    status, out, err = run_cli("convert", tmp_path / "ev.npy", tmp_path / "o.h5", *SIZE_ARGS)
    assert status == 0, err
    with Recording(tmp_path / "o.h5") as rec:
        assert rec.events()["p"].tolist() == [0, 1, 0, 1]


def test_complete_must_be_a_boolean(tmp_path):
    src = write_recording(tmp_path / "rec.h5")
    with h5py.File(src, "r+") as f:
        f.attrs["complete"] = "False"
    with pytest.raises(CorruptFileError, match="complete"):
        Recording(src)
    with h5py.File(src, "r+") as f:
        f.attrs["complete"] = False
    with Recording(src) as rec:
        assert rec.complete is False


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), data=st.data())
def test_time_window_survives_a_corrupt_ms_to_idx(seed, data):
    with scratch() as tmp:
        src = write_recording(tmp / "rec.h5", n=500, seed=seed)
        with h5py.File(src, "r+") as f:
            ms = f["ms_to_idx"]
            for _ in range(data.draw(st.integers(1, 8))):
                k = data.draw(st.integers(0, len(ms) - 1))
                ms[k] = data.draw(st.sampled_from([0, 2**64 - 1, 10**9]) | st.integers(0, 600))
        with Recording(src) as rec:
            t = rec.events()["t"]
            for _ in range(5):
                t0 = data.draw(st.integers(-10, int(t[-1]) + 2000))
                t1 = t0 + data.draw(st.integers(0, 50_000))
                got = rec.time_window(t0, t1)["t"]
                np.testing.assert_array_equal(got, t[(t >= t0) & (t < t1)])
            windows = [w["t"] for _, w in rec.iter_time_windows(7_000)]
            np.testing.assert_array_equal(np.concatenate(windows), t)

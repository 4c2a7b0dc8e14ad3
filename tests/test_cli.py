"""The CLI: convert and info, and every bad-input case (one line, exit 2, no output left)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import h5py
import hdf5plugin  # registers the Blosc filter, so that its options can be read back
import numpy as np
import pytest

from eventkit.events import make_events
from eventkit.io.compression import COMPRESSIONS
from eventkit.io.recording import Recording, RecordingWriter


def assert_one_line_error(status, err, *words):
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("eventkit: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])


def write_txt(path, events, header=None):
    with open(path, "w") as f:
        if header:
            f.write(header + "\n")
        for e in events:
            f.write(f"{e['t'] / 1e6:.6f} {e['x']} {e['y']} {e['p']}\n")
    return path


def stream(n=500, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(1, 2000, n))
    return make_events(t, rng.integers(0, 128, n), rng.integers(0, 128, n), rng.integers(0, 2, n))


def test_version_and_help_through_the_console_script():
    exe = shutil.which("eventkit") or [sys.executable, "-m", "eventkit"]
    cmd = [exe] if isinstance(exe, str) else exe
    out = subprocess.run([*cmd, "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("eventkit 0.")
    out = subprocess.run([*cmd, "--help"], capture_output=True, text=True, check=True)
    assert "convert" in out.stdout and "info" in out.stdout
    bad = subprocess.run([*cmd, "convert"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("eventkit: error: ")


def test_convert_then_info_json(tmp_path, run_cli):
    events = stream()
    src = write_txt(tmp_path / "ev.txt", events, header="128 128")
    out = tmp_path / "ev.h5"
    status, stdout, _ = run_cli("convert", src, out)
    assert status == 0 and "500 events" in stdout
    status, stdout, _ = run_cli("info", out, "--json")
    info = json.loads(stdout)
    assert info["events"] == 500 and (info["width"], info["height"]) == (128, 128)
    assert info["t_start_us"] == events["t"][0] and info["t_end_us"] == events["t"][-1]
    span = (events["t"][-1] - events["t"][0]) / 1e6
    assert info["duration_s"] == pytest.approx(span)
    assert info["rate_eps"] == pytest.approx(500 / span)
    assert info["complete"] is True and info["schema"] == 1 and "events" in info["groups"]
    status, stdout, _ = run_cli("info", out)
    assert status == 0 and "rate_eps" in stdout and "500" in stdout


def test_info_reads_importable_files_directly(tmp_path, run_cli):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    status, stdout, _ = run_cli("info", src, "--json")
    info = json.loads(stdout)
    assert status == 0 and info["events"] == 500 and info["format"] == "txt"


def test_unknown_format(tmp_path, run_cli):
    src = tmp_path / "noise.bin"
    src.write_bytes(np.random.default_rng(0).bytes(4096))
    status, _, err = run_cli("convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "noise.bin")
    assert not list(tmp_path.glob("o.h5*"))


def test_truncated_aedat2(tmp_path, run_cli, shared_data):
    data = (shared_data / "dvs128_pen_sweeps.aedat").read_bytes()
    src = tmp_path / "cut.aedat"
    src.write_bytes(data[: len(data) - 3])  # cut in the middle of the last record
    status, _, err = run_cli("convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "cut.aedat")
    assert not list(tmp_path.glob("o.h5*"))


def test_hdf5_that_is_not_a_recording(tmp_path, run_cli):
    src = tmp_path / "other.h5"
    with h5py.File(src, "w") as h5:
        h5["something"] = np.arange(3)
    status, _, err = run_cli("convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "other.h5", "/events/t")
    status, _, err = run_cli("info", src)
    assert_one_line_error(status, err, "/events/t")


def test_non_monotonic_timestamps_name_the_index_and_sort_fixes_them(tmp_path, run_cli):
    events = stream()
    events["t"][123] = 0
    src = write_txt(tmp_path / "bad.txt", events, header="128 128")
    out = tmp_path / "o.h5"
    status, _, err = run_cli("convert", src, out)
    assert_one_line_error(status, err, "123", "--sort")
    assert not list(tmp_path.glob("o.h5*"))
    status, _, _ = run_cli("convert", src, out, "--sort")
    assert status == 0
    with Recording(out) as rec:
        t = rec.events()["t"] + rec.t_offset
    np.testing.assert_array_equal(t, np.sort(events["t"]))


def test_coordinates_outside_the_sensor(tmp_path, run_cli):
    events = stream()
    events["x"][42] = 200
    src = write_txt(tmp_path / "wide.txt", events)
    status, _, err = run_cli("convert", src, tmp_path / "o.h5", "--width", 128,
                             "--height", 128)
    assert_one_line_error(status, err, "42", "128x128")
    assert not list(tmp_path.glob("o.h5*"))


def test_missing_sensor_size_names_the_flags(tmp_path, run_cli):
    src = write_txt(tmp_path / "nosize.txt", stream())
    status, _, err = run_cli("convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "--width", "--height")


def test_existing_output_needs_force(tmp_path, run_cli):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    out = tmp_path / "o.h5"
    out.write_bytes(b"precious")
    status, _, err = run_cli("convert", src, out)
    assert_one_line_error(status, err, "--force")
    assert out.read_bytes() == b"precious"
    assert run_cli("convert", src, out, "--force")[0] == 0


def dataset_filters(path) -> dict[str, tuple]:
    """Every dataset's HDF5 filter pipeline: ``{name: ((code, flags, options, name), ...)}``."""
    found = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            plist = obj.id.get_create_plist()
            found[name] = tuple(plist.get_filter(i) for i in range(plist.get_nfilters()))

    with h5py.File(path, "r") as h5:
        h5.visititems(visit)
    return found


def library_recording(path, events, **compression):
    """``events`` written by :class:`RecordingWriter` itself (its default compression unless
    ``compression`` names one): what ``convert`` must match."""
    with RecordingWriter(path, width=128, height=128, source="txt", **compression) as w:
        w.append(events)
    return path


def test_convert_compresses_as_the_library_by_default(tmp_path, run_cli):
    events = stream()
    src = write_txt(tmp_path / "ev.txt", events, header="128 128")
    assert run_cli("convert", src, tmp_path / "ev.h5")[0] == 0
    ours = dataset_filters(tmp_path / "ev.h5")
    library = dataset_filters(library_recording(tmp_path / "lib.h5", events))
    assert {"events/t", "events/p", "ms_to_idx"} <= set(ours) == set(library)
    assert ours == library
    # and that default is BloscLZ level 5, bit-shuffled for the one-byte polarities
    code, _, options, _ = ours["events/p"][0]
    assert code == 32001 and options[4:7] == (5, hdf5plugin.Blosc.BITSHUFFLE, 0)


@pytest.mark.parametrize("name", COMPRESSIONS)
def test_convert_takes_every_compression_of_the_writer(tmp_path, run_cli, name):
    events = stream()
    src = write_txt(tmp_path / "ev.txt", events, header="128 128")
    status, _, err = run_cli("convert", src, tmp_path / "ev.h5", "--compression", name)
    assert status == 0, err
    ours = dataset_filters(tmp_path / "ev.h5")
    library = library_recording(tmp_path / "lib.h5", events, compression=name)
    assert ours == dataset_filters(library)
    assert bool(ours["events/t"]) == (name != "none")  # the name reached the writer
    with Recording(tmp_path / "ev.h5") as rec, Recording(library) as lib:
        assert len(rec) == len(events)
        np.testing.assert_array_equal(rec.events(), lib.events())


def test_unwritable_output_directory(tmp_path, run_cli):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    for out in ("/proc/eventkit-test.h5", tmp_path / "missing" / "o.h5"):
        status, _, err = run_cli("convert", src, out)
        assert_one_line_error(status, err, str(out))


def test_pickled_npy_is_refused_without_running_code(tmp_path, run_cli):
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    src = tmp_path / "evil.npy"
    np.save(src, np.array([Evil()], dtype=object), allow_pickle=True)
    assert not marker.exists()
    status, _, err = run_cli("convert", src, tmp_path / "o.h5", "--width", 128,
                             "--height", 128)
    assert_one_line_error(status, err, "evil.npy")
    assert not marker.exists()


def test_missing_input_file(tmp_path, run_cli):
    status, _, err = run_cli("info", tmp_path / "nope.h5")
    assert_one_line_error(status, err, "nope.h5")


def test_info_of_a_converted_davis_file_counts_the_skipped_records(tmp_path, run_cli,
                                                                   shared_data):
    out = tmp_path / "davis.h5"
    assert run_cli("convert", shared_data / "davis240_translating_boxes.aedat", out)[0] == 0
    info = json.loads(run_cli("info", out, "--json")[1])
    # data README: 196,608 records, 162,771 DVS events; the rest are IMU samples
    assert info["events"] == 162_771 and (info["width"], info["height"]) == (240, 180)
    skipped = info["extra"]["skipped_records"]
    assert info["events"] + sum(skipped.values()) == 196_608


def test_bench_save_writes_every_row_and_refuses_bad_names_before_running(run_cli, tmp_path):
    out = tmp_path / "rows.json"
    status, stdout, _ = run_cli("bench", "io", "--events", "200000", "--save", out)
    assert status == 0 and "write" in stdout
    rows = json.loads(out.read_text())
    assert [r["measure"] for r in rows][:2] == ["write", "read (1M-event chunks)"]
    assert all(r["events"] == 200_000 and r["events_per_s"] > 0 for r in rows)
    assert not list(tmp_path.glob("*.partial"))
    for bad, word in ((tmp_path / "rows.txt", ".json"), (tmp_path / "no" / "r.json", "folder")):
        status, stdout, err = run_cli("bench", "io", "--save", bad)
        assert_one_line_error(status, err, "--save", word)
        assert stdout == "" and not bad.exists()


def test_replay_errors_read_as_convert_errors(tmp_path, run_cli):
    # the same file refused by both commands: the same message, without an error class
    src = tmp_path / "other.h5"
    with h5py.File(src, "w") as h5:
        h5["something"] = np.arange(3)
    _, _, convert_err = run_cli("convert", src, tmp_path / "o.h5")
    status, _, err = run_cli("replay", src, "--out", tmp_path / "out")
    assert status != 0
    first = err.strip().splitlines()[0]
    assert first.startswith("eventkit: error: ") and "Error:" not in first
    assert convert_err.strip().removeprefix("eventkit: error: ") in first

"""The CLI: convert and info, and every bad-input case (one line, exit 2, no output left)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from eventkit.cli import main
from eventkit.events import make_events
from eventkit.recording import Recording


def run_cli(capsys, *args):
    """Run ``eventkit ARGS`` in-process; return (status, stdout, stderr)."""
    try:
        status = main([str(a) for a in args])
    except SystemExit as e:
        status = e.code
    out, err = capsys.readouterr()
    return status, out, err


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


def test_convert_then_info_json(tmp_path, capsys):
    events = stream()
    src = write_txt(tmp_path / "ev.txt", events, header="128 128")
    out = tmp_path / "ev.h5"
    status, stdout, _ = run_cli(capsys, "convert", src, out)
    assert status == 0 and "500 events" in stdout
    status, stdout, _ = run_cli(capsys, "info", out, "--json")
    info = json.loads(stdout)
    assert info["events"] == 500 and (info["width"], info["height"]) == (128, 128)
    assert info["t_start_us"] == events["t"][0] and info["t_end_us"] == events["t"][-1]
    span = (events["t"][-1] - events["t"][0]) / 1e6
    assert info["duration_s"] == pytest.approx(span)
    assert info["rate_eps"] == pytest.approx(500 / span)
    assert info["complete"] is True and info["schema"] == 1 and "events" in info["groups"]
    status, stdout, _ = run_cli(capsys, "info", out)
    assert status == 0 and "rate_eps" in stdout and "500" in stdout


def test_info_reads_importable_files_directly(tmp_path, capsys):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    status, stdout, _ = run_cli(capsys, "info", src, "--json")
    info = json.loads(stdout)
    assert status == 0 and info["events"] == 500 and info["format"] == "txt"


def test_unknown_format(tmp_path, capsys):
    src = tmp_path / "noise.bin"
    src.write_bytes(np.random.default_rng(0).bytes(4096))
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "noise.bin")
    assert not list(tmp_path.glob("o.h5*"))


def test_truncated_aedat2(tmp_path, capsys, shared_data):
    data = (shared_data / "dvs128_pen_sweeps.aedat").read_bytes()
    src = tmp_path / "cut.aedat"
    src.write_bytes(data[: len(data) - 3])  # cut in the middle of the last record
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "cut.aedat")
    assert not list(tmp_path.glob("o.h5*"))


def test_hdf5_that_is_not_a_recording(tmp_path, capsys):
    src = tmp_path / "other.h5"
    with h5py.File(src, "w") as h5:
        h5["something"] = np.arange(3)
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "other.h5", "/events/t")
    status, _, err = run_cli(capsys, "info", src)
    assert_one_line_error(status, err, "/events/t")


def test_non_monotonic_timestamps_name_the_index_and_sort_fixes_them(tmp_path, capsys):
    events = stream()
    events["t"][123] = 0
    src = write_txt(tmp_path / "bad.txt", events, header="128 128")
    out = tmp_path / "o.h5"
    status, _, err = run_cli(capsys, "convert", src, out)
    assert_one_line_error(status, err, "123", "--sort")
    assert not list(tmp_path.glob("o.h5*"))
    status, _, _ = run_cli(capsys, "convert", src, out, "--sort")
    assert status == 0
    with Recording(out) as rec:
        t = rec.events()["t"] + rec.t_offset
    np.testing.assert_array_equal(t, np.sort(events["t"]))


def test_coordinates_outside_the_sensor(tmp_path, capsys):
    events = stream()
    events["x"][42] = 200
    src = write_txt(tmp_path / "wide.txt", events)
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5", "--width", 128,
                             "--height", 128)
    assert_one_line_error(status, err, "42", "128x128")
    assert not list(tmp_path.glob("o.h5*"))


def test_missing_sensor_size_names_the_flags(tmp_path, capsys):
    src = write_txt(tmp_path / "nosize.txt", stream())
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5")
    assert_one_line_error(status, err, "--width", "--height")


def test_existing_output_needs_force(tmp_path, capsys):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    out = tmp_path / "o.h5"
    out.write_bytes(b"precious")
    status, _, err = run_cli(capsys, "convert", src, out)
    assert_one_line_error(status, err, "--force")
    assert out.read_bytes() == b"precious"
    assert run_cli(capsys, "convert", src, out, "--force")[0] == 0


def test_unwritable_output_directory(tmp_path, capsys):
    src = write_txt(tmp_path / "ev.txt", stream(), header="128 128")
    for out in ("/proc/eventkit-test.h5", tmp_path / "missing" / "o.h5"):
        status, _, err = run_cli(capsys, "convert", src, out)
        assert_one_line_error(status, err, str(out))


def test_pickled_npy_is_refused_without_running_code(tmp_path, capsys):
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    src = tmp_path / "evil.npy"
    np.save(src, np.array([Evil()], dtype=object), allow_pickle=True)
    assert not marker.exists()
    status, _, err = run_cli(capsys, "convert", src, tmp_path / "o.h5", "--width", 128,
                             "--height", 128)
    assert_one_line_error(status, err, "evil.npy")
    assert not marker.exists()


def test_missing_input_file(tmp_path, capsys):
    status, _, err = run_cli(capsys, "info", tmp_path / "nope.h5")
    assert_one_line_error(status, err, "nope.h5")


def test_info_of_a_converted_davis_file_counts_the_skipped_records(tmp_path, capsys,
                                                                   shared_data):
    out = tmp_path / "davis.h5"
    assert run_cli(capsys, "convert", shared_data / "davis240_translating_boxes.aedat", out)[0] == 0
    info = json.loads(run_cli(capsys, "info", out, "--json")[1])
    # data README: 196,608 records, 162,771 DVS events; the rest are IMU samples
    assert info["events"] == 162_771 and (info["width"], info["height"]) == (240, 180)
    skipped = info["extra"]["skipped_records"]
    assert info["events"] + sum(skipped.values()) == 196_608


def test_bench_save_writes_every_row_and_refuses_bad_names_before_running(capsys, tmp_path):
    out = tmp_path / "rows.json"
    status, stdout, _ = run_cli(capsys, "bench", "io", "--events", "200000", "--save", out)
    assert status == 0 and "write" in stdout
    rows = json.loads(out.read_text())
    assert [r["measure"] for r in rows][:2] == ["write", "read (1M-event chunks)"]
    assert all(r["events"] == 200_000 and r["events_per_s"] > 0 for r in rows)
    assert not list(tmp_path.glob("*.partial"))
    for bad, word in ((tmp_path / "rows.txt", ".json"), (tmp_path / "no" / "r.json", "folder")):
        status, stdout, err = run_cli(capsys, "bench", "io", "--save", bad)
        assert_one_line_error(status, err, "--save", word)
        assert stdout == "" and not bad.exists()

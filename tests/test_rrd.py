"""Rerun logging (pipelines/rrd.py): the .rrd verifies, and holds the entities it should."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (the replay's Blosc datasets)
import numpy as np
import pytest

from eventkit.errors import EventkitError, OutputExistsError
from eventkit.events import make_events
from pipelines.replay import replay_file
from pipelines.rrd import (
    ENTITY,
    clip_lines,
    event_image,
    pole_lines,
    potential_image,
    view,
    viewer_command,
    write_rrd,
)

RERUN = Path(sys.executable).with_name("rerun")

TRUTH_ENTITIES = {ENTITY.width_truth, ENTITY.column_truth, ENTITY.depth_truth,
                  ENTITY.command_online, ENTITY.world, ENTITY.head_trajectory, ENTITY.body,
                  ENTITY.pole}


def rerun_cli(*args: str) -> str:
    """Run the venv's ``rerun`` CLI; fail the test with its stderr if it fails."""
    if not RERUN.is_file():
        pytest.fail(f"{RERUN} not found: pip install 'rerun-sdk==0.41.*'")
    proc = subprocess.run([str(RERUN), *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"rerun {' '.join(args)}: {proc.stderr[-2000:]}"
    return proc.stdout + proc.stderr


def logged_entities(rrd: Path) -> set[str]:
    """Entity paths of the recording's chunks, from ``rerun rrd print``.

    In rerun 0.41 each chunk prints as one line,
    ``Chunk(chunk_…) with N rows (S KiB) - /entity/path - data columns: [Archetype:field …]``;
    the blueprint's chunks (``/view/…``, ``/container/…``, ``/viewport``, ``/time_panel``) and
    ``/__properties`` are in the same output and left out here.
    """
    out = rerun_cli("rrd", "print", str(rrd))
    paths = set()
    for line in out.splitlines():
        if line.startswith("Chunk(") and " - /" in line:
            paths.add(line.split(" - /", 1)[1].split(" - ", 1)[0])
    blueprint = ("view/", "container/", "viewport", "time_panel", "__properties")
    return {p for p in paths if not p.startswith(blueprint)}


def test_rrd_of_paper_case(short_recording, short_replay, tmp_path):
    rrd = write_rrd(short_recording, short_replay, tmp_path / "case2.rrd")
    assert rrd == tmp_path / "case2.rrd"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case2.rrd"]  # no .partial left
    assert "verified without error" in rerun_cli("rrd", "verify", str(rrd))

    with h5py.File(short_replay) as h5:
        has_paper_depth = bool(np.isfinite(h5["depth/distance"][()]).any())
        has_robust_depth = bool(np.isfinite(h5["depth/distance_robust"][()]).any())
    expected = set(ENTITY.paths()) - {ENTITY.distractors, ENTITY.lookalikes}  # none in case 2
    if not has_paper_depth:
        expected.discard(ENTITY.depth_paper)
    if not has_robust_depth:  # a 4 s run: the robust fit needs 4 s of detections
        expected.discard(ENTITY.depth_robust)
    assert expected <= logged_entities(rrd)

    # -vv prints each chunk's columns: the slots are on the sim_time timeline, a duration
    header = rerun_cli("rrd", "print", "-vv", "--entity", "/" + ENTITY.event_image, str(rrd))
    assert "index_name: sim_time" in header and "type: Duration(ns)" in header
    assert "log_time" not in header and "log_tick" not in header
    # -vvv prints the values too: the first detection's width at its time (ISO 8601)
    with h5py.File(short_replay) as h5:
        t0, w0 = int(h5["pole/t"][0]), float(h5["pole/width"][0])
    values = rerun_cli("rrd", "print", "-vvv", "--entity", "/" + ENTITY.width, str(rrd))
    seconds = f"{t0 / 1e6:.6f}".rstrip("0").rstrip(".")
    assert f"PT{seconds}S" in values and f"[{w0!r}]" in values
    with pytest.raises(OutputExistsError, match="exists"):
        write_rrd(short_recording, short_replay, rrd)
    write_rrd(short_recording, short_replay, rrd, force=True, max_slots=2)


def test_rrd_streams_the_events_slot_by_slot(short_recording, short_replay, tmp_path,
                                             monkeypatch):
    from eventkit.io.recording import Recording

    sizes = []
    events = Recording.events

    def spy(self, start=0, stop=None):
        out = events(self, start, stop)
        sizes.append(len(out))
        return out

    monkeypatch.setattr(Recording, "events", spy)
    write_rrd(short_recording, short_replay, tmp_path / "a.rrd", max_slots=20)
    assert len(sizes) >= 20
    with Recording(short_recording) as rec:
        assert max(sizes) <= len(rec.time_window(0, 1_000_000)) / 5  # far less than 1 s


def test_rrd_of_a_real_file_without_ground_truth(shared_data, tmp_path):
    pen = shared_data / "dvs128_pen_sweeps.aedat"
    replay = replay_file(pen, stage="pole", out=tmp_path, progress=False).output
    rrd = write_rrd(pen, replay, tmp_path / "pen.rrd", max_slots=140)  # 7 s: first sweeps
    assert "verified without error" in rerun_cli("rrd", "verify", str(rrd))
    logged = logged_entities(rrd)
    assert {ENTITY.event_image, ENTITY.event_lines, ENTITY.event_pole, ENTITY.snn_potential,
            ENTITY.snn_spikes, ENTITY.width, ENTITY.column} <= logged
    assert not logged & (TRUTH_ENTITIES | {ENTITY.depth_robust, ENTITY.command})
    with h5py.File(replay) as h5:
        pole_t = h5["pole/t"][()]
    n_poles = int((pole_t <= 7_000_000).sum())
    assert 0 < n_poles < len(pole_t)
    out = rerun_cli("rrd", "print", "--entity", "/" + ENTITY.width, str(rrd))
    assert f"with {n_poles} rows" in out  # the series is cut where the slots end


def test_rrd_of_a_replay_with_only_spikes(short_recording, short_replay, tmp_path):
    only_snn = tmp_path / "snn.replay.h5"
    shutil.copy(short_replay, only_snn)
    with h5py.File(only_snn, "a") as h5:
        for group in ("pole", "depth", "control"):
            del h5[group]
    rrd = write_rrd(short_recording, only_snn, tmp_path / "snn.rrd", max_slots=10)
    logged = logged_entities(rrd)
    assert {ENTITY.event_image, ENTITY.event_lines, ENTITY.snn_potential, ENTITY.width_truth,
            ENTITY.body} <= logged
    assert not logged & {ENTITY.event_pole, ENTITY.width, ENTITY.depth_robust, ENTITY.command}


def test_rrd_refuses_a_replay_of_another_sensor(short_recording, short_replay, tmp_path):
    other = tmp_path / "other.replay.h5"
    shutil.copy(short_replay, other)
    with h5py.File(other, "a") as h5:
        h5.attrs["sensor_width"] = 240
    with pytest.raises(EventkitError, match="sensor 128x128"):
        write_rrd(short_recording, other, tmp_path / "x.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.replay.h5"]  # no leftovers
    with pytest.raises(EventkitError, match="end in .rrd"):
        write_rrd(short_recording, short_replay, tmp_path / "x.h5")
    with pytest.raises(EventkitError, match="no such replay"):
        write_rrd(short_recording, tmp_path / "missing.h5", tmp_path / "x.rrd")


def test_clip_lines_vertical_horizontal_diagonal():
    vertical = clip_lines([90], [10], 128, 128)[0]
    assert np.allclose(sorted(vertical[:, 1]), [0, 128]) and np.allclose(vertical[:, 0], 10.5)
    horizontal = clip_lines([0], [20], 128, 128)[0]  # y = 20
    assert np.allclose(sorted(horizontal[:, 0]), [0, 128]) and np.allclose(horizontal[:, 1], 20.5)
    assert clip_lines([90], [150], 128, 128).shape == (0, 2, 2)  # x = 150: outside
    diag = clip_lines([45], [np.sqrt(2) * 64], 128, 128)[0]  # x + y = 128, through (64, 64)
    x, y = diag[:, 0] - 0.5, diag[:, 1] - 0.5
    assert np.allclose(x + y, 128) and np.all((x >= -0.5 - 1e-9) & (x <= 127.5 + 1e-9))


def test_pole_lines_edges_at_the_reference_row():
    segs = pole_lines(90.0, 8.0, 60.0, 64.0, 128, 128)
    assert segs.shape == (3, 2, 2)
    assert np.allclose(segs[:, 0, 0] - 0.5, [56, 64, 60])  # left, right edge, centre
    tilted = pole_lines(80.0, 6.0, 50.0, 64.0, 128, 128)
    th = np.deg2rad(80.0)
    for seg, rho in zip(tilted, 50 * np.sin(th) + 64 * np.cos(th) + np.array([-3, 3, 0]),
                        strict=True):
        p = seg - 0.5
        assert np.allclose(p[:, 0] * np.sin(th) + p[:, 1] * np.cos(th), rho)
    assert pole_lines(90.0, 8.0, np.nan, 64.0, 128, 128).shape == (0, 2, 2)


def test_event_and_potential_images():
    ev = make_events([0, 1, 2, 3], [1, 1, 1, 4], [0, 0, 0, 3], [1, 1, 0, 0])
    img = event_image(ev, 6, 5)
    assert img.shape == (5, 6, 3) and img.dtype == np.uint8
    assert img[0, 1].tolist() == [0, 220, 0] and img[3, 4].tolist() == [230, 40, 40]
    assert int(img.sum(axis=2).astype(bool).sum()) == 2
    v = np.zeros((180, 180))
    v[10, 20], v[11, 21] = 80.0, -40.0
    pot = potential_image(v, 40.0)
    assert pot[10, 20].tolist() == [0, 255, 0] and pot[11, 21].tolist() == [255, 0, 0]
    assert pot[0, 0].tolist() == [0, 0, 0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display check is for Linux")
def test_view_without_a_display_says_so(tmp_path, monkeypatch):
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(name, raising=False)
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    with pytest.raises(EventkitError, match="no display"):
        view(rrd)
    with pytest.raises(EventkitError, match="no such file"):
        view(tmp_path / "missing.rrd")
    assert viewer_command(rrd)[0] == str(RERUN)
    assert viewer_command(rrd, web=True)[1:] == ["--web-viewer", str(rrd)]

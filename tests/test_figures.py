"""The paper's Figures 5, 7 and 8 (pipelines/figures.py): files, metadata, computed series."""

from __future__ import annotations

import json
import struct
import warnings
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from eventkit._version import __version__
from eventkit.errors import EventkitError
from eventkit.events import make_events
from eventkit.io.recording import RecordingWriter
from eventkit.perception.headmotion import analyse_head_motion
from pipelines import figures as F

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_png(path: Path) -> tuple[int, int, dict[str, str]]:
    """Width, height and text chunks of a PNG, checking its structure and every CRC."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path}: not a PNG"
    pos, kinds, text = 8, [], {}
    width = height = 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert zlib.crc32(kind + body) == crc, f"{path}: bad CRC in {kind!r}"
        kinds.append(kind)
        if kind == b"IHDR":
            width, height = struct.unpack(">II", body[:8])
        elif kind == b"tEXt":
            key, value = body.split(b"\0", 1)
            text[key.decode("latin-1")] = value.decode("latin-1")
        elif kind == b"iTXt":
            key, rest = body.split(b"\0", 1)
            # compression flag, method, language tag\0, translated keyword\0, text
            _flag, _method, rest = rest[0], rest[1], rest[2:]
            _lang, _translated, value = rest.split(b"\0", 2)
            text[key.decode("latin-1")] = value.decode("utf-8")
        pos += 12 + length
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    return width, height, text


def config_of(path: Path) -> dict:
    return json.loads(read_png(path)[2]["eventkit_config"])


@pytest.fixture(scope="module")
def figures_with_replay(short_recording, short_replay, tmp_path_factory) -> list[Path]:
    out = tmp_path_factory.mktemp("figures")
    with warnings.catch_warnings():
        warnings.simplefilter("error", F.FigureSkippedWarning)  # every figure must be made
        return F.make_figures(short_recording, out, replay_path=short_replay)


# ----------------------------------------------------------------------------- the files


def test_three_pngs_are_written(figures_with_replay):
    assert [p.name for p in figures_with_replay] == list(F.FIGURE_FILES.values())
    for path in figures_with_replay:
        width, height, _ = read_png(path)
        assert 1000 <= width <= 3000 and 500 <= height <= 1500, (path.name, width, height)
        assert 30_000 < path.stat().st_size < 2_000_000, path.name
    folder = figures_with_replay[0].parent
    assert sorted(p.name for p in folder.iterdir()) == sorted(F.FIGURE_FILES.values())


def test_png_metadata_holds_the_configuration(figures_with_replay, short_recording,
                                              short_replay):
    for key, path in zip(F.FIGURE_FILES, figures_with_replay, strict=True):
        _, _, text = read_png(path)
        assert text["Software"] == f"eventkit {__version__}"
        assert text["Source"] == str(short_recording.resolve())
        assert text["Title"]
        config = json.loads(text["eventkit_config"])
        assert config["figure"] == key
        assert config["recording"] == str(short_recording.resolve())
        assert config["replay"] == str(short_replay.resolve())
        assert config["eventkit_version"] == __version__
    fig5, fig7, fig8 = (config_of(p)["sources"] for p in figures_with_replay)
    assert fig5["trajectory"].startswith("/online/headmotion")
    assert fig5["frequency_hz"] == pytest.approx(0.32, abs=0.02)
    assert fig7["widths"] == "/pole/width" and fig7["depth"] == "/depth"
    assert fig8["online"] == "/online/control" and fig8["replay"] == "/control"
    assert fig8["pole"] == "/scene"


def test_without_replay_the_online_groups_are_used(short_recording, tmp_path):
    paths = F.make_figures(short_recording, tmp_path / "new" / "figs")
    assert [p.name for p in paths] == list(F.FIGURE_FILES.values())
    fig7, fig8 = config_of(paths[1]), config_of(paths[2])
    assert fig7["replay"] is None
    assert fig7["sources"]["widths"] == "/online/pole/width"
    assert fig7["sources"]["depth"] == "/online/depth"
    assert fig8["sources"]["replay"] == ""


def test_existing_figures_are_replaced(short_recording, tmp_path):
    (tmp_path / F.FIGURE_FILES["fig5"]).write_bytes(b"old")
    F.make_figures(short_recording, tmp_path)
    read_png(tmp_path / F.FIGURE_FILES["fig5"])
    assert not list(tmp_path.glob("*.partial"))


# ----------------------------------------------------------------------------- the series


def test_spectrum_peak_of_a_synthetic_sinusoid():
    t = np.arange(0, 40_000_000, 20_000)  # 40 s at 50 Hz
    tau = t * 1e-6
    y = (0.112 * np.sin(2 * np.pi * 0.319 * tau + 0.7) + 0.02 * np.sin(2 * np.pi * 0.96 * tau)
         - 0.01 + 0.003 * tau)  # offset and drift are removed first
    freqs, amp = F.amplitude_spectrum(t, y)
    df = freqs[1] - freqs[0]
    k = int(np.argmax(amp))
    assert abs(freqs[k] - 0.319) <= df
    assert amp[k] == pytest.approx(0.112, rel=0.01)
    # the second, smaller sine: its own local peak, scaled the same way
    band = (freqs > 0.8) & (freqs < 1.1)
    assert freqs[band][np.argmax(amp[band])] == pytest.approx(0.96, abs=df)
    assert amp[band].max() == pytest.approx(0.02, rel=0.03)
    # far from both peaks: nearly nothing
    assert amp[(freqs > 1.5) & (freqs < 10)].max() < 1e-3
    # uneven sampling is put on a uniform grid first
    rng = np.random.default_rng(0)
    tj = t + rng.integers(-3000, 3000, t.size)
    tj[0] = 0
    yj = 0.112 * np.sin(2 * np.pi * 0.319 * tj * 1e-6)
    fj, aj = F.amplitude_spectrum(np.sort(tj), yj[np.argsort(tj)])
    assert fj[np.argmax(aj)] == pytest.approx(0.319, abs=2 * (fj[1] - fj[0]))
    assert aj.max() == pytest.approx(0.112, rel=0.02)


def test_spectrum_peak_agrees_with_the_head_motion_analysis():
    t = np.arange(0, 30_000_000, 10_000)
    y = 0.105 * np.sin(2 * np.pi * 0.3203 * t * 1e-6)
    motion = analyse_head_motion(t, y)
    freqs, amp = F.amplitude_spectrum(t, y)
    assert motion.frequency_fft_hz == pytest.approx(freqs[np.argmax(amp)],
                                                    abs=freqs[1] - freqs[0])
    assert motion.amplitude_fft_m == pytest.approx(amp.max(), rel=0.01)


def test_compare_with_truth_and_command_steps():
    stats = F.compare_with_truth([0, 5, 10, 30], [1.5, np.nan, 2.4, 9.0], [0, 10], [1.0, 2.0])
    # t=30 lies after the truth's span; the errors are |1.5 - 1| and |2.4 - 2|
    assert stats["n"] == 4 and stats["n_finite"] == 2
    assert stats["median_abs_error"] == pytest.approx(0.45)
    assert stats["median_rel_error"] == pytest.approx((0.5 + 0.2) / 2)
    t, c = F.command_steps([0, 100_000], [-1, 1], initial=0, t_end_us=300_000)
    assert t == pytest.approx([0.0, 0.1, 0.3]) and c.tolist() == [-1, 1, 1]
    t, c = F.command_steps([], [], initial=1)
    assert t.tolist() == [0.0] and c.tolist() == [1]


def _synthetic_recording(path: Path, *, with_command: bool) -> Path:
    """A straight crawl along +y at 0.04 m/s whose head swings 0.1 m at 0.32 Hz along x."""
    t = np.arange(10_000, 60_000_000, 10_000, dtype=np.int64)
    tau = t * 1e-6
    pos = np.stack([0.1 * np.sin(2 * np.pi * 0.32 * tau), -0.9 + 0.04 * tau,
                    np.full_like(tau, 0.046)], axis=1)
    with RecordingWriter(path, width=128, height=128, source="sim", t_offset=0) as w:
        w.append(make_events([0, 1000], [1, 2], [3, 4], [1, 0]))
        w.append_group("ground_truth", t=t, camera_pos=pos)
        if with_command:  # turning for the first 20 s, then 40 s straight
            w.append_group("robot", t=t, command=np.where(tau < 20, 1, 0).astype(np.int8))
    return path


def test_head_trajectory_from_ground_truth(tmp_path):
    rec = _synthetic_recording(tmp_path / "gt.h5", with_command=False)
    with h5py.File(rec) as h5:
        traj = F.read_head_trajectory(h5)
    assert traj.source.startswith("/ground_truth/camera_pos")
    tau = traj.t_us * 1e-6
    expected = 0.1 * np.sin(2 * np.pi * 0.32 * tau)  # + right of a +y heading is +x
    # the mean path is a straight line in time: remove its least-squares fit from the sine too
    basis = np.stack([np.ones_like(tau), tau], axis=1)
    expected -= basis @ np.linalg.lstsq(basis, expected, rcond=None)[0]
    assert np.max(np.abs(traj.lateral_m - expected)) < 1e-3
    with pytest.warns(F.FigureSkippedWarning, match="fig7_width_distance.png skipped"):
        paths = F.make_figures(rec, tmp_path / "out")
    assert [p.name for p in paths] == [F.FIGURE_FILES["fig5"], F.FIGURE_FILES["fig8"]]
    sources = config_of(paths[0])["sources"]
    assert sources["frequency_hz"] == pytest.approx(0.32, abs=1e-3)
    assert sources["amplitude_m"] == pytest.approx(0.1, rel=0.02)


def test_head_trajectory_takes_the_longest_straight_stretch(tmp_path):
    rec = _synthetic_recording(tmp_path / "gt.h5", with_command=True)
    with h5py.File(rec) as h5:
        traj = F.read_head_trajectory(h5)
    assert "straight stretch 20.0-60.0 s" in traj.source
    assert traj.t_us[0] == 20_000_000


# ----------------------------------------------------------------------------- missing data


@pytest.fixture(scope="module")
def pen_recording(shared_data, tmp_path_factory) -> Path:
    from eventkit.io.convert import convert

    path = tmp_path_factory.mktemp("pen") / "pen.h5"
    convert(shared_data / "dvs128_pen_sweeps.aedat", path)
    return path


def test_recording_without_ground_truth_raises(pen_recording, tmp_path):
    out = tmp_path / "figs"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the error says it all: no warnings on top
        with pytest.raises(EventkitError, match="no figure can be made") as info:
            F.make_figures(pen_recording, out)
    message = str(info.value)
    for missing in ("/online/headmotion", "/ground_truth/camera_pos", "/pole/width",
                    "/online/control/command"):
        assert missing in message
    assert not out.exists()


def test_recording_without_ground_truth_but_with_replay(pen_recording, tmp_path):
    from pipelines.replay import replay_file

    replay = replay_file(pen_recording, stage="control", out=tmp_path / "pen.replay.h5",
                         progress=False).output
    with pytest.warns(F.FigureSkippedWarning, match="fig5_head_motion.png skipped"):
        paths = F.make_figures(pen_recording, tmp_path / "figs", replay_path=replay)
    assert [p.name for p in paths] == [F.FIGURE_FILES["fig7"], F.FIGURE_FILES["fig8"]]
    fig7 = config_of(paths[0])["sources"]
    assert fig7["widths"] == "/pole/width" and fig7["ground_truth"] == ""
    fig8 = config_of(paths[1])["sources"]
    assert fig8["trajectory"] == "" and fig8["replay"] == "/control"
    assert read_png(paths[1])[0] < read_png(paths[0])[0]  # one panel only: narrower


def test_bad_replay_and_output_paths(short_recording, tmp_path):
    with pytest.raises(EventkitError, match="no such replay"):
        F.make_figures(short_recording, tmp_path, replay_path=tmp_path / "nope.h5")
    with pytest.raises(EventkitError, match="not an eventkit replay"):
        F.make_figures(short_recording, tmp_path, replay_path=short_recording)
    a_file = tmp_path / "file.png"
    a_file.write_bytes(b"")
    with pytest.raises(EventkitError, match="is a file"):
        F.make_figures(short_recording, a_file)
    with pytest.raises(EventkitError):
        F.make_figures(tmp_path / "missing.h5", tmp_path)

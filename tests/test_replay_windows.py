"""Replay's reading and detection (pipelines/replay_windows.py): the rows of a plain loop."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import pipelines.replay_windows as rw
from eventkit.io.recording import Recording, RecordingWriter
from eventkit.perception.chain import Perception, default_configs
from pipelines.demo import synthetic_approach
from pipelines.replay import EventInput, replay_file


@pytest.fixture(scope="module")
def gappy(tmp_path_factory):
    """Two seconds of the demo's approaching pole with a silent second inside (empty
    windows, reads without events) and a sparse tail."""
    events = synthetic_approach(2.0, seed=5)
    late = events[events["t"] >= 1_000_000].copy()
    late["t"] += 1_000_000
    sparse = late[::97].copy()
    sparse["t"] += 1_000_000
    stream = np.concatenate([events[events["t"] < 1_000_000], late, sparse])
    path = tmp_path_factory.mktemp("rec") / "gappy.h5"
    with RecordingWriter(path, width=128, height=128, source="synthetic", t_offset=0) as w:
        w.append(stream)
    return path


@pytest.mark.parametrize("window_us", [50_000, 7_000, 33_333, 1_000_000])
@pytest.mark.parametrize("max_events", [1 << 18, 3000])
def test_reads_cut_into_the_recordings_windows(gappy, monkeypatch, window_us, max_events):
    """The windows cut from reads are ``iter_time_windows``' (also where a read is too big
    and its windows are read one by one)."""
    monkeypatch.setattr(rw, "READ_MAX_EVENTS", max_events)
    source = EventInput(gappy)
    with Recording(gappy) as rec:
        expected = list(rec.iter_time_windows(window_us))
    got = list(source.windows(window_us))
    source.close()
    assert len(got) == len(expected)
    for (start, a), (b, until) in zip(expected, got, strict=True):
        assert until == start + window_us
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _groups(path):
    with h5py.File(path) as h5:
        return {f"{g}/{k}": h5[g][k][()] for g in h5 for k in h5[g]}


@pytest.mark.parametrize("window_ms", [50, 7])
def test_the_detector_thread_and_batches_give_the_serial_rows(gappy, tmp_path, monkeypatch,
                                                              window_ms):
    runs = {}
    for name, cores, batch in (("serial", 1, 1), ("batched", 1, 8), ("threads", 2, 8)):
        monkeypatch.setattr(rw, "_cores", lambda c=cores: c)
        monkeypatch.setattr(rw, "DETECT_BATCH", batch)
        runs[name] = _groups(replay_file(gappy, stage="all", out=tmp_path / f"{name}.h5",
                                         sets=[f"replay.window_ms={window_ms}"]).output)
    assert len(runs["serial"]["pole/t"]) > 10
    for name in ("batched", "threads"):
        assert runs[name].keys() == runs["serial"].keys()
        for key, value in runs["serial"].items():
            assert runs[name][key].tobytes() == value.tobytes(), (name, key)


def test_a_batch_not_cut_in_time_is_detected_window_by_window():
    """Windows whose ``until`` is their last event's time (imported chunks) may share a
    time with the next one: their spikes cannot be told apart by time."""
    events = synthetic_approach(0.3, seed=1)
    cuts = [0, 4000, 9000, len(events)]
    windows = [(int(events["t"][b - 1]), a, b) for a, b in zip(cuts, cuts[1:], strict=False)]
    assert not rw._cut_in_time(events, windows)
    chain, alone = (Perception(default_configs()) for _ in range(2))
    got = rw.detect_batch(chain, events, windows)
    for (until, a, b), lines in zip(windows, got, strict=True):
        assert lines.tobytes() == alone.detect(events[a:b], until=until).tobytes()

"""tonic takes a recording as it is: ``rec.sensor_size`` is ``(width, height, 2)`` and
``rec.events()`` a structured array with tonic's field names (t, x, y, p)."""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.events import make_events
from eventkit.io.convert import convert
from eventkit.io.recording import Recording, RecordingWriter

transforms = pytest.importorskip("tonic.transforms",
                                 reason="tonic is a test extra: pip install -e '.[test]'")

N_BINS = 5


def frames_by_hand(events: np.ndarray, width: int, height: int) -> np.ndarray:
    """(bins, polarity, y, x) counts with tonic's ``n_time_bins`` slicing: bins of
    ``(t_last - t_first) // n`` µs from the first event (integer µs, so the last few µs past
    ``n`` whole bins fall outside every bin)."""
    t = events["t"].astype(np.int64)
    window = (t[-1] - t[0]) // N_BINS
    k = (t - t[0]) // window
    keep = k < N_BINS
    frames = np.zeros((N_BINS, 2, height, width), dtype=np.int64)
    np.add.at(frames, (k[keep], events["p"][keep].astype(np.intp), events["y"][keep],
                       events["x"][keep]), 1)
    return frames


@pytest.fixture
def small_recording(tmp_path):
    rng = np.random.default_rng(7)
    n, width, height = 4000, 64, 48
    t = 1_000_000 + np.cumsum(rng.integers(0, 50, n))
    x = rng.integers(0, width, n)
    y = rng.integers(0, height, n)
    x[:3], y[:3] = [width - 1, 0, 0], [0, height - 1, 0]  # corners: orientation shows
    events = make_events(t, x, y, rng.integers(0, 2, n))
    path = tmp_path / "small.h5"
    with RecordingWriter(path, width=width, height=height, source="test") as w:
        w.append(events)
    return path


def test_to_frame_matches_a_numpy_histogram(small_recording):
    with Recording(small_recording) as rec:
        assert rec.sensor_size == (64, 48, 2)
        events = rec.events()
        before = events.copy()
        frames = transforms.ToFrame(sensor_size=rec.sensor_size,
                                          n_time_bins=N_BINS)(events)
    assert frames.shape == (N_BINS, 2, 48, 64)  # (time, polarity, y = row, x = column)
    np.testing.assert_array_equal(frames, frames_by_hand(events, 64, 48))
    np.testing.assert_array_equal(events, before)  # tonic did not modify our array
    first = events[0]
    assert frames[0, first["p"], 0, 63] >= 1  # the event at x = width-1, y = 0 (top right)


def test_denoise_and_drop_event_run_on_a_recording(small_recording):
    with Recording(small_recording) as rec:
        events = rec.events()
    kept = transforms.Denoise(filter_time=10_000)(events)
    assert kept.dtype == events.dtype and 0 < len(kept) <= len(events)
    assert np.isin(kept, events).all()
    np.random.seed(0)  # noqa: NPY002 - DropEvent draws from NumPy's global generator
    dropped = transforms.DropEvent(p=0.5)(events)
    assert dropped.dtype == events.dtype and 0 < len(dropped) < len(events)
    assert np.isin(dropped, events).all() and (np.diff(dropped["t"]) >= 0).all()


def test_to_frame_on_a_real_recording(tmp_path, shared_data):
    path = convert(shared_data / "dvxplorer_person.aedat4", tmp_path / "person.h5").path
    with Recording(path) as rec:
        assert rec.sensor_size == (320, 240, 2)
        events = rec.events()
        frames = transforms.ToFrame(sensor_size=rec.sensor_size,
                                          n_time_bins=N_BINS)(events)
    np.testing.assert_array_equal(frames, frames_by_hand(events, 320, 240))
    assert frames.sum() > 0.99 * len(events)

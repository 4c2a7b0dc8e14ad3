"""The replay stage ``headmotion`` (pipelines/headmotion.py) on synthetic and recorded runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from eventkit.errors import EventkitError
from eventkit.events import make_events
from eventkit.io.recording import Recording, RecordingWriter
from eventkit.perception.headmotion import lateral_line, lateral_moving_average
from pipelines.headmotion import headmotion_group, straight_segments

GT_DT_US = 10_000   # ground truth every 10 ms, as the recorder writes it
ROBOT_DT_US = 2_000  # control ticks


def write_synthetic(path, *, duration_s=30.0, freq=0.3, amp=0.08, phase=0.4, speed=0.04,
                    heading_deg=90.0, radius_m=None, command=None, gait_hz=0.3,
                    angle_scale=0.5, ground_truth=True):
    """A recording whose camera crawls at ``speed`` along a line (or a circle of
    ``radius_m``, turning left) and swings ``amp·sin(2π·freq·t + phase)`` to the right of it.

    The head angle is ``asin(angle_scale·sin(2π·freq·t + phase))``, so that the lateral
    offset is exactly ``(amp/angle_scale)·sin θ``: Eq. 5 with a = amp/angle_scale, b = 0.
    """
    t_gt = np.arange(0, int(duration_s * 1e6) + 1, GT_DT_US, dtype=np.int64)
    t_rb = np.arange(0, int(duration_s * 1e6) + 1, ROBOT_DT_US, dtype=np.int64)
    s = speed * t_gt * 1e-6
    h = math.radians(heading_deg)
    if radius_m is None:
        centre = np.stack([s * math.cos(h), s * math.sin(h)], axis=1)
        tangent = np.tile([math.cos(h), math.sin(h)], (t_gt.size, 1))
    else:
        ang = h + s / radius_m
        centre = radius_m * np.stack([np.sin(ang) - math.sin(h), -np.cos(ang) + math.cos(h)],
                                     axis=1)
        tangent = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    right = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    swing = amp * np.sin(2 * np.pi * freq * t_gt * 1e-6 + phase)
    xy = centre + swing[:, None] * right
    pos = np.column_stack([xy, np.full(t_gt.size, 0.046)])
    angle = np.arcsin(angle_scale * np.sin(2 * np.pi * freq * t_rb * 1e-6 + phase))
    cmd = np.zeros(t_rb.size, np.int8) if command is None else command(t_rb).astype(np.int8)
    config = {"sim": {"cpg": {"frequency_hz": gait_hz}}}
    with RecordingWriter(path, width=128, height=128, source="sim", config=config,
                         t_offset=0) as w:
        w.append(make_events([0, 1000], [1, 2], [3, 4], [1, 0]))
        if ground_truth:
            w.append_group("ground_truth", t=t_gt, camera_pos=pos)
            w.append_group("robot", t=t_rb, head_angle=angle, command=cmd)
    return path


def test_straight_segments_by_hand():
    # zeros at ticks 0-1, 3-5, 7: three runs, the middle one longest
    t = [0, 2, 4, 6, 8, 10, 12, 14]
    c = [0, 0, 1, 0, 0, 0, -1, 0]
    assert straight_segments(t, c) == [(0, 2), (6, 10), (14, 14)]
    assert straight_segments(t, [1] * 8) == []


def test_lateral_line_matches_the_calibration_code():
    from recorders.calibration import lateral_offsets  # sets MUJOCO_GL before mujoco

    rng = np.random.default_rng(3)
    t = np.arange(0, 20_000_000, 10_000)
    xy = np.stack([0.1 * np.sin(2e-6 * t) + rng.normal(0, 0.003, t.size),
                   0.04e-6 * t + 0.01 * rng.normal(size=t.size)], axis=1)
    np.testing.assert_allclose(lateral_line(t, xy), lateral_offsets(t, xy.copy()), atol=1e-12)


def test_moving_average_path_follows_a_circle():
    # swing of 0.05 m at exactly the window's frequency on a 2 m circle: only the swing stays
    t = np.arange(0, 30_000_000, 10_000)
    s = 0.04e-6 * t
    c = 2.0 * np.stack([np.sin(s / 2.0), 1 - np.cos(s / 2.0)], axis=1)
    right = np.stack([np.sin(s / 2.0), -np.cos(s / 2.0)], axis=1)
    swing = 0.05 * np.sin(2 * np.pi * 0.32e-6 * t)
    tt, lat, v = lateral_moving_average(t, c + swing[:, None] * right, 1 / 0.32)
    half = np.searchsorted(t, tt[0])
    assert half == pytest.approx(1 / 0.32 / 2 / 0.01, abs=1)  # half a period lost per end
    # the chord of the path's curvature over the window (s²/8R ≈ 1 mm) is the residual
    np.testing.assert_allclose(lat, swing[half:half + tt.size], atol=2e-3)
    assert v == pytest.approx(0.04, rel=1e-3)


def test_synthetic_straight_segment(tmp_path):
    # turning 0-5 s and 25-30 s, straight in between: the straight 20 s are analysed
    def command(t):
        return np.where(t < 5_000_000, 1, np.where(t <= 25_000_000, 0, -1))

    path = write_synthetic(tmp_path / "s.h5", command=command)
    with Recording(path) as rec:
        attrs, data = headmotion_group(rec)
    assert attrs["segment"] == "straight" and attrs["segment_note"] == ""
    assert attrs["mean_path"] == "moving_average"
    half_us = 0.5 / 0.3 * 1e6  # the moving average's half window (gait 0.3 Hz)
    assert attrs["segment_t0_us"] == pytest.approx(5_000_000 + half_us, abs=GT_DT_US)
    assert attrs["segment_t1_us"] == pytest.approx(25_000_000 - half_us, abs=GT_DT_US)
    assert attrs["frequency_hz"] == pytest.approx(0.3, rel=1e-3)
    assert attrs["amplitude_m"] == pytest.approx(0.08, rel=1e-2)
    assert attrs["speed_m_s"] == pytest.approx(0.04, rel=1e-3)
    # lateral = (0.08 / 0.5)·sin θ exactly: Eq. 5 with a = 0.16 m, b = 0
    assert attrs["model_a"] == pytest.approx(0.16, rel=1e-2)
    assert attrs["model_b"] == pytest.approx(0.0, abs=1e-3)
    assert data["t"].dtype == np.int64 and data["t"].size == attrs["n_samples"]
    assert data["lateral"].shape == data["t"].shape == data["measured"].shape
    expected = 0.08 * np.sin(2 * np.pi * 0.3 * data["t"] * 1e-6 + 0.4)
    np.testing.assert_allclose(data["lateral"], expected, atol=1e-3)
    json.dumps(attrs)  # plain Python values


def test_synthetic_without_straight_segment_uses_the_whole_run(tmp_path):
    # alternating commands every 2 s: no straight run of 3 gait periods (10 s at 0.3 Hz)
    path = write_synthetic(tmp_path / "t.h5", duration_s=20.0, heading_deg=60.0,
                           command=lambda t: (t // 2_000_000) % 2)
    with Recording(path) as rec:
        attrs, _ = headmotion_group(rec)
        forced, _ = headmotion_group(rec, straight_only=False)
    assert attrs["segment"] == "whole_run"
    assert "no straight segment" in attrs["segment_note"]
    assert forced["segment"] == "whole_run" and forced["segment_note"] == "straight_only=False"
    # after settle_s = 1 s and half a period at each end
    assert attrs["segment_t0_us"] == pytest.approx(1e6 + 0.5 / 0.3 * 1e6, abs=GT_DT_US)
    for a in (attrs, forced):
        assert a["frequency_hz"] == pytest.approx(0.3, rel=1e-3)
        assert a["amplitude_m"] == pytest.approx(0.08, rel=1e-2)


def test_synthetic_curved_path(tmp_path):
    # a 3 m circle: the straight-line mean path would leave a large bow in the offset
    path = write_synthetic(tmp_path / "c.h5", duration_s=40.0, radius_m=3.0, freq=0.32,
                           gait_hz=0.32, amp=0.1)
    with Recording(path) as rec:
        attrs, _ = headmotion_group(rec)
    assert attrs["mean_path"] == "moving_average"
    assert attrs["frequency_hz"] == pytest.approx(0.32, rel=1e-3)
    assert attrs["amplitude_m"] == pytest.approx(0.1, rel=1e-2)


def test_short_span_uses_the_line(tmp_path):
    # 5 s < 3 periods of 0.3 Hz: the least-squares line, nothing skipped (5 s < 1 s + 2 periods)
    path = write_synthetic(tmp_path / "l.h5", duration_s=5.0)
    with Recording(path) as rec:
        attrs, data = headmotion_group(rec)
    assert attrs["mean_path"] == "line" and attrs["segment"] == "whole_run"
    assert attrs["segment_t0_us"] == 0
    assert attrs["frequency_hz"] == pytest.approx(0.3, rel=0.02)


def test_no_ground_truth_is_a_clear_error(tmp_path):
    path = write_synthetic(tmp_path / "real.h5", ground_truth=False)
    with Recording(path) as rec, pytest.raises(EventkitError, match="needs /ground_truth"):
        headmotion_group(rec)


def test_short_recording(short_recording):
    # 4 s of paper case 2 is 1.28 gait periods, the first of them with the CPG's amplitude
    # still growing from 0: FFT bins are 0.25 Hz wide and the sine fit sees a growing swing,
    # so only the right neighbourhood can be asserted (measured: 0.379 Hz for the straight
    # crawl the controller now makes in its first 6 s; 0.311 Hz when it turned at once).
    # test_twelve_second_recording asserts 1 %.
    with Recording(short_recording) as rec:
        attrs, data = headmotion_group(rec)
    assert attrs["gait_frequency_hz"] == pytest.approx(0.32)
    assert attrs["segment"] == "whole_run" and attrs["mean_path"] == "line"
    assert attrs["frequency_hz"] == pytest.approx(0.32, rel=0.25)
    assert 0.03 < attrs["amplitude_m"] < 0.15
    assert np.all(np.diff(data["t"]) > 0)


@pytest.fixture(scope="module")
def recording_12s(tmp_path_factory):
    """12 s of paper case 2 (seed 0): 3.8 gait periods, enough for the moving-average path."""
    from recorders.loop import RecordConfig, record

    path = tmp_path_factory.mktemp("hm12") / "paper-case2-12s.h5"
    record(RecordConfig(scene="paper-case2", duration_s=12.0), path, progress=False)
    return path


def test_twelve_second_recording(recording_12s):
    # 7.9 s analysed (1 s settle, half a period off each end), 2.5 periods: within 1 % of the
    # gait (measured 0.3201 Hz, +0.03 %; the full 60 s run gives 0.3212 Hz)
    with Recording(recording_12s) as rec:
        attrs, data = headmotion_group(rec)
    assert attrs["mean_path"] == "moving_average"
    assert attrs["frequency_hz"] == pytest.approx(0.32, rel=0.01)
    assert 0.04 < attrs["amplitude_m"] < 0.12  # closed loop: ≈ 0.065 m (straight: 0.105 m)
    assert 0.02 < attrs["speed_m_s"] < 0.06
    assert np.isfinite(attrs["model_a"]) and np.isfinite(attrs["model_b"])

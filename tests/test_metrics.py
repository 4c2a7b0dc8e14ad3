"""Metrics against ground truth (pipelines/metrics.py): hand-made arrays, then the fixtures."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from eventkit.errors import EventkitError
from eventkit.events import make_events
from eventkit.io.recording import RecordingWriter
from pipelines.metrics import (
    command_agreement,
    command_switches,
    depth_errors,
    headmotion_metrics,
    metrics_table,
    recording_metrics,
    write_table,
)
from pipelines.pole_metrics import in_view, pole_detection, pole_errors, pole_good, truth_at

SLOT = 50_000


def test_truth_interpolation_by_hand():
    # halfway between (10 ms, 4 px) and (20 ms, 6 px) is 5 px; outside the samples NaN
    out = truth_at([10_000, 20_000], [4.0, 6.0], [15_000, 10_000, 25_000, 5_000])
    assert out[:2].tolist() == [5.0, 4.0]
    assert np.isnan(out[2:]).all()
    # a NaN sample poisons the interval next to it only
    out = truth_at([0, 10, 20], [1.0, np.nan, 3.0], [0, 5, 15, 20])
    assert out[0] == 1.0 and out[3] == 3.0 and np.isnan(out[1:3]).all()


def test_in_view_edges():
    # column 0 is in, 128 is out; width exactly 1 px is in, 0.99 out
    got = in_view([1.0, 1.0, 0.99, 5.0, 5.0], [0.0, 128.0, 64.0, 127.9, np.nan], 128)
    assert got.tolist() == [True, False, False, True, False]


def truth_500ms():
    """Ground truth every 10 ms over 0-500 ms (10 slots of 50 ms):
    slots 0-5 end in view (width 5 px, column 60), slot 6 (ends 350 ms) the pole is off the
    right edge (column 130), slots 7-9 it is 0.5 px wide (too far), slot ends 400-500 ms."""
    t = np.arange(0, 500_001, 10_000)
    width = np.where(t < 375_000, 5.0, 0.5)
    col = np.where((t > 325_000) & (t < 375_000), 130.0, 60.0)
    return t, width, col


def test_pole_detection_by_hand():
    t, width, col = truth_500ms()
    # poles stamped at the ends of slots 0, 1, 3 (in view), 6 (off the edge) and 8 (too thin);
    # the one at 120 ms lies in slot 2 (100-150 ms], as a mid-slot time stamp would
    poles = [50_000, 100_000, 120_000, 200_000, 350_000, 450_000]
    r = pole_detection(poles, SLOT, t, width, col, sensor_width=128)
    # in view: slots 0-5 (ends 50..300 ms) = 6; detected among them: 0, 1, 2, 3 = 4
    assert r["slots"] == 10
    assert r["slots_in_view"] == 6
    assert r["detected_in_view"] == 4
    assert r["any_detection_rate"] == pytest.approx(4 / 6)
    assert r["detections"] == 6
    assert r["detections_out_of_view"] == 2  # slots 6 and 8
    # t_end cuts the last slots: up to 260 ms, slots 0-4 (5, all in view), detected 0-3
    r = pole_detection(poles, SLOT, t, width, col, sensor_width=128, t_end_us=260_000)
    assert (r["slots"], r["slots_in_view"], r["detected_in_view"]) == (5, 5, 4)
    # nothing in view: the rate is undefined, not 0
    r = pole_detection([], SLOT, t, np.zeros_like(width), col, sensor_width=128)
    assert r["slots_in_view"] == 0 and math.isnan(r["any_detection_rate"])


def test_pole_errors_by_hand():
    t, width, col = truth_500ms()
    # truth at 50, 100, 200 ms: width 5, column 60. At 355 ms it is off the edge (130 px), so
    # that pole is ignored; the NaN-width pole is ignored too.
    pt = [50_000, 100_000, 200_000, 250_000, 355_000]
    w = [6.0, 3.0, 5.5, np.nan, 5.0]
    c = [61.0, 57.0, 60.0, 60.0, 131.0]
    r = pole_errors(pt, w, c, t, width, col, sensor_width=128)
    assert r["pole_errors_n"] == 3
    # width errors +1, -2, +0.5 -> |e| = 1, 2, 0.5: median 1; p90 = 1 + 0.8·(2 − 1) = 1.8
    assert r["pole_width_abs_err_median_px"] == pytest.approx(1.0)
    assert r["pole_width_abs_err_p90_px"] == pytest.approx(1.8)
    assert r["pole_width_bias_px"] == pytest.approx(0.5)
    # column errors +1, -3, 0 -> |e| = 1, 3, 0: median 1; p90 = 1 + 0.8·2 = 2.6; bias 0
    assert r["pole_col_abs_err_median_px"] == pytest.approx(1.0)
    assert r["pole_col_abs_err_p90_px"] == pytest.approx(2.6)
    assert r["pole_col_bias_px"] == pytest.approx(0.0)


def test_pole_errors_interpolate_truth_at_the_pole_time():
    # truth column moves 60 -> 70 px over 0-100 ms; a pole at 25 ms reading 62.5 is exact
    r = pole_errors([25_000], [5.0], [62.5], [0, 100_000], [5.0, 5.0], [60.0, 70.0],
                    sensor_width=128)
    assert r["pole_col_abs_err_median_px"] == pytest.approx(0.0, abs=1e-12)
    assert r["pole_width_abs_err_median_px"] == pytest.approx(0.0, abs=1e-12)


def test_depth_errors_by_hand():
    # true depth falls linearly 3.0 -> 0.0 m over 0-3 s: 3.0, 2.0, 1.0, 0.4 m at 0, 1, 2, 2.6 s
    t_truth, d_truth = [0, 3_000_000], [3.0, 0.0]
    t = [0, 1_000_000, 2_000_000, 2_600_000, 2_800_000]
    est = [3.6, 1.5, 1.1, 0.5, np.nan]
    r = depth_errors(t, est, t_truth, d_truth)
    # 5 rows (truth 3, 2, 1, 0.4, 0.2 m), 4 defined; |e| = 0.6, 0.5, 0.1, 0.1 -> median 0.3;
    # relative 0.2, 0.25, 0.1, 0.25 -> median 0.225; signed +0.6, -0.5, +0.1, +0.1 -> 0.1
    assert r["n"] == 5 and r["defined"] == pytest.approx(0.8)
    assert r["abs_err_median_m"] == pytest.approx(0.3)
    assert r["rel_err_median"] == pytest.approx(0.225)
    assert r["bias_m"] == pytest.approx(0.1)
    # the approach (0.5-2.5 m): only the rows at 2.0 and 1.0 m; |e| 0.5, 0.1 -> 0.3
    r = depth_errors(t, est, t_truth, d_truth, depth_range_m=(0.5, 2.5))
    assert r["n"] == 2 and r["defined"] == 1.0
    assert r["abs_err_median_m"] == pytest.approx(0.3)
    assert r["rel_err_median"] == pytest.approx((0.25 + 0.1) / 2)
    # nothing defined
    r = depth_errors([0], [np.nan], t_truth, d_truth)
    assert r["n"] == 1 and r["defined"] == 0.0 and math.isnan(r["abs_err_median_m"])


def test_command_agreement_by_hand():
    same = command_agreement([1, 2, 3], [0, 1, -1], [1, 2, 3], [0, 1, -1])
    assert same == {"matched": 3, "agreement": 1.0, "identical": True}
    # replay has one row more (t=4) and differs at t=2: 3 matched, 2 equal
    r = command_agreement([1, 2, 3, 4], [0, 1, -1, 1], [1, 2, 3], [0, -1, -1])
    assert r["matched"] == 3 and r["agreement"] == pytest.approx(2 / 3)
    assert r["identical"] is False
    none = command_agreement([1], [0], [2], [0])
    assert none["matched"] == 0 and math.isnan(none["agreement"])


def test_headmotion_metrics_by_hand():
    # a 0.1 m sinusoid at 0.33 Hz, 4 periods, on top of a 5 mm/s drift: √2·RMS after
    # removing the drift is 0.1 m; the gait says 0.32 Hz -> +3.125 %; a reconstruction off by
    # a constant 1 cm leaves a fit residual of 0.01 m RMS
    t = np.arange(0, int(4 / 0.33 * 1e6), 10_000)
    y = 0.1 * np.sin(2 * np.pi * 0.33 * t * 1e-6) + 0.005 * t * 1e-6
    r = headmotion_metrics(0.33, 0.099, t, y + 0.01, t, y, gait_frequency=0.32)
    assert r["headmotion_frequency_rel_err"] == pytest.approx(0.01 / 0.32)
    assert r["headmotion_amplitude_truth_m"] == pytest.approx(0.1, rel=0.02)
    assert r["headmotion_fit_residual_amplitude_rel"] == pytest.approx(-0.01, abs=0.02)
    assert r["headmotion_fit_residual_rms_m"] == pytest.approx(0.01)


def test_no_ground_truth_is_an_error(tmp_path):
    path = tmp_path / "real.h5"
    with RecordingWriter(path, width=128, height=128, source="aedat2") as w:
        w.append(make_events([0, 10], [1, 2], [3, 4], [1, 0]))
    with pytest.raises(EventkitError, match="need /ground_truth"):
        recording_metrics(path, None)


@pytest.fixture(scope="module")
def row(short_recording, short_replay):
    return recording_metrics(short_recording, short_replay)


EXPECTED_KEYS = {
    "file", "replay", "evaluated", "scene", "seed", "outcome", "reached", "t_end_s",
    "final_distance_m", "pole_slots", "pole_slots_in_view", "pole_detected_in_view",
    "pole_any_detection_rate", "pole_detections_out_of_view", "pole_errors_n",
    "pole_good_rate", "pole_good_far_rate", "pole_good_mid_rate", "pole_good_near_rate",
    "pole_both_edges_slots", "pole_near_width_abs_err_p90_px", "control_switches",
    "pole_width_abs_err_median_px", "pole_width_abs_err_p90_px", "pole_col_abs_err_median_px",
    "pole_col_abs_err_p90_px", "depth_paper_abs_err_median_m", "depth_paper_rel_err_median",
    "depth_robust_abs_err_median_m", "depth_robust_rel_err_median",
    "depth_paper_approach_abs_err_median_m", "depth_robust_approach_rel_err_median",
    "headmotion_frequency_hz", "headmotion_amplitude_m", "gait_frequency_hz",
    "headmotion_frequency_rel_err", "headmotion_fit_residual_amplitude_rel", "control_agreement",
    "control_identical",
}


def test_recording_metrics_on_the_fixture(row, short_recording):
    assert EXPECTED_KEYS <= set(row)
    json.dumps(row)  # flat, plain Python values
    assert all(isinstance(v, (int, float, str)) for v in row.values())
    assert row["file"] == short_recording.name and row["evaluated"] == "replay"
    assert row["scene"] == "paper-case2" and row["seed"] == 0
    # 4 s run of paper case 2: timeout far from the pole (2.47 m at the start)
    assert row["outcome"] == "timeout" and row["reached"] is False
    assert row["t_end_s"] == pytest.approx(4.0, abs=0.02)
    assert 2.0 < row["final_distance_m"] < 2.6
    # 80 slots of 50 ms; the pole is in view from the start
    assert row["pole_slots"] == 80
    assert 40 <= row["pole_slots_in_view"] <= 80
    assert 0.3 <= row["pole_any_detection_rate"] <= 1.0
    assert 0 <= row["pole_col_abs_err_median_px"] < 10
    assert 0 <= row["pole_width_abs_err_median_px"] < 5
    assert row["pole_col_abs_err_p90_px"] >= row["pole_col_abs_err_median_px"]
    # depths: one row per pole; the true depth starts at 2.47 m and swings up to 2.54 m with
    # the head, so part of the run lies beyond the approach (0.5-2.5 m)
    assert row["depth_paper_n"] == row["depth_robust_n"] == row["pole_detections"]
    assert 0 < row["depth_paper_approach_n"] < row["depth_paper_n"]
    for name in ("paper", "robust"):
        d = row[f"depth_{name}_defined"]
        assert math.isnan(d) or 0 <= d <= 1
    # head motion: computed from ground truth (the replay has no /headmotion yet)
    assert row["headmotion_source"] in ("computed", "replay")
    assert row["gait_frequency_hz"] == pytest.approx(0.32)
    assert abs(row["headmotion_frequency_rel_err"]) < 0.25  # 4 s: see test_headmotion_stage
    assert 0.03 < row["headmotion_amplitude_m"] < 0.15
    assert row["calibration_frequency_hz"] == pytest.approx(0.32, rel=0.01)
    # replay reproduces the online run
    assert row["control_n"] == row["control_n_online"] > 0
    assert row["control_matched"] == row["control_n"]
    assert row["control_agreement"] == 1.0 and row["control_identical"] is True


def test_online_outputs_give_the_same_perception_metrics(row, short_recording):
    online = recording_metrics(short_recording, None)
    assert set(online) == set(row)
    assert online["evaluated"] == "online" and math.isnan(online["control_agreement"])
    for key in ("pole_any_detection_rate", "pole_col_abs_err_median_px",
                "depth_robust_abs_err_median_m"):
        assert online[key] == row[key] or (math.isnan(online[key]) and math.isnan(row[key]))


def test_table_and_round_trips(row, tmp_path):
    other = dict(row, file="other.h5", final_distance_m=float("nan"))
    df = metrics_table([row, other])
    assert df.columns[0] == "file" and len(df) == 2
    for name in ("m.csv", "m.json"):
        path = write_table(df, tmp_path / name)
        assert path == tmp_path / name and not (tmp_path / f"{name}.partial").exists()
        # read with exact float parsing: the files hold the values exactly
        back = (pd.read_csv(path) if name.endswith(".csv")
                else pd.DataFrame(json.loads(path.read_text())))
        assert back.columns.tolist() == df.columns.tolist()
        for col in df.columns:
            a, b = df[col].tolist(), back[col].tolist()
            if isinstance(a[0], str):
                # CSV reads an empty string (e.g. "replay" of an online row) back as NaN
                assert [x if isinstance(x, str) else "" for x in b] == a
            else:
                np.testing.assert_allclose(np.asarray(b, float), np.asarray(a, float),
                                           rtol=0, equal_nan=True)
    records = json.loads((tmp_path / "m.json").read_text())
    assert isinstance(records, list) and records[1]["final_distance_m"] is None
    # overwriting replaces the file whole
    write_table(df.iloc[:1], tmp_path / "m.csv")
    assert len(pd.read_csv(tmp_path / "m.csv")) == 1


def test_write_table_refuses_unknown_extensions(tmp_path):
    df = metrics_table([{"file": "a.h5", "x": 1.0}])
    for name in ("m.txt", "m", "m.parquet"):
        with pytest.raises(EventkitError, match=r"\.csv or \.json"):
            write_table(df, tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(EventkitError, match="does not exist"):
        write_table(df, tmp_path / "missing" / "m.csv")


def test_headmotion_taken_from_the_replay_group(short_recording, short_replay, tmp_path):
    # the replay's /headmotion group, when there is one, is what the row reports
    import shutil

    import h5py

    from eventkit.io.recording import Recording
    from pipelines.headmotion import headmotion_group

    replay = tmp_path / "with-hm.replay.h5"
    shutil.copy(short_replay, replay)
    with Recording(short_recording) as rec:
        attrs, data = headmotion_group(rec)
    attrs = dict(attrs, frequency_hz=0.33)  # marked, to see where the row's value comes from
    with h5py.File(replay, "a") as f:
        if "headmotion" in f:  # replay --stage control writes one already: replace it
            del f["headmotion"]
        g = f.create_group("headmotion")
        g.attrs.update(attrs)
        for k, v in data.items():
            g.create_dataset(k, data=v)
    r = recording_metrics(short_recording, replay)
    assert r["headmotion_source"] == "replay"
    assert r["headmotion_frequency_hz"] == 0.33
    assert r["headmotion_frequency_rel_err"] == pytest.approx(0.01 / 0.32)
    assert r["headmotion_amplitude_m"] == attrs["amplitude_m"]
    assert r["headmotion_fit_residual_rms_m"] == pytest.approx(attrs["rms_residual_m"],
                                                               rel=1e-9)


def test_mismatched_pair_is_refused(short_replay, tmp_path):
    import shutil

    other = tmp_path / "other.h5"
    with RecordingWriter(other, width=128, height=128, source="sim") as w:
        w.append(make_events([0, 10], [1, 2], [3, 4], [1, 0]))
        w.append_group("ground_truth", t=np.array([0, 10_000]),
                       pole_distance=np.array([1.0, 1.0]))
    shutil.copy(short_replay, tmp_path / "x.replay.h5")
    with pytest.raises(EventkitError, match="is the replay of paper-case2-4s.h5"):
        recording_metrics(other, tmp_path / "x.replay.h5")


def test_pole_good_counts_only_right_answers():
    # truth: 10 slots; slots 0-3 a far pole (5 px at column 60), slots 4-6 a near pole (30 px
    # at column 64), slot 7 the near pole with its right edge past the sensor (column 120),
    # slots 8-9 mid (12 px at column 40)
    t = np.arange(0, 500_001, 10_000)
    width = np.select([t <= 200_000, t <= 400_000], [5.0, 30.0], 12.0)
    col = np.select([t <= 200_000, t <= 350_000, t <= 400_000], [60.0, 64.0, 120.0], 40.0)
    poles_t = [50_000, 100_000, 150_000, 250_000, 300_000, 350_000, 400_000, 450_000]
    poles_w = [5.9, 6.1, 5.0, 32.9, 26.0, 30.0, 30.0, 12.0]
    poles_c = [61.9, 60.0, 62.5, 64.0, 64.0, 64.0, 120.0, 40.0]
    r = pole_good(poles_t, poles_w, poles_c, SLOT, t, width, col, sensor_width=128)
    # both edges in view: all slots but 7 (edges 105-135) -> 9; good by hand:
    # slot 0 (dw 0.9, dc 1.9) yes, 1 (dw 1.1) no, 2 (dc 2.5) no, 3 (no pole) no,
    # 4 (dw 2.9 <= 3) yes, 5 (dw 4 > 3) no, 6 yes, 8 yes, 9 (no pole) no
    assert r["both_edges_slots"] == 9 and r["good_slots"] == 4
    assert r["good_rate"] == pytest.approx(4 / 9)
    assert (r["good_far_slots"], r["good_mid_slots"], r["good_near_slots"]) == (4, 2, 3)
    assert r["good_far_rate"] == pytest.approx(1 / 4)
    assert r["good_mid_rate"] == pytest.approx(1 / 2)
    assert r["good_near_rate"] == pytest.approx(2 / 3)
    # errors per bin over the slots holding a pole: near |dw| = 2.9, 4, 0 -> median 2.9
    assert r["near_width_abs_err_median_px"] == pytest.approx(2.9)
    assert r["far_col_abs_err_p90_px"] == pytest.approx(np.percentile([1.9, 0, 2.5], 90))
    # no slot with both edges in view: undefined, not 0
    r = pole_good([], [], [], SLOT, t, np.full(t.shape, 300.0), col, sensor_width=128)
    assert r["both_edges_slots"] == 0 and math.isnan(r["good_rate"])


def test_command_switches_by_hand():
    assert command_switches([1, 1, -1, -1, -1, 1]) == 3  # from the initial 0: 0->1->-1->1
    assert command_switches([0, 0, 0]) == 0

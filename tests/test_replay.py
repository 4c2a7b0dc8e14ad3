"""Batch replay: output layout, configuration stored, equivalence of input routes."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from eventkit.cli import main
from eventkit.errors import ConfigError, OutputExistsError
from eventkit.io.convert import convert
from eventkit.io.recording import RecordingWriter
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import detect_poles
from eventkit.perception.snn import HoughSNN
from pipelines.demo import synthetic_approach
from pipelines.replay import output_path, replay_file


@pytest.fixture(scope="module")
def approach(tmp_path_factory):
    """Two seconds of the demo's swinging, approaching pole (known ground truth)."""
    events = synthetic_approach(2.0, seed=3)
    path = tmp_path_factory.mktemp("rec") / "approach.h5"
    with RecordingWriter(path, width=128, height=128, source="synthetic", t_offset=0) as w:
        w.append(events)
    return path, events


def read_group(path, group):
    with h5py.File(path, "r") as h5:
        return {k: v[()] for k, v in h5[group].items()}


def test_pole_stage_writes_snn_and_pole_groups_equal_to_the_library(approach, tmp_path):
    path, events = approach
    result = replay_file(path, stage="pole", out=tmp_path)
    assert result.output == tmp_path / "approach.replay.h5"
    spikes = HoughSNN().process(events)
    snn = read_group(result.output, "snn")
    np.testing.assert_array_equal(snn["theta"], spikes["theta"])
    np.testing.assert_array_equal(snn["t"], spikes["t"])
    poles = detect_poles(spikes, PoleConfig(), events=events)
    pole = read_group(result.output, "pole")
    np.testing.assert_array_equal(pole["t"], poles["t"])
    np.testing.assert_array_equal(pole["width"], poles["width"])
    assert result.rows == {"snn": len(spikes), "pole": len(poles)} and len(poles) > 20
    with h5py.File(result.output) as h5:
        config = json.loads(h5.attrs["config"])
        assert h5.attrs["complete"] and config["snn"]["threshold"] == 40.0
        assert config["pole"]["slot_ms"] == 50.0 and config["perception"]["detector"] == "snn"


def test_snn_stage_writes_only_snn(approach, tmp_path):
    path, _ = approach
    out = replay_file(path, stage="snn", out=tmp_path / "only.h5").output
    with h5py.File(out) as h5:
        assert set(h5) == {"snn"}


def test_set_overrides_reach_the_stages_and_the_stored_config(approach, tmp_path):
    path, events = approach
    out = replay_file(path, stage="snn", out=tmp_path / "t30.h5",
                      sets=["snn.threshold=30"]).output
    from eventkit.perception.snn import SNNConfig

    expected = HoughSNN(SNNConfig(threshold=30)).process(events)
    assert len(read_group(out, "snn")["t"]) == len(expected)
    with h5py.File(out) as h5:
        assert json.loads(h5.attrs["config"])["snn"]["threshold"] == 30.0
    with pytest.raises(ConfigError, match="threshold"):
        replay_file(path, stage="snn", out=tmp_path / "x.h5", sets=["snn.thresold=3"])
    assert not (tmp_path / "x.h5").exists()


def test_slot_ms_flag_sets_the_pole_slot(approach, tmp_path):
    path, _ = approach
    out = replay_file(path, out=tmp_path / "s20.h5", slot_ms=20).output
    t = read_group(out, "pole")["t"]
    assert len(t) and np.all(t % 20_000 == 0)


def test_replaying_an_importable_file_equals_replaying_its_conversion(tmp_path, shared_data):
    pen = shared_data / "dvs128_pen_sweeps.aedat"
    direct = replay_file(pen, out=tmp_path / "direct.h5").output
    rec = convert(pen, tmp_path / "pen.h5").path
    converted = replay_file(rec, out=tmp_path / "conv.h5").output
    for group in ("snn", "pole"):
        a, b = read_group(direct, group), read_group(converted, group)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_opencv_detector_writes_framehough_lines(approach, tmp_path):
    path, _ = approach
    result = replay_file(path, out=tmp_path / "cv.h5", detector="opencv")
    with h5py.File(result.output) as h5:
        assert set(h5) == {"framehough", "pole"} and len(h5["pole/t"]) > 0


def test_output_path_rules(tmp_path):
    rec = tmp_path / "a" / "run.h5"
    assert output_path(rec, None) == tmp_path / "a" / "run.replay.h5"
    assert output_path(tmp_path / "pen.aedat", None) == tmp_path / "pen.replay.h5"
    assert output_path(rec, tmp_path / "x.h5") == tmp_path / "x.h5"
    assert output_path(rec, tmp_path / "dir") == tmp_path / "dir" / "run.replay.h5"


def test_existing_output_is_refused_through_the_cli(approach, tmp_path, capsys):
    path, _ = approach
    out = tmp_path / "o.h5"
    assert main(["replay", str(path), "--stage", "snn", "--out", str(out)]) == 0
    with pytest.raises(SystemExit) as e:
        main(["replay", str(path), "--stage", "snn", "--out", str(out)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("eventkit: error:") and "--force" in err and len(err.splitlines()) == 1
    with pytest.raises(OutputExistsError):
        replay_file(path, stage="snn", out=out)


def test_control_stage_writes_every_group_and_does_not_depend_on_the_window(approach, tmp_path):
    path, _ = approach
    a = replay_file(path, stage="control", out=tmp_path / "a.h5").output
    b = replay_file(path, stage="control", out=tmp_path / "b.h5",
                    sets=["replay.window_ms=7"]).output
    with h5py.File(a) as h5:
        assert set(h5) == {"snn", "pole", "depth", "control"}
        # the synthetic pole's width grows 4 -> 20 px over 10 s; in 2 s robust depth appears
        assert len(h5["depth/t"]) == len(h5["pole/t"]) > 0
    for group in ("snn", "pole", "depth", "control"):
        ga, gb = read_group(a, group), read_group(b, group)
        for key in ga:
            np.testing.assert_array_equal(ga[key], gb[key])

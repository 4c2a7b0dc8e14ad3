"""The replay-file reader (eventkit/io/replayfile.py), on files the real writer made."""

from __future__ import annotations

import json
import shutil

import h5py
import hdf5plugin  # noqa: F401  (the replay's Blosc datasets)
import numpy as np
import pytest

from eventkit.errors import CorruptFileError, EventkitError
from eventkit.io.recording import RecordingWriter
from eventkit.io.replayfile import (
    ReplayFile,
    first_group,
    group_columns,
    group_rows,
    has_group,
    is_complete,
    open_replay,
    plain,
    read_dataset,
)
from pipelines.demo import synthetic_approach
from pipelines.replay import replay_file


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A 1.5 s synthetic recording and its replay at ``--stage control``."""
    folder = tmp_path_factory.mktemp("replayfile")
    rec = folder / "approach.h5"
    with RecordingWriter(rec, width=128, height=128, source="synthetic", t_offset=0) as w:
        w.append(synthetic_approach(1.5, seed=5))
    result = replay_file(rec, stage="control", out=folder, progress=False)
    return rec, result


def direct(path, group):
    with h5py.File(path, "r") as h5:
        return {k: v[()] for k, v in h5[group].items()}


def test_attributes_configuration_and_groups(files):
    rec, result = files
    with ReplayFile(result.output) as replay:
        assert replay.path == result.output
        assert replay.stage == "control" and replay.complete is True
        assert (replay.width, replay.height) == (128, 128)
        assert replay.input.endswith("approach.h5")
        assert replay.config["pole"]["slot_ms"] == 50.0
        assert replay.config["perception"]["detector"] == "snn"
        assert replay.groups() == sorted(result.rows)
        assert "pole" in replay and "ground_truth" not in replay
        attrs = replay.attrs
        assert attrs["events"] == result.events and isinstance(attrs["events"], int)
        assert replay.group_attrs("pole") == {} and replay.group_attrs("nothing") is None


def test_columns_and_rows_are_what_the_writer_wrote(files):
    _, result = files
    with ReplayFile(result.output) as replay:
        for group in ("snn", "pole", "depth", "control"):
            want = direct(result.output, group)
            cols = replay.columns(group)
            assert cols.keys() == want.keys()
            for k in want:
                np.testing.assert_array_equal(cols[k], want[k])
                assert cols[k].dtype == want[k].dtype
            rows = replay.rows(group)
            assert rows.dtype.names == tuple(want) and len(rows) == result.rows[group]
            for k in want:
                np.testing.assert_array_equal(rows[k], want[k])
        assert replay.columns("headmotion") is None and replay.rows("headmotion") is None


def test_slices_rebuild_a_column(files):
    _, result = files
    want = direct(result.output, "snn")
    with ReplayFile(result.output) as replay:
        ds = replay.column_datasets("snn", ("t", "theta"))
        n = ds["t"].shape[0]
        parts = [replay.read_slice(ds["theta"], a, min(a + 1000, n)) for a in range(0, n, 1000)]
        np.testing.assert_array_equal(np.concatenate(parts), want["theta"])
        with pytest.raises(CorruptFileError, match="/snn/nothing is missing"):
            replay.column_datasets("snn", ("nothing",))


def test_rows_are_cut_to_the_common_length(files, tmp_path):
    _, result = files
    path = tmp_path / "longer.replay.h5"
    shutil.copy(result.output, path)
    with h5py.File(path, "a") as h5:  # an interrupted replay: one column a row longer
        t = h5["pole/t"][()]
        del h5["pole/t"]
        h5["pole/t"] = np.r_[t, t[-1] + 50_000]
    with ReplayFile(path) as replay:
        assert len(replay.rows("pole")) == len(t)
        assert len(replay.columns("pole")["t"]) == len(t) + 1  # columns keep their lengths


def test_helpers_read_recordings_too(files):
    rec, result = files
    with h5py.File(rec, "r") as h5:
        events = group_columns(h5, "events")
        assert events.keys() == {"t", "x", "y", "p"}
        assert group_rows(h5, "events").dtype.names == tuple(events)
        assert group_columns(h5, "ground_truth") is None
        assert group_columns(h5, "events/t") is None  # a dataset, not a group
        np.testing.assert_array_equal(read_dataset(h5, "events/x"), events["x"])
        assert read_dataset(h5, "events/x", ndim=2) is None
        assert read_dataset(None, "events/x") is None
        with ReplayFile(result.output) as replay:
            cols, where = first_group([(None, "pole"), (h5, "online/pole"),
                                       (replay.h5, "pole")], ("t", "width"))
            assert where == "/pole" and len(cols["t"]) == result.rows["pole"]
        assert first_group([(h5, "online/pole")], ("t",)) == ({}, "")


def test_completeness_and_groups_without_keeping_the_file_open(files, tmp_path):
    rec, result = files
    assert is_complete(result.output) and is_complete(rec)
    assert has_group(rec, "events") and not has_group(rec, "ground_truth")
    text = tmp_path / "events.txt"
    text.write_text("0 1 2 1\n")
    for path in (text, tmp_path / "missing.h5"):
        assert not is_complete(path) and not has_group(path, "events")
    partial = tmp_path / "partial.replay.h5"
    shutil.copy(result.output, partial)
    with h5py.File(partial, "a") as h5:
        h5.attrs["complete"] = False
    assert not is_complete(partial)
    with ReplayFile(partial) as replay:
        assert replay.complete is False


def test_open_says_why_a_file_is_not_a_replay(files, tmp_path):
    rec, result = files
    with pytest.raises(EventkitError, match="no such replay file"):
        open_replay(tmp_path / "missing.replay.h5")
    with pytest.raises(EventkitError, match="not an eventkit replay"):
        ReplayFile(rec)
    garbage = tmp_path / "garbage.replay.h5"
    garbage.write_bytes(b"not HDF5 at all")
    with pytest.raises(CorruptFileError, match="HDF5 cannot open"):
        ReplayFile(garbage)
    linked = tmp_path / "linked.replay.h5"  # a link out of the file is refused at open
    shutil.copy(result.output, linked)
    with h5py.File(linked, "a") as h5:
        h5["outside"] = h5py.ExternalLink(str(rec), "/events")
    with pytest.raises(CorruptFileError, match="external link"):
        ReplayFile(linked)
    with open_replay(result.output) as h5:
        assert isinstance(h5, h5py.File) and h5.attrs["stage"] == "control"


def test_a_configuration_that_is_not_json_is_refused(files, tmp_path):
    _, result = files
    path = tmp_path / "bad-config.replay.h5"
    shutil.copy(result.output, path)
    with h5py.File(path, "a") as h5:
        h5.attrs["config"] = "{not json"
    with ReplayFile(path) as replay, pytest.raises(CorruptFileError,
                                                   match="attribute config is not JSON"):
        _ = replay.config
    with h5py.File(path, "a") as h5:
        del h5.attrs["config"]
    with ReplayFile(path) as replay:
        assert replay.config == {}
        json.dumps(replay.attrs)  # plain Python values


def test_plain_values():
    assert plain(np.int64(3)) == 3 and type(plain(np.int64(3))) is int
    assert plain(np.bool_(True)) is True and plain(b"x") == "x" and plain([1]) == [1]

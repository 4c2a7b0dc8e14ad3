"""Detectors side by side: ``dataset eval --detector A --detector B`` and the closed loop
with a plugin steering (docs/benchmark.md)."""

from __future__ import annotations

import numpy as np
import pytest

from datasets.suites import build_suite
from eventkit.io.recording import Recording
from tests.plugins.column_peak import ColumnPeak

pytestmark = pytest.mark.slow

PLUGIN = "tests.plugins.column_peak:ColumnPeak"


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    assert all(r.ok for r in build_suite("random:3-4:3", out, log=lambda _: None,
                                         progress=False))
    return out


def _alone(events: np.ndarray, n_slots: int, **params) -> list:
    """What the plugin answers by itself, slot by slot, on ``events``."""
    det = ColumnPeak(128, 128, **params)
    k = events["t"] // 50_000
    return [det.detect(events[k == i], (i + 1) * 50_000) for i in range(n_slots)]


def test_a_leaderboard_of_two_detectors_in_markdown(suite_dir, run_cli):
    status, out, err = run_cli("dataset", "eval", suite_dir, "--detector", "snn",
                               "--detector", PLUGIN, "--markdown")
    assert status == 0, err
    assert "## detectors" in out and "## good rate by scene" in out
    assert f"| {PLUGIN} |" in out and "| snn |" in out
    assert "| random-003 |" in out and "| median |" in out
    # each detector's replays went to a folder of their own
    assert sorted(p.name for p in (suite_dir / "detectors").iterdir()) == [
        "snn", "tests.plugins.column_peak-ColumnPeak"]


def test_the_replay_poles_are_what_the_plugin_answers_alone(suite_dir):
    from eventkit.io.replayfile import ReplayFile

    rec_path = suite_dir / "random-003.h5"
    replay = suite_dir / "detectors" / "tests.plugins.column_peak-ColumnPeak" / \
        "random-003.replay.h5"
    with Recording(rec_path) as rec:
        events = rec.events()
    with ReplayFile(replay) as rf:
        poles = rf.rows("pole")
    want = _alone(events, int(poles["t"][-1]) // 50_000)
    got = {int(t): (o, w) for t, o, w in zip(poles["t"], poles["offset"], poles["width"],
                                              strict=True)}
    expect = {(i + 1) * 50_000: (a["offset"], a["width"]) for i, a in enumerate(want)
              if a is not None}
    assert got.keys() == expect.keys()
    for t, (o, w) in expect.items():
        assert got[t] == pytest.approx((o, w), abs=1e-4)


def test_in_the_closed_loop_the_plugin_steers_and_its_online_poles_are_its_own(suite_dir,
                                                                             run_cli):
    status, out, err = run_cli("dataset", "eval", suite_dir, "--detector", PLUGIN,
                               "--closed-loop", "--markdown")
    assert status == 0, err
    run = suite_dir / "closed-loop" / "tests.plugins.column_peak-ColumnPeak" / "random-003.h5"
    with Recording(run) as rec:
        events = rec.events()
        online = rec.h5["online/pole"]
        t, offset = online["t"][()], online["offset"][()]
        assert rec.config["perception"]["detector"] == PLUGIN
    want = _alone(events, int(t[-1]) // 50_000)
    expect = {(i + 1) * 50_000: a["offset"] for i, a in enumerate(want) if a is not None}
    assert dict(zip(t.tolist(), offset.tolist(), strict=True)) == pytest.approx(expect,
                                                                                abs=1e-4)


def test_files_and_metrics_name_the_detector(suite_dir, run_cli):
    import json

    from eventkit.io.replayfile import ReplayFile
    from pipelines.metrics import recording_metrics

    replay = suite_dir / "detectors" / "tests.plugins.column_peak-ColumnPeak" / \
        "random-003.replay.h5"
    with ReplayFile(replay) as rf:
        made_by = json.loads(rf.attrs["detector"])
    assert made_by == {"spec": PLUGIN, "module": "tests.plugins.column_peak",
                       "name": "ColumnPeak", "version": "1.2", "params": {}}
    row = recording_metrics(suite_dir / "random-003.h5", replay)
    assert (row["detector"], row["detector_class"], row["detector_version"]) == (
        PLUGIN, "ColumnPeak", "1.2")
    assert row["pole_method"] == "plugin"
    run = suite_dir / "closed-loop" / "tests.plugins.column_peak-ColumnPeak" / "random-003.h5"
    with Recording(run) as rec:
        assert json.loads(rec.h5.attrs["detector"])["module"] == "tests.plugins.column_peak"

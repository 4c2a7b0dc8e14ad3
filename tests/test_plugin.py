"""The plugin contract (docs/benchmark.md): a detector of one's own, slot by slot."""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.config import apply_overrides
from eventkit.events import EVENT_DTYPE
from eventkit.perception.chain import Perception, default_configs
from eventkit.perception.plugin import PluginError, PluginPoles, load_detector, provenance
from eventkit.synthetic import pole_pair

SPEC = "tests.plugins.column_peak:ColumnPeak"


class Recorder:
    """Keeps every call: what the contract promises is checked on it."""

    def __init__(self, width, height, answer=None):
        self.width, self.height, self.answer = width, height, answer
        self.calls = []

    def detect(self, events, t_end_us):
        self.calls.append((t_end_us, events.copy()))
        return self.answer


def _events(ts, x=10):
    ev = np.zeros(len(ts), EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = ts, x, 5, 1
    return ev


def test_every_slot_is_asked_once_in_order_with_its_own_events(monkeypatch):
    import tests.test_plugin as me

    stage = PluginPoles("tests.test_plugin:Recorder", width=32, height=16)
    assert isinstance(stage.detector, me.Recorder)
    ts = [10, 49_999, 50_000, 170_000]  # slot 2 holds nothing
    stage.process(_events(ts[:2]))
    stage.process(_events(ts[2:]), until=200_000)
    calls = stage.detector.calls
    assert [t for t, _ in calls] == [50_000, 100_000, 150_000, 200_000]
    assert [ev["t"].tolist() for _, ev in calls] == [[10, 49_999], [50_000], [], [170_000]]
    assert all(ev.dtype == EVENT_DTYPE for _, ev in calls)
    assert stage.finish().size == 0 and len(calls) == 4  # nothing left to ask


def test_answers_become_pole_rows_at_the_slot_end():
    stage = PluginPoles("tests.test_plugin:Recorder", width=32, height=16,
                        params={"answer": {"offset": 12.5, "width": 4}})
    rows = stage.process(_events([1_000, 60_000]), until=100_000)
    assert rows["t"].tolist() == [50_000, 100_000]
    assert rows["offset"].tolist() == [12.5, 12.5] and rows["width"].tolist() == [4, 4]
    assert rows["theta"].tolist() == [90, 90]  # no theta: vertical


@pytest.mark.parametrize("answer, words", [
    ([1, 2], "returned list"),
    ({"width": 3}, "no 'offset'"),
    ({"offset": float("nan"), "width": 3}, "not a finite number"),
    ({"offset": 3, "width": -1}, "must be > 0"),
])
def test_a_wrong_answer_names_the_plugin_and_the_slot(answer, words):
    stage = PluginPoles("tests.test_plugin:Recorder", width=32, height=16,
                        params={"answer": answer})
    with pytest.raises(PluginError, match=words) as e:
        stage.process(_events([1_000]), until=50_000)
    assert "tests.test_plugin:Recorder" in str(e.value) and "50000 us" in str(e.value)


def test_a_plugin_that_raises_or_cannot_be_loaded_is_one_clear_error():
    stage = PluginPoles("tests.plugins.column_peak:Broken", width=32, height=16,
                        params={"mode": "raise"})
    with pytest.raises(PluginError, match="slot ending at 150000 us: detect.. raised "
                                          "RuntimeError: lost my marbles"):
        stage.process(_events([1_000]), until=200_000)
    with pytest.raises(PluginError, match="cannot import no_such_module"):
        load_detector("no_such_module:X")
    with pytest.raises(PluginError, match="has no Nope"):
        load_detector("tests.plugins.column_peak:Nope")
    with pytest.raises(PluginError, match="not a detector"):
        load_detector("no-colon-and-no-entry-point")
    with pytest.raises(PluginError, match="unexpected keyword argument 'bogus'"):
        PluginPoles(SPEC, width=32, height=16, params={"bogus": 1})


def test_the_chain_runs_a_plugin_through_depth_and_control():
    from tests.plugins.column_peak import ColumnPeak

    configs = apply_overrides(default_configs(), [f"perception.detector={SPEC}",
                                                 "detector.share=0.6"])
    chain = Perception(configs)
    assert chain.groups == ["pole", "depth", "control"]
    ev = pole_pair(64, 8, n_events=8000, duration_us=400_000, velocity_px_s=0, rng=0)
    out = chain.process(ev, until=400_000)
    assert sorted(out) == ["control", "depth", "pole"]
    alone = ColumnPeak(128, 128, share=0.6)  # what it answers alone, slot by slot
    k = ev["t"] // 50_000
    want = [alone.detect(ev[k == i], (i + 1) * 50_000) for i in range(8)]
    poles = out["pole"]
    assert poles["t"].tolist() == [(i + 1) * 50_000 for i in range(8)]
    assert poles["offset"].tolist() == [w["offset"] for w in want]
    assert poles["width"].tolist() == [w["width"] for w in want]
    assert np.all(np.abs(poles["offset"] - 64) < 6)
    assert len(out["depth"]) == len(poles)  # depth rows from its poles
    assert chain._pole.detector.share == 0.6  # the --set reached the plugin


def test_provenance_names_module_class_and_params():
    p = provenance(SPEC, {"share": 0.6})
    assert p["module"] == "tests.plugins.column_peak" and p["name"] == "ColumnPeak"
    assert p["params"] == {"share": 0.6} and p["spec"] == SPEC


def test_an_installed_entry_point_is_found_listed_and_versioned(tmp_path, short_recording):
    # a package installed the usual way: its module and a dist-info with the entry point
    import os
    import subprocess
    import sys

    (tmp_path / "colpeak.py").write_text(
        "from tests.plugins.column_peak import ColumnPeak as Peak\n")
    info = tmp_path / "colpeak-0.7.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: colpeak\nVersion: 0.7\n")
    (info / "top_level.txt").write_text("colpeak\n")
    (info / "entry_points.txt").write_text("[eventkit.detectors]\ncolumn-peak = colpeak:Peak\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), root]))
    run = [sys.executable, "-m", "eventkit"]
    helped = subprocess.run([*run, "replay", "--help"], env=env, capture_output=True,
                            text=True, check=True).stdout
    assert "installed:column-peak" in "".join(helped.split())  # argparse wraps at "-"
    out = tmp_path / "r.replay.h5"
    done = subprocess.run([*run, "replay", str(short_recording), "--detector", "column-peak",
                           "--out", str(out)], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    import json

    import h5py

    with h5py.File(out) as h5:
        made_by = json.loads(h5.attrs["detector"])
    assert made_by["spec"] == "column-peak" and made_by["version"] == "0.7"
    assert made_by["module"] == "tests.plugins.column_peak"  # where the class is defined


@pytest.mark.parametrize("spec, sets, words", [
    ("tests.plugins.column_peak:Broken", ["detector.mode=raise"],
     "slot ending at 150000 us: detect() raised RuntimeError: lost my marbles"),
    ("tests.plugins.column_peak:Broken", [], "returned list"),
    ("no_such_module:Pole", [], "cannot import no_such_module"),
    ("tests.plugins.column_peak:ColumnPeak", ["detector.bogus=1"], "unexpected keyword"),
])
def test_a_broken_plugin_in_replay_is_one_line_and_leaves_nothing(short_recording, tmp_path,
                                                                  run_cli, spec, sets, words):
    out = tmp_path / "broken.replay.h5"
    args = [a for s in sets for a in ("--set", s)]
    status, _, err = run_cli("replay", short_recording, "--detector", spec, *args,
                             "--out", out)
    assert status == 2 and err.count("\n") == 1 and err.startswith("eventkit: error: ")
    assert words in err and spec in err
    assert list(tmp_path.iterdir()) == []  # nothing under the final name, no .partial


def test_a_plugin_that_raises_in_the_closed_loop_leaves_no_recording(tmp_path, run_cli):
    out = tmp_path / "r.h5"
    status, _, err = run_cli("record", "--duration", 2, "--out", out, "--detector",
                             "tests.plugins.column_peak:Broken", "--set", "detector.mode=raise")
    assert status == 2 and err.count("\n") == 1
    assert "slot ending at 150000 us" in err and "lost my marbles" in err
    assert list(tmp_path.iterdir()) == []

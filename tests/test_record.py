"""The closed-loop recorder: file layout, determinism, interruption, and reaching the pole."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from eventkit.io.recording import Recording
from recorders.loop import RecordConfig, record

GROUPS = {"events", "robot", "ground_truth", "scene", "online"}


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "short.h5"
    result = record(RecordConfig(scene="paper-case2", duration_s=2.0, seed=7), path,
                    progress=False)
    return path, result


def test_short_recording_has_every_group_and_its_configuration(short):
    path, result = short
    assert result.outcome == "timeout" and result.summary().startswith("timeout at t=2.00 s")
    with Recording(path) as rec:
        assert rec.complete and rec.meta.source == "sim" and GROUPS <= set(rec.groups())
        assert len(rec) == result.events > 10_000
        config = rec.config
        assert config["record"]["seed"] == 7 and config["snn"]["threshold"] == 40.0
        assert config["sim"]["snake"]["timestep"] == 0.002
        # the controller uses the calibrated head-motion model, stored beside it
        head = rec.h5["online/headmotion"].attrs
        assert config["control"]["model_a"] == head["model_a"]
        assert 0.30 < head["frequency_hz"] < 0.34
        robot = rec.read_group("robot")
        assert robot["joint_pos"].shape == (1000, 15)  # 2 s of 2 ms ticks
        truth = rec.read_group("ground_truth")
        # the camera starts at the paper's position, 2.5 m from the pole
        np.testing.assert_allclose(truth["camera_pos"][0][:2], [-0.021, -0.920], atol=0.01)
        assert 2.3 < truth["pole_distance"][0] < 2.6
        for group in ("snn", "pole", "depth", "control"):
            assert f"online/{group}/t" in rec.h5
        assert len(rec.h5["online/snn/t"]) > 100 and len(rec.h5["online/pole/t"]) > 10


def test_events_are_sorted_and_inside_the_sensor(short):
    path, _ = short
    with Recording(path) as rec:
        ev = rec.events()
    assert np.all(np.diff(ev["t"]) >= 0) and ev["x"].max() < 128 and ev["y"].max() < 128
    assert 0 < ev["p"].mean() < 1  # both polarities


def test_same_seed_same_file(tmp_path):
    paths = [tmp_path / f"{k}.h5" for k in "ab"]
    for path in paths:
        record(RecordConfig(duration_s=1.0, seed=3, dvs="realistic"), path, progress=False)
    with h5py.File(paths[0]) as a, h5py.File(paths[1]) as b:
        for name in ("events/t", "events/x", "events/y", "events/p", "robot/joint_pos",
                     "robot/command", "online/snn/t", "online/pole/offset"):
            np.testing.assert_array_equal(a[name][()], b[name][()])


def _start(tmp_path, name):
    out = tmp_path / name
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "eventkit", "record", "--duration", "60", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    partial = out.with_name(out.name + ".partial")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait for ~2 s of simulated data to be flushed
        if partial.exists():
            try:
                # the writer holds the file open: read it without HDF5's file lock
                with h5py.File(partial, "r", locking=False) as h5:
                    if len(h5["robot/t"]) and h5["robot/t"][-1] >= 2_000_000:
                        break
            except (OSError, KeyError):
                pass
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("the recorder did not write data in time")
    return proc, out, partial


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_keeps_a_readable_file_under_the_final_name(tmp_path, sig):
    """SIGTERM, and Ctrl-C's SIGINT, end the run as interrupted and keep what it recorded."""
    proc, out, partial = _start(tmp_path, "term.h5")
    proc.send_signal(sig)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert stdout.strip().splitlines()[-1].startswith("failed at t=")
    assert out.exists() and not partial.exists()
    with Recording(out) as rec:
        assert not rec.complete and len(rec) > 0 and rec.h5.attrs["outcome"] == "failed"


@pytest.mark.slow
def test_sigkill_leaves_a_readable_partial_file(tmp_path):
    proc, out, partial = _start(tmp_path, "kill.h5")
    with h5py.File(partial, "r", locking=False) as h5:
        seen = int(h5["robot/t"][-1])
    proc.kill()
    proc.wait(timeout=30)
    assert not out.exists() and partial.exists()
    info = subprocess.run([sys.executable, "-m", "eventkit", "info", str(partial), "--json"],
                          capture_output=True, text=True, check=True)
    summary = json.loads(info.stdout)
    assert summary["complete"] is False and summary["events"] > 0
    with Recording(partial) as rec:
        # everything up to the last flush is there: at least what we saw before the kill
        assert rec.read_group("robot")["t"][-1] >= seen


def test_replay_reproduces_the_online_run(short, tmp_path):
    """Replaying --stage control gives the spikes, poles, depths and commands of /online."""
    from pipelines.replay import replay_file

    path, _ = short
    out = replay_file(path, stage="control", out=tmp_path / "r.h5").output
    with h5py.File(path) as online, h5py.File(out) as replayed:
        for group in ("snn", "pole", "depth", "control"):
            for key in replayed[group]:
                a, b = online[f"online/{group}/{key}"][()], replayed[f"{group}/{key}"][()]
                assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), (group, key)
        assert len(replayed["control/t"]) > 5


def _datasets(path):
    out = {}
    with h5py.File(path) as h5:
        h5.visititems(lambda k, v: out.update({k: v[()]}) if isinstance(v, h5py.Dataset)
                      else None)
    return out


def _same_recordings(a, b):
    da, db = _datasets(a), _datasets(b)
    assert sorted(da) == sorted(db)
    for k in da:
        assert da[k].shape == db[k].shape, k
        assert np.array_equal(da[k], db[k], equal_nan=da[k].dtype.kind == "f"), k


def test_a_render_process_records_the_same_file(tmp_path, monkeypatch):
    """Rendering and emulating in a second process gives the file of the sequential loop,
    also when the simulation must step back: here perception's commands are replaced by a
    turn every 0.15 s, so every few frames the ticks stepped ahead are undone."""
    from recorders.loop import ClosedLoop

    perceive = ClosedLoop._perceive

    def turning(self, events, t_us):
        perceive(self, events, t_us)
        self.command = (t_us // 150_000) % 3 - 1

    monkeypatch.setattr(ClosedLoop, "_perceive", turning)
    config = RecordConfig(duration_s=1.5, seed=2, dvs="realistic")
    results = [record(config, tmp_path / f"w{w}.h5", progress=False, workers=w)
               for w in (1, 2)]
    assert results[1].timers["rollbacks"] >= 5 and results[0].timers["rollbacks"] == 0
    assert results[0].summary().split(":")[0] == results[1].summary().split(":")[0]
    _same_recordings(tmp_path / "w1.h5", tmp_path / "w2.h5")
    with Recording(tmp_path / "w2.h5") as rec:
        assert set(np.unique(rec.read_group("robot")["command"])) == {-1, 0, 1}


def test_a_renderer_the_render_process_cannot_make_is_one_error(tmp_path):
    from recorders.render import RendererUnavailableError

    with pytest.raises(RendererUnavailableError, match="vulkan"):
        record(RecordConfig(duration_s=0.1, renderer="vulkan"), tmp_path / "x.h5",
               progress=False, workers=2)
    assert not list(tmp_path.iterdir())  # nothing written

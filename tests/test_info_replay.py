"""``eventkit info`` on a replay file: its groups and rows, stage, and where it came from."""

from __future__ import annotations

import json

import h5py


def test_info_on_a_replay_file(short_recording, short_replay, run_cli):
    status, out, err = run_cli("info", short_replay, "--json")
    assert status == 0, err
    summary = json.loads(out)
    with h5py.File(short_replay, "r") as h5:  # what the file holds, read independently
        rows = {g: len(h5[g]["t"]) for g in h5 if isinstance(h5[g], h5py.Group)}
        events = int(h5.attrs["events"])
    assert summary["format"] == "eventkit replay" and summary["stage"] == "control"
    assert summary["groups"] == rows and rows["pole"] > 0
    assert summary["events"] == events > 0
    assert summary["input"].endswith(short_recording.name)
    assert summary["complete"] is True and summary["detector"] == "snn"
    status, out, _ = run_cli("info", short_replay)
    assert status == 0 and "eventkit replay" in out and "stage" in out

"""Batch replay and sweeps: executors agree, failures are rows, --resume skips finished work."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from eventkit.cli import main
from pipelines.batch import best_per_metric, parse_grid, replay_many, sweep

TIMING = ["seconds", "real_time_factor", "output"]


@pytest.fixture(scope="module")
def folder(short_recording, tmp_path_factory):
    """Four copies of the short closed-loop recording (different names)."""
    d = tmp_path_factory.mktemp("suite")
    for k in range(4):
        shutil.copy(short_recording, d / f"run{k}.h5")
    return d


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=[c for c in TIMING if c in table]).reset_index(drop=True)


@pytest.mark.slow
def test_executors_give_equal_tables(folder, tmp_path):
    paths = sorted(str(p) for p in folder.glob("run*.h5"))
    tables = {ex: replay_many(paths, stage="control", out=str(tmp_path / ex), executor=ex,
                              workers=2, progress=False)
              for ex in ("serial", "processes", "dask")}
    assert len(tables["serial"]) == 4 and (tables["serial"]["status"] == "ok").all()
    # the four copies are the same recording: the same metrics four times
    assert tables["serial"]["pole_any_detection_rate"].nunique() == 1
    for ex in ("processes", "dask"):
        pd.testing.assert_frame_equal(comparable(tables[ex]), comparable(tables["serial"]))


def test_a_failing_recording_is_a_row_and_the_exit_status_says_so(folder, tmp_path, capsys):
    bad = tmp_path / "broken.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)  # an HDF5 signature, then nothing
    good = folder / "run0.h5"
    table = replay_many([str(good), str(bad)], stage="pole", out=str(tmp_path / "o"),
                        progress=False)
    assert table["status"].tolist() == ["ok", "failed"]
    assert "broken.h5" in table["error"].iloc[1]
    status = main(["replay", str(good), str(bad), "--out", str(tmp_path / "o2")])
    err = capsys.readouterr().err
    assert status == 1 and "1 of 2 tasks failed" in err and "broken.h5" in err


def test_resume_skips_complete_outputs(folder, tmp_path):
    paths = [str(folder / "run0.h5"), str(folder / "run1.h5")]
    first = replay_many(paths, out=str(tmp_path), progress=False, metrics=False)
    assert first["status"].tolist() == ["ok", "ok"]
    (tmp_path / "run1.replay.h5").unlink()
    again = replay_many(paths, out=str(tmp_path), resume=True, progress=False, metrics=False)
    assert again["status"].tolist() == ["skipped (complete)", "ok"]


def test_sweep_grid_has_parameter_columns_and_a_best_set(folder, tmp_path):
    grid = ["snn.threshold=30,40", "pole.method=paper,robust"]
    assert len(parse_grid(grid)) == 4
    sub = tmp_path / "two"
    sub.mkdir()
    for name in ("run0.h5", "run1.h5"):
        shutil.copy(folder / name, sub / name)
    table = sweep(sub, grid, out=tmp_path / "sweep", stage="pole", progress=False)
    assert len(table) == 8 and (table["status"] == "ok").all()
    assert set(table["snn.threshold"]) == {"30", "40"}
    # a lower threshold fires more spikes, whatever the pole method
    by = table.groupby("snn.threshold")["rows_snn"].mean()
    assert by["30"] > by["40"]
    best = best_per_metric(table, ["snn.threshold", "pole.method"])
    rate = best[best["metric"] == "pole_any_detection_rate"]
    assert len(rate) == 1 and rate["best"].iloc[0] == table["pole_any_detection_rate"].max()

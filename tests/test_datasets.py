"""Dataset suites: the manifest, resuming a build, and evaluating a folder through the CLI."""

from __future__ import annotations

import json
import shutil

import pytest

from datasets.suites import build_suite, suite, suites
from eventkit.cli import main
from eventkit.errors import EventkitError


def test_manifest_lists_the_paper_and_random_suites():
    known = suites()
    assert [e.scene for e in known["paper"]] == ["paper-case1", "paper-case2"]
    randoms = known["random-20"]
    assert len(randoms) == 20 and {e.seed for e in randoms} == set(range(20))
    assert all(e.scene == "random" and e.duration_s == 120.0 for e in randoms)
    with pytest.raises(EventkitError, match="random-20"):
        suite("nope")


@pytest.mark.slow
def test_build_skips_complete_files_and_eval_prints_the_metrics(paper_runs, tmp_path, capsys):
    for scene, (path, _) in paper_runs.items():
        shutil.copy(path, tmp_path / f"{scene}.h5")
    lines = []
    results = build_suite("paper", tmp_path, log=lines.append)  # both complete: nothing recorded
    assert results == []
    assert lines == [f"skip {tmp_path / 'paper-case1.h5'} (complete)",
                     f"skip {tmp_path / 'paper-case2.h5'} (complete)"]
    table = tmp_path / "metrics.json"
    assert main(["dataset", "eval", str(tmp_path), "--metrics", str(table)]) == 0
    out = capsys.readouterr().out
    assert "pole_any_detection_rate" in out and "paper-case2.h5" in out
    rows = json.loads(table.read_text())
    assert [r["file"] for r in rows] == ["paper-case1.h5", "paper-case2.h5"]
    assert all(r["reached"] and r["status"] == "ok" for r in rows)

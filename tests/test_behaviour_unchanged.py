"""Both paper cases give what they gave before the package was regrouped (issue 22).

Recordings, ``--stage all`` replay files and metric rows are compared dataset for dataset
and value for value with ``tests/fingerprints/paper.json`` (see :mod:`tests.fingerprint`,
which wrote it on the code before the move). A change meant to change results writes the
file again (``python -m tests.fingerprint``) and says why in its commit.
"""

from __future__ import annotations

import json

import pytest

from tests.fingerprint import STORED, paper_fingerprints

pytestmark = pytest.mark.slow

ADDED = {"metrics": {"detector_module", "detector_class", "detector_version",
                     "detector_params"},
         "replay": {f"lines/{name}" for name in ("t", "theta", "rho", "polarity", "support",
                                                 "column", "velocity_px_s", "rank", "pole")}}
"""What later issues added on purpose, new names with no changed value: the detector's
provenance in the metrics (issue 24), the ``/lines`` group of ``--stage all`` (issue 23)."""


@pytest.fixture(scope="module")
def fingerprints(paper_runs, tmp_path_factory):
    return paper_fingerprints(paper_runs, tmp_path_factory.mktemp("fingerprint"))


@pytest.mark.parametrize("part", ["recording", "replay", "metrics"])
@pytest.mark.parametrize("scene", ["paper-case1", "paper-case2"])
def test_paper_case_is_unchanged(fingerprints, scene, part):
    stored = json.loads(STORED.read_text())[scene][part]
    now = fingerprints[scene][part]
    assert set(stored) <= set(now), f"gone: {sorted(set(stored) - set(now))}"
    assert set(now) - set(stored) <= ADDED.get(part, set()), sorted(set(now) - set(stored))
    changed = {k: (stored[k], now[k]) for k in stored if stored[k] != now[k]}
    assert not changed, f"{scene} {part}: {len(changed)} differ, e.g. {next(iter(changed.items()))}"

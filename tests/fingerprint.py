"""Fingerprints of what a run writes: one hash per dataset, one value per metric.

The behaviour test (tests/test_behaviour_unchanged.py) records both paper cases, replays
them and computes their metric rows, then compares these fingerprints with the ones stored
in ``tests/fingerprints/paper.json``. They were written by ``python -m tests.fingerprint``
on the code before the package was regrouped (issue 22), so a move that changes any number
fails the test. Attributes are left out: they hold wall times, versions and file paths.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import h5py
import numpy as np

STORED = Path(__file__).resolve().parent / "fingerprints" / "paper.json"

ROW_SKIP = {"file", "replay", "recording", "seconds", "version"}
"""Metric-row keys that name files or the software, not results."""


def datasets(path: Path) -> dict[str, str]:
    """``{dataset path: "dtype shape sha256"}`` for every dataset in an HDF5 file."""
    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            data = np.ascontiguousarray(obj[()])
            digest = hashlib.sha256(data.tobytes()).hexdigest()[:20]
            out[name] = f"{data.dtype.str} {data.shape} {digest}"

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def row(metrics: dict) -> dict[str, str]:
    """A metric row as text, floats at full precision (NaN spelled ``nan``)."""
    out = {}
    for key, value in sorted(metrics.items()):
        if key in ROW_SKIP or isinstance(value, str) and "/" in value:
            continue
        if isinstance(value, float) and math.isnan(value):
            value = "nan"
        out[key] = repr(value.item() if hasattr(value, "item") else value)
    return out


def paper_fingerprints(runs: dict, folder: Path) -> dict:
    """Fingerprints of ``paper_runs`` (``{scene: (path, result)}``): the recording, its
    ``--stage all`` replay and its metric row, per scene."""
    from pipelines.metrics import recording_metrics
    from pipelines.replay import replay_file

    out = {}
    for scene, (path, _) in sorted(runs.items()):
        replay = replay_file(path, stage="all", out=folder / f"{scene}.replay.h5",
                             progress=False).output
        out[scene] = {"recording": datasets(path), "replay": datasets(replay),
                      "metrics": row(recording_metrics(path, replay))}
    return out


def record_paper(folder: Path) -> dict:
    """Both paper cases recorded into ``folder`` as ``dataset build paper`` does:
    ``{scene: (path, result)}``."""
    from datasets.suites import suite
    from recorders.loop import RecordConfig, record

    runs = {}
    for entry in suite("paper"):
        path = folder / f"{entry.name}.h5"
        config = RecordConfig(scene=entry.scene, seed=entry.seed, duration_s=entry.duration_s)
        runs[entry.scene] = (path, record(config, path, progress=False))
    return runs


if __name__ == "__main__":
    import os
    import tempfile

    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory() as tmp:
        prints = paper_fingerprints(record_paper(Path(tmp)), Path(tmp))
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else STORED
    target.write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    print(f"wrote {target}")

"""``eventkit dataset eval``: detectors scored on a folder of recordings, in replay or in
the closed loop.

In replay every recording is replayed through each detector (the recordings stay as they
are; each detector's poles are measured against the same ground truth). With
``closed_loop`` each recording's scene is recorded again, with its seed, duration and DVS
preset, while the detector steers (``perception.detector``), and those new runs are scored
on what the robot did online: reaching the target is then the detector's own.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from eventkit.io.recording import Recording
from pipelines.batch import recordings_in, replay_many, results_table
from pipelines.executors import Task, TaskResult, run_tasks

AS_RECORDED = "as recorded"
"""The name of the run without ``--detector``: each recording's own configuration."""


def detector_slug(spec: str) -> str:
    """A folder name for a detector: ``pkg.mod:Cls`` → ``pkg.mod-Cls``.

    Examples
    --------
    >>> detector_slug("tests.plugins.column_peak:ColumnPeak")
    'tests.plugins.column_peak-ColumnPeak'
    """
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", spec).strip("-") or "detector"


def evaluate(folder, detectors: Sequence[str | None], *, stage: str = "all",
             closed_loop: bool = False, executor: str = "serial", workers: int | None = None,
             scheduler: str | None = None, resume: bool = False,
             progress: bool | None = None) -> dict[str, pd.DataFrame]:
    """``{detector: metrics table}`` for each of ``detectors`` (None: as recorded).

    Replays are written to ``folder`` (as recorded) or ``folder/detectors/<slug>/``; closed
    loop recordings to ``folder/closed-loop/<slug>/``. Each table has one row per recording
    and a ``detector`` column.
    """
    folder = Path(folder)
    paths = recordings_in(folder)
    out = {}
    for spec in detectors:
        name = spec or AS_RECORDED
        if closed_loop:
            table = _closed_loop(paths, spec, folder / "closed-loop" / detector_slug(name),
                                 executor=executor, workers=workers, scheduler=scheduler,
                                 resume=resume, progress=progress)
        else:
            sets = [] if spec is None else [f"perception.detector={spec}"]
            target = folder if spec is None else folder / "detectors" / detector_slug(spec)
            target.mkdir(parents=True, exist_ok=True)
            table = replay_many([str(p) for p in paths], stage=stage, out=str(target),
                                sets=sets, executor=executor, workers=workers,
                                scheduler=scheduler, resume=resume, force=True,
                                progress=progress)
        table.insert(0, "detector_run", name)
        out[name] = table
    return out


def _entry_of(path: Path) -> dict:
    """What recording ``path`` again needs: its scene (the file itself), seed, duration and
    DVS preset, from its stored ``record`` configuration."""
    with Recording(path) as rec:
        record = dict(rec.config.get("record", {}))
    return {"scene": str(path), "seed": int(record.get("seed", 0)),
            "duration_s": float(record.get("duration_s", 120.0)),
            "dvs": str(record.get("dvs", "clean"))}


def _closed_loop(paths: Sequence[Path], spec: str | None, out_dir: Path, *, executor: str,
                 workers: int | None, scheduler: str | None, resume: bool,
                 progress: bool | None) -> pd.DataFrame:
    from datasets.suites import is_complete, record_entry

    out_dir.mkdir(parents=True, exist_ok=True)
    sets = [] if spec is None else [f"perception.detector={spec}"]
    tasks, targets = [], []
    for path in paths:
        target = out_dir / path.name
        targets.append(target)
        if resume and is_complete(target):
            continue
        tasks.append(Task(str(target), record_entry,
                          _entry_of(path) | {"path": str(target), "sets": sets}))
    results = {r.key: r for r in run_tasks(tasks, executor=executor, workers=workers,
                                           scheduler=scheduler, progress=progress,
                                           desc="record")}
    rows = [_scored(t, results.get(str(t))) for t in targets]
    return results_table(rows)


def _scored(target: Path, result: TaskResult | None) -> TaskResult:
    """The recording's row (what the robot did online), or the recording task's failure;
    ``None``: it was complete already (``resume``)."""
    from pipelines.metrics import recording_metrics

    if result is not None and not result.ok:
        return result
    row = {"file": target.name, "output": str(target), "status": "ok"}
    row |= {k: v for k, v in recording_metrics(target, None).items() if k != "file"}
    return TaskResult(str(target), True, row, None, 0.0)

"""Batch replay of many recordings and parameter sweeps, on any executor.

One task per (parameter set, recording): replay it into ``<out>/<name>.replay.h5`` (in a
subfolder per parameter set for sweeps), then measure it against ground truth when the
recording has some. Results become one pandas table, one row per task, failures included
(``status`` = ``failed`` with the ``error``).
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from eventkit.config import parse_set
from eventkit.errors import ConfigError, EventkitError, printable
from eventkit.io.publish import partial_path
from eventkit.io.replayfile import has_group, is_complete
from eventkit.io.schema import GROUND_TRUTH
from pipelines.executors import Task, run_tasks
from pipelines.replay import output_path, replay_file

PRELOAD = ("pipelines.warmup", "pipelines.headmotion", "pipelines.metrics")
"""What a replay worker needs: the pipeline with numba's kernels loaded, and the modules
replay imports lazily (the head-motion fit pulls in scipy)."""


def replay_task(path: str, *, stage: str, out: str | None, sets: Sequence[str] = (),
                resume: bool = False, force: bool = False, many: bool = True,
                metrics: bool = True, width: int | None = None,
                height: int | None = None, progress: bool | None = False) -> dict[str, Any]:
    """Replay one recording (skipped with ``resume`` when its output is complete) and return
    its table row: file, output, status and, for recordings with ground truth, metrics."""
    src = Path(path)
    target = output_path(src, out, many=many)
    row: dict[str, Any] = {"file": src.name, "output": str(target)}
    if resume and is_complete(target):
        row["status"] = "skipped (complete)"
    else:
        result = replay_file(src, stage=stage, out=target, sets=sets, force=force or resume,
                             width=width, height=height, progress=progress)
        row |= {"status": "ok", "events": result.events, "seconds": result.seconds,
                "real_time_factor": result.duration_s / result.seconds
                if result.seconds > 0 else None}
        row |= {f"rows_{k}": v for k, v in result.rows.items()}
    if metrics and has_group(src, GROUND_TRUTH):
        from pipelines.metrics import recording_metrics

        row |= {k: v for k, v in recording_metrics(src, target).items() if k != "file"}
    return row


def results_table(results, extra: Sequence[dict[str, Any]] | None = None) -> pd.DataFrame:
    """One row per task result (:class:`pipelines.executors.TaskResult`): its value, or
    ``file``, ``status`` ``failed`` and ``error``; ``extra[i]`` opens row ``i``."""
    rows = []
    for i, r in enumerate(results):
        base = dict(extra[i]) if extra else {}
        if r.ok:
            row = base | r.value
        else:
            row = base | {"file": r.key.split("|")[-1], "status": "failed", "error": r.error}
        # A file name that is not UTF-8 would break the table (and its printing) otherwise.
        rows.append({k: printable(v) if isinstance(v, str) else v for k, v in row.items()})
    return pd.DataFrame(rows)


def check_outputs(paths: Sequence[str], out: str | None) -> None:
    """Refuse a batch where two inputs would write the same output (``a/x.h5`` and
    ``b/x.h5`` into one ``--out`` folder) or one's output is another input: a result would
    be lost or an input destroyed."""
    many = len(paths) > 1
    written: dict[str, str] = {}
    for path in paths:
        target = output_path(Path(path), out, many=many, mkdir=False)
        key = os.path.realpath(target)
        if key in written:
            raise EventkitError(
                f"{path} and {written[key]} would both be replayed into {target}; give them "
                "different names, or replay them separately with different --out folders")
        written[key] = path
    inputs = {os.path.realpath(p): p for p in paths}
    for key, path in written.items():
        for name in (key, str(partial_path(Path(key)))):
            if name in inputs:
                what = ("choose another --out" if inputs[name] == path
                        else "rename it or replay the two separately")
                raise EventkitError(f"{inputs[name]}: is also the replay output of {path}; "
                                    f"writing it would destroy the input, {what}")


def replay_many(paths: Sequence[str], *, stage: str = "pole", out: str | None = None,
                sets: Sequence[str] = (), executor: str = "serial",
                workers: int | None = None, scheduler: str | None = None,
                resume: bool = False, force: bool = False, metrics: bool = True,
                width: int | None = None, height: int | None = None,
                progress: bool | None = None) -> pd.DataFrame:
    """Replay ``paths`` on ``executor``; one row per recording, failures as rows.

    Raises
    ------
    EventkitError
        Two inputs would write the same output (:func:`check_outputs`).
    """
    check_outputs(paths, out)
    many = len(paths) > 1
    one_serial = not many and executor == "serial"  # show the replay's own progress bar
    tasks = [Task(str(p), replay_task, {"path": str(p), "stage": stage, "out": out,
                                        "sets": list(sets), "resume": resume, "force": force,
                                        "many": many, "metrics": metrics, "width": width,
                                        "height": height,
                                        "progress": progress if one_serial else False})
             for p in paths]
    results = run_tasks(tasks, executor=executor, workers=workers, scheduler=scheduler,
                        progress=progress, desc="replay", preload=PRELOAD)
    return results_table(results)


def parse_grid(items: Sequence[str]) -> list[dict[str, str]]:
    """``["snn.threshold=30,40", "pole.slot_ms=20,50"]`` → the 4 combinations, in order.

    Examples
    --------
    >>> grid = parse_grid(["snn.threshold=30,40", "pole.method=paper"])
    >>> [g["snn.threshold"] for g in grid], grid[0]["pole.method"]
    (['30', '40'], 'paper')
    """
    axes = []
    for item in items:
        section, name, values = parse_set(item)
        choices = [v.strip() for v in values.split(",") if v.strip()]
        if not choices:
            raise ConfigError(f"--set {item}: no values; write e.g. snn.threshold=30,40")
        axes.append([(f"{section}.{name}", v) for v in choices])
    return [dict(combo) for combo in itertools.product(*axes)]


def _label(params: dict[str, str]) -> str:
    text = ",".join(f"{k}={v}" for k, v in params.items()) or "defaults"
    return re.sub(r"[^A-Za-z0-9_.=,-]", "_", text)


def recordings_in(folder: str | Path) -> list[Path]:
    """The recordings of a folder (``*.h5`` that are not replay outputs), sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise EventkitError(f"{folder}: not a folder of recordings")
    found = sorted(p for p in folder.glob("*.h5") if not p.name.endswith(".replay.h5"))
    if not found:
        raise EventkitError(f"{folder}: no recordings (*.h5) found")
    return found


def sweep(folder: str | Path, grid: Sequence[str], *, out: str | Path | None = None,
          stage: str = "control", executor: str = "serial", workers: int | None = None,
          scheduler: str | None = None, resume: bool = False,
          progress: bool | None = None) -> pd.DataFrame:
    """Every parameter set of ``grid`` × every recording of ``folder``, as one table."""
    paths = recordings_in(folder)
    out = Path(out) if out is not None else Path(folder) / "sweep"
    combos = parse_grid(grid)
    tasks, params = [], []
    for combo in combos:
        sets = [f"{k}={v}" for k, v in combo.items()]
        for path in paths:
            tasks.append(Task(f"{_label(combo)}|{path.name}", replay_task,
                              {"path": str(path), "stage": stage,
                               "out": str(out / _label(combo)), "sets": sets,
                               "resume": resume, "many": True}))
            params.append(combo)
    results = run_tasks(tasks, executor=executor, workers=workers, scheduler=scheduler,
                        progress=progress, desc="sweep", preload=PRELOAD)
    return results_table(results, params)


def higher_is_better(metric: str) -> bool | None:
    """Direction of a metric by its name; None for columns that are not metrics."""
    if any(w in metric for w in ("rate", "agreement", "reached", "fraction")):
        return True
    if "error" in metric or metric.endswith("_px") or metric.startswith("final_distance"):
        return False
    return None


def best_per_metric(table: pd.DataFrame, param_columns: Sequence[str]) -> pd.DataFrame:
    """For each metric, the parameter set with the best mean over recordings."""
    ok = table[table.get("status", "ok") != "failed"]
    rows = []
    for column in ok.columns:
        direction = higher_is_better(column)
        if direction is None or not pd.api.types.is_numeric_dtype(ok[column]):
            continue
        means = ok.groupby(list(param_columns), dropna=False)[column].mean().dropna()
        if means.empty:
            continue
        best = means.idxmax() if direction else means.idxmin()
        best = best if isinstance(best, tuple) else (best,)
        rows.append({"metric": column, "best": float(means.loc[best]),
                     **dict(zip(param_columns, best, strict=True))})
    return pd.DataFrame(rows)

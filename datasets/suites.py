"""Named suites of closed-loop recordings, and building them into a folder.

A suite is a list of entries ``(name, scene, seed, duration_s)`` in ``suites.json`` beside
this file, or the short form ``"KIND:FIRST-LAST:DURATION"`` (``"clutter:0-19:150"``: the
scenes ``make_scene(KIND, seed)`` for seeds FIRST to LAST, named ``KIND-<seed:03d>``).
``build_suite`` records each entry into ``DIR/<name>.h5``, skipping files that are already
complete, so an interrupted build resumes where it stopped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from eventkit.errors import EventkitError
from eventkit.io.recording import Recording

MANIFEST = Path(__file__).with_name("suites.json")


@dataclass(frozen=True, kw_only=True)
class Entry:
    """One recording of a suite."""

    name: str
    scene: str
    seed: int
    duration_s: float


def _expand(spec) -> list[Entry]:
    if isinstance(spec, list):
        return [Entry(**item) for item in spec]
    kind, seeds, duration = spec.split(":")  # "random:0-19:120"
    first, last = (int(s) for s in seeds.split("-"))
    return [Entry(name=f"{kind}-{seed:03d}", scene=kind, seed=seed, duration_s=float(duration))
            for seed in range(first, last + 1)]


def suites() -> dict[str, list[Entry]]:
    """Every suite of the manifest, by name."""
    data = json.loads(MANIFEST.read_text())
    return {name: _expand(suite["recordings"]) for name, suite in data.items()}


def suite(name: str) -> list[Entry]:
    """The entries of one suite: a name of the manifest, or the short form
    ``KIND:FIRST-LAST:DURATION`` itself (``random:0-99:120``); anything else lists the known
    suites."""
    known = suites()
    if name in known:
        return known[name]
    if name.count(":") == 2:
        try:
            return _expand(name)
        except (ValueError, TypeError):
            pass
    raise EventkitError(f"dataset {name!r} unknown; known suites: {', '.join(known)}, or "
                        "KIND:FIRST-LAST:SECONDS (e.g. random:0-9:120)")


def is_complete(path: Path) -> bool:
    """True if ``path`` is a recording that was closed normally."""
    if not path.exists():
        return False
    try:
        with Recording(path) as rec:
            return bool(rec.complete)
    except EventkitError:
        return False


def record_entry(*, scene: str, seed: int, duration_s: float, dvs: str, path: str,
                 sets: list[str]) -> dict:
    """Record one suite entry (a task of :func:`build_suite`): its row of the build table.

    The render runs in this process (``workers=1``): a pool's or Dask's worker may not
    start processes of its own, and the file is the same either way."""
    from recorders.loop import RecordConfig, record

    config = RecordConfig(scene=scene, seed=seed, duration_s=duration_s, dvs=dvs)
    result = record(config, path, sets=sets, force=True, progress=False, workers=1)
    return {"file": path, "outcome": result.outcome, "t_s": round(result.t_s, 2),
            "distance_m": round(result.distance_m, 3), "events": result.events,
            "summary": result.summary()}


def build_suite(name: str, out_dir, *, force: bool = False, dvs: str = "clean",
                sets: tuple[str, ...] = (), executor: str = "serial",
                workers: int | None = None, scheduler: str | None = None,
                progress: bool | None = None, log: Callable[[str], None] = print) -> list:
    """Record every entry of suite ``name`` into ``out_dir`` with the DVS emulator preset
    ``dvs`` (``clean`` or ``realistic``) and ``sets`` (``--set``, e.g.
    ``perception.detector=mod:Cls`` to let a plugin detector steer).

    Complete files are skipped (an interrupted build resumes), unless ``force``. Entries
    run on ``executor`` (``serial``, ``processes`` or ``dask``, as ``replay`` does); the
    recordings are the same files whatever the executor. Returns the task results in suite
    order; a failed entry is a result with its error, the others are kept. A bad ``sets``
    or ``dvs`` raises :class:`~eventkit.errors.EventkitError` before anything is recorded.
    """
    from pipelines.executors import Task, run_tasks
    from recorders.loop import RecordConfig
    from recorders.record_config import resolve_configs

    entries = suite(name)
    for entry in entries[:1]:  # a bad --set or preset fails here, before any recording
        resolve_configs(RecordConfig(scene=entry.scene, seed=entry.seed, dvs=dvs), sets)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = []
    for entry in entries:
        path = out_dir / f"{entry.name}.h5"
        if is_complete(path) and not force:
            log(f"skip {path} (complete)")
            continue
        tasks.append(Task(str(path), record_entry, {
            "scene": entry.scene, "seed": entry.seed, "duration_s": entry.duration_s,
            "dvs": dvs, "path": str(path), "sets": list(sets)}))
    results = run_tasks(tasks, executor=executor, workers=workers, scheduler=scheduler,
                        progress=progress, desc="record")
    for r in results:
        if r.ok:
            log(r.value["summary"])
    return results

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
from eventkit.recording import Recording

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
    """The entries of one suite; an unknown name lists the known ones."""
    known = suites()
    if name not in known:
        raise EventkitError(f"dataset {name!r} unknown; known suites: {', '.join(known)}")
    return known[name]


def is_complete(path: Path) -> bool:
    """True if ``path`` is a recording that was closed normally."""
    if not path.exists():
        return False
    try:
        with Recording(path) as rec:
            return bool(rec.complete)
    except EventkitError:
        return False


def build_suite(name: str, out_dir, *, force: bool = False, dvs: str = "clean",
                log: Callable[[str], None] = print) -> list[Path]:
    """Record every entry of suite ``name`` into ``out_dir`` (complete files are skipped),
    with the DVS emulator preset ``dvs`` (``clean`` or ``realistic``)."""
    from recorders.loop import RecordConfig, record

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for entry in suite(name):
        path = out_dir / f"{entry.name}.h5"
        paths.append(path)
        if is_complete(path) and not force:
            log(f"skip {path} (complete)")
            continue
        config = RecordConfig(scene=entry.scene, seed=entry.seed, duration_s=entry.duration_s,
                              dvs=dvs)
        result = record(config, path, force=True)
        log(result.summary())
    return paths

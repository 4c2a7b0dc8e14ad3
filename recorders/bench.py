"""Benchmark of the closed-loop recorder: real-time factor, split by part of the loop."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

from recorders.loop import RecordConfig, default_workers, record

TIMERS = ("physics", "render", "emulate", "perception", "io", "wait")
"""Per-part wall times of a recording (``Timers``), reported as ``<part>_s``."""


def run(duration_s: float = 20.0, *, scene: str = "paper-case2", rounds: int = 3,
        workers: int | None = None) -> list[dict]:
    """Record ``duration_s`` of ``scene`` ``rounds`` times per DVS preset and time each part.

    The calibration is cached and not timed, and a 3 s recording first loads numba's
    cached kernels of every stage (the first 3 s of a recording reach them all), so the
    rounds time the loop alone (each starts its render process before its clock starts). The presets
    alternate round by round (clean, realistic, clean, ...), so a slow spell of a shared
    machine hits both alike.

    Returns one row per DVS preset: the real-time factor (simulated s per wall s) of the
    median round, ``seconds`` (its wall time) with ``seconds_min``/``seconds_max``, ``rounds``
    and ``all_seconds`` (docs/performance.md, "How timings are reported"), ``workers`` (2:
    rendering and emulation in a second process), and that round's wall seconds per part
    (with a render process, rendering and emulation overlap the rest; ``wait_s`` is the
    loop waiting for frames) and ``rollbacks``.
    """
    workers = default_workers() if workers is None else workers
    presets = ("clean", "realistic")
    results: dict[str, list] = {p: [] for p in presets}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in presets:
            record(RecordConfig(scene=scene, duration_s=3.0, dvs=preset),
                   Path(tmp) / f"warm{preset}.h5", progress=False, workers=workers)
        for k in range(rounds):
            for preset in presets:
                results[preset].append(record(
                    RecordConfig(scene=scene, duration_s=duration_s, dvs=preset),
                    Path(tmp) / f"bench{k}{preset}.h5", progress=False, workers=workers))
    rows = []
    for preset in presets:
        runs = sorted(results[preset], key=lambda r: r.wall_s)
        result = runs[(len(runs) - 1) // 2]  # the median round (the lower one of two)
        t = result.timers
        walls = [r.wall_s for r in results[preset]]
        rows.append({"benchmark": "record", "scene": scene, "dvs": preset,
                     "workers": workers, "sim_s": result.t_s, "wall_s": result.wall_s,
                     "real_time_factor": result.t_s / result.wall_s,
                     "seconds": result.wall_s, "seconds_min": min(walls),
                     "seconds_max": max(walls), "seconds_mean": statistics.fmean(walls),
                     "rounds": len(walls), "all_seconds": walls,
                     "frames": t["frames"], "frames_per_sim_s": t["frames"] / result.t_s,
                     "events_per_sim_s": result.events / result.t_s,
                     "rollbacks": t.get("rollbacks", 0),
                     **{f"{k}_s": t.get(k, 0.0) for k in TIMERS}})
    return rows

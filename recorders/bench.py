"""Benchmark of the closed-loop recorder: real-time factor, split by part of the loop."""

from __future__ import annotations

import tempfile
from pathlib import Path

from recorders.loop import RecordConfig, record


def run(duration_s: float = 20.0, *, scene: str = "paper-case2") -> list[dict]:
    """Record ``duration_s`` of ``scene`` (calibration cached, not timed) and time each part.

    Returns one row per DVS preset with the real-time factor (simulated s per wall s) and
    the wall seconds spent in physics, rendering, emulation, perception and file I/O.
    """
    rows = []
    for preset in ("clean", "realistic"):
        with tempfile.TemporaryDirectory() as tmp:
            result = record(RecordConfig(scene=scene, duration_s=duration_s, dvs=preset),
                            Path(tmp) / "bench.h5", progress=False)
        t = result.timers
        rows.append({"benchmark": "record", "scene": scene, "dvs": preset,
                     "sim_s": result.t_s, "wall_s": result.wall_s,
                     "real_time_factor": result.t_s / result.wall_s,
                     "frames": t["frames"], "frames_per_sim_s": t["frames"] / result.t_s,
                     "events_per_sim_s": result.events / result.t_s,
                     **{f"{k}_s": t[k] for k in ("physics", "render", "emulate",
                                                  "perception", "io")}})
    return rows

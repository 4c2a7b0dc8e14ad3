"""Benchmarks run by ``eventkit bench``: each module has ``run(...) -> list[dict]`` of rows."""
from __future__ import annotations

import platform


def machine() -> str:
    """One line naming the machine: CPU model and core count."""
    import os

    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f
                         if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def run_benchmarks(which: str, *, n_events: int | None = None) -> list[dict]:
    """Run the named benchmark group(s) and return their rows."""
    rows: list[dict] = []
    if which in ("io", "all"):
        from eventkit.benchmarks import io

        rows += io.run(n_events or 10_000_000)
    if which in ("snn", "all"):
        from eventkit.benchmarks import snn

        rows += snn.run(n_events or 2_000_000)
    if which in ("dvs", "all"):
        from recorders import dvs  # no MuJoCo: the emulator works on any frames

        rows += dvs.bench()
    if which in ("record", "all"):
        from recorders import bench as record_bench  # MuJoCo: imported only when asked

        rows += record_bench.run()
    if which in ("replay", "all"):
        from pipelines import bench as replay_bench

        rows += replay_bench.run()
    for row in rows:
        row["machine"] = machine()
    return rows

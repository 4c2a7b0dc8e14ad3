"""Benchmarks of batch replay: real-time factor, memory, and scaling over workers."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from eventkit.benchmarks.io import generated_stream
from eventkit.recording import RecordingWriter

_MEMORY_PROBE = textwrap.dedent("""
    import json, sys, threading, time
    from pipelines.replay import replay_file

    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024

    import pipelines.warmup  # noqa: F401 - imports and numba's kernels are the process's

    base, peak, done = rss(), [0], threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], rss() - base)
            time.sleep(0.01)

    threading.Thread(target=sample, daemon=True).start()
    times = []
    for _ in range(int(sys.argv[4])):  # the first pays lazy imports (scipy, ...)
        start = time.perf_counter()
        r = replay_file(sys.argv[1], stage=sys.argv[2], out=sys.argv[3], progress=False,
                        force=True)
        times.append(time.perf_counter() - start)
    done.set()
    print(json.dumps({"events": r.events, "first": times[0], "seconds": min(times),
                      "duration_s": r.duration_s, "peak_rss_increase": peak[0]}))
""")


def _replay_memory(path: Path, stage: str, out: Path, repeats: int = 1) -> dict:
    proc = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, str(path), stage, str(out),
                           str(repeats)],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _record(path: Path, duration_s: float) -> None:
    from recorders.loop import RecordConfig, record

    record(RecordConfig(scene="paper-case2", duration_s=duration_s), path, progress=False)


def _large_file(path: Path, n_events: int) -> None:
    with RecordingWriter(path, width=128, height=128, source="bench", t_offset=0) as w:
        for chunk in generated_stream(n_events):
            w.append(chunk)


def run(duration_s: float = 60.0, *, copies: int = 4, large_events: int = 50_000_000,
        workers: int = 2) -> list[dict]:
    """Replay a recorded paper case (RTF, memory), a suite on 1 and ``workers`` workers,
    and a large generated file (memory bounded by the window, not the file)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        suite = tmp / "suite"
        suite.mkdir()
        _record(suite / "case2-0.h5", duration_s)
        one = _replay_memory(suite / "case2-0.h5", "all", tmp / "one.replay.h5", repeats=3)
        size = (suite / "case2-0.h5").stat().st_size
        rows.append({"benchmark": "replay", "measure": f"paper case 2, {duration_s:.0f} s, "
                     "--stage all (best of 3)", "events": one["events"],
                     "seconds": one["seconds"], "first_run_seconds": one["first"],
                     "real_time_factor": one["duration_s"] / one["seconds"],
                     "peak_rss_increase_bytes": one["peak_rss_increase"], "file_bytes": size})
        for k in range(1, copies):
            shutil.copy(suite / "case2-0.h5", suite / f"case2-{k}.h5")
        paths = [str(p) for p in sorted(suite.glob("*.h5"))]
        timings = {}
        for executor in ("serial", "processes", "dask"):
            # as a user runs it: one fresh `eventkit replay` process per executor
            cmd = [sys.executable, "-m", "eventkit", "replay", *paths, "--stage", "all",
                   "--out", str(tmp / executor), "--executor", executor,
                   "--workers", str(workers)]
            start = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            timings[executor] = time.perf_counter() - start
        for executor, seconds in timings.items():
            rows.append({"benchmark": "replay",
                         "measure": f"{copies} recordings, eventkit replay --executor {executor}",
                         "workers": 1 if executor == "serial" else workers,
                         "seconds": seconds, "speedup_vs_serial": timings["serial"] / seconds})
        if large_events:
            big = tmp / "large.h5"
            _large_file(big, large_events)
            size = big.stat().st_size
            mem = _replay_memory(big, "pole", tmp / "large.replay.h5")
            rows.append({"benchmark": "replay", "measure": f"{large_events / 1e6:.0f} M "
                         "generated events, --stage pole", "events": mem["events"],
                         "seconds": mem["seconds"],
                         "real_time_factor": mem["duration_s"] / mem["seconds"],
                         "peak_rss_increase_bytes": mem["peak_rss_increase"],
                         "file_bytes": size})
    return rows

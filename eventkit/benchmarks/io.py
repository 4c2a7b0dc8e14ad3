"""Benchmark of the recording format: write and read throughput, windowed-read memory."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from eventkit.events import make_events
from eventkit.recording import Recording, RecordingWriter


def generated_stream(n_events: int, *, rate_eps: float = 1e6, seed: int = 0,
                     chunk: int = 1_000_000):
    """Yield a seeded random 128x128 stream at ``rate_eps`` in chunks (Poisson arrivals)."""
    rng = np.random.default_rng(seed)
    t_last = 0
    for start in range(0, n_events, chunk):
        n = min(chunk, n_events - start)
        t = t_last + np.cumsum(rng.exponential(1e6 / rate_eps, n)).astype(np.int64)
        t_last = int(t[-1])
        yield make_events(t, rng.integers(0, 128, n), rng.integers(0, 128, n),
                          rng.integers(0, 2, n))


_WINDOW_MEMORY_PROBE = textwrap.dedent("""
    import json, sys, tracemalloc
    from eventkit.recording import Recording

    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024

    with Recording(sys.argv[1]) as rec:
        for _, w in rec.iter_time_windows(50_000):  # warm-up: caches, first allocations
            break
        base, peak, n, largest = rss(), 0, 0, 0
        tracemalloc.start()
        for _, w in rec.iter_time_windows(50_000):
            n += len(w)
            largest = max(largest, w.nbytes)
            peak = max(peak, rss() - base)  # sampled while the window is alive
        traced = tracemalloc.get_traced_memory()[1]
        print(json.dumps({"events": n, "peak_rss_increase": peak,
                          "peak_traced": traced, "largest_window": largest}))
""")


def _window_memory(path: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", _WINDOW_MEMORY_PROBE, str(path)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def run(n_events: int = 10_000_000, *, compression: str = "blosc-lz4") -> list[dict]:
    """Write, read and window-iterate a generated stream; return one row per measurement."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.h5"
        chunks = list(generated_stream(n_events))
        start = time.perf_counter()
        with RecordingWriter(path, width=128, height=128, source="bench", t_offset=0,
                             compression=compression) as writer:
            for chunk in chunks:
                writer.append(chunk)
        write_s = time.perf_counter() - start
        del chunks
        size = path.stat().st_size
        start = time.perf_counter()
        with Recording(path) as rec:
            n_read = sum(len(c) for c in rec.iter_chunks(1_000_000))
        read_s = time.perf_counter() - start
        start = time.perf_counter()
        memory = _window_memory(path)
        window_s = time.perf_counter() - start
    base = {"benchmark": "io", "events": n_events, "compression": compression}
    return [
        base | {"measure": "write", "seconds": write_s, "events_per_s": n_events / write_s,
                "file_bytes": size, "bytes_per_event": size / n_events},
        base | {"measure": "read (1M-event chunks)", "seconds": read_s,
                "events_per_s": n_read / read_s},
        base | {"measure": "iterate 50 ms windows (subprocess)", "seconds": window_s,
                "events_per_s": memory["events"] / window_s,
                "peak_rss_increase_bytes": memory["peak_rss_increase"],
                "peak_numpy_bytes": memory["peak_traced"],
                "largest_window_bytes": memory["largest_window"], "file_bytes": size},
    ]

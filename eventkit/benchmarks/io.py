"""Benchmark of the recording format: write and read throughput, windowed-read memory."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

import eventkit.io.recording as recording
from eventkit.events import make_events
from eventkit.io.compression import DEFAULT_COMPRESSION
from eventkit.io.recording import Recording, RecordingWriter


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
    from eventkit.io.recording import Recording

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


def _spread(times: list[float], n_events: int) -> dict:
    """The median round and the spread over the rounds, as seconds and as events/s."""
    median = statistics.median(times)
    return {"seconds": median, "seconds_min": min(times), "seconds_max": max(times),
            "rounds": len(times), "all_seconds": times, "events_per_s": n_events / median,
            "events_per_s_min": n_events / max(times), "events_per_s_max": n_events / min(times)}


def _write(path: Path, chunks: list[np.ndarray], compression: str) -> float:
    start = time.perf_counter()
    with RecordingWriter(path, width=128, height=128, source="bench", t_offset=0,
                         compression=compression) as writer:
        for chunk in chunks:
            writer.append(chunk)
    return time.perf_counter() - start


def _read(path: Path) -> tuple[float, int]:
    start = time.perf_counter()
    with Recording(path) as rec:
        n_read = sum(len(c) for c in rec.iter_chunks(1_000_000))
    return time.perf_counter() - start, n_read


def run(n_events: int = 10_000_000, *, compression: str = DEFAULT_COMPRESSION, rounds: int = 5,
        window_rounds: int = 3) -> list[dict]:
    """Write, read and window-iterate a generated stream; return one row per measurement.

    Each of ``rounds`` rounds writes a new file (``RecordingWriter.append`` of 1M-event
    chunks, close included) and reads it back (``Recording.iter_chunks(1_000_000)``, open
    included), once with the compiled kernels (as in a process that has numba loaded) and
    once without (``eventkit.io.recording.COMPILED_IO``), interleaved; a first, untimed round
    of one chunk loads the Blosc plugin, python-blosc2 and the kernels. The 50 ms windows
    are iterated ``window_rounds`` times, each in a fresh subprocess (start-up included).
    Rows carry the median round (``seconds``, ``events_per_s``), the spread
    (``seconds_min``/``seconds_max``, ``events_per_s_min``/``events_per_s_max``),
    ``rounds`` and ``all_seconds``.
    """
    chosen = recording.COMPILED_IO
    try:
        with tempfile.TemporaryDirectory() as tmp:
            rows = _rounds(Path(tmp), n_events, compression, rounds, window_rounds)
    finally:
        recording.COMPILED_IO = chosen
    return rows


def _rounds(tmp: Path, n_events: int, compression: str, rounds: int, window_rounds: int
            ) -> list[dict]:
    chunks = list(generated_stream(n_events))
    warm = tmp / "warm.h5"
    recording.COMPILED_IO = True
    _write(warm, chunks[:1], compression)  # 1 M events: a bulk read and append
    _read(warm)
    times: dict[tuple[str, bool], list[float]] = {}
    for i in range(rounds):  # interleaved, so that all see the same moments of load
        for compiled in (True, False):
            recording.COMPILED_IO = compiled
            path = tmp / f"bench{i}-{compiled}.h5"
            times.setdefault(("write", compiled), []).append(_write(path, chunks, compression))
            size = path.stat().st_size
            seconds, n_read = _read(path)
            times.setdefault(("read", compiled), []).append(seconds)
            if i + 1 < rounds or not compiled:
                path.unlink()
            else:
                last = path  # kept for the windows
    del chunks
    windows, memory = [], []
    for _ in range(window_rounds):
        start = time.perf_counter()
        memory.append(_window_memory(last))
        windows.append(time.perf_counter() - start)
    base = {"benchmark": "io", "events": n_events, "compression": compression}
    peak = {key: max(m[key] for m in memory) for key in memory[0]}
    size_row = {"file_bytes": size, "bytes_per_event": size / n_events}
    return [
        base | {"measure": "write"} | _spread(times["write", True], n_events) | size_row,
        base | {"measure": "read (1M-event chunks)"} | _spread(times["read", True], n_read),
        base | {"measure": "write, NumPy (no numba loaded)"}
        | _spread(times["write", False], n_events) | size_row,
        base | {"measure": "read, NumPy packing (no numba loaded)"}
        | _spread(times["read", False], n_read),
        base | {"measure": "iterate 50 ms windows (subprocess)"}
        | _spread(windows, peak["events"])
        | {"peak_rss_increase_bytes": peak["peak_rss_increase"],
           "peak_numpy_bytes": peak["peak_traced"],
           "largest_window_bytes": peak["largest_window"], "file_bytes": size},
    ]

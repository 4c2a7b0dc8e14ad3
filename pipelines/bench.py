"""Benchmarks of batch replay: real-time factor, memory, and scaling over workers."""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from eventkit.benchmarks.io import generated_stream
from eventkit.io.recording import RecordingWriter

_MEMORY_PROBE = textwrap.dedent("""
    import json, statistics, sys, threading, time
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
    warm = times[1:] or times  # the median and spread of the rounds after the first
    print(json.dumps({"events": r.events, "first": times[0],
                      "seconds": statistics.median(warm), "seconds_min": min(warm),
                      "seconds_max": max(warm), "rounds": len(warm), "all_seconds": warm,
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


def _cpu_times() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot, None where /proc/stat is missing."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    return fields[7], sum(fields)


def _steal_percent(before, after) -> float | None:
    """Share of the CPUs' time the hypervisor gave to other machines between two samples."""
    if before is None or after is None or after[1] == before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])


def _scaling(paths: list[str], tmp: Path, workers: int, rounds: int) -> list[dict]:
    """The suite through ``eventkit replay`` on each executor, as a user runs it: a fresh
    process per run. Executors alternate within each round so that a slow spell of a shared
    machine hits them alike; each row gives the median of ``rounds`` (``seconds``, and the
    speed-up is the ratio of medians), the spread (``seconds_min``, ``seconds_max``) and
    every round (``all_seconds``)."""
    runs: dict[str, list[tuple[float, float | None]]] = {}
    for _ in range(rounds):
        for executor in ("serial", "processes", "dask"):
            cmd = [sys.executable, "-m", "eventkit", "replay", *paths, "--stage", "all",
                   "--out", str(tmp / executor), "--executor", executor,
                   "--workers", str(workers), "--force"]
            before, start = _cpu_times(), time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            seconds = time.perf_counter() - start
            runs.setdefault(executor, []).append((seconds, _steal_percent(before,
                                                                          _cpu_times())))
    median = {executor: statistics.median(run[0] for run in r) for executor, r in runs.items()}
    rows = []
    for executor, r in runs.items():
        seconds = [run[0] for run in r]
        steal = [run[1] for run in r if run[1] is not None]
        rows.append({"benchmark": "replay",
                     "measure": f"{len(paths)} recordings, eventkit replay --executor {executor}",
                     "workers": 1 if executor == "serial" else workers,
                     "seconds": median[executor], "seconds_min": min(seconds),
                     "seconds_max": max(seconds), "rounds": rounds, "all_seconds": seconds,
                     "cpu_steal_percent": statistics.median(steal) if steal else None,
                     "speedup_vs_serial": median["serial"] / median[executor]})
    return rows


def _machine_ceiling(paths: list[str], tmp: Path) -> dict:
    """How much ``len(paths)`` replays at once slow each other on this machine (shared caches,
    memory, the hypervisor): each replay alone, then all at once, in warm processes. No
    executor can scale better than ``len(paths) × alone / together``. Each replay's time is
    the median of 3 rounds after a first one (which pays lazy set-up)."""
    alone = _replay_memory(Path(paths[0]), "all", tmp / "alone.replay.h5",
                           repeats=4)["seconds"]
    procs = [subprocess.Popen([sys.executable, "-c", _MEMORY_PROBE, p, "all",
                               str(tmp / f"together{i}.replay.h5"), "4"],
                              stdout=subprocess.PIPE, text=True)
             for i, p in enumerate(paths)]
    together = [json.loads(proc.communicate()[0].strip().splitlines()[-1])["seconds"]
                for proc in procs]
    if any(proc.returncode for proc in procs):
        raise RuntimeError("bench replay: a concurrent replay probe failed")
    mean = sum(together) / len(together)
    return {"benchmark": "replay",
            "measure": f"{len(paths)} replays at once vs alone (warm processes)",
            "workers": len(paths), "seconds_alone": alone, "seconds_together": together,
            "parallel_efficiency": alone / mean, "ceiling_speedup": len(paths) * alone / mean}


def run(duration_s: float = 60.0, *, copies: int = 4, large_events: int = 50_000_000,
        workers: int = 2, rounds: int = 3) -> list[dict]:
    """Replay a recorded paper case (RTF, memory), a suite on 1 and ``workers`` workers
    (median and spread of ``rounds``), and a large generated file (memory bounded by the
    window, not the file)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        suite = tmp / "suite"
        suite.mkdir()
        _record(suite / "case2-0.h5", duration_s)
        one = _replay_memory(suite / "case2-0.h5", "all", tmp / "one.replay.h5", repeats=4)
        size = (suite / "case2-0.h5").stat().st_size
        rows.append({"benchmark": "replay", "measure": f"paper case 2, {duration_s:.0f} s, "
                     "--stage all", "events": one["events"],
                     "seconds": one["seconds"], "seconds_min": one["seconds_min"],
                     "seconds_max": one["seconds_max"], "rounds": one["rounds"],
                     "all_seconds": one["all_seconds"], "first_run_seconds": one["first"],
                     "real_time_factor": one["duration_s"] / one["seconds"],
                     "peak_rss_increase_bytes": one["peak_rss_increase"], "file_bytes": size})
        for k in range(1, copies):
            shutil.copy(suite / "case2-0.h5", suite / f"case2-{k}.h5")
        paths = [str(p) for p in sorted(suite.glob("*.h5"))]
        rows.append(_machine_ceiling(paths[:workers], tmp))
        rows += _scaling(paths, tmp, workers, rounds)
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

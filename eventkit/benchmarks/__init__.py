"""Benchmarks of the core run by ``eventkit bench``: each module has ``run(...) -> list[dict]``.

Only what measures the core lives here: file I/O (:mod:`eventkit.benchmarks.io`) and the
Hough network (:mod:`eventkit.benchmarks.snn`). The other groups measure the simulator and
the batch pipelines, and live there: ``dvs`` is :func:`recorders.dvs.bench`, ``record``
:func:`recorders.bench.run`, ``replay`` :func:`pipelines.bench.run`; the command line
(:mod:`eventkit.cli`) hands them to :func:`run_benchmarks` as ``runners``, so that the core
never imports the packages above it. :func:`summary_markdown` formats the rows of every
group.
"""
from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from eventkit.errors import EventkitError


def machine() -> str:
    """One line naming the machine: CPU model and core count."""
    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f
                         if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def machine_speed(seconds: float = 0.25) -> float:
    """How fast this thread runs Python right now: M iterations/s of a fixed pure-Python loop.

    A shared VM's speed moves with its host's load (by half, from one minute to the next, on
    the machines of docs/performance.md); a table measured while this figure was low is
    slower throughout, which ratios within the run do not show.
    """
    done, start = 0, time.perf_counter()
    while True:
        total = 0
        for i in range(100_000):
            total += i
        done += 100_000
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return done / elapsed / 1e6


def core_speeds(seconds: float = 0.25) -> list[float]:
    """:func:`machine_speed` on each core this process may use, one after the other.

    One core of a VM can run at half speed while the other does not (its host's other
    tenants), which slows every benchmark that uses both: the replay's two threads, the
    recorder's two processes. Where a thread cannot be pinned, one unpinned figure.
    """
    try:
        cores = sorted(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return [machine_speed(seconds)]
    speeds = []
    try:
        for core in cores:
            os.sched_setaffinity(0, {core})
            speeds.append(machine_speed(seconds))
    finally:
        os.sched_setaffinity(0, cores)
    return speeds


GROUPS = ("io", "snn", "dvs", "record", "replay")
"""The benchmark groups, in the order ``all`` runs them."""

Runner = Callable[[int | None], list[dict]]
"""A benchmark group: ``runner(n_events) -> rows`` (``n_events``: ``--events``, or None)."""


def _io(n_events: int | None) -> list[dict]:
    from eventkit.benchmarks import io

    return io.run(n_events or 10_000_000)


def _snn(n_events: int | None) -> list[dict]:
    from eventkit.benchmarks import snn

    return snn.run(n_events or 2_000_000)


CORE_RUNNERS: dict[str, Runner] = {"io": _io, "snn": _snn}
"""The groups that measure the core."""


def run_benchmarks(which: str, *, n_events: int | None = None, progress: bool | None = None,
                   runners: Mapping[str, Runner] | None = None) -> list[dict]:
    """Run the named benchmark group (or ``"all"``) and return their rows.

    ``progress``: a bar over the groups on stderr (default: when stderr is a terminal);
    ``all`` takes about 6 minutes on a 2-core machine. ``runners``: the groups beyond
    :data:`CORE_RUNNERS` (``dvs``, ``record``, ``replay``; ``eventkit bench`` passes them).
    Each row also gets ``machine`` and :func:`core_speeds` measured before and after its
    group (``machine_speed_before``, ``machine_speed_after``: one figure per core), which
    tells a slow machine from slow code.

    Raises
    ------
    EventkitError
        A group that is neither a core group nor among ``runners``.
    """
    from tqdm import tqdm

    runners = CORE_RUNNERS | dict(runners or {})
    names = GROUPS if which == "all" else (which,)
    unknown = [name for name in names if name not in runners]
    if unknown:
        raise EventkitError(f"bench {unknown[0]}: not a benchmark of the core (those are "
                            f"{', '.join(CORE_RUNNERS)}); run it with `eventkit bench "
                            f"{unknown[0]}`")
    rows: list[dict] = []
    with tqdm(names, desc="bench", unit="group", disable=None if progress is None
              else not progress) as bar:
        for name in bar:
            bar.set_postfix_str(name)
            before = core_speeds()
            group = runners[name](n_events)
            speed = {"machine_speed_before": before, "machine_speed_after": core_speeds()}
            rows += [row | speed for row in group]
    machine_name = machine()
    for row in rows:
        row["machine"] = machine_name
    return rows


def _spread(row: dict, value: float, fmt: str, *, rate: bool = False) -> str | None:
    """``LO–HI``, the range over the rounds of a row timed in several rounds, else None.

    ``value`` is the row's figure at its median ``seconds``; ``rate``: the figure scales as
    1/seconds (events/s, real-time factor), else as seconds.
    """
    rounds, lo_s, hi_s = row.get("rounds"), row.get("seconds_min"), row.get("seconds_max")
    if not rounds or rounds < 2 or lo_s is None or hi_s is None or not row.get("seconds"):
        return None
    lo, hi = (value * row["seconds"] / hi_s, value * row["seconds"] / lo_s) if rate \
        else (value * lo_s / row["seconds"], value * hi_s / row["seconds"])
    return f"{lo:{fmt}}–{hi:{fmt}}"


def _rounds_note(row: dict, spread: str | None, unit: str = "") -> str:
    """`` (median of N rounds, LO–HI)`` after a row's median figure; empty for a row timed
    once (``spread`` None), which has no range to show."""
    return f" (median of {row['rounds']} rounds, {spread}{unit})" if spread else ""


def _summary_line(row: dict) -> tuple[str, str] | None:
    """(what, measured) for one benchmark row, or None for rows the summary leaves out.

    Rows timed over several rounds report the median round and the spread (min–max).
    """
    b = row["benchmark"]
    if b == "io":
        rate = row["events_per_s"] / 1e6
        spread = _spread(row, rate, ".1f", rate=True)
        return f"I/O: {row['measure']}", f"{rate:.1f} M events/s" + _rounds_note(row, spread)
    if b == "snn" and "network_speedup" in row:
        return (f"Hough: {row['implementation']} ({row['spikes']:,} spikes, the network "
                f"{row['network_spikes']:,})",
                f"{row['events_per_s'] / 1e6:.3g} M events/s; the network "
                f"{row['network_speedup']:.2f}x as fast ({row['network_speedup_min']:.2f}–"
                f"{row['network_speedup_max']:.2f}, {row['rounds']} interleaved rounds)")
    if b == "snn" and "ratio_vs_128" in row:
        rate = row["events_per_s"] / 1e6
        return (f"Hough: {row['implementation']} (rho 1..{row['n_rho']})",
                f"{rate:.3g} M events/s, {row['ratio_vs_128']:.2f}x the DVS128's time "
                f"(median of {row['rounds']} interleaved rounds); state "
                f"{row['state_bytes'] / 2**20:.2f} MiB, "
                f"tables {row['table_bytes'] / 2**20:.1f} MiB")
    if b == "snn":
        rate = row["events_per_s"] / 1e6
        spread = _spread(row, rate, ".3g", rate=True)
        return (f"Hough: {row['implementation']}",
                f"{rate:.3g} M events/s ({row['speedup_vs_reference']:.0f}x the reference"
                + (f"; median of {row['rounds']} rounds, {spread}" if spread else "") + ")")
    if b == "dvs":
        return f"DVS emulator, {row['preset']}", f"{row['frames_per_s']:.0f} frames/s"
    if b == "record":
        rtf = row["real_time_factor"]
        spread = _spread(row, rtf, ".2f", rate=True)
        return (f"recorder, paper case 2, DVS {row['dvs']}",
                f"{rtf:.2f}x real time" + _rounds_note(row, spread, "x"))
    if b == "replay" and "real_time_factor" in row and row.get("real_time_factor"):
        rtf = row["real_time_factor"]
        spread = _spread(row, rtf, ".1f", rate=True)
        return (f"replay: {row['measure']}",
                f"{rtf:.1f}x real time" + _rounds_note(row, spread, "x"))
    if b == "replay" and "speedup_vs_serial" in row:
        steal = row.get("cpu_steal_percent")
        rounds = row.get("rounds")
        spread = _spread(row, row["seconds"], ".2f")
        return (f"replay: {row['measure']} ({row['workers']} worker(s)"
                + (f", median of {rounds}" if rounds else "") + ")",
                f"{row['seconds']:.2f} s" + (f" ({spread} s)" if spread else "")
                + f", {row['speedup_vs_serial']:.2f}x serial"
                + (f", CPU steal {steal:.0f} %" if steal is not None else ""))
    if b == "replay" and "ceiling_speedup" in row:
        return (f"replay: {row['measure']}",
                f"parallel efficiency {row['parallel_efficiency']:.2f}: at most "
                f"{row['ceiling_speedup']:.2f}x with {row['workers']} workers")
    return None


def _per_core(speeds: list[float]) -> str:
    """``a/b``: per-core speeds, one decimal each."""
    return "/".join(f"{v:.1f}" for v in speeds)


def summary_markdown(rows: list[dict]) -> str:
    """One Markdown table of every benchmark of a run, for docs/performance.md."""
    lines = ["| benchmark | measured |", "| --- | ---: |"]
    for row in rows:
        item = _summary_line(row)
        if item is not None:
            lines.append(f"| {item[0]} | {item[1]} |")
    if rows:
        lines.append(f"\nMachine: {rows[0]['machine']}.")
    speeds = {row["benchmark"]: (row["machine_speed_before"], row["machine_speed_after"])
              for row in rows if "machine_speed_before" in row}
    if speeds:
        lines.append("Core speeds (`eventkit.benchmarks.core_speeds`: M iterations/s of a "
                     "pure-Python loop on each core, before → after each group): "
                     + ", ".join(f"{b} {_per_core(v0)} → {_per_core(v1)}"
                                 for b, (v0, v1) in speeds.items()) + ".")
    return "\n".join(lines)


def save_path(name: str) -> Path:
    """``bench --save NAME``: a .json file whose folder exists and may be written, checked
    before the run rather than after it."""
    from eventkit.io.publish import check_output_path

    path = Path(name)
    if path.suffix.lower() != ".json":
        raise EventkitError(f"--save {name}: name the file .json")
    if not path.parent.is_dir():
        raise EventkitError(f"--save {name}: folder {path.parent} does not exist; create it "
                            "first")
    try:  # a folder named *.json, or one we cannot write to, fails now, not after the run
        return check_output_path(path, force=True)
    except EventkitError as e:
        raise EventkitError(f"--save {name}: {e}") from e

"""The one-table summary of ``eventkit bench all --markdown``."""

from __future__ import annotations

import pytest

from eventkit.benchmarks import GROUPS, machine, run_benchmarks, summary_markdown
from eventkit.cli import BENCH_RUNNERS
from eventkit.errors import EventkitError


def test_summary_has_one_line_per_benchmark_and_the_machine():
    rows = [
        {"benchmark": "io", "measure": "write", "events_per_s": 40.6e6, "machine": "M"},
        {"benchmark": "snn", "implementation": "numba", "events_per_s": 4.52e6,
         "speedup_vs_reference": 334.0, "machine": "M"},
        {"benchmark": "snn", "implementation": "opencv", "events_per_s": 5.0e6,
         "speedup_vs_reference": 400.0, "seconds": 0.4, "seconds_min": 0.32,
         "seconds_max": 0.5, "rounds": 3, "machine": "M"},
        {"benchmark": "replay", "measure": "paper case 2", "real_time_factor": 20.0,
         "seconds": 3.0, "seconds_min": 2.5, "seconds_max": 4.0, "rounds": 3, "machine": "M"},
        {"benchmark": "replay", "measure": "4 recordings, processes", "workers": 2,
         "seconds": 7.4, "speedup_vs_serial": 1.61, "machine": "M"},
        {"benchmark": "replay", "measure": "4 recordings, serial", "workers": 1,
         "seconds": 11.9, "seconds_min": 11.5, "seconds_max": 12.25, "speedup_vs_serial": 1.0,
         "rounds": 3, "cpu_steal_percent": 2.4, "machine": "M"},
        {"benchmark": "replay", "measure": "2 replays at once vs alone", "workers": 2,
         "parallel_efficiency": 0.875, "ceiling_speedup": 1.75, "machine": "M"},
    ]
    text = summary_markdown(rows).splitlines()
    assert text[:2] == ["| benchmark | measured |", "| --- | ---: |"]
    assert "| I/O: write | 40.6 M events/s |" in text
    assert "| Hough: numba | 4.52 M events/s (334x the reference) |" in text
    # timed in rounds: the median, and the range over the rounds (a rate: 1/seconds)
    assert ("| Hough: opencv | 5 M events/s (400x the reference; median of 3 rounds, 4–6.25) |"
            in text)
    assert "| replay: paper case 2 | 20.0x real time (median of 3 rounds, 15.0–24.0x) |" in text
    assert "| replay: 4 recordings, processes (2 worker(s)) | 7.40 s, 1.61x serial |" in text
    assert ("| replay: 4 recordings, serial (1 worker(s), median of 3) | 11.90 s "
            "(11.50–12.25 s), 1.00x serial, CPU steal 2 % |") in text
    assert ("| replay: 2 replays at once vs alone | parallel efficiency 0.88: at most 1.75x "
            "with 2 workers |") in text
    assert text[-1] == "Machine: M."


def test_io_and_record_rows_timed_in_rounds_show_the_median_and_the_range():
    rows = [
        {"benchmark": "io", "measure": "read (1M-event chunks)", "events_per_s": 100e6,
         "seconds": 0.1, "seconds_min": 0.08, "seconds_max": 0.125, "rounds": 5,
         "machine": "M"},
        {"benchmark": "io", "measure": "write", "events_per_s": 50e6, "seconds": 0.2,
         "seconds_min": 0.2, "seconds_max": 0.2, "rounds": 1, "machine": "M"},
        {"benchmark": "record", "dvs": "clean", "real_time_factor": 2.0, "seconds": 10.0,
         "seconds_min": 9.0, "seconds_max": 12.5, "rounds": 3, "machine": "M"},
        {"benchmark": "record", "dvs": "realistic", "real_time_factor": 1.5, "machine": "M"},
    ]
    text = summary_markdown(rows).splitlines()
    # rates scale as 1/seconds: the slowest round gives the low end
    assert ("| I/O: read (1M-event chunks) | 100.0 M events/s (median of 5 rounds, "
            "80.0–125.0) |") in text
    assert ("| recorder, paper case 2, DVS clean | 2.00x real time (median of 3 rounds, "
            "1.60–2.22x) |") in text
    # one round, or rows from before the rounds were kept: no range to show
    assert "| I/O: write | 50.0 M events/s |" in text
    assert "| recorder, paper case 2, DVS realistic | 1.50x real time |" in text


def test_cpu_steal_share_between_two_samples():
    from pipelines.bench import _cpu_times, _steal_percent

    assert _steal_percent((10, 1000), (40, 1600)) == 5.0  # 30 of 600 jiffies
    assert _steal_percent((10, 1000), (10, 1000)) is None  # no time passed
    assert _steal_percent(None, (40, 1600)) is None  # no /proc/stat
    steal, total = _cpu_times()
    assert 0 <= steal <= total


def test_the_core_runs_its_own_groups_and_the_cli_hands_it_the_others():
    with pytest.raises(EventkitError, match="bench dvs: not a benchmark of the core"):
        run_benchmarks("dvs", progress=False)
    assert set(BENCH_RUNNERS) | {"io", "snn"} == set(GROUPS)
    rows = run_benchmarks("replay", n_events=5, progress=False,
                          runners={"replay": lambda n: [{"benchmark": "replay", "n": n}]})
    assert len(rows) == 1
    speeds = {k: rows[0].pop(k) for k in ("machine_speed_before", "machine_speed_after")}
    assert rows == [{"benchmark": "replay", "n": 5, "machine": machine()}]
    assert all(len(v) >= 1 and all(0 < x < 1e4 for x in v) for v in speeds.values())


def test_machine_speed_counts_the_loops_it_ran(monkeypatch):
    # A clock that advances 0.1 s per reading: the first reading starts the timer, and
    # each 100,000-iteration loop reads it once; 0.25 s are reached after three loops.
    from eventkit import benchmarks

    clock = iter(0.1 * k for k in range(100))
    monkeypatch.setattr(benchmarks.time, "perf_counter", lambda: next(clock))
    assert benchmarks.machine_speed(0.25) == pytest.approx(300_000 / 0.3 / 1e6)


def test_core_speeds_pins_the_loop_to_each_core_and_restores_the_affinity(monkeypatch):
    from eventkit import benchmarks

    if not hasattr(benchmarks.os, "sched_setaffinity"):
        pytest.skip("no sched_setaffinity on this platform")
    pinned = []
    monkeypatch.setattr(benchmarks.os, "sched_getaffinity", lambda pid: {3, 1})
    monkeypatch.setattr(benchmarks.os, "sched_setaffinity",
                        lambda pid, cores: pinned.append(sorted(cores)))
    monkeypatch.setattr(benchmarks, "machine_speed", lambda seconds: 10.0 + len(pinned))
    assert benchmarks.core_speeds() == [11.0, 12.0]  # core 1, then core 3
    assert pinned == [[1], [3], [1, 3]]


def test_summary_ends_with_the_core_speeds_of_each_group():
    rows = [{"benchmark": "io", "measure": "write", "events_per_s": 40.6e6, "machine": "M",
             "machine_speed_before": [12.04, 13.0], "machine_speed_after": [11.96, 6.5]},
            {"benchmark": "record", "dvs": "clean", "real_time_factor": 2.0, "machine": "M",
             "machine_speed_before": [7.0], "machine_speed_after": [6.5]}]
    text = summary_markdown(rows).splitlines()
    assert text[-2] == "Machine: M."
    assert text[-1] == ("Core speeds (`eventkit.benchmarks.core_speeds`: M iterations/s of a "
                        "pure-Python loop on each core, before → after each group): "
                        "io 12.0/13.0 → 12.0/6.5, record 7.0 → 6.5.")


def test_the_network_is_timed_per_sensor_size_in_interleaved_rounds():
    from eventkit.benchmarks import _summary_line
    from eventkit.benchmarks.snn import SENSORS, sensor_rows

    rows = sensor_rows(5_000, repeats=2)
    assert [r["implementation"] for r in rows] == [f"numba {w}x{h}" for w, h in SENSORS]
    assert [r["n_rho"] for r in rows] == [180, 299, 432, 799]
    assert rows[0]["ratio_vs_128"] == 1.0 and all(len(r["all_seconds"]) == 2 for r in rows)
    # the potentials: one int32 per neuron and the dummy cell (no refractory period)
    assert [r["state_bytes"] for r in rows] == [4 * (180 * r["n_rho"] + 1) for r in rows]
    assert "rho 1..799" in _summary_line(rows[-1])[0]


def test_the_network_is_timed_against_a_plain_kernel_of_algorithm_1():
    from eventkit.benchmarks import _summary_line
    from eventkit.benchmarks.snn import plain_hough, plain_rows
    from eventkit.perception.snn import HoughSNN, hough_reference
    from eventkit.synthetic import moving_edges_with_noise

    events = moving_edges_with_noise(3_000, noise_fraction=0.1, rng=1)
    # the yardstick does Algorithm 1's work: its spikes are the network's, to float rounding
    n_plain = plain_hough(events)[0]
    assert abs(n_plain - len(hough_reference(events))) <= 0.01 * n_plain + 2
    [row] = plain_rows(events, repeats=2)
    assert row["network_spikes"] == len(HoughSNN().process(events))
    assert row["network_speedup_min"] <= row["network_speedup"] <= row["network_speedup_max"]
    assert "plain numba Algorithm 1" in _summary_line(row)[0]

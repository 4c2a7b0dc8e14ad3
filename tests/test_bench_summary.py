"""The one-table summary of ``eventkit bench all --markdown``."""

from __future__ import annotations

from eventkit.benchmarks import summary_markdown


def test_summary_has_one_line_per_benchmark_and_the_machine():
    rows = [
        {"benchmark": "io", "measure": "write", "events_per_s": 40.6e6, "machine": "M"},
        {"benchmark": "snn", "implementation": "numba", "events_per_s": 4.52e6,
         "speedup_vs_reference": 334.0, "machine": "M"},
        {"benchmark": "replay", "measure": "4 recordings, processes", "workers": 2,
         "seconds": 7.4, "speedup_vs_serial": 1.61, "machine": "M"},
    ]
    text = summary_markdown(rows).splitlines()
    assert text[:2] == ["| benchmark | measured |", "| --- | ---: |"]
    assert "| I/O: write | 40.6 M events/s |" in text
    assert "| Hough: numba | 4.52 M events/s (334x the reference) |" in text
    assert "| replay: 4 recordings, processes (2 worker(s)) | 7.40 s, 1.61x serial |" in text
    assert text[-1] == "Machine: M."

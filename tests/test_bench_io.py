"""``eventkit bench io``: rounds, their median and spread, and what the rows carry."""

from __future__ import annotations

import statistics

from eventkit.benchmarks import io


def test_io_rows_report_the_median_round_and_the_spread():
    rows = io.run(50_000, rounds=3, window_rounds=2)
    assert [r["measure"] for r in rows] == ["write", "read (1M-event chunks)",
                                            "iterate 50 ms windows (subprocess)"]
    for row, rounds in zip(rows, (3, 3, 2), strict=True):
        times = row["all_seconds"]
        assert row["rounds"] == len(times) == rounds
        assert row["seconds"] == statistics.median(times)
        assert row["seconds_min"] == min(times) <= row["seconds"] <= row["seconds_max"]
        assert row["events_per_s_min"] <= row["events_per_s"] <= row["events_per_s_max"]
    assert rows[0]["events"] == 50_000 and 0 < rows[0]["bytes_per_event"] < 13
    assert rows[2]["peak_rss_increase_bytes"] >= 0 and rows[2]["largest_window_bytes"] > 0

"""``eventkit bench io``: rounds, their median and spread, and what the rows carry."""

from __future__ import annotations

import statistics

import pytest

from eventkit.benchmarks import io, summary_markdown


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    """One small run (50,000 events, a few seconds), shared by the tests below."""
    return io.run(50_000, rounds=3, window_rounds=2)


def test_io_rows_report_the_median_round_and_the_spread(rows):
    assert [r["measure"] for r in rows] == [
        "write", "read (1M-event chunks)", "write, NumPy (no numba loaded)",
        "read, NumPy packing (no numba loaded)", "iterate 50 ms windows (subprocess)"]
    for row, rounds in zip(rows, (3, 3, 3, 3, 2), strict=True):
        times = row["all_seconds"]
        assert row["rounds"] == len(times) == rounds
        assert row["seconds"] == statistics.median(times)
        assert row["seconds_min"] == min(times) <= row["seconds"] <= row["seconds_max"]
        assert row["events_per_s_min"] <= row["events_per_s"] <= row["events_per_s_max"]
    assert rows[0]["events"] == 50_000 and 0 < rows[0]["bytes_per_event"] < 13
    assert rows[4]["peak_rss_increase_bytes"] >= 0 and rows[4]["largest_window_bytes"] > 0


def test_io_markdown_prints_the_median_with_the_range(rows):
    lines = summary_markdown([row | {"machine": "M"} for row in rows]).splitlines()
    for row, rounds in zip(rows, (3, 3, 3, 3, 2), strict=True):
        rate = row["events_per_s"] / 1e6
        spread = f"{row['events_per_s_min'] / 1e6:.1f}–{row['events_per_s_max'] / 1e6:.1f}"
        assert (f"| I/O: {row['measure']} | {rate:.1f} M events/s (median of {rounds} "
                f"rounds, {spread}) |") in lines

"""A detector written only from the plugin contract (docs/benchmark.md): the pole is the
widest run of columns whose event count is at least half of the busiest column's."""

from __future__ import annotations

import numpy as np

__version__ = "1.2"
"""Provenance reads it: a module outside any installed package names its version so."""


class ColumnPeak:
    """Per slot: histogram the events by column, smooth, and report the widest run of
    columns at or above ``share`` of the peak as the pole (centre and width, px)."""

    def __init__(self, width: int, height: int, share: float = 0.5, min_events: int = 50):
        self.width, self.height = width, height
        self.share, self.min_events = share, min_events
        self.calls: list[int] = []

    def detect(self, events: np.ndarray, t_end_us: int):
        self.calls.append(t_end_us)
        if events.size < self.min_events:
            return None
        counts = np.bincount(events["x"], minlength=self.width).astype(float)
        counts = np.convolve(counts, np.ones(3) / 3, mode="same")
        above = counts >= self.share * counts.max()
        edges = np.flatnonzero(np.diff(np.r_[0, above.astype(int), 0]))
        starts, stops = edges[::2], edges[1::2]
        k = int(np.argmax(stops - starts))
        width = float(stops[k] - starts[k])
        return {"offset": float(starts[k] + stops[k] - 1) / 2, "width": max(width, 1.0)}


class Broken:
    """Answers a list on its third slot: the contract says None or a mapping."""

    def __init__(self, width: int, height: int, fail_at: int = 3, mode: str = "wrong"):
        self.n, self.fail_at, self.mode = 0, fail_at, mode

    def detect(self, events, t_end_us):
        self.n += 1
        if self.n == self.fail_at:
            if self.mode == "raise":
                raise RuntimeError("lost my marbles")
            return [1, 2]
        return {"offset": 64.0, "width": 10.0}

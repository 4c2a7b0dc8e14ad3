"""Benchmark of the Hough network: the numba kernel against the plain-Python reference."""

from __future__ import annotations

import statistics
import time

from eventkit.perception.framehough import FrameHough
from eventkit.perception.snn import HoughSNN, SNNConfig, hough_reference
from eventkit.synthetic import moving_edges_with_noise


def _rounds(repeats: int, fn) -> tuple[dict, object]:
    """Time ``fn`` ``repeats`` times: the median round and the spread, and the last output."""
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return {"seconds": statistics.median(times), "seconds_min": min(times),
            "seconds_max": max(times), "rounds": repeats, "all_seconds": times}, out


def run(n_events: int = 2_000_000, *, seed: int = 0, reference_events: int = 20_000,
        repeats: int = 3, config: SNNConfig | None = None) -> list[dict]:
    """Time :class:`~eventkit.perception.snn.HoughSNN` and
    :func:`~eventkit.perception.snn.hough_reference`.

    The stream is :func:`~eventkit.synthetic.moving_edges_with_noise` (128x128, several
    swinging edges, 10 % noise, 300 kev/s). The kernel runs once on a short prefix first, so
    that compilation (or loading numba's cache) is not timed; then ``repeats`` runs over the
    whole stream, each on a fresh network, one chunk, one thread: ``seconds`` is the median
    run, ``seconds_min``/``seconds_max`` the spread, ``all_seconds`` every run. The reference
    is timed once on the first ``reference_events`` events, and its spikes are compared with
    the kernel's on the same events (``agrees``).

    Returns
    -------
    rows : list of dict
        One per implementation: ``benchmark``, ``implementation``, ``events``, ``seconds``
        (median), ``seconds_min``, ``seconds_max``, ``rounds``, ``all_seconds``,
        ``events_per_s`` (at the median), ``spikes``, ``state_bytes`` (potentials and
        refractory times), ``table_bytes`` (constant tables the kernel reads),
        ``speedup_vs_reference``, ``agrees``.
    """
    cfg = SNNConfig() if config is None else config
    events = moving_edges_with_noise(n_events, noise_fraction=0.1, rng=seed)
    HoughSNN(cfg).process(events[:1000])  # compile / load the cache
    fast, fast_spikes = _rounds(repeats, lambda: HoughSNN(cfg).process(events))
    snn = HoughSNN(cfg)
    sub = events[:reference_events]
    ref, ref_spikes = _rounds(1, lambda: hough_reference(sub, cfg))
    agrees = ref_spikes.tobytes() == snn.process(sub).tobytes()
    fast_rate = n_events / fast["seconds"]
    ref_rate = len(sub) / ref["seconds"]
    base = {"benchmark": "snn", "state_bytes": snn.state_nbytes, "agrees": bool(agrees)}
    return _opencv_row(events, ref_rate, repeats) + [
        base | fast | {"implementation": "numba", "events": n_events,
                       "events_per_s": fast_rate, "spikes": int(len(fast_spikes)),
                       "table_bytes": snn.table_nbytes,
                       "speedup_vs_reference": fast_rate / ref_rate},
        base | ref | {"implementation": "reference (pure Python)", "events": len(sub),
                      "events_per_s": ref_rate, "spikes": int(len(ref_spikes)),
                      "table_bytes": 0, "speedup_vs_reference": 1.0},
    ]


def _opencv_row(events, ref_rate: float, repeats: int) -> list[dict]:
    """The frame-based baseline on the same stream: 50 ms event images, cv2.HoughLines."""

    def lines():
        det = FrameHough()
        return len(det.process(events)) + len(det.finish())

    cv, n_lines = _rounds(repeats, lines)
    rate = len(events) / cv["seconds"]
    return [{"benchmark": "snn", "implementation": "opencv HoughLines (50 ms frames)"} | cv
            | {"events": len(events), "events_per_s": rate, "spikes": int(n_lines),
               "state_bytes": None, "table_bytes": None,
               "speedup_vs_reference": rate / ref_rate, "agrees": None}]


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()})

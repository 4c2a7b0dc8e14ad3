"""Benchmark of the Hough network: the numba kernel against the plain-Python reference."""

from __future__ import annotations

import time

from eventkit.framehough import FrameHough
from eventkit.snn import HoughSNN, SNNConfig, reference_hough
from eventkit.synthetic import moving_edges_with_noise


def _best_of(repeats: int, fn) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def run(n_events: int = 2_000_000, *, seed: int = 0, reference_events: int = 20_000,
        repeats: int = 3, config: SNNConfig | None = None) -> list[dict]:
    """Time :class:`~eventkit.snn.HoughSNN` and :func:`~eventkit.snn.reference_hough`.

    The stream is :func:`~eventkit.synthetic.moving_edges_with_noise` (128x128, several
    swinging edges, 10 % noise, 300 kev/s). The kernel runs once on a short prefix first, so
    that compilation (or loading numba's cache) is not timed; then the best of ``repeats``
    runs over the whole stream, each on a fresh network, one chunk, one thread. The reference
    is timed once on the first ``reference_events`` events, and its spikes are compared with
    the kernel's on the same events (``agrees``).

    Returns
    -------
    rows : list of dict
        One per implementation: ``benchmark``, ``implementation``, ``events``, ``seconds``,
        ``events_per_s``, ``spikes``, ``state_bytes`` (potentials and refractory times),
        ``table_bytes`` (constant tables the kernel reads), ``speedup_vs_reference``,
        ``agrees``.
    """
    cfg = SNNConfig() if config is None else config
    events = moving_edges_with_noise(n_events, noise_fraction=0.1, rng=seed)
    HoughSNN(cfg).process(events[:1000])  # compile / load the cache
    fast_s, fast_spikes = _best_of(repeats, lambda: HoughSNN(cfg).process(events))
    snn = HoughSNN(cfg)
    sub = events[:reference_events]
    ref_s, ref_spikes = _best_of(1, lambda: reference_hough(sub, cfg))
    agrees = ref_spikes.tobytes() == snn.process(sub).tobytes()
    fast_rate = n_events / fast_s
    ref_rate = len(sub) / ref_s
    base = {"benchmark": "snn", "state_bytes": snn.state_nbytes, "agrees": bool(agrees)}
    return _opencv_row(events, ref_rate, repeats) + [
        base | {"implementation": "numba", "events": n_events, "seconds": fast_s,
                "events_per_s": fast_rate, "spikes": int(len(fast_spikes)),
                "table_bytes": snn.table_nbytes,
                "speedup_vs_reference": fast_rate / ref_rate},
        base | {"implementation": "reference (pure Python)", "events": len(sub),
                "seconds": ref_s, "events_per_s": ref_rate, "spikes": int(len(ref_spikes)),
                "table_bytes": 0, "speedup_vs_reference": 1.0},
    ]


def _opencv_row(events, ref_rate: float, repeats: int) -> list[dict]:
    """The frame-based baseline on the same stream: 50 ms event images, cv2.HoughLines."""

    def lines():
        det = FrameHough()
        return len(det.process(events)) + len(det.finish())

    cv_s, n_lines = _best_of(repeats, lines)
    rate = len(events) / cv_s
    return [{"benchmark": "snn", "implementation": "opencv HoughLines (50 ms frames)",
             "events": len(events), "seconds": cv_s, "events_per_s": rate,
             "spikes": int(n_lines), "state_bytes": None, "table_bytes": None,
             "speedup_vs_reference": rate / ref_rate, "agrees": None}]


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()})

"""Benchmark of the Hough network: the numba kernel against the plain-Python reference, and
its speed and memory per sensor size."""

from __future__ import annotations

import statistics
import time

import numpy as np

from eventkit.benchmarks._plain_kernel import plain_hough_kernel
from eventkit.perception.framehough import FrameHough
from eventkit.perception.snn import HoughSNN, SNNConfig, hough_reference, rho_count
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
    return _opencv_row(events, ref_rate, repeats) + plain_rows(
        events, repeats=max(repeats, 5), config=cfg) + sensor_rows(
        max(n_events // 2, 1000), seed=seed, repeats=max(repeats, 3), config=cfg) + [
        base | fast | {"implementation": "numba", "events": n_events,
                       "events_per_s": fast_rate, "spikes": int(len(fast_spikes)),
                       "table_bytes": snn.table_nbytes,
                       "speedup_vs_reference": fast_rate / ref_rate},
        base | ref | {"implementation": "reference (pure Python)", "events": len(sub),
                      "events_per_s": ref_rate, "spikes": int(len(ref_spikes)),
                      "table_bytes": 0, "speedup_vs_reference": 1.0},
    ]


SENSORS = ((128, 128), (240, 180), (346, 260), (640, 480))
"""The sensor sizes :func:`sensor_rows` times: DVS128, DAVIS240, DAVIS346, Prophesee VGA."""


def sensor_rows(n_events: int = 1_000_000, *, seed: int = 0, repeats: int = 5,
                config: SNNConfig | None = None) -> list[dict]:
    """The network's speed and memory per sensor size, in interleaved rounds.

    Each size gets the same kind of stream (:func:`~eventkit.synthetic.moving_edges_with_noise`
    on that sensor, ``n_events`` events); round ``r`` runs every size once, in order, so a
    change of the machine's speed during the run touches all sizes alike. ``ratio_vs_128`` is
    the median over rounds of this size's time over the DVS128's in the same round.

    Returns
    -------
    rows : list of dict
        One per size: ``implementation`` (``numba WxH``), ``n_rho``, ``state_bytes``,
        ``table_bytes``, ``seconds`` (median), ``seconds_min``, ``seconds_max``,
        ``events_per_s``, ``ratio_vs_128``.
    """
    cfg = SNNConfig() if config is None else config
    streams = {size: moving_edges_with_noise(n_events, noise_fraction=0.1, width=size[0],
                                             height=size[1], rng=seed) for size in SENSORS}
    for (w, h), ev in streams.items():
        HoughSNN(cfg, width=w, height=h).process(ev[:1000])  # tables and kernels, untimed
    times = {size: [] for size in SENSORS}
    for _ in range(repeats):
        for (w, h), ev in streams.items():
            start = time.perf_counter()
            HoughSNN(cfg, width=w, height=h).process(ev)
            times[(w, h)].append(time.perf_counter() - start)
    rows = []
    for (w, h), ts in times.items():
        snn = HoughSNN(cfg, width=w, height=h)
        ratios = [a / b for a, b in zip(ts, times[SENSORS[0]], strict=True)]
        rows.append({"benchmark": "snn", "implementation": f"numba {w}x{h}", "events": n_events,
                     "n_rho": snn.n_rho, "state_bytes": snn.state_nbytes,
                     "table_bytes": snn.table_nbytes, "seconds": statistics.median(ts),
                     "seconds_min": min(ts), "seconds_max": max(ts), "rounds": repeats,
                     "all_seconds": ts, "events_per_s": n_events / statistics.median(ts),
                     "ratio_vs_128": statistics.median(ratios)})
    return rows


def plain_hough(events: np.ndarray, config=None, *, width: int = 128,
                height: int = 128) -> tuple[int, int]:
    """:func:`~eventkit.benchmarks._plain_kernel.plain_hough_kernel` of an event array, with
    ``config``'s threshold, leak and
    inhibition (:class:`~eventkit.perception.snn.SNNConfig`, the paper's by default).

    Examples
    --------
    >>> from eventkit.events import make_events
    >>> ev = make_events([0] * 40, [40] * 40, [0] * 40, [1] * 40)
    >>> plain_hough(ev)[0]                 # as HoughSNN: 40 ON inputs at one pixel, 45 spikes
    45
    """
    cfg = SNNConfig() if config is None else config
    return plain_hough_kernel(events["t"], events["x"], events["y"], events["p"],
                              rho_count(width, height), float(cfg.threshold),
                              float(cfg.decay_per_ms) / 1000.0, int(cfg.inhibition))


def plain_rows(events, *, repeats: int = 5, config: SNNConfig | None = None) -> list[dict]:
    """The network against a plain numba kernel of Algorithm 1
    (:func:`plain_hough`), in interleaved rounds on the
    same events (network, plain, network, plain, ...): ``network_speedup`` is the median
    over rounds of the plain kernel's time over the network's in the same round."""
    cfg = SNNConfig() if config is None else config
    plain_hough(events[:1000], cfg)  # compile / load the cache, untimed
    HoughSNN(cfg).process(events[:1000])
    net, plain, spikes = [], [], (0, 0)
    for _ in range(repeats):
        start = time.perf_counter()
        n_net = len(HoughSNN(cfg).process(events))
        net.append(time.perf_counter() - start)
        start = time.perf_counter()
        n_plain = plain_hough(events, cfg)[0]
        plain.append(time.perf_counter() - start)
        spikes = (n_net, n_plain)
    speedups = [b / a for a, b in zip(net, plain, strict=True)]
    return [{"benchmark": "snn", "implementation": "plain numba Algorithm 1",
             "events": len(events), "seconds": statistics.median(plain),
             "seconds_min": min(plain), "seconds_max": max(plain), "rounds": repeats,
             "all_seconds": plain, "events_per_s": len(events) / statistics.median(plain),
             "spikes": int(spikes[1]), "network_spikes": int(spikes[0]),
             "network_speedup": statistics.median(speedups),
             "network_speedup_min": min(speedups), "network_speedup_max": max(speedups)}]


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

"""Pole detection (Algorithm 2): hand-computed cases, both methods, the stage contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from eventkit.errors import ConfigError, EventkitError, NonMonotonicTimestampsError
from eventkit.events import SPIKE_DTYPE
from eventkit.perception.lines import extract_lines, line_column
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import POLE_DTYPE, PoleDetector, detect_poles, paper_pole

PAPER = PoleConfig(method="paper")
ROBUST = PoleConfig()


def spikes(rows) -> np.ndarray:
    """Spike array from (t, theta, rho, polarity) tuples."""
    return np.array([tuple(r) for r in rows], dtype=SPIKE_DTYPE)


def edge(t0, theta, rho, pol, n=6, dt=1000):
    """``n`` spikes of one edge, θ and ρ jittering by ±1 like the SNN's firing.

    The jitter is symmetric in time (no drift of ρ): ρ is ``rho`` + 1/3 on average.
    """
    jit = [(0, 0), (1, 1), (-1, 0), (-1, 0), (1, 1), (0, 0)]
    return [(t0 + i * dt, theta + jit[i % 6][0], rho + jit[i % 6][1], pol) for i in range(n)]


def merge(*groups):
    rows = sorted((r for g in groups for r in g), key=lambda r: r[0])
    return spikes(rows)


# --- geometry -------------------------------------------------------------------------


def test_line_column_hand_computed():
    # vertical line theta=90: x = rho anywhere
    assert line_column(90, 40, 64) == pytest.approx(40)
    # theta=100, rho=45: x = (45 - 64 cos 100°) / sin 100° = (45 + 11.11348) / 0.98481
    assert line_column(100, 45, 64) == pytest.approx(56.97903, abs=1e-4)
    # horizontal line: no column
    assert math.isnan(line_column(0, 30, 64))


# --- the paper's rule -------------------------------------------------------------------


def test_paper_two_parallel_edges_give_width_and_column():
    # ON edge at x = 40, OFF edge at x = 50: w = 10, centre x = 45
    pole = paper_pole(np.array([90, 90]), np.array([40, 50]), np.array([1, -1]))
    assert pole[0] == 90 and pole[1] == 10 and pole[2] == pytest.approx(45, abs=1e-9)


def test_paper_takes_smallest_width_at_least_the_minimum():
    # ON 40; OFF 41 (|Δρ| = 1 < 2, refused), 43 (3, taken), 60 (20)
    pole = paper_pole(np.array([90, 90, 90, 90]), np.array([40, 41, 43, 60]),
                      np.array([1, -1, -1, -1]))
    assert pole[1] == 3 and pole[2] == pytest.approx(41.5)


def test_paper_angle_limit():
    # |Δθ| = 7 > 5: no pole; |Δθ| = 5: a pole, θ = 92.5
    assert paper_pole(np.array([90, 97]), np.array([40, 45]), np.array([1, -1])) is None
    pole = paper_pole(np.array([90, 95]), np.array([40, 45]), np.array([1, -1]))
    assert pole[0] == 92.5 and pole[1] == 5


def test_paper_tilted_pole():
    # both edges at θ = 100, ρ 40 and 50: centre ρ 45, column as in test_line_column
    pole = paper_pole(np.array([100, 100]), np.array([40, 50]), np.array([-1, 1]))
    assert pole[0] == 100 and pole[1] == 10 and pole[2] == pytest.approx(56.97903, abs=1e-4)


def test_paper_wraps_the_angle():
    # θ=3, ρ=10 and θ=179, ρ=1 are 4° apart as lines; the second is (−1°, −1): the lines are
    # y ≈ 10 and y ≈ −1 near x = 0, so w = ρ1 + ρ2 = 11; centre (θ=1, ρ=4.5), whose column
    # at row 64 is (4.5 − 64 cos 1°) / sin 1° = (4.5 − 63.99025) / 0.0174524 = −3408.76.
    pole = paper_pole(np.array([3, 179]), np.array([10, 1]), np.array([1, -1]))
    assert pole[0] == 1 and pole[1] == 11
    assert pole[2] == pytest.approx(-3408.76, abs=0.05)
    # without the wrap they would be 176° apart: no pair
    assert paper_pole(np.array([3, 179]), np.array([10, 1]), np.array([1, 1])) is None


def test_paper_centre_exactly_horizontal_has_nan_column():
    pole = paper_pole(np.array([1, 179]), np.array([10, 1]), np.array([1, -1]))
    assert pole[0] == 0 and pole[1] == 11 and math.isnan(pole[2])


def test_paper_tie_goes_to_most_recent_pair():
    # two pairs of width 10 at columns 25 and 85; the later one wins
    sp = spikes([(0, 90, 20, 1), (1, 90, 30, -1), (2, 90, 80, 1), (3, 90, 90, -1)])
    out = detect_poles(sp, PAPER)
    assert out["offset"].tolist() == [85.0]


# --- the robust method ------------------------------------------------------------------


def test_extract_lines_groups_a_cluster_with_subpixel_mean():
    # 6 spikes: θ 90,91,89,89,91,90 and ρ 40,41,40,40,41,40: means 90 and 40 1/3
    e = np.array(edge(0, 90, 40, 1))
    lines = extract_lines(e[:, 1], e[:, 2], e[:, 0])
    assert lines.size == 1
    assert lines[0]["theta"] == pytest.approx(90) and lines[0]["rho"] == pytest.approx(121 / 3)
    assert lines[0]["support"] == 6


def test_robust_two_parallel_edges_give_width_and_column():
    # ON edge ρ ≈ 40.3, OFF edge ρ ≈ 50.3, both at θ ≈ 90: w = 10, l = 45.3 (± 1 px)
    sp = merge(edge(1000, 90, 40, 1), edge(1500, 90, 50, -1))
    out = detect_poles(sp, ROBUST)
    assert out.dtype == POLE_DTYPE and out.size == 1
    assert out["t"][0] == 50_000
    assert out["width"][0] == pytest.approx(10, abs=1)
    assert out["offset"][0] == pytest.approx(45.5, abs=1)
    assert out["theta"][0] == pytest.approx(90, abs=1)


def test_robust_ignores_a_thin_stripe_the_paper_pairs():
    # pole: ON ρ 40, OFF ρ 50, 6 spikes each. A thin stripe at x ≈ 100: ON 100, OFF 102
    # (2 spikes each). The paper takes the smallest width ≥ 2: the stripe. Robust: the pole.
    stripe = [(2000, 90, 100, 1), (2500, 90, 100, 1), (3000, 90, 102, -1), (3500, 90, 102, -1)]
    sp = merge(edge(1000, 90, 40, 1), edge(1500, 90, 50, -1), stripe)
    paper = detect_poles(sp, PAPER)
    assert paper["width"].tolist() == [2.0] and paper["offset"][0] == pytest.approx(101)
    robust = detect_poles(sp, ROBUST)
    assert robust["width"][0] == pytest.approx(10, abs=1)
    assert robust["offset"][0] == pytest.approx(45.5, abs=1)


def test_robust_rejects_implausible_poles():
    # too wide (127 px > the DVS128's 126, or 70 px > a stated 60), too tilted (θ 30: 60°
    # from vertical)
    wide = merge(edge(1000, 90, 0, 1), edge(1500, 90, 127, -1))
    assert detect_poles(wide, ROBUST).size == 0
    wide = merge(edge(1000, 90, 20, 1), edge(1500, 90, 90, -1))
    assert detect_poles(wide, ROBUST).size == 1
    assert detect_poles(wide, PoleConfig(max_width_px=60)).size == 0
    tilted = merge(edge(1000, 30, 40, 1), edge(1500, 30, 50, -1))
    assert detect_poles(tilted, ROBUST).size == 0
    assert detect_poles(tilted, PAPER).size == 1


def test_robust_track_keeps_the_pole_against_a_stronger_jump():
    # The pole moves +2 px per slot from column 40.5; in slot 3 a stronger pair appears
    # at columns 100/110. The track (gate 10 px) keeps the pole; the paper-free choice by
    # support alone would jump.
    groups = []
    for k in range(5):
        t0 = k * 50_000
        groups += [edge(t0 + 1000, 90, 36 + 2 * k, 1), edge(t0 + 1500, 90, 44 + 2 * k, -1)]
        if k == 3:
            groups += [edge(t0 + 2000, 90, 100, 1, n=12, dt=100),
                       edge(t0 + 2500, 90, 110, -1, n=12, dt=100)]
    out = detect_poles(merge(*groups), PoleConfig(column_at_slot_end=False))
    assert out["t"].tolist() == [50_000, 100_000, 150_000, 200_000, 250_000]
    # centre (36.5 + 44.5) / 2 + 2k = 40.5 + 2k
    np.testing.assert_allclose(out["offset"], 40.5 + 2 * np.arange(5), atol=1)
    np.testing.assert_allclose(out["width"], 8, atol=1)


def test_robust_column_at_slot_end_uses_the_measured_drift():
    # Both edges move +1 px per 1 ms from 20 ms into the slot: ON ρ 36..41 at 20..25 ms,
    # OFF ρ 44..49 at 20.5..25.5 ms. Pooled slope 1 px/ms, shrunk by the prior:
    # s_tt = 2 * 17.5e6 µs², prior (1 / 300e-6)² = 11.1e6 -> 0.7591 px/ms. At the pair's
    # mean time (22.75 ms) ON is at 38.5 + 0.25 s, OFF at 46.5 - 0.25 s: centre 42.5, width
    # 8 - 0.5 s = 7.62 px; moved to the slot's end by s * 27.25 ms = 20.69 px.
    rows = [(20_000 + 1000 * i, 90, 36 + i, 1) for i in range(6)]
    rows += [(20_500 + 1000 * i, 90, 44 + i, -1) for i in range(6)]
    mid = detect_poles(merge(rows), PoleConfig(column_at_slot_end=False))
    end = detect_poles(merge(rows), ROBUST)
    slope = 35e6 / (35e6 + (1 / 300e-6) ** 2) * 1e-3  # px per µs
    assert mid["offset"][0] == pytest.approx(42.5, abs=1e-4)
    assert end["offset"][0] - mid["offset"][0] == pytest.approx(slope * 27_250, rel=1e-5)
    assert mid["width"][0] == pytest.approx(8 - 500 * slope, abs=1e-4)


def test_robust_reports_one_edge_with_the_track_width():
    # A 30 px pole (ON 80, OFF 110) moves right by 10 px per slot; in slot 3 its OFF edge
    # (predicted at 140) is past the sensor: the ON edge at 110 and the track's width of
    # 30 px place the centre at 125, flagged edges = 1.
    groups = []
    for k in range(4):
        t0 = k * 50_000
        groups.append(edge(t0 + 24_000, 90, 80 + 10 * k, 1))
        if k < 3:
            groups.append(edge(t0 + 24_000, 90, 110 + 10 * k, -1))
    out = detect_poles(merge(*groups), PoleConfig(column_at_slot_end=False,
                                                  drift_correction=False))
    assert out["edges"].tolist() == [2, 2, 2, 1]
    np.testing.assert_allclose(out["width"], 30, atol=0.01)
    np.testing.assert_allclose(out["offset"], [95.33, 105.33, 115.33, 125.33], atol=0.01)
    off = detect_poles(merge(*groups), PoleConfig(column_at_slot_end=False,
                                                  drift_correction=False, single_edge=False))
    assert off.size == 3


@pytest.mark.parametrize("velocity", [0.0, 60.0, -60.0])
def test_robust_on_snn_spikes_of_a_synthetic_pole(velocity):
    # eventkit.synthetic.pole_pair -> the Hough SNN -> pole: column 64 (moving at 60 px/s,
    # i.e. 3 px per slot), width 10
    from eventkit.perception.snn import HoughSNN
    from eventkit.synthetic import pole_pair

    ev = pole_pair(64, 10, n_events=24_000, duration_us=300_000, velocity_px_s=velocity,
                   rng=3)
    sp = HoughSNN().process(ev)
    out = detect_poles(sp, ROBUST)
    assert out.size >= 5
    truth = 64 + velocity * out["t"] * 1e-6  # column at the slot's end
    np.testing.assert_allclose(out["offset"][1:], truth[1:], atol=1.0)
    np.testing.assert_allclose(out["width"], 10, atol=1.0)


# --- slots and streaming ----------------------------------------------------------------


def test_slots_close_on_later_spike_until_and_finish():
    det = PoleDetector(PAPER)
    s0 = spikes([(10, 90, 40, 1), (20, 90, 50, -1)])        # slot 0
    s2 = spikes([(100_010, 90, 60, 1), (100_020, 90, 70, -1)])  # slot 2 (slot 1 empty)
    assert det.process(s0).size == 0
    out = det.process(s2)
    assert out["t"].tolist() == [50_000]                     # slot 0 closed by slot 2
    assert det.process(spikes([]), until=149_999).size == 0  # slot 2 ends at 150 000
    out = det.process(spikes([]), until=150_000)
    assert out["t"].tolist() == [150_000] and out["offset"][0] == pytest.approx(65)
    with pytest.raises(EventkitError, match="complete"):
        det.process(spikes([(149_000, 90, 1, 1)]))
    # a later slot after one closed by until
    assert det.process(spikes([(200_010, 90, 20, 1), (200_020, 90, 30, -1)])).size == 0
    assert det.finish()["t"].tolist() == [250_000]
    assert det.finish().size == 0


def test_slot_without_pole_emits_nothing():
    assert detect_poles(spikes([(0, 90, 40, 1), (5, 90, 41, 1)]), PAPER).size == 0


def test_rejects_decreasing_times_and_bad_input():
    det = PoleDetector()
    det.process(spikes([(100, 90, 40, 1)]))
    with pytest.raises(NonMonotonicTimestampsError):
        det.process(spikes([(99, 90, 40, 1)]))
    with pytest.raises(EventkitError, match="fields"):
        det.process(np.zeros(3))
    with pytest.raises(EventkitError, match="theta"):
        det.process(spikes([(200, 180, 40, 1)]))


@pytest.mark.parametrize(("kw", "name"), [
    (dict(method="best"), "method"), (dict(slot_ms=0), "slot_ms"),
    (dict(max_dtheta_deg=-1), "max_dtheta_deg"), (dict(min_width_px=-1), "min_width_px"),
    (dict(max_width_px=1), "max_width_px"), (dict(max_tilt_deg=90), "max_tilt_deg"),
    (dict(min_support=0), "min_support"), (dict(cluster_drho_px=-1), "cluster_drho_px"),
    (dict(gate_column_px=0), "gate_column_px"), (dict(row=math.nan), "row"),
    (dict(max_dtheta_deg="5"), "max_dtheta_deg"), (dict(drift_correction=1), "drift_corr"),
])
def test_config_validation_names_field_and_value(kw, name):
    with pytest.raises(ConfigError, match=name):
        PoleConfig(**kw)


def random_stream(seed=0, n=3000, span_us=1_000_000):
    """A cluttered spike stream: a moving pole's edges plus random lines."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, span_us, n))
    kind = rng.random(n)
    col = 64 + 30 * np.sin(2 * np.pi * t / span_us)
    theta = np.where(kind < 0.6, 90 + rng.integers(-2, 3, n), rng.integers(0, 180, n))
    side = rng.random(n) < 0.5
    rho = np.where(kind < 0.6, col + np.where(side, -5, 5) + rng.integers(-1, 2, n),
                   rng.integers(1, 181, n))
    pol = np.where(kind < 0.6, np.where(side, 1, -1), rng.choice([-1, 1], n))
    out = np.empty(n, SPIKE_DTYPE)
    out["t"], out["theta"], out["rho"], out["polarity"] = t, theta, np.clip(rho, 1, 180), pol
    return out


@pytest.mark.parametrize("config", [PAPER, ROBUST], ids=["paper", "robust"])
def test_chunking_does_not_change_the_output(config):
    sp = random_stream()
    whole = detect_poles(sp, config)
    assert whole.size > 5
    rng = np.random.default_rng(1)
    for _ in range(3):
        det = PoleDetector(config)
        cuts = np.sort(rng.integers(0, sp.size, 12))
        parts = []
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, sp.size], strict=True):
            chunk = sp[a:b]
            # the stream is complete up to the next spike (closing slots early, as an online
            # loop would), or nothing is said
            nxt = int(sp["t"][b]) if b < sp.size else None
            until = nxt if nxt is not None and rng.random() < 0.5 else None
            parts.append(det.process(chunk, until=until))
        parts.append(det.finish())
        assert np.concatenate(parts).tobytes() == whole.tobytes()


@pytest.mark.parametrize("config", [PAPER, ROBUST], ids=["paper", "robust"])
def test_contract_input_untouched_no_shared_memory_pickles(config):
    sp = random_stream(2)
    before = sp.copy()
    det = PoleDetector(config)
    first = det.process(sp[:1500])
    np.testing.assert_array_equal(sp, before)
    for part in det.state.pending:
        assert not np.shares_memory(part, sp)
        assert not np.shares_memory(part, first)
    clone = pickle.loads(pickle.dumps(det))
    a = np.concatenate([det.process(sp[1500:]), det.finish()])
    b = np.concatenate([clone.process(sp[1500:]), clone.finish()])
    assert a.tobytes() == b.tobytes()
    det.reset()
    again = np.concatenate([det.process(sp), det.finish()])
    assert again.tobytes() == detect_poles(sp, config).tobytes()


# --- real data ---------------------------------------------------------------------------


def test_real_pen_sweep(shared_data):
    """The DVS128 pen held vertically, swept right to left and back (13.85–15.7 s): the robust
    pole follows the events in most slots where it moves (measured: 25 of 30).

    Reference per slot, independent of the detector: the median column of the slot's events
    within 8 rows of row 64 (the pen's centre, mid-slot). The pen is ≈ 4 px wide (a motion-
    compensated event histogram gives 3–5 px), so the width must be plausible: 2–10 px.
    """
    from eventkit.io.importers import open_source
    from eventkit.perception.snn import HoughSNN

    ev = np.concatenate(list(open_source(shared_data / "dvs128_pen_sweeps.aedat").chunks()))
    t0 = int(ev["t"][0])
    ev = ev[(ev["t"] >= t0 + 13_850_000) & (ev["t"] < t0 + 15_700_000)]
    sp = HoughSNN().process(ev)
    poles = detect_poles(sp, PoleConfig(column_at_slot_end=False))
    slot = ev["t"] // 50_000
    ks = [k for k in np.unique(slot) if (slot == k).sum() >= 1000]
    found = {int(p["t"]) // 50_000 - 1: p for p in poles}
    hits = [k for k in ks if k in found]
    assert len(ks) >= 25 and len(hits) >= 0.8 * len(ks)
    err = []
    for k in hits:
        e = ev[(slot == k) & (np.abs(ev["y"].astype(int) - 64) <= 8)]
        err.append(abs(float(found[k]["offset"]) - float(np.median(e["x"]))))
        assert 2 <= found[k]["width"] <= 10
    assert np.median(err) <= 3.0


@pytest.mark.parametrize("seed", range(12))
def test_cluster_kernel_equals_the_numpy_reference(seed):
    """The numba clustering gives the reference's labels, line for line, on random slots:
    spikes at every angle, and spikes in a narrow band of angles (the kernel then works on
    those rows only), at the ends of the angle range too."""
    from eventkit.perception._lines_kernel import cluster_kernel
    from eventkit.perception.lines import cluster_lines_reference

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    bands = {10: (0, 5), 11: (175, 180)}
    lo, hi = (0, 180) if seed < 6 else bands.get(seed, sorted(rng.integers(0, 180, 2)))
    hi = max(hi, lo + 1)
    # a few dense lines plus scattered spikes, integer weights (spikes 1, frame votes > 1)
    theta = np.concatenate([rng.integers(lo, hi, n), np.full(n // 2, rng.integers(lo, hi))])
    rho = np.concatenate([rng.integers(1, 181, n), np.full(n // 2, rng.integers(1, 181))])
    weight = rng.integers(1, 4 if seed % 2 else 2, theta.size).astype(np.float64)
    for rt, rr, support, lines in ((3, 3, 2.0, 8), (1, 2, 3.0, 16), (0, 0, 1.0, 4)):
        args = (theta.astype(np.int64), rho.astype(np.int64), weight, rt, rr, support, lines)
        np.testing.assert_array_equal(cluster_kernel(*args), cluster_lines_reference(*args))


def test_event_refinement_is_chunk_invariant_and_bounded():
    """Spikes and events fed in pieces give the poles of one call; the buffer stays small."""
    from eventkit.perception.snn import HoughSNN
    from eventkit.synthetic import pole_pair

    ev = pole_pair(64, 10, n_events=24_000, duration_us=300_000, velocity_px_s=120.0, rng=5)
    sp = HoughSNN().process(ev)
    whole = detect_poles(sp, ROBUST, events=ev)
    det = PoleDetector(ROBUST)
    parts = []
    for a in range(0, 300_000, 7_000):
        e = ev[(ev["t"] >= a) & (ev["t"] < a + 7_000)]
        s = sp[(sp["t"] >= a) & (sp["t"] < a + 7_000)]
        parts.append(det.process(s, until=a + 7_000, events=e))
        held = sum(len(x) for x in det.state.events)
        assert held <= 2 * 24_000 * 50_000 / 300_000  # at most about two slots of events
    parts.append(det.finish())
    assert np.concatenate(parts).tobytes() == whole.tobytes()
    # the refit places the moving edges closer to the truth than the network alone
    truth = 64 + 120.0 * whole["t"] * 1e-6
    alone = detect_poles(sp, ROBUST)
    err_refined = np.abs(whole["offset"][1:] - truth[1:])
    err_alone = np.abs(alone["offset"][1:] - truth[1:len(alone)])
    assert np.median(err_refined) <= 0.5 and np.median(err_refined) <= np.median(err_alone)
    np.testing.assert_allclose(whole["width"], 10, atol=0.5)


@pytest.mark.parametrize("seed", range(4))
def test_follow_motion_kernel_equals_the_numpy_reference(seed):
    """The numba follow_motion gives the reference's lines on random moving slots."""
    from eventkit.perception.lines import extract_lines, follow_motion, follow_motion_reference

    rng = np.random.default_rng(seed)
    n = 400
    t = np.sort(rng.uniform(0, 50_000, n))
    theta = np.clip(np.round(90 + rng.normal(0, 2, n)), 0, 179).astype(np.int64)
    speed = rng.choice([-2e-4, 0.0, 3e-4])  # px per µs: up to 15 px over the slot
    rho = np.round(40 + rng.integers(0, 3, n) * 20 + speed * t
                   + rng.normal(0, 0.7, n)).astype(np.int64)
    lines = extract_lines(theta, rho, t)
    fast = follow_motion(lines, theta, rho, t)
    ref = follow_motion_reference(lines, theta, rho, t)
    assert fast.size == ref.size > 0
    for name in ref.dtype.names:
        np.testing.assert_allclose(fast[name], ref[name], rtol=1e-9, atol=1e-6)


def test_event_refit_width_resists_the_pole_face():
    """Events from a narrow pole's face (both polarities, between the edges) pull a
    symmetric refit's edges inward; the width's fit with cut inner windows resists them.
    Truth: edges at 40 and 44.6 px (200 events each, σ 0.3 px), 150 face events of each
    polarity spread over the pole."""
    from eventkit.perception.pole.refine import refine_pair

    def width_error(seed, cfg):
        rng = np.random.default_rng(seed)
        n, face = 200, 150
        t = rng.uniform(0, 50_000, 2 * n + 2 * face)
        y = rng.uniform(0, 128, t.size)
        on = np.r_[np.ones(n, bool), np.zeros(n, bool), np.ones(face, bool),
                   np.zeros(face, bool)]
        x = np.r_[40 + rng.normal(0, 0.3, n), 44.6 + rng.normal(0, 0.3, n),
                  rng.uniform(40, 44.6, 2 * face)]
        c_on, c_off, _ = refine_pair(x, y, t, on, 40.5, 44.0, 90.0, 25_000, 0.0, cfg)
        return (c_off - c_on) - 4.6

    cut = [width_error(s, PoleConfig()) for s in range(12)]
    symmetric = [width_error(s, PoleConfig(refine_inner_frac=10.0)) for s in range(12)]
    # measured: median -0.25 px (cut) vs -1.02 px (symmetric)
    assert abs(np.median(cut)) <= 0.35
    assert abs(np.median(symmetric)) >= 3 * abs(np.median(cut))


@pytest.mark.parametrize("seed", range(16))
def test_refine_kernel_equals_the_numpy_reference(seed):
    """The numba refit gives the reference's edges and velocity, or refuses where it does:
    random sheets with noise, face events, clutter, few events, tilted and fast edges."""
    from eventkit.perception.pole.refine import refine_pair, refine_pair_reference

    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 400))
    width = rng.uniform(2, 30)
    v = rng.uniform(-0.02, 0.02)           # px/µs: up to 20 000 px/s
    tilt = rng.uniform(-0.3, 0.3)
    t = rng.uniform(0, 50_000, n)
    y = rng.uniform(0, 128, n)
    on = rng.random(n) < 0.5
    x = (40 + tilt * (y - 64) + v * (t - 25_000) + np.where(on, 0.0, width)
         + rng.normal(0, rng.uniform(0.1, 1.5), n))
    clutter = rng.random(n) < rng.uniform(0, 0.4)
    x[clutter] = rng.uniform(0, 128, clutter.sum())
    theta = 90.0 + math.degrees(math.atan(tilt)) * rng.choice([0.0, 1.0])
    cfg = PoleConfig(refine_min_events=int(rng.integers(3, 15)))
    guess = (40 + rng.normal(0, 1), 40 + width + rng.normal(0, 1), theta, 25_000.0,
             v * rng.uniform(0, 1.5))
    fast = refine_pair(x, y, t, on, *guess, cfg)
    ref = refine_pair_reference(x, y, t, on, *guess, cfg)
    assert (fast is None) == (ref is None)
    if ref is not None:
        np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_line_stats_kernel_equals_the_numpy_reference(seed):
    from eventkit.perception._lines_kernel import stats_kernel
    from eventkit.perception.lines import LINE_DTYPE, line_stats_reference

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 500))
    n_lines = int(rng.integers(1, 9))
    labels = rng.integers(-1, n_lines, n)
    labels[0] = n_lines - 1  # every line has a spike
    labels[: n_lines] = np.arange(n_lines)
    theta, rho = rng.integers(0, 180, n), rng.integers(1, 181, n)
    t, wt = rng.uniform(0, 50_000, n), rng.integers(1, 4, n).astype(np.float64)
    ref = line_stats_reference(labels, n_lines, theta, rho, t, wt)
    fast = stats_kernel(labels, n_lines, theta, rho, t, wt)
    for name, column in zip(("support", "theta", "rho", "t_mean", "s_tt", "s_tr"), fast,
                            strict=True):
        np.testing.assert_allclose(column, ref[name], rtol=1e-12, atol=1e-6)
    assert ref.dtype == LINE_DTYPE


def test_a_pair_is_reported_with_its_own_width_not_the_filters():
    """The track filters the width (for gating and the one-edge reports), but a measured
    pair reports the width it measured: a 6 px track meets a 9 px pair."""
    import eventkit.perception.pole.robust as pr


    cfg = PoleConfig()
    track = pr.new_track(0, 60.0, 0.0, 6.0, cfg)
    c = np.zeros(len(pr.CAND_FIELDS))
    c[[pr.C_TH, pr.C_W, pr.C_COL, pr.C_STR, pr.C_TMID]] = 90.0, 9.0, 60.0, 40.0, cfg.slot_us / 2
    (_, width, _, edges), after = pr.report_pair(c, track, 1, cfg)
    assert (width, edges) == (9.0, 2)
    assert 6.0 < after.width[0] < 9.0    # the filter moved toward the measurement, not to it

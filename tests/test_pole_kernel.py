"""The robust pole method's numba kernels (eventkit/perception/pole/_robust_kernel.py) against
their reference.

The kernels compute a slot's lines and candidate pairs; the decision is the same Python code
for both paths (eventkit/perception/pole/target.py). Poles and tracks must still come out bit for
bit
alike (docs/design.md: a gate decided on the last bit changes which pair wins), so every
comparison here is exact.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, make_events
from eventkit.perception.lines import LINE_DTYPE, follow_motion, line_column, merge_moving
from eventkit.perception.pole import _robust_kernel as K
from eventkit.perception.pole import robust as R
from eventkit.perception.pole import target as T
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import PoleDetector
from eventkit.perception.snn import HoughSNN

SLOT = 50_000


def _swinging_pole(seed: int, seconds: float = 4.0) -> np.ndarray:
    """A pole swinging across the view and out of it, approaching, with silent slots (the
    track coasts) and noise: every branch of the method (pairs, one edge, coasting)."""
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(int(seconds * 1e6 // SLOT)):
        t = np.sort(rng.integers(k * SLOT, (k + 1) * SLOT, 2500))
        if rng.random() < 0.15:  # the pole pauses; a horizontal edge makes spikes, no pole
            x = rng.integers(0, 128, t.size)
            parts.append(make_events(t, x, np.full(t.size, rng.integers(10, 118)), x % 2))
            continue
        centre = 64 + 68 * np.sin(2 * np.pi * 0.4 * t * 1e-6 + seed)
        width = 5 + 25 * k * SLOT / (seconds * 1e6)
        side = rng.random(t.size) < 0.5
        x = np.round(centre + np.where(side, -0.5, 0.5) * width + rng.normal(0, 0.4, t.size))
        y = rng.integers(0, 128, t.size)
        on = side == (np.cos(2 * np.pi * 0.4 * t * 1e-6 + seed) > 0)
        inside = (x >= 0) & (x < 128)
        parts.append(make_events(t[inside], x[inside], y[inside], on[inside]))
    n = 20_000
    parts.append(make_events(np.sort(rng.integers(0, int(seconds * 1e6), n)),
                             rng.integers(0, 128, n), rng.integers(0, 128, n),
                             rng.integers(0, 2, n)))
    events = np.concatenate(parts)
    return events[np.argsort(events["t"], kind="stable")]


STREAMS = {seed: _swinging_pole(seed) for seed in range(5)}
SPIKES = {seed: HoughSNN().process(ev) for seed, ev in STREAMS.items()}

CONFIGS = {
    "default": PoleConfig(),
    "no drift": PoleConfig(drift_correction=False),
    "column at mid": PoleConfig(column_at_slot_end=False),
    "no merge, no refit": PoleConfig(merge_moving=False, refine_events=False),
    "strict": PoleConfig(single_edge=False, coast_slots=0, track_preference=1.0,
                         replace_ratio=1.0, min_support=4, max_lines=3),
    "loose": PoleConfig(max_dtheta_deg=20.0, max_tilt_deg=80.0, coast_slots=5,
                        gate_column_px=25.0, single_edge_margin_px=0.0, max_width_px=60),
}


def _replay(det: PoleDetector, seed: int) -> tuple[np.ndarray, list]:
    """The detector over one stream in 50 ms windows, as replay feeds it; and its tracks."""
    ev, sp = STREAMS[seed], SPIKES[seed]
    out, tracks = [], []
    for a in range(0, int(ev["t"][-1]) + 1, SLOT):
        e = ev[(ev["t"] >= a) & (ev["t"] < a + SLOT)]
        s = sp[(sp["t"] >= a) & (sp["t"] < a + SLOT)]
        out.append(det.process(s, until=a + SLOT, events=e))
        tracks.append(det.state.track)
    return np.concatenate([*out, det.finish()]), tracks


def assert_same_track(a, b):
    assert (a is None) == (b is None)
    if a is None:
        return
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), f.name
        assert type(x) is type(y) or isinstance(x, float | np.floating), f.name


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("seed", sorted(STREAMS))
def test_detector_kernels_give_the_reference_poles_and_tracks(name, seed):
    fast, fast_tracks = _replay(PoleDetector(CONFIGS[name]), seed)
    ref, ref_tracks = _replay(PoleDetector(CONFIGS[name], reference=True), seed)
    assert fast.tobytes() == ref.tobytes()
    for a, b in zip(fast_tracks, ref_tracks, strict=True):
        assert_same_track(a, b)


def test_the_streams_reach_every_branch():
    """Pairs, one edge and coasting, each several times."""
    edges = np.concatenate([_replay(PoleDetector(), s)[0]["edges"] for s in STREAMS])
    assert min(np.count_nonzero(edges == e) for e in (0, 1, 2)) >= 5


# --- single slots: random spikes, events, tracks and configs ---------------------------


def _line(rng, slot, pol, theta, col, v, n, m):
    """``n`` spikes of a line moving ``v`` px/µs and ``m`` events of its edge."""
    t0 = slot * SLOT
    t = rng.integers(0, SLOT, n)
    s, c = np.sin(np.radians(theta)), np.cos(np.radians(theta))
    rho = (col + v * t) * s + 64 * c + rng.normal(0, 0.8, n)
    spikes = list(zip(t0 + t, np.round(theta + rng.normal(0, 1, n)), np.round(rho),
                      [pol] * n, strict=True))
    te = rng.integers(0, SLOT, m)
    y = rng.integers(0, 128, m)
    x = np.round(col + v * te - (y - 64) * c / s + rng.normal(0, 0.5, m))
    return spikes, (t0 + te, x, y, np.full(m, pol > 0))


def _random_slot(rng, slot, track=None):
    """Spikes of a few poles and lone lines, some moving, plus noise, and the events of
    their edges; often a pole where ``track`` predicts it."""
    poles = [(rng.uniform(-10, 140), rng.uniform(1, 50)) for _ in range(rng.integers(0, 3))]
    if track is not None and rng.random() < 0.6:
        gap = slot - track.slot
        poles.append((track.column + track.velocity * gap + rng.normal(0, 3),
                      track.width[0] * rng.uniform(0.8, 1.2)))
    lines = [(pol, col + pol * w / 2) for col, w in poles for pol in (1, -1)]
    lines += [(int(rng.choice([-1, 1])), rng.uniform(-10, 140))
              for _ in range(rng.integers(0, 3))]
    rows, events = [], []
    for pol, col in lines:
        theta = rng.uniform(50, 130) if rng.random() < 0.2 else rng.uniform(85, 95)
        v = rng.choice([0.0, rng.normal(0, 3e-4)])
        sp, ev = _line(rng, slot, pol, theta, col, v, int(rng.integers(1, 40)),
                       int(rng.integers(0, 300)))
        rows += sp
        events.append(ev)
    for _ in range(int(rng.integers(0, 30))):
        rows.append((slot * SLOT + int(rng.integers(0, SLOT)), int(rng.integers(0, 180)),
                     int(rng.integers(1, 181)), int(rng.choice([-1, 1]))))
    rows = [r for r in rows if 0 <= r[1] <= 179 and 1 <= r[2] <= 180]
    sp = np.array(sorted(rows), SPIKE_DTYPE) if rows else np.empty(0, SPIKE_DTYPE)
    ev = np.empty(0, EVENT_DTYPE)
    if events:
        t, x, y, p = (np.concatenate(c) for c in zip(*events, strict=True))
        keep = (x >= 0) & (x < 128)
        ev = make_events(t[keep], x[keep], y[keep], p[keep])
        ev = ev[np.argsort(ev["t"], kind="stable")]
    return sp, ev


def _random_track(rng, slot):
    if rng.random() < 0.2:
        return None
    width = rng.uniform(2, 60)
    a = rng.normal(0, 1, (2, 2))
    col = float(rng.uniform(-30, 160))
    track = R.Track(slot - int(rng.integers(1, 100)), col,
                    float(rng.normal(0, 4)), np.array([width, rng.normal(0, 0.5)]),
                    a @ a.T * rng.uniform(0.01, 4), single=int(rng.integers(0, 12)),
                    strength=float(rng.integers(0, 30)), hits=int(rng.integers(1, 9)),
                    theta=float(rng.uniform(70, 110)),
                    identity_width=float(width * rng.uniform(0.7, 1.3)),
                    span=(col - float(rng.uniform(0, 40)), col + float(rng.uniform(0, 40))))
    if rng.random() < 0.7:
        track.mid = (float(rng.uniform(0, 128)), float(track.slot * SLOT + 20_000))
    return track


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), drift=st.booleans(), at_end=st.booleans(),
       merge=st.booleans(), refine=st.booleans(), single=st.booleans(),
       coast=st.integers(0, 3), with_events=st.booleans())
def test_slot_kernel_equals_the_reference(seed, drift, at_end, merge, refine, single, coast,
                                          with_events):
    rng = np.random.default_rng(seed)
    cfg = PoleConfig(drift_correction=drift, column_at_slot_end=at_end, merge_moving=merge,
                     refine_events=refine, single_edge=single, coast_slots=coast,
                     refine_min_events=int(rng.integers(3, 12)))
    slot = int(rng.integers(20, 1000))
    track = _random_track(rng, slot)
    sp, ev = _random_slot(rng, slot, track)
    start = slot * SLOT
    fields = (ev["x"], ev["y"], ev["t"], ev["p"]) if with_events and ev.size else None
    events = None if fields is None else (
        ev["x"].astype(np.float64), ev["y"].astype(np.float64),
        (ev["t"] - start).astype(np.float64), ev["p"] != 0)
    ref = T.robust_pole_reference(sp["theta"].astype(np.int64), sp["rho"].astype(np.int64),
                        sp["t"] - start, sp["polarity"], cfg, track, slot, None, events)
    fast = T.robust_pole(sp["theta"], sp["rho"], sp["t"], sp["polarity"], cfg, track,
                              slot, None, fields, t0=start, events_t0=start)
    assert fast[0] == ref[0]
    assert_same_track(fast[1], ref[1])


def test_integer_weights_run_the_kernels_and_others_the_reference(monkeypatch):
    """Frame-Hough votes are integers (the kernels' exact sums hold); fractional weights and
    NumPy trigonometry unlike the kernels' fall back to the reference."""
    rng = np.random.default_rng(7)
    cfg = PoleConfig()
    for weights in (rng.integers(1, 5, 10_000).astype(np.float64),
                    rng.uniform(0.5, 3, 10_000)):
        for k in range(40):
            sp, ev = _random_slot(rng, 100 + k)
            w = weights[:sp.size]
            ref = T.robust_pole_reference(sp["theta"].astype(np.int64), sp["rho"].astype(np.int64),
                                sp["t"] - (100 + k) * SLOT, sp["polarity"], cfg, None,
                                100 + k, w, None)
            fast = T.robust_pole(sp["theta"], sp["rho"], sp["t"], sp["polarity"], cfg,
                                      None, 100 + k, w, t0=(100 + k) * SLOT)
            assert fast[0] == ref[0]
    monkeypatch.setattr(T, "kernels_match_numpy", lambda: False)
    monkeypatch.setattr(K, "slot_candidates_kernel", None)  # must not be called
    a, _ = _replay(PoleDetector(), 0)
    b, _ = _replay(PoleDetector(reference=True), 0)
    assert a.tobytes() == b.tobytes()


def test_this_machine_runs_the_kernels():
    assert R.kernels_match_numpy()


def test_the_kernels_constants_are_the_references():
    assert R.CAND_FIELDS[K._VEL] == "velocity" and R.CAND_FIELDS[K._COFF] == "column_off"
    assert LINE_DTYPE.names[K._L_SUP] == "support" and LINE_DTYPE.names[K._L_STR] == "s_tr"
    assert len(R.kernel_params(PoleConfig())) == K.N_PARAMS
    merge = inspect.signature(merge_moving).parameters
    assert (K._MERGE_DTHETA, K._MERGE_GAP, K._MERGE_SPEED) == tuple(
        merge[k].default for k in ("max_dtheta_deg", "max_gap_px", "min_speed_px_per_us"))
    assert K._FOLLOW_ITERATIONS == inspect.signature(follow_motion).parameters[
        "iterations"].default


# --- the pieces -------------------------------------------------------------------------


def _random_lines(rng, n):
    """Lines with integer supports (ties), some pieces of one moving line."""
    lines = np.empty(n, LINE_DTYPE)
    lines["theta"] = rng.choice([90.0, 91.0, 45.0, 0.0], n) + rng.choice([0, 0.5], n)
    v = rng.choice([0.0, 1e-4, -2e-4, 5e-4], n)
    lines["t_mean"] = rng.uniform(0, SLOT, n)
    lines["rho"] = np.round(40 + v * lines["t_mean"] + rng.choice([0, 0, 30], n))
    lines["support"] = rng.integers(1, 6, n).astype(np.float64)
    lines["s_tt"] = rng.choice([0.0, 8e7, 2e8], n)
    lines["s_tr"] = v * lines["s_tt"]
    return lines


def _as_array(lines):
    return np.stack([lines[f] for f in LINE_DTYPE.names], axis=1)


@pytest.mark.parametrize("seed", range(200))
def test_merge_and_pairs_kernels_equal_the_references(seed):
    rng = np.random.default_rng(seed)
    lp, lm = (_random_lines(rng, int(rng.integers(0, 9))) for _ in range(2))
    np.testing.assert_array_equal(K.merge_moving_kernel(_as_array(lp)),
                                  _as_array(merge_moving(lp)))
    cfg = PoleConfig(drift_correction=bool(seed % 2), column_at_slot_end=bool(seed % 3),
                     max_dtheta_deg=50.0, max_tilt_deg=80.0)
    cand = K.pair_candidates_kernel(_as_array(lp), _as_array(lm), R.kernel_params(cfg))
    ref = R.pair_candidates(lp, lm, cfg)
    np.testing.assert_array_equal(cand, ref)


def test_column_kernel_equals_line_column():
    theta = np.r_[0.0, 180.0, np.linspace(0.0, 179.0, 1001), 90.5, 1e-9]
    rho = np.linspace(-10, 180, theta.size)
    cols = [K.column_at(a, b, 64.0) for a, b in zip(theta, rho, strict=True)]
    np.testing.assert_array_equal(cols, line_column(theta, rho, 64.0))

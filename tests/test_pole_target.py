"""Target identity (eventkit/perception/pole/target.py): the first lock, what keeps it,
re-acquisition.

Streams of hand-made spikes and events, each slot holding a pole's two edges (ON left, OFF
right, as a dark pole against a light wall shows them when the head turns right) and,
where a test says so, a look-alike's. Expected columns follow from the edges placed.
"""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, make_events
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import PoleDetector
from eventkit.perception.pole.target import acquire, edge_extents

SLOT = 50_000
CFG = PoleConfig()


def _edge_spikes(k, rho, pol, n):
    """``n`` spikes of a vertical edge at column ``rho`` in slot ``k``, ±1 px jitter."""
    t = k * SLOT + 1000 + np.arange(n) * (40_000 // max(n, 1))
    jit = np.array([0, 1, -1, 0, 1, -1])[np.arange(n) % 6]
    return [(int(a), 90, int(rho + j), pol) for a, j in zip(t, jit, strict=True)]


def _edge_events(k, col, on, rows, n=120):
    """``n`` events of an edge at ``col`` over image ``rows`` in slot ``k``."""
    t = k * SLOT + np.linspace(0, SLOT - 1, n).astype(np.int64)
    y = np.linspace(rows[0], rows[1], n).astype(np.int64)
    return make_events(t, np.full(n, int(round(col))), y, np.full(n, on))


def _slot(k, poles):
    """Spikes and events of ``poles``: (centre, width, support, rows) each."""
    sp, ev = [], []
    for centre, width, support, rows in poles:
        left, right = centre - width / 2, centre + width / 2
        sp += _edge_spikes(k, left, 1, support) + _edge_spikes(k, right, -1, support)
        ev += [_edge_events(k, left, True, rows), _edge_events(k, right, False, rows)]
    sp = np.array(sorted(sp), SPIKE_DTYPE) if sp else np.empty(0, SPIKE_DTYPE)
    ev = np.concatenate(ev) if ev else np.empty(0, EVENT_DTYPE)
    return sp, ev[np.argsort(ev["t"], kind="stable")]


def _run(slots, cfg=CFG, reference=False):
    """The detector over ``slots`` (a list of pole lists), one call per slot; a list of
    the reported centre per slot (NaN where none)."""
    det = PoleDetector(cfg, reference=reference)
    out = []
    for k, poles in enumerate(slots):
        sp, ev = _slot(k, poles)
        p = det.process(sp, until=(k + 1) * SLOT, events=ev)
        out.append(float(p["offset"][0]) if p.size else np.nan)
    return np.array(out)


TALL = (0, 127)


@pytest.mark.parametrize("reference", [False, True])
def test_a_stronger_look_alike_does_not_take_a_locked_target(reference):
    # the target at 50 (8 px wide, 6 spikes an edge) for 20 slots; from slot 10 a look-alike
    # 9 px wide at 90 with 18 spikes an edge, three times the target's support
    target = (50.0, 8.0, 6, TALL)
    look = (90.0, 9.0, 18, TALL)
    slots = [[target]] * 10 + [[target, look]] * 10
    col = _run(slots, reference=reference)
    np.testing.assert_allclose(col[2:], 50.0, atol=1.0)


def test_the_first_lock_takes_the_pole_like_pair_nearest_the_centre():
    # a look-alike present from the first slot, 10/6 times the target's support (within
    # acquire_min_share): the first lock takes the pair nearest the view's centre (63.5),
    # the target at 60, not the stronger one at 100; one twice as strong and more wins
    slots = [[(60.0, 8.0, 6, TALL), (100.0, 9.0, 10, TALL)]] * 12
    np.testing.assert_allclose(_run(slots), 60.0, atol=1.0)
    slots = [[(60.0, 8.0, 6, TALL), (100.0, 9.0, 14, TALL)]] * 12
    np.testing.assert_allclose(_run(slots), 100.0, atol=1.0)


def test_the_first_lock_prefers_the_taller_object():
    # two pairs of equal support: one spans the image's rows, one only its lower half and
    # stands nearer the centre (a short cylinder behind the pole): the tall one is taken
    slots = [[(40.0, 8.0, 8, TALL), (60.0, 6.0, 8, (64, 127))]] * 12
    np.testing.assert_allclose(_run(slots), 40.0, atol=1.0)


def test_a_lost_target_is_reacquired_where_it_was_not_the_look_alike():
    # locked on the target at 40, which leaves the view for 30 slots (1.5 s) while a
    # look-alike stays in view at 100; nothing is reported on the look-alike, and the
    # target is taken again when it comes back near where it left
    target, look = (40.0, 8.0, 6, TALL), (100.0, 8.5, 12, TALL)
    slots = [[target]] * 10 + [[look]] * 30 + [[(44.0, 8.0, 6, TALL), look]] * 5
    col = _run(slots)
    away = col[10 + CFG.coast_slots:40]
    assert np.all(np.isnan(away) | (np.abs(away - 40.0) < 12))
    np.testing.assert_allclose(col[41:], 44.0, atol=1.0)


def test_after_the_memory_the_first_lock_starts_again():
    # the target leaves for good: after memory_s the look-alike is acquired
    target, look = (40.0, 8.0, 6, TALL), (100.0, 8.5, 12, TALL)
    gone = CFG.memory_slots + 15
    col = _run([[target]] * 10 + [[look]] * gone)
    assert np.isnan(col[10 + CFG.track_timeout_slots + 1:10 + CFG.memory_slots]).all()
    np.testing.assert_allclose(col[-5:], 100.0, atol=1.0)


def test_a_pair_of_two_objects_edges_is_not_the_first_lock():
    # ON 40 / OFF 48 is a pole; ON 100 / OFF 110 another; ON 100 with OFF 48 would be a
    # 52 px pair whose centre (74) lies nearer the centre: its edges have nearer partners
    slots = [[(44.0, 8.0, 6, TALL), (105.0, 10.0, 6, TALL)]] * 6
    np.testing.assert_allclose(_run(slots), 44.0, atol=1.0)


def test_edge_extents_count_row_bands():
    # one event in every other row band at column 30, OFF: 8 of 16 bands
    y = np.arange(0, 128, 16).astype(np.float64)
    ev = (np.full(y.size, 30.0), y, np.zeros(y.size), np.zeros(y.size, bool))
    got = edge_extents(ev, [30.0, 30.0, 33.0], [90.0] * 3, [0.0] * 3, [0.0] * 3, False, CFG)
    assert got.tolist() == [0.5, 0.5, 0.0]          # 33 lies beyond refine_window_px
    assert edge_extents(ev, [30.0], [90.0], [0.0], [0.0], True, CFG).tolist() == [0.0]


def test_acquire_needs_no_events():
    # without events the extents are not measured: nearest the centre among the strong
    cand = np.zeros((2, 9))
    cand[:, 2] = [20.0, 70.0]          # columns
    cand[:, 3] = [10.0, 6.0]           # strengths (6 >= 0.5 * 10)
    cand[:, 1] = 8.0
    cand[:, 7], cand[:, 8] = cand[:, 2] - 4, cand[:, 2] + 4
    empty = np.empty(0, np.dtype([("theta", "f8"), ("rho", "f8"), ("support", "f8")]))
    assert acquire(cand, empty, empty, None, CFG) == 1

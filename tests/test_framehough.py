"""Frame-based Hough baseline: OpenCV's convention converted, drawn lines found, streaming."""

from __future__ import annotations

import math
import pickle

import cv2
import numpy as np
import pytest

from eventkit.errors import ConfigError, EventkitError, OutOfBoundsError
from eventkit.events import make_events
from eventkit.perception.framehough import (
    FRAME_LINE_DTYPE,
    FrameHough,
    FrameHoughConfig,
    hough_lines,
    opencv_to_hough,
)
from eventkit.perception.pole.config import PoleConfig
from eventkit.perception.pole.detector import detect_poles


def draw(theta_deg, rho, size=128):
    """Binary image of the pixels whose ρ(θ) rounds to ``rho`` (the SNN's own rule)."""
    y, x = np.mgrid[0:size, 0:size]
    th = np.deg2rad(theta_deg)
    r = np.floor(x * np.sin(th) + y * np.cos(th) + 0.5)
    return (r == rho).astype(np.uint8)


def test_conversion_by_hand():
    # OpenCV (ρ', θ'): x cos θ' + y sin θ' = ρ'. Ours: x sin θ + y cos θ = ρ.
    # (40, 0°): x = 40 -> (90, 40). (30, 90°): y = 30 -> (0, 30).
    # (-20, 135°): -0.7071 x + 0.7071 y = -20, i.e. 0.7071 x - 0.7071 y = 20
    #   -> θ = 90 - 135 + 180 = 135, ρ = +20.
    # (50, 60°): 0.5 x + 0.866 y = 50 -> θ = 30, ρ = 50.
    # (-5, 10°): x cos 10° + y sin 10° = -5 runs left of the origin: our ρ would be -5: dropped
    th, rho, ok = opencv_to_hough(np.array([40.0, 30.0, -20.0, 50.0, -5.0]),
                                  np.deg2rad([0.0, 90.0, 135.0, 60.0, 10.0]))
    assert th.tolist() == [90, 0, 135, 30, 80]
    assert rho.tolist() == [40, 30, 20, 50, -5]
    assert ok.tolist() == [True, True, True, True, False]


@pytest.mark.parametrize(("theta", "rho"), [(90, 40), (0, 30), (135, 20), (30, 50), (100, 30),
                                            (60, 90), (170, 1)])
def test_drawn_line_found_at_its_theta_rho(theta, rho):
    img = draw(theta, rho)
    n = int(img.sum())
    lines = hough_lines(img, threshold=n // 2)
    assert lines.size, f"no line for theta={theta}, rho={rho} ({n} px)"
    assert lines[0, 0] == theta and lines[0, 1] == rho
    # OpenCV's raw answer for the same image, converted by hand, agrees
    raw = cv2.HoughLinesWithAccumulator(img * 255, 1, np.pi / 180, n // 2).reshape(-1, 3)
    r_cv, t_cv = raw[np.argmax(raw[:, 2]), :2]
    t_ours = 90 - round(math.degrees(t_cv))
    r_ours = r_cv if t_ours >= 0 else -r_cv
    assert ((t_ours + 180) % 180, round(r_ours)) == (theta, rho)


def bar_pair_events(x_on=40, x_off=50, t0=0, n_rows=128):
    """Two vertical edges, ON at column x_on, OFF at x_off, 2 events per pixel."""
    ys = np.tile(np.arange(n_rows), 4)
    xs = np.r_[np.full(2 * n_rows, x_on), np.full(2 * n_rows, x_off)]
    ps = np.r_[np.ones(2 * n_rows), np.zeros(2 * n_rows)]
    ts = t0 + np.arange(ys.size) * 10
    order = np.argsort(ts, kind="stable")
    return make_events(ts[order], xs[order], ys[order], ps[order])


def test_bar_pair_found_and_consumed_by_the_pole_detector():
    lines = FrameHough().finish_with(bar_pair_events())
    assert lines.dtype == FRAME_LINE_DTYPE
    best_on = lines[lines["polarity"] == 1][0]
    best_off = lines[lines["polarity"] == -1][0]
    assert (best_on["theta"], best_on["rho"], best_on["votes"]) == (90, 40, 128)
    assert (best_off["theta"], best_off["rho"], best_off["votes"]) == (90, 50, 128)
    assert (lines["t"] == 25_000).all()       # the slot's middle
    # the weaker near-duplicates (89°, 41) and (91°, 39) of 57-58 votes are suppressed
    assert lines.size == 2
    for method in ("paper", "robust"):
        pole = detect_poles(lines, PoleConfig(method=method))
        assert pole["t"].tolist() == [50_000]  # the same slot, stamped with its end
        assert pole["width"][0] == pytest.approx(10, abs=1)
        assert pole["offset"][0] == pytest.approx(45, abs=1)


def test_streaming_slots_chunking_pickles():
    ev = np.concatenate([bar_pair_events(40, 50, 0), bar_pair_events(60, 72, 120_000),
                         bar_pair_events(20, 26, 260_000)])
    whole = FrameHough().finish_with(ev)
    # each burst lasts 512 events * 10 µs = 5.12 ms: slots 0, 2 (120 000) and 5 (260 000)
    assert sorted(set(whole["t"].tolist())) == [25_000, 125_000, 275_000]
    rng = np.random.default_rng(0)
    before = ev.copy()
    for _ in range(3):
        fh = FrameHough()
        cuts = np.sort(rng.integers(0, ev.size, 8))
        parts = []
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, ev.size], strict=True):
            # complete up to the next event (closes slots early), or nothing said
            until = int(ev["t"][b]) if b < ev.size and rng.random() < 0.5 else None
            parts.append(fh.process(ev[a:b], until=until))
        parts.append(fh.finish())
        assert np.concatenate(parts).tobytes() == whole.tobytes()
    np.testing.assert_array_equal(ev, before)
    fh = FrameHough()
    first = fh.process(ev[:1000])
    assert not np.shares_memory(first, fh.state.counts)
    clone = pickle.loads(pickle.dumps(fh))
    assert fh.finish_with(ev[1000:]).tobytes() == clone.finish_with(ev[1000:]).tobytes()
    fh.reset()
    assert fh.finish_with(ev).tobytes() == whole.tobytes()


def test_until_closes_a_slot():
    fh = FrameHough()
    assert fh.process(bar_pair_events(), until=49_999).size == 0
    assert fh.process(bar_pair_events()[:0], until=50_000).size > 0
    with pytest.raises(EventkitError, match="complete"):
        fh.process(bar_pair_events(t0=40_000))


def test_rejects_bad_input():
    with pytest.raises(OutOfBoundsError):
        FrameHough().process(make_events([0], [200], [0], [1]))
    with pytest.raises(EventkitError, match="fields"):
        FrameHough().process(np.zeros(3))


@pytest.mark.parametrize(("kw", "name"), [(dict(slot_ms=0), "slot_ms"),
                                          (dict(threshold=0), "threshold"),
                                          (dict(max_lines=0), "max_lines"),
                                          (dict(nms_radius=-1), "nms_radius")])
def test_config_validation(kw, name):
    with pytest.raises(ConfigError, match=name):
        FrameHoughConfig(**kw)

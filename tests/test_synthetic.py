"""Synthetic streams: seeded, sorted, and where they claim to be."""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE
from eventkit.synthetic import line_pixels, moving_edges_with_noise, pole_pair, straight_edge

GENERATORS = {
    "straight_edge": lambda rng: straight_edge(45, 70, n_events=2000, duration_us=10_000,
                                               rng=rng),
    "pole_pair": lambda rng: pole_pair(60, 10, n_events=2000, duration_us=50_000, rng=rng),
    "moving_edges_with_noise": lambda rng: moving_edges_with_noise(5000, rng=rng),
}


@pytest.mark.parametrize("name", list(GENERATORS))
def test_seeded_sorted_and_typed(name):
    make = GENERATORS[name]
    a, b, c = make(3), make(3), make(4)
    assert a.dtype == EVENT_DTYPE
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    assert (np.diff(a["t"]) >= 0).all()
    assert ((a["x"] < 128) & (a["y"] < 128)).all()
    assert set(np.unique(a["p"]).tolist()) <= {0, 1}
    # a Generator works as well as a seed, and is advanced
    gen = np.random.default_rng(3)
    assert make(gen).tobytes() == a.tobytes()
    assert make(gen).tobytes() != a.tobytes()


@pytest.mark.parametrize("theta,rho", [(0, 40), (90, 60), (45, 70), (135, 30), (170, 5)])
def test_straight_edge_lies_on_its_line(theta, rho):
    ev = straight_edge(theta, rho, n_events=500, duration_us=1000, polarity=0, t0_us=7, rng=1)
    s, c = np.sin(np.deg2rad(theta)), np.cos(np.deg2rad(theta))
    r = np.floor(ev["x"].astype(float) * s + ev["y"].astype(float) * c + 0.5)
    assert (r == rho).all()
    assert (ev["p"] == 0).all()
    assert ev["t"].min() >= 7 and ev["t"].max() < 1007
    # the events spread along the line, not just at one pixel
    assert len(np.unique(ev["x"].astype(int) * 128 + ev["y"])) > 20


def test_straight_edge_outside_the_sensor():
    with pytest.raises(EventkitError, match="does not cross"):
        straight_edge(90, 150, n_events=10, duration_us=10)


def test_line_pixels_on_small_sensor():
    x, y = line_pixels(0, 2, width=4, height=4)  # the row y = 2
    assert x.tolist() == [0, 1, 2, 3] and y.tolist() == [2, 2, 2, 2]


def test_pole_pair_edges_polarity_and_motion():
    # Column 40, width 10, moving right at 200 px/s for 0.1 s: the edges start at x = 35 and
    # x = 45 and end 20 px further right. A dark pole moving right: left edge ON, right OFF.
    ev = pole_pair(40, 10, n_events=4000, duration_us=100_000, velocity_px_s=200, rng=5)
    t_s = ev["t"] * 1e-6
    left = ev["p"] == 1
    np.testing.assert_array_less(np.abs(ev["x"][left] - (35 + 200 * t_s[left])), 0.51)
    np.testing.assert_array_less(np.abs(ev["x"][~left] - (45 + 200 * t_s[~left])), 0.51)
    assert 0.4 < left.mean() < 0.6
    # moving left, or a bright pole, swaps the polarities
    back = pole_pair(40, 10, n_events=500, duration_us=10_000, velocity_px_s=-200, rng=5)
    assert (back["p"][back["x"] <= 40] == 0).all()
    bright = pole_pair(40, 10, n_events=500, duration_us=10_000, dark_pole=False, rng=5)
    assert (bright["p"][bright["x"] <= 40] == 0).all()


def test_pole_pair_tilted():
    # theta = 60: both edges are lines x sin60 + y cos60 = rho_c -+ 4, rho_c through
    # (column 64, row 64).
    ev = pole_pair(64, 8, n_events=1000, duration_us=1000, velocity_px_s=0, theta_deg=60,
                   rng=2)
    s, c = np.sin(np.deg2rad(60)), np.cos(np.deg2rad(60))
    r = ev["x"] * s + ev["y"] * c
    centre = 64 * s + 64 * c
    on = ev["p"] == 1
    assert np.abs(r[on] - (centre - 4)).max() <= 0.51 * (s + c)
    assert np.abs(r[~on] - (centre + 4)).max() <= 0.51 * (s + c)


def test_pole_pair_leaving_the_sensor():
    with pytest.raises(EventkitError, match="leaves"):
        pole_pair(120, 10, n_events=100, duration_us=1_000_000, velocity_px_s=500)


def test_moving_edges_rate_and_noise():
    n = 30_000
    ev = moving_edges_with_noise(n, noise_fraction=0.1, rate_hz=300_000, rng=9)
    assert len(ev) == n
    duration = (ev["t"][-1] - ev["t"][0]) * 1e-6
    assert n / duration == pytest.approx(300_000, rel=0.02)
    # Most events sit on a few lines: their pixels are far more concentrated than noise.
    counts = np.bincount(ev["y"].astype(int) * 128 + ev["x"], minlength=128 * 128)
    assert (counts == 0).mean() > 0.2
    noisy = moving_edges_with_noise(n, noise_fraction=1.0, rng=9)
    assert (np.bincount(noisy["y"].astype(int) * 128 + noisy["x"]) > 0).mean() > 0.8
    assert 0.3 < noisy["p"].mean() < 0.7
    with pytest.raises(EventkitError):
        moving_edges_with_noise(10, noise_fraction=1.5)

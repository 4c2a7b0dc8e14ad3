"""The DVS emulator against expectations computed here, independently of its code.

Intensities in these tests stay above the lin-log knee (20 DN = 0.078) unless a test is
about the knee, so the expected log intensity is simply ``ln(255 I)``.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from eventkit.errors import ConfigError, EventkitError
from eventkit.events import EVENT_DTYPE
from recorders.dvs import (
    LUMA_WEIGHTS,
    MAX_LOG_CHANGE,
    DVSConfig,
    DVSEmulator,
    bench,
    log_intensity,
    max_log_change,
    next_step_us,
)

THETA = 0.2


def run(frames, times, config, *, width, height, rng=0, backend="numba", emu=None):
    """Feed every frame; return the concatenated events and the emulator."""
    emu = emu or DVSEmulator(config, width=width, height=height, rng=rng, backend=backend)
    out = [emu.process(f, int(t)) for f, t in zip(frames, times, strict=True)]
    return np.concatenate(out), emu


def clean(**kw) -> DVSConfig:
    return DVSConfig.preset("clean", **kw)


# --- a moving step edge -------------------------------------------------------------------

BRIGHT, DARK = 0.8, 0.2
X0, SPEED = 1.0, 50.0  # edge at column 1.0 at t = 0, moving right at 50 px/s
W, H, FRAME_US = 16, 3, 1000  # 1 kHz frames: the edge moves 0.05 px per frame


def edge_frames(first: float, second: float):
    """Intensity ``first`` left of the edge, ``second`` right of it; pixel = box average.

    Pixel column x covers [x, x + 1); the edge at e(t) = X0 + SPEED t covers the fraction
    c = clip(e - x, 0, 1) of it, so its intensity is linear in t while the edge crosses it.
    """
    n = int(round((W - 1 - X0) / SPEED * 1e6 / FRAME_US)) + 1  # until the edge is at x=15
    times = np.arange(n) * FRAME_US
    x = np.arange(W, dtype=np.float64)
    frames = []
    for t in times:
        c = np.clip(X0 + SPEED * t * 1e-6 - x, 0.0, 1.0)
        row = second + (first - second) * c
        frames.append(np.repeat(row[None, :], H, axis=0))
    return frames, times


@pytest.mark.parametrize("first, second, polarity", [(DARK, BRIGHT, 0), (BRIGHT, DARK, 1)])
def test_moving_edge_polarity_side_and_crossing_times(first, second, polarity):
    # Dark advancing over bright (first=DARK): each pixel it passes goes bright -> dark and
    # fires OFF; bright advancing over dark fires ON.
    frames, times = edge_frames(first, second)
    ev, _ = run(frames, times, clean(), width=W, height=H)
    assert ev.dtype == EVENT_DTYPE
    assert (np.diff(ev["t"]) >= 0).all()
    assert (ev["p"] == polarity).all()
    # ln(0.8 / 0.2) = 1.386 = 6.93 thresholds: 6 events per pixel the edge fully crossed
    # (columns 1..14; column 0 is covered from the start, column 15 is where it stops).
    n_per_pixel = math.floor(math.log(BRIGHT / DARK) / THETA)
    counts = np.zeros((H, W), int)
    np.add.at(counts, (ev["y"], ev["x"]), 1)
    expected = np.zeros((H, W), int)
    expected[:, 1:15] = n_per_pixel
    np.testing.assert_array_equal(counts, expected)
    # The edge is at the pixel when it fires: e(t) within [x, x + 1 + one frame's motion].
    e = X0 + SPEED * ev["t"] * 1e-6
    assert (e >= ev["x"] - 1e-9).all() and (e <= ev["x"] + 1 + SPEED * FRAME_US * 1e-6).all()
    sampled = np.log(255.0 * np.array([f[0] for f in frames]))  # (frames, W) log intensity
    start = math.log(255.0 * second)
    sign = 1 if polarity else -1
    worst = 0.0
    for y in range(H):
        for x in range(1, 15):
            mine = np.sort(ev["t"][(ev["x"] == x) & (ev["y"] == y)])
            for k, t in enumerate(mine, start=1):
                level = start + sign * k * THETA
                # the frame interval (t_j-1, t_j] in which the sampled signal crossed
                past = sign * (sampled[:, x] - level) >= 0
                j = int(np.argmax(past))
                assert times[j - 1] < t <= times[j]
                # analytical: the edge's position when the pixel's intensity hit the level
                c = (second - math.exp(level) / 255.0) / (second - first)
                t_exact = (x + c - X0) / SPEED * 1e6
                worst = max(worst, abs(t - t_exact))
    # Linear interpolation of ln I between frames 0.05 px apart: |d2 lnI/dc2| <= 9 px^-2
    # and |d lnI/dc| >= 0.75 px^-1 here, so the time error is at most
    # 9 * 0.05**2 / 8 / 0.75 px = 0.00375 px = 75 us (plus 0.5 us of rounding).
    assert worst <= 76.0


# --- event counts -----------------------------------------------------------------------


def ramp(i0: float, change: float, n_steps: int, *, shape=(8, 8), dt=1000):
    """Uniform frames whose log intensity goes from ln(255 i0) by ``change`` in equal steps."""
    times = np.arange(n_steps + 1) * dt
    frames = [np.full(shape, i0 * math.exp(change * k / n_steps)) for k in range(n_steps + 1)]
    return frames, times


@pytest.mark.parametrize("change, n_on, n_off", [
    (1.0 + 1e-6, 5, 0), (1.0 - 1e-6, 4, 0), (-(1.0 + 1e-6), 0, 5), (2.3, 11, 0),
])
@pytest.mark.parametrize("n_steps", [1, 10])
def test_count_is_floor_of_log_change_over_threshold(change, n_on, n_off, n_steps):
    # floor(1.0 / 0.2) = 5. A change of exactly n thresholds is a tie that floating-point
    # rounding decides, so the ramps stop 1e-6 above or below it. n_steps = 1: all events of
    # a pixel within one frame interval; 10: spread over several.
    i0 = 0.09 if change > 0 else 0.8  # stays in the log part (> 20 DN) and <= 1
    frames, times = ramp(i0, change, n_steps)
    ev, _ = run(frames, times, clean(), width=8, height=8)
    for p, n in ((1, n_on), (0, n_off)):
        counts = np.zeros((8, 8), int)
        sel = ev["p"] == p
        np.add.at(counts, (ev["y"][sel], ev["x"][sel]), 1)
        assert (counts == n).all()


def test_count_with_threshold_mismatch():
    size, change = 64, 1.0
    cfg = clean(threshold_sigma=0.03)
    frames, times = ramp(0.2, change, 1, shape=(size, size))
    ev, emu = run(frames, times, cfg, width=size, height=size, rng=1)
    th = emu.state.theta_on
    # the thresholds are N(0.2, 0.03), ON and OFF independent
    assert abs(th.mean() - 0.2) < 4 * 0.03 / size and abs(th.std() - 0.03) < 0.003
    assert abs(np.corrcoef(th.ravel(), emu.state.theta_off.ravel())[0, 1]) < 4 / size
    counts = np.zeros((size, size), int)
    np.add.at(counts, (ev["y"], ev["x"]), 1)
    # reference = first frame: exactly floor(change / theta) per pixel (away from ties)
    ratio = change / th
    clear = np.abs(ratio - np.round(ratio)) > 1e-9
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(counts[clear], np.floor(ratio[clear]))
    # Random initial reference, uniform in [0, theta): count = floor(U + change / theta),
    # whose mean is change / theta exactly and variance <= 1/4. Over 4096 pixels the mean
    # count has a standard error <= 0.5 / 64 = 0.008; tolerance 4 of them.
    cfg = clean(threshold_sigma=0.03, random_initial_reference=True)
    ev, emu = run(frames, times, cfg, width=size, height=size, rng=2)
    expected = (change / emu.state.theta_on).mean()
    assert abs(len(ev) / size**2 - expected) < 4 * 0.5 / size
    # ... which is change/theta = 5 up to Jensen's (1 + sigma^2/theta^2) = 1.0225
    assert abs(expected / (change / THETA) - 1.0225) < 0.01


def test_lin_log_knee():
    # Below 20 DN the response is linear: ln(20)/20 per DN. 5 -> 15 DN is 1.498 = 7.49
    # thresholds; 100 -> 150 DN (log part) is ln(1.5) = 0.405 = 2.03 thresholds.
    frames = [np.array([[5, 100]], np.uint8), np.array([[15, 150]], np.uint8)]
    ev, _ = run(frames, [0, 1000], clean(), width=2, height=1)
    assert (ev["x"] == 0).sum() == math.floor(10 * math.log(20) / 20 / THETA) == 7
    assert (ev["x"] == 1).sum() == math.floor(math.log(1.5) / THETA) == 2


# --- interpolated timing ----------------------------------------------------------------


def test_linear_ramp_gives_the_analytical_crossing_times():
    # One frame interval of 10 ms, a different log change per pixel: the k-th event is
    # where the interpolated ln I crosses k thresholds, t0 + k theta / change * dt.
    changes = np.array([0.25, 0.5, 0.9, 1.3, 2.1, -0.45, -1.1])
    t0, dt = 123_456, 10_000
    i0 = np.where(changes > 0, 0.1, 0.9)
    frames = [i0[None, :], (i0 * np.exp(changes))[None, :]]
    ev, _ = run(frames, [t0, t0 + dt], clean(), width=len(changes), height=1)
    for x, change in enumerate(changes):
        mine = ev[ev["x"] == x]
        n = math.floor(abs(change) / THETA)
        assert len(mine) == n
        assert (mine["p"] == (change > 0)).all()
        exact = t0 + np.arange(1, n + 1) * THETA / abs(change) * dt
        assert np.abs(mine["t"] - exact).max() <= 1.0
    assert (ev["t"] > t0).all() and (ev["t"] <= t0 + dt).all()


# --- refractory period, leak, shot noise ------------------------------------------------


def test_refractory_period_drops_crossings():
    # ln I rises by 2.05 in 1000 us: a crossing every 0.2 / 2.05 ms = 97.56 us.
    step = THETA / 2.05 * 1000
    frames = [np.array([[0.1]]), np.array([[0.1 * math.exp(2.05)]])]
    ev, _ = run(frames, [0, 1000], clean(), width=1, height=1)
    assert ev["t"].tolist() == [math.floor(k * step + 0.5) for k in range(1, 11)]
    # 300 us refractory: fire at 97.6 (the reference is ln I there, D = 0); until 397.6 the
    # crossings are dropped while D rises to 0.615, past the threshold, so the pixel fires
    # at its release, 397.6, and again at 697.6 and 997.6. Released at 1297.6 with
    # D = 2.05 * (100 - 97.56) / 1000 = 0.005; a static frame adds nothing; +0.25 in the
    # next frame crosses 0.2 after (0.2 - 0.005) / 0.25 = 0.78 of it: 2780.
    frames += [frames[-1], np.array([[0.1 * math.exp(2.05 + 0.25)]])]
    ev, emu = run(frames, [0, 1000, 2000, 3000], clean(refractory_us=300), width=1, height=1)
    assert ev["t"].tolist() == [98, 398, 698, 998, 2780]
    assert (ev["p"] == 1).all()
    assert emu.state.blind_until[0, 0] == pytest.approx(2780 + 300, abs=1e-6)
    # a refractory period that outlasts a frame interval: D follows the input across it
    emu = DVSEmulator(clean(refractory_us=2500), width=1, height=1)
    ev = [emu.process(np.array([[0.1 * math.exp(v)]]), t)
          for v, t in ((0.0, 0), (0.3, 1000), (0.35, 2000), (0.65, 3000), (0.65, 4000))]
    # 0.2 at 666.7; then blind until 3166.7 while D goes to 0.1 + 0.05 + 0.3 = 0.45; at
    # 3000 D = 0.45 but still blind; released at 3166.7 with D = 0.45: fires then.
    assert [e["t"].tolist() for e in ev] == [[], [667], [], [], [3167]]


def test_refractory_drops_shot_noise_too():
    cfg = clean(shot_noise_rate_hz=2000.0)
    frames = [np.full((8, 8), 0.5)] * 11
    times = np.arange(11) * 1000
    free, _ = run(frames, times, cfg, width=8, height=8, rng=3)
    blind, _ = run(frames, times, clean(shot_noise_rate_hz=2000.0, refractory_us=1000),
                   width=8, height=8, rng=3)
    assert len(blind) < 0.7 * len(free)
    for y in range(8):
        for x in range(8):
            t = blind["t"][(blind["x"] == x) & (blind["y"] == y)]
            assert (np.diff(t) >= 999).all()  # rounded times of events >= 1000 us apart


def test_leak_rate_matches_config():
    # Static scene, 64x64 pixels, leak 1 Hz with log-normal mismatch, 2 s. With the
    # random initial reference a pixel's count is floor(U + rate T) (U uniform): mean
    # rate T, variance <= 1/4, so the total has a standard deviation <= 0.5 * 64 = 32 around
    # sum(rate) T; tolerance 4 of them (1.5 %).
    size, T = 64, 2.0
    cfg = clean(leak_rate_hz=1.0, leak_rate_sigma_decades=0.1, random_initial_reference=True,
                threshold_sigma=0.03)
    frames = [np.full((size, size), 0.5)] * 201
    ev, emu = run(frames, np.arange(201) * 10_000, cfg, width=size, height=size, rng=4)
    rates = emu.state.leak_rate_hz
    assert abs(np.log10(rates).std() - 0.1) < 0.005 and abs(np.median(rates) - 1.0) < 0.02
    assert (ev["p"] == 1).all()
    assert abs(len(ev) - rates.sum() * T) < 4 * 0.5 * size


def test_default_leak_rate_on_a_dvs128():
    # The realistic defaults without shot noise: 0.01 Hz per pixel, 16384 pixels, 20 s.
    # Expected sum(rate) * T = 16384 * 0.01 * 1.027 * 20 = 3365; tolerance 4 * 0.5 * 128.
    cfg = DVSConfig.preset("realistic", shot_noise_rate_hz=0.0)
    frames = [np.full((128, 128), 0.5)] * 201
    ev, emu = run(frames, np.arange(201) * 100_000, cfg, width=128, height=128, rng=5)
    assert abs(len(ev) - emu.state.leak_rate_hz.sum() * 20.0) < 4 * 0.5 * 128
    assert (ev["p"] == 1).all()


def test_shot_noise_rate_polarity_and_poisson_statistics():
    # 2 Hz per pixel, 4096 pixels, 1 s: 8192 events expected, Poisson: standard deviation
    # 90.5, tolerance 4 of them. ON fraction 1/2 +- 4 * sqrt(1/4 / 8192) = 0.022. Per-pixel
    # counts Poisson(2): variance / mean = 1 +- 4 * sqrt(2 / 4096) = 0.09.
    size = 64
    cfg = clean(shot_noise_rate_hz=2.0)
    frames = [np.full((size, size), 0.5)] * 101
    times = np.arange(101) * 10_000
    ev, _ = run(frames, times, cfg, width=size, height=size, rng=6)
    n = len(ev)
    assert abs(n - 8192) < 4 * math.sqrt(8192)
    assert abs(ev["p"].mean() - 0.5) < 4 * math.sqrt(0.25 / n)
    counts = np.bincount(ev["y"].astype(int) * size + ev["x"], minlength=size**2)
    assert abs(counts.var() / counts.mean() - 1.0) < 4 * math.sqrt(2 / size**2)
    # uniform in time: each tenth of the second holds a tenth, +- 4 sigma
    per_tenth = np.bincount((ev["t"] - 1) // 100_000, minlength=10)
    assert np.abs(per_tenth - n / 10).max() < 4 * math.sqrt(n / 10)


def test_low_pass_filter_follows_v2e_with_an_exact_step():
    # Step 100 -> 200 DN: after one 1 ms frame the filtered log moves by the fraction
    # 1 - exp(-dt 2 pi f), f = 300 Hz * (200 + 20) / 275 at the new intensity.
    cfg = clean(cutoff_hz=300.0)
    emu = DVSEmulator(cfg, width=2, height=1)
    emu.process(np.array([[100, 5]], np.uint8), 0)
    emu.process(np.array([[200, 10]], np.uint8), 1000)
    got = emu.state.log_intensity[0]
    for x, (a, b) in enumerate(((100, 200), (5, 10))):
        la = math.log(a) if a > 20 else a * math.log(20) / 20
        lb = math.log(b) if b > 20 else b * math.log(20) / 20
        frac = 1 - math.exp(-1e-3 * 2 * math.pi * 300 * (b + 20) / 275)
        assert got[x] == pytest.approx(la + frac * (lb - la), rel=1e-12)
    # the dark pixel is slower (cutoff 300 * 30/275 = 33 Hz) than the bright one (240 Hz)
    assert frac < 0.2 < 1 - math.exp(-1e-3 * 2 * math.pi * 240)
    # disabled: the log intensity jumps
    emu = DVSEmulator(clean(), width=2, height=1)
    emu.process(np.array([[100, 5]], np.uint8), 0)
    emu.process(np.array([[200, 10]], np.uint8), 1000)
    np.testing.assert_allclose(emu.state.log_intensity[0],
                               [math.log(200), 10 * math.log(20) / 20], rtol=1e-14)


# --- determinism, reference implementation, state --------------------------------------


def noisy(**kw) -> DVSConfig:
    """Every non-ideality on, with rates high enough to matter in a few frames."""
    base = dict(leak_rate_hz=20.0, shot_noise_rate_hz=50.0, threshold_sigma=0.05)
    base.update(kw)
    return DVSConfig.preset("realistic", **base)


def random_sequence(seed: int, *, n: int = 30, width: int = 20, height: int = 12):
    """Random-walk uint8 frames at irregular times (100-3000 us apart)."""
    g = np.random.default_rng(seed)
    img = g.integers(30, 220, size=(height, width)).astype(np.float64)
    frames, times, t = [], [], int(g.integers(0, 10**6))
    for _ in range(n):
        img = np.clip(img + g.normal(0, 25, size=img.shape), 0, 255)
        frames.append(img.astype(np.uint8))
        times.append(t)
        t += int(g.integers(100, 3000))
    return frames, times


def test_same_seed_same_events_different_seed_different_noise():
    frames, times = random_sequence(7)
    kw = dict(width=20, height=12)
    a, _ = run(frames, times, noisy(), rng=11, **kw)
    b, _ = run(frames, times, noisy(), rng=11, **kw)
    c, _ = run(frames, times, noisy(), rng=12, **kw)
    assert len(a) > 100
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    # A Generator is copied, not consumed: the same generator state gives the same events.
    g = np.random.default_rng(11)
    before = g.bit_generator.state
    d, _ = run(frames, times, noisy(), rng=g, **kw)
    assert g.bit_generator.state == before
    assert d.tobytes() == a.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("config", [noisy(), noisy(refractory_us=0), clean()],
                         ids=["noisy", "noisy-no-refractory", "clean"])
def test_numba_kernel_equals_python_reference(seed, config):
    frames, times = random_sequence(seed)
    kw = dict(width=20, height=12, rng=seed)
    fast, emu_f = run(frames, times, config, backend="numba", **kw)
    ref, emu_r = run(frames, times, config, backend="python", **kw)
    assert len(fast) > 0
    assert fast.tobytes() == ref.tobytes()
    for name in ("delta", "blind_until", "log_intensity"):
        assert getattr(emu_f.state, name).tobytes() == getattr(emu_r.state, name).tobytes()


def test_pickle_mid_sequence_continues_identically():
    frames, times = random_sequence(8, n=40)
    kw = dict(width=20, height=12, rng=3)
    whole, _ = run(frames, times, noisy(), **kw)
    emu = DVSEmulator(noisy(), **kw)
    first, _ = run(frames[:17], times[:17], None, width=20, height=12, emu=emu)
    clone = pickle.loads(pickle.dumps(emu))
    state_clone = pickle.loads(pickle.dumps(emu.state))
    rest, _ = run(frames[17:], times[17:], None, width=20, height=12, emu=emu)
    rest2, _ = run(frames[17:], times[17:], None, width=20, height=12, emu=clone)
    other = DVSEmulator(noisy(), **kw)
    other.state = state_clone
    rest3, _ = run(frames[17:], times[17:], None, width=20, height=12, emu=other)
    assert np.concatenate([first, rest]).tobytes() == whole.tobytes()
    assert rest.tobytes() == rest2.tobytes() == rest3.tobytes()


def test_reset_is_the_same_as_building_anew():
    frames, times = random_sequence(9, n=10)
    kw = dict(width=20, height=12, rng=5)
    fresh, _ = run(frames, times, noisy(), **kw)
    emu = DVSEmulator(noisy(), **kw)
    run(frames, times, None, width=20, height=12, emu=emu)
    emu.reset()
    again, _ = run(frames, times, None, width=20, height=12, emu=emu)
    assert again.tobytes() == fresh.tobytes()
    # reset(first_frame, t) is the first process call
    emu.reset(frames[0], times[0])
    tail, _ = run(frames[1:], times[1:], None, width=20, height=12, emu=emu)
    assert tail.tobytes() == fresh.tobytes()


def test_process_leaves_input_alone_and_returns_fresh_arrays():
    frames, times = random_sequence(10, n=5)
    copies = [f.copy() for f in frames]
    emu = DVSEmulator(noisy(), width=20, height=12, rng=0)
    outs = [emu.process(f, t) for f, t in zip(frames, times, strict=True)]
    assert all(np.array_equal(a, b) for a, b in zip(frames, copies, strict=True))
    st = emu.state
    for out in outs:
        for arr in (st.delta, st.blind_until, st.log_intensity, st.theta_on):
            assert not np.shares_memory(out, arr)
    assert emu.finish().dtype == EVENT_DTYPE and len(emu.finish()) == 0


def test_rgb_is_converted_to_luma():
    g = np.random.default_rng(0)
    rgb = [g.integers(0, 256, size=(6, 5, 3), dtype=np.uint8) for _ in range(4)]
    grey = [(f.astype(np.float64) @ np.array(LUMA_WEIGHTS)) / 255.0 for f in rgb]
    times = [0, 700, 1900, 2500]
    a, _ = run(rgb, times, clean(), width=5, height=6)
    b, _ = run(grey, times, clean(), width=5, height=6)
    assert len(a) > 0 and a.tobytes() == b.tobytes()
    # equal channels: the luma is that value (the weights sum to 1)
    f = np.full((6, 5, 3), 77, np.uint8)
    assert np.allclose(log_intensity(f), math.log(77))


# --- adaptive sampling ------------------------------------------------------------------


def test_max_log_change_on_hand_made_frames():
    a = np.full((4, 4), 0.5)
    assert max_log_change(a, a) == 0.0
    b = a.copy()
    b[2, 3] = 0.5 * math.exp(0.07)
    b[0, 0] = 0.5 * math.exp(-0.05)
    assert max_log_change(a, b) == pytest.approx(0.07, abs=1e-12)
    assert max_log_change(b, a) == pytest.approx(0.07, abs=1e-12)
    assert max_log_change(a, b) <= MAX_LOG_CHANGE < 2 * THETA
    # in the linear part: 10 -> 12 DN is 2 ln(20)/20 = 0.2996
    c = np.full((2, 2), 10, np.uint8)
    d = c.copy()
    d[1, 1] = 12
    assert max_log_change(c, d) == pytest.approx(2 * math.log(20) / 20, rel=1e-12)
    # the recorder's loop: halve the step until the bound holds
    e = np.full((4, 4), 0.2)
    change = [max_log_change(e, e * math.exp(0.7 * s)) for s in (1, 0.5, 0.25, 0.125)]
    assert [c > MAX_LOG_CHANGE for c in change] == [True, True, True, False]
    assert next_step_us(0.05, 2000) == 4000 and next_step_us(0.4, 2000, min_dt_us=100) == 500
    assert next_step_us(0.4, 2000) == 500 and next_step_us(10.0, 2000) == 500
    with pytest.raises(EventkitError, match="frame_b"):
        max_log_change(a, np.full((4, 5), 0.5))


def test_adaptive_steps_keep_timing_accurate():
    # A pixel brightening linearly in time, I = 0.1 + 10 t (t in s), so ln I is concave and
    # interpolating it between frames delays the events. Steps picked by the halving rule
    # (start at 8 ms, halve until max_log_change <= 0.1) bound that delay: with a change
    # delta <= 0.1 per step, ln I = ln(a + b t) deviates from its chord by at most
    # delta^2 / 8, which at slope 10 / I ln/s is a delay of delta^2 / 8 * I / 10 s.
    def frame(t_us):
        return np.array([[0.1 + 10.0 * t_us * 1e-6]])

    def crossings(picker):
        emu = DVSEmulator(clean(), width=1, height=1)
        t, events, last = 0, [emu.process(frame(0), 0)], frame(0)
        while t < 80_000:
            t += min(picker(last, t), 80_000 - t)
            last = frame(t)
            events.append(emu.process(last, t))
        return np.concatenate(events)

    def halving(last, t):
        step = 8000
        while max_log_change(last, frame(t + step)) > MAX_LOG_CHANGE and step > 250:
            step //= 2
        return step

    ev = crossings(halving)
    n = math.floor(math.log(9.0) / THETA)  # 0.1 -> 0.9
    assert len(ev) == n and (ev["p"] == 1).all()
    level = 0.1 * np.exp(THETA * np.arange(1, n + 1))
    exact = (level - 0.1) / 10.0 * 1e6
    late = ev["t"] - exact
    assert (late >= -1).all()
    assert (late <= MAX_LOG_CHANGE**2 / 8 * level / 10.0 * 1e6 + 1).all()
    # fixed 8 ms steps: the early events come far later than that
    fixed = crossings(lambda last, t: 8000)
    assert (fixed["t"] - exact)[0] > 5 * late.max()


# --- input validation -------------------------------------------------------------------


@pytest.mark.parametrize("frame, match", [
    (np.zeros((3, 3)), "expected \\(5, 4\\)"),
    (np.zeros((4, 5)), "transposed"),
    (np.zeros((5, 4, 4), np.uint8), "alpha"),
    (np.full((5, 4), 1.5), "in \\[0, 1\\]"),
    (np.full((5, 4), np.nan), "NaN"),
    (np.zeros((5, 4), np.int16), "dtype int16"),
    ([[0.0] * 4] * 5, "NumPy array"),
])
def test_bad_frames_are_rejected(frame, match):
    emu = DVSEmulator(clean(), width=4, height=5)
    with pytest.raises(EventkitError, match=match):
        emu.process(frame, 0)


def test_bad_times_are_rejected():
    emu = DVSEmulator(clean(), width=2, height=2)
    f = np.zeros((2, 2))
    with pytest.raises(EventkitError, match="integer number of microseconds"):
        emu.process(f, 1.5)
    emu.process(f, 10)
    with pytest.raises(EventkitError, match="strictly increase"):
        emu.process(f, 10)
    with pytest.raises(EventkitError, match="strictly increase"):
        emu.process(f, 5)
    with pytest.raises(EventkitError, match="both"):
        emu.reset(f)


@pytest.mark.parametrize("kw, match", [
    (dict(threshold_on=0.0), "threshold_on"),
    (dict(threshold_sigma=-0.1), "threshold_sigma"),
    (dict(lin_log_dn=1.0), "lin_log_dn"),
    (dict(refractory_us=0.5), "refractory_us"),
    (dict(cutoff_hz=float("nan")), "cutoff_hz"),
    (dict(threshold_on=0.005), "threshold_min"),
    (dict(no_such_field=1), "no_such_field"),
])
def test_bad_configs_are_rejected(kw, match):
    with pytest.raises(ConfigError, match=match):
        DVSConfig.preset("realistic", **kw)


def test_presets():
    with pytest.raises(ConfigError, match="known: clean, realistic"):
        DVSConfig.preset("noisy")
    c = DVSConfig.preset("clean")
    assert (c.threshold_sigma, c.cutoff_hz, c.leak_rate_hz, c.shot_noise_rate_hz,
            c.refractory_us) == (0.0, 0.0, 0.0, 0.0, 0)
    r = DVSConfig.preset("realistic")
    assert r == DVSConfig()
    assert (r.threshold_on, r.threshold_off, r.threshold_sigma, r.cutoff_hz, r.leak_rate_hz,
            r.shot_noise_rate_hz, r.refractory_us) == (0.2, 0.2, 0.03, 300.0, 0.01, 0.001, 500)
    with pytest.raises(ConfigError, match="rng"):
        DVSEmulator(c, rng="seed")


def test_bench_rows():
    rows = bench(n_frames=5, size=32)
    assert [r["preset"] for r in rows] == ["clean", "realistic"]
    assert all(r["benchmark"] == "dvs" and r["frames_per_s"] > 0 and r["events_per_s"] >= 0
               for r in rows)


# --- helpers of the recorder's frame clock, and going back a frame --------------------------

def test_percentile_is_numpys_bit_for_bit():
    from recorders.dvs import percentile

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 7, 100, 16384):
        for _ in range(20):
            v = np.abs(rng.standard_normal(n)) * rng.choice([1e-3, 1.0, 50.0])
            if n > 3:
                v[rng.integers(0, n, n // 3)] = 0.0  # ties, as static pixels give
            for q in (0.0, 1.0, 50.0, 90.0, 99.0, 99.9, 100.0, float(rng.uniform(0, 100))):
                assert percentile(v, q) == float(np.percentile(v, q)), (n, q)
    v = rng.random(50)
    before = v.copy()
    percentile(v, 99.0)
    assert np.array_equal(v, before)  # the input is not partitioned in place
    with pytest.raises(EventkitError):
        percentile(np.array([]), 50.0)
    with pytest.raises(EventkitError):
        percentile(v, 101.0)


def test_input_log_intensity_is_the_frames_lin_log():
    emu = DVSEmulator(clean(), width=4, height=3, rng=0)
    assert emu.input_log_intensity is None
    frame = np.linspace(0.01, 1.0, 12).reshape(3, 4)
    emu.process(frame, 0)
    x = emu.input_log_intensity
    assert np.array_equal(x, log_intensity(frame)) and not x.flags.writeable
    emu.reset()
    assert emu.input_log_intensity is None


@pytest.mark.parametrize("preset", ["clean", "realistic"])
def test_snapshot_and_restore_undo_frames(preset):
    """Frames processed after a snapshot are undone by restore: processing other frames and
    then the original ones again gives the original events and state, noise included."""
    rng = np.random.default_rng(1)
    frames = [rng.uniform(0.1, 1.0, (16, 16)) for _ in range(8)]
    cfg = DVSConfig.preset(preset, shot_noise_rate_hz=50.0 if preset == "realistic" else 0.0)
    emu = DVSEmulator(cfg, width=16, height=16, rng=3)
    ref = DVSEmulator(cfg, width=16, height=16, rng=3)
    for k in range(4):
        emu.process(frames[k], 1000 * k)
        ref.process(frames[k], 1000 * k)
    snap = emu.snapshot()
    for k in range(4, 6):  # a detour of other frames
        emu.process(frames[7 - k], 1000 * k + 500)
    emu.restore(snap)
    for k in range(4, 8):
        a, b = emu.process(frames[k], 1000 * k), ref.process(frames[k], 1000 * k)
        assert a.tobytes() == b.tobytes()
    for name in ("delta", "blind_until", "log_intensity"):
        assert np.array_equal(getattr(emu.state, name), getattr(ref.state, name))
    assert emu.state.n_events == ref.state.n_events > 0
    emu.restore(snap)  # a snapshot stays usable
    assert emu.state.t_prev == 3000

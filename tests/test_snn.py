"""The Hough network: hand-computed cases, fast kernel == reference, the stage contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eventkit.errors import (
    ConfigError,
    EventkitError,
    NonMonotonicTimestampsError,
    OutOfBoundsError,
)
from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, make_events
from eventkit.perception import snn as snn_mod
from eventkit.perception.snn import HoughSNN, SNNConfig, hough_reference
from eventkit.synthetic import moving_edges_with_noise, pole_pair, straight_edge


def rho_of(x: int, y: int, theta: int) -> int:
    """docs/snn.md's rule, written out once more for the hand-computed cases."""
    return math.floor(x * np.sin(np.deg2rad(theta)) + y * np.cos(np.deg2rad(theta)) + 0.5)


def burst(n: int, *, x: int = 40, y: int = 0, p: int = 1, t0: int = 0, dt: int = 0):
    """``n`` events at one pixel, ``dt`` µs apart."""
    return make_events(t0 + dt * np.arange(n), [x] * n, [y] * n, [p] * n)


# --- hand-computed cases ------------------------------------------------------------------
#
# Pixel (40, 0) maps to rho(theta) = floor(40 sin(theta) + 0.5): theta = 0 gives rho = 0 (no
# neuron), theta = 1..179 give rho = 1..40. Between neighbouring angles rho changes by at
# most 40 * (pi / 180) * 3 < 2.1 over 3 degrees, so rows theta + 1..theta + 3 of this pixel
# always lie inside the 7x7 reset neighbourhood of row theta's neuron.

FIRED_1_MOD_4 = list(range(1, 180, 4))  # 1, 5, ..., 177: 45 angles


def test_39_inputs_do_not_fire_and_charge_every_neuron_of_the_pixel():
    snn = HoughSNN()
    assert len(snn.process(burst(39))) == 0
    v = snn.potentials()
    expected = np.zeros((180, 180))
    for th in range(1, 180):
        expected[th, rho_of(40, 0, th) - 1] = 39.0
    np.testing.assert_array_equal(v, expected)


def test_40_inputs_in_one_microsecond_fire_every_fourth_angle():
    # Events 1..39 charge each of the 179 neurons to 39. Event 40, theta in order:
    # theta=1 reaches 40 and fires; the reset clears rows 0..4 around rho(1), so rows 2, 3, 4
    # get this event's input after the reset and sit at 1. theta=5 was not reset: it reaches
    # 40, fires and clears rows 2..8 (so rows 2..4 go back to 0, rows 6..8 then get 1), and so
    # on: theta = 1, 5, 9, ..., 177 fire (45 spikes, all ON, all at t=0). After 177 fires,
    # rows 178 and 179 are reset and get the input: they end at 1, every other neuron at 0.
    events = burst(40)
    snn = HoughSNN()
    spikes = snn.process(events)
    assert spikes.dtype == SPIKE_DTYPE
    assert spikes["theta"].tolist() == FIRED_1_MOD_4
    assert spikes["rho"].tolist() == [rho_of(40, 0, th) for th in FIRED_1_MOD_4]
    assert (spikes["polarity"] == 1).all() and (spikes["t"] == 0).all()
    v = snn.potentials()
    expected = np.zeros((180, 180))
    expected[178, rho_of(40, 0, 178) - 1] = 1.0  # rho(178) = rho(179) = 1
    expected[179, rho_of(40, 0, 179) - 1] = 1.0
    np.testing.assert_array_equal(v, expected)
    ref_spikes, ref_v = hough_reference(events, return_potentials=True)
    assert ref_spikes.tobytes() == spikes.tobytes()
    np.testing.assert_array_equal(ref_v, expected)


def test_off_inputs_fire_negative_spikes():
    spikes = HoughSNN().process(burst(40, p=0))
    assert spikes["theta"].tolist() == FIRED_1_MOD_4
    assert (spikes["polarity"] == -1).all()


def test_decay_prevents_firing():
    # 41 inputs 100 us apart: each gap leaks 0.3/ms * 0.1 ms = 0.03, so after the last one
    # |v| = 41 - 40 * 0.03 = 39.8 < 40 (in units of 1/10,000: 410,000 - 40 * 300 = 398,000).
    snn = HoughSNN()
    assert len(snn.process(burst(41, dt=100))) == 0
    v = snn.potentials()
    assert v[90, rho_of(40, 0, 90) - 1] == pytest.approx(39.8, abs=1e-12)
    assert np.count_nonzero(v) == 179
    # One more millisecond of leak: 39.8 - 0.3 = 39.5; 200 ms later, nothing is left.
    last = 4000
    assert snn.potentials(last + 1000)[90, 39] == pytest.approx(39.5, abs=1e-12)
    assert not snn.potentials(last + 200_000).any()


def test_42nd_input_fires_despite_decay():
    # 42 - 41 * 0.03 = 40.77 >= 40 (420,000 - 12,300 = 407,700 units): fires at t = 4100.
    spikes = HoughSNN().process(burst(42, dt=100))
    assert spikes["theta"].tolist() == FIRED_1_MOD_4
    assert (spikes["t"] == 4100).all()


def test_reaching_the_threshold_exactly_fires():
    # decay 0.25/ms, 100 us apart: 0.025 per gap, so 41 - 40 * 0.025 = 40 exactly. Units of
    # 1/4000: input 4000, leak 1 per us, threshold 160,000 = 41 * 4000 - 40 * 100.
    cfg = SNNConfig(decay_per_ms=0.25)
    assert cfg.integer_units() == (4000, 1, 160_000)
    spikes = HoughSNN(cfg).process(burst(41, dt=100))
    assert spikes["theta"].tolist() == FIRED_1_MOD_4
    assert spikes.tobytes() == hough_reference(burst(41, dt=100), cfg).tobytes()
    assert len(HoughSNN(cfg).process(burst(40, dt=100))) == 0


def test_refractory_neurons_ignore_input():
    # Batch 1 (40 inputs at t=0) fires theta = 1, 5, ..., 177 as above and leaves rows 178 and
    # 179 at 1. Batch 2: 40 inputs at t=500.
    # - refractory 0: the fired neurons are at 0 like their neighbours, rows 178/179 at
    #   1 - 0.15 = 0.85 reach only 39.85 before the 40th input; theta=1 fires first again,
    #   so the same 45 angles fire.
    # - refractory 1000 us: theta = 1, 5, ... ignore batch 2; theta=2 is the first row to
    #   reach 40, then 6, 10, ..., 174; row 178 has 0.85 + 40 = 40.85 and fires too:
    #   theta = 2, 6, ..., 178.
    # - refractory 500 us: batch 2 comes exactly when the period ends, and is accepted.
    events = np.concatenate([burst(40), burst(40, t0=500)])
    for refractory, second in ((0, FIRED_1_MOD_4), (1000, list(range(2, 180, 4))),
                               (500, FIRED_1_MOD_4)):
        cfg = SNNConfig(refractory_us=refractory)
        spikes = HoughSNN(cfg).process(events)
        assert spikes["theta"][:45].tolist() == FIRED_1_MOD_4
        assert spikes["theta"][45:].tolist() == second, refractory
        assert (spikes["t"][45:] == 500).all()
        assert spikes.tobytes() == hough_reference(events, cfg).tobytes()


def test_no_inhibition_resets_only_the_neuron_that_fired():
    spikes = HoughSNN(SNNConfig(inhibition=0)).process(burst(40))
    assert spikes["theta"].tolist() == list(range(1, 180))


# --- straight edges fire at their neuron ---------------------------------------------------


@pytest.mark.parametrize("theta,rho", [(0, 40), (90, 60), (45, 70), (135, 30), (20, 100)])
@pytest.mark.parametrize("polarity", [1, 0])
def test_straight_edge_fires_at_its_neuron(theta, rho, polarity):
    events = straight_edge(theta, rho, n_events=3000, duration_us=30_000, polarity=polarity,
                           rng=7)
    spikes = HoughSNN().process(events)
    assert len(spikes) >= 10
    first = spikes[0]
    assert abs(int(first["theta"]) - theta) <= 1 and abs(int(first["rho"]) - rho) <= 1
    pairs, counts = np.unique(np.stack([spikes["theta"], spikes["rho"]]), axis=1,
                              return_counts=True)
    best_theta, best_rho = pairs[:, np.argmax(counts)]
    assert abs(int(best_theta) - theta) <= 1 and abs(int(best_rho) - rho) <= 1
    assert (spikes["polarity"] == (1 if polarity else -1)).all()


# --- fast kernel == reference -----------------------------------------------------------------


def random_stream(n: int, seed: int) -> np.ndarray:
    """Uniform random pixels, mostly ON, dense in time (many equal timestamps)."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, n // 4, n))
    return make_events(t, rng.integers(0, 128, n), rng.integers(0, 128, n), rng.random(n) < 0.8)


def duplicated_edges(seed: int) -> np.ndarray:
    """Two crossing edges where every event comes 1-3 times with the same timestamp."""
    a = straight_edge(30, 50, n_events=600, duration_us=8000, rng=seed)
    b = straight_edge(120, 20, n_events=600, duration_us=8000, polarity=0, rng=seed + 1)
    ev = np.concatenate([a, b])
    ev = ev[np.argsort(ev["t"], kind="stable")]
    reps = np.random.default_rng(seed).integers(1, 4, ev.shape[0])
    return np.repeat(ev, reps)


CASES = {
    "random, threshold 12.5": (lambda: random_stream(2500, 1), SNNConfig(threshold=12.5)),
    "moving edges + noise": (lambda: moving_edges_with_noise(3000, rate_hz=2e6, rng=2),
                             SNNConfig()),
    "pole pair, refractory 300 us": (
        lambda: pole_pair(50, 12, n_events=2500, duration_us=15_000, velocity_px_s=400,
                          rng=3),
        SNNConfig(refractory_us=300)),
    "duplicated timestamps, decay 0.25, inhibition 2": (
        lambda: duplicated_edges(4), SNNConfig(decay_per_ms=0.25, inhibition=2)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fast_kernel_matches_reference_spike_for_spike(name):
    make, cfg = CASES[name]
    events = make()
    assert len(events) <= 4000  # the reference is slow
    ref, ref_v = hough_reference(events, cfg, return_potentials=True)
    snn = HoughSNN(cfg)
    fast = snn.process(events)
    assert len(ref) >= 20, "a case with hardly any spikes tests nothing"
    assert fast.dtype == ref.dtype
    np.testing.assert_array_equal(fast["t"], ref["t"])
    np.testing.assert_array_equal(fast["theta"], ref["theta"])
    np.testing.assert_array_equal(fast["rho"], ref["rho"])
    np.testing.assert_array_equal(fast["polarity"], ref["polarity"])
    np.testing.assert_array_equal(snn.potentials(), ref_v)


def test_fast_kernel_matches_reference_across_long_gaps():
    # Gaps of 10 min (3 * 6e8 leak units > 2**30) and of 2**32 us move the encoding's time
    # origin (int32 range); times may be negative. With a leak of 1000/ms (1 input per us)
    # only the bursts of 40 inputs within one microsecond fire.
    rng = np.random.default_rng(5)
    parts = []
    for k, start in enumerate([-(2**40), 0, 600_000_000, 600_000_000 + 2**32, 2**34]):
        parts.append(burst(40, x=10 * k + 5, y=30, t0=start))
        parts.append(straight_edge(60 + 10 * k, 50, n_events=300, duration_us=2000,
                                   t0_us=start + 1, rng=rng))
    events = np.concatenate(parts)
    for cfg in (SNNConfig(), SNNConfig(decay_per_ms=1000.0), SNNConfig(decay_per_ms=0.0)):
        ref, ref_v = hough_reference(events, cfg, return_potentials=True)
        snn = HoughSNN(cfg)
        fast = np.concatenate([snn.process(c) for c in np.array_split(events, 7)])
        assert len(ref) > 0
        assert fast.tobytes() == ref.tobytes()
        np.testing.assert_array_equal(snn.potentials(), ref_v)


def test_fast_kernel_matches_reference_at_the_int32_limits():
    # The kernel computes in 32 bits. A threshold of 4 inputs with a leak of 1e-5 per ms gives
    # 10**8 units per input (1 unit of leak per us): threshold + input = 5e8 units, just under
    # the 2**29 bound, and the leak term runs up to 2**30 before the time origin moves. Bursts
    # of either sign just before and after each 2**30 us charge neurons to 3-4 inputs while
    # the encoding is near its largest, |w| ~ 1.3e9 of the 2**31 an int32 holds.
    cfg = SNNConfig(threshold=4, decay_per_ms=1e-5)
    assert cfg.integer_units() == (10**8, 1, 4 * 10**8)
    parts = []
    for k, start in enumerate([0, 2**30 - 40, 2**30 + 3, 2 * 2**30 - 2, 3 * 2**30 + 7]):
        p = k % 2
        parts.append(burst(3, x=40 + k, y=10, p=p, t0=start, dt=2))
        parts.append(burst(2, x=41 + k, y=11, p=p, t0=start + 6))
        parts.append(burst(5, x=40 + k, y=10, p=1 - p, t0=start + 8, dt=1))
    events = np.concatenate(parts)
    ref, ref_v = hough_reference(events, cfg, return_potentials=True)
    snn = HoughSNN(cfg)
    fast, largest = [], 0
    for segment in np.array_split(events, 5):
        fast.append(snn.process(segment))
        largest = max(largest, int(np.abs(snn.state.w).max()))
    assert len(ref) > 0
    assert np.concatenate(fast).tobytes() == ref.tobytes()
    np.testing.assert_array_equal(snn.potentials(), ref_v)
    assert largest > 2**30 + 10**8  # a leak term near 2**30 under a charged neuron

def test_threshold_below_one_input_fires_on_every_input():
    # Every input fires at once; the kernel's dummy cell for invalid rho must never fire.
    events = random_stream(200, 6)
    cfg = SNNConfig(threshold=0.5)
    fast = HoughSNN(cfg).process(events)
    assert fast.tobytes() == hough_reference(events, cfg).tobytes()
    assert (fast["rho"] >= 1).all() and (fast["rho"] <= 180).all()


# --- the stage contract --------------------------------------------------------------------

STREAM = moving_edges_with_noise(20_000, rate_hz=1e6, rng=11)
STREAM_REF = {}


def whole(cfg: SNNConfig) -> np.ndarray:
    if cfg not in STREAM_REF:
        STREAM_REF[cfg] = HoughSNN(cfg).process(STREAM)
    return STREAM_REF[cfg]


def run_chunks(snn: HoughSNN, events: np.ndarray, cuts) -> np.ndarray:
    bounds = [0, *sorted(cuts), len(events)]
    out = [snn.process(events[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    return np.concatenate([*out, snn.finish()])


def test_stream_gives_spikes():
    assert len(whole(SNNConfig())) > 500


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(0, len(STREAM)), max_size=30),
       refractory=st.sampled_from([0, 200]))
def test_chunking_invariance(cuts, refractory):
    cfg = SNNConfig(refractory_us=refractory)
    assert run_chunks(HoughSNN(cfg), STREAM, cuts).tobytes() == whole(cfg).tobytes()


def test_single_event_chunks():
    events = STREAM[:3000]
    snn = HoughSNN()
    out = np.concatenate([snn.process(events[i:i + 1]) for i in range(len(events))])
    assert out.tobytes() == HoughSNN().process(events).tobytes()


def test_reset_gives_a_fresh_network():
    snn = HoughSNN()
    snn.process(STREAM[:5000])
    snn.reset()
    assert snn.process(STREAM).tobytes() == whole(SNNConfig()).tobytes()
    assert snn.state_nbytes == HoughSNN().state_nbytes


def test_input_is_not_modified_and_outputs_are_fresh():
    events = STREAM.copy()
    snn = HoughSNN()
    spikes = snn.process(events)
    assert events.tobytes() == STREAM.tobytes()
    v = snn.potentials()
    for arr in (spikes, v):
        assert not np.shares_memory(arr, snn.state.w)
        assert not np.shares_memory(arr, events)
    v[:] = 99
    assert not (snn.potentials() == 99).any()


def test_pickle_mid_stream():
    snn = HoughSNN(SNNConfig(refractory_us=200))
    first = snn.process(STREAM[:7000])
    clone = pickle.loads(pickle.dumps(snn))
    rest = snn.process(STREAM[7000:])
    rest_clone = clone.process(STREAM[7000:])
    assert rest.tobytes() == rest_clone.tobytes()
    expected = whole(SNNConfig(refractory_us=200))
    assert np.concatenate([first, rest]).tobytes() == expected.tobytes()


def test_deterministic():
    assert HoughSNN().process(STREAM).tobytes() == whole(SNNConfig()).tobytes()


def test_memory():
    snn = HoughSNN()
    assert snn.state_nbytes == (180 * 180 + 1) * 4  # 130 kB of int32 potentials
    assert HoughSNN(SNNConfig(refractory_us=5)).state_nbytes == (180 * 180 + 1) * 12
    # sin/cos, 2 bytes per pixel of angle ranges, 2 bytes per pixel and padded angle of indices
    assert snn.table_nbytes == 2 * 196 * 8 + 128 * 128 * 2 + 128 * 128 * 196 * 2
    # a sensor whose index table would pass 64 MiB computes the indices per event instead
    assert HoughSNN(width=640, height=480).table_nbytes == 2 * 196 * 8 + 640 * 480 * 2


def test_finish_and_empty_chunks():
    snn = HoughSNN()
    assert snn.process(np.empty(0, EVENT_DTYPE)).dtype == SPIKE_DTYPE
    assert len(snn.finish()) == 0
    assert not snn.potentials().any()


def test_other_integer_dtypes_are_converted():
    dt = np.dtype([("x", "<i4"), ("y", "<i4"), ("p", "?"), ("t", "<u8")])
    ev = np.empty(len(STREAM), dt)
    for f in "txyp":
        ev[f] = STREAM[f]
    assert HoughSNN().process(ev).tobytes() == whole(SNNConfig()).tobytes()


def test_potentials_layout_and_units():
    snn = HoughSNN()
    snn.process(make_events([0] * 5, [0] * 5, [7] * 5, [1] * 5))
    v = snn.potentials()
    assert v.shape == (180, 180) and v.dtype == np.float64
    assert v[0, 6] == 5.0  # theta = 0: rho = y = 7
    with pytest.raises(EventkitError, match="before the last event"):
        snn.potentials(-1)


# --- input checks ----------------------------------------------------------------------------


def test_rejects_non_event_arrays():
    snn = HoughSNN()
    with pytest.raises(EventkitError, match="structured"):
        snn.process(np.zeros(5))
    with pytest.raises(EventkitError, match="field"):
        snn.process(np.zeros(3, dtype=[("t", "<i8"), ("x", "<u2")]))
    with pytest.raises(EventkitError, match="integer"):
        snn.process(np.zeros(3, dtype=[("t", "<f8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")]))
    with pytest.raises(EventkitError):
        snn.process([1, 2, 3])


def test_rejects_decreasing_time_within_and_across_chunks():
    snn = HoughSNN()
    with pytest.raises(NonMonotonicTimestampsError) as e:
        snn.process(make_events([0, 5, 3], [1, 1, 1], [1, 1, 1], [1, 1, 1]))
    assert e.value.index == 2
    snn = HoughSNN()
    snn.process(make_events([0, 5], [1, 1], [1, 1], [1, 1]))
    with pytest.raises(NonMonotonicTimestampsError) as e:
        snn.process(make_events([6, 4], [1, 1], [1, 1], [1, 1]))
    assert e.value.index == 3
    with pytest.raises(NonMonotonicTimestampsError):
        snn.process(make_events([4], [1], [1], [1]))


def test_rejects_events_outside_the_sensor():
    with pytest.raises(OutOfBoundsError, match="x=128"):
        HoughSNN().process(make_events([0], [128], [0], [1]))
    assert len(HoughSNN(width=346, height=260).process(make_events([0], [300], [200], [1]))) == 0
    dt = np.dtype([("t", "<i8"), ("x", "<i4"), ("y", "<i4"), ("p", "u1")])
    with pytest.raises(OutOfBoundsError):
        HoughSNN().process(np.array([(0, -1, 0, 1)], dtype=dt))


@pytest.mark.parametrize("field,value", [
    ("threshold", 0), ("threshold", -1.0), ("threshold", float("nan")), ("threshold", "40"),
    ("decay_per_ms", -0.1), ("decay_per_ms", float("inf")), ("decay_per_ms", 1 / 3),
    ("threshold", 1e9), ("threshold", 40.123456789),
    ("inhibition", -1), ("inhibition", 1.5), ("inhibition", True), ("inhibition", 180),
    ("refractory_us", -1), ("refractory_us", 2.0),
])
def test_config_validation(field, value):
    with pytest.raises(ConfigError, match=f"snn.{field}"):
        SNNConfig(**{field: value})


def test_config_scaling_is_exact():
    assert SNNConfig().integer_units() == (10_000, 3, 400_000)  # docs/snn.md's units
    assert SNNConfig(decay_per_ms=0.0).integer_units() == (1, 0, 40)
    assert SNNConfig(threshold=30, decay_per_ms=0.001).integer_units() == (
        1_000_000, 1, 30_000_000)
    with pytest.raises(ConfigError):
        HoughSNN(width=0)
    with pytest.raises(ConfigError):
        HoughSNN(config={"threshold": 3})


# --- kernel internals ---------------------------------------------------------------------


@pytest.mark.parametrize("width,height", [(128, 128), (346, 260)])
def test_theta_ranges_cover_every_valid_angle(width, height):
    lo, hi = snn_mod._theta_ranges(width, height)
    yy, xx = np.mgrid[0:height, 0:width]
    th = np.arange(180)
    u = (xx.reshape(-1, 1).astype(float) * np.sin(np.deg2rad(th))
         + yy.reshape(-1, 1).astype(float) * np.cos(np.deg2rad(th)) + 0.5)
    valid = (np.floor(u) >= 1) & (np.floor(u) <= snn_mod.rho_count(width, height))
    inside = (th >= lo[:, None].astype(int)) & (th < hi[:, None].astype(int))
    assert not (valid & ~inside).any()
    first = np.where(valid.any(1), valid.argmax(1), 0)
    assert (lo == first).all()


def test_index_table_holds_the_neuron_of_every_valid_angle():
    table = snn_mod._index_table(128, 128)
    yy, xx = np.mgrid[0:128, 0:128]
    th = np.arange(180)
    u = (xx.reshape(-1, 1).astype(float) * np.sin(np.deg2rad(th))
         + yy.reshape(-1, 1).astype(float) * np.cos(np.deg2rad(th)) + 0.5)
    valid = (u >= 1) & (u < 181)
    expected = np.where(valid, th * 180 + np.floor(u).astype(int) - 1, 180 * 180)
    np.testing.assert_array_equal(table[:, :180], expected)
    assert (table[:, 180:] == 180 * 180).all()  # the padding angles excite nothing


@pytest.mark.parametrize("name", list(CASES))
def test_kernel_without_the_index_table_matches_the_reference(name, monkeypatch):
    """Large sensors compute the indices per event: same spikes as the reference."""
    import eventkit.perception._snn_kernel as kernel_mod

    monkeypatch.setattr(kernel_mod, "_TABLE_MAX_BYTES", 0)
    snn_mod._index_table.cache_clear()
    try:
        make, cfg = CASES[name]
        events = make()
        snn = HoughSNN(cfg)
        assert snn.table_nbytes < 40_000
        assert snn.process(events).tobytes() == hough_reference(events, cfg).tobytes()
    finally:
        snn_mod._index_table.cache_clear()


@pytest.mark.parametrize(("width", "height", "n_rho", "table"), [
    (128, 128, 180, "uint16"), (240, 180, 299, "uint16"), (346, 260, 432, "none"),
    (640, 480, 799, "none")])
def test_the_grid_is_sized_to_the_sensor_and_kernel_equals_reference(width, height, n_rho,
                                                                    table):
    # rho runs to the diagonal between pixel centres: vertical lines right of x = 180 on a
    # DAVIS240 reach the grid; the kernel (with or without its index table) stays the oracle's
    assert snn_mod.rho_count(width, height) == n_rho
    tab = snn_mod._index_table(width, height)
    assert (tab.dtype.name if tab.size else "none") == table
    rng = np.random.default_rng(width)
    n = 1500
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 100_000, n))
    ev["x"], ev["y"] = rng.integers(0, width, n), rng.integers(0, height, n)
    ev["p"] = rng.integers(0, 2, n)
    cfg = SNNConfig(threshold=3)
    fast = HoughSNN(cfg, width=width, height=height).process(ev)
    assert fast.tobytes() == hough_reference(ev, cfg, width=width, height=height).tobytes()


def test_a_vertical_line_right_of_x_180_on_a_davis240_fires_where_it_is():
    from eventkit.synthetic import straight_edge

    ev = straight_edge(90, 220, n_events=600, duration_us=5000, width=240, height=180,
                       rng=0)
    spikes = HoughSNN(width=240, height=180).process(ev)
    cells = list(zip(spikes["theta"].tolist(), spikes["rho"].tolist(), strict=True))
    assert cells[0] == (90, 220) and cells.count((90, 220)) > len(cells) / 2

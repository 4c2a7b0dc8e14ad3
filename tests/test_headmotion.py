"""Head-motion analysis: sub-bin frequency and amplitude, reconstruction, the Eq. 5 fit."""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.errors import EventkitError
from eventkit.perception.headmotion import analyse_head_motion, fit_camera_offset_model


def trajectory(f_hz, amp_m, *, seconds=30.0, rate_hz=100.0, noise_m=0.005, drift_m_s=0.002,
               offset_m=-0.01, phase=0.7, seed=0, jitter=False):
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / rate_hz)
    if jitter:  # uneven sampling: ±3 ms jitter on a 10 ms grid
        t = np.sort(t + rng.uniform(-0.003, 0.003, t.size))
    t_us = np.round(t * 1e6).astype(np.int64)
    tau = (t_us - t_us[0]) * 1e-6
    clean = offset_m + drift_m_s * tau + amp_m * np.sin(2 * np.pi * f_hz * tau + phase)
    return t_us, clean + noise_m * rng.standard_normal(t.size), clean


# 30 s records have 1/30 Hz bins: 0.319 Hz is bin 9.57, the others also fall between bins.
@pytest.mark.parametrize(("f_hz", "amp_m"), [(0.319, 0.112), (0.2137, 0.08), (0.4711, 0.05),
                                             (1.2345, 0.05)])
def test_frequency_and_amplitude_within_one_percent(f_hz, amp_m):
    t, y, clean = trajectory(f_hz, amp_m)
    hm = analyse_head_motion(t, y)
    assert hm.frequency_hz == pytest.approx(f_hz, rel=0.01)
    assert hm.amplitude_m == pytest.approx(amp_m, rel=0.01)
    # the FFT estimate alone (Hann window, interpolated peak) is already within 2 %
    assert hm.frequency_fft_hz == pytest.approx(f_hz, rel=0.02)
    assert hm.amplitude_fft_m == pytest.approx(amp_m, rel=0.02)
    assert hm.offset == pytest.approx(-0.01, abs=0.002)
    assert hm.drift_m_s == pytest.approx(0.002, abs=0.0005)
    # the reconstruction follows the clean trajectory far closer than the noise (5 mm)
    assert np.sqrt(np.mean((hm.reconstructed - clean) ** 2)) < 0.001
    assert hm.rms_residual_m == pytest.approx(0.005, rel=0.1)
    np.testing.assert_allclose(hm.evaluate(t), hm.reconstructed)


def test_phase_recovered():
    t, y, _ = trajectory(0.319, 0.112, phase=0.7, noise_m=0.002)
    assert analyse_head_motion(t, y).phase == pytest.approx(0.7, abs=0.02)


def test_uneven_sampling():
    t, y, _ = trajectory(0.319, 0.112, jitter=True)
    hm = analyse_head_motion(t, y)
    assert hm.frequency_hz == pytest.approx(0.319, rel=0.01)
    assert hm.amplitude_m == pytest.approx(0.112, rel=0.01)


def test_without_refinement_reports_the_fft_values():
    t, y, _ = trajectory(0.319, 0.112)
    hm = analyse_head_motion(t, y, refine=False)
    assert hm.frequency_hz == hm.frequency_fft_hz and hm.amplitude_m == hm.amplitude_fft_m


def test_input_untouched_and_result_copies():
    t, y, _ = trajectory(0.319, 0.112)
    t0, y0 = t.copy(), y.copy()
    hm = analyse_head_motion(t, y)
    np.testing.assert_array_equal(t, t0)
    np.testing.assert_array_equal(y, y0)
    assert not np.shares_memory(hm.t_us, t)


def test_rejects_bad_series():
    with pytest.raises(EventkitError, match="at least 8"):
        analyse_head_motion(np.arange(3), np.zeros(3))
    with pytest.raises(EventkitError, match="increase"):
        analyse_head_motion(np.r_[0, np.arange(9)], np.zeros(10))
    with pytest.raises(EventkitError, match="NaN"):
        analyse_head_motion(np.arange(10), np.r_[np.nan, np.zeros(9)])


def test_fit_camera_offset_model_recovers_a_and_b():
    # the paper's model y = -0.124 sin θ - 0.010 with 2 mm noise, θ swinging ±0.5 rad
    rng = np.random.default_rng(0)
    th = 0.5 * np.sin(np.linspace(0, 20, 2000))
    y = -0.124 * np.sin(th) - 0.010 + 0.002 * rng.standard_normal(th.size)
    m = fit_camera_offset_model(th, y)
    assert m.a == pytest.approx(-0.124, abs=0.001)
    assert m.b == pytest.approx(-0.010, abs=0.0005)
    assert m.rms_residual_m == pytest.approx(0.002, rel=0.1)
    assert m(0.0) == pytest.approx(m.b)
    # exactly, without noise: a = 0.3, b = 0.02
    m = fit_camera_offset_model(th, 0.3 * np.sin(th) + 0.02)
    assert m.a == pytest.approx(0.3, abs=1e-12) and m.b == pytest.approx(0.02, abs=1e-12)


def test_fit_camera_offset_model_needs_a_varying_angle():
    with pytest.raises(EventkitError, match="vary"):
        fit_camera_offset_model(np.zeros(10), np.zeros(10))


@pytest.mark.parametrize("seed", range(20))
def test_sine_fit_reaches_the_least_squares_optimum_of_a_bounded_brent_search(seed):
    """The IEEE 1057 fit against scipy's bounded Brent search over the same bracket: its
    squared residual is never larger (beyond rounding)."""
    from scipy.optimize import minimize_scalar

    from eventkit.perception.headmotion import _fit_at, _sine_fit

    rng = np.random.default_rng(seed)
    f_hz = rng.uniform(0.1, 1.5)
    t, y, _ = trajectory(f_hz, rng.uniform(0.01, 0.2), seconds=rng.uniform(10, 60),
                         noise_m=rng.uniform(0.0, 0.05), jitter=bool(seed % 2), seed=seed)
    tau = (t - t[0]) * 1e-6
    bin_hz = 1 / tau[-1]
    bracket = (f_hz - bin_hz, f_hz + bin_hz)  # one FFT bin either side, as the caller uses
    start = f_hz + bin_hz * rng.uniform(-0.5, 0.5)
    f_fit, coef = _sine_fit(tau, y, start, bracket, True)
    ref = minimize_scalar(lambda f: _fit_at(tau, y, f, True)[1], bounds=bracket,
                          method="bounded", options={"xatol": 1e-12})
    assert bracket[0] <= f_fit <= bracket[1]
    assert _fit_at(tau, y, f_fit, True)[1] <= ref.fun * (1 + 1e-9)
    assert f_fit == pytest.approx(ref.x, rel=1e-6)
    np.testing.assert_allclose(coef, _fit_at(tau, y, f_fit, True)[0])

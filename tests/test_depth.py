"""Depth from the pole's width: Eq. 4 by hand, the robust fit, the stage contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from eventkit.errors import ConfigError, EventkitError, NonMonotonicTimestampsError
from eventkit.perception.depth import (
    DEPTH_DTYPE,
    DepthConfig,
    DepthEstimator,
    paper_distance,
    robust_distance,
)
from eventkit.perception.pole.detector import POLE_DTYPE

F_PX = 64 / math.tan(math.radians(32.5))  # 100.45 px (DVS128, 65° field of view)
POLE_M = 0.1                              # pole diameter W
V = 0.04                                  # m/s


def poles(t_us, width) -> np.ndarray:
    out = np.zeros(len(t_us), POLE_DTYPE)
    out["t"] = t_us
    out["width"] = width
    out["offset"] = 63.5  # on the optical axis: no off-axis correction
    out["theta"] = 90
    out["edges"] = 2  # both edges measured (0: predicted by the track, 1: one edge)
    return out


def approach(sigma=0.0, rounded=False, seed=0):
    """Constant-speed approach 2.5 m -> 0.5 m (50 s at 0.04 m/s), one pole per 50 ms slot."""
    t = np.arange(0, 50_000_000, 50_000)
    d = 2.5 - V * t * 1e-6
    w = F_PX * POLE_M / d + sigma * np.random.default_rng(seed).standard_normal(t.size)
    if rounded:
        w = np.round(w)
    return t, d, w


def test_eq4_hand_computed():
    # widths 4 -> 5 px over 5 s at 0.04 m/s: moved 0.2 m; d = 0.2 * 4 / (5 - 4) = 0.8 m
    assert paper_distance(5_000_000, 5.0, 0, 4.0, V) == pytest.approx(0.8)
    # pinhole: at 2 m w = 100.45*0.1/2 = 5.0226, at 1.9 m (2.5 s later) 5.2869:
    # d = 0.1 * 5.0226 / 0.2643 = 1.9 m exactly, as Eq. 4 is exact for the pinhole model
    w1, w2 = F_PX * POLE_M / 2.0, F_PX * POLE_M / 1.9
    assert paper_distance(2_500_000, w2, 0, w1, V) == pytest.approx(1.9, rel=1e-12)


def test_eq4_is_nan_never_inf_when_width_does_not_grow():
    d = paper_distance(np.array([1, 1, 1]), np.array([4.0, 3.0, 5.0]), np.array([0, 0, 0]),
                       np.array([4.0, 4.0, 4.0]), V)
    assert np.isnan(d[:2]).all() and np.isfinite(d[2])


def test_stage_uses_the_detection_ten_back():
    # detections every 0.5 s, width 4 + 0.1 i: for i = 10: Δt = 5 s, Δw = 1, w_{i-10} = 4
    # -> 0.8 m; for i = 11: w_1 = 4.1, Δw = 1 -> 0.04*5*4.1 = 0.82 m
    out = DepthEstimator().process(poles(np.arange(12) * 500_000, 4 + 0.1 * np.arange(12)))
    assert out.dtype == DEPTH_DTYPE
    assert np.isnan(out["distance"][:10]).all()
    np.testing.assert_allclose(out["distance"][10:], [0.8, 0.82])


def test_robust_is_exact_on_noise_free_pinhole_widths():
    t, d, w = approach()
    assert robust_distance(t[:200], w[:200], V) == pytest.approx(d[199], rel=1e-9)
    out = DepthEstimator().process(poles(t, w))
    ok = np.isfinite(out["distance_robust"])
    assert ok[200:].all()
    # through the stage the widths are POLE_DTYPE float32 (relative rounding 6e-8, amplified
    # by the slope): agreement to 1e-4 instead of 1e-9
    np.testing.assert_allclose(out["distance_robust"][ok], d[ok], rtol=1e-4)
    np.testing.assert_allclose(out["distance"][10:], d[10:], rtol=1e-3)


def test_robust_rejects_a_shrinking_width():
    t = np.arange(0, 5_000_000, 50_000)
    assert math.isnan(robust_distance(t, np.linspace(6, 5, t.size), V))


@pytest.mark.parametrize(("sigma", "rounded", "factor"), [(0.3, False, 10), (0.0, True, 5),
                                                          (0.3, True, 5)])
def test_robust_is_clearly_more_accurate(sigma, rounded, factor):
    """Median absolute error over the approach (each estimator where it is defined).

    Measured (seed 0, default config), Eq. 4 vs robust: σ 0.3 px: 0.98 m vs 0.024 m (×41);
    integer widths: 0.64 m vs 0.068 m (×9.4); σ 0.3 px then rounded: 1.07 m vs 0.064 m
    (×17). Over seeds 0-2 the factor is 30-43, 9.4, 17-30.
    """
    t, d, w = approach(sigma, rounded)
    out = DepthEstimator().process(poles(t, w))
    err_p = np.abs(out["distance"] - d)
    err_r = np.abs(out["distance_robust"] - d)
    med_p, med_r = np.nanmedian(err_p), np.nanmedian(err_r)
    assert med_p > factor * med_r
    # the robust estimate recovers the distance: within 3 % near the pole (d < 1 m, widths
    # 10-20 px), within 8 % over the whole approach (far away the width hardly changes)
    near = d < 1.0
    assert np.nanmedian(err_r[near] / d[near]) < 0.03
    assert np.nanmedian(err_r / d) < 0.08
    # defined from min_span_s on (92 % of the approach), less where the slope gate waits
    # for the fit to know the growth within 10 % (measured: 78-87 %)
    assert np.isfinite(out["distance_robust"]).mean() > 0.75
    assert not np.isinf(out["distance"]).any() and not np.isinf(out["distance_robust"]).any()


def test_both_recover_the_distance_with_little_noise():
    # σ = 0.02 px: Eq. 4 is within 5 % near the pole (measured 4.9 %), robust within 0.1 %
    t, d, w = approach(0.02)
    out = DepthEstimator().process(poles(t, w))
    near = d < 1.0
    assert np.nanmedian(np.abs(out["distance"] - d)[near] / d[near]) < 0.06
    assert np.nanmedian(np.abs(out["distance_robust"] - d)[near] / d[near]) < 0.001


def test_robust_survives_outliers():
    # 5 % of the widths are wrong pairings (width 2): the fit drops them
    t, d, w = approach(0.1, seed=1)
    bad = np.random.default_rng(2).random(t.size) < 0.05
    w = np.where(bad, 2.0, w)
    out = DepthEstimator().process(poles(t, w))
    near = d < 1.5
    assert np.nanmedian(np.abs(out["distance_robust"][near] - d[near]) / d[near]) < 0.03


PERIOD_S = 3.125  # the CPG's default gait period


def swinging_approach(seed=0):
    """A pinhole approach whose depth swings with the gait: the head gains ground unevenly
    over each period (±3 cm, first and second harmonic), as the paper cases' head does."""
    t, d, _ = approach()
    wx = 2 * math.pi / PERIOD_S * t * 1e-6
    d = d + 0.03 * np.sin(wx + 0.4) + 0.01 * np.cos(2 * wx)
    rng = np.random.default_rng(seed)
    return t, d, F_PX * POLE_M / d + 0.02 * rng.standard_normal(t.size)


def test_gait_harmonics_keep_the_swing_out_of_a_short_fit():
    """Over 4.7 s (1.5 periods) the swing tilts a line fit's slope; with the gait's two
    harmonics in the model the distance comes back (truth: the swinging pinhole depth)."""
    t, d, w = swinging_approach()
    n = int(4.7e6 / 50_000)
    errors = {}
    for period in (0.0, PERIOD_S):
        out = DepthEstimator(DepthConfig(window_s=4.7, min_span_s=4.0, period_s=period,
                                         recent_s=0.0)).process(poles(t, w))
        rows = np.arange(n, 600)  # the far half of the approach, where the swing dominates
        line = out["distance_robust"][rows]
        # the fit's line leaves the swing out: compare with the depth without it
        smooth = 2.5 - V * t[rows] * 1e-6
        errors[period] = float(np.nanmedian(np.abs(line - smooth) / smooth))
    assert errors[PERIOD_S] < 0.02
    assert errors[0.0] > 3 * errors[PERIOD_S]


def test_settle_keeps_the_first_detections_out_of_the_fit():
    t, d, w = approach()
    w = w.copy()
    w[t < 3_000_000] *= 0.97  # a slow start: the first 3 s look farther than they are
    cfg = DepthConfig(settle_s=3.0)
    out = DepthEstimator(cfg).process(poles(t, w))
    ok = np.isfinite(out["distance_robust"])
    # the first estimate needs min_span_s of detections after the settling time
    assert not ok[t < 7_000_000].any() and ok[t >= 7_050_000].all()
    np.testing.assert_allclose(out["distance_robust"][ok], d[ok], rtol=1e-4)
    polluted = DepthEstimator().process(poles(t, w))["distance_robust"]
    assert np.nanmax(np.abs(polluted[ok] - d[ok]) / d[ok]) > 0.01


def test_start_lag_puts_the_first_period_into_the_fit():
    """A crawl that starts 1.8 s late: the pole stays at 2.5 m until then and comes at V after
    it. With the lag the fit's crawl time is ``max(t − lag, 0)`` and the estimates, from the
    first ``min_span_s`` on, are the true depths; fitted against ``t`` they are not."""
    lag = 1.8
    t = np.arange(0, 30_000_000, 50_000)
    d = 2.5 - V * np.maximum(t * 1e-6 - lag, 0.0)
    w = F_PX * POLE_M / d
    out = DepthEstimator(DepthConfig(start_lag_s=lag)).process(poles(t, w))
    ok = np.isfinite(out["distance_robust"])
    assert ok[t >= 4_050_000].all() and not ok[t < 4_000_000].any()
    np.testing.assert_allclose(out["distance_robust"][ok], d[ok], rtol=1e-5)  # float32 widths
    plain = DepthEstimator().process(poles(t, w))["distance_robust"]
    late = ok & (t < 8_000_000)
    assert np.nanmin(np.abs(plain[late] - d[late]) / d[late]) > 0.05


def test_slope_error_is_the_textbook_one_and_gates_the_estimate():
    """Without gait terms the fit is a weighted line: its slope's standard error is
    ``sqrt(Σ wt r² / (n − 2) / Σ wt (s − s̄)²)``, computed here by hand. A window whose
    noise hides the growth gives no estimate (the last accepted fit is carried instead)."""
    from eventkit.perception.depth import robust_fit_reference

    t, d, w = approach(0.3, seed=1)
    sel = slice(0, 200)                                   # the first 10 s
    alpha, beta, keep, rel_se = robust_fit_reference(t[sel], w[sel], outlier_px=100.0)
    x = (t[sel] - t[sel][-1]) * 1e-6
    y, wt = 1 / w[sel], w[sel] ** 4
    r = y - (alpha + beta * x)
    sxx = (wt * (x - (wt * x).sum() / wt.sum()) ** 2).sum()
    expected = np.sqrt((wt * r ** 2).sum() / (x.size - 2) / sxx) / abs(beta)
    assert keep.all() and rel_se == pytest.approx(expected, rel=1e-9)
    assert 0.02 < rel_se < 0.5      # 0.3 px noise on a 4 px width over 10 s: not negligible
    noisy = poles(t, w)
    strict = DepthEstimator(DepthConfig(max_slope_error=0.02)).process(noisy)
    loose = DepthEstimator(DepthConfig(max_slope_error=0.0)).process(noisy)
    early = t < 10_000_000
    assert np.isfinite(loose["distance_robust"][early & (t > 4_100_000)]).all()
    assert np.isnan(strict["distance_robust"][early]).sum() > \
        np.isnan(loose["distance_robust"][early]).sum()


def test_chunking_input_untouched_no_shared_memory_pickles():
    t, d, w = approach(0.3)
    p = poles(t, w)
    before = p.copy()
    whole = DepthEstimator().process(p)
    np.testing.assert_array_equal(p, before)
    rng = np.random.default_rng(0)
    est = DepthEstimator()
    cuts = np.sort(rng.integers(0, p.size, 15))
    parts = [est.process(p[a:b]) for a, b in zip(np.r_[0, cuts], np.r_[cuts, p.size],
                                                 strict=True)]
    parts.append(est.finish())
    assert np.concatenate(parts).tobytes() == whole.tobytes()
    est = DepthEstimator()
    first = est.process(p[:300])
    assert not np.shares_memory(first, p)
    clone = pickle.loads(pickle.dumps(est))
    assert est.process(p[300:]).tobytes() == clone.process(p[300:]).tobytes()
    est.reset()
    assert est.process(p).tobytes() == whole.tobytes()


def test_rejects_bad_input():
    est = DepthEstimator()
    est.process(poles([100], [4.0]))
    with pytest.raises(NonMonotonicTimestampsError):
        est.process(poles([50], [4.0]))
    with pytest.raises(EventkitError, match="width"):
        est.process(np.zeros(2, [("t", "<i8")]))


@pytest.mark.parametrize(("kw", "name"), [
    (dict(speed_m_s=0), "speed_m_s"), (dict(spacing=0), "spacing"),
    (dict(window_s=-1), "window_s"), (dict(min_points=2), "min_points"),
    (dict(min_span_s=20), "min_span_s"), (dict(outlier_px=0), "outlier_px"),
    (dict(period_s=-1.0), "period_s"), (dict(settle_s=math.nan), "settle_s"),
    (dict(start_lag_s=-0.5), "start_lag_s"), (dict(max_slope_error=-0.1), "max_slope_error"),
])
def test_config_validation(kw, name):
    with pytest.raises(ConfigError, match=name):
        DepthConfig(**kw)


@pytest.mark.parametrize("seed", range(12))
def test_fit_kernel_equals_the_numpy_reference(seed):
    """The numba width fit gives the reference's line and inliers, or refuses where it does:
    noisy, swinging, shrinking and outlier-ridden widths, with and without the gait terms."""
    from eventkit.perception.depth import robust_fit, robust_fit_reference

    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 400))
    t = np.sort(rng.integers(0, 20_000_000, n))
    grow = rng.choice([-1.0, 1.0]) * rng.uniform(0, 0.5)
    w = (4 + grow * t * 1e-6 + 0.3 * np.sin(2 * np.pi * t * 1e-6 / 3.125)
         + rng.normal(0, rng.uniform(0.01, 0.5), n))
    w[rng.random(n) < 0.1] = rng.choice([2.0, np.nan, -1.0])
    lag = float(rng.choice([0.0, 1.8, 25.0]))  # none, the gait's, longer than the window
    for period in (0.0, 3.125):
        for outlier in (3.0, 1.0):
            kw = dict(outlier_px=outlier, period_s=period, start_lag_s=lag)
            fast = robust_fit(t, w, **kw)
            ref = robust_fit_reference(t, w, **kw)
            assert (fast is None) == (ref is None)
            if ref is not None:
                np.testing.assert_allclose(fast[:2], ref[:2], rtol=1e-8)
                np.testing.assert_array_equal(fast[2], ref[2])
                np.testing.assert_allclose(fast[3], ref[3], rtol=1e-6)


def test_scalar_helpers_equal_numpy():
    from eventkit.perception.depth import _median, _paper_scalar

    rng = np.random.default_rng(3)
    for n in range(1, 25):
        v = rng.uniform(1, 30, n).tolist()
        assert _median(v) == float(np.median(v))
    for _ in range(200):
        t, tp = int(rng.integers(1, 10**8)), int(rng.integers(0, 10**8))
        w, wp = rng.uniform(1, 30, 2)
        ref = float(paper_distance(t, w, tp, wp, V))
        got = _paper_scalar(t, w, tp, wp, V)
        assert (math.isnan(ref) and math.isnan(got)) or got == pytest.approx(ref, rel=1e-15)

"""Depth of the pole from the growth of its width (Eq. 4 of the paper, and a robust fit).

Under a pinhole camera the pole's width in pixels is ``w = f·W / d`` (Eq. 3; ``f`` the focal
length in px, ``W`` the pole's diameter in m, ``d`` its depth in m). While the robot approaches
at a known speed ``v``, ``d(t) = d₀ − v·t``, so

- the paper (Eq. 4) compares two detections ``spacing`` apart:
  ``d_i = v·(t_i − t_{i−10})·w_{i−10} / (w_i − w_{i−10})``;
- ours fits a straight line to ``1/w`` against ``t`` over a sliding window:
  ``1/w = (d₀ − v·t) / (f·W) = α + β·(t − t_i)``, hence ``f·W = −v/β`` and
  ``d_i = f·W·α = −v·α/β``: the speed times the time left until ``1/w`` would reach zero.

Neither needs ``f`` or ``W``; both need the speed, which comes from the robot's own gait
calibration (docs/design.md), not from ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eventkit.camera import Camera, CameraBound
from eventkit.config import check_bools, check_ints, check_numbers
from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic
from eventkit.perception._depth_kernel import fit_kernel

DEPTH_DTYPE = np.dtype([("t", "<i8"), ("distance", "<f8"), ("distance_robust", "<f8")])
"""dtype of a depth estimate, one per pole detection: ``t`` µs (the pole's), ``distance`` m
(Eq. 4; NaN where undefined), ``distance_robust`` m (our sliding-window fit; NaN where
undefined)."""


@dataclass(frozen=True, kw_only=True)
class DepthConfig(CameraBound):
    """Parameters of :class:`DepthEstimator`.

    Examples
    --------
    >>> DepthConfig().speed_m_s, DepthConfig().spacing
    (0.04, 10)
    """

    speed_m_s: float = 0.04
    """Forward speed ``v``, m/s (paper, Sect. 6: 0.04 m/s; Algorithm 3's header "0.4" is a
    slip). The recorder replaces it with its own gait calibration's speed unless
    ``--set depth.speed_m_s=...`` says otherwise."""
    off_axis: bool = True
    """Robust: correct each width for the pole's bearing before the fit (ours): off the
    optical axis at bearing ``φ`` a pole of distance ``D`` images ``fW/(D·cos²φ)`` px wide,
    and the head's ±20° yaw swings ``φ`` with the gait; the fit runs on ``w·cos²φ = fW/D``,
    smooth in time, and the depth reported is ``D·cos φ``, the distance along the optical
    axis (Eq. 3's ``d``). The approach speed along the line of sight is the forward speed
    times ``cos`` of the window's mean bearing."""
    recent_s: float = 1.0
    """Robust: the distance is Eq. 3 with the scale ``f·W = −v/β`` from the window's fit
    and the mean ``1/w`` of the last this many seconds of inlier widths (ours; 0: the fit's
    own value at the last sample, ``−v·α/β``). The fit's slope averages the speed's
    variations over the whole window, while its end value follows them."""
    gate_frac: float = 0.25
    """Robust and Eq. 4: a width (bearing-corrected) further than this share from the median
    of the last 20 is refused as a wrong pairing (ours; a real pole's corrected width changes
    by under 3 % in a second; measured, 10 % of the near-range widths of paper case 2 are a
    pole's edge paired with something else). 0 disables."""
    period_s: float = 0.0
    """Robust: the gait's period, s, whose first two harmonics the width fit models (ours;
    :func:`robust_fit`). The recorder sets it from its gait calibration unless
    ``--set depth.period_s=...`` says otherwise; 0 (a recording without a gait) fits the
    line alone."""
    start_lag_s: float = 0.0
    """Robust: the gait's start-up delay, s (ours): a crawl from rest at ``t = 0`` has covered
    ``v·(t − start_lag_s)`` once its first period is over, so the fit's line runs on the
    crawl time ``max(t − start_lag_s, 0)`` instead of ``t`` and the detections of the first
    period join the fit (times count from the gait's start, a recording's ``t = 0``). The
    recorder sets it from its gait calibration (the time-axis intercept of the calibration
    crawl's steady displacement: 1.80 s for the default gait) unless
    ``--set depth.start_lag_s=...`` says otherwise; 0 (a recording without a gait) fits
    against ``t``."""
    settle_s: float = 0.0
    """Robust: detections within this many seconds of the first one stay out of the fit
    (ours; 0: none). An alternative to :attr:`start_lag_s` for a start whose delay is not
    known: in the gait's first period the head gains only 0.06–0.1 m of the 0.12–0.16 m
    that the steady speed predicts (paper cases), and a fit against ``t`` over it takes the
    slow start for a far pole. The recorder leaves it at 0 and models the start instead
    (one period out of the fit left the first 2–2.5 m estimates 12–17 % off, docs/algorithms.md)."""
    spacing: int = 10
    """Eq. 4: detections between the two compared (paper, Sect. 5: "the interval is 10")."""
    window_s: float = 20.0
    """Robust: length of the sliding window, s (ours; at 2.5 m the width grows by only
    ≈ 0.08 px/s, so the slope needs seconds of data; docs/algorithms.md, "Depth")."""
    min_points: int = 20
    """Robust: fewest detections in the window for an estimate (ours)."""
    min_span_s: float = 4.0
    """Robust: shortest time spanned by the window's detections, s (ours)."""
    max_slope_error: float = 0.1
    """Robust: an estimate needs the fit's slope to within this share, its standard error
    relative to it (ours; 0 disables). The distance is proportional to ``1/β``, so this is
    about the estimate's own relative error: a tenth, the accuracy asked of every 0.5 m bin.
    Where the fit is not that sure (a pole whose widths do not yet grow beyond their noise,
    wrong pairings in the window) the estimate is NaN: no number rather than a wrong one.
    Measured: 95–97 % of the paper cases' estimates pass (those refused were 5–23 % off,
    most of them in the first seconds at 2–2.5 m); in random scenes whose pole is
    mistracked it refuses estimates that were 1.6–8.5 times the true depth."""
    outlier_px: float = 3.0
    """Robust: detections whose width is further than this many robust standard deviations
    (from the median absolute residual, at least 0.1 px) from the first fit are dropped
    before refitting (ours; a wrong pairing gives a wrong width)."""

    def __post_init__(self) -> None:
        check_numbers("depth", self, ["gate_frac", "recent_s", "period_s", "settle_s",
                                      "start_lag_s", "max_slope_error"])
        for name in ("speed_m_s", "window_s", "outlier_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                           and v > 0):
                raise ConfigError(f"depth.{name}={v!r}: must be a positive number")
        if not (isinstance(self.min_span_s, int | float) and 0 <= self.min_span_s
                < self.window_s):
            raise ConfigError(
                f"depth.min_span_s={self.min_span_s!r}: must lie in [0, window_s="
                f"{self.window_s})"
            )
        check_bools("depth", self, ["off_axis"])
        for name, lo in (("spacing", 1), ("min_points", 3)):
            check_ints("depth", self, [name], minimum=lo)


def paper_distance(t_us, w, t_prev_us, w_prev, speed_m_s):
    """Eq. 4: distance at ``t`` from the widths at ``t_prev`` and ``t``.

    Parameters
    ----------
    t_us, t_prev_us : int or ndarray
        Times of the later and earlier detection, µs.
    w, w_prev : float or ndarray
        Their widths, px.
    speed_m_s : float
        Forward speed, m/s.

    Returns
    -------
    distance : float or ndarray
        ``v·Δt·w_prev / (w − w_prev)`` m; NaN where the width did not grow (never inf).

    Examples
    --------
    >>> # 4 px -> 5 px in 5 s at 0.04 m/s: moved 0.2 m, so d = 0.2 * 4 / 1 = 0.8 m
    >>> round(float(paper_distance(5_000_000, 5.0, 0, 4.0, 0.04)), 12)
    0.8
    """
    dt = (np.asarray(t_us, np.float64) - np.asarray(t_prev_us, np.float64)) * 1e-6
    dw = np.asarray(w, np.float64) - np.asarray(w_prev, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(dw > 0, speed_m_s * dt * np.asarray(w_prev, np.float64) / dw, np.nan)
    d = np.where(np.isfinite(d), d, np.nan)
    return d[()] if d.ndim == 0 else d


def robust_distance(t_us, w, speed_m_s, *, outlier_px=3.0):
    """Distance at the last sample from a weighted line fit of ``1/w`` against time.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Detection times, µs, increasing.
    w : (N,) float ndarray
        Widths, px.
    speed_m_s : float
        Forward speed, m/s.
    outlier_px : float
        See :attr:`DepthConfig.outlier_px`.

    Returns
    -------
    distance : float
        m at ``t_us[-1]``; NaN if the fitted width does not grow or the fit is degenerate.

    Notes
    -----
    Each point is weighted by ``w⁴``: a constant error ``σ`` in the width is an error
    ``σ/w²`` in ``1/w``. The distance is ``−v·α/β`` with ``α`` the fitted ``1/w`` at the last
    sample and ``β`` the slope (1/px per s).

    Examples
    --------
    >>> t = np.arange(0, 10_000_000, 50_000)
    >>> d = 2.5 - 0.04 * t * 1e-6         # 2.5 m at 0 s, 2.102 m at the last sample (9.95 s)
    >>> w = 100.5 * 0.1 / d               # pinhole widths of a 0.1 m pole
    >>> round(robust_distance(t, w, 0.04), 9)
    2.102
    """
    fit = robust_fit(t_us, w, outlier_px=outlier_px)
    if fit is None:
        return math.nan
    alpha, beta = fit[:2]
    d = -speed_m_s * alpha / beta
    return d if math.isfinite(d) else math.nan


def robust_fit(t_us, w, *, outlier_px=3.0, period_s=0.0, start_lag_s=0.0):
    """:func:`robust_fit_reference` by its numba kernel (same arguments and result).

    Examples
    --------
    >>> t = np.arange(0, 5_000_000, 50_000)
    >>> w = 100.5 * 0.1 / (2.5 - 0.04 * t * 1e-6)
    >>> alpha, beta, keep, rel_se = robust_fit(t, w)
    >>> round(-0.04 * alpha / beta, 9), bool(keep.all()), rel_se < 1e-9  # exact widths
    (2.302, True, True)
    """
    omega = 2 * math.pi / period_s if period_s > 0 else 0.0
    alpha, beta, rel_se, keep, ok = fit_kernel(
        np.asarray(t_us, np.float64), np.asarray(w, np.float64), float(outlier_px), omega,
        float(start_lag_s) * 1e6)
    return (float(alpha), float(beta), keep, float(rel_se)) if ok else None


def robust_fit_reference(t_us, w, *, outlier_px=3.0, period_s=0.0, start_lag_s=0.0):
    """The weighted line ``1/w = α + β·(s − s_last)`` with outliers refused, ``s`` the crawl
    time ``max(t − start_lag_s, 0)`` (t in s; :attr:`DepthConfig.start_lag_s`).

    With ``period_s > 0`` the fit also holds the gait's first two harmonics,
    ``+ Σ_k a_k·sin(kωt) + b_k·cos(kωt)``, ``ω = 2π/period_s``, ``k = 1, 2``, so that the
    width's swing with the gait does not leak into the slope of a window that is not a
    whole number of periods long; ``α`` is then the line's value, the swing left out.

    Returns
    -------
    (alpha, beta, keep, beta_rel_se) or None
        ``keep`` marks the samples of the final fit, ``beta_rel_se`` is the slope's standard
        error relative to ``|β|`` (from the weighted residuals, ``n − k`` degrees of freedom;
        :attr:`DepthConfig.max_slope_error`); None if the fitted width does not grow
        (``β < 0`` and ``α > 0`` are required) or the fit is degenerate.
    """
    t = np.asarray(t_us, np.float64)
    w = np.asarray(w, np.float64)
    keep = np.isfinite(w) & (w > 0)
    x = (t - t[-1]) * 1e-6
    crawl = (crawl_us(t, start_lag_s) - crawl_us(t[-1], start_lag_s)) * 1e-6
    harmonics = _harmonics(x, period_s)
    if keep.sum() < 3 + harmonics.shape[1]:
        return None
    for it in range(2):
        ab = _wls(crawl[keep], 1.0 / w[keep], w[keep] ** 4, harmonics[keep])
        if ab is None:
            return None
        if it == 1:
            break
        # residuals in px: the fitted width against the measured one
        with np.errstate(divide="ignore", invalid="ignore"):
            fit_w = 1.0 / (ab[0] + ab[1] * crawl + harmonics @ ab[2:])
            resid = np.where(keep & np.isfinite(fit_w) & (fit_w > 0), w - fit_w, np.inf)
        finite = np.isfinite(resid)
        scale = max(1.4826 * float(np.median(np.abs(resid[finite]))), 0.1) if finite.any() \
            else 0.1
        keep = np.abs(resid) <= outlier_px * scale
        if keep.sum() < 3 + harmonics.shape[1]:
            return None
    alpha, beta = float(ab[0]), float(ab[1])
    if not (beta < 0 and alpha > 0):
        return None
    return alpha, beta, keep, _slope_rel_se(crawl[keep], 1.0 / w[keep], w[keep] ** 4,
                                            harmonics[keep], ab)


def crawl_us(t_us, start_lag_s: float):
    """The crawl time of :attr:`DepthConfig.start_lag_s`, ``max(t − lag, 0)``, µs.

    Examples
    --------
    >>> crawl_us(np.array([1_000_000, 5_000_000]), 1.8).tolist()
    [0.0, 3200000.0]
    """
    return np.maximum(np.asarray(t_us, np.float64) - float(start_lag_s) * 1e6, 0.0)


def _slope_rel_se(x, y, wt, extra, coef) -> float:
    """The standard error of a :func:`_wls` fit's slope relative to the slope."""
    a = np.column_stack([np.ones_like(x), x - (wt * x).sum() / wt.sum(), extra])
    resid = y - np.column_stack([np.ones_like(x), x, extra]) @ coef
    dof = x.size - a.shape[1]
    try:
        var = np.linalg.inv((a * wt[:, None]).T @ a)[1, 1]
    except np.linalg.LinAlgError:
        return math.inf
    if dof <= 0 or not var >= 0:
        return math.inf
    return math.sqrt(float((wt * resid ** 2).sum()) / dof * var) / abs(float(coef[1]))


def _harmonics(x, period_s: float) -> np.ndarray:
    """Columns ``sin(kωx), cos(kωx)``, k = 1, 2, of the gait (none without a period)."""
    if not period_s > 0:
        return np.empty((x.size, 0))
    wx = 2 * math.pi / period_s * x
    return np.stack([np.sin(wx), np.cos(wx), np.sin(2 * wx), np.cos(2 * wx)], axis=1)


def _wls(x, y, wt, extra=None):
    """Weighted least squares of ``y = a + b·x (+ extra @ c)``: ``[a, b, *c]``, or None if
    degenerate."""
    sw = wt.sum()
    if not sw > 0:
        return None
    xm = (wt * x).sum() / sw
    if extra is None or extra.shape[1] == 0:
        ym = (wt * y).sum() / sw
        sxx = (wt * (x - xm) ** 2).sum()
        if not sxx > 0:
            return None
        b = (wt * (x - xm) * (y - ym)).sum() / sxx
        return np.array([ym - b * xm, b])
    # normal equations (6 x 6; centred time keeps them well conditioned)
    a = np.column_stack([np.ones_like(x), x - xm, extra])
    aw = a * wt[:, None]
    try:
        sol = np.linalg.solve(aw.T @ a, aw.T @ y)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(sol)):
        return None
    sol[0] -= sol[1] * xm
    return sol


def _paper_scalar(t_us: int, w: float, t_prev_us: int, w_prev: float, speed: float) -> float:
    """:func:`paper_distance` for one pair of detections, without NumPy's per-call cost."""
    dw = w - w_prev
    if not dw > 0:
        return math.nan
    d = speed * (t_us - t_prev_us) * 1e-6 * w_prev / dw
    return d if math.isfinite(d) else math.nan


def _median(values: list) -> float:
    """``np.median`` of a short list of floats (the same value), without NumPy's cost."""
    s = sorted(values)
    n = len(s)
    return float(s[n // 2]) if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2


GATE_SAMPLES = 20
"""Widths in the running median of :attr:`DepthConfig.gate_frac`."""


@dataclass
class DepthState:
    """Explicit state of :class:`DepthEstimator` (made by :meth:`DepthEstimator.reset`)."""

    t: list = field(default_factory=list)
    """Times of the retained detections, µs (the last ``spacing`` and the robust window)."""
    w: list = field(default_factory=list)
    """Their widths, px."""
    phi: list = field(default_factory=list)
    """Their bearings, rad (0 without ``off_axis``)."""
    count: int = 0
    """Detections seen so far (the paper's index ``i`` of the next one)."""
    recent: list = field(default_factory=list)
    """The last :data:`GATE_SAMPLES` corrected widths reported, accepted or not, px."""
    last_t: int | None = None
    """Time of the last detection, µs."""
    first_t: int | None = None
    """Time of the first measured detection, µs (for :attr:`DepthConfig.settle_s`)."""
    fit: tuple | None = None
    """The last robust fit: (time µs, distance along the line of sight m, approach speed
    m/s), for detections that bring no width (one edge in view)."""


class DepthEstimator:
    """Streaming depth estimates, one per pole detection.

    Parameters
    ----------
    config : DepthConfig, optional
    camera : Camera, optional
        The sensor, for the pole's bearing (by default the config's, the DVS128).

    Notes
    -----
    ``distance`` (Eq. 4) is defined from the ``spacing``-th detection on (``i ≥ 10``, counting
    from 0) where the width grew; ``distance_robust`` once the window holds ``min_points``
    detections spanning ``min_span_s`` and its slope is known within ``max_slope_error``.
    Elsewhere the fields are NaN, never inf. A detection
    made from one edge (``edges = 1``: its width is the track's, not a measurement) enters
    neither estimator: Eq. 4 gives NaN there and the robust estimate is the last fit carried
    forward at the approach speed; so is a pole predicted by the detector's track with no
    edge seen (``edges = 0``).

    Examples
    --------
    >>> from eventkit.perception.pole.detector import POLE_DTYPE
    >>> poles = np.zeros(12, POLE_DTYPE)
    >>> poles["t"] = np.arange(12) * 500_000
    >>> poles["width"] = 4.0 + 0.1 * np.arange(12)   # grows 1 px in 10 detections (5 s)
    >>> poles["offset"], poles["edges"] = 63.5, 2      # on the optical axis
    >>> out = DepthEstimator().process(poles)
    >>> bool(np.isnan(out["distance"][:10]).all()), round(float(out["distance"][10]), 9)
    (True, 0.8)
    """

    def __init__(self, config: DepthConfig | None = None, *, camera: Camera | None = None):
        self.config = (config if config is not None else DepthConfig()).on(camera)
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built estimator."""
        self.state = DepthState()

    def process(self, poles: np.ndarray, until: int | None = None) -> np.ndarray:
        """Consume pole detections; return one depth row per detection.

        Parameters
        ----------
        poles : (N,) structured ndarray with fields ``t`` (µs) and ``width`` (px)
            Usually :data:`~eventkit.perception.pole.detector.POLE_DTYPE`, in time order;
            ``offset`` (px) and
            ``edges`` are used when present.
        until : int, optional
            Accepted for the stage protocol's uniformity; nothing is ever pending here.

        Returns
        -------
        depth : (N,) structured ndarray of :data:`DEPTH_DTYPE`
        """
        names = getattr(getattr(poles, "dtype", None), "names", None) or ()
        if "t" not in names or "width" not in names or poles.ndim != 1:
            raise EventkitError(
                "depth: expected a 1-D structured array with fields 't' and 'width' "
                "(eventkit.perception.pole.detector.POLE_DTYPE), "
                f"got dtype {getattr(poles, 'dtype', None)}"
            )
        cfg = self.config
        st = self.state
        check_monotonic(poles["t"], previous=st.last_t, where="depth: poles")
        out = np.empty(poles.size, DEPTH_DTYPE)
        if cfg.off_axis and "offset" in names:
            phi = cfg.camera.bearing_rad(poles["offset"])
        else:
            phi = np.zeros(poles.size)
        edges = poles["edges"] if "edges" in names else np.full(poles.size, 2)
        for n, (t, w, p, e) in enumerate(zip(poles["t"].tolist(), poles["width"].tolist(),
                                             phi.tolist(), edges.tolist(), strict=True)):
            if e != 2 or not math.isfinite(p):
                out[n] = (t, math.nan, self._carried(t, p))
            else:
                out[n] = (t, *self._measured(t, w, p))
            st.last_t = t
        return out

    def _measured(self, t: int, w: float, phi: float) -> tuple[float, float]:
        cfg = self.config
        st = self.state
        window_us = cfg.window_s * 1e6
        corrected = w * math.cos(phi) ** 2
        st.recent = (st.recent + [corrected])[-GATE_SAMPLES:]
        if len(st.recent) >= GATE_SAMPLES // 4 and cfg.gate_frac > 0:
            med = _median(st.recent)
            if abs(corrected - med) > cfg.gate_frac * med:
                return math.nan, self._carried(t, phi)  # a wrong pairing, not the pole
        st.t.append(t)
        st.w.append(w)
        st.phi.append(phi)
        # keep the robust window and at least spacing+1 detections
        while len(st.t) > cfg.spacing + 1 and st.t[0] <= t - window_us:
            del st.t[0], st.w[0], st.phi[0]
        d_paper = math.nan
        if st.count >= cfg.spacing:
            d_paper = _paper_scalar(t, w, st.t[-1 - cfg.spacing], st.w[-1 - cfg.spacing],
                                    cfg.speed_m_s)
        st.count += 1
        if st.first_t is None:
            st.first_t = t
        start = max(t - window_us, st.first_t + cfg.settle_s * 1e6 - 1)
        i0 = 0
        while i0 < len(st.t) - 1 and st.t[i0] <= start:
            i0 += 1
        if not (len(st.t) - i0 >= cfg.min_points and (t - st.t[i0]) * 1e-6 >= cfg.min_span_s):
            return d_paper, math.nan
        phis = np.array(st.phi[i0:])
        speed = cfg.speed_m_s * math.cos(float(np.mean(phis)))  # along the line of sight
        widths = np.array(st.w[i0:]) * np.cos(phis) ** 2       # fW / D: no swing left
        ts = np.array(st.t[i0:])
        fit = robust_fit(ts, widths, outlier_px=cfg.outlier_px, period_s=cfg.period_s,
                         start_lag_s=cfg.start_lag_s)
        if fit is None:
            return d_paper, math.nan
        alpha, beta, keep, rel_se = fit
        if cfg.max_slope_error > 0 and not rel_se <= cfg.max_slope_error:
            return d_paper, math.nan  # the width's growth is not known yet
        dist = -speed * alpha / beta
        recent = keep & (ts > t - cfg.recent_s * 1e6)
        if cfg.recent_s > 0 and recent.any():
            # Eq. 3 with the fitted scale f·W = −v/β and the latest widths, at their mean
            # time, moved on to now at the approach speed (ours)
            lag_s = (crawl_us(t, cfg.start_lag_s)
                     - float(np.mean(crawl_us(ts[recent], cfg.start_lag_s)))) * 1e-6
            dist = -speed / beta * float(np.mean(1.0 / widths[recent])) - speed * lag_s
        if not math.isfinite(dist):
            return d_paper, math.nan
        st.fit = (t, dist, speed)
        return d_paper, dist * math.cos(phi)

    def _carried(self, t: int, phi: float) -> float:
        """The last robust fit carried forward to ``t`` at its approach speed (NaN if none,
        or older than the window)."""
        fit = self.state.fit
        if fit is None or not math.isfinite(phi) or (t - fit[0]) * 1e-6 > self.config.window_s:
            return math.nan
        return (fit[1] - fit[2] * (t - fit[0]) * 1e-6) * math.cos(phi)

    def finish(self) -> np.ndarray:
        """Nothing is pending: every detection got its row in :meth:`process`."""
        return np.empty(0, DEPTH_DTYPE)

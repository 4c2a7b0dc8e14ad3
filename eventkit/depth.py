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
calibration (DESIGN.md), not from ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eventkit.errors import ConfigError, EventkitError
from eventkit.events import check_monotonic

DEPTH_DTYPE = np.dtype([("t", "<i8"), ("distance", "<f8"), ("distance_robust", "<f8")])
"""dtype of a depth estimate, one per pole detection: ``t`` µs (the pole's), ``distance`` m
(Eq. 4; NaN where undefined), ``distance_robust`` m (our sliding-window fit; NaN where
undefined)."""


@dataclass(frozen=True, kw_only=True)
class DepthConfig:
    """Parameters of :class:`DepthEstimator`.

    Examples
    --------
    >>> DepthConfig().speed_m_s, DepthConfig().spacing
    (0.04, 10)
    """

    speed_m_s: float = 0.04
    """Forward speed ``v``, m/s (paper, Sect. 6: 0.04 m/s; Algorithm 3's header "0.4" is a
    slip)."""
    spacing: int = 10
    """Eq. 4: detections between the two compared (paper, Sect. 5: "the interval is 10")."""
    window_s: float = 10.0
    """Robust: length of the sliding window, s (ours; at 2.5 m the width grows by only
    ≈ 0.08 px/s, so the slope needs seconds of data; DESIGN.md, "Depth resolution")."""
    min_points: int = 20
    """Robust: fewest detections in the window for an estimate (ours)."""
    min_span_s: float = 1.0
    """Robust: shortest time spanned by the window's detections, s (ours)."""
    outlier_px: float = 3.0
    """Robust: detections whose width is further than this many robust standard deviations
    (from the median absolute residual, at least 0.1 px) from the first fit are dropped
    before refitting (ours; a wrong pairing gives a wrong width)."""

    def __post_init__(self) -> None:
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
        for name, lo in (("spacing", 1), ("min_points", 3)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ConfigError(f"depth.{name}={v!r}: must be an integer >= {lo}")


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
    t = np.asarray(t_us, np.float64)
    w = np.asarray(w, np.float64)
    ok = np.isfinite(w) & (w > 0)
    t, w = t[ok], w[ok]
    if t.size < 3:
        return math.nan
    x = (t - t[-1]) * 1e-6
    keep = np.ones(t.size, bool)
    for it in range(2):
        ab = _wls(x[keep], 1.0 / w[keep], w[keep] ** 4)
        if ab is None:
            return math.nan
        if it == 1:
            break
        # residuals in px: the fitted width against the measured one
        with np.errstate(divide="ignore", invalid="ignore"):
            fit_w = 1.0 / (ab[0] + ab[1] * x)
        resid = np.where(np.isfinite(fit_w) & (fit_w > 0), w - fit_w, np.inf)
        scale = max(1.4826 * float(np.median(np.abs(resid[np.isfinite(resid)]))), 0.1) \
            if np.isfinite(resid).any() else 0.1
        keep = np.abs(resid) <= outlier_px * scale
        if keep.sum() < 3:
            return math.nan
    alpha, beta = ab
    if not (beta < 0 and alpha > 0):
        return math.nan
    d = -speed_m_s * alpha / beta
    return d if math.isfinite(d) else math.nan


def _wls(x, y, wt):
    """Weighted least squares of ``y = a + b·x``; None if degenerate."""
    sw = wt.sum()
    if not sw > 0:
        return None
    xm = (wt * x).sum() / sw
    ym = (wt * y).sum() / sw
    sxx = (wt * (x - xm) ** 2).sum()
    if not sxx > 0:
        return None
    b = (wt * (x - xm) * (y - ym)).sum() / sxx
    a = ym - b * xm
    return float(a), float(b)


@dataclass
class DepthState:
    """Explicit state of :class:`DepthEstimator` (made by :meth:`DepthEstimator.reset`)."""

    t: list = field(default_factory=list)
    """Times of the retained detections, µs (the last ``spacing`` and the robust window)."""
    w: list = field(default_factory=list)
    """Their widths, px."""
    count: int = 0
    """Detections seen so far (the paper's index ``i`` of the next one)."""
    last_t: int | None = None
    """Time of the last detection, µs."""


class DepthEstimator:
    """Streaming depth estimates, one per pole detection.

    Parameters
    ----------
    config : DepthConfig, optional

    Notes
    -----
    ``distance`` (Eq. 4) is defined from the ``spacing``-th detection on (``i ≥ 10``, counting
    from 0) where the width grew; ``distance_robust`` once the window holds ``min_points``
    detections spanning ``min_span_s``. Elsewhere the fields are NaN, never inf.

    Examples
    --------
    >>> from eventkit.pole import POLE_DTYPE
    >>> poles = np.zeros(12, POLE_DTYPE)
    >>> poles["t"] = np.arange(12) * 500_000
    >>> poles["width"] = 4.0 + 0.1 * np.arange(12)   # grows 1 px in 10 detections (5 s)
    >>> out = DepthEstimator().process(poles)
    >>> bool(np.isnan(out["distance"][:10]).all()), round(float(out["distance"][10]), 9)
    (True, 0.8)
    """

    def __init__(self, config: DepthConfig | None = None):
        self.config = config if config is not None else DepthConfig()
        self.reset()

    def reset(self) -> None:
        """Return to the state of a freshly built estimator."""
        self.state = DepthState()

    def process(self, poles: np.ndarray, until: int | None = None) -> np.ndarray:
        """Consume pole detections; return one depth row per detection.

        Parameters
        ----------
        poles : (N,) structured ndarray with fields ``t`` (µs) and ``width`` (px)
            Usually :data:`~eventkit.pole.POLE_DTYPE`, in time order.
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
                f"(eventkit.pole.POLE_DTYPE), got dtype {getattr(poles, 'dtype', None)}"
            )
        cfg = self.config
        st = self.state
        check_monotonic(poles["t"], previous=st.last_t, where="depth: poles")
        out = np.empty(poles.size, DEPTH_DTYPE)
        window_us = cfg.window_s * 1e6
        for n, (t, w) in enumerate(zip(poles["t"].tolist(), poles["width"].tolist(),
                                       strict=True)):
            st.t.append(t)
            st.w.append(w)
            # keep the robust window and at least spacing+1 detections
            while len(st.t) > cfg.spacing + 1 and st.t[0] <= t - window_us:
                del st.t[0], st.w[0]
            d_paper = math.nan
            if st.count >= cfg.spacing:
                d_paper = float(paper_distance(t, w, st.t[-1 - cfg.spacing],
                                               st.w[-1 - cfg.spacing], cfg.speed_m_s))
            i0 = 0
            while st.t[i0] <= t - window_us:
                i0 += 1
            d_rob = math.nan
            if (len(st.t) - i0 >= cfg.min_points
                    and (t - st.t[i0]) * 1e-6 >= cfg.min_span_s):
                d_rob = robust_distance(np.array(st.t[i0:]), np.array(st.w[i0:]),
                                        cfg.speed_m_s, outlier_px=cfg.outlier_px)
            out[n] = (t, d_paper, d_rob)
            st.count += 1
            st.last_t = t
        return out

    def finish(self) -> np.ndarray:
        """Nothing is pending: every detection got its row in :meth:`process`."""
        return np.empty(0, DEPTH_DTYPE)

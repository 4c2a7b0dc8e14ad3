"""Head-motion analysis: the snake's periodic lateral head swing (paper, Sect. 5–6, Eq. 5).

While the robot goes straight its head swings sideways almost sinusoidally (paper: 0.112 m
at 0.319 Hz). :func:`lateral_line` and :func:`lateral_moving_average` turn the camera's
positions into that lateral trajectory ``y(t)`` (the signed distance from the mean path);
:func:`analyse_head_motion` finds its dominant frequency and amplitude with sub-bin accuracy
and reconstructs it, and :func:`amplitude_spectrum` is the spectrum it searches (the same
detrending, Hann window and zero padding);
:func:`fit_camera_offset_model` fits Eq. 5, ``y = a·sin θ_head + b`` (paper: a = −0.124 m,
b = −0.010 m), which the controller uses as the camera's offset. The head-motion
calibration (:mod:`recorders.calibration`), the replay stage ``headmotion``
(:mod:`pipelines.headmotion`) and Figure 5 (:mod:`pipelines.figures`) all use these.

Notes
-----
Times are integer µs (the project's clock), lateral positions m, angles rad. Sign of ``y``:
the camera's lateral offset from the body's axis, + to the right (the controller's sign).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from eventkit.errors import EventkitError


@dataclass(frozen=True, kw_only=True, eq=False)
class HeadMotion:
    """Dominant sinusoid of a lateral trajectory.

    The model is ``y(t) = offset + drift·τ + amplitude·sin(2π·frequency·τ + phase)`` with
    ``τ = (t − t0_us)·1e-6`` s. (Compared by identity: it holds arrays.)
    """

    frequency_hz: float
    """Refined frequency, Hz (least-squares sine fit)."""
    amplitude_m: float
    """Refined amplitude (half the peak-to-peak swing), m."""
    phase: float
    """Phase at ``t0_us``, rad, of the sine."""
    offset: float
    """Mean lateral position, m."""
    drift_m_s: float
    """Linear drift, m/s (0 when not fitted)."""
    t0_us: int
    """Time origin of ``phase`` and ``drift``, µs (the first sample)."""
    frequency_fft_hz: float
    """Frequency from the windowed FFT alone (Hann window, interpolated peak), Hz."""
    amplitude_fft_m: float
    """Amplitude from the windowed FFT alone (corrected for the window's gain and for the
    peak's position between bins), m."""
    rms_residual_m: float
    """RMS of the data minus :attr:`reconstructed`, m."""
    t_us: np.ndarray
    """(N,) int64: sample times, µs (a copy of the input)."""
    reconstructed: np.ndarray
    """(N,) float64: the fitted model at ``t_us``, m."""

    def evaluate(self, t_us) -> np.ndarray:
        """The fitted model at times ``t_us`` (µs), m."""
        tau = (np.asarray(t_us, np.float64) - self.t0_us) * 1e-6
        return (self.offset + self.drift_m_s * tau
                + self.amplitude_m * np.sin(2 * np.pi * self.frequency_hz * tau + self.phase))


@dataclass(frozen=True, kw_only=True)
class CameraOffsetModel:
    """Eq. 5 with a phase term: ``y = a·sin θ(t) + c·sin θ(t − lag) + b``.

    ``c = 0`` is the paper's Eq. 5. The head's sideways offset and its angle swing at the
    gait's frequency but not in phase (the head slides sideways while it yaws): measured on
    our snake, ``y`` lags ``sin θ`` by 0.95 s of the 3.1 s period, so Eq. 5 alone leaves an
    RMS residual of 0.071 m of the 0.106 m swing; the term in ``θ`` a quarter period earlier
    (``lag``) takes it to 0.011 m.
    """

    a: float
    """m per unit of ``sin θ_head`` (paper: −0.124)."""
    b: float
    """m (paper: −0.010)."""
    rms_residual_m: float
    """RMS of the fit's residuals, m."""
    n: int
    """Samples used."""
    c: float = 0.0
    """m per unit of ``sin θ_head(t − lag)`` (ours; 0 in the paper's Eq. 5)."""

    def __call__(self, head_angle_rad, head_angle_lag_rad=0.0):
        """The modelled camera offset, m, for head angles (and lagged ones) in rad."""
        return (self.a * np.sin(np.asarray(head_angle_rad, np.float64)) + self.b
                + self.c * np.sin(np.asarray(head_angle_lag_rad, np.float64)))


def lateral_line(t_us, xy) -> np.ndarray:
    """Signed distance from the least-squares straight path, m (+ = right of travel).

    The path runs through the mean position along the direction from the first to the last
    position; the part of the offset linear in time (a slightly oblique path) is removed.
    The head-motion calibration's straight crawl and the replay stage's short spans use it.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Sample times, µs.
    xy : (N, 2) float ndarray
        Positions in the floor plane, m.

    Raises
    ------
    EventkitError
        The first and last positions coincide (no direction of travel).

    Examples
    --------
    >>> t = np.arange(0, 10_000_000, 10_000)
    >>> y = 0.04e-6 * t                                      # heading +y at 0.04 m/s
    >>> x = -0.1 * np.sin(2 * np.pi * 0.32e-6 * t)           # swinging to the left first
    >>> lat = lateral_line(t, np.stack([x, y], axis=1))
    >>> round(float(lat.max()), 1), bool(lat[78] < 0)       # 0.1 m; left at a quarter period
    (0.1, True)
    """
    t = np.asarray(t_us, np.float64)
    xy = np.asarray(xy, np.float64)
    direction = xy[-1] - xy[0]
    norm = np.linalg.norm(direction)
    if norm == 0:
        raise EventkitError("headmotion: the camera did not move; no direction of travel")
    direction = direction / norm
    right = np.array([direction[1], -direction[0]])
    lateral = (xy - xy.mean(axis=0)) @ right
    tt = (t - t.mean()) * 1e-6
    return lateral - np.dot(tt, lateral) / np.dot(tt, tt) * tt


def _box_kernel(width_samples: float) -> np.ndarray:
    """Discrete box of length ``width_samples`` (fractional): each sample weighs the overlap
    of its cell ``[k − ½, k + ½]`` with ``[−w/2, w/2]``; the weights sum to 1."""
    r = width_samples / 2
    k = np.arange(-math.ceil(r), math.ceil(r) + 1, dtype=np.float64)
    w = np.clip(np.minimum(r, k + 0.5) - np.maximum(-r, k - 0.5), 0.0, 1.0)
    return w / w.sum()


def lateral_moving_average(t_us, xy, period_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Signed distance from the moving-average path, m (+ = right of travel).

    The mean path is the centred moving average of ``xy`` over exactly ``period_s`` (one gait
    period), which removes a periodic swing of that period and its harmonics and follows a
    curving path; the direction of travel is the mean path's local tangent.

    Returns
    -------
    t_us : (M,) int64
        The samples where the whole window fits (half a period lost at each end).
    lateral : (M,) float64
        m.
    speed_m_s : float
        Arc length of the mean path over its duration.

    Examples
    --------
    >>> t = np.arange(0, 20_000_000, 10_000)
    >>> s = 0.04e-6 * t                                       # 0.04 m/s along a circle
    >>> rad = 2.0                                             # of radius 2 m (turning left)
    >>> c = np.stack([rad * np.sin(s / rad), rad * (1 - np.cos(s / rad))], axis=1)
    >>> normal = np.stack([np.sin(s / rad), -np.cos(s / rad)], axis=1)   # right of travel
    >>> xy = c + 0.05 * np.sin(2 * np.pi * 0.32e-6 * t)[:, None] * normal
    >>> tt, lat, v = lateral_moving_average(t, xy, 1 / 0.32)
    >>> round(float(np.abs(lat).max()), 3), round(v, 3)
    (0.05, 0.04)
    """
    t = np.asarray(t_us, np.int64)
    xy = np.asarray(xy, np.float64)
    dt = float(np.median(np.diff(t))) * 1e-6
    kernel = _box_kernel(period_s / dt)
    half = kernel.size // 2
    if t.size < kernel.size + 2:
        raise EventkitError(f"headmotion: {t.size} samples span less than one gait period "
                            f"({period_s:.3g} s)")
    mean = np.stack([np.convolve(xy[:, j], kernel, mode="valid") for j in range(2)], axis=1)
    inner = slice(half, t.size - half)
    tangent = np.gradient(mean, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    right = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    lateral = np.sum((xy[inner] - mean) * right, axis=1)
    t_in = t[inner]
    length = float(np.sum(np.linalg.norm(np.diff(mean, axis=0), axis=1)))
    speed = float(length / ((t_in[-1] - t_in[0]) * 1e-6))
    return t_in.copy(), lateral, speed


def _as_series(t_us, y, where: str):
    t = np.asarray(t_us)
    y = np.asarray(y, np.float64)
    if t.ndim != 1 or y.shape != t.shape:
        raise EventkitError(f"{where}: t and y must be 1-D of one length, got {t.shape}, "
                            f"{y.shape}")
    if t.size < 8:
        raise EventkitError(f"{where}: need at least 8 samples, got {t.size}")
    if not np.all(np.isfinite(y)):
        raise EventkitError(f"{where}: y holds NaN or inf; drop those samples first")
    t = t.astype(np.int64)
    if np.any(np.diff(t) <= 0):
        raise EventkitError(f"{where}: sample times must increase strictly")
    return t, y


def _design(tau, f, drift: bool):
    cols = [np.ones_like(tau)]
    if drift:
        cols.append(tau)
    w = 2 * np.pi * f * tau
    cols += [np.sin(w), np.cos(w)]
    return np.stack(cols, axis=1)


def _fit_at(tau, y, f, drift):
    a = _design(tau, f, drift)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    return coef, float(resid @ resid)


def _sine_fit(tau, y, f0, bounds, drift, max_iter: int = 50):
    """The four-parameter sine fit of IEEE Std 1057 (Gauss-Newton on the frequency, the
    other parameters linear given it), from ``f0`` and kept within ``bounds``.

    Each step linearises the sine in ``f`` (column ``2πτ·(A cos − B sin)``); a step that
    does not lower the squared residual is halved. The search starts from the best of
    ``f0`` and 9 frequencies spread over ``bounds``. It replaces a bounded Brent search
    (scipy.optimize), whose import alone took 0.4 s of every replay's start-up.
    """
    lo, hi = bounds
    # start from the best of f0 and a coarse grid: the residual has a local minimum about
    # every 1/T Hz, and Gauss-Newton only finds the one whose basin it starts in
    starts = [f0, *np.linspace(lo, hi, 9)]
    fits = [_fit_at(tau, y, f, drift) for f in starts]
    best = int(np.argmin([cost for _, cost in fits]))
    f, (coef, cost) = starts[best], fits[best]
    tol = 1e-9 * max(f0, 1.0)
    for _ in range(max_iter):
        w = 2 * np.pi * f * tau
        a_s, a_c = coef[-2], coef[-1]
        jac = np.column_stack([_design(tau, f, drift),
                               2 * np.pi * tau * (a_s * np.cos(w) - a_c * np.sin(w))])
        step = float(np.linalg.lstsq(jac, y, rcond=None)[0][-1])
        while abs(step) > tol:
            f_new = min(max(f + step, lo), hi)
            coef_new, cost_new = _fit_at(tau, y, f_new, drift)
            if cost_new <= cost:
                break
            step /= 2
        else:
            break  # no smaller residual within the tolerance: converged
        done = abs(f_new - f) <= tol
        f, coef, cost = f_new, coef_new, cost_new
        if done:
            break
    return f, coef


def _detrended(tau: np.ndarray, y: np.ndarray, drift: bool) -> np.ndarray:
    """``y`` minus its least-squares mean (and linear drift in ``tau`` if ``drift``)."""
    base = np.stack([np.ones_like(tau), tau] if drift else [np.ones_like(tau)], axis=1)
    coef, *_ = np.linalg.lstsq(base, y, rcond=None)
    return y - base @ coef


def _windowed_spectrum(tau: np.ndarray, r: np.ndarray, zero_pad: int, *, where: str,
                       resample: bool = False):
    """The uniform grid, Hann window and zero-padded FFT of a (detrended) series.

    ``r`` sampled at ``tau`` (s from the first sample) is put on the grid of the median step
    (linear interpolation: always with ``resample``, else only where the sampling is not
    uniform), multiplied by a Hann window and transformed with at least ``zero_pad`` times
    its length (a power of 2).

    Returns
    -------
    dt, grid, ru, win, freqs, magnitude
        The step (s), the grid (s), the series on it, the window, the FFT's frequencies (Hz)
        and magnitudes ``|rfft(ru·win)|``.
    """
    dt = float(np.median(np.diff(tau)))
    if not dt > 0:
        raise EventkitError(f"{where}: sample times must increase")
    n = int(round(tau[-1] / dt)) + 1
    grid = np.arange(n) * dt
    uniform = not resample and n == tau.size and np.allclose(tau, grid, rtol=0,
                                                             atol=1e-3 * dt)
    ru = r if uniform else np.interp(grid, tau, r)
    win = np.hanning(n)
    nfft = int(2 ** math.ceil(math.log2(n * zero_pad)))
    magnitude = np.abs(np.fft.rfft(ru * win, nfft))
    return dt, grid, ru, win, np.fft.rfftfreq(nfft, dt), magnitude


def amplitude_spectrum(t_us, y, *, zero_pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a trajectory, scaled so a sine of amplitude A peaks at A.

    The steps of :func:`analyse_head_motion` (1 to 3): the least-squares line through ``y``
    is removed, the samples are put on a uniform grid (linear interpolation; a no-op for
    uniform sampling), multiplied by a Hann window and zero-padded to at least ``zero_pad``
    times their length; magnitudes are divided by half the window's sum (its coherent gain),
    so the peak's height is the sine's amplitude.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Sample times, µs, increasing.
    y : (N,) float ndarray
        Positions, m.
    zero_pad : int
        Zero-padding factor (a finer frequency grid; no new information).

    Returns
    -------
    freqs : (M,) float ndarray
        Hz, from 0 to the Nyquist frequency.
    amplitude : (M,) float ndarray
        m (the unit of ``y``).

    Examples
    --------
    >>> t = np.arange(0, 40_000_000, 20_000)                       # 40 s at 50 Hz
    >>> f, a = amplitude_spectrum(t, 0.112 * np.sin(2 * np.pi * 0.319 * t * 1e-6))
    >>> round(float(f[np.argmax(a)]), 2), round(float(a.max()), 3)
    (0.32, 0.112)
    """
    t = np.asarray(t_us, np.float64)
    y = np.asarray(y, np.float64)
    if t.ndim != 1 or t.shape != y.shape or t.size < 8:
        raise EventkitError(f"amplitude_spectrum: need two 1-D arrays of one length >= 8, "
                            f"got {t.shape} and {y.shape}")
    tau = (t - t[0]) * 1e-6
    r = _detrended(tau, y, drift=True)
    _, _, _, win, freqs, magnitude = _windowed_spectrum(
        tau, r, max(int(zero_pad), 1), where="amplitude_spectrum", resample=True)
    return freqs, 2.0 * magnitude / win.sum()


def analyse_head_motion(t_us, y, *, detrend: bool = True, min_frequency_hz: float = 0.05,
                        max_frequency_hz: float | None = None, refine: bool = True,
                        zero_pad: int = 4) -> HeadMotion:
    """Dominant frequency and amplitude of a lateral trajectory, with sub-bin accuracy.

    1. Remove the mean (and a linear drift if ``detrend``) by least squares.
    2. Resample onto a uniform grid if the sampling is not uniform (linear interpolation).
    3. Hann window, zero-padded FFT (``zero_pad`` times the length); take the largest peak
       between ``min_frequency_hz`` and ``max_frequency_hz``, interpolate its position with a
       parabola through the log magnitudes of its neighbours (Gaussian interpolation) and
       correct the amplitude for the window's coherent gain.
    4. If ``refine``, a least-squares fit of ``offset + drift·τ + A·sin(2πfτ + φ)`` to the
       original samples, searching ``f`` within one FFT bin of the FFT's estimate (the
       amplitude and phase are linear given ``f``).

    Parameters
    ----------
    t_us : (N,) int ndarray
        Sample times, µs, strictly increasing.
    y : (N,) float ndarray
        Lateral position, m.
    detrend : bool
        Fit and remove a linear drift (the robot may not go perfectly straight).
    min_frequency_hz, max_frequency_hz : float
        Band searched for the peak (default: 0.05 Hz to Nyquist).
    refine : bool
        Refine by the least-squares sine fit (else the FFT values are reported).
    zero_pad : int
        Zero-padding factor of the FFT.

    Returns
    -------
    HeadMotion

    Examples
    --------
    >>> t = np.arange(0, 30_000_000, 10_000)              # 30 s at 100 Hz
    >>> y = 0.112 * np.sin(2 * np.pi * 0.319 * t * 1e-6 + 0.3) - 0.01
    >>> hm = analyse_head_motion(t, y)
    >>> round(hm.frequency_hz, 6), round(hm.amplitude_m, 6), round(hm.offset, 6)
    (0.319, 0.112, -0.01)
    """
    t, y = _as_series(t_us, y, "headmotion")
    if zero_pad < 1:
        raise EventkitError(f"headmotion: zero_pad={zero_pad!r} must be >= 1")
    t0 = int(t[0])
    tau = (t - t0) * 1e-6
    r = _detrended(tau, y, detrend)
    dt, grid, ru, win, freqs, spec = _windowed_spectrum(tau, r, zero_pad, where="headmotion")
    n = grid.size
    fmax = max_frequency_hz if max_frequency_hz is not None else freqs[-1]
    band = (freqs >= min_frequency_hz) & (freqs <= fmax)
    if not band.any():
        raise EventkitError(
            f"headmotion: no FFT bin between {min_frequency_hz} and {fmax} Hz "
            f"(record of {tau[-1]:.3g} s sampled every {dt:.3g} s)"
        )
    idx = np.flatnonzero(band)
    k = int(idx[np.argmax(spec[idx])])
    delta = 0.0
    if 0 < k < spec.size - 1 and spec[k - 1] > 0 and spec[k + 1] > 0:
        lm, l0, lp = np.log(spec[k - 1]), np.log(spec[k]), np.log(spec[k + 1])
        den = lm - 2 * l0 + lp
        if den < 0:
            delta = 0.5 * (lm - lp) / den
    df = freqs[1] - freqs[0]
    f_fft = float(freqs[k] + delta * df)
    # amplitude: the window's response at the interpolated frequency, evaluated exactly
    ph = np.exp(-2j * np.pi * f_fft * grid)
    a_fft = float(2 * np.abs((ru * win) @ ph) / win.sum())
    if not refine:
        coef, _ = _fit_at(tau, y, f_fft, detrend)
        f_best = f_fft
    else:
        bin_hz = 1.0 / (n * dt)
        lo, hi = max(f_fft - bin_hz, 1e-9), f_fft + bin_hz
        f_best, coef = _sine_fit(tau, y, f_fft, (lo, hi), detrend)
    offset = float(coef[0])
    drift = float(coef[1]) if detrend else 0.0
    a_s, a_c = float(coef[-2]), float(coef[-1])
    amp = math.hypot(a_s, a_c)
    phase = math.atan2(a_c, a_s)
    a_out = amp if refine else a_fft
    result_t = t.copy()
    tau_all = (result_t - t0) * 1e-6
    recon = offset + drift * tau_all + a_out * np.sin(2 * np.pi * f_best * tau_all + phase)
    rms = float(np.sqrt(np.mean((y - recon) ** 2)))
    return HeadMotion(frequency_hz=f_best, amplitude_m=a_out, phase=phase, offset=offset,
                      drift_m_s=drift, t0_us=t0, frequency_fft_hz=f_fft,
                      amplitude_fft_m=a_fft, rms_residual_m=rms, t_us=result_t,
                      reconstructed=recon)


def fit_camera_offset_model(head_angle_rad, lateral_m,
                            head_angle_lag_rad=None) -> CameraOffsetModel:
    """Least-squares fit of Eq. 5, ``y = a·sin θ_head + b`` (``+ c·sin θ_lag`` if given).

    Parameters
    ----------
    head_angle_rad : (N,) float ndarray
        Head angle, rad (the angle the controller will be given).
    lateral_m : (N,) float ndarray
        The camera's lateral offset, m, + to the right.
    head_angle_lag_rad : (N,) float ndarray, optional
        The head angle a fixed lag earlier at each sample (the phase term; see
        :class:`CameraOffsetModel`). Omitted: the paper's Eq. 5, ``c = 0``.

    Returns
    -------
    CameraOffsetModel

    Examples
    --------
    >>> th = np.linspace(-0.5, 0.5, 101)
    >>> m = fit_camera_offset_model(th, -0.124 * np.sin(th) - 0.010)
    >>> round(m.a, 9), round(m.b, 9)
    (-0.124, -0.01)
    """
    th = np.asarray(head_angle_rad, np.float64)
    y = np.asarray(lateral_m, np.float64)
    lag = None if head_angle_lag_rad is None else np.asarray(head_angle_lag_rad, np.float64)
    if th.ndim != 1 or th.shape != y.shape or (lag is not None and lag.shape != th.shape):
        raise EventkitError(f"headmotion: angles and offsets must be 1-D of one length, got "
                            f"{th.shape}, {y.shape}")
    ok = np.isfinite(th) & np.isfinite(y)
    if lag is not None:
        ok &= np.isfinite(lag)
    s = np.sin(th[ok])
    if ok.sum() < 3 or np.ptp(s) == 0:
        raise EventkitError("headmotion: the head angle must vary to fit y = a sin(theta) + b "
                            f"({int(ok.sum())} finite samples)")
    cols = [s, np.ones_like(s)] + ([] if lag is None else [np.sin(lag[ok])])
    a = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(a, y[ok], rcond=None)
    resid = y[ok] - a @ coef
    return CameraOffsetModel(a=float(coef[0]), b=float(coef[1]),
                             rms_residual_m=float(np.sqrt(np.mean(resid ** 2))), n=int(ok.sum()),
                             c=float(coef[2]) if lag is not None else 0.0)

"""The DVS pixel emulator: intensity frames in, events out.

The pixel is v2e's (Hu, Liu & Delbruck, "v2e: From Video Frames to Realistic DVS Events",
CVPRW 2021): lin-log photoreceptor, intensity-dependent photoreceptor low-pass filter,
per-pixel ON/OFF threshold mismatch, a memorised reference log intensity per pixel,
refractory period, leak events and shot noise. Event *timing* is ESIM's (Rebecq, Gehrig &
Scaramuzza, "ESIM: an Open Event Camera Simulator", CoRL 2018): between two frames each
pixel's log intensity is interpolated linearly, and every threshold crossing gets its own
time on that line, so a pixel can fire several events per frame interval, each at the moment
the interpolated signal crossed (v2e spreads a frame's events evenly over the interval).

It is a plain library: no MuJoCo here. The recorder renders frames at adaptive times (see
:func:`max_log_change`) and feeds them to :class:`DVSEmulator`; any other frame source works
the same way.

The model, per pixel, between frames at ``t0`` and ``t1`` (µs):

- ``L(t)``: the low-passed lin-log intensity, linear from ``L(t0)`` to ``L(t1)``;
- ``D(t) = L(t) - ref(t)``: the change since the memorised reference. The leak makes the
  reference drift down at ``leak_rate * theta_on`` (ln units per second), so ``D`` is linear
  in ``t`` too, with slope ``(L(t1) - L(t0)) / (t1 - t0) + leak``;
- an ON event when ``D`` reaches ``+theta_on``, OFF when it reaches ``-theta_off``; shot
  noise adds Poisson events of random polarity;
- after every event the reference is the log intensity of that moment (``D = 0``). For
  ``refractory_us`` after it the pixel cannot fire: crossings and shot noise in that time
  are dropped, while ``D`` keeps following the input; if ``|D|`` is past a threshold when
  the period ends, the pixel fires one event at that moment. A fast ramp thus gives one
  event per refractory period, not one per threshold.

See ``docs/dvs.md`` for each parameter, its source and what differs from v2e and ESIM.

Examples
--------
>>> emu = DVSEmulator(DVSConfig.preset("clean"), width=2, height=1, rng=0)
>>> len(emu.process(np.array([[0.2, 0.2]]), 0))        # the first frame only initialises
0
>>> ev = emu.process(np.array([[0.2, 0.2 * np.exp(0.5)]]), 1000)
>>> ev["t"].tolist(), ev["x"].tolist(), ev["p"].tolist()  # crossings at 0.2 and 0.4 of 0.5
([400, 800], [1, 1], [1, 1])
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from eventkit.errors import ConfigError, EventkitError
from eventkit.events import EVENT_DTYPE, empty_events

__all__ = [
    "DVSConfig",
    "DVSState",
    "DVSEmulator",
    "PRESETS",
    "LUMA_WEIGHTS",
    "MAX_LOG_CHANGE",
    "log_intensity",
    "max_log_change",
    "next_step_us",
    "bench",
]

PRESETS = ("clean", "realistic")
"""Names accepted by :meth:`DVSConfig.preset`."""

LUMA_WEIGHTS = (0.299, 0.587, 0.114)
"""Weights of R, G, B in the luma of an RGB frame (ITU-R BT.601, what OpenCV's
``cvtColor(..., COLOR_RGB2GRAY)`` uses and so what v2e's grey frames are made with); the
luma is kept in floating point, not rounded to uint8."""

MAX_LOG_CHANGE = 0.1
"""Default bound on the per-pixel lin-log change between two rendered frames for adaptive
sampling, ln units: half the nominal threshold, so a pixel crosses at most one threshold per
step and linear interpolation of its crossing times stays accurate (ESIM, Sect. 3.2, samples
so that the brightness change per step stays a fraction of the contrast threshold)."""

DN_MAX = 255.0
"""A float intensity of 1.0 is 255 digital numbers (DN), v2e's 8-bit scale."""

_INTENSITY_OFFSET_DN = 20.0
"""v2e's ``rescale_intensity_frame``: the filter's relative speed is (DN + 20) / 275."""


def _is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(
        value, (int, float, np.integer, np.floating))


def _check_number(name: str, value, *, minimum: float, strict: bool) -> None:
    if not _is_number(value):
        raise ConfigError(f"dvs.{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < minimum or (strict and v == minimum):
        op = ">" if strict else ">="
        raise ConfigError(f"dvs.{name}: must be finite and {op} {minimum}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class DVSConfig:
    """Parameters of the DVS pixel. The defaults are v2e's, i.e. the "realistic" preset.

    Examples
    --------
    >>> DVSConfig() == DVSConfig.preset("realistic")
    True
    >>> DVSConfig.preset("clean").refractory_us, DVSConfig.preset("clean").threshold_sigma
    (0, 0.0)
    >>> DVSConfig.preset("clean", threshold_on=0.3).threshold_on
    0.3
    """

    threshold_on: float = 0.2
    """Nominal ON threshold: log-intensity increase (ln units) per ON event (v2e paper and
    ``v2e.py --pos_thres`` default 0.2; ESIM's contrast threshold C)."""

    threshold_off: float = 0.2
    """Nominal OFF threshold: log-intensity decrease (ln units) per OFF event (v2e
    ``--neg_thres`` default 0.2)."""

    threshold_sigma: float = 0.03
    """Per-pixel threshold mismatch: each pixel's ON and OFF thresholds are drawn
    independently from N(threshold, sigma), ln units (v2e ``--sigma_thres`` default 0.03;
    ESIM's sigma_C). 0 gives every pixel the nominal thresholds."""

    threshold_min: float = 0.01
    """Drawn thresholds are clipped to at least this, ln units (v2e clamps at 0.01)."""

    cutoff_hz: float = 300.0
    """3 dB cutoff of the photoreceptor low-pass at full white (255 DN); at intensity DN the
    cutoff is ``cutoff_hz * (DN + 20) / 275``, so dark pixels are slower (v2e
    ``--cutoff_hz`` default 300 and ``rescale_intensity_frame``). 0 disables the filter."""

    lin_log_dn: float = 20.0
    """Lin-log knee in DN (0-255): below it the response is linear,
    ``DN * ln(knee) / knee``, above it ``ln(DN)`` (v2e ``lin_log``, threshold 20 DN). Must be
    above 1. A float frame's intensity 1.0 is 255 DN."""

    leak_rate_hz: float = 0.01
    """Leak: the reference drifts down at ``rate * theta_on`` per second, so a static pixel
    emits ON events at about this rate, Hz (v2e ``--leak_rate_hz`` default 0.01). 0
    disables it."""

    leak_rate_sigma_decades: float = 0.1
    """Per-pixel leak-rate mismatch: a pixel's rate is ``leak_rate_hz * 10**(s * z)``,
    z ~ N(0, 1), s this value (v2e ``noise_rate_cov_decades`` 0.1: log-normal, median
    ``leak_rate_hz``)."""

    shot_noise_rate_hz: float = 0.001
    """Shot noise: Poisson events of random polarity, this rate per pixel, Hz (v2e
    ``--shot_noise_rate_hz`` default 0.001; v2e makes it depend on intensity and threshold,
    this emulator does not). 0 disables it."""

    refractory_us: int = 500
    """Refractory period after each event, µs: crossings and shot noise during it are
    dropped; the reference stays the log intensity at the event, so a change past a
    threshold at the end of the period fires one event then (v2e ``--refractory_period``
    default 0.5 ms)."""

    random_initial_reference: bool = True
    """Start each pixel's reference a uniform random fraction of its ON threshold below the
    first frame's log intensity, so leak events start at once at a steady rate and a pixel's
    first ON event is not synchronised with its neighbours' (early v2e versions did this when
    the leak was on). False: the reference is the first frame."""

    def __post_init__(self) -> None:
        _check_number("threshold_on", self.threshold_on, minimum=0.0, strict=True)
        _check_number("threshold_off", self.threshold_off, minimum=0.0, strict=True)
        _check_number("threshold_sigma", self.threshold_sigma, minimum=0.0, strict=False)
        _check_number("threshold_min", self.threshold_min, minimum=0.0, strict=True)
        _check_number("cutoff_hz", self.cutoff_hz, minimum=0.0, strict=False)
        _check_number("lin_log_dn", self.lin_log_dn, minimum=1.0, strict=True)
        _check_number("leak_rate_hz", self.leak_rate_hz, minimum=0.0, strict=False)
        _check_number("leak_rate_sigma_decades", self.leak_rate_sigma_decades, minimum=0.0,
                      strict=False)
        _check_number("shot_noise_rate_hz", self.shot_noise_rate_hz, minimum=0.0,
                      strict=False)
        if isinstance(self.refractory_us, bool) or not isinstance(
                self.refractory_us, (int, np.integer)) or self.refractory_us < 0:
            raise ConfigError(
                f"dvs.refractory_us: expected an integer >= 0 (µs), got {self.refractory_us!r}"
            )
        if not isinstance(self.random_initial_reference, (bool, np.bool_)):
            raise ConfigError(
                "dvs.random_initial_reference: expected True or False, got "
                f"{self.random_initial_reference!r}"
            )
        for name in ("threshold_on", "threshold_off"):
            if getattr(self, name) < self.threshold_min:
                raise ConfigError(
                    f"dvs.{name}={getattr(self, name)!r} is below dvs.threshold_min="
                    f"{self.threshold_min!r}; lower threshold_min"
                )

    @classmethod
    def preset(cls, name: str, **overrides) -> DVSConfig:
        """A named configuration, optionally with some fields changed.

        Parameters
        ----------
        name : {"clean", "realistic"}
            ``"realistic"``: v2e's defaults (the field defaults above). ``"clean"``: the
            ideal pixel, as v2e's ``--dvs_params clean`` but without mismatch: nominal
            thresholds everywhere, no low-pass, no leak, no shot noise, no refractory period,
            reference = first frame. Same thresholds and lin-log knee as "realistic".
        **overrides
            Fields to change, e.g. ``threshold_on=0.3``.

        Raises
        ------
        ConfigError
            For an unknown name or field, or an invalid value.
        """
        if name == "realistic":
            fields = {}
        elif name == "clean":
            fields = dict(threshold_sigma=0.0, cutoff_hz=0.0, leak_rate_hz=0.0,
                          shot_noise_rate_hz=0.0, refractory_us=0,
                          random_initial_reference=False)
        else:
            raise ConfigError(
                f"DVSConfig.preset: unknown preset {name!r}; known: {', '.join(PRESETS)}"
            )
        fields.update(overrides)
        try:
            return cls(**fields)
        except TypeError as e:
            raise ConfigError(f"DVSConfig.preset({name!r}): {e}") from e


@dataclass
class DVSState:
    """Everything :class:`DVSEmulator` remembers between frames (plain NumPy, picklable).

    All arrays are ``(height, width)`` float64, C-contiguous, row ``y``, column ``x``.

    Attributes
    ----------
    theta_on, theta_off : ndarray
        Each pixel's ON and OFF threshold, ln units (drawn once, at :meth:`DVSEmulator.reset`).
    leak_rate_hz : ndarray
        Each pixel's leak-event rate, Hz (0 where the leak is off).
    delta : ndarray
        ``D = L - ref`` at ``t_prev``: the log-intensity change since the memorised
        reference; in ``(-theta_off, theta_on)`` except in a refractory period.
    blind_until : ndarray
        End of each pixel's refractory period, µs (absolute, real-valued; ``-inf`` if it
        never fired).
    log_intensity : ndarray or None
        The low-passed lin-log intensity ``L`` at ``t_prev``; None before the first frame.
    rng : numpy.random.Generator
        Source of the shot noise (the mismatch and the initial references are drawn at
        reset).
    t_prev : int or None
        Time of the last frame, µs; None before the first frame.
    n_frames, n_events : int
        Frames and events so far.
    """

    theta_on: np.ndarray
    theta_off: np.ndarray
    leak_rate_hz: np.ndarray
    delta: np.ndarray
    blind_until: np.ndarray
    rng: np.random.Generator
    log_intensity: np.ndarray | None = None
    t_prev: int | None = None
    n_frames: int = 0
    n_events: int = 0

    @property
    def reference(self) -> np.ndarray | None:
        """The memorised reference log intensity ``L - D`` at ``t_prev`` (a new array)."""
        if self.log_intensity is None:
            return None
        return self.log_intensity - self.delta


# --- frames ---------------------------------------------------------------------------------


def _frame_to_dn(frame, width: int | None, height: int | None, where: str) -> np.ndarray:
    """Validate a frame and return its intensity in DN (0-255) as a new float64 (H, W) array."""
    if not isinstance(frame, np.ndarray):
        raise EventkitError(
            f"{where}: expected a frame as a NumPy array, got {type(frame).__name__}"
        )
    shape = frame.shape
    if width is None:
        if frame.ndim not in (2, 3):
            raise EventkitError(
                f"{where}: frame has shape {shape}, expected (H, W) (grey) or (H, W, 3) (RGB)"
            )
        height, width = shape[:2]
    grey = frame.ndim == 2 and shape == (height, width)
    rgb = frame.ndim == 3 and shape == (height, width, 3)
    if not (grey or rgb):
        hint = ""
        if frame.ndim == 3 and shape[:2] == (height, width) and shape[2] == 4:
            hint = "; drop the alpha channel (frame[..., :3])"
        elif frame.ndim in (2, 3) and frame.shape[:2] == (width, height) != (height, width):
            hint = "; the frame looks transposed: frames are (height, width), row = y"
        raise EventkitError(
            f"{where}: frame has shape {shape}, expected ({height}, {width}) (grey) or "
            f"({height}, {width}, 3) (RGB) for the {width}x{height} sensor{hint}"
        )
    if frame.dtype == np.uint8:
        dn = frame.astype(np.float64)
    elif frame.dtype.kind == "f":
        lo = frame.min() if frame.size else 0.0
        hi = frame.max() if frame.size else 0.0
        if not (lo >= 0.0 and hi <= 1.0):  # also catches NaN
            bad = "NaN" if np.isnan(lo) or np.isnan(hi) else f"range [{lo:g}, {hi:g}]"
            raise EventkitError(
                f"{where}: float frame has {bad}; float intensities must be finite and in "
                "[0, 1] (1.0 = white = 255 DN), or pass uint8"
            )
        dn = frame.astype(np.float64) * DN_MAX
    else:
        raise EventkitError(
            f"{where}: frame dtype {frame.dtype} is not supported; pass uint8 (0-255) or "
            "float intensities in [0, 1]"
        )
    if rgb:
        r, g, b = LUMA_WEIGHTS
        dn = dn[..., 0] * r + dn[..., 1] * g + dn[..., 2] * b
    return dn


def _lin_log(dn: np.ndarray, knee: float) -> np.ndarray:
    """v2e's lin-log of DN values: linear below ``knee``, natural log above."""
    out = np.log(np.maximum(dn, knee))
    np.copyto(out, dn * (math.log(knee) / knee), where=dn <= knee)
    return out


def log_intensity(frame: np.ndarray, *, config: DVSConfig | None = None) -> np.ndarray:
    """The lin-log intensity of a frame, as the pixel sees it before the low-pass filter.

    Parameters
    ----------
    frame : (H, W) float or uint8 ndarray, or (H, W, 3) uint8 or float ndarray
        Float intensities in [0, 1] (1.0 = 255 DN), uint8 DN, or RGB (luma with
        :data:`LUMA_WEIGHTS`).
    config : DVSConfig, optional
        Only ``lin_log_dn`` is used (the default 20 DN if omitted).

    Returns
    -------
    log_i : (H, W) float64 ndarray
        ``DN * ln(k) / k`` for ``DN <= k``, ``ln(DN)`` above, with ``k = lin_log_dn``.

    Examples
    --------
    >>> log_intensity(np.array([[0, 10, 20, 255]], dtype=np.uint8)).round(4).tolist()
    [[0.0, 1.4979, 2.9957, 5.5413]]
    """
    cfg = DVSConfig() if config is None else config
    return _lin_log(_frame_to_dn(frame, None, None, "log_intensity"), float(cfg.lin_log_dn))


def max_log_change(frame_a: np.ndarray, frame_b: np.ndarray, *,
                   config: DVSConfig | None = None) -> float:
    """Largest per-pixel change of lin-log intensity between two frames, ln units.

    This is ESIM's adaptive-sampling test. A recorder that has accepted ``frame_a`` at
    ``t`` and rendered a candidate ``frame_b`` at ``t + dt`` accepts it if
    ``max_log_change(frame_a, frame_b) <= MAX_LOG_CHANGE``; otherwise it halves ``dt`` and
    renders again, until the bound holds or ``dt`` reaches its minimum (then it accepts
    anyway). After accepting it may grow ``dt`` again (e.g. double it, or take
    :func:`next_step_us`), never beyond its maximum. The change is measured before the
    low-pass filter, which only makes it smaller, so the bound is conservative.

    Parameters
    ----------
    frame_a, frame_b : ndarray
        Two frames of the same shape, in any form :class:`DVSEmulator` accepts.
    config : DVSConfig, optional
        Only ``lin_log_dn`` is used.

    Returns
    -------
    change : float
        ``max |log_intensity(frame_b) - log_intensity(frame_a)|`` (0.0 for empty frames).

    Examples
    --------
    >>> a = np.full((2, 3), 0.5)
    >>> b = a.copy(); b[1, 2] = 0.5 * np.exp(-0.3)
    >>> round(max_log_change(a, b), 12)
    0.3
    >>> max_log_change(a, b) > MAX_LOG_CHANGE   # too big a step: render one in between
    True
    """
    cfg = DVSConfig() if config is None else config
    a = _frame_to_dn(frame_a, None, None, "max_log_change(frame_a)")
    h, w = a.shape
    b = _frame_to_dn(frame_b, w, h, "max_log_change(frame_b)")
    if a.size == 0:
        return 0.0
    knee = float(cfg.lin_log_dn)
    return float(np.max(np.abs(_lin_log(b, knee) - _lin_log(a, knee))))


def next_step_us(change: float, dt_us: int, *, max_change: float = MAX_LOG_CHANGE,
                 min_dt_us: int = 500, max_dt_us: int = 10_000) -> int:
    """ESIM's step rule: the next frame interval that keeps the log change near the bound.

    With ``change`` the :func:`max_log_change` over the last step of ``dt_us``, the largest
    rate of change is ``change / dt_us``, and the step that would change the log intensity
    by ``max_change`` is ``max_change / rate``; it is clipped to ``[min_dt_us, max_dt_us]``.

    Examples
    --------
    >>> next_step_us(0.05, 2000)      # half the bound used: double the step
    4000
    >>> next_step_us(0.4, 2000)       # four times too much: a quarter of the step
    500
    >>> next_step_us(0.0, 2000)       # nothing moves: the longest step
    10000
    """
    if not (min_dt_us >= 1 and max_dt_us >= min_dt_us and dt_us >= 1):
        raise EventkitError(
            f"next_step_us: need 1 <= min_dt_us <= max_dt_us and dt_us >= 1, got "
            f"min_dt_us={min_dt_us}, max_dt_us={max_dt_us}, dt_us={dt_us}"
        )
    if not change > 0.0:
        return int(max_dt_us)
    step = max_change * dt_us / change
    return int(min(max(math.floor(step), min_dt_us), max_dt_us))


def _check_time(t_us, where: str) -> int:
    if isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer)):
        raise EventkitError(
            f"{where}: t_us must be an integer number of microseconds, got {t_us!r}; "
            "convert seconds with int(round(t_s * 1e6))"
        )
    t = int(t_us)
    if not -(2**62) <= t <= 2**62:
        raise EventkitError(f"{where}: t_us={t} is outside the int64 range used for time")
    return t


# --- the per-pixel loop ---------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _pixel_events_kernel(l0, l1, delta, blind, theta_on, theta_off, leak, t0, dt_us,
                         refractory_us, shot_pix, shot_t, shot_p):
    """Events of every pixel between two frames (the model in the module docstring).

    Flat arrays over the pixels (row-major): ``l0``, ``l1`` the low-passed log intensity at
    ``t0`` and ``t0 + dt_us``; ``delta`` (D at ``t0``, updated to D at ``t1``) and ``blind``
    (refractory end, absolute µs, updated) are state; ``leak`` is the reference's drift,
    ln units per µs. Shot noise: ``shot_pix`` sorted, ``shot_t`` (µs after ``t0``, in
    ``(0, dt_us]``) ascending within a pixel, ``shot_p``.

    Inside the interval times are floats relative to ``t0`` and D is linear in time.
    Whether the pixel fires is decided from D's value at the end of the interval, then the
    crossing time is solved on the line and clipped into ``[tc, dt]``. A pixel released
    from its refractory period with ``|D|`` already past a threshold fires at the release
    time. An event's output time is its time rounded to the nearest µs and clipped to
    ``[1, dt_us]`` (so ``t0 < t <= t1``). A shot-noise event earlier than the next crossing
    goes first; a crossing wins a tie.

    Returns ``(t, pixel, p)``: pixel-major, in time order within a pixel.
    """
    n = l0.shape[0]
    dt = np.float64(dt_us)
    t0f = np.float64(t0)
    refr = np.float64(refractory_us)
    nshot = shot_pix.shape[0]
    cap = 1024
    out_t = np.empty(cap, np.int64)
    out_pix = np.empty(cap, np.int64)
    out_p = np.empty(cap, np.uint8)
    k = 0
    j = 0
    for i in range(n):
        th_on = theta_on[i]
        th_off = theta_off[i]
        lk = leak[i]
        dl = l1[i] - l0[i]
        a = dl / dt + lk
        d = delta[i]
        tc = 0.0  # D = d at time tc
        fresh = True  # tc = 0 and d is still the value carried over from t0
        bu = blind[i] - t0f
        while True:
            if bu > tc:  # refractory: D follows the input, nothing fires before bu
                if bu > dt:
                    d = d + (dl + lk * dt) if fresh else d + a * (dt - tc)
                    break
                d = d + a * (bu - tc)
                tc = bu
                fresh = False
            while j < nshot and shot_pix[j] == i and shot_t[j] < tc:
                j += 1  # shot noise during the refractory period is dropped
            ts = np.inf
            if j < nshot and shot_pix[j] == i:
                ts = shot_t[j]
            tx = np.inf
            px = np.uint8(0)
            d_end = d
            if d >= th_on:  # only just released from the refractory period
                tx = tc
                px = np.uint8(1)
            elif d <= -th_off:
                tx = tc
            else:
                d_end = d + (dl + lk * dt) if fresh else d + a * (dt - tc)
                if d_end >= th_on:
                    px = np.uint8(1)
                    tx = tc + (th_on - d) / a if a > 0.0 else dt
                elif d_end <= -th_off:
                    tx = tc + (-th_off - d) / a if a < 0.0 else dt
                if tx != np.inf:
                    if tx > dt:
                        tx = dt
                    if tx < tc:
                        tx = tc
            if ts < tx:
                te = ts
                p = shot_p[j]
                j += 1
            elif tx != np.inf:
                te = tx
                p = px
            else:
                d = d_end
                break
            if k == cap:
                cap *= 2
                nt = np.empty(cap, np.int64)
                npx = np.empty(cap, np.int64)
                npp = np.empty(cap, np.uint8)
                nt[:k] = out_t[:k]
                npx[:k] = out_pix[:k]
                npp[:k] = out_p[:k]
                out_t = nt
                out_pix = npx
                out_p = npp
            r = math.floor(te + 0.5)
            if r < 1.0:
                r = 1.0
            if r > dt:
                r = dt
            out_t[k] = t0 + np.int64(r)
            out_pix[k] = i
            out_p[k] = p
            k += 1
            d = 0.0  # the reference is the log intensity at the event
            tc = te
            fresh = False
            if refr > 0.0:
                bu = te + refr
                blind[i] = t0f + bu
        delta[i] = d
        while j < nshot and shot_pix[j] == i:
            j += 1
    return out_t[:k], out_pix[:k], out_p[:k]


def _pixel_events_python(l0, l1, delta, blind, theta_on, theta_off, leak, t0, dt_us,
                         refractory_us, shot_pix, shot_t, shot_p):
    """Plain-Python reference of :func:`_pixel_events_kernel`: same contract, same output.

    One pixel at a time, one event at a time, with Python floats and lists. ``D(t)`` is a
    line through ``(now, d)``; the pixel's next event is the earliest of: its release from
    the refractory period if ``|D|`` is past a threshold then, its next threshold crossing,
    its next shot-noise event. After it ``D = 0`` and the refractory period starts.
    """
    dt = float(dt_us)
    t0f = float(t0)
    refr = float(refractory_us)
    shots: dict[int, list[tuple[float, int]]] = {}
    for q, ts, ps in zip(shot_pix.tolist(), shot_t.tolist(), shot_p.tolist(), strict=True):
        shots.setdefault(q, []).append((ts, ps))
    events: list[tuple[int, int, int]] = []
    for i, (a0, a1, d, b, on, off, lk) in enumerate(zip(
            l0.tolist(), l1.tolist(), delta.tolist(), blind.tolist(), theta_on.tolist(),
            theta_off.tolist(), leak.tolist(), strict=True)):
        change = a1 - a0
        slope = change / dt + lk
        pending = list(shots.get(i, []))
        now = 0.0  # D(now) = d
        carried = True  # now = 0 and d is the value carried over from t0

        def at_end(d, now, carried, change=change, slope=slope, lk=lk):
            # D at the end of the interval, if nothing happens before
            return d + (change + lk * dt) if carried else d + slope * (dt - now)

        release = b - t0f
        while True:
            if release > now:  # refractory
                if release > dt:
                    d = at_end(d, now, carried)
                    break
                d, now, carried = d + slope * (release - now), release, False
            pending = [s for s in pending if s[0] >= now]  # noise while refractory is lost
            if d >= on or d <= -off:
                crossing = (now, 1 if d >= on else 0)
            else:
                crossing = None
                d_end = at_end(d, now, carried)
                if d_end >= on:
                    tx = now + (on - d) / slope if slope > 0.0 else dt
                    crossing = (max(min(tx, dt), now), 1)
                elif d_end <= -off:
                    tx = now + (-off - d) / slope if slope < 0.0 else dt
                    crossing = (max(min(tx, dt), now), 0)
            if pending and (crossing is None or pending[0][0] < crossing[0]):
                when, pol = pending.pop(0)
            elif crossing is not None:
                when, pol = crossing
            else:
                d = d_end
                break
            r = min(max(math.floor(when + 0.5), 1), dt_us)
            events.append((t0 + r, i, pol))
            d, now, carried = 0.0, when, False
            if refr > 0.0:
                release = when + refr
                blind[i] = t0f + release
        delta[i] = d
    out_t = np.array([e[0] for e in events], dtype=np.int64)
    out_pix = np.array([e[1] for e in events], dtype=np.int64)
    out_p = np.array([e[2] for e in events], dtype=np.uint8)
    return out_t, out_pix, out_p


# Empty and never written to; left writeable so that numba compiles one signature only.
_NO_SHOTS = (np.empty(0, np.int64), np.empty(0, np.float64), np.empty(0, np.uint8))


def _make_rng(rng) -> np.random.Generator:
    """A private generator: a copy of a Generator passed in, or one seeded from an int/None."""
    if isinstance(rng, np.random.Generator):
        return copy.deepcopy(rng)
    if rng is None or (not isinstance(rng, bool) and isinstance(rng, (int, np.integer))):
        try:
            return np.random.default_rng(rng)
        except ValueError as e:
            raise ConfigError(f"DVSEmulator: rng={rng!r} is not a valid seed: {e}") from e
    raise ConfigError(
        f"DVSEmulator: rng must be a numpy.random.Generator, an int seed or None, got {rng!r}"
    )


class DVSEmulator:
    """The DVS pixel array as a stage: one frame in, the events since the previous frame out.

    Parameters
    ----------
    config : DVSConfig, optional
        The pixel's parameters; v2e's defaults (the "realistic" preset) if omitted.
    width, height : int
        Sensor size, px (DVS128 by default).
    rng : numpy.random.Generator, int or None
        Source of the threshold and leak mismatch, the initial references and the shot
        noise. A Generator is copied, not consumed; :meth:`reset` starts again from the same
        copy, so ``reset()`` gives exactly what building anew gives, and the same seed and
        frames give bit-identical events.
    backend : {"numba", "python"}
        The compiled per-pixel loop, or its plain-Python reference (slow; for tests).

    Notes
    -----
    Events are :data:`~eventkit.events.EVENT_DTYPE` (``t`` µs, origin top-left, ``x`` right,
    ``y`` down, ``p`` 1 ON / 0 OFF), with ``t_prev < t <= t_us``, sorted by ``t``;
    equal times are ordered by ``y``, then ``x``, then in the order the pixel fired them.
    Random draws happen in a fixed order: at reset the ON thresholds, the OFF thresholds
    (if ``threshold_sigma > 0``), the leak-rate factors (if the leak is on and
    ``leak_rate_sigma_decades > 0``), the initial references (if
    ``random_initial_reference``); then per frame, if shot noise is on, the number of noise
    events, their pixels, times and polarities. The whole state is the picklable
    :class:`DVSState` in ``self.state``; ``process`` does not modify its input.

    Examples
    --------
    >>> emu = DVSEmulator(DVSConfig.preset("clean"), width=1, height=1)
    >>> frames = [np.array([[v]], dtype=np.uint8) for v in (100, 100, 160, 80)]
    >>> [emu.process(f, 1000 * k)["p"].tolist() for k, f in enumerate(frames)]
    [[], [], [1, 1], [0, 0, 0]]
    """

    def __init__(self, config: DVSConfig | None = None, *, width: int = 128,
                 height: int = 128, rng: np.random.Generator | int | None = None,
                 backend: Literal["numba", "python"] = "numba") -> None:
        self.config = DVSConfig() if config is None else config
        if not isinstance(self.config, DVSConfig):
            raise ConfigError(f"DVSEmulator: config must be a DVSConfig, got {config!r}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"DVSEmulator: {name} must be a positive integer, got {v!r}")
        if width > 65536 or height > 65536:
            raise ConfigError(f"DVSEmulator: sensor {width}x{height} exceeds 65536 px (uint16)")
        if backend not in ("numba", "python"):
            raise ConfigError(
                f"DVSEmulator: backend must be 'numba' or 'python', got {backend!r}"
            )
        self.width = int(width)
        self.height = int(height)
        self.backend = backend
        self._rng0 = _make_rng(rng)
        self.reset()

    def reset(self, first_frame: np.ndarray | None = None, t_us: int | None = None) -> None:
        """Return to the state of a freshly built emulator; optionally take a first frame.

        Parameters
        ----------
        first_frame : ndarray, optional
            If given (with ``t_us``), the pixels' log intensities and references are
            initialised from it, as the first :meth:`process` call would do.
        t_us : int, optional
            Time of ``first_frame``, µs.
        """
        cfg = self.config
        shape = (self.height, self.width)
        rng = copy.deepcopy(self._rng0)
        if cfg.threshold_sigma > 0:
            on = np.maximum(rng.normal(cfg.threshold_on, cfg.threshold_sigma, shape),
                            cfg.threshold_min)
            off = np.maximum(rng.normal(cfg.threshold_off, cfg.threshold_sigma, shape),
                             cfg.threshold_min)
        else:
            on = np.full(shape, float(cfg.threshold_on))
            off = np.full(shape, float(cfg.threshold_off))
        if cfg.leak_rate_hz > 0 and cfg.leak_rate_sigma_decades > 0:
            leak = cfg.leak_rate_hz * 10.0 ** (
                cfg.leak_rate_sigma_decades * rng.standard_normal(shape))
        else:
            leak = np.full(shape, float(cfg.leak_rate_hz))
        if cfg.random_initial_reference:
            delta = rng.random(shape) * on
        else:
            delta = np.zeros(shape)
        self.state = DVSState(
            theta_on=on, theta_off=off, leak_rate_hz=leak, delta=delta,
            blind_until=np.full(shape, -np.inf), rng=rng,
        )
        if first_frame is not None or t_us is not None:
            if first_frame is None or t_us is None:
                raise EventkitError("DVSEmulator.reset: pass both first_frame and t_us, or "
                                    "neither")
            self.process(first_frame, t_us)

    def process(self, frame: np.ndarray, t_us: int) -> np.ndarray:
        """Feed the next frame; return the events since the previous one.

        Parameters
        ----------
        frame : (H, W) or (H, W, 3) ndarray
            Float intensities in [0, 1] (1.0 = white = 255 DN), uint8 (0-255), or RGB in
            either form (luma with :data:`LUMA_WEIGHTS`); ``H, W = height, width``.
        t_us : int
            The frame's time, µs; strictly later than the previous frame's.

        Returns
        -------
        events : (N,) structured ndarray of :data:`~eventkit.events.EVENT_DTYPE`
            Empty for the first frame (it only initialises the pixels). Otherwise events
            with ``t_prev < t <= t_us``, sorted as in the class Notes.

        Raises
        ------
        EventkitError
            If the frame's shape, dtype or values are invalid, or ``t_us`` is not an integer
            later than the previous frame's time.
        """
        where = "DVSEmulator.process"
        dn = _frame_to_dn(frame, self.width, self.height, where)
        t = _check_time(t_us, where)
        cfg = self.config
        st = self.state
        x = _lin_log(dn, float(cfg.lin_log_dn))
        if st.t_prev is None:
            st.log_intensity = x
            st.t_prev = t
            st.n_frames = 1
            return empty_events()
        if t <= st.t_prev:
            raise EventkitError(
                f"{where}: frame time t_us={t} is not after the previous frame's "
                f"({st.t_prev} us); frame times must strictly increase"
            )
        dt = t - st.t_prev
        lp0 = st.log_intensity
        if cfg.cutoff_hz > 0:
            # First-order low-pass, exact for an input held over the interval; its speed
            # scales with intensity as in v2e: tau = 275 / ((DN + 20) * 2 pi cutoff).
            k = (dt * 1e-6) * (2.0 * math.pi * float(cfg.cutoff_hz)) / (DN_MAX + 20.0)
            eps = -np.expm1(-(dn + _INTENSITY_OFFSET_DN) * k)
            lp1 = lp0 + eps * (x - lp0)
        else:
            lp1 = x
        shot_pix, shot_t, shot_p = self._shot_noise(st.rng, dt)
        leak = (st.leak_rate_hz * st.theta_on * 1e-6).reshape(-1)
        delta = st.delta.reshape(-1)
        blind = st.blind_until.reshape(-1)
        fn = _pixel_events_kernel if self.backend == "numba" else _pixel_events_python
        ev_t, ev_pix, ev_p = fn(
            lp0.reshape(-1), lp1.reshape(-1), delta, blind, st.theta_on.reshape(-1),
            st.theta_off.reshape(-1), leak, st.t_prev, dt, int(cfg.refractory_us),
            shot_pix, shot_t, shot_p,
        )
        st.delta = delta.reshape(self.height, self.width)
        st.blind_until = blind.reshape(self.height, self.width)
        st.log_intensity = lp1
        st.t_prev = t
        st.n_frames += 1
        st.n_events += int(ev_t.shape[0])
        return self._pack(ev_t, ev_pix, ev_p)

    def finish(self) -> np.ndarray:
        """End of the stream: a frame's events are complete when it is processed, so none."""
        return empty_events()

    def _shot_noise(self, rng: np.random.Generator, dt_us: int):
        rate = float(self.config.shot_noise_rate_hz)
        if rate <= 0.0:
            return _NO_SHOTS
        npix = self.width * self.height
        n = int(rng.poisson(rate * npix * (dt_us * 1e-6)))
        if n == 0:
            return _NO_SHOTS
        pix = rng.integers(0, npix, size=n, dtype=np.int64)
        when = (1.0 - rng.random(n)) * float(dt_us)  # in (0, dt_us]
        pol = rng.integers(0, 2, size=n, dtype=np.uint8)
        order = np.lexsort((when, pix))
        return pix[order], when[order], pol[order]

    def _pack(self, ev_t: np.ndarray, ev_pix: np.ndarray, ev_p: np.ndarray) -> np.ndarray:
        order = np.argsort(ev_t, kind="stable")
        pix = ev_pix[order]
        events = np.empty(order.shape[0], dtype=EVENT_DTYPE)
        events["t"] = ev_t[order]
        events["x"] = pix % self.width
        events["y"] = pix // self.width
        events["p"] = ev_p[order]
        return events


# --- benchmark ------------------------------------------------------------------------------


def _bench_frames(size: int, n_distinct: int, period_px: float) -> list[np.ndarray]:
    """A drifting textured scene: ``n_distinct`` uint8 frames covering one spatial period.

    A sinusoidal checker texture (period ``period_px``) plus a bright vertical bar, moving
    right by ``period_px / n_distinct`` px per frame, so the sequence can be cycled.
    """
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    frames = []
    for k in range(n_distinct):
        s = period_px * k / n_distinct
        u = 2 * np.pi * (x - s) / period_px
        v = 2 * np.pi * y / period_px
        img = 0.45 + 0.25 * np.sin(u) * np.sin(v) + 0.2 * (np.cos(u) > 0.95)
        frames.append(np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8))
    return frames


def bench(n_frames: int = 2000, *, size: int = 128, frame_dt_us: int = 2000,
          seed: int = 0) -> list[dict]:
    """Time the emulator on ``size`` x ``size`` uint8 frames, both presets.

    The scene is a drifting checker texture with a bar (:func:`_bench_frames`, 0.32 px per
    frame, i.e. 160 px/s at the default 500 frames/s, about twice the head yaw's image
    speed), cycled. One frame is processed first so that compilation (or loading numba's
    cache) is not timed; then ``n_frames`` frames through one emulator, one thread.

    Returns
    -------
    rows : list of dict
        One per preset: ``benchmark`` ("dvs"), ``preset``, ``width``, ``height``,
        ``frames``, ``seconds``, ``frames_per_s``, ``us_per_frame``, ``events``,
        ``events_per_frame``, ``events_per_s`` (events produced per second of compute),
        ``events_per_sim_s`` (events per simulated second).
    """
    frames = _bench_frames(size, 200, 64.0)
    rows = []
    for preset in PRESETS:
        emu = DVSEmulator(DVSConfig.preset(preset), width=size, height=size, rng=seed)
        emu.process(frames[0], 0)
        emu.process(frames[1], frame_dt_us)  # compile / load the cache
        emu.reset()
        emu.process(frames[0], 0)
        n_ev = 0
        start = time.perf_counter()
        for k in range(1, n_frames + 1):
            n_ev += emu.process(frames[k % len(frames)], k * frame_dt_us).shape[0]
        seconds = time.perf_counter() - start
        rows.append({
            "benchmark": "dvs",
            "preset": preset,
            "width": size,
            "height": size,
            "frames": n_frames,
            "seconds": seconds,
            "frames_per_s": n_frames / seconds,
            "us_per_frame": 1e6 * seconds / n_frames,
            "events": n_ev,
            "events_per_frame": n_ev / n_frames,
            "events_per_s": n_ev / seconds,
            "events_per_sim_s": n_ev / (n_frames * frame_dt_us * 1e-6),
        })
    return rows

"""Frames into the DVS pixel: validation, luma and lin-log, and ESIM's adaptive sampling.

Part of the emulator :mod:`recorders.dvs` (docs/dvs.md, "Conventions" and "Adaptive
sampling"); import from there.
"""

from __future__ import annotations

import math

import numpy as np

from eventkit.errors import EventkitError
from recorders.dvs_config import DVSConfig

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



def percentile(values: np.ndarray, q: float) -> float:
    """``float(np.percentile(values, q))`` (the default, linear method), bit for bit, faster.

    The adaptive frame clock takes a percentile of the pixels' change every frame; NumPy's
    general machinery costs about three times the selection itself. Here: one
    ``np.partition`` at the two ranks around ``(n - 1)·q/100``, then NumPy's own linear
    interpolation (its ``_lerp``, in the same float64 operations), so the result is the
    same number (tested against ``np.percentile``).

    Parameters
    ----------
    values : (n,) float ndarray
        Finite values, n >= 1 (not modified).
    q : float
        Percentile, 0 to 100.

    Examples
    --------
    >>> v = np.array([3.0, 1.0, 4.0, 1.5, 9.0])
    >>> percentile(v, 99.0) == float(np.percentile(v, 99.0)), percentile(v, 50.0)
    (True, 3.0)
    """
    a = np.asarray(values).ravel()
    n = a.size
    if n == 0 or not 0 <= q <= 100:
        raise EventkitError(f"percentile: need values and 0 <= q <= 100, got {n} values, "
                            f"q={q!r}")
    virtual = (n - 1) * (np.float64(q) / 100)  # NumPy: true_divide(q, 100), (n - 1) * q
    if virtual >= n - 1:
        return float(a.max())
    k = int(math.floor(virtual))
    gamma = float(virtual - k)
    part = np.partition(a, (k, k + 1))
    lo, hi = part[k], part[k + 1]
    diff = hi - lo
    if gamma >= 0.5:  # NumPy's _lerp: from the upper end for gamma >= 0.5
        return float(hi - diff * (1 - gamma))
    return float(lo + diff * gamma)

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

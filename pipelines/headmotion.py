"""The replay stage ``headmotion``: the head's lateral swing of a simulated recording.

The paper (Sect. 5–6) measures the snake's periodic head swing while it goes straight and
fits Eq. 5, ``y = a·sin θ_head + b``, for the controller's camera offset. In the simulator
"the trajectory can be extracted directly": this stage takes the DVS optical centre from
``/ground_truth/camera_pos``, measures its signed distance from the mean path (``y``, m,
+ = right of the direction of travel), analyses it with
:func:`eventkit.perception.headmotion.analyse_head_motion` (frequency, amplitude, reconstruction)
and fits
``(a, b)`` with :func:`eventkit.perception.headmotion.fit_camera_offset_model` against
``/robot/head_angle``. :func:`headmotion_group` returns the attributes and datasets of the
replay file's ``/headmotion`` group (docs/format.md).

Notes
-----
Times are integer µs relative to the recording's ``t_offset``, positions m, angles rad.
Which part of the run is analysed (``segment`` attribute):

- ``straight``: the longest run of ``/robot/command == 0`` lasting at least
  ``min_straight_periods`` gait periods, after the first ``settle_s`` seconds;
- ``whole_run``: the whole run after ``settle_s`` (``straight_only=False``, or no straight
  segment is long enough; ``segment_note`` then says why). A closed-loop run toward a pole
  rarely goes straight for long: paper case 2 never holds ``command == 0`` for more than
  0.8 s.

The mean path (``mean_path`` attribute) is the centred moving average of the camera's
``(x, y)`` over exactly one gait period (``moving_average``: it cancels the swing and every
harmonic of it, and follows a curved path) when the analysed span holds at least
:data:`MIN_PERIODS_MOVING_AVERAGE` periods; half a period is lost at each end. Shorter spans
use the least-squares straight line, oriented from the first to the last position, as the
calibration does (``line``). Both mean paths are :mod:`eventkit.perception.headmotion`'s
(:func:`~eventkit.perception.headmotion.lateral_moving_average`,
:func:`~eventkit.perception.headmotion.lateral_line`).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from eventkit.errors import EventkitError
from eventkit.io.recording import Recording
from eventkit.io.schema import GROUND_TRUTH, ROBOT, h5path
from eventkit.perception.headmotion import (
    analyse_head_motion,
    fit_camera_offset_model,
    lateral_line,
    lateral_moving_average,
)

MIN_PERIODS_MOVING_AVERAGE = 3.0
"""A span of at least this many gait periods uses the moving-average mean path."""

def gait_frequency_hz(config: dict[str, Any]) -> float:
    """The CPG's lateral frequency, Hz, from a recording's ``config`` (``sim.cpg``); NaN if
    the recording does not say (an imported file)."""
    try:
        value = float(config["sim"]["cpg"]["frequency_hz"])
    except (KeyError, TypeError, ValueError):
        return math.nan
    return value if value > 0 and math.isfinite(value) else math.nan


def straight_segments(t_us, command) -> list[tuple[int, int]]:
    """``(t_first, t_last)`` µs of every maximal run of ``command == 0``, in time order.

    Examples
    --------
    >>> straight_segments([0, 2, 4, 6, 8, 10], [0, 0, 1, 0, 0, 0])
    [(0, 2), (6, 10)]
    """
    t = np.asarray(t_us, np.int64)
    zero = np.asarray(command) == 0
    edges = np.diff(np.concatenate([[0], zero.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(int(t[a]), int(t[b])) for a, b in zip(starts, stops, strict=True)]


def _require(rec: Recording, group: str, names: tuple[str, ...], why: str):
    """The recording's ``group``, which must hold the datasets ``names``."""
    missing = [h5path(group, n) for n in names if h5path(group, n) not in rec.h5]
    if missing:
        raise EventkitError(
            f"{rec.path}: headmotion needs /{missing[0]} ({why}); "
            f"{rec.path.name} has no such dataset (source={rec.meta.source!r}). Head motion "
            "is measured on the simulator's ground-truth camera trajectory, so only simulated "
            "recordings (eventkit record) have it; leave the headmotion stage out for this file"
        )
    return rec.h5[group]


def headmotion_group(rec: Recording, *, straight_only: bool = True,
                     min_straight_periods: float = 3.0, settle_s: float = 1.0,
                     gait_frequency: float | None = None
                     ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Head-motion analysis of a simulated recording: the ``/headmotion`` replay group.

    Parameters
    ----------
    rec : Recording
        A recording with ``/ground_truth/t``, ``/ground_truth/camera_pos``, ``/robot/t``,
        ``/robot/head_angle`` and ``/robot/command`` (written by ``eventkit record``).
    straight_only : bool
        Analyse the longest straight segment (``/robot/command == 0``); if none lasts
        ``min_straight_periods`` gait periods, the whole run is used and ``segment_note``
        says so. ``False``: always the whole run.
    min_straight_periods : float
        Shortest straight segment accepted, in gait periods (3 ≈ 9.4 s at 0.32 Hz).
    settle_s : float
        Seconds skipped at the start: the CPG's amplitude starts at 0 and converges
        (critically damped, 5 /s: 96 % after 1 s). Not skipped when the rest would be
        shorter than two gait periods.
    gait_frequency : float, optional
        Gait frequency, Hz; default ``sim.cpg.frequency_hz`` from the recording's config
        (else a first FFT of the whole run). Sets the moving-average window and
        ``min_straight_periods``.

    Returns
    -------
    attrs : dict
        ``frequency_hz``, ``amplitude_m`` (refined sine fit), ``model_a``, ``model_b`` (m,
        Eq. 5), ``model_rms_m``, ``speed_m_s``, ``segment`` (``straight``/``whole_run``),
        ``segment_note``, ``segment_t0_us``, ``segment_t1_us`` (first and last analysed
        sample), ``mean_path`` (``moving_average``/``line``), ``gait_frequency_hz``,
        ``frequency_fft_hz``, ``amplitude_fft_m``, ``phase_rad`` (at ``segment_t0_us``),
        ``offset_m``, ``drift_m_s``, ``rms_residual_m``, ``n_samples``; Python floats, ints
        and strings.
    datasets : dict of (M,) ndarray
        ``t`` (int64 µs), ``lateral`` (float64 m: the reconstructed trajectory, the fitted
        sinusoid with offset and drift), ``measured`` (float64 m: the ground-truth lateral
        offset it was fitted to), ``head_angle`` (float64 rad, ``/robot/head_angle`` at ``t``).

    Raises
    ------
    EventkitError
        The recording has no ground truth (an imported real recording) or no robot data, or
        too few samples to analyse.
    """
    where = str(rec.path)
    truth = _require(rec, GROUND_TRUTH, ("t", "camera_pos"), "the camera's true trajectory")
    robot = _require(rec, ROBOT, ("t", "head_angle", "command"),
                     "the robot's head angle and commands")
    t_gt = truth["t"][()].astype(np.int64)
    xy = truth["camera_pos"][()][:, :2].astype(np.float64)
    t_rb = robot["t"][()].astype(np.int64)
    angle = robot["head_angle"][()].astype(np.float64)
    command = robot["command"][()]
    n = min(t_gt.size, xy.shape[0])  # an interrupted file may hold a row more in one column
    t_gt, xy = t_gt[:n], xy[:n]
    m = min(t_rb.size, angle.size, command.size)
    t_rb, angle, command = t_rb[:m], angle[:m], command[:m]
    ok = np.all(np.isfinite(xy), axis=1)
    t_gt, xy = t_gt[ok], xy[ok]
    if t_gt.size < 8 or t_rb.size < 2:
        raise EventkitError(f"{where}: headmotion needs at least 8 ground-truth samples, "
                            f"got {t_gt.size}")

    f_gait = gait_frequency if gait_frequency is not None else gait_frequency_hz(rec.config)
    if not (f_gait > 0 and math.isfinite(f_gait)):
        f_gait = analyse_head_motion(t_gt, lateral_line(t_gt, xy)).frequency_hz
    period_s = 1.0 / f_gait

    t_begin = int(t_gt[0])
    settle_us = int(round(settle_s * 1e6))
    if (t_gt[-1] - t_begin - settle_us) * 1e-6 >= 2 * period_s:
        t_begin += settle_us
    segment, note = "whole_run", "straight_only=False"
    t0, t1 = t_begin, int(t_gt[-1])
    if straight_only:
        need_us = min_straight_periods * period_s * 1e6
        best = None
        for a, b in straight_segments(t_rb, command):
            a = max(a, t_begin)
            if b - a >= need_us and (best is None or b - a > best[1] - best[0]):
                best = (a, b)
        if best is not None:
            segment, note = "straight", ""
            t0, t1 = best
        else:
            longest = max((b - max(a, t_begin) for a, b in straight_segments(t_rb, command)),
                          default=0)
            note = (f"no straight segment of {min_straight_periods:g} gait periods "
                    f"({need_us * 1e-6:.1f} s); the longest lasted {max(longest, 0) * 1e-6:.2f}"
                    " s, so the whole run is analysed")
    sel = (t_gt >= t0) & (t_gt <= t1)
    ts, xys = t_gt[sel], xy[sel]
    if ts.size < 8:
        raise EventkitError(f"{where}: headmotion: only {ts.size} ground-truth samples "
                            f"between {t0} and {t1} us; record a longer run")
    if (ts[-1] - ts[0]) * 1e-6 >= MIN_PERIODS_MOVING_AVERAGE * period_s:
        mean_path = "moving_average"
        ts, lateral, speed = lateral_moving_average(ts, xys, period_s)
    else:
        mean_path = "line"
        lateral = lateral_line(ts, xys)
        d = xys[-1] - xys[0]
        speed = float(np.hypot(*d) / ((ts[-1] - ts[0]) * 1e-6))
    try:
        motion = analyse_head_motion(ts, lateral)
    except EventkitError as e:
        raise EventkitError(f"{where}: {e}") from e
    head = np.interp(ts.astype(np.float64), t_rb.astype(np.float64), angle)
    try:
        model = fit_camera_offset_model(head, lateral)
        a, b, model_rms = model.a, model.b, model.rms_residual_m
    except EventkitError:  # the head angle never varied (e.g. stabiliser off, 0 logged)
        a = b = model_rms = math.nan
    attrs = {
        "frequency_hz": float(motion.frequency_hz), "amplitude_m": float(motion.amplitude_m),
        "model_a": float(a), "model_b": float(b), "model_rms_m": float(model_rms),
        "speed_m_s": float(speed), "segment": segment, "segment_note": note,
        "segment_t0_us": int(ts[0]), "segment_t1_us": int(ts[-1]), "mean_path": mean_path,
        "gait_frequency_hz": float(f_gait),
        "frequency_fft_hz": float(motion.frequency_fft_hz),
        "amplitude_fft_m": float(motion.amplitude_fft_m), "phase_rad": float(motion.phase),
        "offset_m": float(motion.offset), "drift_m_s": float(motion.drift_m_s),
        "rms_residual_m": float(motion.rms_residual_m), "n_samples": int(ts.size),
        "params": json.dumps({"straight_only": straight_only,
                              "min_straight_periods": min_straight_periods,
                              "settle_s": settle_s}),
    }
    datasets = {"t": ts.astype(np.int64), "lateral": np.asarray(motion.reconstructed, np.float64),
                "measured": np.asarray(lateral, np.float64), "head_angle": head}
    return attrs, datasets

"""The paper's Figures 5, 7 and 8 from a recording (and optionally its replay), as PNGs.

- Figure 5 (``fig5_head_motion.png``): the head's lateral trajectory while going straight,
  its amplitude spectrum with the dominant peak marked, and the reconstructed sinusoid,
  compared with the paper's 0.112 m at 0.319 Hz (Sect. 6).
- Figure 7 (``fig7_width_distance.png``): the pole's width in px over time (upper graph) and
  the distance to the pole over time (lower graph): detections and estimates against ground
  truth.
- Figure 8 (``fig8_control.png``): the control signal (−1 left, 0 straight, +1 right) over
  time, and the head module's trajectory in the floor plane with the pole.

Reading and plotting are apart: ``read_*`` functions return plain arrays in small frozen
dataclasses (:class:`HeadTrajectory`, :class:`WidthDistance`, :class:`ControlTrack`), the
``plot_*`` functions turn those into a :class:`matplotlib.figure.Figure`, and
:func:`make_figures` ties them together and writes the files. Matplotlib is used through its
Agg canvas directly (no ``pyplot``, no global backend switch), so figures can be made from
any thread and no window ever opens.

Notes
-----
Times in the data are integer µs relative to the recording's ``t_offset`` (as in
``/events/t``); the plots show seconds. Lateral positions are m, + to the right of the
direction of travel (:func:`pipelines.headmotion.lateral_line`).

Examples
--------
>>> t = np.arange(0, 40_000_000, 20_000)                       # 40 s at 50 Hz
>>> y = 0.112 * np.sin(2 * np.pi * 0.319 * t * 1e-6)
>>> f, a = amplitude_spectrum(t, y)
>>> round(float(f[np.argmax(a)]), 2), round(float(a.max()), 3)
(0.32, 0.112)
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from eventkit import h5in
from eventkit._version import __version__
from eventkit.errors import EventkitError
from eventkit.h5out import written_atomically
from eventkit.headmotion import HeadMotion, analyse_head_motion
from eventkit.recording import Recording
from pipelines.headmotion import lateral_line

__all__ = [
    "FIGURE_FILES",
    "PAPER_HEAD_AMPLITUDE_M",
    "PAPER_HEAD_FREQUENCY_HZ",
    "ControlTrack",
    "FigureSkippedWarning",
    "HeadTrajectory",
    "WidthDistance",
    "amplitude_spectrum",
    "command_steps",
    "compare_with_truth",
    "make_figures",
    "plot_control",
    "plot_head_motion",
    "plot_width_distance",
    "read_control",
    "read_head_trajectory",
    "read_width_distance",
]

FIGURE_FILES = {
    "fig5": "fig5_head_motion.png",
    "fig7": "fig7_width_distance.png",
    "fig8": "fig8_control.png",
}
"""Figure key -> file name written into ``out_dir``."""

PAPER_HEAD_AMPLITUDE_M = 0.112
"""The paper's head-swing amplitude, m (Sect. 6, Fig. 5)."""
PAPER_HEAD_FREQUENCY_HZ = 0.319
"""The paper's head-swing frequency, Hz (Sect. 6, Fig. 5)."""

DPI = 150
"""Resolution of the PNGs, dots per inch."""

MIN_STRAIGHT_S = 10.0
"""Shortest stretch of ``/robot/command == 0`` used for Figure 5 from ground truth, s (about
three gait periods at 0.32 Hz); shorter: the whole trajectory is used."""

_COMMAND_NAMES = {-1: "left", 0: "straight", 1: "right"}


class FigureSkippedWarning(UserWarning):
    """A figure could not be made from the given files (the message says what is missing)."""


class _Missing(Exception):
    """Raised by a reader when the data a figure needs is not in the files."""


# ----------------------------------------------------------------------------- computations


def amplitude_spectrum(t_us, y, *, zero_pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a trajectory, scaled so a sine of amplitude A peaks at A.

    The least-squares line through ``y`` is removed, the samples are put on a uniform grid
    (linear interpolation; a no-op for uniform sampling), multiplied by a Hann window and
    zero-padded to at least ``zero_pad`` times their length; magnitudes are divided by half
    the window's sum (its coherent gain), so the peak's height is the sine's amplitude.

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
    """
    t = np.asarray(t_us, np.float64)
    y = np.asarray(y, np.float64)
    if t.ndim != 1 or t.shape != y.shape or t.size < 8:
        raise EventkitError(f"amplitude_spectrum: need two 1-D arrays of one length >= 8, "
                            f"got {t.shape} and {y.shape}")
    tau = (t - t[0]) * 1e-6
    base = np.stack([np.ones_like(tau), tau], axis=1)
    coef, *_ = np.linalg.lstsq(base, y, rcond=None)
    r = y - base @ coef
    dt = float(np.median(np.diff(tau)))
    if not dt > 0:
        raise EventkitError("amplitude_spectrum: sample times must increase")
    n = int(round(tau[-1] / dt)) + 1
    grid = np.arange(n) * dt
    ru = np.interp(grid, tau, r)
    win = np.hanning(n)
    nfft = int(2 ** math.ceil(math.log2(n * max(int(zero_pad), 1))))
    amp = 2.0 * np.abs(np.fft.rfft(ru * win, nfft)) / win.sum()
    return np.fft.rfftfreq(nfft, dt), amp


def compare_with_truth(t_us, values, truth_t_us, truth) -> dict[str, float]:
    """Errors of estimates against a ground-truth series interpolated at their times.

    Parameters
    ----------
    t_us : (N,) int ndarray
        Times of the estimates, µs.
    values : (N,) float ndarray
        Estimates (NaN where none was made).
    truth_t_us, truth : (M,) ndarrays
        Ground truth, µs and the unit of ``values``; estimates outside its time span are not
        compared.

    Returns
    -------
    dict
        ``n`` (estimates), ``n_finite`` (finite and inside the truth's span),
        ``median_abs_error``, ``median_rel_error`` (|error| / truth; NaN when none compared).

    Examples
    --------
    >>> e = compare_with_truth([0, 10, 20], [1.0, np.nan, 4.0], [0, 20], [2.0, 2.0])
    >>> e["n"], e["n_finite"], e["median_abs_error"], e["median_rel_error"]
    (3, 2, 1.5, 0.75)
    """
    t = np.asarray(t_us, np.float64)
    v = np.asarray(values, np.float64)
    tt = np.asarray(truth_t_us, np.float64)
    tv = np.asarray(truth, np.float64)
    out = {"n": int(v.size), "n_finite": 0, "median_abs_error": math.nan,
           "median_rel_error": math.nan}
    if v.size == 0 or tt.size == 0:
        return out
    ref = np.interp(t, tt, tv)
    ok = np.isfinite(v) & np.isfinite(ref) & (t >= tt[0]) & (t <= tt[-1])
    out["n_finite"] = int(ok.sum())
    if ok.any():
        err = np.abs(v[ok] - ref[ok])
        out["median_abs_error"] = float(np.median(err))
        with np.errstate(divide="ignore", invalid="ignore"):
            out["median_rel_error"] = float(np.median(err / np.abs(ref[ok])))
    return out


def command_steps(t_us, command, *, initial: int = 0,
                  t_end_us: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Step-plot series of decisions: the command in force from each decision on.

    ``initial`` is in force from t = 0 until the first decision (the robot goes straight until
    it has decided); the last decision is held until ``t_end_us`` when given.

    Returns
    -------
    t_s : (K,) float ndarray
        Seconds, for ``drawstyle="steps-post"``.
    command : (K,) int ndarray
        −1, 0 or +1.

    Examples
    --------
    >>> t, c = command_steps([150_000, 200_000], [1, 0], t_end_us=1_000_000)
    >>> t.tolist(), c.tolist()
    ([0.0, 0.15, 0.2, 1.0], [0, 1, 0, 0])
    """
    t = np.asarray(t_us, np.int64)
    c = np.asarray(command, np.int64)
    if t.size == 0 or t[0] > 0:
        t = np.concatenate([[0], t])
        c = np.concatenate([[initial], c])
    if t_end_us is not None and t_end_us > t[-1]:
        t = np.concatenate([t, [t_end_us]])
        c = np.concatenate([c, c[-1:]])
    return t / 1e6, c


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True in ``mask`` ((0, 0) when none)."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    if edges.size == 0:
        return 0, 0
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True, kw_only=True, eq=False)
class HeadTrajectory:
    """The head's lateral trajectory for Figure 5."""

    t_us: np.ndarray
    """(N,) int64: sample times, µs."""
    lateral_m: np.ndarray
    """(N,) float64: the camera's signed distance from its mean path, m (+ right)."""
    source: str
    """Where it came from, in words (dataset path and what the stretch is)."""
    stored_frequency_hz: float | None = None
    """The calibration's own frequency (``/online/headmotion`` attrs), Hz, if stored."""
    stored_amplitude_m: float | None = None
    """The calibration's own amplitude, m, if stored."""


@dataclass(frozen=True, kw_only=True, eq=False)
class WidthDistance:
    """Pole widths and distances for Figure 7 (any series may be empty)."""

    det_t_us: np.ndarray
    """(N,) int64: pole detections' times (end of the time slot), µs."""
    det_width_px: np.ndarray
    """(N,) float32: detected width, px."""
    det_source: str
    """Dataset of the detections."""
    depth_t_us: np.ndarray
    """(M,) int64: depth estimates' times, µs."""
    depth_paper_m: np.ndarray
    """(M,) float64: the paper's estimator (Eq. 4), m, NaN where undefined."""
    depth_robust_m: np.ndarray
    """(M,) float64: the robust estimator, m, NaN where undefined."""
    depth_source: str
    """Group of the depth estimates."""
    gt_t_us: np.ndarray
    """(K,) int64: ground-truth times, µs."""
    gt_width_px: np.ndarray
    """(K,) float32: projected width at row 64, px."""
    gt_depth_m: np.ndarray
    """(K,) float64: the pole axis' depth along the optical axis, m (Eq. 3's d)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class ControlTrack:
    """Control signals and the head's trajectory for Figure 8 (any part may be empty)."""

    online_t_us: np.ndarray
    """(N,) int64: times of the online decisions, µs."""
    online_command: np.ndarray
    """(N,) int8: −1 left, 0 straight, +1 right."""
    replay_t_us: np.ndarray
    """(M,) int64: times of the replay's decisions, µs (empty without a replay)."""
    replay_command: np.ndarray
    """(M,) int8."""
    initial_command: int
    """Command in force before the first decision (``/robot/command[0]``, else 0)."""
    t_end_us: int
    """End of the recording, µs (last ground-truth or robot sample, else last decision)."""
    traj_t_us: np.ndarray
    """(K,) int64: ground-truth times, µs."""
    traj_xy: np.ndarray
    """(K, 2) float64: the camera's (head module's) x, y in the world, m."""
    body_start_xy: np.ndarray
    """(16, 2) float32: the modules' x, y at the first ground-truth sample (or empty)."""
    body_end_xy: np.ndarray
    """(16, 2) float32: the modules' x, y at the last ground-truth sample (or empty)."""
    pole_xy: tuple[float, float] | None
    """The target pole's axis, m (from the ``/scene`` JSON)."""
    pole_radius_m: float | None
    """Its radius, m."""
    outcome: str
    """The recorder's outcome line parts (``reached`` ...), or ``""``."""


def _read(h5, name: str, ndim: int = 1) -> np.ndarray | None:
    """Dataset ``name`` as an array; None when absent or not ``ndim``-dimensional."""
    obj = None if h5 is None else h5.get(name)
    if not isinstance(obj, h5py.Dataset) or obj.ndim != ndim:
        return None
    h5in.check_allocated(h5.filename, obj)  # a declared 2**40 rows would never finish
    return h5in.read(h5.filename, obj)


def _xy(h5, name: str) -> np.ndarray | None:
    """The x, y columns of an (N, >=2) dataset, float64; None when absent or misshapen."""
    pos = _read(h5, name, ndim=2)
    return None if pos is None or pos.shape[1] < 2 else pos[:, :2].astype(np.float64)


def _first_group(candidates, names: tuple[str, ...]) -> tuple[dict[str, np.ndarray], str]:
    """The first ``(h5, prefix)`` holding every ``prefix/<name>``: ``(columns, "/prefix")``.

    Columns are cut to their common length (an interrupted file may hold a few more rows in
    one). ``({}, "")`` when none holds them all.
    """
    for h5, prefix in candidates:
        cols = {name: _read(h5, f"{prefix}/{name}") for name in names}
        if all(v is not None for v in cols.values()):
            n = min(len(v) for v in cols.values())
            return {k: v[:n] for k, v in cols.items()}, f"/{prefix}"
    return {}, ""


def _empty(dtype) -> np.ndarray:
    return np.empty(0, dtype)


def read_head_trajectory(rec_h5) -> HeadTrajectory:
    """The head's lateral trajectory while going straight, from a recording.

    Preferred: the straight calibration crawl stored in ``/online/headmotion`` (datasets
    ``t``, ``lateral``; attrs ``frequency_hz``, ``amplitude_m``), the trajectory the
    controller's Eq. 5 model was fitted to. Otherwise ``/ground_truth/camera_pos`` across the
    mean path (:func:`pipelines.headmotion.lateral_line`), over the longest stretch of at
    least :data:`MIN_STRAIGHT_S` with ``/robot/command == 0``, else over the whole run.

    Raises
    ------
    _Missing
        Neither source is in the file.
    """
    t = _read(rec_h5, "online/headmotion/t")
    lat = _read(rec_h5, "online/headmotion/lateral")
    if t is not None and lat is not None and len(t) >= 8 and len(t) == len(lat):
        attrs = rec_h5["online/headmotion"].attrs
        f = attrs.get("frequency_hz")
        a = attrs.get("amplitude_m")
        return HeadTrajectory(
            t_us=t.astype(np.int64), lateral_m=lat.astype(np.float64),
            source="/online/headmotion: the straight calibration crawl",
            stored_frequency_hz=None if f is None else float(f),
            stored_amplitude_m=None if a is None else float(a))
    traj = read_ground_truth_lateral(rec_h5, straight=True)
    if traj is None:
        raise _Missing("no head trajectory: neither /online/headmotion/{t,lateral} nor a "
                       "moving /ground_truth/camera_pos (with >= 8 samples)")
    return traj


def read_ground_truth_lateral(rec_h5, *, straight: bool = True) -> HeadTrajectory | None:
    """The camera's lateral offset across its mean path from ``/ground_truth/camera_pos``.

    With ``straight``, only the longest stretch of at least :data:`MIN_STRAIGHT_S` with
    ``/robot/command == 0`` when there is one; else (or without ``straight``) the whole run.
    ``None`` when the file has no (moving) ground-truth camera position.
    """
    gt_t, xy = _read(rec_h5, "ground_truth/t"), _xy(rec_h5, "ground_truth/camera_pos")
    if gt_t is None or xy is None or min(len(gt_t), len(xy)) < 8:
        return None
    n = min(len(gt_t), len(xy))
    gt_t, xy = gt_t[:n].astype(np.int64), xy[:n]
    what = "the whole run, turns included"
    rt, rc = _read(rec_h5, "robot/t"), _read(rec_h5, "robot/command")
    if straight and rt is not None and rc is not None and len(rt) and len(rt) == len(rc):
        k = np.clip(np.searchsorted(rt, gt_t, side="right") - 1, 0, len(rc) - 1)
        a, b = _longest_run(rc[k] == 0)
        if b - a >= 8 and (gt_t[b - 1] - gt_t[a]) * 1e-6 >= MIN_STRAIGHT_S:
            gt_t, xy = gt_t[a:b], xy[a:b]
            what = f"straight stretch {gt_t[0] * 1e-6:.1f}-{gt_t[-1] * 1e-6:.1f} s"
    if np.linalg.norm(xy[-1] - xy[0]) < 1e-6:
        return None
    return HeadTrajectory(t_us=gt_t, lateral_m=lateral_line(gt_t, xy),
                          source=f"/ground_truth/camera_pos, {what}")


def read_width_distance(rec_h5, replay_h5=None) -> WidthDistance:
    """Pole widths, depth estimates and their ground truth.

    Detections and depths come from the replay (``/pole``, ``/depth``) when given and present,
    else from the recording's ``/online/pole``, ``/online/depth``.

    Raises
    ------
    _Missing
        No detections and no ground-truth widths.
    """
    det, det_source = _first_group([(replay_h5, "pole"), (rec_h5, "online/pole")],
                                   ("t", "width"))
    depth, depth_source = _first_group([(replay_h5, "depth"), (rec_h5, "online/depth")],
                                       ("t", "distance"))
    gt, _ = _first_group([(rec_h5, "ground_truth")], ("t", "pole_width_px"))
    if not len(det.get("t", ())) and not len(gt.get("t", ())):
        raise _Missing("no pole widths: no detections in /pole/width of a replay or in "
                       "/online/pole/width, and no /ground_truth/pole_width_px (replay the "
                       "recording with --stage pole or later and pass the replay)")
    if depth:
        robust = _read(replay_h5 if depth_source == "/depth" else rec_h5,
                       f"{depth_source[1:]}/distance_robust")
        n = len(depth["t"])
        depth["distance_robust"] = (robust[:n] if robust is not None and len(robust) >= n
                                    else np.full(n, np.nan))
    gt_t = gt.get("t", _empty(np.int64))
    gt_d = _read(rec_h5, "ground_truth/pole_depth")
    if gt_d is None or len(gt_d) < len(gt_t):
        gt_d = np.full(len(gt_t), np.nan)
    return WidthDistance(
        det_t_us=det.get("t", _empty(np.int64)).astype(np.int64),
        det_width_px=det.get("width", _empty(np.float32)), det_source=f"{det_source}/width"
        if det else "",
        depth_t_us=depth.get("t", _empty(np.int64)).astype(np.int64),
        depth_paper_m=depth.get("distance", _empty(np.float64)).astype(np.float64),
        depth_robust_m=depth.get("distance_robust", _empty(np.float64)).astype(np.float64),
        depth_source=depth_source, gt_t_us=gt_t.astype(np.int64),
        gt_width_px=gt.get("pole_width_px", _empty(np.float32)),
        gt_depth_m=gt_d[:len(gt_t)].astype(np.float64))


def read_control(rec_h5, replay_h5=None) -> ControlTrack:
    """Online and replayed decisions, the head's trajectory and the pole's position.

    Raises
    ------
    _Missing
        No decisions (``/online/control/command``, replay ``/control/command``) and no
        ``/ground_truth/camera_pos``.
    """
    online, _ = _first_group([(rec_h5, "online/control")], ("t", "command"))
    replay, _ = _first_group([(replay_h5, "control")], ("t", "command"))
    on_t, on_c = online.get("t", _empty(np.int64)), online.get("command", _empty(np.int8))
    re_t, re_c = replay.get("t", _empty(np.int64)), replay.get("command", _empty(np.int8))
    gt_t, xy = _read(rec_h5, "ground_truth/t"), _xy(rec_h5, "ground_truth/camera_pos")
    if gt_t is None or xy is None:
        gt_t, xy = _empty(np.int64), np.empty((0, 2))
    n = min(len(gt_t), len(xy))
    gt_t, xy = gt_t[:n].astype(np.int64), xy[:n]
    if len(on_c) == 0 and len(re_c) == 0 and len(xy) == 0:
        raise _Missing("no control signals (/online/control/command, /control/command in a "
                       "replay at --stage control) and no /ground_truth/camera_pos")
    body = _read(rec_h5, "ground_truth/body_pos", ndim=3)
    if body is not None and len(body) and body.shape[2] >= 2:
        b0, b1 = body[0, :, :2], body[min(len(body), max(len(gt_t), 1)) - 1, :, :2]
    else:
        b0 = b1 = np.empty((0, 2), np.float32)
    pole_xy = radius = None
    scene = rec_h5["scene"].attrs.get("scene") if "scene" in rec_h5 else None
    if scene is not None:
        from recorders.scenes import Scene  # no MuJoCo in there

        try:
            pole = Scene.from_json(scene if isinstance(scene, str) else scene.decode()).pole
            pole_xy, radius = (float(pole.x), float(pole.y)), float(pole.radius)
        except (ValueError, KeyError, TypeError) as e:
            warnings.warn(f"/scene: cannot read the pole's position ({e}); Figure 8 shows no "
                          "pole", FigureSkippedWarning, stacklevel=3)
    rc = _read(rec_h5, "robot/command")
    initial = int(rc[0]) if rc is not None and len(rc) else 0
    ends = [int(a[-1]) for a in (gt_t, _read(rec_h5, "robot/t"), on_t, re_t)
            if a is not None and len(a)]
    outcome = rec_h5.attrs.get("outcome", "")
    return ControlTrack(
        online_t_us=on_t.astype(np.int64), online_command=on_c.astype(np.int8),
        replay_t_us=re_t.astype(np.int64), replay_command=re_c.astype(np.int8),
        initial_command=initial, t_end_us=max(ends) if ends else 0, traj_t_us=gt_t,
        traj_xy=xy, body_start_xy=b0, body_end_xy=b1, pole_xy=pole_xy, pole_radius_m=radius,
        outcome=str(outcome))


# ----------------------------------------------------------------------------- plotting


def _figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)  # the Agg backend, explicitly, for this figure only
    return fig


def plot_head_motion(traj: HeadTrajectory, motion: HeadMotion,
                     tracking: HeadTrajectory | None = None,
                     tracking_motion: HeadMotion | None = None) -> Figure:
    """Figure 5: trajectory with the reconstructed sinusoid (top), amplitude spectrum (bottom).

    ``motion`` is :func:`eventkit.headmotion.analyse_head_motion` of ``traj``. ``tracking``
    (with its analysis ``tracking_motion``), when given, is a second trajectory whose spectrum
    is drawn in grey for comparison (the tracking run's own ground truth).
    """
    fig = _figure(9.0, 6.8)
    top, bottom = fig.subplots(2, 1, height_ratios=[1.1, 1.0])
    ts = traj.t_us * 1e-6
    top.plot(ts, traj.lateral_m, color="tab:blue", lw=1.2, label="head (camera) trajectory")
    top.plot(ts, motion.reconstructed, color="tab:orange", lw=1.2, ls="--",
             label=f"reconstructed: {motion.amplitude_m:.3f} m · "
                   f"sin(2π·{motion.frequency_hz:.3f} Hz·t + φ)")
    top.axhline(0, color="0.6", lw=0.6)
    calibration = traj.source.startswith("/online/headmotion")
    top.set(xlabel="time in the calibration crawl (s)" if calibration else "time (s)",
            ylabel="lateral offset (m, + right)",
            title=f"Head's lateral trajectory while going straight\n({traj.source})")
    top.legend(loc="upper center", ncol=2, fontsize=8, framealpha=0.9)
    lim = max(float(np.max(np.abs(traj.lateral_m))), PAPER_HEAD_AMPLITUDE_M)
    top.set_ylim(-1.25 * lim, 1.6 * lim)
    top.grid(alpha=0.3)

    freqs, amp = amplitude_spectrum(traj.t_us, traj.lateral_m)
    fmax = min(float(freqs[-1]), max(2.0, 4 * motion.frequency_hz))
    keep = freqs <= fmax
    bottom.plot(freqs[keep], amp[keep], color="tab:blue", lw=1.2,
                label="amplitude spectrum (Hann window)")
    if tracking is not None and tracking_motion is not None:
        f2, a2 = amplitude_spectrum(tracking.t_us, tracking.lateral_m)
        k2 = f2 <= fmax
        bottom.plot(f2[k2], a2[k2], color="0.55", lw=1.0,
                    label=f"tracking run ({tracking.source.split(', ', 1)[-1]}): "
                          f"{tracking_motion.frequency_fft_hz:.3f} Hz, "
                          f"{tracking_motion.amplitude_fft_m:.3f} m")
    bottom.plot([motion.frequency_fft_hz], [motion.amplitude_fft_m], "o", ms=8,
                mfc="none", mec="tab:orange", mew=2,
                label=f"peak: {motion.frequency_fft_hz:.3f} Hz, {motion.amplitude_fft_m:.3f} m")
    bottom.plot([PAPER_HEAD_FREQUENCY_HZ], [PAPER_HEAD_AMPLITUDE_M], "x", ms=9, mew=2,
                color="tab:red", label=f"paper: {PAPER_HEAD_FREQUENCY_HZ} Hz, "
                                       f"{PAPER_HEAD_AMPLITUDE_M} m")
    bottom.annotate(f"{motion.frequency_fft_hz:.3f} Hz\n{motion.amplitude_fft_m:.3f} m",
                    (motion.frequency_fft_hz, motion.amplitude_fft_m), xytext=(14, -4),
                    textcoords="offset points", fontsize=9, color="tab:orange", va="top")
    bottom.set(xlabel="frequency (Hz)", ylabel="amplitude (m)", xlim=(0, fmax),
               ylim=(0, 1.25 * max(float(amp[keep].max()), PAPER_HEAD_AMPLITUDE_M)),
               title="FFT of the trajectory")
    bottom.legend(loc="upper right", fontsize=8, framealpha=0.9)
    bottom.grid(alpha=0.3)
    lines = [f"sine fit: {motion.frequency_hz:.3f} Hz, {motion.amplitude_m:.3f} m "
             f"(residual {motion.rms_residual_m * 100:.1f} cm rms)",
             f"paper: {PAPER_HEAD_FREQUENCY_HZ} Hz, {PAPER_HEAD_AMPLITUDE_M} m"]
    if traj.stored_frequency_hz is not None and traj.stored_amplitude_m is not None:
        lines.insert(1, f"stored calibration: {traj.stored_frequency_hz:.3f} Hz, "
                        f"{traj.stored_amplitude_m:.3f} m")
    bottom.text(0.99, 0.40, "\n".join(lines), transform=bottom.transAxes, ha="right",
                va="top", fontsize=8, bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    return fig


def _error_label(name: str, stats: dict[str, float], unit: str) -> str:
    if not stats["n_finite"]:
        return f"{name} ({stats['n']})"
    if unit == "%":
        return (f"{name} ({stats['n_finite']}/{stats['n']}, median error "
                f"{stats['median_rel_error'] * 100:.0f} %)")
    return (f"{name} ({stats['n_finite']}/{stats['n']}, median |error| "
            f"{stats['median_abs_error']:.2f} {unit})")


def plot_width_distance(data: WidthDistance) -> Figure:
    """Figure 7: the pole's width (upper graph) and the distance to it (lower graph)."""
    has_depth = data.depth_t_us.size > 0 or np.isfinite(data.gt_depth_m).any()
    fig = _figure(11.5, 7.0 if has_depth else 3.8)
    axes = fig.subplots(2 if has_depth else 1, 1, sharex=True, squeeze=False)[:, 0]
    ax = axes[0]
    if data.gt_t_us.size:
        ax.plot(data.gt_t_us * 1e-6, data.gt_width_px, color="k", lw=1.2,
                label="ground truth (projected width at row 64)")
    if data.det_t_us.size:
        stats = compare_with_truth(data.det_t_us, data.det_width_px, data.gt_t_us,
                                   data.gt_width_px)
        name = f"detected, {data.det_source}"
        ax.plot(data.det_t_us * 1e-6, data.det_width_px, ".", ms=3.5, color="tab:blue",
                label=_error_label(name, stats, "px") if data.gt_t_us.size else name)
    else:
        ax.text(0.02, 0.9, "no pole detections", transform=ax.transAxes, color="tab:red")
    ax.set(ylabel="pole width (px)", title="Width of the target pole in the DVS image")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    if has_depth:
        ax = axes[1]
        finite_gt = data.gt_depth_m[np.isfinite(data.gt_depth_m)]
        if finite_gt.size:
            ax.plot(data.gt_t_us * 1e-6, data.gt_depth_m, color="k", lw=1.2,
                    label="ground truth (depth of the pole's axis)")
            ymax = 1.4 * float(finite_gt.max())
        else:
            est = np.concatenate([data.depth_paper_m, data.depth_robust_m])
            est = est[np.isfinite(est)]
            ymax = 1.2 * float(np.percentile(est, 95)) if est.size else 1.0
        hidden = []
        for values, name, style in (
                (data.depth_paper_m, "Eq. 4 (paper)", {"color": "tab:orange", "ms": 3.5}),
                (data.depth_robust_m, "robust (bearing-corrected width fit)", {"color": "tab:green",
                                                                "ms": 3.5})):
            stats = compare_with_truth(data.depth_t_us, values, data.gt_t_us, data.gt_depth_m)
            label = _error_label(name, stats, "%") if finite_gt.size else name
            ax.plot(data.depth_t_us * 1e-6, values, ".", label=label, **style)
            out = int(np.sum(np.isfinite(values) & ((values > ymax) | (values < 0))))
            if out:
                hidden.append(f"{out} {name} estimates")
        if finite_gt.size:
            ax.text(1.01, 0.45, _bin_note(data), transform=ax.transAxes, fontsize=7,
                    color="0.3", ha="left", va="bottom")
        if hidden:
            note = "\n".join([f"not shown, outside 0–{ymax:.1f} m:", *hidden])
            ax.text(1.01, 0.0, note, transform=ax.transAxes, ha="left", va="bottom",
                    fontsize=7, color="0.3")
        ax.set(ylabel="distance (m)", ylim=(0, ymax),
               title=f"Distance to the target pole ({data.depth_source or 'no estimates'})")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return fig


def _bin_note(data: WidthDistance) -> str:
    """The robust estimator's median relative error per 0.5 m bin of the true depth."""
    from pipelines.metrics import DEPTH_BINS_M, depth_errors

    parts = []
    for lo, hi in DEPTH_BINS_M:
        r = depth_errors(data.depth_t_us, data.depth_robust_m, data.gt_t_us, data.gt_depth_m,
                         depth_range_m=(lo, hi))
        e = r["rel_err_median"]
        parts.append(f"  {lo:g}–{hi:g} m: " + ("n/a" if e != e else f"{100 * e:.0f} %"))
    return "\n".join(["robust, median relative error", "per true-depth bin:", *parts])


def _command_summary(t_s: np.ndarray, c: np.ndarray) -> str:
    dur = np.diff(t_s)
    total = float(dur.sum())
    if total <= 0:
        return ""
    share = {k: float(dur[c[:-1] == k].sum()) / total for k in (-1, 0, 1)}
    switches = int(np.sum(np.diff(c) != 0))
    return (f"{switches} switches; left {share[-1]:.0%}, straight {share[0]:.0%}, "
            f"right {share[1]:.0%} of the time")


def plot_control(track: ControlTrack) -> Figure:
    """Figure 8: control signals over time (left), the head's trajectory (right)."""
    has_ctrl = track.online_command.size > 0 or track.replay_command.size > 0
    has_traj = len(track.traj_xy) > 0
    n = int(has_ctrl) + int(has_traj)
    fig = _figure(13.0 if n == 2 else 7.0, 5.6)
    axes = list(fig.subplots(1, n, squeeze=False, width_ratios=[1.5, 1][:n])[0])
    if has_ctrl:
        ax = axes.pop(0)
        summary = ""
        if track.online_command.size:
            t, c = command_steps(track.online_t_us, track.online_command,
                                 initial=track.initial_command, t_end_us=track.t_end_us)
            ax.plot(t, c, drawstyle="steps-post", color="tab:blue", lw=1.2,
                    label="online (/online/control)")
            summary = _command_summary(t, c)
        if track.replay_command.size:
            same = (track.replay_command.size == track.online_command.size
                    and np.array_equal(track.replay_command, track.online_command)
                    and np.array_equal(track.replay_t_us, track.online_t_us))
            note = "identical to online" if same else "differs from online"
            if not track.online_command.size:
                note = "no online decisions in the recording"
            elif not same:
                k = min(track.replay_command.size, track.online_command.size)
                diff = int(np.sum(track.replay_command[:k] != track.online_command[:k]))
                note = f"{diff} of {k} decisions differ"
            t, c = command_steps(track.replay_t_us, track.replay_command,
                                 initial=track.initial_command, t_end_us=track.t_end_us)
            ax.plot(t, c, drawstyle="steps-post", color="tab:orange", lw=1.0, ls="--",
                    label=f"replay (/control, {note})")
            summary = summary or _command_summary(t, c)
        ax.set(xlabel="time (s)", ylabel="command", ylim=(-1.5, 1.6),
               yticks=[-1, 0, 1], yticklabels=["−1 left", "0 straight", "+1 right"],
               title="Control signals to the CPG")
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
        ax.grid(alpha=0.3)
        if summary:
            ax.text(0.01, 0.02, summary, transform=ax.transAxes, fontsize=8, color="0.3")
    if has_traj:
        ax = axes.pop(0)
        xy = track.traj_xy
        if len(track.body_start_xy):
            ax.plot(*track.body_start_xy.T, "-", color="0.75", lw=3, solid_capstyle="round",
                    label="snake at start and end")
            ax.plot(*track.body_end_xy.T, "-", color="0.75", lw=3, solid_capstyle="round")
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.0, label="head module")
        ax.plot(*xy[0], "o", color="tab:green", ms=8,
                label=f"start ({xy[0, 0]:.2f}, {xy[0, 1]:.2f}) m")
        ax.plot(*xy[-1], "s", color="tab:red", ms=7,
                label=f"end, {track.traj_t_us[-1] * 1e-6:.1f} s "
                      f"({xy[-1, 0]:.2f}, {xy[-1, 1]:.2f}) m")
        title = "Trajectory of the head module"
        if track.pole_xy is not None:
            px, py = track.pole_xy
            ax.add_patch(Circle((px, py), track.pole_radius_m or 0.05, color="k", zorder=3))
            dist = float(np.hypot(xy[-1, 0] - px, xy[-1, 1] - py))
            ax.plot([], [], "o", color="k", label=f"pole ({px:.3f}, {py:.3f}) m")
            title += f"\n{track.outcome or 'end'}: {dist:.2f} m from the pole's axis"
        ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
        ax.grid(alpha=0.3)
        ax.margins(0.12)
    return fig


# ----------------------------------------------------------------------------- writing


def _save(fig: Figure, path: Path, metadata: dict[str, str]) -> None:
    """Write ``fig`` as PNG under a temporary name, then rename it to ``path``."""
    with written_atomically(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata=metadata)


def _open_replay(replay_path: Path, recording_path: Path):
    from pipelines.replay import open_replay

    h5 = open_replay(replay_path)
    source = h5.attrs.get("input")
    if source is not None and Path(str(source)).name != recording_path.name:
        warnings.warn(f"{replay_path}: replays {source}, not {recording_path}",
                      FigureSkippedWarning, stacklevel=3)
    return h5


def make_figures(recording_path: str | os.PathLike, out_dir: str | os.PathLike, *,
                 replay_path: str | os.PathLike | None = None) -> list[Path]:
    """Write the paper's Figures 5, 7 and 8 for one recording as PNGs into ``out_dir``.

    Parameters
    ----------
    recording_path : path-like
        An eventkit recording (``eventkit record`` output or an imported file).
    out_dir : path-like
        Folder for :data:`FIGURE_FILES` (created if needed; existing figures are replaced).
    replay_path : path-like, optional
        Its replay (``eventkit replay ... --stage control``): detections, depths and decisions
        are then taken from the replay, and Figure 8 also shows the replay's decisions.

    Returns
    -------
    list of Path
        The PNGs written, in figure order. A figure whose data is not in the files is skipped
        with a :class:`FigureSkippedWarning` saying what is missing.

    Raises
    ------
    EventkitError
        The recording or replay cannot be read, ``out_dir`` cannot be written, or no figure
        at all can be made (the message lists what each one lacks).

    Notes
    -----
    Each PNG is written as ``<name>.partial`` and renamed. Its metadata (PNG text chunks)
    hold ``Title``, ``Software`` (``eventkit <version>``), ``Source`` (the recording) and
    ``eventkit_config``: JSON with the figure, the input paths, the eventkit version and the
    datasets it was drawn from.
    """
    recording_path = Path(recording_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise EventkitError(f"--out {out_dir}: is a file; give a folder for the figures")
    rec = Recording(recording_path)  # validates: NotARecordingError etc.
    replay_h5 = None
    try:
        if replay_path is not None:
            replay_path = Path(replay_path)
            replay_h5 = _open_replay(replay_path, recording_path)
        return _make_all(rec, recording_path, out_dir, replay_h5, replay_path)
    finally:
        if replay_h5 is not None:
            replay_h5.close()
        rec.close()


def _make_all(rec: Recording, recording_path: Path, out_dir: Path, replay_h5,
              replay_path: Path | None) -> list[Path]:
    h5 = rec.h5

    def fig5():
        traj = read_head_trajectory(h5)
        try:
            motion = analyse_head_motion(traj.t_us, traj.lateral_m)
        except EventkitError as e:
            raise _Missing(f"head-motion analysis failed on {traj.source}: {e}") from e
        tracking = tracking_motion = None
        if traj.source.startswith("/online/headmotion"):
            tracking = read_ground_truth_lateral(h5, straight=False)
            try:
                tracking_motion = None if tracking is None else analyse_head_motion(
                    tracking.t_us, tracking.lateral_m)
            except EventkitError:
                tracking = None  # too short a run for a spectrum: draw the calibration only
        sources = {"trajectory": traj.source, "frequency_hz": motion.frequency_hz,
                   "amplitude_m": motion.amplitude_m}
        if tracking_motion is not None:
            sources |= {"tracking": tracking.source,
                        "tracking_frequency_hz": tracking_motion.frequency_hz,
                        "tracking_amplitude_m": tracking_motion.amplitude_m}
        return plot_head_motion(traj, motion, tracking, tracking_motion), sources

    def fig7():
        data = read_width_distance(h5, replay_h5)
        return plot_width_distance(data), {
            "widths": data.det_source, "depth": data.depth_source,
            "ground_truth": "/ground_truth/pole_width_px, /ground_truth/pole_depth"
            if data.gt_t_us.size else ""}

    def fig8():
        track = read_control(h5, replay_h5)
        return plot_control(track), {
            "online": "/online/control" if track.online_command.size else "",
            "replay": "/control" if track.replay_command.size else "",
            "trajectory": "/ground_truth/camera_pos" if len(track.traj_xy) else "",
            "pole": "/scene" if track.pole_xy is not None else ""}

    makers: dict[str, Callable[[], tuple[Figure, dict]]] = {"fig5": fig5, "fig7": fig7,
                                                            "fig8": fig8}
    made, missing = [], []
    for key, make in makers.items():
        try:
            made.append((key, *make()))
        except _Missing as e:
            missing.append((key, str(e)))
    if not made:
        raise EventkitError(f"{recording_path}: no figure can be made; "
                            + "; ".join(f"{key}: {why}" for key, why in missing))
    for key, why in missing:
        warnings.warn(f"{recording_path}: {FIGURE_FILES[key]} skipped: {why}",
                      FigureSkippedWarning, stacklevel=3)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise EventkitError(f"--out {out_dir}: cannot create the folder ({e})") from e
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise EventkitError(f"--out {out_dir}: folder is not writable; choose another")
    written = []
    for key, fig, sources in made:
        config = {"figure": key, "recording": str(recording_path.resolve()),
                  "replay": None if replay_path is None else str(replay_path.resolve()),
                  "eventkit_version": __version__,
                  "recording_created_by": str(h5.attrs.get("created_by", "")),
                  "sources": sources}
        title = fig.axes[0].get_title().split("\n")[0]
        metadata = {"Title": title, "Software": f"eventkit {__version__}",
                    "Source": str(recording_path.resolve()),
                    "eventkit_config": json.dumps(config, sort_keys=True, default=float)}
        path = out_dir / FIGURE_FILES[key]
        _save(fig, path, metadata)
        written.append(path)
    return written
